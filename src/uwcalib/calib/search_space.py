"""The box the optimisers search, and the coordinates they search it in.

Bounds are in the model's parameter order — for opencv5 the paper's ``(fx, fy, u0, v0, k1, k2,
k3, p1, p2)`` — around a starting solution (Zhang's). Every model has ``tight`` and ``fov``
(:meth:`uwcalib.models.CameraModel.tight_box`, ``fov_box``); for opencv5 (``bounds=``):

- ``tight`` (default) — fx, fy ± 10 %; u0, v0 ± 5 % of the image width / height; k1..k3 ± 1;
  p1, p2 ± 0.05. Wide enough to hold any plausible correction of a converged Zhang solution.
- ``paper`` — fx, fy ± 500 px; u0, v0 ± 100 px; k1..k3 ± 50; p1, p2 ± 10. The focal and
  principal-point half-widths are read off the paper's Table 2 (SOA's fx and fy sit exactly
  500 px below Zhang's, on the edge of its box); the distortion half-widths are *our assumption*
  — the paper does not state them.

Or any ``(lb, ub)`` pair of length-9 arrays.

Coordinates (``coordinates=``) decide where the optimiser works, which matters because SMA's
``vc·x``, ORSMA's ``0.5·rand·X*`` and OBL's ``k(A+B) − X`` are biased toward the origin of the
space they run in:

- ``raw`` — physical units (px and dimensionless coefficients), as the paper does;
- ``unit`` — the box mapped affinely to [0, 1]^9;
- ``centred`` — the box mapped to [−1, 1]^9 piecewise-linearly per axis, with the starting
  solution at 0 (``x = s + z (ub − s)`` for ``z ≥ 0``, ``x = s + z (s − lb)`` for ``z < 0``), so
  the origin bias becomes a pull toward the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.paper import PARAM_NAMES
from ..core.errors import InputError

BOUNDS_PRESETS = ("tight", "paper")
COORDINATES = ("raw", "unit", "centred")


def preset_bounds(name: str, start: np.ndarray, image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(lb, ub)`` of a preset around ``start`` (9,), for an image of ``(width, height)``."""
    start = np.asarray(start, dtype=float)
    width, height = image_size
    if name == "tight":
        half = np.array(
            [0.1 * abs(start[0]), 0.1 * abs(start[1]), 0.05 * width, 0.05 * height, 1, 1, 1, 0.05, 0.05]
        )
    elif name == "paper":
        half = np.array([500, 500, 100, 100, 50, 50, 50, 10, 10], dtype=float)
    else:
        raise InputError(f"bounds {name!r}: choose one of {', '.join(BOUNDS_PRESETS)} or give (lb, ub)")
    return start - half, start + half


#: the field-of-view range of :func:`fov_bounds` (degrees, horizontal)
FOV_RANGE_DEG = (30.0, 150.0)


def fov_bounds(image_size: tuple[int, int], fov_deg=FOV_RANGE_DEG):
    """A box that needs no calibration to set: ``(lb, ub, start)`` from the image size alone.

    fx, fy: the focal lengths of a horizontal field of view between ``fov_deg`` (30–150°:
    0.134–1.87 × the width); u0, v0: the image centre ± 5 %; k1 ∈ [−0.6, 0.2], k2, k3 ∈ [−0.5, 0.5],
    p1, p2 ∈ ±0.01. ``start``: a 90° lens centred on the image, no distortion (the origin of the
    ``centred`` coordinates).
    """
    width, height = image_size
    f_lo = width / (2.0 * np.tan(np.deg2rad(fov_deg[1]) / 2.0))
    f_hi = width / (2.0 * np.tan(np.deg2rad(fov_deg[0]) / 2.0))
    lb = np.array([f_lo, f_lo, 0.45 * width, 0.45 * height, -0.6, -0.5, -0.5, -0.01, -0.01])
    ub = np.array([f_hi, f_hi, 0.55 * width, 0.55 * height, 0.2, 0.5, 0.5, 0.01, 0.01])
    start = np.array([width / 2.0, width / 2.0, width / 2.0, height / 2.0, 0, 0, 0, 0, 0])
    return lb, ub, start


def check_bounds(lb, ub, names=PARAM_NAMES) -> tuple[np.ndarray, np.ndarray]:
    """Validate bounds: two finite vectors of ``len(names)`` values (opencv5's 9 by default; any
    equal length for ``names=None``) with lb < ub everywhere."""
    try:
        lb = np.asarray(lb, dtype=float).ravel()
        ub = np.asarray(ub, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError("bounds: lb and ub must be numbers") from None
    if names is None:
        names = tuple(f"x{i}" for i in range(lb.size))
    if lb.shape != (len(names),) or ub.shape != (len(names),):
        raise InputError(
            f"bounds: lb and ub need {len(names)} values each ({', '.join(names)}), "
            f"got {lb.size} and {ub.size}"
        )
    if np.isnan(lb).any() or np.isnan(ub).any():
        raise InputError("bounds: lb and ub must be numbers (got NaN)")
    if not (np.all(np.isfinite(lb)) and np.all(np.isfinite(ub))):
        raise InputError("bounds: lb and ub must be finite")
    bad = np.flatnonzero(lb >= ub)
    if bad.size:
        i = bad[0]
        raise InputError(f"bounds: lb >= ub for {names[i]} ({lb[i]:g} >= {ub[i]:g})")
    return lb, ub


@dataclass(frozen=True)
class SearchSpace:
    """A box ``[lb, ub]`` (physical units) with a start inside it, and the map to search coordinates.

    ``to_physical(Z (P, D)) -> X (P, D)`` and ``to_search(X) -> Z`` convert populations;
    ``search_lb`` / ``search_ub`` are the box in search coordinates.
    """

    lb: np.ndarray
    ub: np.ndarray
    start: np.ndarray
    coordinates: str = "raw"

    def __post_init__(self) -> None:
        if self.coordinates not in COORDINATES:
            raise InputError(f"coordinates {self.coordinates!r}: choose one of {', '.join(COORDINATES)}")
        lb, ub = check_bounds(self.lb, self.ub, names=None)
        start = np.clip(np.asarray(self.start, dtype=float).ravel(), lb, ub)
        object.__setattr__(self, "lb", lb)
        object.__setattr__(self, "ub", ub)
        object.__setattr__(self, "start", start)

    @property
    def search_lb(self) -> np.ndarray:
        return {"raw": self.lb, "unit": np.zeros_like(self.lb), "centred": -np.ones_like(self.lb)}[self.coordinates]

    @property
    def search_ub(self) -> np.ndarray:
        return self.ub if self.coordinates == "raw" else np.ones_like(self.ub)

    def to_physical(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if self.coordinates == "raw":
            return z
        if self.coordinates == "unit":
            return self.lb + z * (self.ub - self.lb)
        return self.start + np.where(z >= 0, z * (self.ub - self.start), z * (self.start - self.lb))

    def to_search(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.coordinates == "raw":
            return x
        if self.coordinates == "unit":
            return (x - self.lb) / (self.ub - self.lb)
        above = (x - self.start) / np.where(self.ub > self.start, self.ub - self.start, 1.0)
        below = (x - self.start) / np.where(self.start > self.lb, self.start - self.lb, 1.0)
        return np.where(x >= self.start, above, below)

    def wrap(self, f):
        """``f`` over physical candidates → the same function over search coordinates."""
        return lambda z: f(self.to_physical(z))
