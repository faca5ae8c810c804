"""A calibration file converted: another water, or its OpenCV pinhole approximation at another
depth (``uwcalib convert``)."""

from __future__ import annotations

import numpy as np

from ..calib.housings import with_water
from ..core.errors import InputError


def converted_record(path, n_water: float | None = None, distance: float | None = None) -> dict:
    """The calibration file ``path`` as a record for another water (``n_water``) and/or with its
    OpenCV pinhole approximation at another depth (``distance``): ``uwcalib convert``."""
    from .calibfile import approximation_nodes, camera_from_record, load, load_full

    record = load(path)
    camera = camera_from_record(record, path)
    if camera.model.housing is None:
        raise InputError(f"{path}: a {camera.model.name} calibration has no port to re-evaluate "
                         "(calibrate with --housing flat or dome)")
    full = load_full(path) if record.get("format") != "ros" else {}
    notes = []
    if n_water is not None:
        old = camera.params[camera.model.param_names.index("n_water")]
        camera = with_water(camera, n_water)
        notes.append(f"n_water {old:g} -> {n_water:g} (rms and errors are the source's, in its water)")
    distance = distance or record.get("working_distance")
    if not distance:
        raise InputError(f"{path}: no working_distance recorded: give --working-distance")
    full.update({"camera_model": camera.model.name, "image_width": camera.image_size[0],
                 "image_height": camera.image_size[1],
                 "parameters": {n: float(v) for n, v in zip(camera.param_names, camera.params)},
                 "theta": camera.params.tolist(), **approximation_nodes(camera, float(distance)),
                 "converted_from": f"{path}" + (f": {'; '.join(notes)}" if notes else "")})
    return _plain(full)


def _plain(value):
    """``value`` with every numpy array or number (a YAML file's matrices) as plain Python."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    return value
