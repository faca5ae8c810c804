"""The pictures a live page shows: the latest frame with its corners and the suggested next
board outline drawn, and the kept frames' thumbnails (JPEG bytes)."""

from __future__ import annotations

import numpy as np

#: the live picture is at most this wide (px); thumbnails this wide
PICTURE_WIDTH = 960
THUMB_WIDTH = 160
JPEG_QUALITY = 80


def jpeg(image: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return data.tobytes()


def _scaled(gray: np.ndarray, width: int):
    """(BGR image at most ``width`` wide, scale applied to pixel coordinates)."""
    import cv2

    scale = min(1.0, width / gray.shape[1])
    small = gray if scale == 1.0 else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_GRAY2BGR), scale


def live_picture(gray: np.ndarray | None, corners=None, outline=None, note: str = "") -> bytes:
    """JPEG of the latest frame: the corners found (green dots), the suggested next board outline
    (yellow), a note at the top; a dark placeholder before the first frame."""
    import cv2

    if gray is None:
        image, scale = np.full((360, 640, 3), 32, np.uint8), 1.0
        note = note or "waiting for the first frame"
    else:
        image, scale = _scaled(gray, PICTURE_WIDTH)
    if outline is not None and len(outline):
        points = (np.asarray(outline, float) + 0.5) * scale - 0.5
        seen = np.isfinite(points).all(axis=1)  # NaN: outside the image or the lens's view (advise)
        runs = np.split(np.arange(len(points)), np.flatnonzero(np.diff(seen.astype(int))) + 1)
        parts = [np.round(points[r]).astype(np.int32).reshape(-1, 1, 2) for r in runs if seen[r[0]]]
        cv2.polylines(image, parts, bool(seen.all()), (0, 220, 255), 2, cv2.LINE_AA)
    _dots(image, corners, scale, 3)
    if note:
        cv2.putText(image, note, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    return jpeg(image)


def thumbnail(gray: np.ndarray, corners=None) -> bytes:
    """JPEG of a kept frame, :data:`THUMB_WIDTH` wide, its corners drawn."""
    image, scale = _scaled(gray, THUMB_WIDTH)
    _dots(image, corners, scale, 1)
    return jpeg(image)


def _dots(image: np.ndarray, corners, scale: float, radius: int) -> None:
    """Green dots at ``corners`` (full-resolution px) on ``image`` (scaled by ``scale``)."""
    import cv2

    if corners is None:
        return
    for u, v in (np.asarray(corners, float) + 0.5) * scale - 0.5:
        cv2.circle(image, (int(round(u)), int(round(v))), radius, (0, 200, 0), -1, cv2.LINE_AA)
