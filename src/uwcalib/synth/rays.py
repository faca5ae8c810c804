"""Rays of a camera, pixel by pixel: the exact inverse of the lens model, and a flat port.

The inverse is the lens model's own (:func:`uwcalib.models.kernels.unproject_point`: Newton's
method with the analytic Jacobian to machine precision for the OpenCV models and Kannala–Brandt,
closed form for the double sphere), so the rendered image agrees with the forward model that
ground truth uses, for every model. :func:`camera_rays` gives, for
every sub-pixel sample, a ray (origin, direction) in the camera frame — from the centre for a bare
lens, or traced through a flat or dome port by the housing model's own inverse
(:mod:`uwcalib.models.housing`), the same maths the calibration's forward model uses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numba
import numpy as np

from ..models import kernels
from ..models._common import _clone
from ..models.housing import DEFAULTS as PORT_DEFAULTS  # one default per physical constant (issue 23)
from ..models.kernels import unproject_point, unproject_ray


def _pixel_rays(code, k, width, first, stop, s, directions, valid):  # pragma: no cover
    """Ray directions of the sub-pixel samples of sample rows ``first`` to ``stop`` (of H·s),
    row-major, in place (the model's inverse map)."""
    row = width * s
    for sv in numba.prange(first, stop):
        v = (sv // s) + ((sv % s) + 0.5) / s - 0.5
        for su in range(row):
            u = (su // s) + ((su % s) + 0.5) / s - 0.5
            X, Y, Z, ok = unproject_point(code, k, u, v)
            i = sv * row + su
            valid[i] = ok
            directions[i, 0] = X if ok else 0.0
            directions[i, 1] = Y if ok else 0.0
            directions[i, 2] = Z if ok else 1.0


def undistort_exact(xy_distorted: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalised coordinates (M, 2) of distorted ones (M, 2) under OpenCV's 5
    coefficients ``dist`` (k1, k2, p1, p2, k3), and a validity mask (M,): the opencv5 model's
    inverse (:func:`uwcalib.models.opencv.unproject_point`) with fx = fy = 1, no offset."""
    from ..models import OPENCV5

    params = OPENCV5.from_opencv(np.eye(3), np.asarray(dist, dtype=float).ravel()[:5])
    params[2:4] = 0.0
    directions, ok = kernels.unproject(OPENCV5.code, params, np.asarray(xy_distorted, float).reshape(-1, 2))
    return directions[:, :2] / directions[:, 2:3], ok


@dataclass(frozen=True)
class FlatPort:
    """A flat port: the camera looks through a glass (or acrylic) plate into water.

    Lengths in the unit of the board's squares (mm by default). The plate's inner face is
    ``distance`` in front of the centre of projection; ``tilt`` is its normal's (x, y) components.
    Defaults: those ``calibrate`` assumes (:data:`uwcalib.models.housing.DEFAULTS`: acrylic
    n = 1.49, fresh water n = 1.333, a 10 mm plate 10 mm in front of the lens).
    The maths is the ``flat`` housing model's (:mod:`uwcalib.models.housing`).
    """

    distance: float = PORT_DEFAULTS["flat"]["port_distance"]
    thickness: float = PORT_DEFAULTS["flat"]["glass_thickness"]
    n_air: float = 1.0
    n_glass: float = PORT_DEFAULTS["flat"]["n_glass"]
    n_water: float = PORT_DEFAULTS["flat"]["n_water"]
    tilt: tuple[float, float] = (0.0, 0.0)
    kind = "flat"

    def as_dict(self) -> dict:
        return {"type": "flat", **asdict(self)}

    def values(self) -> dict:
        """The housing model's port parameters."""
        return {"port_distance": self.distance, "port_tilt_x": self.tilt[0], "port_tilt_y": self.tilt[1],
                "glass_thickness": self.thickness, "n_glass": self.n_glass / self.n_air,
                "n_water": self.n_water / self.n_air}


@dataclass(frozen=True)
class DomePort:
    """A dome port: spheres of radii ``r_inner`` < ``r_outer`` about ``centre`` (camera frame, the
    unit of the board's squares). Defaults: those ``calibrate`` assumes
    (:data:`uwcalib.models.housing.DEFAULTS`), centred."""

    r_inner: float = PORT_DEFAULTS["dome"]["r_inner"]
    r_outer: float = PORT_DEFAULTS["dome"]["r_outer"]
    n_glass: float = PORT_DEFAULTS["dome"]["n_glass"]
    n_water: float = PORT_DEFAULTS["dome"]["n_water"]
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind = "dome"

    def as_dict(self) -> dict:
        return {"type": "dome", **asdict(self)}

    def values(self) -> dict:
        return {"dome_x": self.centre[0], "dome_y": self.centre[1], "dome_z": self.centre[2],
                "r_inner": self.r_inner, "r_outer": self.r_outer, "n_glass": self.n_glass, "n_water": self.n_water}


def housed(camera, port):
    """The camera ``camera`` (a lens) seen through ``port`` (:class:`FlatPort`, :class:`DomePort`)
    as one :class:`uwcalib.models.Camera` of the housing model; ``camera`` itself without a port."""
    if port is None:
        return camera
    from ..models import Camera, housing_model
    from ..models.housing import port_vector

    model = housing_model(camera.model, port.kind)
    params = np.concatenate([camera.params, port_vector(port.kind, port.values())])
    return Camera(model, params, camera.image_size)


def pixel_samples(image_size: tuple[int, int], supersample: int) -> np.ndarray:
    """Sub-pixel sample positions (H·s, W·s, 2) in OpenCV pixel coordinates (pixel centres at
    integers), on a regular s × s grid inside each pixel."""
    width, height = image_size
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    u = (np.arange(width)[:, None] + offsets[None, :]).ravel()
    v = (np.arange(height)[:, None] + offsets[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


def _pixel_port_rays(code, k, width, first, stop, s, origins, directions, valid):  # pragma: no cover
    """Rays (origin, direction) of the sub-pixel samples of sample rows ``first`` to ``stop``
    through a housing, row-major, in place."""
    row = width * s
    for sv in numba.prange(first, stop):
        v = (sv // s) + ((sv % s) + 0.5) / s - 0.5
        for su in range(row):
            u = (su // s) + ((su % s) + 0.5) / s - 0.5
            ox, oy, oz, dx, dy, dz, ok = unproject_ray(code, k, u, v)
            i = sv * row + su
            valid[i] = ok
            origins[i, 0], origins[i, 1], origins[i, 2] = (ox, oy, oz) if ok else (0.0, 0.0, 0.0)
            directions[i, 0], directions[i, 1], directions[i, 2] = (dx, dy, dz) if ok else (0.0, 0.0, 1.0)


#: the rays are computed in this many bands of rows, each reported (a 1280x720 image: ~1 s each)
RAY_BANDS = 8


def camera_rays(camera, image_size: tuple[int, int], supersample: int, port=None, done=None):
    """Rays of every sub-pixel sample, camera frame: (origins (N, 3) float32 or None, directions
    (N, 3) float32, valid (N,)), N = H·s · W·s in row-major sample order (the samples of
    :func:`pixel_samples`). camera: a :class:`uwcalib.models.Camera`; port: seen through it (the
    housing model's own inverse, :func:`uwcalib.models.kernels.unproject_ray`). done(fraction):
    told after each of :data:`RAY_BANDS` bands of rows (progress; each sample's ray is its own)."""
    width, height = image_size
    n = width * height * supersample * supersample
    camera = housed(camera, port)
    directions = np.empty((n, 3), dtype=np.float32)
    valid = np.empty(n, dtype=np.bool_)
    origins = None if camera.model.central else np.empty_like(directions)
    k = np.ascontiguousarray(camera.params, dtype=np.float64)
    code = camera.model.code
    kernel = _model_kernel(_pixel_rays if origins is None else _pixel_port_rays, code)
    rows = height * supersample
    edges = np.linspace(0, rows, RAY_BANDS + 1).round().astype(int)
    for band, (first, stop) in enumerate(zip(edges[:-1], edges[1:])):
        if origins is None:
            kernel(code, k, width, int(first), int(stop), supersample, directions, valid)
        else:
            kernel(code, k, width, int(first), int(stop), supersample, origins, directions, valid)
        if done is not None:
            done((band + 1) / RAY_BANDS)
    return origins, directions, valid


_MODEL_KERNELS: dict[tuple[str, int], object] = {}


def _model_kernel(kernel, code: int):
    """``kernel`` (``_pixel_rays``, ``_pixel_port_rays``) compiled for model ``code`` alone (its inverse in place of the dispatch over every
    model, :func:`uwcalib.models.kernels.model_functions`): on first use, cached on disk."""
    key = (kernel.__name__, code)
    if key not in _MODEL_KERNELS:
        _MODEL_KERNELS[key] = numba.njit(parallel=True, cache=True)(
            _clone(kernel, f"_model{code}", kernels.model_functions(code)))
    return _MODEL_KERNELS[key]
