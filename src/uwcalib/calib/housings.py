"""Calibrating a camera behind a refractive port (:mod:`uwcalib.models.housing`).

The stages of :mod:`uwcalib.pipeline`, for a housing model:

1. **start** — the lens from OpenCV's calibration of the views in air when there are any (the
   lens alone, exact), else of the views in water (which absorbs the refraction: for a flat port
   the focal length is divided by n_water, the paraxial magnification, and the distortion
   zeroed; for a dome, kept), the port at its nominal geometry; each view's pose from OpenCV's
   water fit, then re-solved through the port (Gauss–Newton, :class:`~uwcalib.pose_refit.RefitObjective`).
2. **search** (only on request: ``optimizer=`` a metaheuristic) — over the free parameters, the
   poses re-solved per candidate.
3. **refine** — joint Levenberg–Marquardt of the free lens and port parameters and every pose, of
   the views in water and (a joint fit) in air, the lens in common (:class:`~uwcalib.refine.JointProblem`).
4. **describe** — the figures of :func:`uwcalib.pipeline._describe` over the views in water; the
   port's parameters with their Jacobian standard deviations, and (``jackknife=True``) the
   leave-one-view-out spread; an identifiability check: a port parameter whose standard deviation
   is a large part of its plausible range, or that is almost perfectly correlated with another
   parameter, is reported as not determined by these views (with the parameters it trades
   against) rather than returned as physics.

Measured on the sixer51 dome set and synthetic flat ports: ``benchmarks/bench_housings.py``.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..models import Camera
from ..models.base import port_box
from ..models.housing import port_vector
from .objective import ReprojectionObjective
from ..core.observations import Observations
from .pose_refit import RefitObjective
from .refine import least_squares_refine, lowest_basin
from .zhang import opencv_calibration

#: |correlation| beyond which two parameters are reported as trading against each other
CORRELATION_LIMIT = 0.99
#: a port parameter whose 1-σ exceeds this fraction of its search box's half-width is not determined
SIGMA_LIMIT = 0.1


def _joined(water: Observations, air: Observations | None) -> tuple[Observations, np.ndarray]:
    """The views in water followed by those in air, and the (V,) in-air mask."""
    if air is None:
        return water, np.zeros(water.n_views, bool)
    joined = Observations(water.object_points + air.object_points, water.image_points + air.image_points,
                          water.image_size, names=list(water.names) + [f"air/{n}" for n in air.names])
    return joined, np.r_[np.zeros(water.n_views, bool), np.ones(air.n_views, bool)]


def housing_start(obs: Observations, air: Observations | None, model, port: np.ndarray):
    """Stage 1: (params (D,), water poses (rvecs, tvecs), air poses or None, the pinhole reference
    (OpenCV's fit of the water views) and a note)."""
    lens = model.lens
    if lens.opencv is None:
        raise InputError(f"housing: the lens {lens.name} has no OpenCV calibration to start from; "
                         "use opencv5, opencv8 or kb4 behind a port")
    water_fit, why = opencv_calibration(obs, lens)
    if water_fit is None:
        raise InputError(f"housing: OpenCV could not calibrate the views in water to start from ({why})")
    air_poses = None
    if air is not None:
        if air.image_size != obs.image_size:
            raise InputError(f"air views are {air.image_size[0]}x{air.image_size[1]} but the views in water "
                             f"{obs.image_size[0]}x{obs.image_size[1]}: the same camera is needed")
        air.require_views(3)
        air_fit, why = opencv_calibration(air, lens)
        if air_fit is None:
            raise InputError(f"housing: OpenCV could not calibrate the views in air ({why})")
        lens_params = air_fit.theta.copy()
        air_poses = (air_fit.rvecs, air_fit.tvecs)
        note = f"lens from OpenCV's calibration of {air.n_views} views in air (rms {air_fit.rms:.4g} px)"
    else:
        lens_params = water_fit.theta.copy()
        note = "lens from OpenCV's calibration of the views in water"
        if model.housing == "flat":
            n_water = port[model.param_names[model.n_lens:].index("n_water")]
            lens_params[:2] /= n_water
            lens_params[4:] = 0.0
            note += f" (focal / n_water {n_water:g}, no distortion)"
    params = np.concatenate([lens_params, port])
    refit = RefitObjective(obs, water_fit.rvecs, water_fit.tvecs, "rms", steps=10, model=model)
    rvecs, tvecs = refit.poses(params)
    return params, (rvecs, tvecs), air_poses, water_fit, note


def identifiability(names, values, std, covariance_free, free, model, nominal) -> list[str]:
    """Port parameters the views do not determine, one line each (empty when all are); their
    plausible range is :func:`~uwcalib.models.base.port_box` about the ``nominal`` port."""
    names = list(names)
    free_names = [n for n, f in zip(names, free) if f]
    n_free = len(free_names)
    cov = np.asarray(covariance_free)[:n_free, :n_free]
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = cov / np.outer(d, d)
    lb, ub = port_box(model.housing, nominal)
    half = dict(zip(names[model.n_lens:], (ub - lb) / 2.0))
    lines = []
    for i, name in enumerate(free_names):
        if name not in half:
            continue
        partners = [(free_names[j], corr[i, j]) for j in range(n_free) if j != i and abs(corr[i, j]) > CORRELATION_LIMIT]
        loose = std[names.index(name)] > SIGMA_LIMIT * half[name]
        if loose or partners:
            why = []
            if loose:
                why.append(f"1-sigma {std[names.index(name)]:.3g} is {std[names.index(name)] / half[name]:.0%} of its "
                           f"plausible range ±{half[name]:.3g}")
            if partners:
                why.append("trades against " + ", ".join(f"{p} (correlation {c:+.3f})" for p, c in partners))
            lines.append(f"{name} = {values[names.index(name)]:.4g} is not determined by these views: " + "; ".join(why))
    return lines


def jackknife(obs, air_mask, model, params, rvecs, tvecs, free) -> np.ndarray:
    """(D,) leave-one-view-out standard deviations (0 for a fixed parameter): each view (in water
    and in air) left out in turn, the joint fit redone from the solution;
    σ² = (n − 1)/n · Σ (θ_i − θ̄)² (Efron & Stein 1981)."""
    estimates = []
    for v in range(obs.n_views):
        keep = [i for i in range(obs.n_views) if i != v]
        if (~air_mask[keep]).sum() < 3:
            continue
        sub = obs.subset(keep)
        p, _, _ = least_squares_refine(sub, model, params, rvecs[keep], tvecs[keep], free=free, air=air_mask[keep],
                                       method="normal")
        estimates.append(p)
    estimates = np.array(estimates)
    n = len(estimates)
    if n < 2:
        raise InputError(f"jackknife: {obs.n_views} views leave fewer than 2 refits with 3 views in water each; "
                         "add views or drop --jackknife", param="jackknife")
    return np.where(free, np.sqrt((n - 1) / n * ((estimates - estimates.mean(axis=0)) ** 2).sum(axis=0)), 0.0)


def calibrate_housing(obs: Observations, config, callback=None):
    """The pipeline for a housing model (module docstring) → :class:`uwcalib.pipeline.CalibrationResult`."""
    from .search import run_search
    from .result import FinalFit, Search, _describe, describe_uncertainty

    model = config.camera_model()
    obs.require_views(3)
    port = port_vector(model.housing, dict(config.port))
    free = config.free_mask(model)
    notes = []
    air = config.air
    params, (rvecs, tvecs), air_poses, pinhole, start_note = housing_start(obs, air, model, port)
    tilt_free = model.housing == "flat" and free[model.param_names.index("port_tilt_x"):][:2].any()
    if tilt_free and model.lens.opencv == "pinhole" and air is None:
        for name in ("p1", "p2"):  # the tilt and the tangential terms describe the same image change
            i = model.param_names.index(name)
            free[i], params[i] = False, 0.0
        notes.append("p1, p2 held at 0: the port's tilt is free and, without views in air, would trade against them")
    start = params.copy()
    optimizer = config.optimizer_for(model)
    search = Search(None, None, None, None)
    if optimizer not in ("none", "zhang"):
        lb, ub = model.tight_box(start, obs.image_size)
        fitness = RefitObjective(obs, rvecs, tvecs, metric=config.metric, model=model)
        params, run = run_search(fitness, start, free, lb, ub, config, optimizer, callback)
        rvecs, tvecs = fitness.poses(params)
        search = Search(lb, ub, "tight", run)
    # 3. refine: every view, in water and in air, the lens in common
    joined, air_mask = _joined(obs, air)
    all_r = np.concatenate([rvecs, air_poses[0]]) if air is not None else rvecs
    all_t = np.concatenate([tvecs, air_poses[1]]) if air is not None else tvecs
    params, all_r, all_t = least_squares_refine(joined, model, params, all_r, all_t, free=free, air=air_mask,
                                                method="normal")
    if air is None and model.lens.other_basins is not None:  # the lens's known other minima (the double sphere's)
        rms = ReprojectionObjective(obs, all_r, all_t, "rms", model).metrics(params)["rms"]
        params, all_r, all_t, _, basin_note = lowest_basin(
            obs, model, params, all_r, all_t, free, rms,
            refine=lambda p, r, t: least_squares_refine(obs, model, p, r, t, free=free, method="normal"))
        if basin_note:
            notes.append(basin_note.lstrip("; "))
    if config.loss != "linear":
        params, all_r, all_t = least_squares_refine(joined, model, params, all_r, all_t, config.loss,
                                                    config.loss_scale, free=free, air=air_mask)
    water = ~air_mask
    rvecs, tvecs = all_r[water], all_t[water]
    note = (f"{start_note}; joint Levenberg–Marquardt of the lens, the port's "
            f"{', '.join(n for n, f in zip(model.param_names[model.n_lens:], free[model.n_lens:]) if f) or 'nothing'} "
            f"and every pose{' of the views in water and in air' if air is not None else ''}")
    if notes:
        note += "; " + "; ".join(notes)
    # the standard deviations and the projection covariance over every view, in water and in air
    unc, covariance = describe_uncertainty(joined, Camera(model, params, obs.image_size, free), all_r, all_t,
                                           air_mask)
    water_unc = dict(unc)
    if unc["rvecs"] is not None:
        water_unc["rvecs"], water_unc["tvecs"] = unc["rvecs"][water], unc["tvecs"][water]
    fit = FinalFit(model, params, rvecs, tvecs, free, start, search, "refit", "zhang", True, note)
    result = _describe(obs, config, fit, uncertainty=(water_unc, covariance))
    # 4. the port: identifiability
    details = {"kind": model.housing, "free": [n for n, f in zip(model.param_names, free) if f],
               "pinhole_rms": float(pinhole.rms), "air_views": 0 if air is None else air.n_views,
               "not_identifiable": [] if unc["theta"] is None else
               identifiability(model.param_names, params, unc["theta"], unc["covariance"], free, model, port)}
    if air is not None:
        air_errors = ReprojectionObjective(air, all_r[air_mask], all_t[air_mask], "rms", model.lens)
        details["air_rms"] = air_errors.metrics(params[:model.n_lens])["rms"]
        details["air_rvecs"], details["air_tvecs"] = all_r[air_mask], all_t[air_mask]
    if config.jackknife:
        details["std_jackknife"] = jackknife(joined, air_mask, model, params, all_r, all_t, free)
    result.housing = details
    result.model_warnings = result.model_warnings + [f"port: {line}" for line in details["not_identifiable"]]
    return result


def with_water(camera: Camera, n_water: float) -> Camera:
    """The same calibrated housing in other water (``n_water``): the lens and the port's geometry
    unchanged — valid because the water's index is a property of the water, not of the camera."""
    model = camera.model
    if model.housing is None:
        raise InputError(f"n_water: the camera ({model.name}) has no port model; calibrate with --housing",
                         param="n_water")
    from ..models.housing import MAX_REFRACTIVE_INDEX

    if not (np.isfinite(n_water) and 1.0 <= n_water <= MAX_REFRACTIVE_INDEX):
        raise InputError(f"n_water {n_water!r}: a refractive index is between 1 and {MAX_REFRACTIVE_INDEX:g}",
                         param="n_water")
    params = camera.params.copy()
    params[model.param_names.index("n_water")] = n_water
    return Camera(model, params, camera.image_size, camera.free)


def working_distance(result) -> float:
    """The median depth of the board centres of a calibration (the unit of its square size)."""
    from ..core.geometry import rotations

    R = rotations(np.asarray(result.rvecs, float))
    centres = [R[i] @ np.mean(result.object_points[i], axis=0) + result.tvecs[i] for i in range(len(R))]
    return float(np.median([c[2] for c in centres]))


def pinhole_approximation(camera: Camera, distance: float, model="opencv5", step_px: int = 16):
    """(a ``model`` :class:`Camera`, its rms px): the central camera OpenCV can read that best
    reproduces ``camera``'s image of points at depth ``distance`` (along every pixel's ray, on a
    grid every ``step_px``) — exact there, approximate nearer and farther (``uwcalib compare``)."""
    from scipy.optimize import least_squares

    from ..models import get_model

    target = get_model(model)
    width, height = camera.image_size
    u, v = np.meshgrid(np.arange(0, width, step_px, dtype=float), np.arange(0, height, step_px, dtype=float))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    origins, directions = camera.unproject(pixels)
    scale = (distance - origins[:, 2]) / directions[:, 2]
    ok = np.isfinite(scale) & (scale > 0)
    points = origins[ok] + scale[ok, None] * directions[ok]
    pixels = pixels[ok]
    if len(points) < 20:
        raise InputError(f"pinhole approximation at {distance:g}: too few pixels see that distance")
    start = np.zeros(target.n_params)
    lens = camera.model.lens
    start[:4] = camera.params[:4]
    if camera.model.housing == "flat":
        start[:2] *= camera.params[camera.model.param_names.index("n_water")]
    if lens.name == target.name:
        start[4:] = camera.params[4:lens.n_params] if camera.model.housing != "flat" else 0.0

    def residuals(p):
        r = target.project(p, points) - pixels
        r[~np.isfinite(r)] = 1e4
        return r.ravel()

    def jacobian(p):
        return target.jacobians(p, points)[2].reshape(-1, target.n_params)

    fit = least_squares(residuals, start, jac=jacobian, method="lm", x_scale="jac")
    rms = float(np.sqrt(np.mean(fit.fun.reshape(-1, 2) ** 2) * 2))
    return Camera(target, fit.x, camera.image_size), rms

