"""Is the board larger than the pattern given? A chessboard found with ``--pattern`` is grown a
row or column at a time while the next row of X-junctions is there (:func:`larger_pattern`), so
a 9x6 pattern given for a 10x7 board is named instead of calibrated on a part of the board."""

from __future__ import annotations

import numpy as np

from .images import XCORNER_MIN_SCORE, xcorner_scores


#: the most inner corners the check grows a pattern by, per side
_BOARD_CHECK_STEPS = 40


def _side_scores(gray: np.ndarray, grid: np.ndarray, side: str):
    """Extrapolate ``grid`` (rows, cols, 2) one step beyond ``side``; (points (n, 2), their
    X-junction scores) after snapping them with cornerSubPix, or None when they leave the image."""

    if side == "right":
        edge, inner = grid[:, -1], grid[:, -2]
    elif side == "left":
        edge, inner = grid[:, 0], grid[:, 1]
    elif side == "bottom":
        edge, inner = grid[-1], grid[-2]
    else:
        edge, inner = grid[0], grid[1]
    step = edge - inner
    predicted = edge + step
    spacing = float(np.median(np.linalg.norm(step, axis=1)))
    height, width = gray.shape[:2]
    margin = max(4.0, 0.5 * spacing)
    if spacing < 4 or (predicted < margin).any() or (predicted[:, 0] > width - 1 - margin).any() \
            or (predicted[:, 1] > height - 1 - margin).any():
        return None
    snapped = _snap(gray, predicted, spacing)
    moved = np.linalg.norm(snapped - predicted, axis=1)
    scores = xcorner_scores(gray, np.vstack([snapped, grid.reshape(-1, 2)]))[: len(snapped)]
    scores[moved > 0.35 * spacing] = -1.0  # nothing there to snap to
    return snapped, scores


def _snap(gray: np.ndarray, points: np.ndarray, spacing: float) -> np.ndarray:
    import cv2

    half = int(np.clip(round(0.3 * spacing), 2, 11))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)
    return cv2.cornerSubPix(gray, np.asarray(points, np.float32).reshape(-1, 1, 2), (half, half), (-1, -1),
                            criteria).reshape(-1, 2).astype(np.float64)


def _repair_grid(gray: np.ndarray, grid: np.ndarray):
    """(grid, X-junction mask): corners that are not X-junctions re-placed on the lattice of the
    good ones (a homography of the grid indices) and snapped, kept where that makes them X-junctions."""
    import cv2

    rows, cols = grid.shape[:2]
    flat = grid.reshape(-1, 2).copy()
    good = xcorner_scores(gray, flat) >= XCORNER_MIN_SCORE
    if good.all() or good.sum() < max(6, good.size // 2):
        return grid, good.reshape(rows, cols)
    index = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64)  # (col, row), row-major
    H, _ = cv2.findHomography(index[good], flat[good], 0)
    if H is None:
        return grid, good.reshape(rows, cols)
    predicted = cv2.perspectiveTransform(index[~good].reshape(-1, 1, 2), H).reshape(-1, 2)
    step = np.diff(grid, axis=1).reshape(-1, 2)
    spacing = float(np.median(np.linalg.norm(step, axis=1)))
    height, width = gray.shape[:2]
    inside = (predicted > 2).all(axis=1) & (predicted[:, 0] < width - 3) & (predicted[:, 1] < height - 3)
    if inside.any() and spacing >= 4:
        bad = np.flatnonzero(~good)[inside]
        snapped = _snap(gray, predicted[inside], spacing)
        trial = flat.copy()
        trial[bad] = snapped
        now = xcorner_scores(gray, trial)[bad] >= XCORNER_MIN_SCORE
        flat[bad[now]] = snapped[now]
        good[bad[now]] = True
    return flat.reshape(rows, cols, 2), good.reshape(rows, cols)


def larger_pattern(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> tuple[int, int] | None:
    """The board's size in inner corners when it is larger than ``pattern``, else ``None``.

    Outer rows and columns of the found grid that are mostly not X-junctions are trimmed first
    (SB can run a sub-grid onto the board's border). Then each side is extrapolated one corner at a time while the new row or
    column is made of X-junctions (:func:`xcorner_scores`, at least 75 % of it above
    ``XCORNER_MIN_SCORE``): past the last inner corner of a board there are only L- and
    T-junctions (the board's edge), so a grid that continues is a sub-grid of a larger board.
    (Asking ``cv2.findChessboardCorners`` / SB for a grid one larger was tried and rejected: both
    return grids larger than the real board on the OpenCV and underwater sets.)
    """
    cols, rows = pattern
    grid = np.asarray(corners, float).reshape(rows, cols, 2)
    gray = np.ascontiguousarray(gray)
    # a sub-grid found by SB may be bent off the lattice or run onto the board's border: move
    # its non-X-junction corners to the lattice of the good ones, then trim outer rows / columns
    # that are still mostly not X-junctions, before extrapolating
    grid, good = _repair_grid(gray, grid)
    while min(good.shape) > 2:
        fractions = {"top": good[0].mean(), "bottom": good[-1].mean(), "left": good[:, 0].mean(),
                     "right": good[:, -1].mean()}
        side = min(fractions, key=fractions.get)
        if fractions[side] >= 0.5:
            break
        cut = {"top": (slice(1, None), slice(None)), "bottom": (slice(None, -1), slice(None)),
               "left": (slice(None), slice(1, None)), "right": (slice(None), slice(None, -1))}[side]
        grid, good = grid[cut], good[cut]
    trimmed = grid.shape[:2]
    for side in ("right", "left", "bottom", "top"):
        for _ in range(_BOARD_CHECK_STEPS):
            found = _side_scores(gray, grid, side)
            if found is None or (found[1] >= XCORNER_MIN_SCORE).mean() < 0.75:
                break
            new = found[0]
            if side == "right":
                grid = np.concatenate([grid, new[:, None]], axis=1)
            elif side == "left":
                grid = np.concatenate([new[:, None], grid], axis=1)
            elif side == "bottom":
                grid = np.concatenate([grid, new[None]], axis=0)
            else:
                grid = np.concatenate([new[None], grid], axis=0)
    if grid.shape[:2] == trimmed:  # nothing beyond the grid that was found (or kept)
        return None
    size = (grid.shape[1], grid.shape[0])
    if (size[0] <= cols and size[1] <= rows) or (max(size) <= max(pattern) and min(size) <= min(pattern)):
        return None  # no larger, either way round (SB may give the grid transposed: 6x8 for an 8x6)
    if (size[0] > size[1]) != (cols > rows) and size[0] != size[1] and cols != rows:
        size = (size[1], size[0])  # name it in the orientation the pattern was given in
    return size


def _classic_finds(gray: np.ndarray, pattern: tuple[int, int]) -> bool:
    import cv2

    try:
        return bool(cv2.findChessboardCorners(gray, pattern, cv2.CALIB_CB_ADAPTIVE_THRESH
                                              | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK)[0])
    except cv2.error:
        return False
