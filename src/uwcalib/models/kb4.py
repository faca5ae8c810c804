"""``kb4``: the Kannala–Brandt fisheye model with four coefficients, as ``cv2.fisheye``.

Kannala & Brandt, "A generic camera model and calibration method for conventional, wide-angle,
and fish-eye lenses", IEEE TPAMI 28(8), 2006, Eq. 6 (the radially symmetric part, odd powers of
θ up to θ⁹); OpenCV's ``cv2.fisheye`` module uses exactly this form. For a camera-frame point
``(X, Y, Z)`` with ``r = √(X² + Y²)`` and ``θ = atan2(r, Z)`` (the angle off the optical axis)::

    θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)
    u = fx · θd · X / r + cx,   v = fy · θd · Y / r + cy

Parameters ``(fx, fy, u0, v0, k1, k2, k3, k4)`` (u0 v0 = cx cy, the principal point: one name in every model); ``cv2.fisheye``'s ``D`` is ``(k1, k2, k3, k4)``
and its skew is 0. Using ``atan2`` (OpenCV uses ``atan(r/Z)``) the model holds beyond 90° off
axis, up to (not including) the point straight behind the camera.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._common import FASTMATH, FOV_RANGE_FISHEYE

NAMES = ("fx", "fy", "u0", "v0", "k1", "k2", "k3", "k4")  # principal point u0 v0 in every model (the paper's names)
_AXIS = 1e-12  # r/|Z| below which the pinhole limit of the map is used

# Cephes' atan (S. L. Moshier, Cephes Math Library, atan.c): a rational approximation on
# |x| ≤ tan(π/8) after range reduction, accurate to about 1 ulp — written with selects, not
# branches or a library call, so the kernels' loops vectorise (libm's atan2 is scalar)
_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
      -1.228866684490136173410e2, -6.485021904942025371773e1)
_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
      4.853903996359136964868e2, 1.945506571482613964425e2)
_MOREBITS = 6.123233995736765886130e-17  # π/4 − fl(π/4)


@numba.njit(inline="always", fastmath=FASTMATH)
def angle_off_axis(r, z):  # pragma: no cover - compiled
    """atan2(r, z) for r ≥ 0: the angle (0…π) between the optical axis and a point r off it at
    depth z; the same as ``math.atan2`` to about 1e-16 (tested)."""
    az = abs(z)
    hi = max(r, az)
    a = min(r, az) / (hi if hi > 0.0 else 1.0)  # in [0, 1]
    reduced = a > 0.4142135623730950  # tan(π/8): use atan(a) = π/4 + atan((a − 1)/(a + 1))
    x = (a - 1.0) / (a + 1.0) if reduced else a
    x2 = x * x
    p = (((_P[0] * x2 + _P[1]) * x2 + _P[2]) * x2 + _P[3]) * x2 + _P[4]
    q = ((((x2 + _Q[0]) * x2 + _Q[1]) * x2 + _Q[2]) * x2 + _Q[3]) * x2 + _Q[4]
    t = x + x * x2 * p / q
    t = t + (0.7853981633974483 + 0.5 * _MOREBITS if reduced else 0.0)
    t = (1.5707963267948966 - t + _MOREBITS) if r > az else t  # atan(r/|z|) from atan(|z|/r)
    return (3.141592653589793 - t + 2.0 * _MOREBITS) if z < 0.0 else t


@numba.njit(inline="always", fastmath=FASTMATH)
def point(k, X, Y, Z, J, want):  # pragma: no cover - compiled
    """Pixel (u, v, ok) and, into J (2, 3 + 8), the Jacobians (see :func:`.opencv.point`)."""
    fx, fy, cx, cy = k[0], k[1], k[2], k[3]
    k1, k2, k3, k4 = k[4], k[5], k[6], k[7]
    r2 = X * X + Y * Y
    r = math.sqrt(r2)
    if r <= _AXIS * abs(Z):
        if not Z > 0.0:
            return 0.0, 0.0, False
        # on the axis: θd/r → 1/Z, the map is the pinhole's to first order
        iz = 1.0 / Z
        u = fx * X * iz + cx
        v = fy * Y * iz + cy
        if want >= 1:
            J[0, 0], J[0, 1], J[0, 2] = fx * iz, 0.0, -fx * X * iz * iz
            J[1, 0], J[1, 1], J[1, 2] = 0.0, fy * iz, -fy * Y * iz * iz
            if want == 2:
                J[0, 3], J[0, 4], J[0, 5], J[0, 6] = X * iz, 0.0, 1.0, 0.0
                J[1, 3], J[1, 4], J[1, 5], J[1, 6] = 0.0, Y * iz, 0.0, 1.0
                for c in range(7, 11):
                    J[0, c] = 0.0
                    J[1, c] = 0.0
        return u, v, True
    theta = angle_off_axis(r, Z)
    t2 = theta * theta
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    theta_d = theta * poly
    d_theta_d = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
    good = d_theta_d > 0.0  # beyond the lens's fold (θd no longer growing) a pixel has two rays
    ir = 1.0 / r
    s = theta_d * ir  # pixels per unit of (X, Y) before the focal lengths
    xd = s * X
    yd = s * Y
    u = fx * xd + cx
    v = fy * yd + cy
    if want >= 1:
        q = 1.0 / (r2 + Z * Z)
        # dθ/dX = Z X / (r (r² + Z²)), dθ/dY = Z Y / (r (r² + Z²)), dθ/dZ = −r / (r² + Z²)
        g = d_theta_d * Z * q * ir  # (dθd/dθ)(Z / (r (r² + Z²)))
        ds_dX = g * X * ir - theta_d * X * ir * ir * ir
        ds_dY = g * Y * ir - theta_d * Y * ir * ir * ir
        ds_dZ = -d_theta_d * r * q * ir
        J[0, 0] = fx * (s + X * ds_dX)
        J[0, 1] = fx * X * ds_dY
        J[0, 2] = fx * X * ds_dZ
        J[1, 0] = fy * Y * ds_dX
        J[1, 1] = fy * (s + Y * ds_dY)
        J[1, 2] = fy * Y * ds_dZ
        if want == 2:
            J[0, 3], J[0, 4], J[0, 5], J[0, 6] = xd, 0.0, 1.0, 0.0
            J[1, 3], J[1, 4], J[1, 5], J[1, 6] = 0.0, yd, 0.0, 1.0
            power = theta * t2 * ir  # θ³ / r, then θ⁵ / r, …
            for c in range(7, 11):
                J[0, c] = fx * X * power
                J[1, c] = fy * Y * power
                power *= t2
    return u, v, good


_NEWTON_STEPS = 40
_FOLD_SAMPLES = 16


@numba.njit(inline="always")
def unproject_point(k, u, v):  # pragma: no cover - compiled
    """Unit direction (X, Y, Z, ok) of pixel (u, v): θ from θd by Newton's method (θd is
    monotone in θ where the lens is usable; ``ok`` is False where it is not, or θ ≥ π)."""
    mx = (u - k[2]) / k[0]
    my = (v - k[3]) / k[1]
    theta_d = math.sqrt(mx * mx + my * my)
    if theta_d < 1e-300:
        return 0.0, 0.0, 1.0, True
    k1, k2, k3, k4 = k[4], k[5], k[6], k[7]
    theta = theta_d
    converged = False
    for _ in range(_NEWTON_STEPS):
        t2 = theta * theta
        f = theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - theta_d
        df = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
        if not df > 0.0 or not math.isfinite(df):
            return 0.0, 0.0, 1.0, False
        step = f / df
        theta -= step
        if abs(step) < 1e-15 * max(1.0, theta):
            converged = True
            break
    if not converged or not (0.0 <= theta < math.pi):
        return 0.0, 0.0, 1.0, False
    for i in range(1, _FOLD_SAMPLES + 1):  # θd must grow all the way from the axis: no fold before θ
        t2 = (theta * i / _FOLD_SAMPLES) ** 2
        if not 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4))) > 0.0:
            return 0.0, 0.0, 1.0, False
    s = math.sin(theta) / theta_d
    return mx * s, my * s, math.cos(theta), True


def to_opencv(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``K`` (3, 3) and ``cv2.fisheye``'s ``D`` (4,)."""
    params = np.asarray(params, dtype=float)
    fx, fy, cx, cy = params[:4]
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), params[4:8].copy()


def from_opencv(camera_matrix, dist_coeffs) -> np.ndarray:
    camera_matrix = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
    D = np.zeros(4)
    flat = np.asarray(dist_coeffs, dtype=float).ravel()[:4]
    D[: flat.size] = flat
    return np.concatenate([[camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]], D])


# --- the model's data, read through its CameraModel (models/__init__.py) --------------------------
#: distortion half-widths of the tight box: k1 k2 k3 k4
TIGHT_DISTORTION = (0.1, 0.1, 0.1, 0.1)
#: the model to try when this one does not fit
WIDER = "ds"


def _kb4_box(model: CameraModel, image_size):
    """fx, fy: an equidistant horizontal field of view of 90–240°; the centre ± 5 %;
    k1 ∈ [−0.3, 0.3], k2 ∈ [−0.1, 0.1], k3, k4 ∈ [−0.05, 0.05]."""
    width, height = image_size
    f_lo = model.focal_for_fov(image_size, FOV_RANGE_FISHEYE[1])
    f_hi = model.focal_for_fov(image_size, FOV_RANGE_FISHEYE[0])
    lb = np.array([f_lo, f_lo, 0.45 * width, 0.45 * height, -0.3, -0.1, -0.05, -0.05])
    ub = np.array([f_hi, f_hi, 0.55 * width, 0.55 * height, 0.3, 0.1, 0.05, 0.05])
    return lb, ub, np.clip(model.nominal(image_size), lb, ub)
