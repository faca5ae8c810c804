"""``calibrate``: detected corners → Zhang → (optionally) a metaheuristic over the 9 intrinsics.

The pipeline of Du et al. (2022), Section 5 / Figure 1: Zhang's calibration (:mod:`.zhang`) gives
the starting intrinsics and every view's pose; the optimiser then searches the box around the
start (:mod:`.search_space`) for the intrinsics minimising the reprojection error with the poses
held at Zhang's (:mod:`.objective`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import optim
from .camera import PARAM_NAMES, theta_to_opencv
from .errors import InputError
from .objective import METRICS, ReprojectionObjective, check_metric, report_metrics
from .observations import Observations
from .pose_refit import RefitObjective
from .diagnostics import coverage, cross_validate, intrinsic_uncertainty, parse_validation, view_diagnostics
from .refine import LOSSES, flag_outliers, joint_refine, robust_refine
from .search_space import COORDINATES, SearchSpace, check_bounds, fov_bounds, preset_bounds
from .zhang import ZhangSolution, zhang_calibrate

#: names accepted by ``calibrate(optimizer=...)``
OPTIMIZERS: tuple[str, ...] = ("zhang", *optim.ALGORITHMS)
#: the coordinates ``calibrate`` searches in unless told: see the README's measurements
DEFAULT_COORDINATES = "centred"


@dataclass
class CalibrationResult:
    """A calibration and how it was obtained. Errors are in pixels; ``metrics`` names each one.

    theta (9,) paper order; camera_matrix (3, 3); dist_coeffs (5,) OpenCV order.
    rms: OpenCV's RMS over all corners with the result's poses; per_view_rms (n_views,).
    metrics: every metric (``sum``, ``mean``, ``rms``, ``tutorial``) of the result.
    history: (nit,) best-so-far fitness (under ``metric``) per iteration; empty for ``zhang``.
    history_nfev: (nit,) cumulative evaluations. nfev: candidates scored (0 for ``zhang``).
    rvecs, tvecs: (n_views, 3) poses (Zhang's: the objective holds them fixed).
    zhang: the starting calibration; zhang_metrics its errors under every metric.
    """

    theta: np.ndarray
    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    metrics: dict[str, float]
    history: np.ndarray
    history_nfev: np.ndarray
    nfev: int
    nit: int
    rvecs: np.ndarray
    tvecs: np.ndarray
    image_size: tuple[int, int]
    optimizer: str
    metric: str
    iterations: int | None
    max_evaluations: int | None
    population: int | None
    seed: int | None
    coordinates: str | None
    bounds: tuple[np.ndarray, np.ndarray] | None
    bounds_name: str | None
    stop_reason: str
    zhang: ZhangSolution
    zhang_metrics: dict[str, float]
    view_names: list[str] = field(default_factory=list)
    detection: list = field(default_factory=list)
    #: errors against ground truth (synthetic data sets: :mod:`uwcalib.scoring`), else None
    ground_truth: dict | None = None
    objective: str = "fixed"
    init: str = "zhang"
    refined: bool = False
    refine_note: str = ""
    #: corners whose residual is an outlier: (view name, corner index, |e| px); and the robust σ
    outliers: list = field(default_factory=list)
    robust_sigma: float = float("nan")
    #: with reject_outliers: the corners removed before this (second) calibration
    rejected: list = field(default_factory=list)
    #: per view: every metric, sharpness, robust z-score, flags (:func:`.diagnostics.view_diagnostics`)
    views: list = field(default_factory=list)
    #: corner coverage of the image (:func:`.diagnostics.coverage`)
    coverage: dict = field(default_factory=dict)
    #: (9,) standard deviations of theta from the Jacobian at the solution (OpenCV's formula),
    #: and (n_views, 3) of each view's rvec and tvec
    std_theta: np.ndarray | None = None
    std_rvecs: np.ndarray | None = None
    std_tvecs: np.ndarray | None = None
    #: held-out validation (:func:`.diagnostics.cross_validate`), when asked for
    validation: dict | None = None
    #: the corners calibrated on (saved in the files so ``uwcalib report`` can redraw them)
    object_points: list | None = None
    image_points: list | None = None
    #: with drop_flagged: the views dropped and the calibration before dropping them
    dropped_views: list = field(default_factory=list)
    before_drop: dict | None = None

    def save(self, path) -> None:
        """Write the calibration: OpenCV FileStorage YAML, or JSON for a ``.json`` path."""
        from .calibfile import save

        save(self, path)

    def summary(self) -> str:
        """Human-readable lines: parameters, errors under every metric, evaluations."""
        lines = [f"optimizer {self.optimizer}" + (f" (seed {self.seed}, coordinates {self.coordinates}, "
                 f"bounds {self.bounds_name}, fitness metric {self.metric}, objective {self.objective}, "
                 f"init {self.init})" if self.optimizer != "zhang" else "")]
        if self.refined:
            lines.append(f"  refined: {self.refine_note}")
        lines.append("  " + "  ".join(f"{n}={v:.6g}" for n, v in zip(PARAM_NAMES, self.theta)))
        lines.append("  error px: " + "  ".join(f"{m}={self.metrics[m]:.6g}" for m in METRICS))
        if self.optimizer != "zhang":
            lines.append("  zhang px: " + "  ".join(f"{m}={self.zhang_metrics[m]:.6g}" for m in METRICS))
            lines.append(f"  evaluations {self.nfev}, iterations {self.nit} (stopped: {self.stop_reason})")
        if self.std_theta is not None:
            lines.append("  std dev: " + "  ".join(f"{n}={v:.3g}" for n, v in zip(PARAM_NAMES, self.std_theta)))
        for view in self.views:
            for flag in view["flags"]:
                lines.append(f"  flagged view {view['name']}: {flag}")
        if self.dropped_views:
            lines.append(f"  dropped {len(self.dropped_views)} flagged view(s): rms {self.before_drop['rms']:.6g} → "
                         f"{self.rms:.6g} px")
        if self.coverage.get("empty_cells"):
            lines.append(f"  coverage: {len(self.coverage['empty_cells'])} of "
                         f"{self.coverage['cells'][0] * self.coverage['cells'][1]} image cells have no corner "
                         f"(cells as (col, row) of a {self.coverage['cells'][0]}x{self.coverage['cells'][1]} grid: "
                         f"{self.coverage['empty_cells']})")
        if self.validation is not None:
            lines.append(f"  held-out ({self.validation['folds']} folds): rms {self.validation['held_out_rms']:.6g} px")
        lines.append(f"  outlier corners: {len(self.outliers)} beyond the threshold (robust sigma {self.robust_sigma:.3g} px)"
                     + (f"; {len(self.rejected)} rejected before this fit" if self.rejected else ""))
        if self.ground_truth is not None:
            from .scoring import GROUND_TRUTH_LABELS

            lines.append("  ground truth: " + "  ".join(
                f"{GROUND_TRUTH_LABELS[k]}={'n/a' if v is None else f'{v:.4g}'}" for k, v in self.ground_truth.items()))
        return "\n".join(lines)


def calibrate(
    obs: Observations | None = None,
    object_points=None,
    image_points=None,
    image_size=None,
    *,
    optimizer: str = "orsma",
    iterations: int | None = 500,
    population: int = 30,
    seed: int = 0,
    metric: str = "mean",
    bounds="tight",
    max_evaluations: int | None = None,
    coordinates: str = DEFAULT_COORDINATES,
    include_start: bool = True,
    optimizer_options: dict | None = None,
    callback: Callable | None = None,
    ground_truth=None,
    objective: str = "fixed",
    init: str = "zhang",
    refine: bool = False,
    never_worse: bool = True,
    loss: str = "linear",
    loss_scale: float = 1.0,
    reject_outliers: bool = False,
    outlier_threshold: float = 3.0,
    drop_flagged: bool = False,
    validate: str | None = None,
) -> CalibrationResult:
    """Calibrate a camera from chessboard observations.

    obs: :class:`Observations` (or ``object_points``, ``image_points``, ``image_size`` given
    directly). optimizer: one of :data:`OPTIMIZERS`; ``"zhang"`` is OpenCV's calibrateCamera alone.
    iterations / max_evaluations: the budget, whichever comes first. metric: the fitness
    (``sum``, ``mean``, ``rms``, ``tutorial``). bounds: ``"tight"``, ``"paper"`` or ``(lb, ub)`` in
    paper order. coordinates: ``"raw"``, ``"unit"`` or ``"centred"`` (where the optimiser searches;
    see :mod:`.search_space`). include_start: put Zhang's solution in the initial population, so
    the result is never worse than Zhang's under ``metric`` (the paper draws its population at
    random: ``False``). optimizer_options: hyper-parameters of the optimiser (its class docstring).
    ground_truth: a :class:`uwcalib.scoring.GroundTruth` (synthetic data): the result is also
    scored against it (``result.ground_truth``).
    objective: ``"fixed"`` — poses held at Zhang's (the paper's implementation); ``"refit"`` —
    every view's pose re-solved per candidate (:mod:`.pose_refit`; Eq. 12 as written).
    init: ``"zhang"`` — search around Zhang's solution; ``"none"`` — no calibration needed: the box
    from the image size and a 30–150° field of view, poses from homographies (needs ``refit``).
    refine: finish with a joint LM of intrinsics and poses (:func:`.refine.joint_refine`); with
    ``never_worse`` (default) the result is OpenCV's own calibration whenever that has the lower
    RMS, so the refined RMS never exceeds OpenCV's.
    loss, loss_scale: the refinement's loss (``"linear"``: least squares by OpenCV's LM;
    ``"soft_l1"``, ``"huber"``, ``"cauchy"``: scipy's robust least squares, turning robust at
    ``loss_scale`` px, after the LM; a robust fit is not compared with OpenCV's RMS, which it is
    not meant to minimise). The ``mean`` and ``sum`` fitnesses are already L1-type, robust metrics.
    reject_outliers: drop the corners :func:`.refine.flag_outliers` flags (residual component
    beyond ``outlier_threshold`` robust sigmas) and calibrate once more; every result lists its
    flagged corners in ``outliers``.
    drop_flagged: calibrate again without the views :mod:`.diagnostics` flags (outlier error or
    blurred), reporting the change (``before_drop``, ``dropped_views``).
    validate: ``"kfold:K"`` or ``"loo"``: held-out error by cross-validation (``validation``).
    """
    if drop_flagged:
        options = dict(locals())
        for name in ("obs", "object_points", "image_points", "image_size", "drop_flagged"):
            options.pop(name)
        source = obs if obs is not None else Observations(list(object_points), list(image_points), tuple(image_size))
        first = calibrate(source, drop_flagged=False, **options)
        flagged = [v["name"] for v in first.views if v["flags"]]
        keep = [i for i, name in enumerate(source.names) if name not in flagged]
        if not flagged or len(keep) < 3:
            return first
        second = calibrate(source.subset(keep), drop_flagged=False, **options)
        second.dropped_views = [{"name": v["name"], "flags": v["flags"]} for v in first.views if v["flags"]]
        second.before_drop = {"rms": first.rms, **{f"error_{m}": first.metrics[m] for m in first.metrics},
                              "theta": first.theta.tolist(),
                              **({"validation_rms": first.validation["held_out_rms"]} if first.validation else {})}
        return second
    if reject_outliers:
        options = dict(locals())
        for name in ("obs", "object_points", "image_points", "image_size", "reject_outliers"):
            options.pop(name)
        first = calibrate(obs, object_points, image_points, image_size, reject_outliers=False, **options)
        cleaned = _without_outliers(first, obs if obs is not None else
                                    Observations(list(object_points), list(image_points), tuple(image_size)))
        second = calibrate(cleaned, reject_outliers=False, **options)
        second.rejected = list(first.outliers)
        return second
    if loss not in LOSSES:
        raise InputError(f"loss {loss!r}: choose one of {', '.join(LOSSES)}")
    objective_name = objective
    if objective_name not in ("fixed", "refit"):
        raise InputError(f"objective {objective_name!r}: choose fixed or refit")
    if init not in ("zhang", "none"):
        raise InputError(f"init {init!r}: choose zhang or none")
    if init == "none" and objective_name != "refit":
        raise InputError("init='none' needs objective='refit' (there are no Zhang poses to hold fixed)")
    if obs is None:
        if object_points is None or image_points is None or image_size is None:
            raise InputError("give Observations, or object_points, image_points and image_size")
        obs = Observations(list(object_points), list(image_points), tuple(image_size))
    elif not isinstance(obs, Observations):
        raise InputError(f"expected uwcalib.Observations, got {type(obs).__name__}")
    if optimizer not in OPTIMIZERS:
        raise InputError(f"optimizer {optimizer!r}: choose one of {', '.join(OPTIMIZERS)}")
    check_metric(metric)
    if coordinates not in COORDINATES:
        raise InputError(f"coordinates {coordinates!r}: choose one of {', '.join(COORDINATES)}")
    obs.require_views(3)

    zhang = zhang_calibrate(obs)
    objective = ReprojectionObjective(obs, zhang.rvecs, zhang.tvecs, metric)
    common = dict(
        rvecs=zhang.rvecs, tvecs=zhang.tvecs, image_size=obs.image_size, metric=metric,
        zhang=zhang, zhang_metrics=objective.metrics(zhang.theta),
        view_names=list(obs.names), detection=list(obs.report), truth=ground_truth, obs=obs,
        validate=validate,
        calibrate_fold=lambda fold_obs: calibrate(
            fold_obs, optimizer=optimizer, iterations=iterations, population=population, seed=seed, metric=metric,
            bounds=bounds, max_evaluations=max_evaluations, coordinates=coordinates, include_start=include_start,
            optimizer_options=optimizer_options, objective=objective_name, init=init, refine=refine,
            never_worse=never_worse, loss=loss, loss_scale=loss_scale),
    )
    if optimizer == "zhang":
        return _result(objective, zhang.theta, optimizer="zhang", history=np.zeros(0), history_nfev=np.zeros(0, int),
                       nfev=0, nit=0, iterations=None, max_evaluations=None, population=None, seed=None,
                       coordinates=None, bounds=None, bounds_name=None, stop_reason="closed form + LM",
                       per_view_rms=zhang.per_view_rms, rms=zhang.rms, outlier_threshold=outlier_threshold, **common)

    if init == "zhang":
        start, start_poses = zhang.theta, (zhang.rvecs, zhang.tvecs)
    else:  # no calibration at all: a box from the image size, poses from the views' homographies
        fov_lb, fov_ub, start = fov_bounds(obs.image_size)
        start_poses = (None, None)
    if isinstance(bounds, str):
        if init == "none":
            lb, ub, bounds_name = fov_lb, fov_ub, "fov"
        else:
            lb, ub = preset_bounds(bounds, start, obs.image_size)
            bounds_name = bounds
    else:
        try:
            lb, ub = bounds
        except (TypeError, ValueError):
            raise InputError("bounds: give a preset name or a pair (lb, ub)") from None
        lb, ub = check_bounds(lb, ub)
        bounds_name = "custom"
    fitness = objective if objective_name == "fixed" else RefitObjective(obs, *start_poses, metric=metric)
    space = SearchSpace(lb, ub, start, coordinates)
    solver = optim.make(optimizer, **(optimizer_options or {}))
    run = solver.minimize(
        space.wrap(fitness), space.search_lb, space.search_ub,
        iterations=iterations, max_evaluations=max_evaluations, population=population, seed=seed,
        callback=callback, x0=space.to_search(space.start) if include_start else None,
    )
    theta = space.to_physical(run.x)
    rvecs, tvecs = (zhang.rvecs, zhang.tvecs) if objective_name == "fixed" else fitness.poses(theta)
    rms = per_view = None
    refine_note = ""
    if refine:
        theta, rvecs, tvecs, rms, per_view = joint_refine(obs, theta)
        refine_note = "joint LM (cv2.calibrateCamera, CALIB_USE_INTRINSIC_GUESS) from the metaheuristic"
        if abs(rms - zhang.rms) <= 1e-12 * zhang.rms:
            refine_note += ": the same optimum as OpenCV's own calibration"
        elif rms < zhang.rms:
            refine_note += f": a better basin than OpenCV's own calibration (rms {zhang.rms:.9g})"
        if never_worse and rms > zhang.rms * (1 + 1e-12):
            theta, rvecs, tvecs, rms, per_view = zhang.theta, zhang.rvecs, zhang.tvecs, zhang.rms, zhang.per_view_rms
            refine_note = "OpenCV's own calibration: the refined metaheuristic result was not better"
        if loss != "linear":
            theta, rvecs, tvecs = robust_refine(obs, theta, rvecs, tvecs, loss, loss_scale)
            rms = per_view = None
            refine_note += f"; then robust least squares ({loss}, scale {loss_scale:g} px)"
    final = ReprojectionObjective(obs, rvecs, tvecs, metric)
    common.update(rvecs=rvecs, tvecs=tvecs)
    return _result(final, theta, optimizer=optimizer, history=run.history, history_nfev=run.history_nfev,
                   nfev=run.nfev, nit=run.nit, iterations=iterations, max_evaluations=max_evaluations,
                   population=population, seed=run.seed, coordinates=coordinates, bounds=(lb, ub),
                   bounds_name=bounds_name, stop_reason=run.stop_reason, rms=rms, per_view_rms=per_view,
                   objective=objective_name, init=init, refined=bool(refine), refine_note=refine_note,
                   outlier_threshold=outlier_threshold, **common)


def _without_outliers(result: CalibrationResult, obs: Observations) -> Observations:
    """``obs`` without the corners ``result`` flagged (views left with fewer than 6 corners go)."""
    drop: dict[int, set] = {}
    for view, index, _ in result.outliers:
        v = obs.names.index(view) if isinstance(view, str) else int(view)
        drop.setdefault(v, set()).add(index)
    keep_obj, keep_img, keep_names = [], [], []
    for v, (obj, img) in enumerate(zip(obs.object_points, obs.image_points)):
        mask = np.ones(len(img), dtype=bool)
        mask[list(drop.get(v, ()))] = False
        if mask.sum() >= 6:
            keep_obj.append(obj[mask])
            keep_img.append(img[mask])
            keep_names.append(obs.names[v])
    return Observations(keep_obj, keep_img, obs.image_size, keep_names, list(obs.report))


def _result(errors: ReprojectionObjective, theta, *, per_view_rms=None, rms=None, truth=None,
            outlier_threshold: float = 3.0, **fields) -> CalibrationResult:
    """The result for ``theta``, its errors under every metric by ``errors`` (the final poses)."""
    camera_matrix, dist_coeffs = theta_to_opencv(theta)
    obs = fields.pop("obs")
    validate = fields.pop("validate", None)
    calibrate_fold = fields.pop("calibrate_fold", None)
    residuals = errors.residuals(theta)  # (M, 2), once for every figure below
    metrics = report_metrics(residuals, errors.points_per_view)
    views = view_diagnostics(obs, residuals)
    try:
        uncertainty = intrinsic_uncertainty(obs, theta, fields["rvecs"], fields["tvecs"])
    except InputError:
        uncertainty = {"theta": None, "rvecs": None, "tvecs": None}
    validation = None
    if validate:
        validation = cross_validate(obs, parse_validation(validate, obs.n_views), calibrate_fold)
    flagged, sigma = flag_outliers(residuals, outlier_threshold)
    names = fields.get("view_names", [])
    view_of = errors.view_of_point
    local = np.arange(errors.n_points) - errors.view_start[view_of]
    norms = np.linalg.norm(residuals, axis=1)
    outliers = [(names[view_of[i]] if names else int(view_of[i]), int(local[i]), float(norms[i])) for i in np.flatnonzero(flagged)]
    return CalibrationResult(
        object_points=list(obs.object_points), image_points=list(obs.image_points),
        views=views, coverage=coverage(obs), std_theta=uncertainty["theta"], std_rvecs=uncertainty["rvecs"],
        std_tvecs=uncertainty["tvecs"], validation=validation,
        outliers=outliers, robust_sigma=sigma,
        ground_truth=None if truth is None else truth.score(theta),
        theta=np.asarray(theta, dtype=float), camera_matrix=camera_matrix, dist_coeffs=dist_coeffs,
        rms=float(metrics["rms"] if rms is None else rms),
        per_view_rms=np.array([v["error_rms"] for v in views]) if per_view_rms is None else np.asarray(per_view_rms),
        metrics=metrics, **fields,
    )
