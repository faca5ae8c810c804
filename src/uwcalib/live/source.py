"""Where a live session's frames come from: a camera index, a video file or a stream URL, each
opened with ``cv2.VideoCapture`` and checked before any work (a one-line :class:`InputError`
naming the source)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import InputError

#: a stream whose frame rate OpenCV does not report is taken at this rate (frames per second)
DEFAULT_FPS = 25.0


@dataclass
class Source:
    """An opened frame source: ``kind`` "camera", "file" or "stream"; ``capture`` the
    ``cv2.VideoCapture``; ``fps`` its frame rate; ``size`` (width, height) px."""

    name: str
    kind: str
    capture: object
    fps: float
    size: tuple[int, int]

    def release(self) -> None:
        self.capture.release()


def source_kind(source) -> str:
    """"camera" for an index (``0``, ``"1"``), "stream" for a URL (``rtsp://``, ``udp://`` …),
    else "file"."""
    text = str(source)
    if text.isdigit():
        return "camera"
    return "stream" if "://" in text else "file"


def open_source(source) -> Source:
    """The opened :class:`Source` of ``source``, its first frame read; bad input: InputError."""
    import cv2

    kind = source_kind(source)
    name = str(source)
    if kind == "file":
        from ..detection.frames import Video, _capture

        Video(name)  # exists, is a file, decodes, has frames: its own one-line errors
        capture = _capture(Path(name))
    elif kind == "camera":
        capture = _quietly(lambda: cv2.VideoCapture(int(name)))
    else:
        capture = _quietly(lambda: cv2.VideoCapture(name, cv2.CAP_FFMPEG))
    if kind != "file" and (not capture.isOpened() or not capture.grab()):  # a file: checked by Video
        capture.release()
        what = f"camera {name}: cannot be opened (no such camera, or in use)" if kind == "camera" else \
            f"{name}: OpenCV's FFmpeg backend cannot open the stream"
        raise InputError(what)
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    return Source(name, kind, capture, fps if fps > 0 and math.isfinite(fps) else DEFAULT_FPS, size)


def _quietly(open_capture):
    """``open_capture()`` with OpenCV's warnings about a missing device or stream silenced (the
    failure becomes uwcalib's one-line error)."""
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        return open_capture()
    finally:
        cv2.utils.logging.setLogLevel(level)
