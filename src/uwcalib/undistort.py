"""Removing lens distortion from images with a calibration (``uwcalib undistort``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .calibfile import atomic_write, ensure_folder, load
from .detection import list_images
from .errors import InputError


def undistortion_maps(camera_matrix, dist, image_size, alpha: float = 0.0):
    """(map_x, map_y, new_camera_matrix) for ``cv2.remap``. alpha: 0 keeps only valid pixels
    (crops), 1 keeps every source pixel (black borders), as ``cv2.getOptimalNewCameraMatrix``."""
    import cv2

    new_K, _ = cv2.getOptimalNewCameraMatrix(camera_matrix, dist, image_size, float(alpha), image_size)
    map_x, map_y = cv2.initUndistortRectifyMap(camera_matrix, dist, None, new_K, image_size, cv2.CV_32FC1)
    return map_x, map_y, new_K


def undistort_images(calibration, images, out, alpha: float = 0.0, quiet: bool = False) -> list[Path]:
    """Undistort every image into folder ``out`` (same file names); returns the written paths.

    calibration: a calibration file (OpenCV YAML, JSON or ROS camera_info). Images of another size
    than the calibration's, or unreadable, are skipped with a warning.
    """
    import cv2

    if not 0.0 <= float(alpha) <= 1.0:
        raise InputError(f"--alpha {alpha}: must be between 0 and 1")
    record = load(calibration)
    K, dist = record["camera_matrix"], record["distortion_coefficients"]
    files = list_images(images if isinstance(images, (str, Path)) else [Path(p) for p in images])
    out = ensure_folder(out)
    maps: dict[tuple[int, int], tuple] = {}
    written = []
    for path in files:
        image = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            if not quiet:
                print(f"uwcalib: {path}: unreadable or corrupt image, skipped", file=sys.stderr)
            continue
        size = (image.shape[1], image.shape[0])
        expected = (record.get("image_width"), record.get("image_height"))
        if all(expected) and size != (int(expected[0]), int(expected[1])):
            if not quiet:
                print(f"uwcalib: {path}: {size[0]}x{size[1]}, the calibration is for {int(expected[0])}x"
                      f"{int(expected[1])}; skipped", file=sys.stderr)
            continue
        if size not in maps:
            maps[size] = undistortion_maps(K, dist, size, alpha)
        map_x, map_y, _ = maps[size]
        result = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)
        ok, data = cv2.imencode(path.suffix if path.suffix else ".png", result)
        if not ok:
            raise InputError(f"{path}: cannot encode the undistorted image as {path.suffix}")
        target = out / path.name
        atomic_write(target, data.tobytes())
        written.append(target)
    if not written:
        raise InputError(f"no image could be undistorted (of {len(files)})")
    return written
