"""Rays of a camera, pixel by pixel: the exact inverse of the lens model, and a flat port.

:func:`undistort_exact` inverts OpenCV's distortion by Newton's method with the analytic
Jacobian, to machine precision (not the one-step or fixed-iteration approximations): the rendered
image then agrees with the forward model that ground truth uses. :func:`camera_rays` gives, for
every sub-pixel sample, a ray (origin, direction) in the camera frame — from the centre for a bare
lens, or traced through a flat port (air → glass → water) by Snell's law (:func:`refract`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numba
import numpy as np

_NEWTON_STEPS = 60


@numba.njit(inline="always", cache=True)
def _invert(xd, yd, k1, k2, k3, p1, p2):  # pragma: no cover - compiled
    """Newton's method for the undistorted (x, y) of a distorted normalised point → (x, y, ok).

    ok: converged (step < 1e-15) where the model is locally invertible (Jacobian > 0)."""
    x, y = xd, yd
    det = 0.0
    for _ in range(_NEWTON_STEPS):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        d_radial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        a = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
        d = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        if det == 0.0 or not np.isfinite(det):
            return x, y, False
        dx = (d * fx_ - b * fy_) / det
        dy = (a * fy_ - b * fx_) / det
        x -= dx
        y -= dy
        if abs(dx) < 1e-15 and abs(dy) < 1e-15:
            return x, y, det > 0.0 and np.isfinite(x) and np.isfinite(y)
    return x, y, False


@numba.njit(parallel=True, cache=True)
def _newton_undistort(xd, yd, k1, k2, k3, p1, p2, out_x, out_y, ok):  # pragma: no cover - compiled
    for i in numba.prange(xd.size):
        out_x[i], out_y[i], ok[i] = _invert(xd[i], yd[i], k1, k2, k3, p1, p2)


@numba.njit(parallel=True, cache=True)
def _pixel_rays(fx, fy, cx, cy, k1, k2, k3, p1, p2, width, height, s, directions, valid):  # pragma: no cover
    """Undistorted ray directions (x, y, 1) of every sub-pixel sample, row-major, in place."""
    row = width * s
    for sv in numba.prange(height * s):
        v = (sv // s) + ((sv % s) + 0.5) / s - 0.5
        for su in range(row):
            u = (su // s) + ((su % s) + 0.5) / s - 0.5
            x, y, ok = _invert((u - cx) / fx, (v - cy) / fy, k1, k2, k3, p1, p2)
            i = sv * row + su
            valid[i] = ok
            directions[i, 0] = x if ok else 0.0
            directions[i, 1] = y if ok else 0.0
            directions[i, 2] = 1.0


def undistort_exact(xy_distorted: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalised coordinates (M, 2) of distorted ones (M, 2), and a validity mask (M,).

    dist: OpenCV order (k1, k2, p1, p2, k3). Newton's method from the distorted point; a sample
    whose iteration does not converge, or lands where the model folds over (Jacobian ≤ 0), is
    marked invalid.
    """
    xy = np.ascontiguousarray(xy_distorted, dtype=np.float64).reshape(-1, 2)
    k1, k2, p1, p2, k3 = (float(v) for v in np.asarray(dist, dtype=float).ravel()[:5])
    out_x, out_y = np.empty(len(xy)), np.empty(len(xy))
    ok = np.empty(len(xy), dtype=np.bool_)
    _newton_undistort(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]), k1, k2, k3, p1, p2, out_x, out_y, ok)
    return np.column_stack([out_x, out_y]), ok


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


def camera_rays(camera_matrix: np.ndarray, dist: np.ndarray, image_size: tuple[int, int], supersample: int,
                port: FlatPort | None = None):
    """Rays of every sub-pixel sample, camera frame: (origins (N, 3) float32 or None, directions
    (N, 3) float32, valid (N,)), N = H·s · W·s in row-major sample order (the samples of
    :func:`pixel_samples`)."""
    width, height = image_size
    k1, k2, p1, p2, k3 = (float(v) for v in np.asarray(dist, dtype=float).ravel()[:5])
    n = width * height * supersample * supersample
    directions = np.empty((n, 3), dtype=np.float32)
    valid = np.empty(n, dtype=np.bool_)
    _pixel_rays(float(camera_matrix[0, 0]), float(camera_matrix[1, 1]), float(camera_matrix[0, 2]),
                float(camera_matrix[1, 2]), k1, k2, k3, p1, p2, width, height, supersample, directions, valid)
    if port is None:
        return None, directions, valid
    origins = np.empty_like(directions)
    chunk = 1 << 20
    for start in range(0, n, chunk):
        o, d = port_rays(directions[start:start + chunk].astype(np.float64), port)
        bad = ~np.all(np.isfinite(d), axis=1)
        valid[start:start + chunk] &= ~bad
        origins[start:start + chunk] = np.nan_to_num(o)
        directions[start:start + chunk] = np.nan_to_num(d)
    return origins, directions, valid
