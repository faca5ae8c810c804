"""ChArUco corners in one image: OpenCV's detector, then uwcalib's X-junction refinement.

The markers are looked for in the image, and where that does not give every corner, in its
CLAHE-enhanced version too (hazy water; as the chessboard detector's ``auto`` does); the one with
more corners is kept.

``cv2.aruco.CharucoDetector`` finds the ArUco markers, identifies the board from their ids and
interpolates the chessboard corners between them (any part of the board: the view may be
occluded or leave the frame). Each corner's id gives its place on the grid, which is what
:func:`uwcalib.corners.refine_partial` needs to refine it like a chessboard corner, with a fit disc
that stays clear of the markers (:func:`clear_radius`).
"""

from __future__ import annotations

import numpy as np

from .corners import MIN_PARTIAL_CORNERS, local_grid_steps, refine_partial
from .targets import Charuco

#: a view needs at least this many ChArUco corners to be used (a pose has 6 unknowns)
MIN_CORNERS = max(6, MIN_PARTIAL_CORNERS)


def clear_radius(target: Charuco) -> float:
    """The radius around an inner corner, × the square, free of marker pixels: the marker sits
    (square − marker)/2 inside each white square, so its nearest point is √2 times that away."""
    return float(min(0.5, np.sqrt(2.0) * (target.square - target.marker) / 2.0 / target.square))


def detector_for(target: Charuco):
    """A ``cv2.aruco.CharucoDetector`` for the board (markers refined with the board's layout)."""
    import cv2

    params = cv2.aruco.CharucoParameters()
    params.tryRefineMarkers = True
    return cv2.aruco.CharucoDetector(target.opencv_board(), params)


def find_charuco(gray: np.ndarray, target: Charuco, detector=None):
    """``(corners (M, 2) px or None, ids (M,) int or None, detail)`` of one grayscale image; the
    corners refined (:func:`refine_partial`) — with their 1-σ ``sigma`` (M,) px as a 4th item."""
    from .detection import _clahe

    detector = detector_for(target) if detector is None else detector
    corners, ids, _marker_corners, marker_ids = detector.detectBoard(gray)
    if ids is None or len(ids) < target.inner_corners[0] * target.inner_corners[1]:
        # hazy, low-contrast water: the markers on a CLAHE-enhanced image, where that finds more corners
        enhanced = detector.detectBoard(_clahe(gray))
        if enhanced[1] is not None and (ids is None or len(enhanced[1]) > len(ids)):
            corners, ids, _marker_corners, marker_ids = enhanced
    n_markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) < MIN_CORNERS:
        found = 0 if ids is None else len(ids)
        detail = (f"{n_markers} markers, {found} corners (needs {MIN_CORNERS})" if n_markers
                  else f"no {target.dictionary} markers")
        return None, None, detail, None
    ids = np.asarray(ids, dtype=np.int64).ravel()
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    order = np.argsort(ids)
    ids, corners = ids[order], corners[order]
    cols = target.inner_corners[0]
    grid_index = np.column_stack([ids % cols, ids // cols])
    if min(np.ptp(grid_index, axis=0)) == 0 or _on_one_line(grid_index):
        return None, None, f"{n_markers} markers, {len(ids)} corners on one line of the board", None
    clear = clear_radius(target)
    refined, sigma = refine_partial(gray, corners, grid_index, clear)
    # a view may show any part of the board, so a doubtful corner is dropped, not kept: one whose
    # fit leaves it uncertain (a far or steeply foreshortened board, where markers crowd the fit
    # disc), then one off the grid of its neighbours
    certain = sigma <= MAX_CORNER_SIGMA_PX
    keep = certain.copy()
    if certain.sum() >= MIN_CORNERS and not _on_one_line(grid_index[certain]):
        keep[certain] = grid_consistent(refined[certain], grid_index[certain])
    detail = f"{n_markers} markers, {int(keep.sum())} corners"
    if not certain.all():
        detail += f"; {int((~certain).sum())} with sigma > {MAX_CORNER_SIGMA_PX:g} px dropped"
    if (certain & ~keep).any():
        detail += f"; {int((certain & ~keep).sum())} off the grid of their neighbours dropped"
    if keep.sum() < MIN_CORNERS or _on_one_line(grid_index[keep]):
        return None, None, detail + " (too few, or on one line)", None
    return refined[keep], ids[keep], detail, sigma[keep]


def _on_one_line(grid_index: np.ndarray) -> bool:
    """Whether the grid positions (N, 2) are collinear (no homography, no pose from them)."""
    centred = grid_index - grid_index.mean(axis=0)
    return bool(np.linalg.svd(centred.astype(float), compute_uv=False)[-1] < 1e-9)


#: ChArUco corners whose 1-σ (from the X-junction fit) is above this are dropped
MAX_CORNER_SIGMA_PX = 0.5
#: a refined corner farther than this (px) from where its neighbours put it, and than
#: OFF_GRID_FACTOR × the view's median such distance, is dropped
OFF_GRID_MIN_PX = 0.3
OFF_GRID_FACTOR = 5.0


def grid_consistent(corners: np.ndarray, grid_index: np.ndarray) -> np.ndarray:
    """(N,) bool: the corners that agree with the grid of their neighbours. The worst one is
    dropped while it lies more than max(OFF_GRID_MIN_PX, OFF_GRID_FACTOR × the median) from the
    prediction of the others' local homography (:func:`uwcalib.corners.local_grid_steps`): a fit
    pulled onto a marker's edge on a steeply foreshortened board, or a corner beside an occluder."""
    from .corners import local_grid_steps

    keep = np.ones(len(corners), bool)
    while MIN_CORNERS < keep.sum():
        idx = np.flatnonzero(keep)
        if _on_one_line(grid_index[idx]):
            break
        miss = np.linalg.norm(corners[idx] - local_grid_steps(corners[idx], grid_index[idx])["predicted"], axis=1)
        worst = int(np.argmax(miss))
        if miss[worst] <= max(OFF_GRID_MIN_PX, OFF_GRID_FACTOR * float(np.median(miss))):
            break
        keep[idx[worst]] = False
    return keep
