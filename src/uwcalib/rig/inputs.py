"""The inputs of :func:`uwcalib.rig.calibrate.calibrate_rig`, checked: each camera's captures,
image size, lens model and housing (one for every camera, or per camera by name)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError


#: a camera needs this many views of its own to be calibrated alone (the start)
MIN_VIEWS = 3


@dataclass
class CameraInput:
    """One camera's part of the input: its name, lists over every capture (None where it missed)."""

    name: str
    object_points: list
    image_points: list
    image_size: tuple[int, int]
    model: str
    housing: str | None
    port: dict | None
    #: per capture the detector's 1-σ of each corner (N_i,) or None; None: not given
    corner_sigma: list | None = None

    @property
    def seen(self) -> list[int]:
        return [i for i, p in enumerate(self.image_points) if p is not None]


def _per_camera(value, names, what: str, default=None):
    """``value`` for every camera: a dict keyed by camera names (a camera left out gets
    ``default``), or one value for all (a ``port`` dict is per camera only when keyed by names)."""
    keyed = isinstance(value, dict) and bool(value)
    if what == "port":
        keyed = keyed and set(value) <= set(names)
    if not keyed:  # one value for all (an empty dict: the default; a port's geometry: shared)
        return {n: (default if isinstance(value, dict) and not value else value) for n in names}
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise InputError(f"{what}: no camera called {unknown[0]!r} (cameras: {', '.join(names)})")
    return {n: value.get(n, default) for n in names}


#: the port lengths a housing needs given (the unit of the board): the housing's defaults (10 and
#: 10 for a flat port, 50 and 55 for a dome, :data:`uwcalib.models.housing.DEFAULTS`) are
#: millimetres, a 10 m port at a board in metres (``uwcalib calibrate`` refuses the same)
PORT_LENGTHS = {"flat": ("port_distance", "glass_thickness"), "dome": ("r_inner", "r_outer")}


def housings_and_ports(names, housing=None, port=None) -> tuple[dict, dict]:
    """Per camera name: its housing (or None) and its port geometry (or None), refusing a housed
    camera whose port lacks a length of :data:`PORT_LENGTHS` (InputError naming the camera and
    what to give)."""
    housings = _per_camera(housing, names, "housing")
    ports = _per_camera(port, names, "port")
    if not (isinstance(port, dict) and port and set(port) <= set(names)):  # one geometry: for the housed cameras
        ports = {n: (ports[n] if housings[n] is not None else None) for n in names}
    for n in names:
        missing = [k for k in PORT_LENGTHS.get(housings[n], ()) if k not in (ports[n] or {})]
        if missing:
            options = " ".join(f"--port {k}=..." for k in missing)
            keys = ", ".join(f"{k!r}: ..." for k in missing)
            them = "them" if len(missing) > 1 else "it"
            raise InputError(f"camera {n}: housing {housings[n]} without the port's {' and '.join(missing)}: give "
                             f"{them} ({options}; port={{{keys}}}) in the unit of the board's squares; the port's "
                             "lengths are not guessed")
    return housings, ports


def parse_captures(captures, image_size, model="opencv5", housing=None, port=None) -> list[CameraInput]:
    """Check the input of :func:`calibrate_rig` (every error names the camera and the capture)."""
    if not isinstance(captures, dict) or len(captures) < 2:
        raise InputError("calibrate_rig: give a dict of at least two cameras, "
                         "{name: (object_points, image_points)}")
    names = [str(n) for n in captures]
    sizes = _per_camera(image_size, names, "image_size")
    models = _per_camera(model, names, "model", "opencv5")
    housings, ports = housings_and_ports(names, housing, port)
    cameras, first = [], None
    for name, value in captures.items():
        name = str(name)
        try:
            obj, img, *rest = value
            obj, img = list(obj), list(img)
            if len(rest) > 1:
                raise ValueError
            sigma = list(rest[0]) if rest and rest[0] is not None else None
        except (TypeError, ValueError):
            raise InputError(f"camera {name}: expected (object_points, image_points[, corner_sigma]), lists with one "
                             "entry per capture") from None
        if sigma is not None and len(sigma) != len(img):
            raise InputError(f"camera {name}: {len(sigma)} corner_sigma entries but {len(img)} image-point entries")
        if len(obj) != len(img):
            raise InputError(f"camera {name}: {len(obj)} object-point entries but {len(img)} image-point entries")
        if first is None:
            first = (name, len(img))
        elif len(img) != first[1]:
            raise InputError(f"camera {name} has {len(img)} captures but {first[0]} has {first[1]}: every camera's "
                             "lists have one entry per capture (None where it missed the board)")
        size = sizes[name]
        try:
            width, height = (int(v) for v in size)
        except (TypeError, ValueError):
            raise InputError(f"camera {name}: image_size must be (width, height), got {size!r}") from None
        if width <= 0 or height <= 0:
            raise InputError(f"camera {name}: image_size must be positive, got {size!r}")
        checked_obj, checked_img, checked_sigma = [], [], []
        for i, (o, p) in enumerate(zip(obj, img)):
            if (o is None) != (p is None):
                raise InputError(f"camera {name}, capture {i}: object points and image points must both be None "
                                 "(board not seen) or both arrays")
            if o is None:
                checked_obj.append(None)
                checked_img.append(None)
                continue
            try:
                o = np.asarray(o, float).reshape(-1, 3)
                p = np.asarray(p, float).reshape(-1, 2)
            except (TypeError, ValueError):
                raise InputError(f"camera {name}, capture {i}: expected (N, 3) object points and (N, 2) image "
                                 "points") from None
            if len(o) != len(p):
                raise InputError(f"camera {name}, capture {i}: {len(o)} object points but {len(p)} image points")
            if not (np.isfinite(o).all() and np.isfinite(p).all()):
                raise InputError(f"camera {name}, capture {i}: points that are not finite numbers")
            if len(o) == 0:  # an empty view is a missed board
                checked_obj.append(None)
                checked_img.append(None)
                continue
            checked_obj.append(o)
            checked_img.append(p)
            if sigma is not None:
                try:
                    s = np.asarray(sigma[i], float).reshape(len(p))
                except (TypeError, ValueError):
                    raise InputError(f"camera {name}, capture {i}: corner_sigma must be one number per corner "
                                     f"({len(p)})") from None
                checked_sigma.append(s)
        cam = CameraInput(name, checked_obj, checked_img, (width, height), models[name], housings[name],
                          ports[name])
        if sigma is not None:
            it = iter(checked_sigma)
            cam.corner_sigma = [None if p is None else next(it) for p in checked_img]
        if len(cam.seen) < MIN_VIEWS:
            raise InputError(f"camera {name} sees the board in {len(cam.seen) or 'no'} capture(s): a camera needs at "
                             f"least {MIN_VIEWS} views of its own to be calibrated")
        cameras.append(cam)
    if len(set(names)) != len(names):
        raise InputError("calibrate_rig: two cameras with the same name")
    return cameras
