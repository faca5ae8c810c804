"""What a live session says after each kept frame: a quick calibration (OpenCV's, ``optimizer="zhang"``),
its coverage and projection-uncertainty map (:mod:`uwcalib.calib.uncertainty`, at infinity as
``uwcalib advise`` scores) — :func:`quick_look`; then the next suggested view
(:func:`uwcalib.outputs.advise.advise`, slower) — :func:`next_view`; and a plain-language cue."""

from __future__ import annotations

import numpy as np

from ..calib.pipeline import calibrate
from ..calib.uncertainty import cell_summary, typical_distance, uncertainty_map
from ..outputs.advise import advise

#: grid columns of the uncertainty map the page shows
MAP_COLS = 24
#: the models the quick calibration keeps (OpenCV calibrates them directly); any other: opencv5
QUICK_MODELS = ("opencv5", "opencv8", "kb4")
#: the first quick calibration needs this many kept frames
MIN_VIEWS = 3


def quick_model(model: str | None) -> str:
    return model if model in QUICK_MODELS else "opencv5"


def quick_look(obs, model: str = "opencv5", target_px: float = 1.0) -> dict:
    """The quick calibration of ``obs`` and its uncertainty (a fraction of a second): ``{"obs",
    "result", "rough" ((K, dist) for opencv5, else None), "coverage", "worst_cell_px",
    "median_px", "cells_px" (rows, cols), "progress"}`` (uncertainties: worst-direction 1-σ
    projection uncertainty, px, at infinity; progress: target_px / worst cell, at most 1)."""
    result = calibrate(obs, optimizer="zhang", model=quick_model(model))
    grid = uncertainty_map(result.camera, result.covariance["covariance"], np.inf, MAP_COLS)
    cells = cell_summary(grid)
    worst = float(np.nanmax(cells)) if np.isfinite(cells).any() else float("inf")
    rough = (result.camera_matrix, np.asarray(result.dist_coeffs, float)) if result.model == "opencv5" else None
    return {"obs": obs, "result": result, "rough": rough, "coverage": result.coverage, "worst_cell_px": worst,
            "median_px": float(np.nanmedian(grid["sigma"])), "cells_px": cells,
            "progress": min(1.0, target_px / worst) if worst > 0 else 1.0}


def next_view(look: dict) -> dict:
    """:func:`uwcalib.outputs.advise.advise` (the best placement) at ``look``'s calibration, with
    ``"typical"``, its median board distance (seconds for 30 views: kept apart from :func:`quick_look`)."""
    obs, result = look["obs"], look["result"]
    advice = advise(obs, result.camera, result.rvecs, result.tvecs, top=1)
    return {**advice, "typical": typical_distance(obs, result.rvecs, result.tvecs)}


def cue(advice: dict | None, kept: int, last_drop: str | None) -> str:
    """The plain-language instruction for the diver: from the last drop's reason before the first
    advice (:func:`next_view`), then the suggested view (an empty region, closer or farther, a tilt)."""
    if advice is None:
        return _early_cue(kept, last_drop)
    if not advice["suggestions"]:
        return "keep moving the board through the image"
    s = advice["suggestions"][0]
    empty = {tuple(c) for c in advice["empty_cells"]}
    parts = [f"the {s['region']} of the image is empty: move the board there" if tuple(s["cell"]) in empty
             else f"move the board towards the {s['region']}"]
    if s["distance"] < 0.9 * advice["typical"]:
        parts.append("closer")
    elif s["distance"] > 1.1 * advice["typical"]:
        parts.append("farther")
    if s["tilt"] != "facing the camera":
        axis = "horizontal" if "about x" in s["tilt"] else "vertical"
        parts.append(f"tilt the board about the {axis} axis ({s['tilt'].split(' ')[0]})")
    return ", ".join(parts)


def _early_cue(kept: int, last_drop: str | None) -> str:
    if kept >= MIN_VIEWS:
        return "working out where the next view should go"
    more = f"{MIN_VIEWS - kept} more frame(s) before the first calibration"
    if last_drop is None or last_drop.startswith("no board"):
        return f"show the whole board to the camera ({more})"
    if last_drop.startswith(("blurred", "moving")):
        return f"hold the board still ({more})"
    if last_drop.startswith("near-duplicate"):
        return f"move or tilt the board to a new place ({more})"
    return more

