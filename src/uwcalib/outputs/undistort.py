"""Removing lens distortion from images with a calibration (``uwcalib undistort``)."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np

from .calibfile import load
from ..core.files import atomic_write, ensure_folder
from ..detection.images import list_images, read_image, view_names
from ..core.errors import InputError
from ..core.safety import check_output_folder, check_writable_folder


def _output_names(files: list[Path]) -> list[str]:
    """One distinct output file name per input: its name, or where two inputs share a name, the
    path relative to their common folder with ``/`` turned into ``__`` (``a__left01.jpg``)."""
    names: list[str] = []
    for name in view_names(files):
        head, _, copy = name.rpartition("#")  # the same file given twice: left01_2.jpg
        if not (head and copy.isdigit()):  # a '#' of the file's own name (a#b.jpg)
            head, copy = name, ""
        name = head.replace("/", "__").replace("\\", "__")
        if copy:
            name = f"{Path(name).stem}_{copy}{Path(name).suffix}"
        candidate, k = name, 2
        while candidate in names:  # a#b.jpg given twice and a#b_2.jpg: never one output for two inputs
            candidate, k = f"{Path(name).stem}_{k}{Path(name).suffix}", k + 1
        names.append(candidate)
    return names


#: the widest half-angle an undistorted (pinhole) image of a fisheye lens shows, degrees
MAX_HALF_ANGLE_DEG = 80.0


def undistortion_maps(camera_matrix, dist, image_size, alpha: float = 0.0, camera=None, distance: float | None = None):
    """(map_x, map_y, new_camera_matrix) for ``cv2.remap``: the image a distortion-free pinhole
    camera with ``new_camera_matrix`` would see.

    Pinhole models (``camera`` None or opencv5/opencv8): OpenCV's maps; alpha 0 keeps only valid
    pixels (crops), 1 keeps every source pixel (black borders), as ``cv2.getOptimalNewCameraMatrix``.
    Any other model (``camera``, a :class:`uwcalib.models.Camera`): every output pixel's ray is
    projected by the model itself; alpha 0 keeps the lens's focal length at the centre (the edges
    crop), 1 widens the view to the image's horizontal edges, up to 80° off axis.
    A camera behind a port (not central) is undistorted for the scene at depth ``distance``: the
    output is the pinhole image of points at that depth (exact there, approximate nearer and
    farther); its focal length the apparent one in water (× n_water behind a flat port).
    """
    import cv2

    if camera is not None and not camera.model.central and not (distance and distance > 0):
        raise InputError(f"a {camera.model.name} camera (behind a port) is undistorted for one scene depth: give "
                         "--distance (in the unit of the calibration's square size)")
    if camera is None or camera.model.opencv == "pinhole":
        if camera is not None:
            camera_matrix, dist = camera.to_opencv()
        new_K, _ = cv2.getOptimalNewCameraMatrix(camera_matrix, dist, image_size, float(alpha), image_size)
        map_x, map_y = cv2.initUndistortRectifyMap(camera_matrix, dist, None, new_K, image_size, cv2.CV_32FC1)
        return map_x, map_y, new_K
    width, height = image_size
    fx, fy, cx, cy = camera.params[:4]
    f_centre = camera.model.central_focal(camera.params)
    if camera.model.housing == "flat":
        f_centre = f_centre * camera.params[camera.model.param_names.index("n_water")]
    _, edges = camera.unproject(np.array([[0.0, cy], [width - 1.0, cy]]))
    angle = np.nanmin(np.arccos(np.clip(edges[:, 2], -1, 1))) if np.isfinite(edges).any() else np.pi / 4
    angle = min(float(angle), np.deg2rad(MAX_HALF_ANGLE_DEG))
    f_wide = (width / 2.0) / np.tan(angle)
    f_new = (1.0 - alpha) * f_centre + alpha * np.array([f_wide, f_wide * fy / fx])
    new_K = np.array([[f_new[0], 0.0, cx], [0.0, f_new[1], cy], [0.0, 0.0, 1.0]])
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.column_stack([(u.ravel() - cx) / f_new[0], (v.ravel() - cy) / f_new[1], np.ones(u.size)])
    source = camera.project(rays if camera.model.central else rays * distance)
    source[~np.isfinite(source)] = -1.0  # outside: black
    map_x = source[:, 0].reshape(height, width).astype(np.float32)
    map_y = source[:, 1].reshape(height, width).astype(np.float32)
    return map_x, map_y, new_K


#: behind a port, an undistorted image of which less than this share sees the image is refused
MIN_SEEN_FRACTION = 0.25


def _check_seen(maps, size, camera, distance, record) -> None:
    """A camera behind a port undistorted for depth ``distance``: refused when most output pixels
    map outside the image (a depth at or in front of the port: black images)."""
    if camera is None or camera.model.central:
        return
    map_x, map_y, _ = maps
    width, height = size
    seen = float(np.mean((map_x >= 0) & (map_y >= 0) & (map_x <= width - 1) & (map_y <= height - 1)))
    if seen < MIN_SEEN_FRACTION:
        recorded = record.get("working_distance")
        hint = f" (the calibration's working_distance is {float(recorded):.6g})" if recorded else ""
        raise InputError(f"distance {distance:g}: at that depth only {seen:.0%} of the undistorted image sees the "
                         f"scene (behind the port, or nearer than it){hint}; give the scene depth in the unit of the "
                         "calibration's square size", param="distance")


def undistort_images(calibration, images, out, alpha: float = 0.0, quiet: bool = True,
                     distance: float | None = None) -> list[Path]:
    """Undistort every image into folder ``out`` (same file names); returns the written paths.

    calibration: a calibration file (OpenCV YAML, JSON or ROS camera_info). Images of another size
    than the calibration's, or unreadable, are skipped with a warning. distance: the scene depth a
    camera behind a port is undistorted for (default: the file's ``working_distance``).
    """
    if not 0.0 <= float(alpha) <= 1.0:
        raise InputError(f"alpha {alpha}: must be between 0 and 1", param="alpha")
    record = load(calibration)  # refuses NaN / infinite parameters (all-black images otherwise)
    K, dist = record["camera_matrix"], record["distortion_coefficients"]
    camera = None
    if record.get("image_width") and record.get("image_height"):
        from .calibfile import camera_from_record

        camera = camera_from_record(record, calibration)
    elif record["camera_model"] not in ("opencv5", "opencv8"):
        raise InputError(f"{calibration}: a {record['camera_model']} calibration needs image_width / image_height")
    if distance is not None and not (np.isfinite(distance) and distance > 0):
        raise InputError(f"distance {distance}: give the scene depth, a positive number", param="distance")
    if distance is not None and (camera is None or camera.model.central):
        raise InputError(f"distance: {calibration} is a central camera, undistorted for every depth at once "
                         "(the option is for a camera behind a port)", param="distance")
    if distance is None and record.get("working_distance") is not None:
        distance = float(record["working_distance"])
    if camera is not None and not camera.model.central and not (distance and distance > 0):
        raise InputError(f"{calibration}: a {camera.model.name} camera (behind a port) is undistorted for one scene "
                         "depth: give --distance")
    files = list_images(images if isinstance(images, (str, Path)) else [Path(p) for p in images])
    folders = [Path(images)] if isinstance(images, (str, Path)) else [Path(p) for p in images if Path(p).is_dir()]
    check_output_folder(out, inputs=[*files, Path(calibration)], input_folders=folders)
    targets = _output_names(files)
    for name in targets:  # undistorted images carry no mark of uwcalib: none is replaced
        if os.path.lexists(Path(out) / name):
            raise InputError(f"out {out}: {name} exists there; refusing to replace it (give a new or empty folder)",
                             param="out")
    created = not Path(out).exists()
    out = ensure_folder(out)
    written: list[Path] = []
    try:
        return _undistort_into(out, files, targets, record, K, dist, alpha, camera, distance, quiet, written)
    except BaseException:  # nothing written: what this run wrote goes, and only that
        for path in written:
            path.unlink(missing_ok=True)
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise


def _undistort_into(out: Path, files, targets, record, K, dist, alpha, camera, distance, quiet,
                    written: list) -> list[Path]:
    """Undistort ``files`` into ``out`` as ``targets`` (the loop of :func:`undistort_images`),
    appending each file written to ``written``."""
    import cv2

    check_writable_folder(out, "--out")
    maps: dict[tuple[int, int], tuple] = {}
    for path, name in zip(files, targets):
        image, _, why = read_image(path, cv2.IMREAD_UNCHANGED)
        if image is None:
            if not quiet:
                print(f"uwcalib: {path}: unreadable or corrupt image, skipped ({why})", file=sys.stderr)
            continue
        size = (image.shape[1], image.shape[0])
        expected = (record.get("image_width"), record.get("image_height"))
        if all(expected) and size != (int(expected[0]), int(expected[1])):
            if not quiet:
                print(f"uwcalib: {path}: {size[0]}x{size[1]}, the calibration is for {int(expected[0])}x"
                      f"{int(expected[1])}; skipped", file=sys.stderr)
            continue
        if size not in maps:
            maps[size] = undistortion_maps(K, dist, size, alpha, camera, distance)
            _check_seen(maps[size], size, camera, distance, record)
        map_x, map_y, _ = maps[size]
        result = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)
        ok, data = cv2.imencode(path.suffix if path.suffix else ".png", result)
        if not ok:
            raise InputError(f"{path}: cannot encode the undistorted image as {path.suffix}")
        target = out / name
        atomic_write(target, data.tobytes())
        written.append(target)
    if not written:
        raise InputError(f"no image could be undistorted (of {len(files)})")
    return written
