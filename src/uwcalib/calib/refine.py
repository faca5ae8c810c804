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

from ..core.geometry import rotations_and_jacobians
from ..core.errors import InputError
from ..models import get_model
from .objective import ReprojectionObjective

_IRLS_STEPS = 60
_TINY = 1e-12  # px: floor of a residual norm in the weights


def fixed_pose_optimum(objective: ReprojectionObjective, theta0: np.ndarray, metric: str,
                       lb: np.ndarray | None = None, ub: np.ndarray | None = None) -> np.ndarray:
    """The local minimiser (D,) of ``metric`` with the poses of ``objective``, from ``theta0``.

    lb, ub: optional box; the solution stays inside it. Never returns a point scoring worse
    than ``theta0``.
    """
    theta0 = np.asarray(theta0, dtype=float)
    x = theta0.copy() if lb is None else np.clip(theta0, lb, ub)
    bounds = (-np.inf, np.inf) if lb is None else (np.asarray(lb, float), np.asarray(ub, float))
    scale = np.maximum(np.abs(x), 1e-3)

    def errors(theta):  # (M, 2) px
        return objective.residuals(theta)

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


def opencv_refine(obs, model, params: np.ndarray):
    """Joint Levenberg–Marquardt of the intrinsics and every pose by OpenCV, from ``params``.

    ``cv2.calibrateCamera`` with ``CALIB_USE_INTRINSIC_GUESS`` (``CALIB_RATIONAL_MODEL`` for
    opencv8; its poses are initialised by PnP with these intrinsics): the same objective and
    solver as Zhang's calibration, started from the metaheuristic's basin. Pinhole models only.
    Returns (params (D,), rvecs (V, 3), tvecs (V, 3), rms, per-view rms).
    """
    import cv2

    model = get_model(model)
    from ..core.errors import InputError

    K, dist = model.to_opencv(np.asarray(params, dtype=float))
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | (cv2.CALIB_RATIONAL_MODEL if model.n_dist == 8 else 0)
    try:
        rms, K, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
            [np.ascontiguousarray(p, dtype=np.float64) for p in obs.object_points],
            [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in obs.image_points],
            obs.image_size, K.copy(), dist.reshape(1, -1).copy(), flags=flags,
        )
    except cv2.error as exc:  # e.g. "Principal point must be within the image" from a bad basin
        raise InputError(f"the joint refinement failed from this start: {str(exc).strip().splitlines()[-1]}") from None
    return (model.from_opencv(K, np.asarray(dist).ravel()[:model.n_dist]), np.asarray(rvecs, float).reshape(-1, 3),
            np.asarray(tvecs, float).reshape(-1, 3), float(rms), np.asarray(per_view, float).ravel())


LOSSES = ("linear", "soft_l1", "huber", "cauchy")
#: px: the residual a corner outside the model's domain gets in the least-squares refinement
_OUT_OF_DOMAIN_PX = 1e4


class JointProblem:
    """Residuals and the analytic, sparse Jacobian of every corner over the free lens
    parameters and every view's pose (rvec, tvec): the problem the joint refinement, the standard
    deviations and the cross-checks all use.

    x = (params[free], rvecs (V, 3) ravelled, tvecs (V, 3) ravelled). Residual rows: 2 per corner
    (u then v), views concatenated.

    air: (V,) bool, for a housing model: the views taken in air, without the port — their corners
    are projected by the lens alone (the lens's parameters in common with the views in water; the
    port's parameters do not touch them). A joint air + water calibration.

    sqrt_weight: (M,) per corner, both residual rows multiplied by it (weighted least squares:
    :func:`corner_weights`); None for ordinary least squares.
    """

    def __init__(self, obs, model, params, free=None, air=None, sqrt_weight=None):
        self.model = get_model(model)
        self.params = np.asarray(params, dtype=float).copy()
        self.free = np.ones(self.model.n_params, bool) if free is None else np.asarray(free, bool)
        self.board = np.concatenate(obs.object_points)  # (M, 3)
        self.observed = np.concatenate(obs.image_points)  # (M, 2)
        counts = np.array([len(p) for p in obs.image_points])
        self.view = np.repeat(np.arange(obs.n_views), counts)
        self.n_views = obs.n_views
        self.in_air = (np.zeros(len(self.board), bool) if air is None
                       else np.asarray(air, bool)[self.view])  # (M,) corner seen without the port
        if self.in_air.any() and self.model.housing is None:
            raise ValueError("views in air need a housing model")
        self.n_free = int(self.free.sum())
        self.n_unknowns = self.n_free + 6 * self.n_views
        M = len(self.board)
        self.row_weight = None if sqrt_weight is None else np.repeat(np.asarray(sqrt_weight, float).reshape(M), 2)
        rows = np.arange(2 * M)
        # sparsity: every row depends on the free intrinsics and on its view's 6 pose parameters
        view_of_row = np.repeat(self.view, 2)
        pose_cols = np.concatenate([self.n_free + 3 * view_of_row[:, None] + np.arange(3)[None, :],
                                    self.n_free + 3 * self.n_views + 3 * view_of_row[:, None] + np.arange(3)[None, :]],
                                   axis=1)  # (2M, 6)
        self._rows = np.concatenate([np.repeat(rows, self.n_free), np.repeat(rows, 6)])
        self._cols = np.concatenate([np.tile(np.arange(self.n_free), 2 * M), pose_cols.ravel()])

    def pack(self, params, rvecs, tvecs) -> np.ndarray:
        return np.concatenate([np.asarray(params, float)[self.free], np.asarray(rvecs, float).ravel(),
                               np.asarray(tvecs, float).ravel()])

    def unpack(self, x):
        params = self.params.copy()
        params[self.free] = x[:self.n_free]
        V = self.n_views
        return params, x[self.n_free:self.n_free + 3 * V].reshape(V, 3), x[self.n_free + 3 * V:].reshape(V, 3)

    def _camera_points(self, x):
        params, rvecs, tvecs = self.unpack(x)
        R, dR = rotations_and_jacobians(rvecs)
        cam = np.einsum("mij,mj->mi", R[self.view], self.board) + tvecs[self.view]
        return params, cam, dR

    def _project(self, params, cam):
        if not self.in_air.any():
            return self.model.project(params, cam)
        uv = np.empty((len(cam), 2))
        water = ~self.in_air
        uv[water] = self.model.project(params, cam[water])
        uv[self.in_air] = self.model.lens.project(params[:self.model.n_lens], cam[self.in_air])
        return uv

    def _jacobians(self, params, cam):
        if not self.in_air.any():
            return self.model.jacobians(params, cam)
        M = len(cam)
        uv, J_point, J_params, ok = np.empty((M, 2)), np.empty((M, 2, 3)), np.zeros((M, 2, len(params))), np.empty(M, bool)
        water, air = ~self.in_air, self.in_air
        uv[water], J_point[water], J_params[water], ok[water] = self.model.jacobians(params, cam[water])
        n_lens = self.model.n_lens
        uv[air], J_point[air], J_params[air, :, :n_lens], ok[air] = self.model.lens.jacobians(params[:n_lens], cam[air])
        return uv, J_point, J_params, ok

    def residuals(self, x) -> np.ndarray:
        """(2M,) projected − detected, px (a corner outside the model's domain: 1e4 px)."""
        params, cam, _ = self._camera_points(x)
        uv = self._project(params, cam)
        r = uv - self.observed
        r[~np.isfinite(r)] = _OUT_OF_DOMAIN_PX
        return r.ravel() if self.row_weight is None else r.ravel() * self.row_weight

    def jacobian(self, x):
        """Sparse (2M, n_free + 6V) CSR Jacobian of :meth:`residuals`."""
        from scipy.sparse import csr_matrix

        params, cam, dR = self._camera_points(x)
        _, J_point, J_params, ok = self._jacobians(params, cam)
        J_point[~ok] = 0.0
        J_params[~ok] = 0.0
        # d cam / d rvec_k = dR_k · board  → (M, 3, 3) [point, xyz, k]
        d_cam_d_rvec = np.einsum("mkij,mj->mik", dR[self.view], self.board)
        J_rvec = np.einsum("mai,mik->mak", J_point, d_cam_d_rvec)  # (M, 2, 3)
        intr = J_params[:, :, self.free].reshape(-1, self.n_free)
        pose = np.concatenate([J_rvec, J_point], axis=2).reshape(-1, 6)
        if self.row_weight is not None:
            intr, pose = intr * self.row_weight[:, None], pose * self.row_weight[:, None]
        data = np.concatenate([intr.ravel(), pose.ravel()])
        return csr_matrix((data, (self._rows, self._cols)), shape=(2 * len(self.board), self.n_unknowns))


def normal_equations_lm(problem: "JointProblem", x0: np.ndarray, max_iterations: int = 100) -> np.ndarray:
    """Levenberg–Marquardt on the normal equations, as OpenCV's calibration solver does
    (``cv::LMSolver``; Marquardt 1963 with Nielsen's 1999 damping update): each step solves
    (JᵀJ + λ diag JᵀJ) δ = −Jᵀr with a dense Cholesky of the (n × n) normal matrix, formed from the
    sparse Jacobian. For the housing fits, whose Jacobian (thousands of rows by a few hundred
    columns) makes MINPACK's dense QR cost ~0.4 s an iteration (measured: 7 of 8 s on the sixer51
    joint dome fit), this costs milliseconds. Stops when a step changes the cost by < 1e-14
    relative, or moves no unknown by more than 1e-12 of its scale."""
    from scipy.linalg import cho_factor, cho_solve

    x = np.asarray(x0, float).copy()
    r = problem.residuals(x)
    cost = float(r @ r)
    lam, nu = 1e-3, 2.0
    J = problem.jacobian(x)
    for _ in range(max_iterations):
        H = (J.T @ J).toarray()
        g = J.T @ r
        diag = np.maximum(np.diag(H), 1e-300)
        while True:
            try:
                step = -cho_solve(cho_factor(H + lam * np.diag(diag)), g)
            except (np.linalg.LinAlgError, ValueError):  # not positive definite, or not finite
                lam *= nu
                nu *= 2.0
                if lam > 1e16 or not np.isfinite(H).all():
                    return x
                continue
            trial = x + step
            r_trial = problem.residuals(trial)
            cost_trial = float(r_trial @ r_trial)
            predicted = float(step @ (lam * diag * step - g))  # the linear model's decrease
            if cost_trial < cost:
                rho = (cost - cost_trial) / max(predicted, 1e-300)
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                return x
        small_step = np.all(np.abs(step) <= 1e-12 * (np.abs(x) + 1e-12 / np.sqrt(diag)))
        converged = (cost - cost_trial) <= 1e-14 * cost or small_step
        x, r, cost = trial, r_trial, cost_trial
        if converged:
            break
        J = problem.jacobian(x)
    return x


def least_squares_refine(obs, model, params, rvecs, tvecs, loss: str = "linear", scale_px: float = 1.0,
                         free=None, max_nfev: int = 200, air=None, method: str = "minpack", sqrt_weight=None):
    """Joint refinement of the lens parameters and every pose by scipy ``least_squares`` (TRF)
    with the model's analytic Jacobian in its sparse structure (:class:`JointProblem`); any model.

    loss: ``"linear"`` (least squares), ``"soft_l1"``, ``"huber"``, ``"cauchy"``; scale_px: where
    the loss turns robust (px). free: (D,) mask of the parameters to refine (all by default).
    air: (V,) bool, the views in air of a joint air + water housing fit (:class:`JointProblem`).
    method: ``"minpack"`` (the dense LM below) or ``"normal"`` (:func:`normal_equations_lm`, for
    large problems; least squares only). sqrt_weight: (M,) per-corner weights' square roots
    (:func:`corner_weights`), None for none. Returns (params (D,), rvecs (V, 3), tvecs (V, 3)).
    """
    if loss not in LOSSES:
        from ..core.errors import InputError

        raise InputError(f"loss {loss!r}: choose one of {', '.join(LOSSES)}")
    problem = JointProblem(obs, model, params, free, air, sqrt_weight)
    if 2 * len(problem.board) < problem.n_unknowns:
        from ..core.errors import InputError

        raise InputError(f"{len(problem.board)} corners give {2 * len(problem.board)} residuals for "
                         f"{problem.n_unknowns} unknowns: too few corners (no degrees of freedom) to refine")
    x0 = problem.pack(params, rvecs, tvecs)
    # least squares: MINPACK's Levenberg–Marquardt on the dense Jacobian (a calibration's is a few
    # thousand rows by ~100 columns) converges to the optimum's last digits; the sparse trust-region
    # solver (lsmr) stops short of them (measured: a 1e-5 relative spread of the rms over seeds),
    # and its exact variant spends a second per full SVD. Robust losses need the trust region.
    if loss == "linear" and method == "normal":
        return problem.unpack(normal_equations_lm(problem, x0))
    if loss == "linear" and problem.n_unknowns <= DENSE_BELOW:
        solution = least_squares(problem.residuals, x0, jac=lambda x: problem.jacobian(x).toarray(), method="lm",
                                 x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=max_nfev)
    else:
        solution = least_squares(problem.residuals, x0, jac=problem.jacobian, loss=loss, f_scale=float(scale_px),
                                 method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    return problem.unpack(solution.x)


#: unknowns (lens parameters + 6 per view) up to which the joint refinement solves densely
DENSE_BELOW = 1000


def corner_weights(detector_sigma: np.ndarray, residuals: np.ndarray, n_unknowns: int):
    """Square roots of per-corner least-squares weights from the detector's uncertainty:
    (sqrt_weight (M,), σ_floor px).

    A corner's error is its detector noise (``detector_sigma``, (M,) px per axis, from the image:
    :mod:`uwcalib.corners`) plus what the detector cannot see — the board's flatness and printing,
    the model's misfit — of one unknown size σ_floor for every corner. σ_floor is estimated from
    the residuals (M, 2) of an unweighted fit with ``n_unknowns`` unknowns, by the variance-component
    condition Σ ‖e‖² / (σ_det² + σ_f²) = 2M − n_unknowns (Helmert's estimator, as in geodetic
    adjustment; the left side falls monotonically in σ_f, so the root is unique; σ_f = 0 when the
    detector's σ alone already explains the residuals). Weight = 1 / (σ_det² + σ_f²), scaled so that
    its median is 1: weighted residuals stay in the pixels of a typical corner, and a robust
    loss's scale keeps its meaning. (An approximation of Helmert's estimator: one global redundancy
    2M − n instead of each corner's own, from the unweighted fit, not iterated — its bias is of the
    order n / M, a few per cent here.) Raises ValueError when 2M ≤ n_unknowns.
    """
    from scipy.optimize import brentq

    sigma2 = np.maximum(np.square(np.asarray(detector_sigma, float).reshape(-1)), 1e-8)
    e2 = np.square(np.asarray(residuals, float).reshape(len(sigma2), 2)).sum(axis=1)
    dof = 2 * len(sigma2) - int(n_unknowns)
    if dof <= 0:
        raise ValueError("corner_weights: no degrees of freedom")
    excess = lambda f2: float(np.sum(e2 / (sigma2 + f2))) - dof  # noqa: E731
    floor2 = 0.0
    if excess(0.0) > 0:
        hi = max(float(e2.mean()), 1e-12)
        while excess(hi) > 0:
            hi *= 4.0
        floor2 = brentq(excess, 0.0, hi, xtol=1e-12 * hi)
    return sqrt_weights(np.sqrt(sigma2), np.sqrt(floor2)), float(np.sqrt(floor2))


def weights_of(weighting: dict | None, obs) -> np.ndarray | None:
    """The (M,) square-root weights of a calibration's ``weighting`` record (``{"weights",
    "floor_px"}``) on its observations, or None where it was not weighted (or has no σ)."""
    if not weighting or weighting.get("weights") != "detector" or not obs.corner_sigma:
        return None
    return sqrt_weights(np.concatenate(obs.corner_sigma), float(weighting["floor_px"]))


def sqrt_weights(detector_sigma: np.ndarray, floor_px: float) -> np.ndarray:
    """(M,) square roots of the weights 1 / (σ_det² + σ_floor²), median 1 (:func:`corner_weights`)."""
    weight = 1.0 / (np.maximum(np.square(np.asarray(detector_sigma, float).reshape(-1)), 1e-8) + float(floor_px) ** 2)
    return np.sqrt(weight / np.median(weight))


#: the residual σ an outlier is judged against at least, px — the corner σ detectors reach on
#: real sets (0.02–0.06 px on the shared ones): a fit closer than that (a clean synthetic set:
#: 0.004 px) would otherwise flag corners for hundredths of a pixel (20 of a rendered ChArUco
#: set at 0.01 px, measured)
OUTLIER_SIGMA_FLOOR = 0.03


def flag_outliers(residuals: np.ndarray, threshold: float = 3.0, floor: float = OUTLIER_SIGMA_FLOOR
                  ) -> tuple[np.ndarray, float]:
    """Corners whose residual is an outlier: mask (M,) and the robust sigma (px).

    residuals: (M, 2) px. σ = 1.4826 · MAD of all residual components (a Gaussian's σ, unmoved
    by outliers; ``scipy.stats.median_abs_deviation(scale="normal")``); a corner is flagged when
    either component exceeds ``threshold`` · max(σ, ``floor``) (for pure Gaussian noise, 0.5 % of
    corners at the default 3). floor: the σ no residual is judged against less than — the
    detector's own per-corner σ where it is known (:func:`outlier_floor`): a residual within the
    detector's noise is not an outlier however well the rest fits.
    """
    from ..core.robust import median_abs_deviation

    residuals = np.asarray(residuals, dtype=float).reshape(-1, 2)
    sigma = median_abs_deviation(residuals.ravel(), normal=True)
    return np.abs(residuals).max(axis=1) > threshold * max(sigma, floor, 1e-12), sigma


def outlier_floor(obs) -> float:
    """The σ floor of :func:`flag_outliers` for ``obs``: the detector's median per-corner σ when the
    views carry it, at least :data:`OUTLIER_SIGMA_FLOOR`."""
    if not obs.corner_sigma:
        return OUTLIER_SIGMA_FLOOR
    sigma = np.concatenate([np.asarray(s, float).ravel() for s in obs.corner_sigma])
    sigma = sigma[np.isfinite(sigma)]
    return max(float(np.median(sigma)) if sigma.size else 0.0, OUTLIER_SIGMA_FLOOR)


#: relative RMS difference within which two refined results (ours and OpenCV's, two basins) are the same optimum
SAME_OPTIMUM = 1e-6


def lowest_basin(obs, model, params, rvecs, tvecs, free, rms, refine=None):
    """The joint LM also from the starts in the model's other known basins
    (:meth:`~uwcalib.models.CameraModel.basin_starts`: for the double sphere three points of the
    valley along which its ξ and α trade, whose minima a search from no calibration lands in by
    chance), keeping the lowest rms. The starts follow from the result's curve, nearly the same
    whichever basin it is in, so which minimum a calibration ends in no longer depends on the
    search's seed or the machine's rounding.
    refine: ``(start params, rvecs, tvecs) -> (params, rvecs, tvecs)`` (the joint LM of the
    lens; a housing's caller gives its own). → (params, rvecs, tvecs, rms, a note or "")."""
    lens = model.lens
    if lens.other_basins is None:  # no known trade-off: nothing else to try
        return params, rvecs, tvecs, rms, ""
    pixels = np.concatenate(obs.image_points)
    directions, ok = lens.unproject(params[:lens.n_params], pixels)
    if not ok.any():
        return params, rvecs, tvecs, rms, ""
    max_angle = float(np.nanmax(np.arccos(np.clip(directions[ok, 2], -1.0, 1.0))))
    if refine is None:
        def refine(start, rvecs, tvecs):
            return least_squares_refine(obs, model, start, rvecs, tvecs, free=free)
    tried = 0
    best = (params, rvecs, tvecs, rms)
    for start in model.basin_starts(params, max_angle):
        if not np.array_equal(start[~free], params[~free]):  # a held parameter would move: not this basin
            continue
        tried += 1
        try:
            p, r, t = refine(start, rvecs, tvecs)
        except InputError:
            continue
        value = ReprojectionObjective(obs, r, t, "rms", model).metrics(p)["rms"]
        if np.isfinite(value) and value < best[3] * (1.0 - SAME_OPTIMUM):
            best = (p, r, t, value)
    if not tried:
        return params, rvecs, tvecs, rms, ""
    if best[3] < rms:
        note = (f"; from {tried} start(s) in the model's other basins (its parameters' known trade-off) "
                f"a lower minimum, rms {best[3]:.9g} against {rms:.9g}: kept")
    else:
        note = f"; the lowest of {tried + 1} basins (the model's known trade-off tried from {tried} other start(s))"
    return (*best, note)
