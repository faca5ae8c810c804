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
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..core.errors import InputError
from ..core.threads import blas_on_one_thread
from ..core.observations import ImageRecord
from ..core.targets import Charuco, Chessboard, Target, board_points
from ..core.targets import MAX_PATTERN_SIDE, MIN_PATTERN_SIDE, check_pattern, check_square, parse_pattern  # moved; still importable from here

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
DETECTORS = ("auto", "classic", "sb")
#: a corner whose patch correlates with its 180° rotation below this is not an X-junction
XCORNER_MIN_SCORE = 0.5
_CACHE_VERSION = "7"  # 4: X-junction model refinement (uwcalib.corners), per-corner sigma; 6: targets, ids; 7: faster fit


def list_images(images: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Path]:
    """A folder (its image files, sorted by name) or an explicit list of files."""
    if isinstance(images, (str, os.PathLike)):
        folder = Path(images)
        if not folder.exists():
            raise InputError(f"{folder}: no such file or folder")
        if folder.is_file():
            return [folder]
        if not folder.is_dir():
            raise InputError(f"{folder}: not a regular file or folder (a FIFO or device?)")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file())
        if not files:
            raise InputError(f"{folder}: no images ({', '.join(IMAGE_EXTENSIONS)}) in this folder")
        return files
    try:
        files = [Path(p) for p in images]
    except TypeError:
        raise InputError(f"images {images!r}: give a folder, an image file or a list of image files") from None
    if not files:
        raise InputError("no image files given")
    for p in files:
        if not p.is_file():
            raise InputError(f"{p}: no such file" if not p.exists() else f"{p}: not a regular file")
        if is_video(p):
            raise InputError(f"{p}: a video among image files; give a video on its own")
    return files


#: images with more pixels than this are skipped before decoding (their header is read first);
#: ``UWCALIB_MAX_IMAGE_PIXELS`` overrides it
MAX_IMAGE_PIXELS = 64_000_000
#: image files larger than this are skipped unread; ``UWCALIB_MAX_IMAGE_BYTES`` overrides it
MAX_IMAGE_BYTES = 256 * 1024 * 1024


def _limit(name: str, default: int) -> int:
    """The limit the environment variable ``name`` sets (a whole number ≥ 1), else ``default``; a
    value that is not one is refused (a typo must not leave the default in place silently)."""
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"{name}={text!r}: a whole number (the limit), or unset for {default}") from None
    if value < 1:
        raise InputError(f"{name}={text!r}: at least 1 (or unset for {default})")
    return value


def image_header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from an image file's header, without decoding its pixels (EXIF rotations
    applied, as ``cv2.imdecode`` applies them); ``None`` when the header is not understood.
    Pillow reads the headers of the formats it knows; the three others OpenCV decodes (Radiance
    HDR, PFM, PAM: text headers) are read here."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    return _text_header_size(data) or _pillow_header_size(data)


def _text_header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the text header of the formats OpenCV decodes and Pillow does not
    read: Radiance HDR (``-Y 480 +X 640`` after the header lines), PFM (``PF`` / ``Pf``, then
    ``640 480``), PAM (``P7``, then ``WIDTH 640`` and ``HEIGHT 480`` lines); None otherwise."""
    import re

    head = data[:4096]
    if head[:2] == b"#?":
        match = re.search(rb"\n\s*\n[-+]([XY]) +(\d+) +[-+]([XY]) +(\d+)", head)
        sizes = {match.group(1): int(match.group(2)), match.group(3): int(match.group(4))} if match else {}
        return (sizes[b"X"], sizes[b"Y"]) if set(sizes) == {b"X", b"Y"} else None
    if head[:2] in (b"PF", b"Pf"):
        match = re.match(rb"P[Ff]\s+(\d+)\s+(\d+)\s", head)
        return (int(match.group(1)), int(match.group(2))) if match else None
    if head[:3].rstrip() == b"P7":
        width, height = (re.search(rb"\n\s*" + key + rb"\s+(\d+)", head) for key in (b"WIDTH", b"HEIGHT"))
        return (int(width.group(1)), int(height.group(1))) if width and height else None
    return None


def _pillow_header_size(data: bytes) -> tuple[int, int] | None:
    import io
    import warnings

    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - matplotlib requires Pillow
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None  # we apply our own limit
            try:
                with Image.open(io.BytesIO(data)) as im:
                    width, height = im.size
                    try:
                        orientation = int(im.getexif().get(0x0112, 1) or 1)
                    except Exception:
                        orientation = 1
            finally:
                Image.MAX_IMAGE_PIXELS = saved
    except Exception:  # any unidentifiable or broken header
        return None
    return (height, width) if orientation in (5, 6, 7, 8) else (width, height)


def read_image(path: Path, flags: int | None = None):
    """``(image or None, bytes, why)``: decode ``path`` unless it is unreadable, larger than
    :data:`MAX_IMAGE_BYTES` or declares more than :data:`MAX_IMAGE_PIXELS` pixels (``why`` says
    which). Never raises for a bad image file."""
    import cv2

    flags = cv2.IMREAD_GRAYSCALE if flags is None else flags
    max_bytes, max_pixels = _limit("UWCALIB_MAX_IMAGE_BYTES", MAX_IMAGE_BYTES), _limit("UWCALIB_MAX_IMAGE_PIXELS", MAX_IMAGE_PIXELS)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            return None, b"", f"file of {size} bytes is above the limit of {max_bytes} (UWCALIB_MAX_IMAGE_BYTES)"
        data = path.read_bytes()
    except OSError as exc:
        return None, b"", f"cannot read ({exc.strerror or exc})"
    if not data:
        return None, data, "empty file"
    header = image_header_size(data)
    if header is None:  # never decoded blind: a 25 MB file can declare gigabytes of pixels
        return None, data, "not a readable image (no image header uwcalib knows: its size cannot be checked)"
    if header[0] * header[1] > max_pixels:
        return None, data, (f"{header[0]}x{header[1]} is above the limit of {max_pixels} pixels "
                            "(UWCALIB_MAX_IMAGE_PIXELS)")
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except (cv2.error, MemoryError):
        image = None
    if image is None or image.size == 0:
        return None, data, "not a readable image"
    if image.shape[0] * image.shape[1] > max_pixels:
        return None, data, f"{image.shape[1]}x{image.shape[0]} is above the limit of {max_pixels} pixels"
    return image, data, ""


def view_names(files: Sequence[Path]) -> list[str]:
    """One unique label per file: its name, or where two share a name, the path relative to the
    files' common folder (``a/left01.jpg``, ``b/left01.jpg``)."""
    base = [p.name for p in files]
    if len(set(base)) == len(base):
        return base
    resolved = [p.resolve() for p in files]
    try:
        root = Path(os.path.commonpath([str(p.parent) for p in resolved]))
    except ValueError:
        root = None
    names = []
    for p, r in zip(files, resolved):
        names.append(p.name if base.count(p.name) == 1 else (str(r.relative_to(root)) if root else str(r)))
    seen: dict[str, int] = {}
    unique = []
    for name in names:  # the same file given twice
        seen[name] = seen.get(name, 0) + 1
        unique.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return unique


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


def _refine_with_sigma(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]):
    """Sub-pixel corners (N, 2) and their 1-σ uncertainty (N,) px per axis: :mod:`uwcalib.corners`."""
    from .corners import refine_corners

    return refine_corners(gray, corners, pattern)


def _refine(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Sub-pixel corners (N, 2) of a (cols, rows) board."""
    return _refine_with_sigma(gray, corners, pattern)[0]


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


@blas_on_one_thread
def detect_corners(gray: np.ndarray, pattern: tuple[int, int], detector: str = "auto", *, with_sigma: bool = False):
    """Find the inner corners in one grayscale image.

    Returns ``(corners (N, 2) float64 or None, method, detail)``; ``method`` names the step that
    succeeded, ``detail`` why candidates were rejected. Whatever the detector, the corners are
    refined by :func:`uwcalib.corners.refine_corners`; ``with_sigma`` appends their 1-σ
    uncertainty (N,) px per axis (or None) to the tuple.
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
        if detector == "auto" and finder is _find_sb:
            why = validate_grid(gray, corners, pattern)
            if why:
                rejected.append(f"{method} rejected: {why}")
                continue
        corners, sigma = _refine_with_sigma(gray, corners, pattern)
        found = (corners.astype(np.float64), method, "; ".join(rejected))
        return found + (sigma,) if with_sigma else found
    return (None, "", "; ".join(rejected)) + ((None,) if with_sigma else ())


def board_sharpness(gray: np.ndarray, pattern: tuple[int, int], corners: np.ndarray) -> float:
    """Average edge width (px) of the board's squares, ``cv2.estimateChessboardSharpness``."""
    import cv2

    try:
        values, _ = cv2.estimateChessboardSharpness(gray, pattern, corners.reshape(-1, 1, 2).astype(np.float32))
    except cv2.error:
        return float("nan")
    return float(values[0])


def default_workers() -> int:
    """Threads for per-image work: one per core this process may use, at most 8."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(8, cores))


def in_order(fn, items, workers: int | None = None):
    """``map(fn, items)`` on a pool of ``workers`` threads (default :func:`default_workers`),
    yielding results in order with at most 2 × workers in flight (so a large set's images are
    not all held at once). OpenCV's detectors and uwcalib's corner kernel release the GIL."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    if workers is None:
        workers = default_workers()
    elif isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f"workers {workers!r}: a whole number of threads, at least 1")
    if workers == 1:
        yield from map(fn, items)
        return
    pending: deque = deque()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) >= 2 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def _cache_key(data: bytes, target: Target, detector: str) -> str:
    import cv2

    h = hashlib.sha256(data)
    h.update(f"|{sorted(target.as_dict().items())}|{detector}|{_CACHE_VERSION}|{cv2.__version__}".encode())
    return h.hexdigest()[:32]


def _warn(message: str, say) -> None:
    """A warning of the detection to ``say`` (a callable taking a line, or None: silent)."""
    if say is not None:
        say(f"uwcalib: {message}")


def reporter(quiet: bool = True, progress=None):
    """Where the detection's report and warnings go: ``progress`` (a callable taking each line)
    when given, else stderr unless ``quiet``; None is silent."""
    if progress is not None:
        return progress
    return None if quiet else (lambda line: print(line, file=sys.stderr))


def resolve_target(pattern, square, board) -> Target:
    """The target to detect: ``board`` (a :class:`~uwcalib.targets.Chessboard` or
    :class:`~uwcalib.targets.Charuco`, a board file, or a description dict) when given, else a
    chessboard of ``pattern`` (``"auto"`` resolved later, from the images) and ``square``."""
    from ..core.targets import load_board, target_from_dict

    if board is not None:
        if isinstance(board, (Chessboard, Charuco)):
            return board
        if isinstance(board, dict):
            return target_from_dict(board)
        return load_board(board)
    square = check_square(square)
    if isinstance(pattern, str) and pattern.strip().lower() == "auto":
        return Chessboard(AUTO_PATTERN, square)
    return Chessboard(parse_pattern(pattern) if isinstance(pattern, str) else check_pattern(pattern), square)


#: the pattern of a chessboard whose size is to be found from the images (``--pattern auto``)
AUTO_PATTERN = (0, 0)


def image_sharpness(gray: np.ndarray, corners: np.ndarray) -> float:
    """Edge width (px) of the board around its corners, for any target (``cv2.estimateChessboardSharpness``
    needs a whole grid): per corner, the gray-level range of the 13 × 13 patch around it over the
    steepest slope in it — a blurred step's 10–90 % rise width (2.56 σ for a Gaussian blur of σ;
    the range over the peak slope is √(2π) σ = 2.51 σ) —, the median over the corners."""
    import cv2

    gray32 = gray.astype(np.float32)
    # the 3x3 Sobel kernel gives 8 × the slope per pixel
    slope = cv2.magnitude(cv2.Sobel(gray32, cv2.CV_32F, 1, 0, ksize=3),
                          cv2.Sobel(gray32, cv2.CV_32F, 0, 1, ksize=3)) / 8.0
    height, width = gray.shape[:2]
    widths = []
    for x, y in np.asarray(corners).reshape(-1, 2):
        x0, y0 = int(round(x)) - 6, int(round(y)) - 6
        if x0 < 0 or y0 < 0 or x0 + 13 > width or y0 + 13 > height:
            continue
        peak = float(slope[y0:y0 + 13, x0:x0 + 13].max())
        if peak > 0:
            widths.append(float(np.ptp(gray32[y0:y0 + 13, x0:x0 + 13])) / peak)
    return float(np.median(widths)) if widths else float("nan")




def _majority_size(files: Sequence[Path]) -> tuple[int, int] | None:
    """The most common (width, height) among the files' headers (ties: the first seen)."""
    counts: dict[tuple[int, int], int] = {}
    for path in files:
        try:
            with open(path, "rb") as fh:
                head = fh.read(1 << 20)
        except OSError:
            continue
        size = image_header_size(head) if head else None
        if size is not None:
            counts[size] = counts.get(size, 0) + 1
    return max(counts, key=counts.get) if counts else None


def _detect_and_measure(gray, pattern, detector):
    corners, method, detail, sigma = detect_corners(gray, pattern, detector, with_sigma=True)
    sharpness = board_sharpness(gray, pattern, corners) if corners is not None else float("nan")
    return corners, method, detail, sharpness, sigma


VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".webm", ".wmv", ".ts", ".mts", ".mjpeg")


def is_video(path) -> bool:
    return Path(path).suffix.lower() in VIDEO_EXTENSIONS
