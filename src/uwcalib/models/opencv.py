"""OpenCV's pinhole lens models: ``opencv5`` (Brown–Conrady, 5 coefficients) and ``opencv8``
(the rational model, ``CALIB_RATIONAL_MODEL``).

For a camera-frame point ``(X, Y, Z)``, ``Z > 0``, ``x = X/Z``, ``y = Y/Z``, ``r² = x² + y²``
(``cv2.projectPoints``; OpenCV's *Camera Calibration and 3D Reconstruction* docs)::

    radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)     (opencv5: k4 = k5 = k6 = 0)
    x'' = x · radial + 2 p1 x y + p2 (r² + 2 x²)
    y'' = y · radial + p1 (r² + 2 y²) + 2 p2 x y
    u = fx x'' + u0,   v = fy y'' + v0

Parameter vectors: ``opencv5`` keeps the paper's order (Du et al. 2022, Tables 1–3)
``(fx, fy, u0, v0, k1, k2, k3, p1, p2)``; ``opencv8`` appends ``(k4, k5, k6)``, so its first nine
entries are an ``opencv5`` camera. The paper's Eq. 16/18 print the tangential terms with p1 and
p2 exchanged; uwcalib implements OpenCV's model so its files and starts interoperate with OpenCV.

:func:`point` is the one implementation of the forward map and its Jacobians (with respect to
the camera-frame point and to the parameters) that every compiled kernel uses;
:func:`unproject_point` inverts it by Newton's method to machine precision.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._common import FASTMATH, FOV_RANGE_PINHOLE


@numba.njit(inline="always", fastmath=FASTMATH)
def point(k, X, Y, Z, J, want, rational):  # pragma: no cover - compiled
    """Pixel (u, v, ok) of camera-frame point (X, Y, Z) under parameters ``k``.

    J (2, 3 + D): with ``want >= 1`` its first 3 columns receive d(u, v)/d(X, Y, Z); with
    ``want == 2`` the next D columns d(u, v)/d(k). ``ok`` is False behind the camera (Z ≤ 0).
    """
    good = Z > 0.0  # no early return: the value path stays branch-free (vectorisable)
    iz = 1.0 / Z
    x = X * iz
    y = Y * iz
    fx, fy, u0, v0 = k[0], k[1], k[2], k[3]
    k1, k2, k3, p1, p2 = k[4], k[5], k[6], k[7], k[8]
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if rational:
        den = 1.0 + r2 * (k[9] + r2 * (k[10] + r2 * k[11]))
        radial = num / den
    else:
        den = 1.0
        radial = num
    xy2 = 2.0 * x * y
    xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
    u = fx * xd + u0
    v = fy * yd + v0
    if want >= 1:
        d_num = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        if rational:
            d_den = k[9] + r2 * (2.0 * k[10] + 3.0 * k[11] * r2)
            d_radial = (d_num * den - num * d_den) / (den * den)
        else:
            d_radial = d_num
        a11 = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x
        a12 = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
        a22 = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x
        # d(u, v)/d(X, Y, Z) = diag(fx, fy) · A · [[1/Z, 0, −x/Z], [0, 1/Z, −y/Z]]
        J[0, 0] = fx * a11 * iz
        J[0, 1] = fx * a12 * iz
        J[0, 2] = -fx * (a11 * x + a12 * y) * iz
        J[1, 0] = fy * a12 * iz
        J[1, 1] = fy * a22 * iz
        J[1, 2] = -fy * (a12 * x + a22 * y) * iz
        if want == 2:
            J[0, 3], J[0, 4], J[0, 5], J[0, 6] = xd, 0.0, 1.0, 0.0
            J[1, 3], J[1, 4], J[1, 5], J[1, 6] = 0.0, yd, 0.0, 1.0
            r4 = r2 * r2
            s = 1.0 / den
            J[0, 7], J[0, 8], J[0, 9] = fx * x * r2 * s, fx * x * r4 * s, fx * x * r4 * r2 * s
            J[1, 7], J[1, 8], J[1, 9] = fy * y * r2 * s, fy * y * r4 * s, fy * y * r4 * r2 * s
            J[0, 10], J[0, 11] = fx * xy2, fx * (r2 + 2.0 * x * x)
            J[1, 10], J[1, 11] = fy * (r2 + 2.0 * y * y), fy * xy2
            if rational:
                g = -radial * s  # d radial / d(k4, k5, k6) = −radial/den · (r², r⁴, r⁶)
                J[0, 12], J[0, 13], J[0, 14] = fx * x * g * r2, fx * x * g * r4, fx * x * g * r4 * r2
                J[1, 12], J[1, 13], J[1, 14] = fy * y * g * r2, fy * y * g * r4, fy * y * g * r4 * r2
    return u, v, good


_NEWTON_STEPS = 60
_FOLD_SAMPLES = 16


@numba.njit(inline="always")
def unproject_point(k, u, v, rational):  # pragma: no cover - compiled
    """Direction (x, y, 1, ok) whose projection is pixel (u, v): Newton's method on the
    normalised coordinates from the distorted point, with the analytic Jacobian, to a step
    below 1e-15. ``ok`` is False where it does not converge or the model folds over there
    (Jacobian determinant ≤ 0)."""
    xd = (u - k[2]) / k[0]
    yd = (v - k[3]) / k[1]
    k1, k2, k3, p1, p2 = k[4], k[5], k[6], k[7], k[8]
    x, y = xd, yd
    for _ in range(_NEWTON_STEPS):
        r2 = x * x + y * y
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        d_num = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        if rational:
            den = 1.0 + r2 * (k[9] + r2 * (k[10] + r2 * k[11]))
            d_den = k[9] + r2 * (2.0 * k[10] + 3.0 * k[11] * r2)
            radial = num / den
            d_radial = (d_num * den - num * d_den) / (den * den)
        else:
            radial = num
            d_radial = d_num
        fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        a = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
        d = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        if det == 0.0 or not math.isfinite(det):
            return x, y, 1.0, False
        dx = (d * fx_ - b * fy_) / det
        dy = (a * fy_ - b * fx_) / det
        x -= dx
        y -= dy
        if abs(dx) < 1e-15 and abs(dy) < 1e-15:
            ok = det > 0.0 and math.isfinite(x) and math.isfinite(y)
            # the radial map r → r · radial(r²) must grow all the way from the axis to this root,
            # else the root is on the far side of the lens's fold (a second ray for the pixel)
            r_end2 = x * x + y * y
            for i in range(1, _FOLD_SAMPLES + 1):
                s2 = r_end2 * (i / _FOLD_SAMPLES) ** 2
                num = 1.0 + s2 * (k1 + s2 * (k2 + s2 * k3))
                d_num = k1 + s2 * (2.0 * k2 + 3.0 * k3 * s2)
                if rational:
                    den = 1.0 + s2 * (k[9] + s2 * (k[10] + s2 * k[11]))
                    d_den = k[9] + s2 * (2.0 * k[10] + 3.0 * k[11] * s2)
                    growth = num / den + 2.0 * s2 * (d_num * den - num * d_den) / (den * den)
                else:
                    growth = num + 2.0 * s2 * d_num
                if not growth > 0.0:
                    ok = False
            return x, y, 1.0, ok
    return x, y, 1.0, False


# --- conversions at the OpenCV boundary --------------------------------------------------------

OPENCV5_NAMES = ("fx", "fy", "u0", "v0", "k1", "k2", "k3", "p1", "p2")
OPENCV8_NAMES = OPENCV5_NAMES + ("k4", "k5", "k6")

# OpenCV's dist vector is (k1, k2, p1, p2, k3, k4, k5, k6); our distortion part is
# (k1, k2, k3, p1, p2[, k4, k5, k6])
_OURS_FROM_OPENCV = np.array([0, 1, 4, 2, 3, 5, 6, 7])
_OPENCV_FROM_OURS = np.array([0, 1, 3, 4, 2, 5, 6, 7])


def to_opencv(params: np.ndarray, n_dist: int) -> tuple[np.ndarray, np.ndarray]:
    """``K`` (3, 3) and OpenCV's ``dist`` (n_dist,) of a parameter vector (4 + n_dist,)."""
    params = np.asarray(params, dtype=float)
    fx, fy, u0, v0 = params[:4]
    camera_matrix = np.array([[fx, 0.0, u0], [0.0, fy, v0], [0.0, 0.0, 1.0]])
    return camera_matrix, params[4:][_OPENCV_FROM_OURS[:n_dist]].copy()


def from_opencv(camera_matrix, dist_coeffs, n_dist: int) -> np.ndarray:
    """The parameter vector (4 + n_dist,) of OpenCV's ``K`` and ``dist`` (zero-padded when
    shorter; longer vectors must have zeros beyond ``n_dist``)."""
    camera_matrix = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
    flat = np.asarray(dist_coeffs, dtype=float).ravel()
    if flat.size > n_dist and np.any(flat[n_dist:] != 0):
        from ..core.errors import InputError

        raise InputError(f"{flat.size} distortion coefficients, with non-zero ones beyond the model's {n_dist}")
    dist = np.zeros(8)
    dist[: min(flat.size, 8)] = flat[:8]
    if abs(camera_matrix[0, 1]) > 0:
        from ..core.errors import InputError

        raise InputError("camera matrices with skew are not supported")
    intrinsics = [camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]]
    return np.concatenate([intrinsics, dist[_OURS_FROM_OPENCV][:n_dist]])


# --- the models' data, read through their CameraModel (models/__init__.py) ------------------------
#: distortion half-widths of the tight box: k1 k2 k3 p1 p2 (opencv8: then k4 k5 k6)
TIGHT_DISTORTION5 = (1.0, 1.0, 1.0, 0.05, 0.05)
TIGHT_DISTORTION8 = TIGHT_DISTORTION5 + (1.0, 1.0, 1.0)
#: the model to try when this one does not fit (radially structured residuals)
WIDER5, WIDER8 = "kb4 (or opencv8)", "kb4"


def _pinhole_box(model: CameraModel, image_size):
    """fx, fy: a horizontal field of view of 30–150°; principal point: the centre ± 5 %;
    k1 ∈ [−0.6, 0.2], k2, k3 ∈ [−0.5, 0.5], p1, p2 ∈ ±0.01 (opencv8: k4–k6 ∈ ±0.5)."""
    width, height = image_size
    f_lo = model.focal_for_fov(image_size, FOV_RANGE_PINHOLE[1])
    f_hi = model.focal_for_fov(image_size, FOV_RANGE_PINHOLE[0])
    lb = [f_lo, f_lo, 0.45 * width, 0.45 * height, -0.6, -0.5, -0.5, -0.01, -0.01]
    ub = [f_hi, f_hi, 0.55 * width, 0.55 * height, 0.2, 0.5, 0.5, 0.01, 0.01]
    if model.name == "opencv8":
        lb += [-0.5, -0.5, -0.5]
        ub += [0.5, 0.5, 0.5]
    start = np.zeros(model.n_params)
    start[:4] = width / 2.0, width / 2.0, width / 2.0, height / 2.0  # 90°, centred, no distortion
    return np.array(lb), np.array(ub), start
