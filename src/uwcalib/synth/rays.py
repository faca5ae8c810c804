"""Rays of a camera, pixel by pixel: the exact inverse of the lens model, and a flat port.

The inverse is the lens model's own (:func:`uwcalib.models.kernels.unproject_point`: Newton's
method with the analytic Jacobian to machine precision for the OpenCV models and Kannala–Brandt,
closed form for the double sphere), so the rendered image agrees with the forward model that
ground truth uses, for every model. :func:`camera_rays` gives, for
every sub-pixel sample, a ray (origin, direction) in the camera frame — from the centre for a bare
lens, or traced through a flat port (air → glass → water) by Snell's law (:func:`refract`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numba
import numpy as np

from ..models import kernels
from ..models.kernels import unproject_point


@numba.njit(parallel=True, cache=True)
def _pixel_rays(code, k, width, height, s, directions, valid):  # pragma: no cover
    """Ray directions of every sub-pixel sample, row-major, in place (the model's inverse map)."""
    row = width * s
    for sv in numba.prange(height * s):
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

    Lengths in the unit of the board's squares (mm by default). The plate is perpendicular to the
    optical axis, its inner face ``distance`` in front of the centre of projection.
    Defaults: acrylic (n = 1.49), sea water (n = 1.34), 10 mm plate 10 mm in front of the lens.
    """

    distance: float = 10.0
    thickness: float = 10.0
    n_air: float = 1.0
    n_glass: float = 1.49
    n_water: float = 1.34

    def as_dict(self) -> dict:
        return {"type": "flat", **asdict(self)}


def refract(direction: np.ndarray, normal: np.ndarray, n1: float, n2: float) -> np.ndarray:
    """Snell's law in vector form: unit directions (M, 3) crossing a surface of unit normal (3,)
    (pointing along the travel) from index n1 to n2. Total internal reflection gives NaN."""
    d = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    cos_i = d @ normal  # (M,) > 0
    ratio = n1 / n2
    sin_t2 = ratio**2 * (1.0 - cos_i**2)
    with np.errstate(invalid="ignore"):
        cos_t = np.sqrt(1.0 - sin_t2)
    out = ratio * d + (cos_t - ratio * cos_i)[:, None] * normal[None, :]
    out[sin_t2 > 1.0] = np.nan
    return out


def port_rays(directions_air: np.ndarray, port: FlatPort) -> tuple[np.ndarray, np.ndarray]:
    """Trace rays (M, 3) leaving the centre through the port → (origins (M, 3) on the outer face,
    directions (M, 3) in water)."""
    normal = np.array([0.0, 0.0, 1.0])
    d_air = directions_air / np.linalg.norm(directions_air, axis=1, keepdims=True)
    inner = d_air * (port.distance / d_air[:, 2:3])
    d_glass = refract(d_air, normal, port.n_air, port.n_glass)
    outer = inner + d_glass * (port.thickness / d_glass[:, 2:3])
    d_water = refract(d_glass, normal, port.n_glass, port.n_water)
    return outer, d_water


def pixel_samples(image_size: tuple[int, int], supersample: int) -> np.ndarray:
    """Sub-pixel sample positions (H·s, W·s, 2) in OpenCV pixel coordinates (pixel centres at
    integers), on a regular s × s grid inside each pixel."""
    width, height = image_size
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    u = (np.arange(width)[:, None] + offsets[None, :]).ravel()
    v = (np.arange(height)[:, None] + offsets[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


def camera_rays(camera, image_size: tuple[int, int], supersample: int, port: FlatPort | None = None):
    """Rays of every sub-pixel sample, camera frame: (origins (N, 3) float32 or None, directions
    (N, 3) float32, valid (N,)), N = H·s · W·s in row-major sample order (the samples of
    :func:`pixel_samples`). camera: a :class:`uwcalib.models.Camera`."""
    width, height = image_size
    n = width * height * supersample * supersample
    directions = np.empty((n, 3), dtype=np.float32)
    valid = np.empty(n, dtype=np.bool_)
    _pixel_rays(camera.model.code, np.ascontiguousarray(camera.params, dtype=np.float64), width, height,
                supersample, directions, valid)
    if port is None:
        return None, directions, valid
    origins = np.empty_like(directions)
    chunk = 1 << 20
    for start in range(0, n, chunk):
        air = directions[start:start + chunk].astype(np.float64)
        forward = air[:, 2] > 1e-6  # a ray must travel toward the port
        air[~forward] = (0.0, 0.0, 1.0)
        o, d = port_rays(air, port)
        bad = ~np.all(np.isfinite(d), axis=1) | ~forward
        valid[start:start + chunk] &= ~bad
        origins[start:start + chunk] = np.nan_to_num(o)
        directions[start:start + chunk] = np.nan_to_num(d)
    return origins, directions, valid
