"""Which picture to take next: candidate board placements scored by what they would do to the
worst projection uncertainty (``uwcalib advise``).

The current views say what is missing: the cells of the coverage grid with no corner
(:func:`uwcalib.diagnostics.coverage`) and the tilts (the board's rotation about the camera's
horizontal and vertical axes, :func:`view_tilts`). Each candidate is one more view of the same
board — aimed at a cell of the grid (moved towards the centre until the whole board is inside the
image, as a chessboard detector needs), at 0.7, 1 or 1.5 times the calibration's median board
distance, facing the camera or tilted 35° about either axis — projected exactly through the
calibrated camera. Its predicted effect is the covariance of the calibration with that view added
(:func:`uwcalib.uncertainty.calibration_covariance`, same corner noise σ, the new pose one more
unknown), which needs no new solve: the Jacobian at the solution is all a linearised prediction
uses. The score is the worst (largest) 1-σ projection uncertainty over the image at the
evaluation distance (infinity unless told); the suggestions are the best candidates, one per image cell.
"""

from __future__ import annotations

import numpy as np

from ..calib.diagnostics import coverage
from ..core.geometry import rectangle_border, rotations, rvecs_from_rotations
from ..core.observations import Observations
from ..calib.uncertainty import (calibration_covariance, combine_blocks, typical_distance, uncertainty_map, undetermined_note,
                          view_blocks)

#: board distances tried, as multiples of the calibration's median corner distance
DISTANCE_FACTORS = (0.7, 1.0, 1.5)
#: tilts tried: (name, rotation axis in the camera frame, degrees)
TILTS = (("facing the camera", (1.0, 0.0, 0.0), 0.0), ("+35° about x", (1.0, 0.0, 0.0), 35.0),
         ("-35° about x", (1.0, 0.0, 0.0), -35.0), ("+35° about y", (0.0, 1.0, 0.0), 35.0),
         ("-35° about y", (0.0, 1.0, 0.0), -35.0))
#: grid columns of the uncertainty map the candidates are scored on
SCORE_COLS = 24
#: px: how far inside the image every corner of a suggested board must be
BORDER_PX = 10.0
#: points per edge of a suggested board's drawn outline (its edges are curves under a fisheye lens)
OUTLINE_PER_EDGE = 48


def view_tilts(rvecs) -> np.ndarray:
    """(V, 2) degrees: each board's rotation about the camera's x (horizontal) and y (vertical)
    axes — the angles of its normal ``R e_z`` seen from the side and from above."""
    n = rotations(rvecs)[:, :, 2]  # (V, 3) board normals in the camera frame
    n = n * np.sign(n[:, 2:3] + 1e-300)
    return np.degrees(np.column_stack([np.arctan2(-n[:, 1], n[:, 2]), np.arctan2(n[:, 0], n[:, 2])]))


def _rotation(axis, degrees) -> np.ndarray:
    return rotations((np.asarray(axis, float) * np.radians(degrees)).reshape(1, 3))[0]


def place_board(camera, board, aim_px, distance, R, border_px: float = BORDER_PX, steps: int = 12):
    """A pose (R, t) putting the board's centre on the ray of ``aim_px`` at ``distance``, moved
    towards the image centre until every corner projects ``border_px`` inside the image;
    returns (R, t, pixels (N, 2)) or None when no aim on the way fits."""
    width, height = camera.image_size
    centre_px = np.array([(width - 1) / 2, (height - 1) / 2])
    board_centre = board.mean(axis=0)
    for s in np.linspace(0.0, 1.0, steps):
        aim = (1 - s) * np.asarray(aim_px, float) + s * centre_px
        origin, direction = camera.unproject(aim.reshape(1, 2))
        if not np.isfinite(direction).all():
            continue
        t = origin[0] + distance * direction[0] - R @ board_centre
        pixels = camera.project(board @ R.T + t)
        if (np.isfinite(pixels).all() and pixels[:, 0].min() >= border_px and pixels[:, 1].min() >= border_px
                and pixels[:, 0].max() <= width - 1 - border_px and pixels[:, 1].max() <= height - 1 - border_px):
            return R, t, pixels
    return None


def board_border(board, per_edge: int = OUTLINE_PER_EDGE) -> np.ndarray:
    """(4·per_edge, 3) points round the border of the board's corners — the rectangle they span in
    the board's plane (z of the board frame) — in order, corner (x0, y0) first, board frame."""
    (x0, y0), (x1, y1) = board[:, :2].min(axis=0), board[:, :2].max(axis=0)
    points = rectangle_border(x0, y0, x1, y1, per_edge)
    return np.column_stack([points, np.full(len(points), float(np.median(board[:, 2])))])


def board_outline_pixels(camera, board, R, t, per_edge: int = OUTLINE_PER_EDGE) -> np.ndarray:
    """(4·per_edge, 2) a placed board's outline in the image: its border (:func:`board_border`)
    projected point by point, so the edges curve as the lens bends them; a closed curve in order
    round the board. Points outside the image or the lens's field of view (behind a pinhole camera,
    or where a distortion polynomial folds back: the pixel's ray misses the point) are NaN, so a
    drawing skips them."""
    points = board_border(board, per_edge) @ np.asarray(R).T + np.asarray(t, float)
    pixels = camera.project(points)
    width, height = camera.image_size
    with np.errstate(invalid="ignore"):
        inside = (pixels[:, 0] >= 0) & (pixels[:, 0] <= width - 1) & (pixels[:, 1] >= 0) & (pixels[:, 1] <= height - 1)
    pixels[~(inside & _on_their_rays(camera, pixels, points))] = np.nan
    return pixels


def _on_their_rays(camera, pixels, points, tolerance: float = 1e-6) -> np.ndarray:
    """(M,) whether each point lies on its pixel's ray, in front (within ``tolerance`` × its distance)."""
    seen = np.isfinite(pixels).all(axis=1)
    ok = np.zeros(len(points), bool)
    if seen.any():
        origins, directions = camera.unproject(pixels[seen])
        v = points[seen] - origins
        along = np.einsum("ij,ij->i", v, directions)
        off = np.linalg.norm(v - along[:, None] * directions, axis=1)
        with np.errstate(invalid="ignore"):
            ok[seen] = (along > 0) & (off <= tolerance * np.linalg.norm(v, axis=1))
    return ok


def worst_uncertainty(obs, camera, rvecs, tvecs, distance, sigma_px=None, views=(), base=None) -> float:
    """The largest worst-direction 1-σ (px) over the image at ``distance`` of the calibration
    with ``views`` [(board, pixels, R, t)] added (σ: ``sigma_px``, by default the calibration's
    own estimate). base: the calibration's :func:`~uwcalib.uncertainty.view_blocks`, when known."""
    if base is None:
        base = view_blocks(obs, camera, rvecs, tvecs)
    if sigma_px is None:
        sigma_px = np.sqrt(base.squares / (2 * base.n_points - base.n - 6 * base.n_views))
    blocks = [base]
    for board, pixels, R, t in views:
        one = Observations([board], [pixels], obs.image_size)
        blocks.append(view_blocks(one, camera, rvecs_from_rotations(R[None]), np.asarray(t, float)[None],
                                  base.lens_scale))
    cov = combine_blocks(blocks, camera, sigma_px)["covariance"]
    return float(np.nanmax(uncertainty_map(camera, cov, distance, SCORE_COLS)["sigma"]))


def advise(obs, camera, rvecs, tvecs, distance=None, top: int = 3, cells=(6, 4), sqrt_weight=None) -> dict:
    """Suggested next board placements, best first.

    distance: where the uncertainty is scored (default infinity: the far field, the asymptote the
    uncertainty rises to beyond the boards, whatever the length unit). Returns
    ``{"distance", "sigma_px", "worst_px" (now), "empty_cells", "tilts" (V, 2) deg,
    "missing_tilts" [text], "suggestions": [{"cell" (col, row), "region", "distance", "tilt",
    "worst_px" (after), "gain_px", "gain_fraction", "pixels" (N, 2), "outline" (K, 2) (the board's
    border in the image, :func:`board_outline_pixels`), "R", "t"}]}``. sqrt_weight:
    (M,) a weighted calibration's corner weights (:func:`uwcalib.refine.corner_weights`; a
    suggested view's corners count as a corner of weight 1, the median).
    """
    rvecs, tvecs = np.asarray(rvecs, float).reshape(-1, 3), np.asarray(tvecs, float).reshape(-1, 3)
    blocks = view_blocks(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    base = calibration_covariance(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    sigma_px = base["sigma_px"]
    typical = typical_distance(obs, rvecs, tvecs)
    distance = np.inf if distance is None else float(distance)
    worst_now = float(np.nanmax(uncertainty_map(camera, base["covariance"], distance, SCORE_COLS)["sigma"]))
    # the whole board: every corner any view saw (a ChArUco or occluded view may show part of it)
    board = np.unique(np.concatenate([np.asarray(p, float) for p in obs.object_points]), axis=0)
    width, height = camera.image_size
    candidates = []
    for row in range(cells[1]):
        for col in range(cells[0]):
            aim = ((col + 0.5) / cells[0] * width, (row + 0.5) / cells[1] * height)
            for factor in DISTANCE_FACTORS:
                for tilt_name, axis, degrees in TILTS:
                    placed = place_board(camera, board, aim, factor * typical, _rotation(axis, degrees))
                    if placed is None:
                        continue
                    R, t, pixels = placed
                    worst = worst_uncertainty(obs, camera, rvecs, tvecs, distance, sigma_px, [(board, pixels, R, t)],
                                              blocks)
                    candidates.append({"cell": (col, row), "region": region_name(col, row, cells),
                                       "distance": factor * typical, "tilt": tilt_name, "worst_px": worst,
                                       "gain_px": worst_now - worst, "gain_fraction": (worst_now - worst) / worst_now,
                                       "pixels": pixels, "R": R, "t": t})
    candidates.sort(key=lambda c: c["worst_px"])
    suggestions, seen = [], set()
    for c in candidates:
        if c["cell"] not in seen:
            suggestions.append({**c, "outline": board_outline_pixels(camera, board, c["R"], c["t"])})
            seen.add(c["cell"])
        if len(suggestions) == top:
            break
    tilts = view_tilts(rvecs)
    return {"distance": distance, "sigma_px": sigma_px, "worst_px": worst_now,
            "empty_cells": coverage(obs, cells)["empty_cells"], "cells": tuple(cells), "tilts": tilts,
            "missing_tilts": missing_tilts(tilts), "suggestions": suggestions, "board": board,
            "undetermined": base["undetermined"]}


def missing_tilts(tilts, threshold_deg: float = 20.0) -> list[str]:
    """Which of the four tilts (beyond ± ``threshold_deg`` about the camera's x or y axis) no view has."""
    out = []
    for axis, name in enumerate(("x (horizontal)", "y (vertical)")):
        for sign in (1, -1):
            if not np.any(sign * tilts[:, axis] > threshold_deg):
                out.append(f"no view rotated beyond {'+' if sign > 0 else '-'}{threshold_deg:g}° about {name}")
    return out


def region_name(col: int, row: int, cells=(6, 4)) -> str:
    """'bottom-left' style name of a cell of the coverage grid."""
    vertical = "top" if row < cells[1] / 3 else ("bottom" if row >= cells[1] * 2 / 3 else "middle")
    horizontal = "left" if col < cells[0] / 3 else ("right" if col >= cells[0] * 2 / 3 else "centre")
    return f"{vertical}-{horizontal}" if (vertical, horizontal) != ("middle", "centre") else "centre"


def format_advice(advice: dict) -> str:
    """The lines ``uwcalib advise`` prints."""
    d = advice["distance"]
    where = "infinity" if np.isinf(d) else f"distance {d:.4g}"
    lines = [f"worst 1-sigma projection uncertainty now: {advice['worst_px']:.3g} px (worst direction, over the image, "
             f"at {where}; corner noise sigma {advice['sigma_px']:.3g} px)"]
    if advice.get("undetermined"):
        lines.append(undetermined_note(advice["undetermined"]))
    cols, rows = advice["cells"]
    if advice["empty_cells"]:
        names = ", ".join(f"({c},{r}) {region_name(c, r, advice['cells'])}" for c, r in advice["empty_cells"])
        lines.append(f"empty cells of the {cols}x{rows} coverage grid (col,row): {names}")
    else:
        lines.append(f"every cell of the {cols}x{rows} coverage grid holds corners")
    lines.extend(advice["missing_tilts"] or ["tilts: views tilted both ways about both axes"])
    lines.append("suggested next views (one each; predicted worst 1-sigma after adding it alone):")
    for i, s in enumerate(advice["suggestions"], 1):
        lines.append(f"  {i}. board centred towards cell ({s['cell'][0]},{s['cell'][1]}) {s['region']}, distance "
                     f"{s['distance']:.4g}, {s['tilt']}: worst 1-sigma {s['worst_px']:.3g} px "
                     f"(gain {s['gain_px']:.3g} px, {100 * s['gain_fraction']:.0f} %)")
    return "\n".join(lines)
