"""``detect()``: a folder or list of images, or a video, to :class:`Observations` — the images
read and detected on worker threads (cached), a video handed to :mod:`.frames`, ``--pattern
auto`` to :mod:`.board_size`."""

from __future__ import annotations

import os
from pathlib import Path

from ..core.errors import InputError
from ..core.threads import blas_on_one_thread
from ..core.observations import ImageRecord, Observations
from ..core.targets import Chessboard
from .images import (AUTO_PATTERN, DETECTORS, _majority_size, _warn, in_order, list_images, read_image, reporter,
                     resolve_target, view_names)
from .views import BOARD_CHECK_VIEWS, _cached_detection, assemble


@blas_on_one_thread  # the per-image fits' small matrices (core/threads.py)
def detect(
    images,
    pattern: tuple[int, int] | str = (9, 6),
    square: float = 1.0,
    *,
    board=None,
    detector: str = "auto",
    cache_dir: str | os.PathLike | None = None,
    quiet: bool = True,
    progress=None,
    board_check: str = "raise",
    frames=None,
    save_frames: str | os.PathLike | None = None,
    workers: int | None = None,
) -> Observations:
    """Detect a target in a folder or list of images, or in a video.

    pattern: a chessboard's ``(cols, rows)`` inner corners, ``"9x6"``, or ``"auto"`` (found from
    the images: :mod:`uwcalib.board_size`). square: square side, in the unit the calibration
    should use for translations. board: instead of pattern and square, a target
    (:class:`~uwcalib.targets.Chessboard`, :class:`~uwcalib.targets.Charuco`) or a board file
    (``board.yaml``): ChArUco views may show any part of the board, each corner identified by
    its id. cache_dir: folder for per-image detection results (created if needed); ``None``
    disables caching. The per-image report is kept in ``Observations.report`` (every image, with
    the reason one was skipped); ``progress`` (a callable) is told each of its lines and the
    warnings, or ``quiet=False`` prints them on stderr (as the command line does): the library is
    quiet by default.

    images may be a video file (``.mp4``, ``.avi``, ``.mov``, ``.mkv``, … anything OpenCV's FFmpeg
    backend reads): frames are chosen by :func:`uwcalib.frames.select_frames` (``frames``: a
    :class:`~uwcalib.frames.FrameOptions`), and written to ``save_frames`` when given.

    Raises :class:`InputError` when no image exists, or when the board is found in none.

    board_check (chessboards): on a few views where the board is found, look for a grid one corner larger
    (:func:`larger_pattern`): the board is then larger than ``pattern`` and a sub-grid was found.
    ``"raise"`` (default) raises :class:`InputError` naming the larger pattern; ``"record"``
    notes it in that view's report detail (``larger board: 9x6 found``; the verdict then fails);
    ``"off"`` skips the check. Images are skipped, with the reason, when unreadable, above
    :data:`MAX_IMAGE_PIXELS` (read from the header, before decoding) or not of the most common size.

    workers: images read and detected at once, on threads (default: one per core); the result
    does not depend on it.
    """
    from .images import is_video

    target = resolve_target(pattern, square, board)
    if detector not in DETECTORS:
        raise InputError(f"detector {detector!r}: choose one of {', '.join(DETECTORS)}", param="detector")
    if board_check not in ("raise", "record", "off"):
        raise InputError(f"board_check {board_check!r}: choose raise, record or off")
    video = isinstance(images, (str, os.PathLike)) and is_video(images)
    if frames is not None or save_frames is not None:
        from .frames import FrameOptions

        if not video:
            raise InputError("frames and save_frames: for a video only (images are each used as they are)",
                             param="frames" if frames is not None else "save_frames")
        if frames is not None and not isinstance(frames, FrameOptions):
            raise InputError(f"frames {frames!r}: a uwcalib.detection.frames.FrameOptions, or None", param="frames")
    if video:
        from .frames import detect_video

        return detect_video(images, target, detector=detector, options=frames, save_frames=save_frames,
                            quiet=quiet, board_check=board_check, progress=progress)
    say = reporter(quiet, progress)
    files = list_images(images)
    where = str(images) if isinstance(images, (str, os.PathLike)) else f"{files[0].parent}/*"
    if target.kind == "chessboard" and target.pattern == AUTO_PATTERN:
        from .board_size import pattern_of_images

        target = Chessboard(pattern_of_images(files, where), target.square)
        _warn(f"--pattern auto: {target.pattern[0]}x{target.pattern[1]} inner corners", say)
    cache = Path(cache_dir) if cache_dir is not None else None
    labels = view_names(files)
    image_size = _majority_size(files)  # of the headers: the first file's size must not win
    views = []
    # the gray images kept until the end: the first found views (the board-size check) and an even
    # sample (the "nothing found" hint) — not every image of a large set
    from .board_size import sample_evenly

    sampled = set(sample_evenly(list(range(len(files)))))
    found_kept = 0

    def read_and_detect(path):
        """(gray or None, its file's bytes where not detected, why unreadable, detection or None):
        an image whose size differs from the headers' majority is not detected here (the main
        loop skips it, or detects it when the size was not known yet)."""
        gray, data, why = read_image(path)
        if gray is None or (image_size is not None and (gray.shape[1], gray.shape[0]) != image_size):
            return gray, data, why, None
        return gray, None, why, _cached_detection(cache, data, gray, target, detector)

    for index, (path, label, (gray, data, why, found)) in enumerate(
            zip(files, labels, in_order(read_and_detect, files, workers))):
        if gray is None:
            views.append((label, None, ImageRecord(label, "unreadable", detail=why), None))
            _warn(f"{path}: unreadable or corrupt image, skipped ({why})" if why != "not a readable image"
                  else f"{path}: unreadable or corrupt image, skipped", say)
            continue
        size = (gray.shape[1], gray.shape[0])
        if image_size is None:  # no header understood: the first readable image's size
            image_size = size
        if size != image_size:
            views.append((label, None, ImageRecord(label, "wrong size", detail=f"{size[0]}x{size[1]}"), None))
            _warn(f"{path}: {size[0]}x{size[1]} differs from {image_size[0]}x{image_size[1]}"
                  " (the most common size), skipped", say)
            continue
        if found is None:  # read before the size was known (no header understood)
            found = _cached_detection(cache, data, gray, target, detector)
        keep = index in sampled or (found.corners is not None and found_kept < BOARD_CHECK_VIEWS)
        found_kept += int(keep and found.corners is not None)
        views.append((label, gray if keep else None, None, found))
    if image_size is None:
        raise InputError(f"{where}: none of the {len(files)} image(s) could be read")
    return assemble(views, target, image_size, where, say=say, board_check=board_check)
