"""``--pattern auto``: a chessboard's inner-corner count found from the images.

1. **Candidates.** On a few images spread over the set, ``cv2.findChessboardCornersSBWithMeta``
   is asked for a 3 × 3 grid with ``CALIB_CB_LARGER``: it returns the largest grid it can grow,
   whose size is a candidate. SB's grids are not the answer on their own: they stop short where
   the board is foreshortened or blurred, and run one row or column onto a board's border where
   the board sits on a dark panel. So every size found, and the sizes one row and / or one
   column smaller, are candidates.
2. **Confirmation.** Each candidate, most corners first, is looked for with the classic detector
   (``cv2.findChessboardCorners``, which links the board's quads: it finds a grid of exactly the
   size asked, or nothing, and a grid larger than the board never). The first candidate found in
   at least :data:`MIN_CONFIRMED_FRACTION` of the images (and two of them) is the board: the
   largest grid consistent across views.

Images that show ArUco markers (a ChArUco board: its chessboard corners between the markers would
otherwise be counted as a small grid) are refused with what to give instead (:func:`marker_family`).

The size is given larger side first (``9x6``, not ``6x9``): a board seen turned by 90° is the same
board, and OpenCV finds it either way.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..core.errors import InputError

#: images looked at for the size (spread over the set)
SAMPLE_IMAGES = 8
#: a candidate must be confirmed in at least this fraction of the sampled images where any board was seen
MIN_CONFIRMED_FRACTION = 0.3
#: images are searched at most this wide (the count does not need full resolution)
SEARCH_WIDTH = 1000


def _shrink(gray: np.ndarray) -> np.ndarray:
    import cv2

    scale = SEARCH_WIDTH / gray.shape[1]
    if scale >= 1.0:
        return gray
    return cv2.resize(gray, (SEARCH_WIDTH, int(round(gray.shape[0] * scale))), interpolation=cv2.INTER_AREA)


def sb_grid_size(gray: np.ndarray) -> tuple[int, int] | None:
    """The (larger, smaller) side, in inner corners, of the largest grid SB grows in ``gray``."""
    import cv2

    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_LARGER
    try:
        ok, _corners, meta = cv2.findChessboardCornersSBWithMeta(gray, (3, 3), flags)
    except cv2.error:
        return None
    if not ok or meta is None:
        return None
    rows, cols = meta.shape[:2]
    return max(cols, rows), min(cols, rows)


def _classic(gray: np.ndarray, pattern: tuple[int, int]) -> bool:
    import cv2

    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    try:
        return bool(cv2.findChessboardCorners(gray, pattern, flags)[0])
    except cv2.error:
        return False


#: the dictionary families looked for in a chessboard's images (each holds the smaller ones:
#: DICT_5X5_1000 begins with DICT_5X5_50/100/250's markers)
MARKER_FAMILIES = ("DICT_4X4_1000", "DICT_5X5_1000", "DICT_6X6_1000", "DICT_7X7_1000", "DICT_ARUCO_ORIGINAL",
                   "DICT_APRILTAG_36h11")
#: an image showing this many markers of one family shows a marker board, not a chessboard
MIN_MARKERS = 4


def marker_family(grays: Sequence[np.ndarray]) -> str | None:
    """The ArUco dictionary family of which the first two images show the most markers, at least
    :data:`MIN_MARKERS` in one image (a ChArUco board's images given to ``--pattern auto``), or None.
    (A marker of one family is now and then read as one of another: the most markers decide.)"""
    import cv2

    best, most = None, MIN_MARKERS - 1
    for family in MARKER_FAMILIES:
        detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, family)))
        count = max(len(ids) if ids is not None else 0 for ids in (detector.detectMarkers(g)[1] for g in grays[:2]))
        if count > most:
            best, most = family, count
    return best


def find_pattern(grays: Sequence[np.ndarray]) -> tuple[tuple[int, int] | None, dict]:
    """``(pattern or None, evidence)`` from grayscale images (a few are enough; see the module
    doc). evidence: ``sb_sizes`` the grid SB grew per image, ``confirmed`` {candidate: images where the
    classic detector found it}, ``images`` how many were looked at. Two boards (a smaller one found
    whole where the larger is not) are an InputError naming both."""
    grays = [_shrink(g) for g in grays]
    family = marker_family(grays)
    if family is not None:
        raise InputError(f"pattern auto: the images show ArUco markers ({family.rsplit('_', 1)[0]} family), a ChArUco "
                         "board: give --board charuco --squares COLSxROWS --square S --marker M --dictionary D, "
                         "or --board board.yaml", param="pattern")
    sb_sizes = [sb_grid_size(g) for g in grays]
    seen = [s for s in sb_sizes if s is not None]
    evidence = {"images": len(grays), "sb_sizes": sb_sizes, "confirmed": {}}
    if not seen:
        return None, evidence
    needed = max(2, math.ceil(MIN_CONFIRMED_FRACTION * len(seen))) if len(seen) > 1 else 1
    found = _confirmed(grays, sb_sizes, range(len(grays)), needed, evidence)
    if found is not None:  # a board too small for ``found`` found whole in enough other images: two boards
        others = [i for i, s in enumerate(sb_sizes) if s is not None and not _holds(s, found)]
        second = _confirmed(grays, sb_sizes, others, needed, evidence) if len(others) >= needed else None
        if second is not None:
            raise InputError(f"pattern auto: the images show two boards, {found[0]}x{found[1]} in "
                             f"{len(evidence['confirmed'][found])} and {second[0]}x{second[1]} in "
                             f"{len(evidence['confirmed'][second])} of {len(grays)} sampled images: give --pattern, "
                             "and calibrate each board's images apart", param="pattern")
    return found, evidence


def _holds(size: tuple[int, int], pattern: tuple[int, int]) -> bool:
    """Whether a grid SB grew of ``size`` can hold ``pattern`` (either way round)."""
    return max(size) >= pattern[0] and min(size) >= pattern[1]


def _confirmed(grays, sb_sizes, images, needed: int, evidence: dict):
    """The largest candidate pattern (SB's grid, or one corner fewer per side) of ``images`` that
    the classic detector finds in at least ``needed`` of them, or None; each tried candidate's hits
    go into ``evidence["confirmed"]``."""
    from ..core.targets import MAX_PATTERN_SIDE, MIN_PATTERN_SIDE

    candidates = set()
    for i in images:
        if sb_sizes[i] is None:
            continue
        cols, rows = sb_sizes[i]
        for dc in (0, 1):
            for dr in (0, 1):
                c, r = cols - dc, rows - dr
                if MIN_PATTERN_SIDE <= min(c, r) and max(c, r) <= MAX_PATTERN_SIDE:
                    candidates.add((max(c, r), min(c, r)))
    for pattern in sorted(candidates, key=lambda p: (p[0] * p[1], p), reverse=True):
        hits = [i for i in images if sb_sizes[i] is not None and _classic(grays[i], pattern)]
        evidence["confirmed"][pattern] = hits
        if len(hits) >= needed:
            return pattern
    return None


def sample_evenly(items: Sequence, k: int = SAMPLE_IMAGES) -> list:
    """At most ``k`` items spread evenly over ``items`` (the first and last included)."""
    if len(items) <= k:
        return list(items)
    return [items[i] for i in np.unique(np.linspace(0, len(items) - 1, k).round().astype(int))]


def pattern_of_images(files, where: str) -> tuple[int, int]:
    """``--pattern auto`` for image files: the pattern, or an :class:`InputError` naming ``where``."""
    from .images import read_image

    grays = [g for g in (read_image(p)[0] for p in sample_evenly(list(files))) if g is not None]
    pattern, evidence = find_pattern(grays)
    if pattern is None:
        raise InputError(f"{where}: --pattern auto found no chessboard in {evidence['images']} sampled image(s)"
                         " (give --pattern COLSxROWS, or --board for a ChArUco board)")
    return pattern
