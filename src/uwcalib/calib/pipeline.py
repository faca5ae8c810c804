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
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import optim
from .config import CalibrationConfig
from .diagnostics import coverage, cross_validate, parse_validation
from ..core.threads import single_threaded_blas  # moved; still importable from here
from ..core.errors import InputError
from ..models import Camera, get_model
from .objective import ReprojectionObjective
from ..core.observations import Observations
from .pose_refit import RefitObjective
from .refine import SAME_OPTIMUM, least_squares_refine, lowest_basin, opencv_refine
from .search_space import BOUNDS_PRESETS, check_bounds
from .zhang import opencv_calibration
from .result import (MODEL_CHECK_RADIAL_SHARE, MODEL_CHECK_RMS_PX, CalibrationResult, FinalFit, Search, _describe,
                     _weighting_record, describe_uncertainty, model_fit_warnings)  # moved; still importable from here
from .search import run_search  # moved; still importable from here

#: names accepted by ``calibrate(optimizer=...)`` (and ``"none"``: no search, the start refined)
OPTIMIZERS: tuple[str, ...] = ("zhang", *optim.ALGORITHMS)
#: the coordinates ``calibrate`` searches in unless told: see the README's measurements
DEFAULT_COORDINATES = "centred"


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
    elif object_points is not None or image_points is not None or image_size is not None:
        raise InputError("give Observations, or object_points, image_points and image_size, not both")
    _check_arguments(config, callback, progress, ground_truth)
    config = CalibrationConfig.build(config, **options)
    with single_threaded_blas():
        result = _calibrate(obs, config, callback, progress)
    if ground_truth is not None:
        result.ground_truth = ground_truth.score(result.camera)
    from .verdict import assess

    result.verdict = assess(result)
    return result


def _check_arguments(config, callback, progress, ground_truth) -> None:
    """The arguments beside the options, checked before any work (a wrong ground truth was found
    only after the whole calibration)."""
    if config is not None and not isinstance(config, CalibrationConfig):
        raise InputError(f"config {config!r}: a uwcalib CalibrationConfig, or None")
    for name, value in (("callback", callback), ("progress", progress)):
        if value is not None and not callable(value):
            raise InputError(f"{name} {value!r}: a function, or None")
    if ground_truth is not None and not callable(getattr(ground_truth, "score", None)):
        raise InputError(f"ground_truth {ground_truth!r}: a uwcalib GroundTruth (uwcalib.calib.scoring), or None")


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
        from .housings import calibrate_housing

        return calibrate_housing(obs, config, callback)
    optimizer = config.optimizer_for(model)
    obs.require_views(3)
    if config.weights == "detector" and not obs.corner_sigma:
        raise InputError("weights detector: these observations carry no per-corner σ from uwcalib's detector "
                         "(corners given directly, or read from an old cache); use weights none")
    if config.weights == "detector":
        obs.check_corner_sigma()  # again: a list can be edited after the Observations were made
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
            flat = _degenerate_views(obs)
            if flat:  # init none cannot help: the board itself is degenerate
                raise InputError(f"OpenCV's calibration failed ({reference_note}): the board points of {flat} are "
                                 "collinear (or all one point); a board needs corners in two directions")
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
    fit = FinalFit(model, params, rvecs, tvecs, free, start, search, objective, init, refined, note, opencv_figures,
                   weighting)
    return _describe(obs, config, fit, reference, reference_note)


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
        params, rvecs, tvecs, rms, basin_note = lowest_basin(obs, model, params, rvecs, tvecs, free, rms)
        note += basin_note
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


# --- model choice -------------------------------------------------------------------------------

#: relative held-out difference within which two models tie (the one with fewer parameters wins)
AUTO_TIE = 0.01


def _views_needed(validate: str) -> int:
    """The fewest views with which every fold of the held-out rule ``validate`` (``loo``,
    ``kfold:K``) still trains on 3: each fold leaves out ⌈n / K⌉ views (one for ``loo``)."""
    k = None if validate == "loo" else int(validate.split(":", 1)[1])
    n = 3
    while n - (1 if k is None else math.ceil(n / min(k, n))) < 3:
        n += 1
    return n


def _degenerate_views(obs: Observations) -> str:
    """The views whose board points span less than a plane's two directions ("view03, view07"), or ""."""
    names = []
    for name, points in zip(obs.names, obs.object_points):
        centred = np.asarray(points, float) - np.mean(points, axis=0)
        singular = np.linalg.svd(centred, compute_uv=False) if len(centred) > 1 else np.zeros(1)
        if len(singular) < 2 or singular[1] <= 1e-9 * max(singular[0], 1e-300):
            names.append(name)
    return ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")


def select_model(obs: Observations, config: CalibrationConfig, callback=None, progress=None) -> CalibrationResult:
    """Calibrate with each of ``config.auto_models``, score each by k-fold held-out error
    (``config.validate`` if given, else ``config.auto_validate``), return the best one's result
    with the table it was chosen from (``result.model_selection``). ``progress(line)`` is told
    each candidate and fold as it starts."""
    validate = config.validate or config.auto_validate
    if config.validate is None:  # the default held-out rule: say what it needs, not an option never given
        needed = _views_needed(validate)
        if obs.n_views < needed:
            raise InputError(f"model auto chooses the model by its held-out error ({validate}: each fold calibrated "
                             f"without its views), which needs at least {needed} views; {obs.n_views} here: give "
                             f"--model ({', '.join(config.auto_models)})", param="model")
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
