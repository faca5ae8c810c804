"""One self-contained HTML page describing a rig (``uwcalib rig --report``): the verdict first,
each camera's rms, the baselines and rotations with their 1-σ, the ground truth's errors when
there is one, per capture its rms in each camera (and so which cameras saw it), as a table and
a figure. Built from the calibration report's pieces (:mod:`uwcalib.outputs.html_report`)."""

from __future__ import annotations

import html

import numpy as np

from ..outputs.html_report import _png, _verdict_html, html_page
from ..outputs.plotting import _pyplot


def rig_report_html(rig, pairing: str = "", scores=None, truth_note: str = "", unit: str = "board units") -> str:
    """The page for ``rig``; ``pairing``: how the images were paired; ``scores``: the
    :class:`~uwcalib.rig.truth.RigScore` per camera against a ground truth (``truth_note``: its
    file; ``unit``: the scores' lengths')."""
    body = (f"<h1>Rig report</h1>\n{_verdict_html(rig)}\n"
            f"<p>{len(rig.names)} cameras ({html.escape(', '.join(rig.names))}; reference "
            f"<b>{html.escape(rig.reference)}</b>), {len(rig.capture_names)} captures. {html.escape(pairing)}</p>\n"
            f"<p>rms over every corner of every camera: <b>{rig.rms:.6g} px</b> (OpenCV's definition, "
            "√(Σ‖e‖² / corners))" + ("" if rig.loss == "linear" else f"; robust loss {html.escape(rig.loss)}")
            + "</p>\n" + _cameras_table(rig) + _rig_table(rig) + _truth_table(scores, truth_note, unit)
            + _separated(rig) + _captures_section(rig))
    return html_page("uwcalib rig report", body)


def _cameras_table(rig) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(n)}</td><td>{html.escape(rig.cameras[n].model.name)}</td><td>{rig.views.get(n, 0)}</td>"
        f"<td>{rig.shared_captures.get(n, 0)}</td><td>{rig.per_camera_rms[n]:.6g}</td>"
        f"<td>{rig.start_rms.get(n, float('nan')):.6g}</td></tr>" for n in rig.names)
    return ("<h2>Cameras</h2><table><tr><th>camera</th><th>model</th><th>views</th><th>shared with another camera</th>"
            "<th>rms px (the rig)</th><th>rms px (alone, the start)</th></tr>" + rows + "</table>\n")


def _rig_table(rig) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(n)}</td><td>{rig.baseline(n):.6g}</td><td>{rig.sigma_baseline.get(n, np.nan):.3g}</td>"
        f"<td>{rig.rotation_deg(n):.4g}</td><td>{rig.sigma_rotation_deg.get(n, np.nan):.3g}</td>"
        f"<td>{', '.join(f'{v:.6g}' for v in rig.extrinsics[n][1])}</td></tr>" for n in rig.names[1:])
    return (f"<h2>The rig (relative to {html.escape(rig.reference)})</h2><table><tr><th>camera</th>"
            "<th>baseline ‖t‖ (board units)</th><th>1-σ</th><th>rotation °</th><th>1-σ ° (rms angle)</th>"
            "<th>t</th></tr>" + rows + "</table>\n")


def _truth_table(scores, note: str, unit: str) -> str:
    if not scores:
        return ""
    rows = "".join(
        f"<tr><td>{html.escape(s.name)}</td><td>{s.true_baseline:.6g}</td><td>{s.baseline_error:+.4g}</td>"
        f"<td>{s.sigma_baseline:.3g}</td><td>{s.rotation_error_deg:.3g}</td><td>{s.sigma_rotation_deg:.3g}</td>"
        f"<td>{s.centre_error:.4g}</td></tr>" for s in scores)
    return (f"<h2>Against the ground truth</h2><p>{html.escape(note)} (lengths in {html.escape(unit)})</p><table><tr><th>camera</th><th>true baseline</th>"
            "<th>baseline error (estimated − true)</th><th>1-σ</th><th>rotation error ° (angle of R·R_trueᵀ)</th>"
            "<th>1-σ °</th><th>camera centre error ‖c − c_true‖</th></tr>" + rows + "</table>\n")


def _separated(rig) -> str:
    if not rig.separated:
        return ""
    items = "".join(f"<li>capture {html.escape(str(c))}: {html.escape(n)}'s view (rms {r:.3g} px when sharing the "
                    "board pose) adjusted on a pose of its own</li>" for n, c, r in rig.separated)
    return f"<h2>Captures that do not agree</h2><ul>{items}</ul>\n"


def _captures_section(rig) -> str:
    """Per capture: its rms in each camera that saw it (— where it did not), and the cameras that saw it."""
    rows = []
    for i, label in enumerate(rig.capture_names):
        values = [rig.per_capture_rms[n][i] for n in rig.names]
        seen = [n for n, v in zip(rig.names, values) if np.isfinite(v)]
        cells = "".join(f"<td>{v:.4g}</td>" if np.isfinite(v) else "<td>—</td>" for v in values)
        rows.append(f"<tr><td>{html.escape(str(label))}</td>{cells}<td>{html.escape(', '.join(seen) or 'none')}</td></tr>")
    head = "".join(f"<th>{html.escape(n)} rms px</th>" for n in rig.names)
    figure = _captures_figure(rig)
    return ("<h2>Captures</h2><p>Each capture's rms in each camera (— : the camera did not see the board).</p>"
            f"<table><tr><th>capture</th>{head}<th>seen by</th></tr>" + "".join(rows) + "</table>\n"
            + f'<figure><img alt="per-capture rms" src="{figure}"></figure>\n')


def _captures_figure(rig) -> str:
    plt = _pyplot()
    n, k = len(rig.capture_names), len(rig.names)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    width = 0.8 / k
    for j, name in enumerate(rig.names):
        ax.bar(np.arange(n) + (j - (k - 1) / 2) * width, rig.per_capture_rms[name], width, label=name)
    ax.axhline(rig.rms, color="black", ls="--", lw=1, label=f"all corners: {rig.rms:.4g} px")
    ax.set_xticks(range(n), [str(c) for c in rig.capture_names], rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("per-capture rms error (px)")
    ax.set_title("Per-capture error in each camera (no bar: not seen)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)
