"""Local least-squares solutions of the fixed-pose objective: the reference line of experiments.

With every view's pose held fixed, the reprojection error is a smooth function of the 9
intrinsics (away from zero residuals), minimised by a local solver started at Zhang's solution:

- ``rms`` — Σ‖e‖²: Zhang's own solution is already the optimum (OpenCV's LM minimises it jointly
  over intrinsics and poses, so the gradient in the intrinsics vanishes at fixed poses too); a
  Levenberg–Marquardt pass (scipy ``least_squares``) confirms it;
- ``sum`` / ``mean`` — Σ‖e_ij‖, by iteratively re-weighted least squares (IRLS): each step solves
  Σ w_ij ‖e_ij‖² with ``w_ij = 1/‖e_ij‖`` from the previous step (a majorise–minimise scheme that
  decreases Σ‖e‖ monotonically, Weiszfeld's idea);
- ``tutorial`` — Σ_i √(S_i)/N_i with S_i the view's Σ‖e‖², by IRLS with per-view weights
  ``1/(N_i √S_i)``.

This is "the best achievable value" an optimiser's result is compared with; the figure is local
(Zhang's basin), which on converged Zhang output is where every optimiser here ends.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .camera import distort_normalised
from .objective import ReprojectionObjective

_IRLS_STEPS = 60
_TINY = 1e-12  # px: floor of a residual norm in the weights


def fixed_pose_optimum(objective: ReprojectionObjective, theta0: np.ndarray, metric: str,
                       lb: np.ndarray | None = None, ub: np.ndarray | None = None) -> np.ndarray:
    """The local minimiser (9,) of ``metric`` with the poses of ``objective``, from ``theta0``.

    lb, ub: optional box; the solution stays inside it. Never returns a point scoring worse
    than ``theta0``.
    """
    theta0 = np.asarray(theta0, dtype=float)
    x = theta0.copy() if lb is None else np.clip(theta0, lb, ub)
    bounds = (-np.inf, np.inf) if lb is None else (np.asarray(lb, float), np.asarray(ub, float))
    scale = np.maximum(np.abs(x), 1e-3)

    def errors(theta):  # (M, 2) px
        return distort_normalised(theta, objective.xy) - objective.observed

    def weighted_solve(x, sqrt_w):  # min Σ w ‖e‖² from x; sqrt_w (M, 1)
        return least_squares(lambda t: (errors(t) * sqrt_w).ravel(), x, bounds=bounds, x_scale=scale,
                             method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200).x

    score = lambda t: objective.evaluate(t[None], metric)[0]  # noqa: E731
    if metric == "rms":
        x = weighted_solve(x, np.ones((objective.n_points, 1)))
    else:
        previous = score(x)
        for _ in range(_IRLS_STEPS):
            sq = (errors(x) ** 2).sum(axis=1)
            if metric in ("sum", "mean"):
                w = 1.0 / np.maximum(np.sqrt(sq), _TINY)
            else:  # tutorial: per-view weight 1 / (N_i √S_i)
                per_view = np.bincount(objective.view_of_point, sq, objective.n_views)
                w = (1.0 / (objective.points_per_view * np.maximum(np.sqrt(per_view), _TINY)))[objective.view_of_point]
            candidate = weighted_solve(x, np.sqrt(w)[:, None])
            value = score(candidate)
            if not value < previous:
                break
            converged = previous - value <= 1e-15 * previous
            x, previous = candidate, value
            if converged:
                break
    return x if score(x) <= score(theta0 if lb is None else np.clip(theta0, lb, ub)) else theta0.copy()


def joint_refine(obs, theta: np.ndarray):
    """Joint Levenberg–Marquardt of the 9 intrinsics and every pose, from ``theta`` (9,).

    OpenCV's ``calibrateCamera`` with ``CALIB_USE_INTRINSIC_GUESS`` (its poses are initialised by
    PnP with these intrinsics): the same objective and solver as Zhang's calibration, started from
    the metaheuristic's basin. Returns (theta (9,), rvecs (V, 3), tvecs (V, 3), rms, per-view rms).
    """
    import cv2

    from .camera import theta_from_opencv, theta_to_opencv

    K, dist = theta_to_opencv(np.asarray(theta, dtype=float))
    rms, K, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
        [np.ascontiguousarray(p, dtype=np.float64) for p in obs.object_points],
        [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in obs.image_points],
        obs.image_size, K.copy(), dist.reshape(1, 5).copy(), flags=cv2.CALIB_USE_INTRINSIC_GUESS,
    )
    return (theta_from_opencv(K, np.asarray(dist).ravel()[:5]), np.asarray(rvecs, float).reshape(-1, 3),
            np.asarray(tvecs, float).reshape(-1, 3), float(rms), np.asarray(per_view, float).ravel())


LOSSES = ("linear", "soft_l1", "huber", "cauchy")


def _rotations(rvecs: np.ndarray) -> np.ndarray:
    """Rodrigues vectors (V, 3) → rotation matrices (V, 3, 3), vectorised."""
    angle = np.linalg.norm(rvecs, axis=1)
    safe = np.where(angle > 1e-300, angle, 1.0)
    k = rvecs / safe[:, None]
    K = np.zeros((len(rvecs), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * K + (1 - c) * (K @ K)


def robust_refine(obs, theta, rvecs, tvecs, loss: str = "soft_l1", scale_px: float = 1.0):
    """Joint refinement of intrinsics and poses under a robust loss (scipy ``least_squares``, TRF,
    sparse Jacobian: each view's residuals depend on θ and that view's 6 pose parameters).

    loss: ``"linear"`` (plain least squares), ``"soft_l1"``, ``"huber"``, ``"cauchy"``;
    scale_px: where the loss turns robust (residuals in px). Returns (theta, rvecs, tvecs).
    """
    from scipy.sparse import lil_matrix

    if loss not in LOSSES:
        from .errors import InputError

        raise InputError(f"loss {loss!r}: choose one of {', '.join(LOSSES)}")
    board = np.concatenate(obs.object_points)  # (M, 3)
    observed = np.concatenate(obs.image_points)  # (M, 2)
    counts = np.array([len(p) for p in obs.image_points])
    view = np.repeat(np.arange(obs.n_views), counts)
    V = obs.n_views

    def residuals(x):
        th = x[:9]
        R = _rotations(x[9:9 + 3 * V].reshape(V, 3))
        t = x[9 + 3 * V:].reshape(V, 3)
        cam = np.einsum("mij,mj->mi", R[view], board) + t[view]
        xy = cam[:, :2] / cam[:, 2:3]
        return (distort_normalised(th, xy) - observed).ravel()

    sparsity = lil_matrix((2 * len(board), 9 + 6 * V), dtype=int)
    sparsity[:, :9] = 1
    for v in range(V):
        rows = np.flatnonzero(np.repeat(view == v, 2))
        for c in (*range(9 + 3 * v, 12 + 3 * v), *range(9 + 3 * V + 3 * v, 12 + 3 * V + 3 * v)):
            sparsity[rows, c] = 1
    x0 = np.concatenate([np.asarray(theta, float), np.asarray(rvecs, float).ravel(), np.asarray(tvecs, float).ravel()])
    solution = least_squares(residuals, x0, jac_sparsity=sparsity, loss=loss, f_scale=float(scale_px),
                             method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    x = solution.x
    return x[:9], x[9:9 + 3 * V].reshape(V, 3), x[9 + 3 * V:].reshape(V, 3)


def flag_outliers(residuals: np.ndarray, threshold: float = 3.0) -> tuple[np.ndarray, float]:
    """Corners whose residual is an outlier: mask (M,) and the robust sigma (px).

    residuals: (M, 2) px. σ = 1.4826 · MAD of all residual components (a Gaussian's σ, unmoved
    by outliers); a corner is flagged when either component exceeds ``threshold`` · σ (for pure
    Gaussian noise, 0.5 % of corners at the default 3).
    """
    residuals = np.asarray(residuals, dtype=float).reshape(-1, 2)
    components = residuals.ravel()
    sigma = 1.4826 * float(np.median(np.abs(components - np.median(components))))
    return np.abs(residuals).max(axis=1) > threshold * max(sigma, 1e-12), sigma
