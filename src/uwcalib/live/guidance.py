"""What a live session says after each kept frame: a quick calibration (OpenCV's, ``optimizer="zhang"``),
its coverage and projection-uncertainty map (:mod:`uwcalib.calib.uncertainty`, at infinity as
``uwcalib advise`` scores), the next suggested view (:func:`uwcalib.outputs.advise.advise`) and a
plain-language cue."""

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
    """The quick calibration of ``obs`` and what it says: ``{"result", "rough" ((K, dist) for
    opencv5, else None), "typical" (the median board distance), "coverage", "worst_cell_px", "median_px", "cells_px" (rows, cols),
    "progress", "advice"}`` (uncertainties: worst-direction 1-σ projection uncertainty, px, at
    infinity; progress: target_px / worst cell, at most 1)."""
    result = calibrate(obs, optimizer="zhang", model=quick_model(model))
    camera = result.camera
    grid = uncertainty_map(camera, result.covariance["covariance"], np.inf, MAP_COLS)
    cells = cell_summary(grid)
    worst = float(np.nanmax(cells)) if np.isfinite(cells).any() else float("inf")
    advice = advise(obs, camera, result.rvecs, result.tvecs, top=1)
    rough = (result.camera_matrix, np.asarray(result.dist_coeffs, float)) if result.model == "opencv5" else None
    return {"result": result, "rough": rough, "coverage": result.coverage, "worst_cell_px": worst,
            "median_px": float(np.nanmedian(grid["sigma"])), "cells_px": cells,
            "progress": min(1.0, target_px / worst) if worst > 0 else 1.0, "advice": advice,
            "typical": typical_distance(obs, result.rvecs, result.tvecs)}


def cue(look: dict | None, kept: int, last_drop: str | None) -> str:
    """The plain-language instruction for the diver: from the last drop's reason before the first
    calibration, then the suggested view (an empty region, closer or farther, a tilt)."""
    if look is None:
        return _early_cue(kept, last_drop)
    advice = look["advice"]
    if not advice["suggestions"]:
        return "keep moving the board through the image"
    s = advice["suggestions"][0]
    empty = {tuple(c) for c in advice["empty_cells"]}
    parts = [f"the {s['region']} of the image is empty: move the board there" if tuple(s["cell"]) in empty
             else f"move the board towards the {s['region']}"]
    typical = look["typical"]
    if s["distance"] < 0.9 * typical:
        parts.append("closer")
    elif s["distance"] > 1.1 * typical:
        parts.append("farther")
    if s["tilt"] != "facing the camera":
        axis = "horizontal" if "about x" in s["tilt"] else "vertical"
        parts.append(f"tilt the board about the {axis} axis ({s['tilt'].split(' ')[0]})")
    return ", ".join(parts)


def _early_cue(kept: int, last_drop: str | None) -> str:
    more = f"{MIN_VIEWS - kept} more frame(s) before the first calibration"
    if last_drop is None or last_drop.startswith("no board"):
        return f"show the whole board to the camera ({more})"
    if last_drop.startswith(("blurred", "moving")):
        return f"hold the board still ({more})"
    if last_drop.startswith("near-duplicate"):
        return f"move or tilt the board to a new place ({more})"
    return more

