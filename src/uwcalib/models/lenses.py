"""The lens models' compiled forward and inverse maps, dispatched by the model's integer code.

A *lens* is central: every ray passes through the centre of projection, so only a point's
direction matters. Housings (:mod:`.housing`) wrap a lens and are not central.
"""

from __future__ import annotations

import numba

from . import ds, kb4, opencv
from ._common import FASTMATH

OPENCV5, OPENCV8, KB4, DS = 0, 1, 2, 3
#: parameters of each lens code (fx fy cx cy + distortion)
N_PARAMS = (9, 12, 8, 6)


@numba.njit(inline="always", fastmath=FASTMATH)
def lens_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    """Pixel (u, v, ok) of camera-frame point (X, Y, Z) under lens ``code`` with parameters
    ``k`` (extra trailing entries, e.g. a housing's, are ignored); J as in :func:`.opencv.point`."""
    if code == OPENCV5:
        return opencv.point(k, X, Y, Z, J, want, False)
    if code == OPENCV8:
        return opencv.point(k, X, Y, Z, J, want, True)
    if code == KB4:
        return kb4.point(k, X, Y, Z, J, want)
    return ds.point(k, X, Y, Z, J, want)


@numba.njit(inline="always")
def lens_unproject_point(code, k, u, v):  # pragma: no cover - compiled
    """Direction (X, Y, Z, ok) of pixel (u, v) (Z = 1 for the OpenCV models, unit otherwise)."""
    if code == OPENCV5:
        return opencv.unproject_point(k, u, v, False)
    if code == OPENCV8:
        return opencv.unproject_point(k, u, v, True)
    if code == KB4:
        return kb4.unproject_point(k, u, v)
    return ds.unproject_point(k, u, v)
