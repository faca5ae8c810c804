"""Chessboard corner detection from image files, with validation and an on-disk cache.

Detectors (``detector=``):

- ``classic`` — ``cv2.findChessboardCorners`` (adaptive threshold, normalised image) refined with
  ``cv2.cornerSubPix``;
- ``sb`` — ``cv2.findChessboardCornersSB`` (exhaustive, accuracy);
- ``auto`` — classic, then classic on a CLAHE-enhanced image (hazy, low-contrast underwater
  pictures), then SB, then SB on the enhanced image; the first acceptable detection wins. A
  classic detection is accepted as found (its quad-linking either finds the whole board or
  nothing); an SB detection only when it passes :func:`validate_grid`.

Validation (SB candidates in ``auto``). A chessboard inner corner is an X-junction: the patch around it is
point-symmetric, so it correlates strongly with its own 180° rotation, whatever the perspective.
A grid placed partly on the board's outer border (a failure of SB on boards mounted on a dark
panel, seen on the underwater dome-port set, where such grids sit ~24 px off) has T- or
L-junctions along a whole row or column; :func:`validate_grid` rejects those.

Each image gets an :class:`~uwcalib.observations.ImageRecord` (found / not found / unreadable /
wrong size); none is dropped silently. Results are cached per image content and settings, so a
re-run with the same images does not detect again.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .errors import InputError
from .observations import ImageRecord, Observations

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
DETECTORS = ("auto", "classic", "sb")
#: a corner whose patch correlates with its 180° rotation below this is not an X-junction
XCORNER_MIN_SCORE = 0.5
_CACHE_VERSION = "3"


def parse_pattern(text: str) -> tuple[int, int]:
    """``"9x6"`` → ``(9, 6)`` inner corners (cols, rows); both at least 2 and not both 2."""
    parts = str(text).lower().split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise InputError(f"--pattern {text!r}: expected COLSxROWS inner corners, e.g. 9x6") from None
    if cols < 2 or rows < 2:
        raise InputError(f"--pattern {text!r}: a board needs at least 2x2 inner corners")
    return cols, rows


def check_pattern(pattern: Sequence[int]) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in pattern)
    except (TypeError, ValueError):
        raise InputError(f"pattern {pattern!r}: expected (cols, rows) inner corners") from None
    if cols < 2 or rows < 2:
        raise InputError(f"pattern {cols}x{rows}: a board needs at least 2x2 inner corners")
    return cols, rows


def check_square(square: float, name: str = "square size") -> float:
    try:
        value = float(square)
    except (TypeError, ValueError):
        raise InputError(f"{name} {square!r} is not a number") from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} {square:g}: must be a positive number")
    return value


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """Inner-corner positions in the board frame, (cols*rows, 3), row by row as OpenCV orders them."""
    cols, rows = pattern
    grid = np.zeros((rows * cols, 3))
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return grid


def list_images(images: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Path]:
    """A folder (its image files, sorted by name) or an explicit list of files."""
    if isinstance(images, (str, os.PathLike)):
        folder = Path(images)
        if not folder.exists():
            raise InputError(f"{folder}: no such file or folder")
        if folder.is_file():
            return [folder]
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file())
        if not files:
            raise InputError(f"{folder}: no images ({', '.join(IMAGE_EXTENSIONS)}) in this folder")
        return files
    files = [Path(p) for p in images]
    if not files:
        raise InputError("no image files given")
    for p in files:
        if not p.is_file():
            raise InputError(f"{p}: no such file")
    return files


def _clahe(gray: np.ndarray) -> np.ndarray:
    import cv2

    tiles = max(2, min(gray.shape) // 128)
    return cv2.createCLAHE(clipLimit=3.0, tileGridSize=(tiles, tiles)).apply(gray)


def xcorner_scores(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Correlation of each corner's patch with its own 180° rotation, (N,).

    An X-junction is point-symmetric under any local affine distortion, so it scores near +1; a
    point on a straight edge scores near −1, a T- or L-junction near 0. corners: (N, 2) pixels;
    each patch's radius is 0.3 × the distance to that corner's nearest neighbour (3–15 px).
    """
    import cv2

    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    gaps = np.linalg.norm(corners[:, None] - corners[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    radii = np.clip(np.round(0.3 * gaps.min(axis=1)), 3, 15).astype(int)
    gray32 = gray.astype(np.float32)
    scores = np.empty(len(corners))
    for i, ((x, y), radius) in enumerate(zip(corners, radii)):
        side = 2 * int(radius) + 1
        patch = cv2.getRectSubPix(gray32, (side, side), (float(x), float(y))).astype(np.float64)
        patch -= patch.mean()
        turned = patch[::-1, ::-1]
        denom = np.sqrt((patch * patch).sum() * (turned * turned).sum())
        scores[i] = (patch * turned).sum() / denom if denom > 0 else 0.0
    return scores


def validate_grid(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> str:
    """Why a detected grid is not a real set of inner corners, or ``""`` when it is.

    Rejects a grid in which more than half of any grid row or column, or more than a quarter of
    all corners, are not X-junctions (:func:`xcorner_scores` below ``XCORNER_MIN_SCORE``): the
    signature of a grid shifted onto the board's border. Isolated poor corners (glare, a lens
    border) are tolerated.
    """
    cols, rows = pattern
    bad = (xcorner_scores(gray, corners) < XCORNER_MIN_SCORE).reshape(rows, cols)
    worst_row, worst_col = bad.mean(axis=1).max(), bad.mean(axis=0).max()
    if worst_row > 0.5 or worst_col > 0.5 or bad.mean() > 0.25:
        return (
            f"{int(bad.sum())}/{bad.size} corners are not X-junctions "
            f"(worst row {worst_row:.0%}, worst column {worst_col:.0%})"
        )
    return ""


def _refine(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    import cv2

    pts = corners.reshape(-1, 1, 2).astype(np.float32)
    gaps = np.linalg.norm(pts[:, 0, None] - pts[None, :, 0], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    half = int(np.clip(round(0.4 * float(np.median(gaps.min(axis=1)))), 3, 11))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    return cv2.cornerSubPix(gray, pts, (half, half), (-1, -1), criteria).reshape(-1, 2)


def _find_classic(gray, pattern):
    import cv2

    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray, pattern, flags)
    return corners.reshape(-1, 2) if ok else None


def _find_sb(gray, pattern):
    import cv2

    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags)
    return corners.reshape(-1, 2) if ok else None


def detect_corners(gray: np.ndarray, pattern: tuple[int, int], detector: str = "auto"):
    """Find the inner corners in one grayscale image.

    Returns ``(corners (N, 2) float64 or None, method, detail)``; ``method`` names the step that
    succeeded, ``detail`` why candidates were rejected.
    """
    if detector not in DETECTORS:
        raise InputError(f"detector {detector!r}: choose one of {', '.join(DETECTORS)}")
    steps = {
        "classic": [("classic", _find_classic, False)],
        "sb": [("sb", _find_sb, False)],
        "auto": [
            ("classic", _find_classic, False),
            ("classic+clahe", _find_classic, True),
            ("sb", _find_sb, False),
            ("sb+clahe", _find_sb, True),
        ],
    }[detector]
    rejected = []
    enhanced = None
    for method, finder, use_clahe in steps:
        if use_clahe and enhanced is None:
            enhanced = _clahe(gray)
        corners = finder(enhanced if use_clahe else gray, pattern)
        if corners is None:
            continue
        if finder is _find_classic:
            corners = _refine(gray, corners)
        if detector == "auto" and finder is _find_sb:
            why = validate_grid(gray, corners, pattern)
            if why:
                rejected.append(f"{method} rejected: {why}")
                continue
        return corners.astype(np.float64), method, "; ".join(rejected)
    return None, "", "; ".join(rejected)


def board_sharpness(gray: np.ndarray, pattern: tuple[int, int], corners: np.ndarray) -> float:
    """Average edge width (px) of the board's squares, ``cv2.estimateChessboardSharpness``."""
    import cv2

    try:
        values, _ = cv2.estimateChessboardSharpness(gray, pattern, corners.reshape(-1, 1, 2).astype(np.float32))
    except cv2.error:
        return float("nan")
    return float(values[0])


def _cache_key(data: bytes, pattern, detector: str) -> str:
    import cv2

    h = hashlib.sha256(data)
    h.update(f"|{pattern[0]}x{pattern[1]}|{detector}|{_CACHE_VERSION}|{cv2.__version__}".encode())
    return h.hexdigest()[:32]


def _warn(message: str, quiet: bool) -> None:
    if not quiet:
        print(f"uwcalib: {message}", file=sys.stderr)


def detect(
    images,
    pattern: tuple[int, int] | str = (9, 6),
    square: float = 1.0,
    *,
    detector: str = "auto",
    cache_dir: str | os.PathLike | None = None,
    quiet: bool = False,
) -> Observations:
    """Detect a ``cols x rows`` inner-corner chessboard in a folder or list of images.

    pattern: ``(cols, rows)`` inner corners, or ``"9x6"``. square: square side, in the unit the
    calibration should use for translations. cache_dir: folder for per-image detection results
    (created if needed); ``None`` disables caching. The per-image report is printed on stderr
    (unless ``quiet``) and kept in ``Observations.report``.

    Raises :class:`InputError` when no image exists, or when the board is found in none.
    """
    import cv2

    pattern = parse_pattern(pattern) if isinstance(pattern, str) else check_pattern(pattern)
    square = check_square(square)
    if detector not in DETECTORS:
        raise InputError(f"--detector {detector!r}: choose one of {', '.join(DETECTORS)}")
    files = list_images(images)
    cache = Path(cache_dir) if cache_dir is not None else None
    template = board_points(pattern, square)

    records: list[ImageRecord] = []
    object_points, image_points, names = [], [], []
    image_size: tuple[int, int] | None = None
    for path in files:
        data = path.read_bytes()
        gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE) if data else None
        if gray is None or gray.size == 0:
            records.append(ImageRecord(path.name, "unreadable", detail="not a readable image"))
            _warn(f"{path}: unreadable or corrupt image, skipped", quiet)
            continue
        size = (gray.shape[1], gray.shape[0])
        if image_size is None:
            image_size = size
        elif size != image_size:
            records.append(ImageRecord(path.name, "wrong size", detail=f"{size[0]}x{size[1]}"))
            _warn(f"{path}: {size[0]}x{size[1]} differs from {image_size[0]}x{image_size[1]}, skipped", quiet)
            continue
        corners, method, detail, sharpness = _cached_detection(cache, data, gray, pattern, detector)
        if corners is None:
            records.append(ImageRecord(path.name, "not found", detail=detail))
            continue
        records.append(ImageRecord(path.name, "found", method=method, detail=detail, sharpness=sharpness))
        object_points.append(template.copy())
        image_points.append(corners)
        names.append(path.name)

    if not quiet:
        for rec in records:
            extra = f" ({rec.method})" if rec.method else ""
            print(f"  {rec.name}: {rec.status}{extra}", file=sys.stderr)
    where = str(images) if isinstance(images, (str, os.PathLike)) else f"{files[0].parent}/*"
    if image_size is None:
        raise InputError(f"{where}: none of the {len(files)} image(s) could be read")
    if not image_points:
        raise InputError(
            f"{where}: no {pattern[0]}x{pattern[1]} chessboard found in any of {len(files)} image(s)"
            " (check --pattern: inner corners, cols x rows)"
        )
    return Observations(object_points, image_points, image_size, names, records)


def _detect_and_measure(gray, pattern, detector):
    corners, method, detail = detect_corners(gray, pattern, detector)
    sharpness = board_sharpness(gray, pattern, corners) if corners is not None else float("nan")
    return corners, method, detail, sharpness


def _cached_detection(cache: Path | None, data: bytes, gray, pattern, detector):
    """(corners or None, method, detail, sharpness), from the cache when it has this image."""
    if cache is None:
        return _detect_and_measure(gray, pattern, detector)
    entry = cache / f"{_cache_key(data, pattern, detector)}.npz"
    if entry.is_file():
        try:
            with np.load(entry, allow_pickle=False) as z:
                corners = z["corners"] if bool(z["found"]) else None
                return corners, str(z["method"]), str(z["detail"]), float(z["sharpness"])
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache entry is recomputed
    corners, method, detail, sharpness = _detect_and_measure(gray, pattern, detector)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = entry.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez(
        tmp,
        found=corners is not None,
        corners=corners if corners is not None else np.zeros((0, 2)),
        method=method,
        detail=detail,
        sharpness=sharpness,
    )
    os.replace(tmp, entry)
    return corners, method, detail, sharpness
