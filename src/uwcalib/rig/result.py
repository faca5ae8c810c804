"""The calibrated rig (:class:`Rig`) and what the joint adjustment says about itself: the rms
(OpenCV's definition over every corner of every camera), per camera and per capture, the
covariance of the lens parameters and rig transforms (board poses marginalised), the baseline's
and the relative rotation's σ, outliers, and the verdict."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ..core.geometry import rotation_angle_deg
from ..core.errors import InputError
from ..models import Camera
from ..calib.verdict import Verdict

#: the rig checks of the verdict: fewer captures than this shared with another camera, the rig
#: transform rests on too little
MIN_SHARED_CAPTURES = 5
#: σ(baseline) / baseline above this: the baseline is not determined
MAX_REL_STD_BASELINE = 0.02
#: σ of the relative rotation above this (degrees): not determined
MAX_STD_ROTATION_DEG = 0.5


@dataclass
class Rig:
    """Cameras with their poses relative to the first.

    names: the cameras, the first the reference. cameras[name]: a :class:`~uwcalib.models.Camera`
    (project / unproject in its own frame). extrinsics[name]: (R (3, 3), t (3,)) with
    ``x_name = R @ x_first + t`` (the first camera: (I, 0)); lengths in the board's unit.
    rms: OpenCV's figure, sqrt(Σ‖e‖² / corners) over every corner of every camera (px);
    per_camera_rms[name]; per_capture_rms[name]: (n_captures,), NaN where it missed the board.
    covariance: ``{"matrix" (P, P), "names" (P,), "sigma_px"}`` over every camera's free lens
    parameters then each non-reference camera's (rvec, t) (the order of :class:`.problem.RigProblem`),
    board poses marginalised: σ² (JᵀJ)⁻¹ with σ² the residual variance per pixel coordinate; None
    when not estimable. sigma_baseline[name] (board unit), sigma_rotation_deg[name]: sqrt(trace of
    the rotation vector's covariance), the rms angle of the relative rotation's error.
    """

    names: list[str]
    cameras: dict[str, Camera]
    extrinsics: dict[str, tuple[np.ndarray, np.ndarray]]
    rms: float
    per_camera_rms: dict[str, float] = field(default_factory=dict)
    per_capture_rms: dict[str, np.ndarray] = field(default_factory=dict)
    covariance: dict | None = None
    sigma_baseline: dict[str, float] = field(default_factory=dict)
    sigma_rotation_deg: dict[str, float] = field(default_factory=dict)
    std_params: dict[str, np.ndarray] = field(default_factory=dict)
    verdict: Verdict | None = None
    #: captures seen by the camera and at least one other
    shared_captures: dict[str, int] = field(default_factory=dict)
    views: dict[str, int] = field(default_factory=dict)
    capture_names: list[str] = field(default_factory=list)
    #: board poses in the first camera's frame, (n_captures, 3) each; NaN where no camera saw it
    board_rvecs: np.ndarray | None = None
    board_tvecs: np.ndarray | None = None
    #: corners flagged as outliers: (camera, capture name, corner index in its view, |e| px); robust σ per camera
    outliers: list = field(default_factory=list)
    robust_sigma: dict[str, float] = field(default_factory=dict)
    rejected: list = field(default_factory=list)
    loss: str = "linear"
    loss_scale: float = 1.0
    #: each camera's own calibration (the start), rms over its own views
    start_rms: dict[str, float] = field(default_factory=dict)
    undetermined: list = field(default_factory=list)
    #: views adjusted on board poses of their own (camera, capture, rms px when sharing the pose):
    #: they did not fit the pose the other cameras saw (:func:`uwcalib.rig.calibrate._separate`)
    separated: list = field(default_factory=list)

    def __repr__(self) -> str:  # the default would print the covariance and every capture's rms
        cameras = ", ".join(f"{n} {self.cameras[n].model.name}" for n in self.names)
        baselines = ", ".join(f"{n} {self.baseline(n):.6g}" for n in self.names[1:])
        return (f"Rig({cameras}; baseline {baselines or '-'}; rms {self.rms:.6g} px; "
                f"verdict {'-' if self.verdict is None else str(self.verdict)[:60]})")

    @property
    def reference(self) -> str:
        return self.names[0]

    def baseline(self, name: str) -> float:
        """The distance between the first camera's centre and ``name``'s (the board's unit)."""
        return float(np.linalg.norm(self.extrinsics[name][1]))

    def rotation_deg(self, name: str) -> float:
        """The angle of ``name``'s rotation relative to the first camera, degrees."""
        R = self.extrinsics[name][0]
        return rotation_angle_deg(R)

    def triangulate(self, pixels: dict, sigma_px: float | None = None, calibration: bool = True):
        """3-D points (N, 3) in the first camera's frame from their pixels in two or more cameras
        (:func:`uwcalib.rig.triangulate.triangulate`); ``.covariance`` (N, 3, 3)."""
        from .triangulate import triangulate

        return triangulate(self, pixels, sigma_px=sigma_px, calibration=calibration)

    def lengths(self, pixels_a: dict, pixels_b: dict, sigma_px: float | None = None):
        """Distances between point pairs with their 1-σ (:func:`uwcalib.rig.triangulate.lengths`)."""
        from .triangulate import lengths

        return lengths(self, pixels_a, pixels_b, sigma_px=sigma_px)

    def save(self, path) -> None:
        """OpenCV FileStorage YAML (or JSON for ``.json``): :mod:`uwcalib.rig.files`."""
        from .files import save_rig

        save_rig(self, path)

    def summary(self) -> str:
        lines = [f"rig of {len(self.names)} cameras ({', '.join(self.names)}; reference {self.reference}): "
                 f"rms {self.rms:.6g} px over every corner of every camera"
                 + ("" if self.loss == "linear" else f" (robust loss {self.loss}, scale {self.loss_scale:g} px)")]
        for name in self.names:
            cam = self.cameras[name]
            line = (f"  {name}: {cam.model.name}, {self.views.get(name, 0)} views ({self.shared_captures.get(name, 0)} "
                    f"shared with another camera), rms {self.per_camera_rms[name]:.6g} px")
            if name in self.start_rms:
                line += f" (alone: {self.start_rms[name]:.6g} px)"
            lines.append(line)
            lines.append("    " + "  ".join(f"{n}={v:.6g}" for n, v in zip(cam.param_names, cam.params)))
            if name != self.reference:
                R, t = self.extrinsics[name]
                sb, sr = self.sigma_baseline.get(name, np.nan), self.sigma_rotation_deg.get(name, np.nan)
                lines.append(f"    baseline {self.baseline(name):.6g} ± {sb:.3g} (1σ, board units), rotation "
                             f"{self.rotation_deg(name):.4g}° ± {sr:.3g}°; t = ({', '.join(f'{v:.6g}' for v in t)})")
        for name, capture, rms in self.separated:
            lines.append(f"  capture {capture}: {name}'s view does not fit the others' board pose (rms {rms:.3g} px): "
                         "adjusted as a separate view")
        lines.append(f"  outlier corners: {len(self.outliers)} beyond the threshold"
                     + (f"; {len(self.rejected)} rejected before this fit" if self.rejected else ""))
        lines.append(f"  verdict: {self.verdict}")
        return "\n".join(lines)


def _names_of(problem, names) -> list[str]:
    out = []
    for c, model in enumerate(problem.models):
        out += [f"{names[c]}.{n}" for n, f in zip(model.param_names, problem.free[c]) if f]
    for c in range(1, problem.n_cameras):
        out += [f"{names[c]}.{n}" for n in ("rig_rx", "rig_ry", "rig_rz", "rig_tx", "rig_ty", "rig_tz")]
    return out


#: relative eigenvalue of the scaled normal matrix below which a direction is undetermined
_RANK_TOL = 1e-12


def parameter_covariance(problem, x):
    """(the covariance of every unknown (n, n): s² (JᵀJ)⁻¹ with s² = Σr² / (rows − n), s, the
    undetermined directions' count); a pseudo-inverse over the determined directions."""
    r = problem.residuals(x)
    J = problem.jacobian(x)
    H = (J.T @ J).toarray()
    dof = problem.n_rows - problem.n_unknowns
    s2 = float(r @ r) / dof
    d = np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hn = H / np.outer(d, d)
    w, V = np.linalg.eigh(Hn)
    good = w > _RANK_TOL * w.max()
    inv = (V[:, good] / w[good]) @ V[:, good].T
    return s2 * inv / np.outer(d, d), float(np.sqrt(s2)), int((~good).sum())


def camera_summary(c, cam, camera, extrinsic, poses, pose_of, corner_index, rig_out, housing=None) -> SimpleNamespace:
    """What :func:`uwcalib.calib.verdict.assess` reads of camera ``c`` of the rig, from the joint
    solution (the rig's answer): its lens ``camera``, its views' board poses in its own frame
    (R_c R_pose, R_c t_pose + t_c), the corners the joint fit kept (``corner_index`` (M_c, 2):
    capture, corner), the detector's σ of those where given, their coverage of the image, and the
    projection covariance of :func:`uwcalib.calib.uncertainty.calibration_covariance` over these
    views at these poses (mrcal's method; the other cameras' views left out, so it errs on the
    large side)."""
    from ..calib.diagnostics import coverage
    from ..calib.uncertainty import calibration_covariance
    from ..core.geometry import rotations, rvecs_from_rotations
    from ..core.observations import Observations

    name = cam.name
    views = sorted(set(int(i) for i in corner_index[:, 0]))
    kept = [corner_index[corner_index[:, 0] == i, 1] for i in views]
    object_points = [cam.object_points[i][k] for i, k in zip(views, kept)]
    image_points = [cam.image_points[i][k] for i, k in zip(views, kept)]
    sigma = [cam.corner_sigma[i][k] for i, k in zip(views, kept)] if cam.corner_sigma is not None else []
    obs = Observations(object_points, image_points, camera.image_size, [f"capture{i:03d}" for i in views],
                       corner_sigma=sigma)
    Rc, tc = extrinsic
    pose = poses[[pose_of[(c, i)] for i in views]]  # (V, 6): board → first camera
    rvecs = rvecs_from_rotations(np.einsum("ij,vjk->vik", Rc, rotations(pose[:, :3])))
    tvecs = pose[:, 3:] @ Rc.T + tc
    try:
        covariance = calibration_covariance(obs, camera, rvecs, tvecs)
    except (InputError, np.linalg.LinAlgError):
        covariance = None
    return SimpleNamespace(
        theta=camera.params, param_names=camera.param_names, std_theta=rig_out.std_params.get(name),
        camera_matrix=camera.camera_matrix, rms=rig_out.per_camera_rms[name],
        per_view_rms=rig_out.per_capture_rms[name][views], rvecs=rvecs, tvecs=tvecs, image_size=camera.image_size,
        object_points=object_points, image_points=image_points, corner_sigma=sigma, coverage=coverage(obs),
        covariance=covariance, camera=camera, model=camera.model.name, bounds=None, detection=[], housing=housing)


def describe(cameras, starts, fit, capture_names, loss, loss_scale, outlier_threshold: float = 3.0) -> Rig:
    """The :class:`Rig` of a joint adjustment (:func:`uwcalib.rig.calibrate.calibrate_rig`)."""
    import cv2

    from ..calib.refine import flag_outliers
    from ..calib.verdict import assess

    problem, x, pose_of = fit.problem, fit.x, fit.pose_of
    names = [c.name for c in cameras]
    params, rig, poses = problem.unpack(x)
    residuals = problem.camera_residuals(x)
    if not all(np.all(np.abs(r) < 1e3) for r in residuals):
        bad = next(n for n, r in zip(names, residuals) if not np.all(np.abs(r) < 1e3))
        raise InputError(f"camera {bad}: some corners fall outside the calibrated model's domain after the joint "
                         "adjustment (a degenerate fit); check the captures' pairing and the pattern")
    cams = {n: Camera(problem.models[c], params[c], cameras[c].image_size, problem.free[c]) for c, n in enumerate(names)}
    extrinsics = {names[0]: (np.eye(3), np.zeros(3))}
    for c in range(1, len(names)):
        extrinsics[names[c]] = (cv2.Rodrigues(rig[c - 1, :3].reshape(3, 1))[0], rig[c - 1, 3:].copy())
    total = sum(float((r ** 2).sum()) for r in residuals)
    rms = float(np.sqrt(total / sum(len(r) for r in residuals)))
    n_captures = len(capture_names)
    rig_out = Rig(names=names, cameras=cams, extrinsics=extrinsics, rms=rms, capture_names=capture_names,
                  loss=loss, loss_scale=float(loss_scale), rejected=list(fit.rejected))
    board_rvecs, board_tvecs = np.full((n_captures, 3), np.nan), np.full((n_captures, 3), np.nan)
    for c in reversed(range(len(cameras))):  # each capture's pose as the first camera that saw it has it
        for i in cameras[c].seen:
            board_rvecs[i], board_tvecs[i] = poses[pose_of[(c, i)], :3], poses[pose_of[(c, i)], 3:]
    rig_out.board_rvecs, rig_out.board_tvecs = board_rvecs, board_tvecs
    seen = [set(c.seen) for c in cameras]
    for c, n in enumerate(names):
        r = residuals[c]
        rig_out.per_camera_rms[n] = float(np.sqrt((r ** 2).sum(axis=1).mean()))
        capture_of = fit.corner_index[c][:, 0]
        sq = np.bincount(capture_of, (r ** 2).sum(axis=1), n_captures)
        count = np.bincount(capture_of, minlength=n_captures)
        with np.errstate(invalid="ignore", divide="ignore"):
            rig_out.per_capture_rms[n] = np.where(count > 0, np.sqrt(sq / np.maximum(count, 1)), np.nan)
        others = set().union(*(seen[k] for k in range(len(names)) if k != c))
        rig_out.shared_captures[n] = len(seen[c] & others)
        rig_out.views[n] = len(seen[c])
        rig_out.start_rms[n] = float(starts[c].rms)
        flagged, sigma = flag_outliers(r, outlier_threshold)
        rig_out.robust_sigma[n] = sigma
        for m in np.flatnonzero(flagged):
            capture, corner = fit.corner_index[c][m]
            rig_out.outliers.append((n, capture_names[capture], int(corner), float(np.linalg.norm(r[m]))))
    # covariance (board poses marginalised: the calibration block of the full inverse)
    try:
        full, s, n_undetermined = parameter_covariance(problem, x)
    except (np.linalg.LinAlgError, ZeroDivisionError, ValueError):
        full, s, n_undetermined = None, float("nan"), 0
    if full is not None:
        P = problem.n_calibration
        rig_out.covariance = {"matrix": full[:P, :P], "names": _names_of(problem, names), "sigma_px": s}
        if n_undetermined:
            rig_out.undetermined.append(f"{n_undetermined} direction(s) of the parameters not determined by the "
                                        "captures (left out of the covariance)")
        for c, n in enumerate(names):
            std = np.zeros(problem.models[c].n_params)
            sl = slice(problem.intrinsic_start[c], problem.intrinsic_start[c + 1])
            std[problem.free[c]] = np.sqrt(np.maximum(np.diag(full)[sl], 0.0))
            rig_out.std_params[n] = std
            if c == 0:
                continue
            base = problem.rig_start + 6 * (c - 1)
            cov_r = full[base:base + 3, base:base + 3]
            cov_t = full[base + 3:base + 6, base + 3:base + 6]
            t = extrinsics[n][1]
            g = t / max(np.linalg.norm(t), 1e-300)
            rig_out.sigma_baseline[n] = float(np.sqrt(max(g @ cov_t @ g, 0.0)))
            rig_out.sigma_rotation_deg[n] = float(np.degrees(np.sqrt(max(np.trace(cov_r), 0.0))))
    # verdict: the single-camera checks per camera, then the rig's
    reasons = []
    for c, n in enumerate(names):
        reasons += [f"camera {n}: {reason}" for reason in
                    assess(camera_summary(c, cameras[c], cams[n], extrinsics[n], poses, pose_of, fit.corner_index[c],
                                          rig_out, getattr(starts[c], "housing", None))).reasons]
    for c, n in enumerate(names[1:], start=1):
        if rig_out.shared_captures[n] < MIN_SHARED_CAPTURES:
            reasons.append(f"camera {n}: only {rig_out.shared_captures[n]} capture(s) shared with another camera "
                           f"(at least {MIN_SHARED_CAPTURES} advised): its place in the rig rests on too little; take more "
                           "captures with the board in view of both")
        baseline = rig_out.baseline(n)
        sb = rig_out.sigma_baseline.get(n)
        if baseline <= 0 or sb is None or not np.isfinite(sb) or sb > MAX_REL_STD_BASELINE * baseline:
            figure = "unknown" if sb is None or not np.isfinite(sb) else f"{sb:.3g} ({sb / max(baseline, 1e-300):.1%})"
            reasons.append(f"camera {n}: the baseline {baseline:.4g} is undetermined (1σ {figure}, limit "
                           f"{MAX_REL_STD_BASELINE:.0%}): add shared captures nearer the cameras and across the overlap")
        sr = rig_out.sigma_rotation_deg.get(n)
        if sr is not None and np.isfinite(sr) and sr > MAX_STD_ROTATION_DEG:
            reasons.append(f"camera {n}: the relative rotation is undetermined (1σ {sr:.3g}°, limit {MAX_STD_ROTATION_DEG:g}°): "
                           "add shared captures across the overlap")
    rig_out.separated = [(names[c], capture_names[i], rms) for c, i, rms in fit.separated]
    reasons += [f"capture {capture_names[i]}: camera {names[c]}'s view does not fit the board pose the other camera(s) "
                f"saw (rms {rms:.3g} px in the joint fit; a wrong pairing, or the board's corners numbered from the "
                "other end): adjusted as a separate view" for c, i, rms in fit.separated]
    if rig_out.covariance is None:
        reasons.append("the rig's covariance could not be computed (no degrees of freedom)")
    rig_out.verdict = Verdict(not reasons, reasons)
    return rig_out
