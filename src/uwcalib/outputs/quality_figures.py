"""Figures of how good a calibration is: projection uncertainty (a heat map with contours, a curve
against distance), the difference of two calibrations, the poses in 3-D, the suggested next views.

Each function returns a matplotlib figure (Agg backend); :func:`save_figure` writes one whole or
not at all, the HTML report embeds them as PNGs.
"""

from __future__ import annotations

import numpy as np

from .plotting import _pyplot

#: contour levels (px) drawn over the uncertainty and difference maps, where in range
LEVELS = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0)


def _distance_label(distance: float) -> str:
    return "infinity" if np.isinf(distance) else f"distance {distance:.4g}"


def _heat_map(ax, u, v, values, image_size, label, unit=" px"):
    """A heat map over an image-shaped axis with labelled contours; returns the image artist."""
    width, height = image_size
    finite = values[np.isfinite(values)]
    vmax = float(np.percentile(finite, 99)) if finite.size else 1.0
    im = ax.imshow(values, extent=(u[0], u[-1], v[-1], v[0]), origin="upper", cmap="viridis", vmin=0,
                   vmax=max(vmax, 1e-9), interpolation="bilinear")
    levels = [lv for lv in LEVELS if finite.size and finite.min() < lv < finite.max()]
    if levels:
        cs = ax.contour(u, v, values, levels=levels, colors="white", linewidths=0.8)
        ax.clabel(cs, fmt=lambda x: f"{x:g}{unit}", fontsize=7)
    ax.set_xlim(0, width - 1)
    ax.set_ylim(height - 1, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    capped = finite.size and vmax < finite.max()
    ax.figure.colorbar(im, ax=ax, label=label + (" (capped: 99th percentile)" if capped else ""),
                       shrink=0.85, extend="max" if capped else "neither")
    return im


def uncertainty_map_figure(grid: dict, image_size, corners=None, empty_cells=None, cells=(6, 4)):
    """The worst-direction 1-σ projection uncertainty over the image (:func:`uwcalib.uncertainty.uncertainty_map`),
    with the calibration's corners as dots and the empty coverage cells outlined."""
    plt = _pyplot()
    width, height = image_size
    fig, ax = plt.subplots(figsize=(7.5, 7.5 * height / width + 0.9))
    _heat_map(ax, grid["u"], grid["v"], grid["sigma"], image_size, "1-σ projection uncertainty, worst direction (px)")
    if corners is not None and len(corners):
        ax.plot(corners[:, 0], corners[:, 1], ".", color="black", ms=1.5, alpha=0.5, label="calibration corners")
        ax.legend(loc="upper right", fontsize=7)
    for col, row in empty_cells or ():
        cw, ch = width / cells[0], height / cells[1]
        ax.add_patch(plt.Rectangle((col * cw, row * ch), cw, ch, fill=False, ec="red", lw=1.2, ls="--"))
    title = f"Projection uncertainty at {_distance_label(grid['distance'])}"
    if empty_cells:
        title += " (red dashes: coverage cells with no corner)"
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def vs_distance_figure(distances, curves: dict, board_distance=None):
    """1-σ projection uncertainty (px) against distance along the rays of pixels:
    ``curves`` maps a label (e.g. "pixel (640, 360)") to (K,) values at ``distances`` (K,)."""
    plt = _pyplot()
    from matplotlib.ticker import FuncFormatter

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for label, sigma in curves.items():
        ax.plot(distances, sigma, label=label)
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))  # plain numbers: mathtext is off
    if board_distance is not None:
        ax.axvline(board_distance, color="grey", ls="--", lw=1, label=f"median corner distance {board_distance:.4g}")
    ax.legend(fontsize=8)
    ax.set_xlabel("distance along the ray (the calibration's length unit)")
    ax.set_ylabel("1-σ uncertainty, worst direction (px)")
    ax.set_ylim(bottom=0)
    ax.set_title("Projection uncertainty vs distance", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def difference_figure(diff: dict, image_size, names=("A", "B")):
    """One heat map of |Δq| per distance (:func:`uwcalib.difference.projection_difference`), and
    the ratio k = |Δq| / combined 1-σ when both uncertainties are known."""
    plt = _pyplot()
    rows = diff["rows"]
    with_k = rows[0]["k"] is not None
    width, height = image_size
    ncols = 2 if with_k else 1
    fig, axes = plt.subplots(len(rows), ncols, figsize=(6.5 * ncols, (6.5 * height / width + 0.8) * len(rows)),
                             squeeze=False)
    for i, row in enumerate(rows):
        ax = axes[i, 0]
        _heat_map(ax, diff["u"], diff["v"], row["diff"], image_size, "|Δq| (px)")
        ax.set_title(f"{names[0]} vs {names[1]} at {_distance_label(row['distance'])}: median {row['median_px']:.3g} px",
                     fontsize=9)
        if with_k:
            ax = axes[i, 1]
            _heat_map(ax, diff["u"], diff["v"], row["k"], image_size, "k = |Δq| / combined 1-σ", unit="")
            ax.set_title(f"ratio to the combined uncertainty: median k {row['median_k']:.3g}", fontsize=9)
    fig.suptitle(f"Projection difference, implied transformation removed (rotation {diff['rotation_deg']:.3g}°, "
                 f"translation {np.linalg.norm(diff['translation']):.3g})", fontsize=10)
    fig.tight_layout()
    return fig


def _frustum(ax, R, t, size, colour, label=None):
    """A camera drawn as a pyramid: centre t, axes R (columns: camera x, y, z in the plot frame)."""
    corners = np.array([[-1, -0.75, 1.5], [1, -0.75, 1.5], [1, 0.75, 1.5], [-1, 0.75, 1.5]]) * size
    world = corners @ R.T + t
    for c in world:
        ax.plot(*np.column_stack([t, c]), color=colour, lw=0.8)
    loop = np.vstack([world, world[:1]])
    ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color=colour, lw=1.0, label=label)


def _equal_axes(ax, points):
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = (points.max(axis=0) - points.min(axis=0)).max() / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)


def poses_figure(object_points, rvecs, tvecs, names=None):
    """The camera and every board pose in 3-D: camera-centred (boards around the camera) and
    board-centred (the camera positions around one board), the calibration's length unit."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..core.geometry import rotations

    plt = _pyplot()
    R = rotations(rvecs)
    t = np.asarray(tvecs, float).reshape(-1, 3)
    colours = plt.get_cmap("turbo")(np.linspace(0.05, 0.95, len(R)))
    fig = plt.figure(figsize=(12, 5.6))
    # camera-centred: x right, z forward (drawn as the plot's y), y down (drawn as −z)
    to_plot = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    everything = [np.zeros((1, 3))]
    for i, (Ri, ti) in enumerate(zip(R, t)):
        board = np.asarray(object_points[i], float)
        hull = board[[np.argmin(board[:, 0] + board[:, 1]), np.argmax(board[:, 0] - board[:, 1]),
                      np.argmax(board[:, 0] + board[:, 1]), np.argmin(board[:, 0] - board[:, 1])]]
        quad = (hull @ Ri.T + ti) @ to_plot.T
        ax.add_collection3d(Poly3DCollection([quad], facecolor=colours[i], alpha=0.35, edgecolor=colours[i]))
        everything.append(quad)
    size = 0.12 * np.linalg.norm(t, axis=1).max()
    _frustum(ax, to_plot, np.zeros(3), size, "black", "camera")
    _equal_axes(ax, np.vstack(everything))
    ax.set_xlabel("x (right)")
    ax.set_ylabel("z (forward)")
    ax.set_zlabel("−y (up)")
    ax.view_init(elev=18, azim=-70)
    ax.set_title(f"Camera-centred: {len(R)} board poses", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    # board-centred: the board at the origin in its own frame, each camera centre −Rᵀt
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    board = np.unique(np.concatenate([np.asarray(p, float) for p in object_points]), axis=0)  # every corner seen
    hull = board[[np.argmin(board[:, 0] + board[:, 1]), np.argmax(board[:, 0] - board[:, 1]),
                  np.argmax(board[:, 0] + board[:, 1]), np.argmin(board[:, 0] - board[:, 1])]]
    ax.add_collection3d(Poly3DCollection([hull], facecolor="grey", alpha=0.4, edgecolor="black"))
    centres = []
    for i, (Ri, ti) in enumerate(zip(R, t)):
        centre = -Ri.T @ ti
        _frustum(ax, Ri.T, centre, size, colours[i])
        centres.append(centre)
    _equal_axes(ax, np.vstack([hull, *centres]))
    ax.set_xlabel("board x")
    ax.set_ylabel("board y")
    ax.set_zlabel("board z")
    ax.set_title("Board-centred: where the camera was (colour = view)", fontsize=10)
    fig.tight_layout()
    return fig


def advice_figure(advice: dict, image_size, corners=None):
    """The suggested next boards drawn on the image frame (numbered, best first) over the current
    corners and the empty coverage cells."""
    plt = _pyplot()
    width, height = image_size
    fig, ax = plt.subplots(figsize=(7.5, 7.5 * height / width + 0.8))
    if corners is not None and len(corners):
        ax.plot(corners[:, 0], corners[:, 1], ".", color="grey", ms=2, label="current corners")
    cols, rows = advice["cells"]
    for col, row in advice["empty_cells"]:
        cw, ch = width / cols, height / rows
        ax.add_patch(plt.Rectangle((col * cw, row * ch), cw, ch, fill=True, fc="#d62728", alpha=0.12, ec="#d62728"))
    colours = ["#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"]
    for i, s in enumerate(advice["suggestions"]):
        c = colours[i % len(colours)]
        closed = np.vstack([s["outline"], s["outline"][:1]])  # NaN where it leaves the image: a gap
        ax.plot(closed[:, 0], closed[:, 1], "-", color=c, lw=2,
                label=f"{i + 1}: {s['tilt']}, distance {s['distance']:.3g}, worst 1-σ → {s['worst_px']:.3g} px")
        ax.text(*s["pixels"].mean(axis=0), str(i + 1), color=c, fontsize=16, ha="center", va="center", weight="bold")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=1)
    ax.set_title(f"Next views (now worst 1-σ {advice['worst_px']:.3g} px at {_distance_label(advice['distance'])}; "
                 "red: empty cells)", fontsize=9)
    fig.tight_layout()
    return fig


def png_bytes(fig, dpi: int = 100) -> bytes:
    """The figure as PNG bytes (cropped to what is drawn, legends below the axes included); closes it."""
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": "uwcalib"})  # safety.replaceable
    _pyplot().close(fig)
    return buffer.getvalue()


def save_figure(fig, path) -> None:
    """Write ``fig`` as a PNG to ``path`` whole or not at all."""
    from ..core.files import atomic_write

    atomic_write(path, png_bytes(fig, 110))


def quality_section(obs, camera, rvecs, tvecs, covariance=None, sqrt_weight=None) -> tuple[str, list[str]]:
    """The report's "How good is it" section: (HTML text, PNG data URIs) — the uncertainty map at
    the median corner distance, the curve against distance at the centre and at the worst pixel,
    the poses in 3-D and the suggested next views. sqrt_weight: (M,) a weighted fit's corner weights."""
    import base64
    import html

    from .advise import advise, region_name
    from ..calib.diagnostics import coverage
    from ..calib.uncertainty import (calibration_covariance, typical_distance, uncertainty_map, uncertainty_vs_distance,
                               undetermined_note)

    def uri(fig):
        return "data:image/png;base64," + base64.b64encode(png_bytes(fig)).decode()

    if covariance is None:
        covariance = calibration_covariance(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    cov = covariance["covariance"]
    board = typical_distance(obs, rvecs, tvecs)
    cover = coverage(obs)
    corners = np.concatenate(obs.image_points)
    grid = uncertainty_map(camera, cov, board)
    at_inf = uncertainty_map(camera, cov, np.inf)
    worst = np.unravel_index(np.nanargmax(grid["sigma"]), grid["sigma"].shape)
    worst_px = (grid["u"][worst[1]], grid["v"][worst[0]])
    centre_px = ((camera.image_size[0] - 1) / 2, (camera.image_size[1] - 1) / 2)
    distances = np.geomspace(0.1 * board, 100 * board, 60)
    curves = {f"pixel ({p[0]:.0f}, {p[1]:.0f})": uncertainty_vs_distance(camera, cov, p, distances)
              for p in (centre_px, worst_px)}
    advice = advise(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    figures = [uri(uncertainty_map_figure(grid, camera.image_size, corners, cover["empty_cells"])),
               uri(vs_distance_figure(distances, curves, board)),
               uri(poses_figure(obs.object_points, rvecs, tvecs)),
               uri(advice_figure(advice, camera.image_size, corners))]
    rows = "".join(
        f"<tr><td>{label}</td><td>{np.nanmedian(g['sigma']):.3g}</td><td>{np.nanmax(g['sigma']):.3g}</td></tr>"
        for label, g in ((f"median corner distance {board:.4g}", grid), ("infinity", at_inf)))
    suggestions = "".join(
        f"<li>towards cell ({s['cell'][0]},{s['cell'][1]}) {html.escape(s['region'])}, distance {s['distance']:.4g}, "
        f"{html.escape(s['tilt'])}: worst 1-σ {s['worst_px']:.3g} px (gain {s['gain_px']:.3g} px)</li>"
        for s in advice["suggestions"])
    empty = ", ".join(f"({c},{r}) {region_name(c, r)}" for c, r in cover["empty_cells"]) or "none"
    note = f"<p><b>{html.escape(undetermined_note(advice['undetermined']))}</b></p>" if advice["undetermined"] else ""
    text = f"""<h2>How good is it: projection uncertainty</h2>
<p>1-σ uncertainty of projecting a world point (worst direction, px), from the covariance at the solution
with the poses marginalised and the reference-frame shift included (mrcal's method), corner noise
σ = {covariance['sigma_px']:.3g} px (from the residuals). It covers noise only, not a model that does not fit.</p>
{note}
<table><tr><th>points at</th><th>median over the image (px)</th><th>max (px)</th></tr>{rows}</table>
<h2>Next views</h2>
<p>Empty coverage cells: {empty}. {html.escape('; '.join(advice['missing_tilts']) or 'Tilts: both ways about both axes.')}
Now the worst 1-σ is {advice['worst_px']:.3g} px at {_distance_label(advice['distance'])}; one more view
(predicted, each alone):</p><ol>{suggestions}</ol>"""
    return text, figures
