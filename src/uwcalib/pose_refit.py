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
populations are scored in one compiled call, candidates in parallel.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .camera import N_PARAMS
from .objective import METRICS, _METRIC_CODE, check_metric
from .observations import Observations

GAUSS_NEWTON_STEPS = 3


@numba.njit(inline="always", cache=True)
def _point(theta, X, Y, Z, R, t, u_obs, v_obs, J, r):  # pragma: no cover - compiled
    """Residual r (2,) = projected − observed of board point (X, Y, Z) and its Jacobian J (2, 6)
    with respect to (ω, δt). Returns False when the point is behind the camera."""
    ax = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z  # a = R X
    ay = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z
    az = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z
    cx, cy, cz = ax + t[0], ay + t[1], az + t[2]
    if cz <= 0.0:
        return False
    iz = 1.0 / cz
    x, y = cx * iz, cy * iz
    k1, k2, k3, p1, p2 = theta[4], theta[5], theta[6], theta[7], theta[8]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    d_radial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    r[0] = theta[0] * xd + theta[2] - u_obs
    r[1] = theta[1] * yd + theta[3] - v_obs
    # d(u, v)/d(x, y)
    a11 = theta[0] * (radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x)
    off = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
    a12 = theta[0] * off
    a21 = theta[1] * off
    a22 = theta[1] * (radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x)
    # d(u, v)/d(camera point) = A · [[1/Z, 0, −x/Z], [0, 1/Z, −y/Z]]
    g0 = (a11 * iz, a12 * iz, -(a11 * x + a12 * y) * iz)
    g1 = (a21 * iz, a22 * iz, -(a21 * x + a22 * y) * iz)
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
    E = np.empty((3, 3))
    E[0, 0], E[0, 1], E[0, 2] = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
    E[1, 0], E[1, 1], E[1, 2] = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
    E[2, 0], E[2, 1], E[2, 2] = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
    out = E @ R
    for i in range(3):
        for j in range(3):
            R[i, j] = out[i, j]


@numba.njit(cache=True)
def _homography_pose(theta, H, R, t):  # pragma: no cover - compiled
    """Pose from a board→pixel homography H (3, 3) and θ's camera matrix (distortion ignored)."""
    fx, fy, u0, v0 = theta[0], theta[1], theta[2], theta[3]
    M = np.empty((3, 3))
    for j in range(3):
        M[0, j] = (H[0, j] - u0 * H[2, j]) / fx
        M[1, j] = (H[1, j] - v0 * H[2, j]) / fy
        M[2, j] = H[2, j]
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
    U, _, Vt = np.linalg.svd(Q)
    out = U @ Vt
    for i in range(3):
        for j in range(3):
            R[i, j] = out[i, j]


@numba.njit(parallel=True, cache=True)
def _score_refit(thetas, board, observed, view_start, R0, t0, homographies, use_homography,
                 steps, metric, out_R, out_t, keep_poses):  # pragma: no cover - compiled
    n_candidates = thetas.shape[0]
    n_views = view_start.shape[0] - 1
    n_points = board.shape[0]
    out = np.empty(n_candidates)
    for p in numba.prange(n_candidates):
        theta = thetas[p]
        J = np.empty((2, 6))
        r = np.empty(2)
        total_dist = 0.0
        total_sq = 0.0
        tutorial = 0.0
        bad = False
        for v in range(n_views):
            R = np.empty((3, 3))
            t = np.empty(3)
            if use_homography:
                _homography_pose(theta, homographies[v], R, t)
            else:
                R[:, :] = R0[v]
                t[:] = t0[v]
            for _ in range(steps):
                JtJ = np.zeros((6, 6))
                Jtr = np.zeros(6)
                for m in range(view_start[v], view_start[v + 1]):
                    if not _point(theta, board[m, 0], board[m, 1], board[m, 2], R, t, observed[m, 0], observed[m, 1], J, r):
                        continue
                    for i in range(6):
                        Jtr[i] += J[0, i] * r[0] + J[1, i] * r[1]
                        for k in range(i, 6):
                            JtJ[i, k] += J[0, i] * J[0, k] + J[1, i] * J[1, k]
                for i in range(6):
                    for k in range(i):
                        JtJ[i, k] = JtJ[k, i]
                    JtJ[i, i] += 1e-12 * (1.0 + JtJ[i, i])
                if not np.all(np.isfinite(JtJ)) or not np.all(np.isfinite(Jtr)):
                    bad = True
                    break
                delta = np.linalg.solve(JtJ, -Jtr)
                _rotate(R, delta[:3])
                t[0] += delta[3]
                t[1] += delta[4]
                t[2] += delta[5]
            view_sq = 0.0
            for m in range(view_start[v], view_start[v + 1]):
                if not _point(theta, board[m, 0], board[m, 1], board[m, 2], R, t, observed[m, 0], observed[m, 1], J, r):
                    bad = True
                    break
                sq = r[0] * r[0] + r[1] * r[1]
                view_sq += sq
                total_sq += sq
                total_dist += math.sqrt(sq)
            tutorial += math.sqrt(view_sq) / (view_start[v + 1] - view_start[v])
            if keep_poses:
                out_R[p, v] = R
                out_t[p, v] = t
        if metric == 0:
            value = total_dist
        elif metric == 1:
            value = total_dist / n_points
        elif metric == 2:
            value = math.sqrt(total_sq / n_points)
        else:
            value = tutorial / n_views
        out[p] = value if (not bad and np.isfinite(value)) else np.inf
    return out


def _rodrigues_many(rvecs) -> np.ndarray:
    import cv2

    return np.stack([cv2.Rodrigues(np.asarray(r, float).reshape(3, 1))[0] for r in rvecs])


def view_homographies(obs: Observations) -> np.ndarray:
    """(V, 3, 3) board-plane → pixel homographies (distortion ignored), one per view."""
    import cv2

    out = []
    for obj, img in zip(obs.object_points, obs.image_points):
        H, _ = cv2.findHomography(obj[:, :2], img, 0)
        if H is None:
            raise ValueError("degenerate view: no homography")
        out.append(H)
    return np.stack(out)


class RefitObjective:
    """``f(thetas (P, 9)) -> (P,)`` with every view's pose re-solved per candidate.

    obs: the corners; rvecs, tvecs: (V, 3) starting poses (Zhang's), or ``None`` to start each
    candidate's poses from the views' homographies (no Zhang needed). steps: Gauss–Newton steps per
    view. Counts candidates in :attr:`nfev`.
    """

    def __init__(self, obs: Observations, rvecs=None, tvecs=None, metric: str = "mean",
                 steps: int | None = None):
        self.metric = check_metric(metric)
        self.board = np.ascontiguousarray(np.concatenate(obs.object_points))
        self.observed = np.ascontiguousarray(np.concatenate(obs.image_points))
        self.points_per_view = np.array([len(p) for p in obs.image_points], dtype=np.int64)
        self.view_start = np.concatenate([[0], np.cumsum(self.points_per_view)]).astype(np.int64)
        self.n_views = obs.n_views
        self.n_points = int(self.points_per_view.sum())
        self.from_homographies = rvecs is None
        if self.from_homographies:
            self.homographies = view_homographies(obs)
            self.R0 = np.zeros((self.n_views, 3, 3))
            self.t0 = np.zeros((self.n_views, 3))
        else:
            self.homographies = np.zeros((self.n_views, 3, 3))
            self.R0 = _rodrigues_many(np.asarray(rvecs, float).reshape(-1, 3))
            self.t0 = np.asarray(tvecs, float).reshape(-1, 3).copy()
        self.steps = int(steps if steps is not None else (GAUSS_NEWTON_STEPS + (3 if self.from_homographies else 0)))
        self.nfev = 0

    def _run(self, thetas, metric, keep_poses=False):
        batch = np.ascontiguousarray(np.atleast_2d(np.asarray(thetas, dtype=np.float64)))
        if batch.shape[1] != N_PARAMS:
            raise ValueError(f"candidates must have shape (P, {N_PARAMS}), got {batch.shape}")
        shape = (batch.shape[0], self.n_views) if keep_poses else (1, 1)
        out_R, out_t = np.zeros(shape + (3, 3)), np.zeros(shape + (3,))
        values = _score_refit(batch, self.board, self.observed, self.view_start, self.R0, self.t0,
                              self.homographies, self.from_homographies, self.steps,
                              _METRIC_CODE[check_metric(metric)], out_R, out_t, keep_poses)
        return values, out_R, out_t

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        return self.evaluate(thetas, self.metric)

    def evaluate(self, thetas: np.ndarray, metric: str) -> np.ndarray:
        single = np.asarray(thetas).ndim == 1
        values, _, _ = self._run(thetas, metric)
        self.nfev += 1 if single else len(values)
        return float(values[0]) if single else values

    def poses(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The re-solved poses of one candidate: rvecs (V, 3), tvecs (V, 3)."""
        import cv2

        _, R, t = self._run(theta, "rms", keep_poses=True)
        rvecs = np.stack([cv2.Rodrigues(Rv)[0].ravel() for Rv in R[0]])
        return rvecs, t[0].copy()

    def metrics(self, theta: np.ndarray) -> dict[str, float]:
        """Every metric of one candidate with its re-solved poses (not counted)."""
        return {m: float(self._run(theta, m)[0][0]) for m in METRICS}


_point_py = numba.njit(cache=True)(_point.py_func)  # callable from Python (the inline one is not)


def point_residual_jacobian(theta, board_point, R, t, observed):
    """Residual (2,) and pose Jacobian (2, 6) of one point — for tests against finite differences."""
    J, r = np.zeros((2, 6)), np.zeros(2)
    ok = _point_py(np.asarray(theta, float), float(board_point[0]), float(board_point[1]), float(board_point[2]),
                np.ascontiguousarray(R, dtype=float), np.asarray(t, float), float(observed[0]), float(observed[1]), J, r)
    return r, J, ok
