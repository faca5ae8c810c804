"""Refractive housings: a lens looking through a flat or a dome port into water.

A housing wraps any lens of :mod:`.lenses`; its parameter vector is the lens's followed by the
port's, lengths in the unit of the board's squares (mm when ``--square`` is in mm):

- ``flat``: ``port_distance`` d (centre of projection → inner face, along the port normal),
  ``port_tilt_x``, ``port_tilt_y`` (the normal's x, y components: n = (tx, ty, √(1 − tx² − ty²)),
  ≈ the tilt in radians), ``glass_thickness`` t, ``n_glass``, ``n_water``.
- ``dome``: ``dome_x``, ``dome_y``, ``dome_z`` (the spheres' centre in the camera frame),
  ``r_inner``, ``r_outer``, ``n_glass``, ``n_water``.

The camera is not central: a pixel's ray leaves the port's outer surface, not the centre, so
every stage keeps each corner's 3-D point (no divide-by-depth). Both directions are exact:

- **Forward** (point → the ray in air that reaches it → the lens's pixel). Flat port (Agrawal,
  Ramalingam, Taguchi & Chari 2012, the flat refractive geometry; Treibitz, Schechner, Kunz & Singh
  2012): the ray stays in the plane of the normal and the point; with z the point's depth along the
  normal and r its distance from the normal axis, the air ray's slope u = tan θ_air solves

      d·u + t·tan θ_glass + (z − d − t)·tan θ_water = r,   sin θ_air = n_g sin θ_glass = n_w sin θ_water,

  whose left side is increasing and concave in u, so Newton's method from u = r/z (the straight
  line, left of the root) converges monotonically (5–6 steps to 1e-14). Dome port (She, Song,
  Köser & Koch 2019, Refractive geometry for underwater domes): the ray stays in the plane of the
  centre, the dome centre and the point; the secant method on the air ray's slope in that plane,
  from the straight line, zeroes the distance of the point from the traced water ray.
- **Inverse** (:func:`trace`): the lens's ray, intersected with each surface and refracted by
  Snell's law in vector form.

Invalid geometry (a point not beyond the port, the camera outside the dome, total internal
reflection, no convergence) returns ``ok = False``: the scoring kernels give such a candidate inf,
the least-squares residual is a large constant — never NaN.

The functions are compiled once each and called, not inlined (inlining the solves into every
kernel multiplied the compile time by ~50).

The Jacobians: the lens part is the lens's analytic one at the air ray; the refraction's
derivatives (of the air ray with respect to the point and the port's parameters) are central
differences of the exact solve (relative error ~1e-9), chained through it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._common import FASTMATH
from .lenses import N_PARAMS, lens_point

#: a housing's model code is its lens's code + STRIDE · kind
STRIDE = 10
FLAT, DOME = 1, 2
KINDS = {"flat": FLAT, "dome": DOME}

FLAT_NAMES = ("port_distance", "port_tilt_x", "port_tilt_y", "glass_thickness", "n_glass", "n_water")
DOME_NAMES = ("dome_x", "dome_y", "dome_z", "r_inner", "r_outer", "n_glass", "n_water")
NAMES = {"flat": FLAT_NAMES, "dome": DOME_NAMES}

_FLAT_STEPS = 40
_DOME_STEPS = 60
_FD_REL = 1e-6  # central-difference step, relative


@numba.njit(inline="always", fastmath=FASTMATH)
def refract(dx, dy, dz, nx, ny, nz, n1, n2):  # pragma: no cover - compiled
    """Snell's law: unit direction d crossing a surface of unit normal n (along the travel) from
    index n1 into n2 → (the refracted unit direction, ok); ok False on total internal reflection
    or a ray meeting the surface from behind."""
    cos_i = dx * nx + dy * ny + dz * nz
    ratio = n1 / n2
    sin_t2 = ratio * ratio * (1.0 - cos_i * cos_i)
    if not (cos_i > 0.0 and sin_t2 < 1.0):
        return dx, dy, dz, False
    c = math.sqrt(1.0 - sin_t2) - ratio * cos_i
    return ratio * dx + c * nx, ratio * dy + c * ny, ratio * dz + c * nz, True


@numba.njit(inline="always", fastmath=FASTMATH)
def _normal(tx, ty):  # pragma: no cover - compiled
    q = 1.0 - tx * tx - ty * ty
    return tx, ty, math.sqrt(q) if q > 0.0 else 0.0, q > 0.0


@numba.njit(cache=True, fastmath=FASTMATH)
def flat_direction(d, tx, ty, t, ng, nw, X, Y, Z):  # pragma: no cover - compiled
    """The air ray (ax, ay, az, ok) from the centre that reaches (X, Y, Z) through a flat port
    (see the module docstring); scaled to unit length along the port normal."""
    nx, ny, nz, good = _normal(tx, ty)
    z = X * nx + Y * ny + Z * nz
    wx, wy, wz = X - z * nx, Y - z * ny, Z - z * nz  # offset from the normal axis
    r = math.sqrt(wx * wx + wy * wy + wz * wz)
    water = z - d - t
    good = good and water > 0.0 and d >= 0.0 and t >= 0.0 and ng > 0.0 and nw > 0.0
    u = r / z if good else 0.0
    converged = False
    for _ in range(_FLAT_STEPS):
        c2 = 1.0 / (1.0 + u * u)  # cos² θ_air
        s2 = u * u * c2
        qg = 1.0 - s2 / (ng * ng)
        qw = 1.0 - s2 / (nw * nw)
        if not (qg > 0.0 and qw > 0.0):
            break
        s = u * math.sqrt(c2)
        rg, rw = math.sqrt(qg), math.sqrt(qw)
        f = d * u + t * s / (ng * rg) + water * s / (nw * rw) - r
        ds_du = c2 * math.sqrt(c2)
        slope = d + (t / (ng * qg * rg) + water / (nw * qw * rw)) * ds_du
        step = f / slope
        u -= step
        if abs(step) <= 1e-14 * (1.0 + u):
            converged = True
            break
    good = good and converged and math.isfinite(u)
    if r > 1e-12 * z:
        scale = u / r
    else:  # on the axis: the paraxial limit of u / r
        scale = 1.0 / (d + t / ng + water / nw)
    return nx + scale * wx, ny + scale * wy, nz + scale * wz, good


@numba.njit(cache=True, fastmath=FASTMATH)
def flat_trace(d, tx, ty, t, ng, nw, ax, ay, az):  # pragma: no cover - compiled
    """The unit air ray a from the centre through a flat port → (origin on the outer face,
    unit direction in water, ok)."""
    nx, ny, nz, good = _normal(tx, ty)
    cos_a = ax * nx + ay * ny + az * nz
    good = good and cos_a > 0.0
    h = d / cos_a if good else 0.0
    px, py, pz = ax * h, ay * h, az * h
    gx, gy, gz, ok1 = refract(ax, ay, az, nx, ny, nz, 1.0, ng)
    cos_g = gx * nx + gy * ny + gz * nz
    h = t / cos_g if ok1 else 0.0
    px, py, pz = px + gx * h, py + gy * h, pz + gz * h
    wx, wy, wz, ok2 = refract(gx, gy, gz, nx, ny, nz, ng, nw)
    return px, py, pz, wx, wy, wz, good and ok1 and ok2


@numba.njit(cache=True, fastmath=FASTMATH)
def dome_trace(cx, cy, cz, r1, r2, ng, nw, ax, ay, az):  # pragma: no cover - compiled
    """The unit air ray a from the centre through a dome (spheres of radii r1 < r2 about c) →
    (origin on the outer sphere, unit direction in water, ok); ok False when the centre is not
    inside the inner sphere or a surface reflects the ray totally."""
    good = (cx * cx + cy * cy + cz * cz) < r1 * r1 and r1 < r2 and r1 > 0.0
    b = ax * cx + ay * cy + az * cz
    disc = b * b - (cx * cx + cy * cy + cz * cz - r1 * r1)
    h = b + math.sqrt(disc) if disc > 0.0 else 0.0
    px, py, pz = ax * h, ay * h, az * h
    mx, my, mz = (px - cx) / r1, (py - cy) / r1, (pz - cz) / r1
    gx, gy, gz, ok1 = refract(ax, ay, az, mx, my, mz, 1.0, ng)
    b = gx * (px - cx) + gy * (py - cy) + gz * (pz - cz)
    disc = b * b + (r2 * r2 - r1 * r1)
    h = -b + math.sqrt(disc) if disc > 0.0 else 0.0
    px, py, pz = px + gx * h, py + gy * h, pz + gz * h
    mx, my, mz = (px - cx) / r2, (py - cy) / r2, (pz - cz) / r2
    wx, wy, wz, ok2 = refract(gx, gy, gz, mx, my, mz, ng, nw)
    return px, py, pz, wx, wy, wz, good and ok1 and ok2


@numba.njit(cache=True, fastmath=FASTMATH)
def _dome_miss(slope, cp, q, r1, r2, ng, nw, rho):  # pragma: no cover - compiled
    """In the plane (e1 toward the point, e2 toward the dome centre's offset from that line):
    the signed distance of the point (rho, 0) from the water ray of the air ray of slope
    ``slope`` = tan(angle from e1)."""
    c = 1.0 / math.sqrt(1.0 + slope * slope)
    ox, oy, _, wx, wy, _, ok = dome_trace(cp, q, 0.0, r1, r2, ng, nw, c, slope * c, 0.0)
    ex, ey = rho - ox, -oy
    return wx * ey - wy * ex, ok and (wx * ex + wy * ey) > 0.0


@numba.njit(cache=True, fastmath=FASTMATH)
def dome_direction(cx, cy, cz, r1, r2, ng, nw, X, Y, Z):  # pragma: no cover - compiled
    """The unit air ray (ax, ay, az, ok) from the centre that reaches (X, Y, Z) through a dome:
    the secant method on the air ray's slope in the plane of the centre, the dome centre and the
    point, from the straight line (slope 0)."""
    rho = math.sqrt(X * X + Y * Y + Z * Z)
    ex, ey, ez = X / rho, Y / rho, Z / rho
    ux, uy, uz = X - cx, Y - cy, Z - cz
    good = (ux * ux + uy * uy + uz * uz) > r2 * r2 and rho > 0.0
    cp = cx * ex + cy * ey + cz * ez
    qx, qy, qz = cx - cp * ex, cy - cp * ey, cz - cp * ez
    q = math.sqrt(qx * qx + qy * qy + qz * qz)
    if q <= 1e-12 * (rho + r1):  # centred on the line of sight: the ray goes straight
        _, _, _, _, _, _, ok = dome_trace(cx, cy, cz, r1, r2, ng, nw, ex, ey, ez)
        return ex, ey, ez, good and ok
    fx, fy, fz = qx / q, qy / q, qz / q
    s0, s1 = 0.0, 1e-6
    g0, ok0 = _dome_miss(s0, cp, q, r1, r2, ng, nw, rho)
    g1, ok1 = _dome_miss(s1, cp, q, r1, r2, ng, nw, rho)
    converged = False
    for _ in range(_DOME_STEPS):
        if g1 == g0:
            converged = abs(g1) <= 1e-12 * rho
            break
        s2 = s1 - g1 * (s1 - s0) / (g1 - g0)
        s0, g0 = s1, g1
        s1 = s2
        g1, ok1 = _dome_miss(s1, cp, q, r1, r2, ng, nw, rho)
        if abs(s1 - s0) <= 1e-14 * (1.0 + abs(s1)):
            converged = True
            break
    c = 1.0 / math.sqrt(1.0 + s1 * s1)
    s = s1 * c
    good = good and ok0 and ok1 and converged and math.isfinite(s1)
    return c * ex + s * fx, c * ey + s * fy, c * ez + s * fz, good


@numba.njit(cache=True, fastmath=FASTMATH)
def direction(kind, h, X, Y, Z):  # pragma: no cover - compiled
    """The air ray (ax, ay, az, ok) reaching camera-frame point (X, Y, Z) through housing
    ``kind`` with port parameters ``h``."""
    if kind == FLAT:
        return flat_direction(h[0], h[1], h[2], h[3], h[4], h[5], X, Y, Z)
    return dome_direction(h[0], h[1], h[2], h[3], h[4], h[5], h[6], X, Y, Z)


@numba.njit(cache=True, fastmath=FASTMATH)
def trace(code, k, ax, ay, az):  # pragma: no cover - compiled
    """The unit air ray (ax, ay, az) traced out of housing ``code`` → (origin, unit direction, ok)."""
    h = k[N_PARAMS[code % STRIDE]:]
    if code // STRIDE == FLAT:
        return flat_trace(h[0], h[1], h[2], h[3], h[4], h[5], ax, ay, az)
    return dome_trace(h[0], h[1], h[2], h[3], h[4], h[5], h[6], ax, ay, az)


@numba.njit(cache=True, fastmath=FASTMATH)
def housing_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    """Pixel (u, v, ok) of camera-frame point (X, Y, Z) seen through housing ``code``; J as
    :func:`.lenses.lens_point`'s (columns: the point, then the lens's and the port's parameters)."""
    lens = code % STRIDE
    kind = code // STRIDE
    n_lens = N_PARAMS[lens]
    h = k[n_lens:]
    ax, ay, az, ok = direction(kind, h, X, Y, Z)
    u, v, good = lens_point(lens, k, ax, ay, az, J, want)
    if want == 0:
        return u, v, good and ok
    g00, g01, g02 = J[0, 0], J[0, 1], J[0, 2]  # d pixel / d air ray
    g10, g11, g12 = J[1, 0], J[1, 1], J[1, 2]
    step = _FD_REL * math.sqrt(X * X + Y * Y + Z * Z)
    for i in range(3):
        dX = step if i == 0 else 0.0
        dY = step if i == 1 else 0.0
        dZ = step if i == 2 else 0.0
        px, py, pz, _ = direction(kind, h, X + dX, Y + dY, Z + dZ)
        mx, my, mz, _ = direction(kind, h, X - dX, Y - dY, Z - dZ)
        sx, sy, sz = (px - mx) / (2 * step), (py - my) / (2 * step), (pz - mz) / (2 * step)
        J[0, i] = g00 * sx + g01 * sy + g02 * sz
        J[1, i] = g10 * sx + g11 * sy + g12 * sz
    if want == 2:
        hh = h.copy()
        for j in range(hh.shape[0]):
            base = hh[j]
            dj = _FD_REL * max(abs(base), 1.0)
            hh[j] = base + dj
            px, py, pz, _ = direction(kind, hh, X, Y, Z)
            hh[j] = base - dj
            mx, my, mz, _ = direction(kind, hh, X, Y, Z)
            hh[j] = base
            sx, sy, sz = (px - mx) / (2 * dj), (py - my) / (2 * dj), (pz - mz) / (2 * dj)
            J[0, 3 + n_lens + j] = g00 * sx + g01 * sy + g02 * sz
            J[1, 3 + n_lens + j] = g10 * sx + g11 * sy + g12 * sz
    return u, v, good and ok


# --- defaults ---------------------------------------------------------------------------------

#: nominal ports (lengths in mm): a 10 mm acrylic plate 10 mm in front of the lens; a 5 mm
#: acrylic dome of 50 mm inner radius, centred; fresh water
DEFAULTS = {
    "flat": {"port_distance": 10.0, "port_tilt_x": 0.0, "port_tilt_y": 0.0, "glass_thickness": 10.0,
             "n_glass": 1.49, "n_water": 1.333},
    "dome": {"dome_x": 0.0, "dome_y": 0.0, "dome_z": 0.0, "r_inner": 50.0, "r_outer": 55.0, "n_glass": 1.49,
             "n_water": 1.333},
}
#: the port parameters a calibration frees unless told otherwise (``benchmarks/bench_housings.py``
#: measured what views determine): from views in water alone, none — the flat port's distance
#: trades against the lens's radial distortion (1-σ 35–40 mm from 20 views at 0.5–1.5 m with 0.3 px
#: noise), the tilt against its tangential terms, a dome's centre against the focal length — so
#: the port keeps the geometry the user gives; with views in air anchoring the lens, a dome's centre
DEFAULT_FREE = {"flat": (), "dome": ()}
DEFAULT_FREE_WITH_AIR = {"flat": ("port_distance",), "dome": ("dome_x", "dome_y", "dome_z")}
#: refractive indices are refused outside [1, this] (water 1.33, acrylic 1.49, glass 1.5–1.9, diamond 2.42)
MAX_REFRACTIVE_INDEX = 3.0
#: shorthand accepted by ``--free``
ALIASES = {"d": ("port_distance",), "distance": ("port_distance",), "tilt": ("port_tilt_x", "port_tilt_y"),
           "thickness": ("glass_thickness",), "offset": ("dome_x", "dome_y", "dome_z"),
           "centre": ("dome_x", "dome_y", "dome_z"), "center": ("dome_x", "dome_y", "dome_z"),
           "radii": ("r_inner", "r_outer")}


def port_vector(kind: str, values: dict | None = None) -> np.ndarray:
    """The port's parameter vector from :data:`DEFAULTS` updated by ``values`` (name → value)."""
    from ..core.errors import InputError

    merged = dict(DEFAULTS[kind])
    for name, value in (values or {}).items():
        if name not in merged:
            raise InputError(f"housing {kind}: unknown parameter {name!r} (parameters: {', '.join(NAMES[kind])})")
        merged[name] = float(value)
    return np.array([merged[n] for n in NAMES[kind]])
