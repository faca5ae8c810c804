"""Stereo rectification of a pinhole pair (``uwcalib undistort --rectify``): both cameras' images
resampled so that a point's two images lie on the same row (OpenCV's ``stereoRectify``, Bouguet's
method; ``initUndistortRectifyMap`` and ``remap``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import InputError


def rectification(rig, alpha: float = -1.0) -> dict:
    """``{R1, R2, P1, P2, Q}`` of a rig of two pinhole cameras (opencv5 / opencv8, no housing) of
    one image size — ``cv2.stereoRectify`` with ``CALIB_ZERO_DISPARITY`` (alpha −1: OpenCV's
    default scaling; 0 only valid pixels; 1 every source pixel); otherwise an InputError saying why."""
    import cv2

    if len(rig.names) != 2:
        raise InputError(f"rectification is for two cameras (the rig has {len(rig.names)})")
    first, second = (rig.cameras[n] for n in rig.names)
    if any(c.model.opencv != "pinhole" or c.model.housing is not None for c in (first, second)):
        models = ", ".join(f"{n} {rig.cameras[n].model.name}" for n in rig.names)
        raise InputError(f"rectification needs two pinhole cameras (opencv5, opencv8) without a housing ({models})")
    if first.image_size != second.image_size:
        raise InputError(f"rectification needs one image size ({first.image_size} and {second.image_size})")
    if not (alpha == -1.0 or 0.0 <= alpha <= 1.0):
        raise InputError(f"alpha {alpha:g}: between 0 and 1 (or -1, OpenCV's default scaling)", param="alpha")
    (M1, D1), (M2, D2) = first.to_opencv(), second.to_opencv()
    R, T = rig.extrinsics[rig.names[1]]
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(M1, np.asarray(D1, float), M2, np.asarray(D2, float), first.image_size,
                                                np.asarray(R, float), np.asarray(T, float).reshape(3, 1),
                                                flags=cv2.CALIB_ZERO_DISPARITY, alpha=float(alpha))
    return {"R1": R1, "R2": R2, "P1": P1, "P2": P2, "Q": Q}


def rectify_images(rig, folders, out, alpha: float = -1.0) -> dict[str, list[Path]]:
    """Rectify each camera's images (``folders``: one folder or list of files per camera, in the
    rig's order) into ``out/NAME/`` (a new or empty folder; the file names kept). Returns the files
    written per camera; all or none: a failure removes what this call wrote."""
    import shutil

    import cv2

    from ..core.files import atomic_write
    from ..core.safety import check_new_folder
    from ..detection.images import list_images, read_image

    nodes = rectification(rig, alpha)
    if len(folders) != len(rig.names):
        raise InputError(f"rectify: one folder of images per camera ({', '.join(rig.names)}), got {len(folders)}",
                         param="rectify")
    out = check_new_folder(out, "--out")
    inputs = {name: list_images(folder) for name, folder in zip(rig.names, folders)}
    written: dict[str, list[Path]] = {}
    created = not out.exists()
    try:
        out.mkdir(exist_ok=True)
        for k, name in enumerate(rig.names):
            camera = rig.cameras[name]
            K, dist = camera.to_opencv()
            maps = cv2.initUndistortRectifyMap(K, np.asarray(dist, float), nodes[f"R{k + 1}"], nodes[f"P{k + 1}"],
                                               camera.image_size, cv2.CV_32FC1)
            (out / name).mkdir()
            written[name] = []
            for path in inputs[name]:
                image, _, why = read_image(path, cv2.IMREAD_UNCHANGED)
                if image is None:
                    raise InputError(f"{path}: {why}")
                if (image.shape[1], image.shape[0]) != camera.image_size:
                    raise InputError(f"{path}: {image.shape[1]}x{image.shape[0]}, camera {name} is "
                                     f"{camera.image_size[0]}x{camera.image_size[1]}")
                ok, data = cv2.imencode(path.suffix or ".png", cv2.remap(image, *maps, cv2.INTER_LINEAR))
                if not ok:
                    raise InputError(f"{path}: cannot encode the rectified image as {path.suffix}")
                atomic_write(out / name / path.name, data.tobytes())
                written[name].append(out / name / path.name)
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        else:  # an empty folder the user gave: emptied again
            for name in written:
                shutil.rmtree(out / name, ignore_errors=True)
        raise
    return written
