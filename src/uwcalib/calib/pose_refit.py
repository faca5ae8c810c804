"""The pose-refit objective: each candidate's error after every view's pose is re-solved for it.

Du et al.'s Eq. 12 writes the reprojection error as a function of the intrinsics *and* each view's
R, T. With the poses frozen at Zhang's (:mod:`.objective`), Zhang's intrinsics are already the
optimum and a metaheuristic can only tie them; with the poses re-solved per candidate, a candidate
is scored on the same objective OpenCV's joint Levenberg–Marquardt minimises, so the two can be
compared on equal terms, and a start without Zhang becomes possible.

For each candidate θ and view v, starting from a given pose (Zhang's, or one decomposed from the
view's homography with θ's camera matrix), ``gauss_newton_steps`` Gauss–Newton steps minimise
Σ_j ‖p̂_vj(θ, R_v, t_v) − p_vj‖² over the 6 pose parameters (left-multiplied rotation update
``R ← exp([ω]×) R``, ``t ← t + δt``), with the analytic Jacobian of OpenCV's model; then the
metric (any of :data:`~uwcalib.objective.METRICS`) is computed with the re-solved poses. Whole
populations are scored in one compiled call. Any lens model of :mod:`uwcalib.models`: the pose
Jacobian is the model's own d(pixel)/d(point) (:func:`uwcalib.models.kernels.point`).

Starting poses without a calibration (``rvecs=None``): for the pinhole models, from each view's
board → pixel homography and the candidate's camera matrix (distortion ignored); for the fisheye
models, from a homography fitted per candidate to the board → *unprojected* corner directions
(the candidate's own inverse map; directions within 80° of the axis; Hartley-normalised DLT).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..core.geometry import rotations, rvecs_from_rotations
from ..models import OPENCV5, get_model
from ..models._common import _clone, compile_pair, pick, solve_small
from ..models.kernels import model_functions, point, reduce_metric, unproject_point
from .objective import METRICS, check_metric, metric_code
from ..core.observations import Observations

GAUSS_NEWTON_STEPS = 3
#: starting-pose modes of the kernel
_GIVEN, _PIXEL_HOMOGRAPHY, _RAY_HOMOGRAPHY = 0, 1, 2
_MIN_RAY_Z = 0.17  # cos 80°: directions used for a ray homography
_RAY_HOMOGRAPHY_POINTS = 16  # about this many corners per view fit it


@numba.njit(inline="always")
def _point(code, k, X, Y, Z, R, t, u_obs, v_obs, J, r, Jm):  # pragma: no cover - compiled
    """Residual r (2,) = projected − observed of board point (X, Y, Z) and its Jacobian J (2, 6)
    with respect to (ω, δt). Returns False when the point leaves the model's domain."""
    ax = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z  # a = R X
    ay = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z
    az = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z
    u, v, ok = point(code, k, ax + t[0], ay + t[1], az + t[2], Jm, 1)
    if not ok:
        return False
    r[0] = u - u_obs
    r[1] = v - v_obs
    g0 = (Jm[0, 0], Jm[0, 1], Jm[0, 2])  # d(u, v)/d(camera point)
    g1 = (Jm[1, 0], Jm[1, 1], Jm[1, 2])
    # d(camera point)/dω = −[a]×  (ω × a),  d(camera point)/dδt = I
    J[0, 0] = g0[1] * (-az) + g0[2] * ay
    J[0, 1] = g0[0] * az + g0[2] * (-ax)
    J[0, 2] = g0[0] * (-ay) + g0[1] * ax
    J[1, 0] = g1[1] * (-az) + g1[2] * ay
    J[1, 1] = g1[0] * az + g1[2] * (-ax)
    J[1, 2] = g1[0] * (-ay) + g1[1] * ax
    J[0, 3], J[0, 4], J[0, 5] = g0[0], g0[1], g0[2]
    J[1, 3], J[1, 4], J[1, 5] = g1[0], g1[1], g1[2]
    return True


@numba.njit(inline="always", cache=True)
def _rotate(R, w):  # pragma: no cover - compiled
    """R ← exp([w]×) R (Rodrigues), in place."""
    angle = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if angle < 1e-300:
        return
    kx, ky, kz = w[0] / angle, w[1] / angle, w[2] / angle
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    e00, e01, e02 = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
    e10, e11, e12 = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
    e20, e21, e22 = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
    # E @ R by hand, a column at a time (no temporary array: no allocation, no BLAS call)
    for j in range(3):
        r0, r1, r2 = R[0, j], R[1, j], R[2, j]
        R[0, j] = e00 * r0 + e01 * r1 + e02 * r2
        R[1, j] = e10 * r0 + e11 * r1 + e12 * r2
        R[2, j] = e20 * r0 + e21 * r1 + e22 * r2


@numba.njit(inline="always")
def _pose_from_normalised_homography(M, R, t):  # pragma: no cover - compiled
    """Pose (R, t) from a board-plane → normalised-image homography M (3, 3) (K = I): the first
    two columns scaled to unit length, the third their cross product, then the nearest rotation
    (polar decomposition by Newton's iteration R ← (R + R⁻ᵀ)/2, no LAPACK call)."""
    scale = 1.0 / math.sqrt(M[0, 0] ** 2 + M[1, 0] ** 2 + M[2, 0] ** 2)
    if M[2, 2] * scale < 0:  # the board in front of the camera
        scale = -scale
    Q = np.empty((3, 3))
    for i in range(3):
        Q[i, 0], Q[i, 1] = M[i, 0] * scale, M[i, 1] * scale
        t[i] = M[i, 2] * scale
    Q[0, 2] = Q[1, 0] * Q[2, 1] - Q[2, 0] * Q[1, 1]
    Q[1, 2] = Q[2, 0] * Q[0, 1] - Q[0, 0] * Q[2, 1]
    Q[2, 2] = Q[0, 0] * Q[1, 1] - Q[1, 0] * Q[0, 1]
    for _ in range(30):
        # inverse transpose of Q by cofactors
        c00 = Q[1, 1] * Q[2, 2] - Q[1, 2] * Q[2, 1]
        c01 = Q[1, 2] * Q[2, 0] - Q[1, 0] * Q[2, 2]
        c02 = Q[1, 0] * Q[2, 1] - Q[1, 1] * Q[2, 0]
        c10 = Q[0, 2] * Q[2, 1] - Q[0, 1] * Q[2, 2]
        c11 = Q[0, 0] * Q[2, 2] - Q[0, 2] * Q[2, 0]
        c12 = Q[0, 1] * Q[2, 0] - Q[0, 0] * Q[2, 1]
        c20 = Q[0, 1] * Q[1, 2] - Q[0, 2] * Q[1, 1]
        c21 = Q[0, 2] * Q[1, 0] - Q[0, 0] * Q[1, 2]
        c22 = Q[0, 0] * Q[1, 1] - Q[0, 1] * Q[1, 0]
        det = Q[0, 0] * c00 + Q[0, 1] * c01 + Q[0, 2] * c02
        if det == 0.0 or not math.isfinite(det):
            break
        inv = 1.0 / det
        change = 0.0
        for i, row in enumerate(((c00, c01, c02), (c10, c11, c12), (c20, c21, c22))):
            for j in range(3):
                new = 0.5 * (Q[i, j] + row[j] * inv)
                change = max(change, abs(new - Q[i, j]))
                Q[i, j] = new
        if change < 1e-15:
            break
    for i in range(3):
        for j in range(3):
            R[i, j] = Q[i, j]


@numba.njit(cache=True)
def _homography_pose(k, H, R, t):  # pragma: no cover - compiled
    """Pose from a board→pixel homography H (3, 3) and k's camera matrix (distortion ignored)."""
    fx, fy, u0, v0 = k[0], k[1], k[2], k[3]
    M = np.empty((3, 3))
    for j in range(3):
        M[0, j] = (H[0, j] - u0 * H[2, j]) / fx
        M[1, j] = (H[1, j] - v0 * H[2, j]) / fy
        M[2, j] = H[2, j]
    _pose_from_normalised_homography(M, R, t)


@numba.njit(cache=True)
def _ray_homography_pose(code, k, board, observed, lo, hi, T, R, t):  # pragma: no cover - compiled
    """Pose from the homography of board points → the candidate's unprojected directions of the
    observed corners ``lo:hi`` (linear least squares with h₃₃ = 1 on Hartley-normalised board
    coordinates T (3, 3), about 16 corners spread over the view). Returns False when fewer than 4
    corners have a usable direction or the system is singular."""
    A = np.zeros((8, 8))
    b = np.zeros(8)
    row = np.empty(8)
    used = 0
    stride = max(1, (hi - lo) // _RAY_HOMOGRAPHY_POINTS)  # a start needs a spread, not every corner
    for m in range(lo, hi, stride):
        X, Y, Z, ok = unproject_point(code, k, observed[m, 0], observed[m, 1])
        n = math.sqrt(X * X + Y * Y + Z * Z)
        if not ok or not Z > _MIN_RAY_Z * n:
            continue
        x, y = X / Z, Y / Z
        bx = T[0, 0] * board[m, 0] + T[0, 2]
        by = T[1, 1] * board[m, 1] + T[1, 2]
        for rep in range(2):
            if rep == 0:  # [b, 1, 0, 0, 0, −x b] h = x
                row[0], row[1], row[2], row[3], row[4], row[5] = bx, by, 1.0, 0.0, 0.0, 0.0
                row[6], row[7] = -x * bx, -x * by
                rhs = x
            else:  # [0, 0, 0, b, 1, −y b] h = y
                row[0], row[1], row[2], row[3], row[4], row[5] = 0.0, 0.0, 0.0, bx, by, 1.0
                row[6], row[7] = -y * bx, -y * by
                rhs = y
            for i in range(8):
                b[i] += row[i] * rhs
                for j in range(8):
                    A[i, j] += row[i] * row[j]
        used += 1
    if used < 4:
        return False
    h = np.empty(8)
    if not solve_small(A, b, h):
        return False
    Hn = np.empty((3, 3))
    Hn[0, 0], Hn[0, 1], Hn[0, 2] = h[0], h[1], h[2]
    Hn[1, 0], Hn[1, 1], Hn[1, 2] = h[3], h[4], h[5]
    Hn[2, 0], Hn[2, 1], Hn[2, 2] = h[6], h[7], 1.0
    M = np.empty((3, 3))  # Hn @ T: undo the board normalisation
    for i in range(3):
        for j in range(3):
            M[i, j] = Hn[i, 0] * T[0, j] + Hn[i, 1] * T[1, j] + Hn[i, 2] * T[2, j]
    _pose_from_normalised_homography(M, R, t)
    return True


def _score_refit(code, params, board, observed, view_start, starts, steps, metric, kept):  # pragma: no cover - compiled
    """The refit objective of P candidates params (P, D): every view's pose started (``starts``:
    (R0 (V, 3, 3), t0 (V, 3), homographies (V, 3, 3), board normalisations (V, 3, 3), start mode):
    given, from the pixel homography, or from the candidate's ray homography), ``steps``
    Gauss-Newton steps, then the metric of the residuals → (P,); ``kept``: (out_R (P, V, 3, 3),
    out_t (P, V, 3), keep_poses), the final poses written there when keep_poses. A loop over the
    candidates, each scored by :func:`_refit_candidate`, compiled once and called by the parallel
    and the serial variant alike (the body inlined in each cost a second compilation of it: 19-22 s
    per model on 2 cores, issue 21)."""
    n_candidates = params.shape[0]
    out = np.empty(n_candidates)
    for p in numba.prange(n_candidates):
        out[p] = _refit_candidate(code, params[p], board, observed, view_start, starts, steps, metric, kept, p)
    return out


def _refit_candidate(code, k, board, observed, view_start, starts, steps, metric, kept, p):  # pragma: no cover - compiled
    """:func:`_score_refit`'s score of candidate ``p``, params ``k`` (D,). Written for the compiler
    as much as for the reader (issue 21: kb4's serial copy compiled in 30 s, then 16 s): no slice
    assignments of arrays (each compiles numba's shape-mismatch message), no matrix products (BLAS
    calls), one call site of the inlined model map."""
    R0, t0, homographies, board_norm, start_mode = starts
    out_R, out_t, keep_poses = kept
    n_views = view_start.shape[0] - 1
    n_points = board.shape[0]
    J = np.empty((2, 6))
    Jm = np.empty((2, 3))
    r = np.empty(2)
    delta = np.empty(6)
    R = np.empty((3, 3))  # the view's pose, and the Gauss-Newton system: allocated once per
    t = np.empty(3)  # candidate (an allocation per view cost time on every thread)
    JtJ = np.zeros((6, 6))
    Jtr = np.zeros(6)
    total_dist = 0.0
    total_sq = 0.0
    tutorial = 0.0
    bad = False
    for v in range(n_views):
        if start_mode == _PIXEL_HOMOGRAPHY:
            _homography_pose(k, homographies[v], R, t)
        elif start_mode == _RAY_HOMOGRAPHY:
            if not _ray_homography_pose(code, k, board, observed, view_start[v], view_start[v + 1],
                                        board_norm[v], R, t):
                bad = True
                break
        else:  # element by element: a slice assignment compiles numba's shape-mismatch message (5 s)
            for i in range(3):
                t[i] = t0[v, i]
                for j in range(3):
                    R[i, j] = R0[v, i, j]
        # Gauss-Newton steps on the pose, then the residuals at the final pose: one pass over the
        # view's corners per step and one call site of _point (each is inlined: two took 40 % longer
        # to compile)
        view_sq = 0.0
        for step in range(steps + 1):
            last = step == steps
            for i in range(6):
                Jtr[i] = 0.0
                for c in range(6):
                    JtJ[i, c] = 0.0
            for m in range(view_start[v], view_start[v + 1]):
                ok = _point(code, k, board[m, 0], board[m, 1], board[m, 2], R, t, observed[m, 0], observed[m, 1],
                            J, r, Jm)
                if last:
                    if not ok:
                        bad = True
                        break
                    sq = r[0] * r[0] + r[1] * r[1]
                    view_sq += sq
                    total_sq += sq
                    total_dist += math.sqrt(sq)
                elif ok:
                    for i in range(6):
                        Jtr[i] += J[0, i] * r[0] + J[1, i] * r[1]
                        for c in range(i, 6):
                            JtJ[i, c] += J[0, i] * J[0, c] + J[1, i] * J[1, c]
            if last:
                break
            for i in range(6):
                for c in range(i):
                    JtJ[i, c] = JtJ[c, i]
                JtJ[i, i] += 1e-12 * (1.0 + JtJ[i, i])
            finite = True
            for i in range(6):
                finite &= math.isfinite(Jtr[i])
                for c in range(6):
                    finite &= math.isfinite(JtJ[i, c])
            for i in range(6):
                Jtr[i] = -Jtr[i]
            if not finite or not solve_small(JtJ, Jtr, delta):
                bad = True
                break
            _rotate(R, delta[:3])
            t[0] += delta[3]
            t[1] += delta[4]
            t[2] += delta[5]
        if bad and step < steps:  # a step failed: the candidate is out (its final residuals not needed)
            break
        tutorial += math.sqrt(view_sq) / (view_start[v + 1] - view_start[v])
        if keep_poses:
            for i in range(3):
                out_t[p, v, i] = t[i]
                for j in range(3):
                    out_R[p, v, i, j] = R[i, j]
    value = reduce_metric(metric, total_dist, total_sq, tutorial, n_points, n_views)
    return value if (not bad and np.isfinite(value)) else np.inf


_REFIT_KERNELS: dict[int, tuple] = {}


def refit_kernels(code: int):
    """The (parallel, serial) refit scoring kernels of model ``code``, with that model's maps in
    place of the dispatch over every model (:func:`.models.kernels.model_functions`: a run
    compiles only its own model); compiled on first use, cached on disk."""
    if code not in _REFIT_KERNELS:
        functions, suffix = model_functions(code), f"_model{code}"
        residual = numba.njit(inline="always")(_clone(_point.py_func, suffix, {"point": functions["point"]}))
        ray_pose = numba.njit(cache=True)(
            _clone(_ray_homography_pose.py_func, suffix, {"unproject_point": functions["unproject_point"]}))
        candidate = numba.njit(cache=True, error_model="numpy")(_clone(
            _refit_candidate, suffix, {"_point": residual, "_ray_homography_pose": ray_pose}))
        _REFIT_KERNELS[code] = compile_pair(_score_refit, constants={"_refit_candidate": candidate}, suffix=suffix)
    return _REFIT_KERNELS[code]


def view_homographies(obs: Observations) -> np.ndarray:
    """(V, 3, 3) board-plane → pixel homographies (distortion ignored), one per view."""
    import cv2

    from ..core.errors import InputError

    out = []
    for name, obj, img in zip(obs.names, obs.object_points, obs.image_points):
        H, _ = cv2.findHomography(obj[:, :2], img, 0)
        if H is None or not np.all(np.isfinite(H)):
            raise InputError(f"view {name}: degenerate corners (no board-to-image homography)")
        out.append(H)
    return np.stack(out)


def _board_normalisations(obs: Observations) -> np.ndarray:
    """(V, 3, 3) Hartley normalisations of each view's board points (centroid 0, mean distance √2)."""
    out = np.zeros((obs.n_views, 3, 3))
    for v, obj in enumerate(obs.object_points):
        centre = obj[:, :2].mean(axis=0)
        spread = np.sqrt(((obj[:, :2] - centre) ** 2).sum(axis=1)).mean()
        s = np.sqrt(2.0) / max(spread, 1e-12)
        out[v] = [[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]]
    return out


class RefitObjective:
    """``f(params (P, D)) -> (P,)`` with every view's pose re-solved per candidate.

    obs: the corners; rvecs, tvecs: (V, 3) starting poses (Zhang's), or ``None`` to start each
    candidate's poses from homographies (no calibration needed; see the module docstring).
    steps: Gauss–Newton steps per view. model: the lens model. Counts candidates in :attr:`nfev`.
    """

    def __init__(self, obs: Observations, rvecs=None, tvecs=None, metric: str = "mean",
                 steps: int | None = None, model=OPENCV5):
        self.metric = check_metric(metric)
        self.model = get_model(model)
        self.board = np.ascontiguousarray(np.concatenate(obs.object_points))
        self.observed = np.ascontiguousarray(np.concatenate(obs.image_points))
        self.points_per_view = np.array([len(p) for p in obs.image_points], dtype=np.int64)
        self.view_start = np.concatenate([[0], np.cumsum(self.points_per_view)]).astype(np.int64)
        self.n_views = obs.n_views
        self.n_points = int(self.points_per_view.sum())
        self.from_homographies = rvecs is None
        self.homographies = np.zeros((self.n_views, 3, 3))
        self.board_norm = np.zeros((self.n_views, 3, 3))
        self.R0 = np.zeros((self.n_views, 3, 3))
        self.t0 = np.zeros((self.n_views, 3))
        if not self.from_homographies:
            self.start_mode = _GIVEN
            self.R0 = rotations(np.asarray(rvecs, float).reshape(-1, 3))
            self.t0 = np.asarray(tvecs, float).reshape(-1, 3).copy()
        elif self.model.opencv == "pinhole":
            self.start_mode = _PIXEL_HOMOGRAPHY
            self.homographies = view_homographies(obs)
        else:
            self.start_mode = _RAY_HOMOGRAPHY
            self.board_norm = _board_normalisations(obs)
        # from a homography start: 3 more steps for the pinhole models (opencv5's figures), 1 more
        # from a ray homography, already a start through the candidate's own lens (measured: the
        # same optimum from every seed, at 4/7 of the cost)
        extra = {_GIVEN: 0, _PIXEL_HOMOGRAPHY: 3, _RAY_HOMOGRAPHY: 1}[self.start_mode]
        self.steps = int(steps if steps is not None else GAUSS_NEWTON_STEPS + extra)
        self.nfev = 0

    def _run(self, params, metric, keep_poses=False):
        batch = np.ascontiguousarray(np.atleast_2d(np.asarray(params, dtype=np.float64)))
        if batch.shape[1] != self.model.n_params:
            raise ValueError(f"candidates must have shape (P, {self.model.n_params}), got {batch.shape}")
        shape = (batch.shape[0], self.n_views) if keep_poses else (1, 1)
        out_R, out_t = np.zeros(shape + (3, 3)), np.zeros(shape + (3,))
        # a Gauss–Newton step costs about 18 point projections per corner (measured, opencv5)
        work = batch.shape[0] * self.n_points * (self.steps + 1) * 18
        values = pick(refit_kernels(self.model.code), work)(
            self.model.code, batch, self.board, self.observed, self.view_start,
            (self.R0, self.t0, self.homographies, self.board_norm, self.start_mode), self.steps, metric_code(metric),
            (out_R, out_t, bool(keep_poses)))
        return values, out_R, out_t

    def __call__(self, params: np.ndarray) -> np.ndarray:
        return self.evaluate(params, self.metric)

    def evaluate(self, params: np.ndarray, metric: str) -> np.ndarray:
        single = np.asarray(params).ndim == 1
        values, _, _ = self._run(params, metric)
        self.nfev += 1 if single else len(values)
        return float(values[0]) if single else values

    def poses(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The re-solved poses of one candidate: rvecs (V, 3), tvecs (V, 3)."""
        _, R, t = self._run(params, "rms", keep_poses=True)
        return rvecs_from_rotations(R[0]), t[0].copy()

    def metrics(self, params: np.ndarray) -> dict[str, float]:
        """Every metric of one candidate with its re-solved poses (not counted)."""
        return {m: float(self._run(params, m)[0][0]) for m in METRICS}


_POINT_PY: dict[int, object] = {}  # model code -> _point of that model alone, callable from Python


def _point_of(code: int):
    """:func:`_point` compiled for model ``code`` only (over every model's dispatch it took 23 s)."""
    if code not in _POINT_PY:
        _POINT_PY[code] = numba.njit(cache=True)(
            _clone(_point.py_func, f"_py_model{code}", {"point": model_functions(code)["point"]}))
    return _POINT_PY[code]


def point_residual_jacobian(params, board_point, R, t, observed, model=OPENCV5):
    """Residual (2,) and pose Jacobian (2, 6) of one point — for tests against finite differences."""
    J, r, Jm = np.zeros((2, 6)), np.zeros(2), np.zeros((2, 3))
    code = get_model(model).code
    ok = _point_of(code)(code, np.asarray(params, float), float(board_point[0]), float(board_point[1]),
                         float(board_point[2]), np.ascontiguousarray(R, dtype=float), np.asarray(t, float),
                         float(observed[0]), float(observed[1]), J, r, Jm)
    return r, J, ok
