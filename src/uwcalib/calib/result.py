"""The result of a calibration (:class:`CalibrationResult`) and stage 4 of :func:`uwcalib.calibrate`,
every figure of the final fit (:func:`_describe`), shared by the lens path (:mod:`.pipeline`) and
the housings' (:mod:`.housings`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import optim
from ..core.errors import InputError
from ..models import Camera, CameraModel
from .config import CalibrationConfig
from .diagnostics import coverage, intrinsic_uncertainty, view_diagnostics
from .objective import METRICS, ReprojectionObjective, report_metrics
from .refine import flag_outliers, outlier_floor
from .uncertainty import calibration_covariance
from .zhang import ZhangSolution

#: the calibration-file writer ``save(result, path)``, installed by :mod:`uwcalib.outputs.calibfile`
#: when it is imported (on first use of save()): the files are a layer above, so
#: :meth:`CalibrationResult.save` calls it through this slot instead of importing it
_FILE_WRITER: dict = {}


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
    #: the σ the outlier threshold never goes below (the detector's median corner σ, px)
    outlier_floor: float = 0.0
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

    def __repr__(self) -> str:  # the default would print every field, corners and history included
        return (f"CalibrationResult(model {self.model}, optimizer {self.optimizer}, rms {self.rms:.6g} px, "
                f"{len(self.per_view_rms)} views, verdict {'-' if self.verdict is None else str(self.verdict)[:60]})")

    def save(self, path) -> None:
        """Write the calibration: OpenCV FileStorage YAML, or JSON for a ``.json`` path."""
        if "save" not in _FILE_WRITER:  # the files' layer not imported yet (``import uwcalib`` is lazy)
            import importlib

            importlib.import_module("uwcalib.outputs.calibfile")
        _FILE_WRITER["save"](self, path)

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
        floored = f", floored at {self.outlier_floor:.3g} px" if self.outlier_floor > self.robust_sigma else ""
        lines.append(f"  outlier corners: {len(self.outliers)} beyond {self.config.outlier_threshold:g} sigma (robust sigma "
                     f"{self.robust_sigma:.3g} px{floored})"
                     + (f"; {len(self.rejected)} rejected before this fit" if self.rejected else ""))
        if self.ground_truth is not None:
            from .scoring import GROUND_TRUTH_LABELS

            lines.append("  ground truth: " + "  ".join(
                f"{GROUND_TRUTH_LABELS[k]}={'n/a' if v is None else f'{v:.4g}'}" for k, v in self.ground_truth.items()))
        return "\n".join(lines)


def calibration_summary(result: CalibrationResult, obs) -> str:
    """What ``uwcalib calibrate`` prints of a calibration, trusted or refused: the images and
    corners of ``obs`` (the detection's :class:`~uwcalib.core.observations.Observations`) used,
    then :meth:`CalibrationResult.summary`."""
    found = sum(record.status == "found" for record in obs.report)
    from ..detection.frames import frame_counts, is_video_report

    if is_video_report(obs.report):  # frames chosen by the selection: say what became of the others
        others = ", ".join(f"{n} {why}" for why, n in frame_counts(obs.report).items() if why != "found")
        head = (f"{found} of {len(obs.report)} video frames used" + (f" (the others: {others})" if others else "")
                + f", {obs.n_points} corners")
    else:
        head = f"{found}/{len(obs.report)} images used, {obs.n_points} corners"
    return f"{head}\n{result.summary()}"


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


@dataclass
class FinalFit:
    """What stages 1–3 hand to stage 4 (:func:`_describe`): the final lens parameters ``params``
    (D,) of ``model`` with its ``free`` mask (D,), the views' poses ``rvecs``, ``tvecs`` (V, 3)
    (board → camera), and how they were reached."""

    model: CameraModel
    params: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    free: np.ndarray
    start: np.ndarray
    search: Search
    objective: str
    init: str
    refined: bool
    note: str = ""
    #: OpenCV's (rms, per-view rms) where OpenCV's LM made the result (figures equal to ours to ~1e-15)
    opencv_figures: tuple | None = None
    #: a weighted fit's record (:func:`uwcalib.calib.pipeline._weighted`), else None
    weighting: dict | None = None


def _describe(obs, config, fit: FinalFit, reference: ZhangSolution | None = None, reference_note: str = "",
              uncertainty=None) -> CalibrationResult:
    """Stage 4: every figure of the final fit. reference: OpenCV's calibration of the same corners
    (None where it has none: ``reference_note`` says why). uncertainty: ``(intrinsic_uncertainty
    record, calibration_covariance record or None)`` computed by the caller over more views than
    ``obs`` (a housing's views in air), instead of over ``obs``."""
    model, params, rvecs, tvecs, free = fit.model, fit.params, fit.rvecs, fit.tvecs, fit.free
    opencv_figures, weighting = fit.opencv_figures, fit.weighting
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
    floor = outlier_floor(obs)
    flagged, sigma = flag_outliers(residuals, config.outlier_threshold, floor)
    view_of = errors.view_of_point
    local = np.arange(errors.n_points) - errors.view_start[view_of]
    norms = np.linalg.norm(residuals, axis=1)
    outliers = [(obs.names[view_of[i]], int(local[i]), float(norms[i])) for i in np.flatnonzero(flagged)]
    zhang_metrics = None
    if reference is not None:
        zhang_metrics = ReprojectionObjective(obs, reference.rvecs, reference.tvecs, config.metric, model).metrics(reference.theta)
    result = CalibrationResult(
        camera=camera, config=config, reference=reference, reference_note=reference_note, start=np.asarray(fit.start),
        search=fit.search, rvecs=np.asarray(rvecs, float), tvecs=np.asarray(tvecs, float),
        # rms: OpenCV's own figure where OpenCV's LM made the result (equal to ours to ~1e-15)
        rms=float(metrics["rms"] if opencv_figures is None else opencv_figures[0]),
        per_view_rms=(np.array([v["error_rms"] for v in views]) if opencv_figures is None
                      else np.asarray(opencv_figures[1], float)),
        metrics=metrics, zhang_metrics=zhang_metrics,
        objective=fit.objective, init=fit.init, refined=fit.refined, refine_note=fit.note,
        view_names=list(obs.names), detection=list(obs.report), outliers=outliers, robust_sigma=sigma,
        outlier_floor=floor,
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
    from .verdict import model_fix

    return [f"rms {result.rms:.3g} px with radially structured residuals ({100 * share:.0f} % of the residual "
            f"power along the radius): the {result.model} model does not fit this lens; {model_fix(result)}"]
