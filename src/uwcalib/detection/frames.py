"""Video input: the frames of a video worth calibrating from.

``uwcalib calibrate dive.mp4 ...`` reads any container OpenCV's FFmpeg backend reads. Two modes:

- **plain sampling** (``every=N``): every N-th frame between ``start`` and ``stop`` (seconds) in which
  the board is found, at most ``max_frames`` of them, spread evenly;
- **selection** (the default), in three passes over the video:

  1. *screening* — every frame in [start, stop) is reduced to at most :data:`SCREEN_WIDTH` px and
     the board looked for (chessboards: ``findChessboardCorners`` with its fast check; ChArUco:
     the marker detector); where found, its corners (full-resolution pixels), their edge width
     (:func:`uwcalib.detection.image_sharpness`) and the board's outline are kept — a few hundred
     bytes per frame, never the frame;
  2. *choice* — frames blurrier than :data:`BLUR_FACTOR` × the median edge width of the frames
     with a board are skipped, and so are frames whose board moves faster than
     :data:`MOVING_FACTOR` × the median speed (px per frame, from the outline in the neighbouring
     frames; at least :data:`MIN_MOVING_PX`): motion blur, and poses between two held ones. Of the
     rest, by default (``selection="information"``, :func:`information_order`), greedily the frame
     that most reduces the uncertainty of the intrinsics — their information (log det) from a
     first rough calibration, as Kalibr's frame gating by information gain; or
     (``selection="coverage"``, :func:`coverage_order`) the frame that adds most image cells (an
     8 × 6 grid) no chosen frame covers, plus board tilt (from the outline's homography, a focal
     length of the image width assumed) unlike the chosen frames'. Either way a frame whose board
     outline lies within :data:`DUPLICATE_PX_FRACTION` of the image diagonal of a chosen one's is
     a near-duplicate and skipped; up to ``max_frames``;
  3. *detection* — the chosen frames are read again and detected at full resolution, with the
     usual sub-pixel refinement.

Every frame gets a line in the report (``Observations.report``): kept, or why it was skipped
(``no board``, ``blurred``, ``moving``, ``near-duplicate of frameN``, ``adds little``). ``save_frames`` writes
the chosen frames as PNG, with ``frames.csv`` (the per-frame report), so the calibration can be
re-run from the folder and inspected.
"""

from __future__ import annotations

import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.observations import ImageRecord
from .images import VIDEO_EXTENSIONS, is_video  # moved; still importable from here

#: screening resolution (px, the longer side at most)
SCREEN_WIDTH = 800
#: frames whose edge width is above this × the median of the frames with a board are blurred
BLUR_FACTOR = 1.3
#: a board outline within this fraction of the image diagonal (mean corner distance) of a chosen one's is a duplicate
DUPLICATE_PX_FRACTION = 0.03
#: frames whose board moves faster than max(MIN_MOVING_PX, MOVING_FACTOR × the median speed) px per
#: frame are moving (motion blur, rolling shutter, a pose between two held ones)
MOVING_FACTOR = 2.0
MIN_MOVING_PX = 1.0
#: the speed is measured against frames with a board at most this many frames away
SPEED_GAP_FRAMES = 3
#: the image grid whose cells the coverage counts
COVERAGE_CELLS = (8, 6)
DEFAULT_MAX_FRAMES = 40
SELECTIONS = ("information", "coverage")
#: the first rough calibration (for the information gain) uses this many frames of the coverage rule
ROUGH_FRAMES = 15
#: a frame that adds less information than this (nats: ½ log of the ratio of the intrinsics'
#: covariance determinants before and after) adds little
MIN_GAIN_NATS = 0.01


@dataclass(frozen=True)
class FrameOptions:
    """How frames are taken from a video: ``max_frames`` at most; ``every`` N-th frame (plain
    sampling, no selection) or ``None`` (selection); ``start``/``stop`` in seconds."""

    max_frames: int = DEFAULT_MAX_FRAMES
    every: int | None = None
    start: float = 0.0
    stop: float | None = None
    #: how frames are chosen: ``"information"`` (the intrinsics' information gain, as Kalibr) or
    #: ``"coverage"`` (new image cells and tilt; the earlier rule, kept for comparison)
    selection: str = "information"

    def __post_init__(self) -> None:
        if self.selection not in SELECTIONS:
            raise InputError(f"selection {self.selection!r}: choose one of {', '.join(SELECTIONS)}")
        if self.max_frames < 3:
            raise InputError(f"max_frames {self.max_frames}: calibration needs at least 3", param="max_frames")
        if self.every is not None and self.every < 1:
            raise InputError(f"every {self.every}: at least 1", param="every")
        if not self.start >= 0:
            raise InputError(f"start {self.start:g}: seconds from the beginning, at least 0", param="start")
        if self.stop is not None and not self.stop > self.start:
            raise InputError(f"stop {self.stop:g}: must be after --start ({self.start:g} s)", param="stop")


def _capture(path: Path):
    """``cv2.VideoCapture`` of ``path`` by FFmpeg, quietly: what OpenCV prints about a file it
    cannot read becomes uwcalib's one-line error instead (FFmpeg's own log: ``uwcalib/__init__``)."""
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        return cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    finally:
        cv2.utils.logging.setLogLevel(level)


#: a "video" of fewer frames is refused (a still image read by FFmpeg is a 1-frame video)
MIN_VIDEO_FRAMES = 3


class Video:
    """Frames of a video file, in order, as grayscale arrays (OpenCV's FFmpeg backend)."""

    def __init__(self, path) -> None:
        import cv2

        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such file" if not self.path.exists() else f"{self.path}: not a regular file")
        capture = _capture(self.path)
        ok = capture.isOpened()
        self.fps = float(capture.get(cv2.CAP_PROP_FPS)) if ok else 0.0
        self.n_frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
        self.size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        first = capture.read()[1] if ok else None
        capture.release()
        if first is None:
            raise InputError(f"{self.path}: not a readable video (OpenCV's FFmpeg backend cannot decode it)")
        if 0 < self.n_frames < MIN_VIDEO_FRAMES:
            raise InputError(f"{self.path}: {self.n_frames} frame(s), not a video to calibrate from (at least "
                             f"{MIN_VIDEO_FRAMES}: a picture is given as an image file or folder)")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            self.fps = 25.0

    def frames(self, start: float = 0.0, stop: float | None = None, wanted=None):
        """Yield (index, gray (H, W) uint8) of frames with start ≤ t < stop; only the indices in
        ``wanted`` (a set) are decoded when given."""
        import cv2

        capture = _capture(self.path)
        first, last = int(math.ceil(start * self.fps - 1e-9)), (math.inf if stop is None else stop * self.fps)
        index = 0
        try:
            while index < last:
                if wanted is not None and index not in wanted or index < first:
                    if not capture.grab():
                        break
                    index += 1
                    if wanted is not None and index > max(wanted, default=-1):
                        break
                    continue
                ok, frame = capture.read()
                if not ok or frame is None:
                    break
                yield index, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
                index += 1
        finally:
            capture.release()


@dataclass
class Screened:
    """One frame's screening: corners (N, 2) full-resolution px or None, the board outline
    (4, 2) px, edge width px (at screening scale), the tilt (2,) degrees."""

    index: int
    corners: np.ndarray | None = None
    outline: np.ndarray | None = None
    edge_width: float = float("nan")
    tilt: np.ndarray | None = None
    #: the corners' ids (rows of the target's object points); None: every corner, in order
    ids: np.ndarray | None = None


def _screen(gray: np.ndarray, target, index: int, charuco_detector) -> Screened:
    import cv2

    from .images import image_sharpness

    scale = min(1.0, SCREEN_WIDTH / max(gray.shape[:2]))
    small = gray if scale == 1.0 else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    if target.kind == "charuco":
        corners, ids, _, _ = charuco_detector.detectBoard(small)
        if ids is None or len(ids) < 6:
            return Screened(index)
        ids = np.asarray(ids).ravel()
        board = target.object_points()[ids, :2]
    else:
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        ok, corners = cv2.findChessboardCorners(small, target.pattern, flags)
        if not ok:
            return Screened(index)
        board = target.object_points()[:, :2]
    pixels = np.asarray(corners, np.float64).reshape(-1, 2)
    width = image_sharpness(small, pixels)
    pixels = (pixels + 0.5) / scale - 0.5
    H, _ = cv2.findHomography(board, pixels, 0)
    if H is None:
        return Screened(index)
    full = target.object_points()[:, :2]
    box = np.array([[full[:, 0].min(), full[:, 1].min()], [full[:, 0].max(), full[:, 1].min()],
                    [full[:, 0].max(), full[:, 1].max()], [full[:, 0].min(), full[:, 1].max()]])
    outline = cv2.perspectiveTransform(box.reshape(-1, 1, 2), H).reshape(-1, 2)
    return Screened(index, pixels, outline, width, _tilt(H, gray.shape[1], gray.shape[0]),
                    ids if target.kind == "charuco" else None)


def screen_frames(video: Video, target, options: FrameOptions, progress) -> list[Screened]:
    """Pass 1 over every (or every ``options.every``-th) frame: :class:`Screened` per frame, in
    order. Frames are decoded here and screened by a pool of threads, one per core (OpenCV's
    detectors release the GIL; each thread has its own ChArUco detector), a few frames in flight
    (:func:`uwcalib.detection.in_order`)."""
    from .images import in_order

    detector = _thread_detector(target)

    def decoded():
        for n, (index, gray) in enumerate(video.frames(options.start, options.stop)):
            progress(n + 1)
            if options.every is None or index % options.every == 0:
                yield index, gray

    return list(in_order(lambda item: _screen(item[1], target, item[0], detector()), decoded()))


def _thread_detector(target):
    """A function giving the calling thread its own ChArUco detector for ``target`` (None for a
    chessboard): OpenCV's detector objects are not shared between threads."""
    import threading

    local = threading.local()

    def detector():
        if target.kind != "charuco":
            return None
        if not hasattr(local, "detector"):
            from .charuco import detector_for

            local.detector = detector_for(target)
        return local.detector

    return detector


def _tilt(H: np.ndarray, width: int, height: int) -> np.ndarray:
    """The board's tilt (about the image x and y axes, degrees) from its homography, a focal
    length of the image width and the principal point at the centre assumed."""
    K = np.array([[width, 0, (width - 1) / 2], [0, width, (height - 1) / 2], [0, 0, 1.0]])
    M = np.linalg.solve(K, H)
    r1, r2 = M[:, 0] / np.linalg.norm(M[:, 0]), M[:, 1] / np.linalg.norm(M[:, 1])
    normal = np.cross(r1, r2)
    normal *= np.sign(normal[2]) or 1.0
    return np.degrees([np.arctan2(normal[1], normal[2]), np.arctan2(normal[0], normal[2])])


def choose(screened: list[Screened], image_size, max_frames: int, object_points=None,
           selection: str = "information") -> tuple[list[int], dict[int, str]]:
    """(chosen frame indices in order, {frame index: why skipped}) — pass 2 of the module doc.

    object_points: (N, 3) the target's corners (rows = corner ids), needed by the
    ``"information"`` selection (:func:`information_order`); without them, or when its rough
    calibration fails, frames are chosen by coverage (:func:`coverage_order`)."""
    why: dict[int, str] = {}
    found = [s for s in screened if s.corners is not None]
    for s in screened:
        if s.corners is None:
            why[s.index] = "no board"
    if not found:
        return [], why
    widths = np.array([s.edge_width for s in found])
    limit = BLUR_FACTOR * float(np.nanmedian(widths)) if np.isfinite(widths).any() else math.inf
    speeds = board_speeds(found)
    fastest = max(MIN_MOVING_PX, MOVING_FACTOR * float(np.median(speeds[np.isfinite(speeds)]))) \
        if np.isfinite(speeds).any() else math.inf
    sharp = []
    for s, speed in zip(found, speeds):
        if not s.edge_width <= limit:
            why[s.index] = f"blurred (edge width {s.edge_width:.2f} px > {limit:.2f} px)"
        elif speed > fastest:
            why[s.index] = f"moving ({speed:.1f} px/frame > {fastest:.1f})"
        else:
            sharp.append(s)
    order = None
    if selection == "information" and object_points is not None and len(sharp) > 3:
        order = information_order(sharp, image_size, object_points, max_frames, why, limit)
    if order is None:
        order = coverage_order(sharp, image_size, max_frames, why, limit)
    return sorted(sharp[k].index for k in order), why


def _take(k: int, sharp: list[Screened], outlines: np.ndarray, open_: np.ndarray, diagonal: float, why: dict) -> None:
    """Close frame k and, as near-duplicates of it, the open frames whose board outline lies within
    DUPLICATE_PX_FRACTION of the image diagonal of its own (their reason in ``why``)."""
    open_[k] = False
    distance = np.linalg.norm(outlines - outlines[k], axis=2).mean(axis=1) / diagonal
    duplicate = open_ & (distance < DUPLICATE_PX_FRACTION)
    for j in np.flatnonzero(duplicate):
        why[sharp[j].index] = f"near-duplicate of frame{sharp[k].index:06d}"
    open_ &= ~duplicate


def coverage_order(sharp: list[Screened], image_size, max_frames: int, why: dict, limit: float) -> list[int]:
    """The frames of ``sharp`` chosen greedily by new image cells covered plus tilt unlike the
    chosen ones' (positions in ``sharp``, in the order chosen); near-duplicates and the frames
    left over get their reason in ``why``."""
    width, height = image_size
    cols, rows = COVERAGE_CELLS
    cells = np.zeros((len(sharp), rows * cols), bool)
    for k, s in enumerate(sharp):
        cx = np.clip((s.corners[:, 0] / width * cols).astype(int), 0, cols - 1)
        cy = np.clip((s.corners[:, 1] / height * rows).astype(int), 0, rows - 1)
        cells[k, cy * cols + cx] = True
    tilts = np.array([s.tilt for s in sharp])  # (M, 2)
    outlines = np.array([s.outline for s in sharp])  # (M, 4, 2)
    sharpness = np.array([s.edge_width for s in sharp])
    diagonal = math.hypot(width, height)
    covered = np.zeros(rows * cols)
    chosen: list[int] = []
    open_ = np.ones(len(sharp), bool)
    nearest_tilt = np.full(len(sharp), 90.0)
    while open_.any() and len(chosen) < max_frames:
        gain = (cells / (1.0 + covered)).sum(axis=1) / max(1, cells.sum(axis=1).max())
        novelty = np.minimum(nearest_tilt, 30.0) / 30.0
        score = gain + novelty - 0.05 * sharpness / limit
        score[~open_] = -np.inf
        k = int(np.argmax(score))
        chosen.append(k)
        covered += cells[k]
        nearest_tilt = np.minimum(nearest_tilt, np.linalg.norm(tilts - tilts[k], axis=1))
        _take(k, sharp, outlines, open_, diagonal, why)
    for j in np.flatnonzero(open_):
        why[sharp[j].index] = "adds little"
    return chosen


def frame_information(sharp: list[Screened], object_points: np.ndarray, K: np.ndarray, dist: np.ndarray):
    """(M, 9, 9) what each frame tells about the intrinsics (fx, fy, cx, cy, k1, k2, p1, p2, k3)
    with its own pose unknown — the Schur complement ``A − B C⁻¹ Bᵀ`` of the pose block of its
    Gauss–Newton normal matrix ``JᵀJ`` at the rough calibration (J from ``cv2.projectPoints``; the
    pose by ``cv2.solvePnP``), in units of (corner noise)⁻²; NaN where the pose fails."""
    import cv2

    info = np.full((len(sharp), 9, 9), np.nan)
    for k, s in enumerate(sharp):
        obj = object_points if s.ids is None else object_points[s.ids]
        obj = np.ascontiguousarray(obj, np.float64).reshape(-1, 1, 3)
        img = np.ascontiguousarray(s.corners, np.float64).reshape(-1, 1, 2)
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            continue
        _, J = cv2.projectPoints(obj, rvec, tvec, K, dist)  # columns: rvec, tvec, fx fy, cx cy, 5 distortion
        pose, lens = J[:, :6], J[:, 6:15]
        A, B, C = lens.T @ lens, lens.T @ pose, pose.T @ pose
        try:
            info[k] = A - B @ np.linalg.solve(C, B.T)
        except np.linalg.LinAlgError:
            continue
    return info


def information_order(sharp: list[Screened], image_size, object_points, max_frames: int, why: dict,
                      limit: float) -> list[int] | None:
    """The frames of ``sharp`` chosen by information gain (positions in ``sharp``, in the order
    chosen), or None when the rough calibration fails.

    Kalibr's frame gating (Maye, Furgale & Siegwart 2013, "Self-supervised calibration for robotic
    systems", IEEE IV; Kalibr's ``kalibr_calibrate_cameras``): a frame is worth keeping as far as it
    reduces the uncertainty of the intrinsics, measured by the entropy of their marginal
    covariance. Kalibr gates frames one after the other in time; here the whole video has been
    screened first, so the choice is greedy over all of it: a first rough calibration
    (``cv2.calibrateCamera``, 5 distortion terms) from :data:`ROUGH_FRAMES` frames of the coverage
    rule gives every frame's pose and its information about the intrinsics
    (:func:`frame_information`); then, from the information of the frames chosen so far
    (Λ, starting from a weak prior), the frame that most increases ``log det Λ`` — most reduces
    the entropy ½ log det Λ⁻¹ of the intrinsics' covariance — is chosen next, until
    ``max_frames`` or a gain below :data:`MIN_GAIN_NATS`. Near-duplicates of a chosen frame's
    board outline are skipped as in the coverage rule (they would add little anyway)."""
    import cv2

    rough = coverage_order(sharp, image_size, ROUGH_FRAMES, {}, limit)
    if len(rough) < 3:
        return None
    obj = [np.asarray(object_points if sharp[k].ids is None else object_points[sharp[k].ids], np.float32)
           for k in rough]
    img = [np.asarray(sharp[k].corners, np.float32) for k in rough]
    try:
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, tuple(int(v) for v in image_size), None, None)
    except cv2.error:
        return None
    if not (np.isfinite(rms) and rms < 5.0 and np.isfinite(K).all() and np.isfinite(dist).all()):
        return None
    info = frame_information(sharp, object_points, K, dist.ravel()[:5])
    usable = np.isfinite(info).all(axis=(1, 2))
    if usable.sum() < 3:
        return None
    # unit columns (fx and k3 differ by orders of magnitude); log det changes by a constant only
    scale = np.sqrt(np.nanmean(np.einsum("kii->ki", info[usable]), axis=0))
    scale[~(scale > 0)] = 1.0
    info = info / np.outer(scale, scale)
    info[~usable] = 0.0
    prior = 1e-6 * np.eye(9) * float(np.mean(np.einsum("kii->k", info[usable]))) / 9
    outlines = np.array([s.outline for s in sharp])
    diagonal = math.hypot(*image_size)
    total = prior.copy()
    chosen: list[int] = []
    open_ = usable.copy()
    for j in np.flatnonzero(~usable):
        why[sharp[j].index] = "adds little (no pose from the rough calibration)"
    logdet = np.linalg.slogdet(total)[1]
    while open_.any() and len(chosen) < max_frames:
        candidates = np.flatnonzero(open_)
        gains = 0.5 * (np.linalg.slogdet(total[None] + info[candidates])[1] - logdet)
        best = int(np.argmax(gains))
        if gains[best] < MIN_GAIN_NATS:
            break
        k = int(candidates[best])
        chosen.append(k)
        total = total + info[k]
        logdet = np.linalg.slogdet(total)[1]
        _take(k, sharp, outlines, open_, diagonal, why)
    for j in np.flatnonzero(open_):
        why[sharp[j].index] = "adds little"
    return chosen


def board_speeds(found: list[Screened]) -> np.ndarray:
    """(M,) how fast each frame's board moves, px per frame: the larger of the mean outline-corner
    displacements to the previous and the next frame with a board, when those are at most
    :data:`SPEED_GAP_FRAMES` away; NaN when neither is."""
    speeds = np.full(len(found), np.nan)
    for k, s in enumerate(found):
        for j in (k - 1, k + 1):
            if 0 <= j < len(found) and 0 < abs(found[j].index - s.index) <= SPEED_GAP_FRAMES:
                step = np.linalg.norm(found[j].outline - s.outline, axis=1).mean() / abs(found[j].index - s.index)
                speeds[k] = step if not np.isfinite(speeds[k]) else max(speeds[k], step)
    return speeds


def sample_plain(screened_found: list[int], max_frames: int) -> list[int]:
    """At most ``max_frames`` of the given frame indices, spread evenly."""
    if len(screened_found) <= max_frames:
        return list(screened_found)
    picks = np.unique(np.linspace(0, len(screened_found) - 1, max_frames).round().astype(int))
    return [screened_found[i] for i in picks]


def _progress(quiet: bool):
    if quiet or not sys.stderr.isatty():
        return lambda done, total, what: None

    def show(done, total, what):
        of = f"/{total}" if total else ""
        sys.stderr.write(f"\r  {what}: frame {done}{of}  ")
        if total and done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def label(index: int) -> str:
    return f"frame{index:06d}"


def is_video_report(report) -> bool:
    """Whether a detection report is a video's (its records named by :func:`label`)."""
    import re

    return bool(report) and all(re.fullmatch(r"frame\d{6}", rec.name) for rec in report)


def detect_video(path, target, *, detector: str = "auto", options: FrameOptions | None = None,
                 save_frames=None, quiet: bool = True, board_check: str = "raise", progress=None):
    """:class:`~uwcalib.observations.Observations` from the frames of a video (module doc); its
    report's lines to ``progress`` (a callable) or, unless ``quiet``, stderr (with a frame counter
    on a terminal)."""
    from .images import AUTO_PATTERN, in_order
    from .views import assemble, detect_view
    from ..core.targets import Chessboard

    options = options or FrameOptions()
    video = Video(path)
    from .images import reporter

    say = reporter(quiet, progress)
    show = _progress(quiet or progress is not None)  # the \r counter: for a terminal only
    span = None if video.n_frames <= 0 else int(min(video.n_frames, (options.stop or math.inf) * video.fps)
                                                 - math.ceil(options.start * video.fps))
    if target.kind == "chessboard" and target.pattern == AUTO_PATTERN:
        from .board_size import find_pattern

        step = max(1, (span or 250) // 8)
        from itertools import islice

        grays = list(islice((g for i, g in video.frames(options.start, options.stop) if i % step == 0), 8))
        pattern, _ = find_pattern(grays)
        if pattern is None:
            raise InputError(f"{path}: --pattern auto found no chessboard in {len(grays)} sampled frame(s)")
        target = Chessboard(pattern, target.square)
        if say is not None:
            say(f"uwcalib: --pattern auto: {pattern[0]}x{pattern[1]} inner corners")
    screened = screen_frames(video, target, options, lambda n: show(n, span, "screening"))
    if not screened:
        raise InputError(f"{path}: no frames between --start {options.start:g} s and --stop "
                         f"{options.stop if options.stop is not None else 'the end'}")
    if options.every is None:
        chosen, why = choose(screened, video.size, options.max_frames, target.object_points(), options.selection)
    else:
        found = [s.index for s in screened if s.corners is not None]
        chosen = sample_plain(found, options.max_frames)
        why = {s.index: ("no board" if s.corners is None else "not sampled") for s in screened}
    wanted = set(chosen)
    detected = {}
    frames_out = {}
    charuco_detector = _thread_detector(target)

    def detect_frame(item):  # on a pool thread
        index, gray = item
        return index, gray, detect_view(gray, target, detector, charuco_detector())

    frames_in = video.frames(options.start, options.stop, wanted)
    for n, (index, gray, found) in enumerate(in_order(detect_frame, frames_in)):
        detected[index] = found
        if save_frames is not None:
            frames_out[index] = gray
        show(n + 1, len(wanted), "detecting")
    views = []
    for s in screened:
        if s.index in detected:
            views.append((label(s.index), None, None, detected[s.index]))
        else:
            views.append((label(s.index), None, ImageRecord(label(s.index), "skipped", detail=why[s.index]), None))
    obs = assemble(views, target, video.size, str(path), board_check="off")
    if say is not None:
        counts = frame_counts(obs.report)
        say(f"uwcalib: {path}: {len(screened)} frames screened: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    if obs.n_views < 3:  # named here: the video, what became of its frames
        raise InputError(f"{path}: only {obs.n_views} usable view(s) among {len(screened)} frames screened "
                         f"({len(detected)} detected); calibration needs at least 3")
    if save_frames is not None:
        write_frames(save_frames, frames_out, obs.report, target)
    return obs


def write_frames(folder, frames: dict[int, np.ndarray], report, target) -> None:
    """The chosen frames as ``frameNNNNNN.png``, ``frames.csv`` (every frame: status, why) and
    ``board.yaml`` into ``folder`` (each file whole or not at all)."""
    import cv2

    from ..core.files import atomic_write, ensure_folder
    from ..core.safety import check_new_folder
    from ..core.targets import board_file_text

    folder = ensure_folder(check_new_folder(folder, "--save-frames", create_parents=True), "--save-frames")
    for index, gray in frames.items():
        ok, data = cv2.imencode(".png", gray)
        atomic_write(folder / f"{label(index)}.png", data.tobytes())
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(["frame", "status", "method", "detail"])
    for rec in report:
        writer.writerow([rec.name, rec.status, rec.method, rec.detail])
    atomic_write(folder / "frames.csv", text.getvalue())
    atomic_write(folder / "board.yaml", board_file_text(target))


def frame_counts(report) -> dict[str, int]:
    """How many frames of a video's report each outcome had: ``found`` (used), ``not found``, or the
    selection's reason for skipping one (``no board``, ``blurred``, ``moving``, …), in first-seen order."""
    counts: dict[str, int] = {}
    for rec in report:
        key = rec.status if rec.status != "skipped" else reason_kind(rec.detail)
        counts[key] = counts.get(key, 0) + 1
    return counts


def reason_kind(reason: str) -> str:
    """The kind of a skipped frame's reason, its figures dropped: ``blurred (edge width …)`` →
    ``blurred``, ``near-duplicate of frame000012`` → ``near-duplicate``."""
    return reason.split(" (")[0].split(" of ")[0]
