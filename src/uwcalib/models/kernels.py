"""The compiled kernels every stage uses, over any lens model (dispatched by its integer code).

``point(code, k, X, Y, Z, J, want)`` selects the model's one implementation of its forward map
(:mod:`.opencv`, :mod:`.kb4`, :mod:`.ds`); ``unproject(code, k, u, v)`` its inverse. The batched
entry points below loop over candidates and points without temporaries:

- :func:`project` — pixels (P, M, 2) of camera-frame points under P parameter vectors;
- :func:`jacobians` — pixels, d/dpoint and d/dparams of one camera at M points (LM, σ);
- :func:`unproject` — unit ray directions of M pixels;
- :func:`score` — a metric of the reprojection error of P candidates (the fixed-pose fitness).

Each has a parallel (over candidates) and a serial variant; :func:`.._common.pick` chooses by the
amount of work (:data:`._common.SERIAL_BELOW`). Each is compiled per model, on first use, with the
model's own forward map and inverse in place of the dispatch over every model
(:func:`model_functions`): numba types and lowers every branch a kernel inlines, so one kernel
over all the models (four lenses, each also behind two ports) took 15 times longer to compile
than one model's (measured on a loaded machine: 203 s against 13 s for :func:`project`); a run
now compiles only the model it uses (issue 21).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import ds, housing, kb4, opencv
from ._common import FASTMATH, _clone, compile_pair, pick

from .lenses import DS, KB4, OPENCV5, OPENCV8, lens_point, lens_unproject_point


@numba.njit(inline="always", fastmath=FASTMATH)
def point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    """Pixel (u, v, ok) of camera-frame point (X, Y, Z) under any model: a lens
    (:func:`.lenses.lens_point`) or a housing wrapping one (:func:`.housing.housing_point`)."""
    if code >= housing.STRIDE:
        return housing.housing_point(code, k, X, Y, Z, J, want)
    return lens_point(code, k, X, Y, Z, J, want)


@numba.njit(inline="always")
def unproject_point(code, k, u, v):  # pragma: no cover - compiled
    """Direction (X, Y, Z, ok) of the ray a pixel sees *leaving the lens* (for a housing, in the
    air behind its port: the refraction is not applied; :func:`unproject_ray` applies it)."""
    return lens_unproject_point(code % housing.STRIDE, k, u, v)


@numba.njit(inline="always")
def unproject_ray(code, k, u, v):  # pragma: no cover - compiled
    """The ray of pixel (u, v) where it meets the scene: origin (ox, oy, oz), unit direction
    (dx, dy, dz), ok — from the centre for a lens, from the port's outer surface for a housing."""
    X, Y, Z, ok = lens_unproject_point(code % housing.STRIDE, k, u, v)
    n = math.sqrt(X * X + Y * Y + Z * Z)
    X, Y, Z = X / n, Y / n, Z / n
    if code < housing.STRIDE:
        return 0.0, 0.0, 0.0, X, Y, Z, ok
    ox, oy, oz, dx, dy, dz, traced = housing.trace(code, k, X, Y, Z)
    return ox, oy, oz, dx, dy, dz, ok and traced


def _project(code, params, points, out, ok):  # pragma: no cover - compiled
    J = np.empty((2, 1))
    for p in numba.prange(params.shape[0]):
        k = params[p]
        for m in range(points.shape[0]):
            u, v, good = point(code, k, points[m, 0], points[m, 1], points[m, 2], J, 0)
            out[p, m, 0] = u if good else np.nan
            out[p, m, 1] = v if good else np.nan
            ok[p, m] = good


def _jacobians(code, k, points, out, J, ok):  # pragma: no cover - compiled
    for m in numba.prange(points.shape[0]):
        u, v, good = point(code, k, points[m, 0], points[m, 1], points[m, 2], J[m], 2)
        out[m, 0] = u
        out[m, 1] = v
        ok[m] = good


def _unproject(code, k, pixels, out, ok):  # pragma: no cover - compiled
    for m in numba.prange(pixels.shape[0]):
        X, Y, Z, good = unproject_point(code, k, pixels[m, 0], pixels[m, 1])
        out[m, 0], out[m, 1], out[m, 2] = X, Y, Z
        ok[m] = good


def _unproject_rays(code, k, pixels, out, ok):  # pragma: no cover - compiled
    for m in numba.prange(pixels.shape[0]):
        ox, oy, oz, dx, dy, dz, good = unproject_ray(code, k, pixels[m, 0], pixels[m, 1])
        out[m, 0], out[m, 1], out[m, 2], out[m, 3], out[m, 4], out[m, 5] = ox, oy, oz, dx, dy, dz
        ok[m] = good


@numba.njit(inline="always")
def reduce_metric(metric, total_dist, total_sq, tutorial, n_points, n_views):  # pragma: no cover - compiled
    """The metric (0 sum, 1 mean, 2 rms, 3 tutorial) from the sums a kernel accumulated: Σ‖e‖,
    Σ‖e‖², Σ_views √(Σ‖e‖²)/N_view — the one place the reductions are written."""
    if metric == 0:
        return total_dist
    if metric == 1:
        return total_dist / n_points
    if metric == 2:
        return math.sqrt(total_sq / n_points)
    return tutorial / n_views


MODEL_CODE = -1  # replaced by each model's code in its compiled copies (model_functions)


def _score(code, params, X, Y, Z, U, V, view_start, metric):  # pragma: no cover - compiled
    """params (P, D); X, Y, Z (M,) the camera-frame points; U, V (M,) the detected pixels;
    view_start (V + 1,) → (P,). Separate contiguous coordinate arrays: the loops vectorise
    (measured: 3× against (M, 3) rows).

    metric: 0 sum, 1 mean, 2 rms, 3 tutorial (:data:`uwcalib.objective.METRICS`). A candidate
    under which a corner leaves the model's domain, or whose error overflows, scores inf.
    Compiled once per model (:func:`model_kernels`: ``point`` is that model's map, ``MODEL_CODE``
    its code; the argument ``code`` is ignored); one loop per metric, nothing else branching inside it."""
    code = MODEL_CODE
    n_candidates = params.shape[0]
    n_points = X.shape[0]
    n_views = view_start.shape[0] - 1
    out = np.empty(n_candidates)
    for p in numba.prange(n_candidates):
        k = params[p]
        J = np.empty((2, 1))
        total_dist = 0.0
        total_sq = 0.0
        tutorial = 0.0
        bad = False
        if metric == 3:
            for v in range(n_views):
                view_sq = 0.0
                for m in range(view_start[v], view_start[v + 1]):
                    u, w, good = point(code, k, X[m], Y[m], Z[m], J, 0)
                    bad |= not good
                    du = u - U[m]
                    dv = w - V[m]
                    view_sq += du * du + dv * dv
                tutorial += math.sqrt(view_sq) / (view_start[v + 1] - view_start[v])
        elif metric == 2:
            for m in range(n_points):
                u, w, good = point(code, k, X[m], Y[m], Z[m], J, 0)
                bad |= not good
                du = u - U[m]
                dv = w - V[m]
                total_sq += du * du + dv * dv
        else:
            for m in range(n_points):
                u, w, good = point(code, k, X[m], Y[m], Z[m], J, 0)
                bad |= not good
                du = u - U[m]
                dv = w - V[m]
                total_dist += math.sqrt(du * du + dv * dv)
        value = reduce_metric(metric, total_dist, total_sq, tutorial, n_points, n_views)
        out[p] = value if (not bad and math.isfinite(value)) else np.inf
    return out


# --- per-model variants: one model's maps in place of the dispatch (the same arithmetic) ---------

@numba.njit(inline="always", fastmath=FASTMATH)
def _opencv5_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    return opencv.point(k, X, Y, Z, J, want, False)


@numba.njit(inline="always", fastmath=FASTMATH)
def _opencv8_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    return opencv.point(k, X, Y, Z, J, want, True)


@numba.njit(inline="always", fastmath=FASTMATH)
def _kb4_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    return kb4.point(k, X, Y, Z, J, want)


@numba.njit(inline="always", fastmath=FASTMATH)
def _ds_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    return ds.point(k, X, Y, Z, J, want)


HOUSING_POINT = None  # replaced by each housing's compiled housing.housing_point (model_functions)


def _housed_point(code, k, X, Y, Z, J, want):  # pragma: no cover - compiled
    return HOUSING_POINT(code, k, X, Y, Z, J, want)  # not inlined: compiled once per housing


@numba.njit(inline="always")
def _opencv5_unproject(code, k, u, v):  # pragma: no cover - compiled
    return opencv.unproject_point(k, u, v, False)


@numba.njit(inline="always")
def _opencv8_unproject(code, k, u, v):  # pragma: no cover - compiled
    return opencv.unproject_point(k, u, v, True)


@numba.njit(inline="always")
def _kb4_unproject(code, k, u, v):  # pragma: no cover - compiled
    return kb4.unproject_point(k, u, v)


@numba.njit(inline="always")
def _ds_unproject(code, k, u, v):  # pragma: no cover - compiled
    return ds.unproject_point(k, u, v)


_LENS_POINT = {OPENCV5: _opencv5_point, OPENCV8: _opencv8_point, KB4: _kb4_point, DS: _ds_point}
_LENS_UNPROJECT = {OPENCV5: _opencv5_unproject, OPENCV8: _opencv8_unproject, KB4: _kb4_unproject, DS: _ds_unproject}
_MODEL_FUNCTIONS: dict[int, dict] = {}


def model_functions(code: int) -> dict:
    """The inline functions ``point``, ``unproject_point``, ``unproject_ray`` of model ``code``
    alone (signatures as the dispatching ones above): a kernel cloned with these as its globals
    (:func:`.._common.compile_pair`'s ``constants``) compiles that model only."""
    if code not in _MODEL_FUNCTIONS:
        lens = code % housing.STRIDE
        ray = numba.njit(inline="always")(_clone(
            _unproject_ray_of, f"_model{code}", {"unproject_point": _LENS_UNPROJECT[lens], "HOUSED": code >= housing.STRIDE}))
        point = _LENS_POINT[lens]
        if code >= housing.STRIDE:  # the port's ray, then this lens alone
            through_port = numba.njit(cache=True, fastmath=FASTMATH)(
                _clone(housing.housing_point.py_func, f"_model{code}", {"lens_point": point}))
            point = numba.njit(inline="always", fastmath=FASTMATH)(
                _clone(_housed_point, f"_model{code}", {"HOUSING_POINT": through_port}))
        _MODEL_FUNCTIONS[code] = {"point": point,
                                  "unproject_point": _LENS_UNPROJECT[lens], "unproject_ray": ray, "MODEL_CODE": code}
    return _MODEL_FUNCTIONS[code]


HOUSED = False  # replaced in each model's copy of _unproject_ray_of


def _unproject_ray_of(code, k, u, v):  # pragma: no cover - compiled
    """:func:`unproject_ray` of one model (``unproject_point`` and ``HOUSED`` its constants)."""
    X, Y, Z, ok = unproject_point(code, k, u, v)
    n = math.sqrt(X * X + Y * Y + Z * Z)
    X, Y, Z = X / n, Y / n, Z / n
    if not HOUSED:
        return 0.0, 0.0, 0.0, X, Y, Z, ok
    ox, oy, oz, dx, dy, dz, traced = housing.trace(code, k, X, Y, Z)
    return ox, oy, oz, dx, dy, dz, ok and traced


_OPTIONS = {_project: {"fastmath": FASTMATH}, _jacobians: {"fastmath": FASTMATH}, _unproject: {}, _unproject_rays: {},
            _score: {"fastmath": FASTMATH}}
_PAIRS: dict[tuple[str, int], tuple] = {}


def model_kernels(kernel, code: int):
    """The (parallel, serial) variants of ``kernel`` (one of this module's batched loops) for
    model ``code``: compiled on first use (each variant on its first call), cached on disk."""
    key = (kernel.__name__, code)
    if key not in _PAIRS:
        _PAIRS[key] = compile_pair(kernel, constants=model_functions(code), suffix=f"_model{code}", **_OPTIONS[kernel])
    return _PAIRS[key]


def score_kernels(code: int):
    """The (parallel, serial) fixed-pose scoring kernels of model ``code`` (compiled on first use,
    cached on disk)."""
    return model_kernels(_score, code)


def project(code: int, params: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """params (P, D), points (M, 3) camera frame → pixels (P, M, 2) (NaN outside the model's
    domain) and ok (P, M)."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty((params.shape[0], points.shape[0], 2))
    ok = np.empty((params.shape[0], points.shape[0]), dtype=np.bool_)
    pick(model_kernels(_project, code), params.shape[0] * points.shape[0])(code, params, points, out, ok)
    return out, ok


def jacobians(code: int, params: np.ndarray, points: np.ndarray):
    """One camera (D,) at points (M, 3) → pixels (M, 2), J (M, 2, 3 + D) (d/dpoint | d/dparams),
    ok (M,)."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty((points.shape[0], 2))
    J = np.zeros((points.shape[0], 2, 3 + params.shape[0]))
    ok = np.empty(points.shape[0], dtype=np.bool_)
    pick(model_kernels(_jacobians, code), 4 * points.shape[0])(code, params, points, out, J, ok)
    return out, J, ok


def unproject_rays(code: int, params: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One camera (D,), pixels (M, 2) → ray origins (M, 3), unit directions (M, 3) where the rays
    meet the scene (a housing's: outside its port), ok (M,)."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    pixels = np.ascontiguousarray(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
    out = np.empty((pixels.shape[0], 6))
    ok = np.empty(pixels.shape[0], dtype=np.bool_)
    pick(model_kernels(_unproject_rays, code), 30 * pixels.shape[0])(code, params, pixels, out, ok)
    return out[:, :3], out[:, 3:], ok


def unproject(code: int, params: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One camera (D,), pixels (M, 2) → directions (M, 3) (unit for fisheye models, Z = 1 for the
    OpenCV ones) and ok (M,)."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    pixels = np.ascontiguousarray(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
    out = np.empty((pixels.shape[0], 3))
    ok = np.empty(pixels.shape[0], dtype=np.bool_)
    pick(model_kernels(_unproject, code), 8 * pixels.shape[0])(code, params, pixels, out, ok)
    return out, ok
