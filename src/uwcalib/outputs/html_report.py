"""One self-contained HTML page describing a calibration (``calibrate --report``).

The parameters with their standard deviations; the per-view error bar chart with the flagged
views marked; the residual vectors over the image; the corner coverage; the distortion field; the
convergence curve; how good it is (:mod:`.quality`: the projection uncertainty map and its curve
against distance, the poses in 3-D, the suggested next views). Figures are PNGs embedded as data URIs and the page has no script, so the single
file can be mailed and opened anywhere.
"""

from __future__ import annotations

import base64
import html
import io

import numpy as np

from ..core.files import atomic_write
from ..calib.objective import METRICS
from ..calib.refine import weights_of
from .plotting import _pyplot


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    _pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def _per_view_figure(result):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    names = [v["name"] for v in result.views]
    values = [v["error_rms"] for v in result.views]
    colours = ["#d62728" if v["flags"] else "#1f77b4" for v in result.views]
    ax.bar(range(len(names)), values, color=colours)
    ax.axhline(result.rms, color="black", ls="--", lw=1, label=f"all views: {result.rms:.4g} px")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("per-view rms error (px)")
    ax.set_title("Per-view error (red: flagged)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def _residual_figure(result, obs, residuals):
    width = obs.image_size[0]
    points = np.concatenate(obs.image_points)
    scale = 0.05 * width / max(float(np.percentile(np.linalg.norm(residuals, axis=1), 95)), 1e-9)
    return _vector_field(obs.image_size, points, residuals * scale,
                         f"Residuals (projected − detected), magnified {scale:.0f}x", width=0.002, color="#d62728")


def _vector_field(image_size, origins, vectors, title, colour_by=None, **style):
    """Arrows (in px) over an image-shaped axis, as a PNG data URI."""
    plt = _pyplot()
    width, height = image_size
    fig, ax = plt.subplots(figsize=(7, 7 * height / width + 0.6))
    extra = () if colour_by is None else (colour_by,)
    ax.quiver(origins[:, 0], origins[:, 1], vectors[:, 0], vectors[:, 1], *extra, angles="xy",
              scale_units="xy", scale=1, **style)
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _png(fig)


def _corner_sigma_figure(obs):
    """Each corner at its place in the image, coloured by the detector's 1-σ (px per axis, log
    scale): where the image is blurred, noisy or low in contrast. None without detector σ."""
    if not obs.corner_sigma:
        return None
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    plt = _pyplot()
    points, sigma = np.concatenate(obs.image_points), np.concatenate(obs.corner_sigma)
    width, height = obs.image_size
    fig, ax = plt.subplots(figsize=(7, 7 * height / width + 0.6))
    low, high = np.percentile(sigma, [1, 99])
    order = np.argsort(sigma)  # the largest drawn last, on top
    dots = ax.scatter(points[order, 0], points[order, 1], c=sigma[order], s=9, cmap="viridis",
                      norm=LogNorm(max(low, 1e-4), max(high, low * 1.01, 2e-4)))
    bar = fig.colorbar(dots, ax=ax, label="detector σ (px per axis)", fraction=0.035, pad=0.02)
    bar.ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    bar.ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
    bar.ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_title(f"Detector's corner σ (median {np.median(sigma):.3g} px)", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def _corner_sigma_section(obs, result) -> str:
    """Per view: the detector's median and largest corner σ against the view's residual rms."""
    if not obs.corner_sigma:
        return ""
    sigma = np.concatenate(obs.corner_sigma)
    rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{np.median(s):.3g}</td><td>{np.max(s):.3g}</td>"
        f"<td>{v['error_rms'] / np.sqrt(2):.3g}</td></tr>"
        for name, s, v in zip(obs.names, obs.corner_sigma, result.views))
    weighting = result.weighting
    used = ("The calibration weighted each corner by 1 / (σ² + σ_floor²), σ_floor "
            f"{weighting['floor_px']:.3g} px estimated from the residuals." if weighting and weighting["weights"] == "detector"
            else "The calibration weighted every corner the same (<code>--weights detector</code> uses these σ).")
    return f"""<h2>Corner uncertainty from the detector</h2>
<p>The X-junction fit gives each corner a 1-σ position uncertainty from the image alone (noise, blur,
contrast): median {np.median(sigma):.3g} px per axis, 95th percentile {np.percentile(sigma, 95):.3g} px. The
residual's robust σ is {result.robust_sigma:.3g} px: what the detector σ does not explain comes from the board
and the model. {used}</p>
<table><tr><th>view</th><th>median σ px</th><th>largest σ px</th><th>residual rms / √2 px (per axis)</th></tr>{rows}</table>
"""


def _coverage_figure(result):
    plt = _pyplot()
    counts = np.array(result.coverage["counts"])
    fig, ax = plt.subplots(figsize=(5, 3.6))
    im = ax.imshow(counts, cmap="viridis")
    for (r, c), n in np.ndenumerate(counts):
        ax.text(c, r, str(n), ha="center", va="center", color="white" if n < counts.max() / 2 else "black", fontsize=8)
    fig.colorbar(im, ax=ax, label="corners")
    ax.set_title(f"Coverage: {len(result.coverage['empty_cells'])} empty cells", fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    return _png(fig)


def _distortion_figure(result):
    """Where each pixel of an ideal pinhole camera with the same fx, fy, centre lands (for the
    double sphere, with its central focal length fx / (1 + ξ)); points the lens cannot see are
    left out."""
    camera = result.camera
    width, height = result.image_size
    (fx, fy), (u0, v0) = camera.model.central_focal(camera.params), camera.params[2:4]
    depth, where = 1.0, ""
    if not camera.model.central:  # behind a port: the scene at the boards' median depth, the apparent focal
        from ..calib.housings import working_distance

        depth = working_distance(result)
        where = f" at depth {depth:.4g}"
        if camera.model.housing == "flat":
            n_water = camera.params[camera.model.param_names.index("n_water")]
            fx, fy = fx * n_water, fy * n_water
    u, v = np.meshgrid(np.linspace(0, width, 24), np.linspace(0, height, 14))
    rays = np.column_stack([(u.ravel() - u0) / fx, (v.ravel() - v0) / fy, np.ones(u.size)]) * depth
    distorted = camera.project(rays)
    grid = np.column_stack([u.ravel(), v.ravel()])
    keep = np.isfinite(distorted).all(axis=1)
    grid, shift = grid[keep], (distorted - grid)[keep]
    largest = f"max {np.abs(shift).max():.1f} px" if len(shift) else "no pixel has a ray"
    return _vector_field(result.image_size, grid, shift, f"Distortion{where}: where an ideal pixel lands ({largest})",
                         colour_by=np.linalg.norm(shift, axis=1), cmap="magma")


def _convergence_figure(result):
    if result.history.size == 0:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(np.arange(1, result.history.size + 1), result.history, color="#d62728")
    if result.zhang_metrics is not None and np.isfinite(result.zhang_metrics.get(result.metric, np.nan)):
        ax.axhline(result.zhang_metrics[result.metric], color="black", ls="--", lw=1, label="OpenCV's calibration")
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"best fitness: {result.metric} error (px)")
    ax.set_title(f"Convergence of {result.optimizer}", fontsize=10)
    if ax.get_legend_handles_labels()[0]:  # no OpenCV line to name (a model OpenCV lacks): no legend
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def report_from_file(path, out) -> None:
    """Redraw the report of a saved calibration (``uwcalib report``): the file holds the corners,
    poses and history; the diagnostics are recomputed from them."""
    from types import SimpleNamespace

    from .calibfile import record_observations, record_weighting
    from ..calib.diagnostics import coverage, intrinsic_uncertainty, view_diagnostics
    from ..core.errors import InputError
    from ..calib.objective import ReprojectionObjective
    from ..core.observations import ImageRecord
    from ..calib.refine import flag_outliers, outlier_floor
    from .loading import in_file, load_calibration
    from .nodes import number_node, numbers_node, text_list, text_node

    # the reader uncertainty / advise use: parameters, focal lengths, image size and model checked,
    # the file named in every error
    loaded = load_calibration(path)
    record = loaded.record
    if record is None:
        raise InputError(f"{path}: a ROS camera_info file holds no corners to report on; "
                         "run calibrate --report instead")
    if loaded.obs is None:
        raise InputError(f"{path}: holds no corners and poses (not a uwcalib calibrate file, or one from an older "
                         "uwcalib); run calibrate --report instead")
    camera = loaded.camera
    try:
        size = camera.image_size
        names = text_list(record, "view_names", path, loaded.obs.n_views)
        report = [ImageRecord(d["name"], d["status"], d.get("method", ""), d.get("detail", ""),
                              float(d.get("sharpness", "nan") or "nan")) for d in record.get("detection", [])]
        obs = record_observations(record, size, names, report)
        theta = np.asarray(camera.params, float)  # the validated parameters (not a second copy, "theta")
        model = camera.model
        rvecs, tvecs = loaded.rvecs, loaded.tvecs
        metric = text_node(record, "metric", path, "mean")
        errors = ReprojectionObjective(obs, rvecs, tvecs, metric, model)
        residuals = errors.residuals(theta)
        flagged, sigma = flag_outliers(residuals, floor=outlier_floor(obs))  # as calibrate judged them
        history = numbers_node(record, "history", path)
        weighting = record_weighting(record, path)
        folds = record.get("validation_folds")
        result = SimpleNamespace(
            theta=theta, camera=camera, model=model.name, param_names=model.param_names,
            rvecs=rvecs, tvecs=tvecs, object_points=obs.object_points, image_size=size, metric=metric,
            metrics=errors.metrics(theta),
            rms=number_node(record, "rms", path), optimizer=text_node(record, "optimizer", path, "?"),
            refine_note=text_node(record, "refine_note", path),
            views=view_diagnostics(obs, residuals), coverage=coverage(obs),
            std_theta=intrinsic_uncertainty(obs, theta, rvecs, tvecs, model, camera.free,
                                            sqrt_weight=weights_of(weighting, obs))["theta"],
            outliers=list(np.flatnonzero(flagged)), robust_sigma=sigma, history=history,
            weighting=weighting, covariance=None,  # the report recomputes it from the file's corners
            zhang_metrics={m: number_node(record, f"zhang_error_{m}", path) for m in METRICS},
            validation=None if not folds or folds < 0 else {"folds": int(folds),
                                                            "held_out_rms": number_node(record, "validation_held_out_rms", path)},
            verdict=_recorded(record),
        )
    except InputError as exc:
        raise in_file(path, exc) from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError):
        raise InputError(f"{path}: not a complete uwcalib calibration file (a node is missing or of the wrong type)") from None
    write_calibration_report(result, obs, out)


def _recorded(record):
    """The :class:`~uwcalib.verdict.Verdict` calibrate recorded in a file, None when it holds none."""
    from ..calib.verdict import Verdict
    from .calibfile import verdict_in

    recorded = verdict_in(record)
    if recorded is None:
        return None
    ok, text = recorded
    return Verdict(ok, [] if ok else [text])


def _verdict_html(result) -> str:
    """The verdict, first on the page: ok, or NOT TRUSTED with every reason."""
    from ..calib.verdict import verdict_of

    verdict = verdict_of(result)
    if verdict.ok:
        return '<p style="font-size:1.3em;border:2px solid #2a2;padding:6px"><b>Verdict: ok</b></p>'
    reasons = "".join(f"<li>{html.escape(r)}</li>" for r in verdict.reasons)
    return ('<div style="font-size:1.3em;border:3px solid #c00;padding:6px;color:#900"><b>Verdict: NOT TRUSTED'
            f"</b><ul>{reasons}</ul></div>")


def write_calibration_report(result, obs, path) -> None:
    """Write the HTML page for ``result`` (calibrated from ``obs``) to ``path``."""
    atomic_write(path, calibration_report_html(result, obs))


def calibration_report_html(result, obs) -> str:
    """The HTML page for ``result`` (calibrated from ``obs``), as text."""
    from ..calib.objective import ReprojectionObjective

    camera = result.camera
    residuals = ReprojectionObjective(obs, result.rvecs, result.tvecs, model=camera.model).residuals(result.theta)
    std = result.std_theta if result.std_theta is not None else np.full(camera.model.n_params, np.nan)
    rows = "".join(f"<tr><td>{n}</td><td>{v:.8g}</td><td>{s:.3g}</td></tr>"
                   for n, v, s in zip(camera.param_names, result.theta, std))
    errors = "".join(f"<tr><td><code>{m}</code></td><td>{result.metrics[m]:.6g}</td></tr>" for m in METRICS)
    flags = "".join(f"<li><b>{html.escape(v['name'])}</b>: {html.escape('; '.join(v['flags']))}</li>"
                    for v in result.views if v["flags"]) or "<li>none</li>"
    validation = ("" if result.validation is None else
                  f"<p>Held-out error ({result.validation['folds']} folds, poses by PnP): "
                  f"<b>{result.validation['held_out_rms']:.6g} px</b> (<code>rms</code>).</p>")
    figures = [_per_view_figure(result), _residual_figure(result, obs, residuals), _coverage_figure(result),
               _distortion_figure(result), _convergence_figure(result)]
    sigma_figure = _corner_sigma_figure(obs)
    corner_sigma = _corner_sigma_section(obs, result) + (
        f'<figure><img alt="figure" src="{sigma_figure}"></figure>' if sigma_figure else "")
    images = "".join(f'<figure><img alt="figure" src="{src}"></figure>' for src in figures if src)
    from .quality_figures import quality_section

    quality, quality_figures = quality_section(obs, camera, result.rvecs, result.tvecs,
                                               result.covariance, weights_of(result.weighting, obs))
    quality += "".join(f'<figure><img alt="figure" src="{src}"></figure>' for src in quality_figures)
    body = f"""<h1>Calibration report</h1>
{_verdict_html(result)}
<p>Model <b>{html.escape(camera.model.name)}</b> ({html.escape(camera.model.description)}),
optimizer <b>{html.escape(result.optimizer)}</b>, fitness <code>{html.escape(result.metric)}</code>,
{obs.n_views} views, {obs.n_points} corners, image {result.image_size[0]}×{result.image_size[1]} px.
{html.escape(result.refine_note)}</p>
<h2>Parameters</h2>
<table><tr><th>parameter</th><th>value</th><th>std dev (from the Jacobian)</th></tr>{rows}</table>
<h2>Reprojection error (px)</h2>
<table><tr><th>metric</th><th>value</th></tr>{errors}</table>
{validation}
<h2>Flagged views</h2><ul>{flags}</ul>
<p>{len(result.outliers)} outlier corners (robust σ {result.robust_sigma:.3g} px).</p>
<h2>Figures</h2>{images}
{corner_sigma}
{quality}
"""
    return html_page("uwcalib calibration report", body)


def html_page(title: str, body: str) -> str:
    """A whole self-contained page (the reports' style) around ``body``."""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}figure{{margin:1em 0}}img{{max-width:100%}}</style>
</head><body>
{body}</body></html>
"""
