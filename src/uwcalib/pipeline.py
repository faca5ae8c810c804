"""``calibrate``: detected corners → a calibrated :class:`~uwcalib.models.Camera`, in four stages.

1. **start** — the model's OpenCV calibration (Zhang's method for the pinhole models; the paper's
   Table 1 and every optimiser's start), or, without one (``init="none"``, the fisheye models'
   default), a box from the image size alone;
2. **search** — a metaheuristic (:mod:`uwcalib.optim`) over the free lens parameters, scoring
   whole populations on the fixed-pose objective (:mod:`.objective`, the paper's) or the
   pose-refit objective (:mod:`.pose_refit`) — Du et al. (2022), Section 5 / Figure 1;
3. **refine** — a joint Levenberg–Marquardt of the lens and every pose (OpenCV's where the model
   is OpenCV's pinhole; scipy's sparse least squares with the model's analytic Jacobian
   otherwise, and for robust losses); never worse than OpenCV's own calibration;
4. **describe** — every metric, per-view diagnostics, standard deviations, outliers, coverage,
   a check that the model fits, and (on request) cross-validation and ground truth.

The options are one :class:`~uwcalib.config.CalibrationConfig`; the re-runs (outlier rejection,
dropping flagged views, cross-validation folds, ``model="auto"``) replay the same config.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import optim
from .config import CalibrationConfig
from .diagnostics import coverage, cross_validate, intrinsic_uncertainty, parse_validation, view_diagnostics
from .errors import InputError
from .models import Camera, get_model
from .objective import METRICS, ReprojectionObjective, report_metrics
from .observations import Observations
from .pose_refit import RefitObjective
from .refine import flag_outliers, least_squares_refine, opencv_refine
from .search_space import BOUNDS_PRESETS, SearchSpace, check_bounds
from .uncertainty import calibration_covariance
from .zhang import ZhangSolution, opencv_calibration

#: names accepted by ``calibrate(optimizer=...)`` (and ``"none"``: no search, the start refined)
OPTIMIZERS: tuple[str, ...] = ("zhang", *optim.ALGORITHMS)
#: the coordinates ``calibrate`` searches in unless told: see the README's measurements
DEFAULT_COORDINATES = "centred"


@dataclass
class Search:
    """What the search stage did: the box (lb, ub over all parameters), its name, the
    optimiser's result (None for ``optimizer="zhang"``)."""

    lb: np.ndarray | None
    ub: np.ndarray | None
    bounds_name: str | None
    run: optim.OptimizeResult | None


def _of_search(read, without):
    """A property read from the optimiser's result and the config (``read(run, config)``), or
    ``without`` when there was no search (``optimizer="zhang"``)."""
    return property(lambda self: without if self.search.run is None else read(self.search.run, self.config))


@dataclass
class CalibrationResult:
    """A calibration and how it was obtained. Errors are in pixels; ``metrics`` names each one.

    camera: the calibrated :class:`~uwcalib.models.Camera` (``.model``, ``.params``, ``.project``,
    ``.unproject``). config: the options that produced it. reference: OpenCV's own calibration
    with the same model (Zhang's for opencv5), or None where OpenCV has none or it failed.
    rvecs, tvecs (n_views, 3): the final poses. rms: OpenCV's RMS over all corners with them;
    per_view_rms (n_views,); metrics: every metric. For ``opencv5`` the attributes of the paper's
    pipeline keep their meaning: ``theta`` (9,) paper order, ``camera_matrix`` (3, 3),
    ``dist_coeffs`` (5,) OpenCV order, ``history``, ``nfev``, ``zhang``.
    """

    camera: Camera
    config: CalibrationConfig
    reference: ZhangSolution | None
    reference_note: str
    start: np.ndarray
    search: Search
    rvecs: np.ndarray
    tvecs: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    metrics: dict[str, float]
    zhang_metrics: dict[str, float] | None
    objective: str
    init: str
    refined: bool
    refine_note: str = ""
    view_names: list[str] = field(default_factory=list)
    detection: list = field(default_factory=list)
    #: errors against ground truth (synthetic data sets: :mod:`uwcalib.scoring`), else None
    ground_truth: dict | None = None
    #: corners whose residual is an outlier: (view name, corner index, |e| px); and the robust σ
    outliers: list = field(default_factory=list)
    #: the view index (in the calibrated observations) of each outlier
    outlier_views: list = field(default_factory=list)
    robust_sigma: float = float("nan")
    #: with reject_outliers: the corners removed before this (second) calibration
    rejected: list = field(default_factory=list)
    #: per view: every metric, sharpness, robust z-score, flags (:func:`.diagnostics.view_diagnostics`)
    views: list = field(default_factory=list)
    #: corner coverage of the image (:func:`.diagnostics.coverage`)
    coverage: dict = field(default_factory=dict)
    #: (D,) standard deviations of the parameters from the Jacobian at the solution (OpenCV's
    #: formula), and (n_views, 3) of each view's rvec and tvec
    std_theta: np.ndarray | None = None
    std_rvecs: np.ndarray | None = None
    std_tvecs: np.ndarray | None = None
    #: the covariance of the lens parameters (poses marginalised) and of the frame shift, for the
    #: projection uncertainty (:func:`.uncertainty.calibration_covariance`), or None
    covariance: dict | None = None
    #: held-out validation (:func:`.diagnostics.cross_validate`), when asked for
    validation: dict | None = None
    #: the corners calibrated on (saved in the files so ``uwcalib report`` can redraw them)
    object_points: list | None = None
    image_points: list | None = None
    #: the detector's 1-σ of each of those corners (px per axis), or empty when unknown
    corner_sigma: list = field(default_factory=list)
    #: with drop_flagged: the views dropped and the calibration before dropping them
    dropped_views: list = field(default_factory=list)
    before_drop: dict | None = None
    #: "the model does not fit" notes (:func:`model_fit_warnings`)
    model_warnings: list = field(default_factory=list)
    #: with model="auto": one row per candidate model (held-out error, rms, parameters)
    model_selection: list = field(default_factory=list)
    #: the trust verdict (:func:`uwcalib.verdict.assess`)
    verdict: object = None
    #: ``{"weights": "none" | "detector", "floor_px": σ_floor}`` where the detector's σ is known: the
    #: corner error it does not explain (:func:`uwcalib.refine.corner_weights`), and whether it weighted the fit
    weighting: dict | None = None
    #: a housing's calibration (:func:`uwcalib.refraction.calibrate_housing`): the port's kind, free
    #: parameters, the pinhole's rms on the same views, the views in air and their rms, the
    #: parameters the views do not determine, and (jackknife) leave-one-view-out σ
    housing: dict | None = None

    # --- the paper's pipeline's names ---------------------------------------------------------
    @property
    def model(self) -> str:
        return self.camera.model.name

    @property
    def theta(self) -> np.ndarray:
        """(D,) the lens parameters (opencv5: the paper's order fx, fy, u0, v0, k1, k2, k3, p1, p2)."""
        return self.camera.params

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.camera.param_names

    @property
    def image_size(self) -> tuple[int, int]:
        return self.camera.image_size

    @property
    def camera_matrix(self) -> np.ndarray:
        return self.camera.camera_matrix

    @property
    def dist_coeffs(self) -> np.ndarray | None:
        """OpenCV's distortion vector (opencv5: 5, opencv8: 8, kb4: cv2.fisheye's 4); None for
        a model OpenCV does not have."""
        if self.camera.model.opencv is None:
            return None
        return self.camera.to_opencv()[1]

    @property
    def zhang(self) -> ZhangSolution | None:
        return self.reference

    optimizer = property(lambda self: self.config.optimizer_for(self.camera.model))
    metric = property(lambda self: self.config.metric)
    bounds_name = property(lambda self: self.search.bounds_name)

    @property
    def _run(self):
        return self.search.run

    # the search's settings and record; what a result without a search (optimizer "zhang") says
    iterations = _of_search(lambda r, c: c.iterations, None)
    max_evaluations = _of_search(lambda r, c: c.max_evaluations, None)
    population = _of_search(lambda r, c: c.population, None)
    coordinates = _of_search(lambda r, c: c.coordinates, None)
    seed = _of_search(lambda r, c: r.seed, None)
    history = _of_search(lambda r, c: r.history, np.zeros(0))
    history_nfev = _of_search(lambda r, c: r.history_nfev, np.zeros(0, int))
    nfev = _of_search(lambda r, c: int(r.nfev), 0)
    nit = _of_search(lambda r, c: int(r.nit), 0)
    stop_reason = _of_search(lambda r, c: r.stop_reason, "closed form + LM")

    @property
    def bounds(self):
        return None if self.search.lb is None else (self.search.lb, self.search.ub)

    def save(self, path) -> None:
        """Write the calibration: OpenCV FileStorage YAML, or JSON for a ``.json`` path."""
        from .calibfile import save

        save(self, path)

    def summary(self) -> str:
        """Human-readable lines: parameters, errors under every metric, evaluations, diagnostics."""
        head = f"model {self.model}, optimizer {self.optimizer}"
        if self._run is not None:
            head += (f" (seed {self.seed}, coordinates {self.coordinates}, bounds {self.bounds_name}, fitness metric "
                     f"{self.metric}, objective {self.objective}, init {self.init})")
        lines = [head]
        for row in self.model_selection:
            lines.append(f"  model {row['model']:<8s} held-out rms {row['held_out_rms']:.6g} px  rms {row['rms']:.6g} px"
                         f"  ({row['n_params']} parameters){'  <- chosen' if row['model'] == self.model else ''}")
        if self.refined:
            lines.append(f"  refined: {self.refine_note}")
        lines.append("  " + "  ".join(f"{n}={v:.6g}" for n, v in zip(self.param_names, self.theta)))
        lines.append("  error px: " + "  ".join(f"{m}={self.metrics[m]:.6g}" for m in METRICS))
        if self.zhang_metrics is not None and self.optimizer != "zhang":
            lines.append(f"  {self.reference.method} px: "
                         + "  ".join(f"{m}={self.zhang_metrics[m]:.6g}" for m in METRICS))
        elif self.reference is None and self.reference_note:
            lines.append(f"  OpenCV's own {self.model} calibration: {self.reference_note}")
        if self._run is not None:
            lines.append(f"  evaluations {self.nfev}, iterations {self.nit} (stopped: {self.stop_reason})")
        if self.std_theta is not None:
            lines.append("  std dev: " + "  ".join(f"{n}={v:.3g}" for n, v in zip(self.param_names, self.std_theta)))
        undetermined = (getattr(self, "covariance", None) or {}).get("undetermined")
        if undetermined:  # the std devs above and the covariance leave that combination out
            from .uncertainty import undetermined_note

            lines.append(f"  {undetermined_note(undetermined)} (and so do the std devs)")
        if self.housing is not None:
            h = self.housing
            if h.get("std_jackknife") is not None:
                lines.append("  std dev (jackknife, leave one view out): "
                             + "  ".join(f"{n}={v:.3g}" for n, v in zip(self.param_names, h["std_jackknife"])))
            line = (f"  {h['kind']} port: OpenCV's pinhole on the same views in water rms {h['pinhole_rms']:.6g} px "
                    f"(refraction absorbed), this model {self.rms:.6g} px")
            if h["air_views"]:
                line += f"; {h['air_views']} views in air, rms {h['air_rms']:.6g} px"
            lines.append(line)
        for warning in self.model_warnings:
            lines.append(f"  model check: {warning}")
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
        detector_sigma = np.array([v.get("corner_sigma_px", np.nan) for v in self.views], float)
        if np.isfinite(detector_sigma).any():
            lines.append(f"  detector's corner sigma per view (median, px per axis): {np.nanmin(detector_sigma):.3g}"
                         f"–{np.nanmax(detector_sigma):.3g}")
        if self.weighting is not None and self.weighting["weights"] == "detector":
            lines.append(f"  corners weighted by the detector's sigma, with a floor of {self.weighting['floor_px']:.3g} px "
                         "for what the detector cannot see (the rms above is the unweighted figure of this fit)")
        elif self.weighting is not None and self.weighting["floor_px"] < np.median(np.concatenate(self.corner_sigma)):
            lines.append(f"  the detector's sigma explains these residuals (floor {self.weighting['floor_px']:.3g} px beyond "
                         "it): --weights detector would weight the corners by it (measured: closer to the truth in turbid "
                         "water, docs/corners.md)")
        if self.validation is not None:
            lines.append(f"  held-out ({self.validation['folds']} folds): rms {self.validation['held_out_rms']:.6g} px")
        lines.append(f"  outlier corners: {len(self.outliers)} beyond the threshold (robust sigma {self.robust_sigma:.3g} px)"
                     + (f"; {len(self.rejected)} rejected before this fit" if self.rejected else ""))
        if self.ground_truth is not None:
            from .scoring import GROUND_TRUTH_LABELS

            lines.append("  ground truth: " + "  ".join(
                f"{GROUND_TRUTH_LABELS[k]}={'n/a' if v is None else f'{v:.4g}'}" for k, v in self.ground_truth.items()))
        return "\n".join(lines)


# --- entry ------------------------------------------------------------------------------------

def calibrate(obs: Observations | None = None, object_points=None, image_points=None, image_size=None, *,
              config: CalibrationConfig | None = None, callback: Callable | None = None, ground_truth=None,
              progress: Callable[[str], None] | None = None, **options) -> CalibrationResult:
    """Calibrate a camera from chessboard observations.

    obs: :class:`Observations` — or ``object_points, image_points, image_size`` (keywords, or
    positionally in the order ``cv2.calibrateCamera`` takes them).

    Options (a :class:`~uwcalib.config.CalibrationConfig`; ``config=`` gives one whole):

    model: ``"opencv5"`` (default; the paper's), ``"opencv8"``, ``"kb4"``, ``"ds"`` or ``"auto"``
    (each candidate calibrated and scored by k-fold held-out error; the lowest wins, ties within
    1 % going to fewer parameters). fix: parameter names held at the start.
    optimizer: one of :data:`OPTIMIZERS`; ``"zhang"`` is OpenCV's calibration alone.
    iterations / max_evaluations: the budget, whichever comes first. population, seed.
    metric: the fitness (``sum``, ``mean``, ``rms``, ``tutorial``). bounds: ``"tight"``, ``"paper"``
    (opencv5), ``"fov"`` or ``(lb, ub)`` in the model's parameter order. coordinates: ``"raw"``,
    ``"unit"`` or ``"centred"`` (where the optimiser searches; :mod:`.search_space`).
    include_start: put the start in the initial population (the paper draws its population at
    random: ``False``). optimizer_options: the optimiser's hyper-parameters (its class docstring).
    objective: ``"fixed"`` — poses held at the start's (the paper's implementation); ``"refit"`` —
    every view's pose re-solved per candidate (:mod:`.pose_refit`; Eq. 12 as written).
    init: ``"zhang"`` — search around OpenCV's calibration; ``"none"`` — no calibration needed: the
    model's field-of-view box, poses from homographies (implies ``objective="refit"``). Default:
    ``"zhang"`` for the pinhole models, ``"none"`` for kb4 and ds.
    refine: finish with a joint LM of the lens and every pose (default True); with
    ``never_worse`` (default) the result is OpenCV's own calibration whenever that has the lower
    RMS. ``refine=False`` returns the metaheuristic's own answer (the paper's method).
    loss, loss_scale: the refinement's loss (``"linear"``; ``"soft_l1"``, ``"huber"``,
    ``"cauchy"``: robust, turning at ``loss_scale`` px, after the least-squares fit).
    reject_outliers / outlier_threshold: drop the corners beyond ``outlier_threshold`` robust
    sigmas and calibrate once more. drop_flagged: calibrate again without the flagged views.
    validate: ``"kfold:K"`` or ``"loo"``: held-out error, each fold running this same pipeline.

    callback(state): after each optimiser iteration (returning True stops the run).
    progress(line): told what a long run is doing (``model="auto"``: each candidate and fold).
    ground_truth: a :class:`uwcalib.scoring.GroundTruth` (synthetic data): the result is scored
    against it (``result.ground_truth``).
    """
    if obs is not None and not isinstance(obs, Observations) and image_points is not None and image_size is None:
        # calibrate(object_points, image_points, image_size), cv2.calibrateCamera's order
        obs, object_points, image_points, image_size = None, obs, object_points, image_points
    if obs is None:
        if object_points is None or image_points is None or image_size is None:
            raise InputError("give Observations, or object_points, image_points and image_size")
        obs = Observations(list(object_points), list(image_points), tuple(image_size))
    elif not isinstance(obs, Observations):
        raise InputError(f"expected uwcalib.Observations (or object_points, image_points, image_size), "
                         f"got {type(obs).__name__}")
    config = CalibrationConfig.build(config, **options)
    with single_threaded_blas():
        result = _calibrate(obs, config, callback, progress)
    if ground_truth is not None:
        result.ground_truth = ground_truth.score(result.camera)
    from .verdict import assess

    result.verdict = assess(result)
    return result


def single_threaded_blas():
    """A context in which BLAS/LAPACK run on the calling thread: every matrix uwcalib factorises is
    small (a few hundred unknowns) and its parallel work is numba's; OpenBLAS's threads on such
    matrices cost, on a machine whose other core is busy, 500× the work (measured: a 243 × 243
    Cholesky 0.8 ms on one thread, 460 ms on two with the machine loaded)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _calibrate(obs: Observations, config: CalibrationConfig, callback=None, progress=None) -> CalibrationResult:
    if config.model == "auto":
        result = select_model(obs, config, callback, progress)
    else:
        result = _fit(obs, config, callback)
        if config.validate:
            result.validation = cross_validate(obs, parse_validation(config.validate, obs.n_views),
                                               lambda fold: _fit(fold, config))
    return result


def _fit(obs: Observations, config: CalibrationConfig, callback=None) -> CalibrationResult:
    """The pipeline with its re-runs (dropping flagged views, rejecting outlier corners)."""
    if config.drop_flagged:
        inner = config.replace(drop_flagged=False)
        first = _fit(obs, inner, callback)
        flagged = [i for i, v in enumerate(first.views) if v["flags"]]
        keep = [i for i in range(obs.n_views) if i not in flagged]
        if not flagged or len(keep) < 3:
            return first
        second = _fit(obs.subset(keep), inner, callback)
        second.dropped_views = [{"name": first.views[i]["name"], "flags": first.views[i]["flags"]} for i in flagged]
        second.before_drop = {"rms": first.rms, **{f"error_{m}": first.metrics[m] for m in first.metrics},
                              "theta": first.theta.tolist()}
        return second
    if config.reject_outliers:
        inner = config.replace(reject_outliers=False)
        first = _fit(obs, inner, callback)
        second = _fit(_without_outliers(first, obs), inner, callback)
        second.rejected = list(first.outliers)
        return second
    return _single(obs, config, callback)


def _single(obs: Observations, config: CalibrationConfig, callback=None) -> CalibrationResult:
    model = config.camera_model()
    if model.housing is not None:
        from .refraction import calibrate_housing

        return calibrate_housing(obs, config, callback)
    optimizer = config.optimizer_for(model)
    obs.require_views(3)
    if config.weights == "detector" and not obs.corner_sigma:
        raise InputError("weights detector: these observations carry no per-corner σ from uwcalib's detector "
                         "(corners given directly, or read from an old cache); use weights none")
    free = config.free_mask(model)
    init = config.init_for(model)
    if init == "none" and config.objective == "fixed":
        raise InputError(f"objective 'fixed' needs a start to hold the poses at, and model {model.name} starts "
                         "from no calibration (init none): use objective 'refit', or init 'zhang' where OpenCV "
                         "has the model")
    objective = config.objective_for(init)
    weighting = None
    # 1. start
    reference, reference_note = (opencv_calibration(obs, model) if model.opencv
                                 else (None, f"none (OpenCV has no {model.name} model)"))
    if init == "zhang":
        if reference is None:
            raise InputError(f"model {model.name}: OpenCV's calibration is not available ({reference_note}); "
                             f"use init='none' (--init none)")
        start, start_poses = reference.theta, (reference.rvecs, reference.tvecs)
    else:
        fov_lb, fov_ub, start = model.fov_box(obs.image_size)
        start_poses = (None, None)
    # 2. search
    if optimizer == "zhang":
        if reference is None:
            raise InputError(f"optimizer zhang: OpenCV has no {model.name} calibration of these corners "
                             f"({reference_note}); choose a metaheuristic")
        params, rvecs, tvecs = reference.theta.copy(), reference.rvecs, reference.tvecs
        search = Search(None, None, None, None)
        objective = "fixed"
        refined, note = False, ""
        opencv_figures = (reference.rms, reference.per_view_rms)
        if config.weights == "detector":
            params, rvecs, tvecs, weighting, note = _weighted(obs, model, params, rvecs, tvecs, free)
            refined, opencv_figures = True, None
            if config.loss != "linear":
                params, rvecs, tvecs, robust_note = _robust(obs, model, params, rvecs, tvecs, free, config, weighting)
                note += robust_note
    else:
        lb, ub, bounds_name = _box(config.bounds, model, init, start, obs.image_size,
                                   (fov_lb, fov_ub) if init == "none" else None)
        fitness = (ReprojectionObjective(obs, *start_poses, config.metric, model) if objective == "fixed"
                   else RefitObjective(obs, *start_poses, metric=config.metric, model=model))
        if optimizer == "none":  # no search: the start goes to the refinement
            run, params = None, start.copy()
        else:
            params, run = run_search(fitness, start, free, lb, ub, config, optimizer, callback)
        if not np.all(np.isfinite(params)):
            raise InputError("every candidate in the search box scored inf (no finite reprojection error): "
                             "check --bounds")
        rvecs, tvecs = start_poses if objective == "fixed" else fitness.poses(params)
        search = Search(lb, ub, bounds_name, run)
        refined, note, opencv_figures = False, "", None
        # 3. refine
        if config.refine:
            params, rvecs, tvecs, note, opencv_figures, weighting = _refine(obs, model, params, rvecs, tvecs, free,
                                                                            reference, config)
            refined = True
    return _describe(obs, config, model, params, rvecs, tvecs, free, reference, reference_note, start, search,
                     objective, init, refined, note, opencv_figures, weighting=weighting)


def _weighting_record(obs, residuals, free, weighting, model):
    """``CalibrationResult.weighting``: the weighted fit's (``weighting`` from :func:`_weighted`),
    else, where the detector's σ is known, the floor these residuals (M, 2) leave beyond it — the
    summary's hint — or None (no σ, no degrees of freedom, or a housing, which is not weighted)."""
    if weighting is not None:
        return {"weights": "detector", "floor_px": weighting["floor_px"]}
    if not obs.corner_sigma or model.housing is not None:
        return None
    from .refine import corner_weights

    try:
        _, floor = corner_weights(np.concatenate(obs.corner_sigma), residuals, int(np.sum(free)) + 6 * obs.n_views)
    except ValueError:  # no degrees of freedom: nothing to say
        return None
    return {"weights": "none", "floor_px": floor}


def _robust(obs, model, params, rvecs, tvecs, free, config, weighting):
    """The robust least squares of ``config.loss`` after the fit (on the weighted residuals of a
    weighted one): (params, rvecs, tvecs, the note's addition)."""
    params, rvecs, tvecs = least_squares_refine(obs, model, params, rvecs, tvecs, config.loss, config.loss_scale,
                                                free=free,
                                                sqrt_weight=None if weighting is None else weighting["sqrt_weight"])
    return params, rvecs, tvecs, f"; then robust least squares ({config.loss}, scale {config.loss_scale:g} px)"


def _weighted(obs, model, params, rvecs, tvecs, free):
    """The joint LM again, each corner weighted by its detector σ and a floor estimated from the
    residuals (:func:`uwcalib.refine.corner_weights`), from the unweighted solution; →
    (params, rvecs, tvecs, {"sqrt_weight" (M,), "floor_px"}, a note)."""
    from .refine import corner_weights

    residuals = ReprojectionObjective(obs, rvecs, tvecs, "rms", model).residuals(params)
    unknowns = int(np.sum(free)) + 6 * obs.n_views
    if 2 * obs.n_points <= unknowns:
        raise InputError(f"weights detector: {obs.n_points} corners leave no degrees of freedom for the "
                         f"{unknowns} unknowns (the noise floor cannot be estimated)")
    sqrt_weight, floor = corner_weights(np.concatenate(obs.corner_sigma), residuals, unknowns)
    params, rvecs, tvecs = least_squares_refine(obs, model, params, rvecs, tvecs, free=free, sqrt_weight=sqrt_weight)
    note = (f"weighted least squares: each corner by 1 / (σ_detector² + σ_floor²), σ_floor {floor:.3f} px "
            "estimated from the residuals (what the detector cannot see: board, model); the rms is therefore "
            "above the unweighted optimum's")
    return params, rvecs, tvecs, {"sqrt_weight": sqrt_weight, "floor_px": floor}, note


def run_search(fitness, start, free, lb, ub, config, optimizer: str, callback=None):
    """Stage 2: the metaheuristic ``optimizer`` over the free parameters in the box (lb, ub), in
    ``config.coordinates``, scoring whole populations with ``fitness(params (P, D)) -> (P,)``;
    → (the best full parameter vector (D,), the optimiser's result)."""
    space = SearchSpace(lb[free], ub[free], start[free], config.coordinates)

    def physical(Z):  # search coordinates (P, D_free) → full parameter vectors (P, D)
        X = np.broadcast_to(start, (np.atleast_2d(Z).shape[0], start.size)).copy()
        X[:, free] = space.to_physical(np.atleast_2d(Z))
        return X

    solver = optim.make(optimizer, **dict(config.optimizer_options))
    run = solver.minimize(
        lambda Z: fitness(physical(Z)), space.search_lb, space.search_ub,
        iterations=config.iterations, max_evaluations=config.max_evaluations, population=config.population,
        seed=config.seed, callback=callback, x0=space.to_search(space.start) if config.include_start else None,
    )
    return physical(run.x)[0], run


def _box(bounds, model, init, start, image_size, fov_box):
    """(lb, ub, name) over all of the model's parameters."""
    if bounds is None:
        bounds = "fov" if init == "none" else "tight"
    if isinstance(bounds, str):
        if bounds == "fov":
            lb, ub = fov_box if fov_box is not None else model.fov_box(image_size)[:2]
        elif bounds == "tight":
            if init == "none":
                lb, ub = fov_box
                bounds = "fov"
            else:
                lb, ub = model.tight_box(start, image_size)
        elif bounds == "paper":
            if model.name != "opencv5":
                raise InputError(f"bounds 'paper': the paper's box is for opencv5 (model {model.name}: tight or fov)")
            from .search_space import preset_bounds

            lb, ub = preset_bounds("paper", start, image_size)
        else:
            raise InputError(f"bounds {bounds!r}: choose one of {', '.join((*BOUNDS_PRESETS, 'fov'))} or give (lb, ub)")
        return np.asarray(lb, float), np.asarray(ub, float), bounds
    try:
        lb, ub = bounds
    except (TypeError, ValueError):
        raise InputError("bounds: give a preset name or a pair (lb, ub)") from None
    lb, ub = check_bounds(lb, ub, model.param_names)
    return lb, ub, "custom"


def _refine(obs, model, params, rvecs, tvecs, free, reference, config):
    """Stage 3: (params, rvecs, tvecs, note, OpenCV's (rms, per-view rms) when OpenCV's LM made
    the result, else None, the corner weighting of ``config.weights`` (:func:`_weighted`) or None)."""
    figures = None
    opencv_lm = model.opencv == "pinhole" and free.all()
    if opencv_lm:
        try:
            params, rvecs, tvecs, rms, per_view = opencv_refine(obs, model, params)
            figures = (rms, per_view)
            note = (f"joint LM ({reference.method if reference else 'cv2.calibrateCamera'}, "
                    "CALIB_USE_INTRINSIC_GUESS) from the metaheuristic")
        except InputError:  # OpenCV refused the start: the model's own least squares instead
            opencv_lm = False
    if not opencv_lm:
        params, rvecs, tvecs = least_squares_refine(obs, model, params, rvecs, tvecs, free=free)
        rms = ReprojectionObjective(obs, rvecs, tvecs, "rms", model).metrics(params)["rms"]
        note = "joint LM (scipy least_squares, the model's analytic Jacobian) from the metaheuristic"
    if reference is not None:
        same = abs(rms - reference.rms) <= SAME_OPTIMUM * reference.rms
        if same:
            note += f": the same optimum as OpenCV's own calibration ({reference.method}, rms {reference.rms:.9g})"
        elif rms < reference.rms:
            note += f": a better basin than OpenCV's own calibration ({reference.method}, rms {reference.rms:.9g})"
        # OpenCV's fit frees every parameter: it may replace ours only where it agrees on the fixed ones
        honours_fixed = free.all() or np.allclose(reference.theta[~free], params[~free], rtol=0, atol=1e-12)
        if config.never_worse and honours_fixed and rms > reference.rms:
            params, rvecs, tvecs = reference.theta.copy(), reference.rvecs, reference.tvecs
            figures = (reference.rms, reference.per_view_rms)
            if not same:
                note = f"OpenCV's own calibration ({reference.method}): the refined metaheuristic result was not better"
            else:
                note += f"; OpenCV's own solution kept (lower by {rms - reference.rms:.1e} px)"
    weighting = None
    if config.weights == "detector":  # from the unweighted optimum (never worse than OpenCV's) above
        params, rvecs, tvecs, weighting, weighted_note = _weighted(obs, model, params, rvecs, tvecs, free)
        figures = None
        note += f"; then {weighted_note}"
    if config.loss != "linear":
        params, rvecs, tvecs, robust_note = _robust(obs, model, params, rvecs, tvecs, free, config, weighting)
        figures = None
        note += robust_note
    return params, rvecs, tvecs, note, figures, weighting


#: relative RMS difference within which the refined result and OpenCV's are the same optimum
SAME_OPTIMUM = 1e-6


def _describe(obs, config, model, params, rvecs, tvecs, free, reference, reference_note, start, search, objective,
              init, refined, note, opencv_figures=None, uncertainty=None, weighting=None) -> CalibrationResult:
    """Stage 4: every figure of the final fit. uncertainty: ``(intrinsic_uncertainty record,
    calibration_covariance record or None)`` computed by the caller over more views than ``obs``
    (a housing's views in air), instead of over ``obs``. weighting: a weighted fit's (:func:`_weighted`)."""
    sqrt_weight = None if weighting is None else weighting["sqrt_weight"]
    camera = Camera(model, params, obs.image_size, free)
    errors = ReprojectionObjective(obs, rvecs, tvecs, config.metric, model)
    residuals = errors.residuals(params)  # (M, 2), once for every figure below
    if not np.all(np.isfinite(residuals)):
        raise InputError(f"model {model.name}: some corners fall outside the calibrated model's domain "
                         "(a degenerate fit); check the pattern and the views")
    metrics = report_metrics(residuals, errors.points_per_view)
    views = view_diagnostics(obs, residuals)
    uncertainty, covariance = uncertainty or describe_uncertainty(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    flagged, sigma = flag_outliers(residuals, config.outlier_threshold)
    view_of = errors.view_of_point
    local = np.arange(errors.n_points) - errors.view_start[view_of]
    norms = np.linalg.norm(residuals, axis=1)
    outliers = [(obs.names[view_of[i]], int(local[i]), float(norms[i])) for i in np.flatnonzero(flagged)]
    zhang_metrics = None
    if reference is not None:
        zhang_metrics = ReprojectionObjective(obs, reference.rvecs, reference.tvecs, config.metric, model).metrics(reference.theta)
    result = CalibrationResult(
        camera=camera, config=config, reference=reference, reference_note=reference_note, start=np.asarray(start),
        search=search, rvecs=np.asarray(rvecs, float), tvecs=np.asarray(tvecs, float),
        # rms: OpenCV's own figure where OpenCV's LM made the result (equal to ours to ~1e-15)
        rms=float(metrics["rms"] if opencv_figures is None else opencv_figures[0]),
        per_view_rms=(np.array([v["error_rms"] for v in views]) if opencv_figures is None
                      else np.asarray(opencv_figures[1], float)),
        metrics=metrics, zhang_metrics=zhang_metrics,
        objective=objective, init=init, refined=refined, refine_note=note,
        view_names=list(obs.names), detection=list(obs.report), outliers=outliers, robust_sigma=sigma,
        views=views, coverage=coverage(obs), std_theta=uncertainty["theta"], std_rvecs=uncertainty["rvecs"],
        std_tvecs=uncertainty["tvecs"], covariance=covariance, object_points=list(obs.object_points), image_points=list(obs.image_points),
        corner_sigma=list(obs.corner_sigma),
        outlier_views=[int(view_of[i]) for i in np.flatnonzero(flagged)],
    )
    result.model_warnings = model_fit_warnings(result, residuals, errors)
    result.weighting = _weighting_record(obs, residuals, free, weighting, model)
    return result


def describe_uncertainty(obs, camera, rvecs, tvecs, air=None, sqrt_weight=None):
    """(parameter standard deviations of :func:`.diagnostics.intrinsic_uncertainty`, the projection
    covariance of :func:`.uncertainty.calibration_covariance`), each empty or None where the views
    cannot give it; sqrt_weight: (M,) a weighted fit's corner weights."""
    try:
        uncertainty = intrinsic_uncertainty(obs, camera.params, rvecs, tvecs, camera.model, camera.free, air,
                                            sqrt_weight)
    except (InputError, np.linalg.LinAlgError):
        uncertainty = {"theta": None, "rvecs": None, "tvecs": None}
    try:
        covariance = calibration_covariance(obs, camera, rvecs, tvecs, air=air, sqrt_weight=sqrt_weight)
    except (InputError, np.linalg.LinAlgError):
        covariance = None
    return uncertainty, covariance


def _without_outliers(result: CalibrationResult, obs: Observations) -> Observations:
    """``obs`` without the corners ``result`` flagged (views left with fewer than 6 corners go).
    Views are identified by index, so equal names from two folders cannot be confused."""
    drop: dict[int, set] = {}
    for view, entry in zip(result.outlier_views, result.outliers):
        drop.setdefault(int(view), set()).add(int(entry[1]))
    keep_obj, keep_img, keep_names, keep_sigma, keep_ids = [], [], [], [], []
    for v, (obj, img) in enumerate(zip(obs.object_points, obs.image_points)):
        mask = np.ones(len(img), dtype=bool)
        mask[list(drop.get(v, ()))] = False
        if mask.sum() >= 6:
            keep_obj.append(obj[mask])
            keep_img.append(img[mask])
            keep_names.append(obs.names[v])
            if obs.corner_sigma:
                keep_sigma.append(obs.corner_sigma[v][mask])
            if obs.corner_ids:
                keep_ids.append(obs.corner_ids[v][mask])
    return Observations(keep_obj, keep_img, obs.image_size, keep_names, list(obs.report), corner_sigma=keep_sigma,
                        corner_ids=keep_ids)


#: the model check: an rms above this (px) with radially structured residuals means "wrong model"
MODEL_CHECK_RMS_PX = 1.0
#: … structured: the residuals' component along the ray from the principal point carries more
#: than this share of their power (isotropic detector noise: ½)
MODEL_CHECK_RADIAL_SHARE = 0.7


def model_fit_warnings(result: CalibrationResult, residuals: np.ndarray, errors: ReprojectionObjective) -> list[str]:
    """"The model does not fit" when the rms exceeds 1 px and the residuals are radially
    structured: their component along the ray from the principal point carries most of their
    power (> 70 %; detector noise alone gives about half), the signature of a lens whose radial
    distortion the model cannot follow."""
    if result.rms <= MODEL_CHECK_RMS_PX:
        return []
    offset = errors.observed - result.camera.params[2:4]
    radius = np.linalg.norm(offset, axis=1)
    radial = (residuals * offset).sum(axis=1) / np.maximum(radius, 1e-9)
    share = float((radial ** 2).sum() / max((residuals ** 2).sum(), 1e-30))
    if share < MODEL_CHECK_RADIAL_SHARE:
        return []
    wider = {"opencv5": "kb4 (or opencv8)", "opencv8": "kb4", "kb4": "ds", "ds": "kb4"}[result.model]
    return [f"rms {result.rms:.3g} px with radially structured residuals ({100 * share:.0f} % of the residual "
            f"power along the radius): the {result.model} model does not fit this lens; try --model {wider} "
            f"(or --model auto)"]


# --- model choice -------------------------------------------------------------------------------

#: relative held-out difference within which two models tie (the one with fewer parameters wins)
AUTO_TIE = 0.01


def select_model(obs: Observations, config: CalibrationConfig, callback=None, progress=None) -> CalibrationResult:
    """Calibrate with each of ``config.auto_models``, score each by k-fold held-out error
    (``config.validate`` if given, else ``config.auto_validate``), return the best one's result
    with the table it was chosen from (``result.model_selection``). ``progress(line)`` is told
    each candidate and fold as it starts."""
    validate = config.validate or config.auto_validate
    folds = parse_validation(validate, obs.n_views)
    rows, results = [], {}
    say = progress if progress is not None else (lambda line: None)
    for i, name in enumerate(config.auto_models, 1):
        candidate = config.replace(model=name, validate=None, fix=())
        label = f"model auto: candidate {i}/{len(config.auto_models)} {name}"

        def fit_fold(fold, c=candidate, label=label, fold_number=itertools.count(1)):
            say(f"{label}, held-out fold {next(fold_number)}/{folds}")
            return _fit(fold, c)

        try:
            say(f"{label}, all {obs.n_views} views")
            res = _fit(obs, candidate, callback)
            validation = cross_validate(obs, folds, fit_fold)
        except InputError as exc:
            rows.append({"model": name, "n_params": get_model(name).n_params, "rms": float("nan"),
                         "held_out_rms": float("nan"), "note": str(exc)})
            continue
        res.validation = validation
        results[name] = res
        rows.append({"model": name, "n_params": res.camera.model.n_params, "rms": res.rms,
                     "held_out_rms": validation["held_out_rms"], "note": ""})
    scored = [r for r in rows if np.isfinite(r["held_out_rms"])]
    if not scored:
        raise InputError("model auto: no candidate model could be calibrated: " + "; ".join(r["note"] for r in rows))
    best = min(r["held_out_rms"] for r in scored)
    tied = [r for r in scored if r["held_out_rms"] <= best * (1 + AUTO_TIE)]
    chosen = min(tied, key=lambda r: (r["n_params"], r["held_out_rms"]))
    result = results[chosen["model"]]
    result.model_selection = rows
    return result
