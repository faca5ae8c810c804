"""``ds``: the double sphere model, for fields of view beyond 180°.

Usenko, Demmel & Cremers, "The Double Sphere Camera Model", 3DV 2018, Eq. 40–47. A point is
projected onto a unit sphere, then onto a second unit sphere shifted by ``ξ`` along the axis,
then by a pinhole shifted by ``α/(1 − α)``::

    d1 = √(X² + Y² + Z²),   z' = ξ d1 + Z,   d2 = √(X² + Y² + z'²)
    u = fx X / (α d2 + (1 − α) z') + cx,   v = fy Y / (α d2 + (1 − α) z') + cy

valid where ``Z > −w2 d1`` (Eq. 45) with ``w1 = α/(1 − α)`` (α ≤ ½) or ``(1 − α)/α``, and
``w2 = (w1 + ξ)/√(2 w1 ξ + ξ² + 1)``. Its unprojection is closed-form (Eq. 47–50).

Why this model for the wide end rather than EUCM (Khomutenko et al. 2016): both have six
parameters, a closed-form inverse and no trigonometry; Usenko et al. measured the double sphere
with a lower reprojection error than EUCM on every one of their lenses (Table 2, 122°–195°
fields of view) at almost the same cost, and it reaches the accuracy of the 8-parameter
Kannala–Brandt model there. Parameters ``(fx, fy, u0, v0, xi, alpha)`` (u0 v0 = cx cy).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._common import FASTMATH, FOV_RANGE_FISHEYE

NAMES = ("fx", "fy", "u0", "v0", "xi", "alpha")  # principal point u0 v0 in every model (the paper's names)


@numba.njit(inline="always", fastmath=FASTMATH)
def point(k, X, Y, Z, J, want):  # pragma: no cover - compiled
    """Pixel (u, v, ok) and, into J (2, 3 + 6), the Jacobians (see :func:`.opencv.point`)."""
    fx, fy, cx, cy, xi, alpha = k[0], k[1], k[2], k[3], k[4], k[5]
    d1 = math.sqrt(X * X + Y * Y + Z * Z)
    zs = xi * d1 + Z
    d2 = math.sqrt(X * X + Y * Y + zs * zs)
    den = alpha * d2 + (1.0 - alpha) * zs
    w1 = alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha
    w2 = (w1 + xi) / math.sqrt(2.0 * w1 * xi + xi * xi + 1.0)
    if not (den > 0.0 and Z > -w2 * d1):
        return 0.0, 0.0, False
    iden = 1.0 / den
    mx = X * iden
    my = Y * iden
    u = fx * mx + cx
    v = fy * my + cy
    if want >= 1:
        id1 = 1.0 / d1
        id2 = 1.0 / d2
        # d z'/d(X, Y, Z) and d d2/d(X, Y, Z)
        zX, zY, zZ = xi * X * id1, xi * Y * id1, xi * Z * id1 + 1.0
        d2X, d2Y, d2Z = (X + zs * zX) * id2, (Y + zs * zY) * id2, zs * zZ * id2
        dX = alpha * d2X + (1.0 - alpha) * zX
        dY = alpha * d2Y + (1.0 - alpha) * zY
        dZ = alpha * d2Z + (1.0 - alpha) * zZ
        i2 = iden * iden
        J[0, 0] = fx * (iden - X * dX * i2)
        J[0, 1] = -fx * X * dY * i2
        J[0, 2] = -fx * X * dZ * i2
        J[1, 0] = -fy * Y * dX * i2
        J[1, 1] = fy * (iden - Y * dY * i2)
        J[1, 2] = -fy * Y * dZ * i2
        if want == 2:
            J[0, 3], J[0, 4], J[0, 5], J[0, 6] = mx, 0.0, 1.0, 0.0
            J[1, 3], J[1, 4], J[1, 5], J[1, 6] = 0.0, my, 0.0, 1.0
            d_xi = alpha * zs * d1 * id2 + (1.0 - alpha) * d1  # d den / d ξ
            d_alpha = d2 - zs  # d den / d α
            J[0, 7], J[0, 8] = -fx * X * d_xi * i2, -fx * X * d_alpha * i2
            J[1, 7], J[1, 8] = -fy * Y * d_xi * i2, -fy * Y * d_alpha * i2
    return u, v, True


@numba.njit(inline="always")
def unproject_point(k, u, v):  # pragma: no cover - compiled
    """Unit direction (X, Y, Z, ok) of pixel (u, v), closed form (Usenko et al., Eq. 47–50)."""
    xi, alpha = k[4], k[5]
    mx = (u - k[2]) / k[0]
    my = (v - k[3]) / k[1]
    r2 = mx * mx + my * my
    if alpha > 0.5 and r2 > 1.0 / (2.0 * alpha - 1.0):
        return 0.0, 0.0, 1.0, False
    root = 1.0 - (2.0 * alpha - 1.0) * r2
    mz = (1.0 - alpha * alpha * r2) / (alpha * math.sqrt(root) + 1.0 - alpha)
    disc = mz * mz + (1.0 - xi * xi) * r2
    if disc < 0.0:
        return 0.0, 0.0, 1.0, False
    scale = (mz * xi + math.sqrt(disc)) / (mz * mz + r2)
    X, Y, Z = scale * mx, scale * my, scale * mz - xi
    n = math.sqrt(X * X + Y * Y + Z * Z)
    if not n > 0.0 or not math.isfinite(n):
        return 0.0, 0.0, 1.0, False
    return X / n, Y / n, Z / n, True


# --- the model's data, read through its CameraModel (models/__init__.py) --------------------------
#: half-widths of the tight box: xi alpha
TIGHT_DISTORTION = (0.2, 0.1)
#: the model to try when this one does not fit
WIDER = "kb4"
#: fx and xi trade off (near the axis only fx / (1 + xi) is seen): their own spreads say nothing
FOCAL_COUPLED = True


def nominal(params, f):
    """The start from no calibration: ξ = 0, α = ½ is a pinhole; a wide start sits mid-way instead."""
    params[0] = params[1] = f * 1.5
    params[4:] = 0.5, 0.6
    return params


def central_focal(params):
    """(fx, fy) of the pinhole this lens matches on its axis: fx / (1 + ξ)."""
    return params[:2] * (1.0 / (1.0 + params[4]))


def _ds_box(model: CameraModel, image_size):
    """fx, fy: 0.5–3 × the equidistant focal of a 90–240° field of view; the centre ± 5 %;
    ξ ∈ [−0.5, 1], α ∈ [0.2, 0.8]."""
    width, height = image_size
    f_lo = 0.5 * model.focal_for_fov(image_size, FOV_RANGE_FISHEYE[1])
    f_hi = 3.0 * model.focal_for_fov(image_size, FOV_RANGE_FISHEYE[0])
    lb = np.array([f_lo, f_lo, 0.45 * width, 0.45 * height, -0.5, 0.2])
    ub = np.array([f_hi, f_hi, 0.55 * width, 0.55 * height, 1.0, 0.8])
    return lb, ub, np.clip(model.nominal(image_size), lb, ub)

#: ξ of the starts :func:`other_basins` gives besides the unified model's own (α = 0): either side
#: of ξ = 0, where the valley's rms is even in ξ to first order (a ridge between two minima)
BASIN_XI = (-0.1, 0.1)


def other_basins(params, max_angle: float) -> list:
    """Starts in the double sphere's other basins: ``[(D,) parameter vectors]``.

    On a unit sphere (d1 = 1, Z = cos θ) the model's image radius is
    ``r(θ) = f sin θ / (α d2 + (1 − α)(ξ + cos θ))``, ``d2 = √(1 + 2ξ cos θ + ξ²)`` (Usenko et al.,
    Eq. 40–43). To first order in ξ the denominator is ``(α + ξ(1 − α)) + cos θ ((1 − α) + αξ)``:
    ξ and α describe the same curve, the unified model ``r = F sin θ / (Ξ + cos θ)`` (Mei & Rives
    2007), along a valley from (ξ = Ξ, α = 0) to (ξ = 0, α = Ξ / (1 + Ξ)); the second-order term
    ``α ξ² sin² θ / 2`` is even in ξ, so ξ = 0 is a ridge with a minimum either side. Measured on the
    real fisheye1 set: three minima, ξ = 1.97 / 0.027 / −0.028 at rms 0.3742986 / 0.3742886 /
    0.3742855, and which one a search from no calibration ends in depends on its seed and on the
    machine's rounding. This fits f and α for each ξ of ``(Ξ, *BASIN_XI)`` to ``params``' r(θ) over
    0 < θ ≤ ``max_angle`` (rad; the data's reach) — linear: ``sin θ / r = (ξ + cos θ)/f +
    (α/f)(d2 − ξ − cos θ)`` — and returns those starts (fy scaled as fx, the principal point kept)
    for the joint refinement, which keeps the lowest."""
    import numpy as np

    params = np.asarray(params, dtype=float)
    fx, fy, xi, alpha = params[0], params[1], params[4], params[5]
    theta = np.linspace(1e-3, max(min(max_angle, np.pi - 1e-3), 0.1), 64)
    c, s = np.cos(theta), np.sin(theta)

    def d2_of(x):
        return np.sqrt(1.0 + 2.0 * x * c + x * x)

    den = alpha * d2_of(xi) + (1.0 - alpha) * (xi + c)
    ok = den > 0
    if ok.sum() < 8:
        return []
    c, s, target = c[ok], s[ok], s[ok] / (fx * s[ok] / den[ok])  # sin θ / r(θ)
    # the unified curve: (Ξ + cos θ)/F = sin θ / r, linear in (1/F, Ξ/F)
    inv_f, xi_over_f = np.linalg.lstsq(np.column_stack([c, np.ones_like(c)]), target, rcond=None)[0]
    if not (np.isfinite(inv_f) and inv_f > 0):
        return []
    starts = []
    for x in (xi_over_f / inv_f, *BASIN_XI):
        d2 = np.sqrt(1.0 + 2.0 * x * c + x * x)
        a, b = np.linalg.lstsq(np.column_stack([x + c, d2 - x - c]), target, rcond=None)[0]  # 1/f, α/f
        if not (np.isfinite(a) and a > 0 and 0.0 <= b / a < 1.0):
            continue
        start = params.copy()
        start[[0, 1, 4, 5]] = 1.0 / a, (fy / fx) / a, x, b / a
        starts.append(start)
    return starts
