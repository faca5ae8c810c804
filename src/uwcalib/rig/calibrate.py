"""``calibrate_rig``: board captures seen by any subset of several cameras → a calibrated :class:`Rig`.

1. **start** — each camera calibrated alone (:func:`uwcalib.calibrate`, its own views: OpenCV's
   calibration where OpenCV has the model, then uwcalib's refinement), the rig transforms from the
   captures two cameras both saw (a robust average of the per-capture relative poses, chained
   through the cameras when one shares no capture with the first), every capture's board pose from
   a camera that saw it;
2. **joint adjustment** — one Levenberg–Marquardt over every camera's lens parameters, every
   non-reference camera's (R, t) relative to the first and every capture's board pose in the first
   camera's frame (:class:`.problem.RigProblem`), over *all* captures, those seen by one camera
   included (mrcal's multi-camera solve; OpenCV's ``stereoCalibrate`` uses the joint captures
   only); a view that does not fit its capture's shared pose (a wrong pairing, a board numbered
   from the other end) is given a pose of its own and the adjustment repeated; then, on request,
   a robust loss, and outlier flags as for one camera;
3. **describe** — rms (OpenCV's definition, over every corner of every camera) and per camera,
   the covariance σ² (JᵀJ)⁻¹ with σ² the residual variance (OpenCV's and mrcal's formula), the
   baseline's and the relative rotation's σ, the verdict.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import rotation_angle_deg
from ..core.errors import InputError

from .inputs import CameraInput, parse_captures
from .inputs import MIN_VIEWS, PORT_LENGTHS, _per_camera, housings_and_ports  # noqa: F401  (moved; still importable from here)


def _connect(cameras) -> list[tuple[int, int, list[int]]]:
    """The order in which rig transforms are started: (camera, from camera, shared captures), a
    spanning tree from the first camera over the captures two cameras share (most shared first)."""
    seen = [set(c.seen) for c in cameras]
    known, order = {0}, []
    while len(known) < len(cameras):
        best = None
        for c in range(len(cameras)):
            if c in known:
                continue
            for k in known:
                shared = sorted(seen[c] & seen[k])
                if shared and (best is None or len(shared) > len(best[2])):
                    best = (c, k, shared)
        if best is None:
            lonely = [cameras[c].name for c in range(len(cameras)) if c not in known]
            linked = ", ".join(cameras[k].name for k in sorted(known))
            raise InputError(f"camera {lonely[0]} shares no capture with {linked}: its place in the rig is "
                             "undetermined (it needs captures where another camera saw the board too)")
        known.add(best[0])
        order.append(best)
    return order


def _invert(R, t):
    return R.T, -R.T @ t


def average_pose(Rs: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robust average of relative poses (R (K, 3, 3), t (K, 3)): the medoid (the pose with the
    least summed distance to the others, rotation angle and translation each scaled by their
    median spread), then the mean of the poses within 3 median spreads of it (the rotation's
    chordal L2 mean, projected back onto SO(3) by SVD; Hartley et al. 2013, "Rotation averaging",
    §5.1). → (R (3, 3), t (3,), inlier mask (K,))."""
    K = len(Rs)
    if K == 1:
        return Rs[0], ts[0], np.ones(1, bool)
    cos = (np.einsum("aij,bij->ab", Rs, Rs) - 1.0) / 2.0
    angle = np.arccos(np.clip(cos, -1.0, 1.0))  # (K, K)
    dist = np.linalg.norm(ts[:, None, :] - ts[None, :, :], axis=2)
    scale_a = max(float(np.median(angle[np.triu_indices(K, 1)])), 1e-9)
    scale_t = max(float(np.median(dist[np.triu_indices(K, 1)])), 1e-12)
    medoid = int(np.argmin((angle / scale_a + dist / scale_t).sum(axis=1)))
    inliers = (angle[medoid] <= 3 * scale_a) & (dist[medoid] <= 3 * scale_t)
    U, _, Vt = np.linalg.svd(Rs[inliers].mean(axis=0))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return R, ts[inliers].mean(axis=0), inliers


def calibrate_rig(captures, image_size, model="opencv5", housing=None, port=None, *, loss: str = "linear",
                  loss_scale: float = 1.0, outlier_threshold: float = 3.0, reject_outliers: bool = False,
                  optimizer=None, seed: int = 0, capture_names=None):
    """Calibrate a rig of cameras from board captures (see the module docstring for the stages).

    captures: ``{name: (object_points, image_points)}``, the first camera the reference; each list
    has one entry per capture: (N_i, 3) board points and (N_i, 2) pixels as that camera saw them,
    or None where it missed the board (partial views of the board are fine); optionally a third
    list, the detector's 1-σ (N_i,) of each corner (:attr:`Observations.corner_sigma`), for the
    verdict's check of the residuals against it.
    image_size: (w, h), or per camera ``{name: (w, h)}``. model, housing, port: one for every
    camera, or per camera ``{name: ...}`` (model: ``opencv5``, ``opencv8``, ``kb4``, ``ds``,
    ``auto``; housing ``flat``/``dome`` with ``port`` its known geometry, as :func:`uwcalib.calibrate`).
    loss, loss_scale: after the least-squares fit, a robust loss (``soft_l1``, ``huber``,
    ``cauchy``) turning at ``loss_scale`` px. reject_outliers: drop the corners beyond
    ``outlier_threshold`` robust σ (:func:`uwcalib.refine.flag_outliers`, per camera) and adjust
    once more. optimizer: of the per-camera starts (default: ``"zhang"``, OpenCV's calibration,
    where OpenCV has the model; else :func:`uwcalib.calibrate`'s default). seed: theirs.
    capture_names: one label per capture (the image names), for the outliers and the summary.
    → :class:`uwcalib.rig.Rig`.
    """
    from ..core.threads import single_threaded_blas
    from ..calib.refine import LOSSES

    if loss not in LOSSES:
        raise InputError(f"loss {loss!r}: choose one of {', '.join(LOSSES)}")
    cameras = parse_captures(captures, image_size, model, housing, port)
    n_captures = len(cameras[0].image_points)
    if capture_names is None:
        capture_names = [f"capture{i:03d}" for i in range(n_captures)]
    elif len(capture_names) != n_captures:
        raise InputError(f"capture_names: {len(capture_names)} names for {n_captures} captures")
    order = _connect(cameras)  # before any work: a camera placed by nothing is bad input
    with single_threaded_blas():
        starts = [_calibrate_alone(cam, optimizer, seed) for cam in cameras]
        rig_R, rig_t = _start_rig(cameras, starts, order)
        fit = _adjust(cameras, starts, rig_R, rig_t, loss, loss_scale, outlier_threshold, reject_outliers)
        from .result import describe

        return describe(cameras, starts, fit, list(capture_names), loss, loss_scale, outlier_threshold)


def _calibrate_alone(cam: CameraInput, optimizer, seed):
    """The camera's own calibration over the captures it saw (:func:`uwcalib.calibrate`). Its
    verdict and uncertainty figures go unused (the rig keeps the lens, the poses and the rms):
    :func:`uwcalib.calibrate` has no option to skip them (measured on the test rig: verdict 5 ms,
    the covariances ~35 % of a camera's ~110 ms start)."""
    from ..models import get_model
    from ..core.observations import Observations
    from ..calib.pipeline import calibrate

    seen = cam.seen
    obs = Observations([cam.object_points[i] for i in seen], [cam.image_points[i] for i in seen], cam.image_size,
                       [f"capture{i:03d}" for i in seen])
    if optimizer is None and cam.housing is None and (cam.model == "auto" or get_model(cam.model).opencv):
        optimizer = "zhang"
    options = {"model": cam.model, "seed": seed}
    if optimizer is not None:
        options["optimizer"] = optimizer
    if cam.housing is not None:
        options.update(housing=cam.housing, port=dict(cam.port or {}))
    elif cam.port:
        raise InputError(f"camera {cam.name}: port without a housing")
    try:
        return calibrate(obs, **options)
    except InputError as exc:
        raise InputError.within(f"camera {cam.name}: ", exc) from None


def _view_pose(start, cam, capture):
    """(R (3, 3), t (3,)): board → camera, of ``capture`` in ``cam``'s own calibration."""
    import cv2

    k = cam.seen.index(capture)
    return cv2.Rodrigues(np.asarray(start.rvecs[k], float).reshape(3, 1))[0], np.asarray(start.tvecs[k], float)


def _start_rig(cameras, starts, order):
    """Every camera's (R, t) relative to the first (x_c = R x_0 + t): per shared capture
    R_c R_k⁻¹ composed along the spanning tree, robustly averaged (:func:`average_pose`)."""
    n = len(cameras)
    rig_R, rig_t = [np.eye(3)] + [None] * (n - 1), [np.zeros(3)] + [None] * (n - 1)
    for c, k, shared in order:
        Rs, ts = [], []
        for i in shared:
            Rc, tc = _view_pose(starts[c], cameras[c], i)
            Rk, tk = _view_pose(starts[k], cameras[k], i)
            R = Rc @ Rk.T  # camera k → camera c
            Rs.append(R)
            ts.append(tc - R @ tk)
        R_ck, t_ck, _ = average_pose(np.array(Rs), np.array(ts))
        rig_R[c] = R_ck @ rig_R[k]
        rig_t[c] = R_ck @ rig_t[k] + t_ck
    return rig_R, rig_t


def _start_poses(cameras, starts, rig_R, rig_t, separated=()):
    """(pose_of: {(camera, capture): board pose index}, the poses in the first camera's frame
    (R (V, 3, 3), t (V, 3))): one pose per capture, from the first camera (by index) that saw it,
    and one of its own for each ``separated`` (camera, capture) view."""
    alone = set(separated)
    n = len(cameras[0].image_points)
    pose_of, Rs, ts = {}, [], []

    def add(c, i):
        Rc, tc = _view_pose(starts[c], cameras[c], i)
        Ri, ti = _invert(rig_R[c], rig_t[c])  # camera c → camera 0
        Rs.append(Ri @ Rc)
        ts.append(Ri @ tc + ti)
        return len(Rs) - 1

    for i in range(n):
        group = [c for c, cam in enumerate(cameras) if cam.image_points[i] is not None and (c, i) not in alone]
        if group:
            v = add(group[0], i)
            pose_of.update({(c, i): v for c in group})
        for c in range(len(cameras)):
            if (c, i) in alone:
                pose_of[(c, i)] = add(c, i)
    return pose_of, (np.array(Rs), np.array(ts))


@dataclass
class Fit:
    """The joint adjustment's solution: the problem, x, and the corners kept (per camera, per
    capture, a bool mask over that view's points; None: all)."""

    problem: object
    x: np.ndarray
    corner_index: list  # per camera: (M_c, 2) int (capture, index of the corner in its view)
    rejected: list  # (camera name, capture, corner index, |e| px) removed before the final fit
    pose_of: dict  # (camera, capture) → board pose index
    separated: list  # (camera, capture, its view's rms px when it shared the pose) adjusted on a pose of its own


def build_problem(cameras, models, params, free, pose_of, keep=None):
    """The :class:`RigProblem` of every camera's corners (those in ``keep[c][capture]`` masks where
    given), each view's on its board pose ``pose_of[(camera, capture)]`` → (problem, corner_index
    per camera: (M_c, 2) capture and corner index in its view)."""
    from .problem import RigProblem

    board, observed, pose_index, index = [], [], [], []
    for c, cam in enumerate(cameras):
        b, o, p, ix = [], [], [], []
        for i in cam.seen:
            mask = np.ones(len(cam.image_points[i]), bool) if keep is None else keep[c][i]
            b.append(cam.object_points[i][mask])
            o.append(cam.image_points[i][mask])
            p.append(np.full(int(mask.sum()), pose_of[(c, i)]))
            ix.append(np.column_stack([np.full(int(mask.sum()), i), np.flatnonzero(mask)]))
        board.append(np.concatenate(b))
        observed.append(np.concatenate(o))
        pose_index.append(np.concatenate(p))
        index.append(np.concatenate(ix).astype(int))
    return RigProblem(models, params, free, board, observed, pose_index, len(set(pose_of.values()))), index


def _solve(problem, x0, loss, loss_scale):
    """Least squares by LM on the normal equations (:func:`uwcalib.refine.normal_equations_lm`),
    then the robust ``loss`` by scipy's trust region from there — with the exact (dense) subproblem
    solver up to :data:`uwcalib.refine.DENSE_BELOW` unknowns: the iterative one (lsmr) stops short
    of the robust optimum (measured on a rig with 5 corners moved by 8 px: 200 evaluations without
    converging, the principal point left 15 px off, against 15 evaluations to the optimum)."""
    from scipy.optimize import least_squares

    from ..calib.refine import DENSE_BELOW, normal_equations_lm

    if problem.n_rows < problem.n_unknowns:
        raise InputError(f"{problem.n_rows} residuals for {problem.n_unknowns} unknowns: too few corners")
    x = normal_equations_lm(problem, x0, max_iterations=200)
    if loss != "linear":
        dense = problem.n_unknowns <= DENSE_BELOW
        x = least_squares(problem.residuals, x, jac=(lambda x: problem.jacobian(x).toarray()) if dense else problem.jacobian,
                          loss=loss, f_scale=float(loss_scale), method="trf", tr_solver="exact" if dense else "lsmr",
                          x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200).x
    return x


#: a view sharing its capture's board pose with rms above both of these is not the same board
#: pose in every camera (:func:`_separate`)
SEPARATE_MIN_PX = 5.0
SEPARATE_MEDIANS = 10.0
#: at most this many adjustments looking for such views
SEPARATE_ROUNDS = 4


def _view_rms(problem, index, x) -> dict:
    """{(camera, capture): rms px of that view} of a solution."""
    out = {}
    for c, r in enumerate(problem.camera_residuals(x)):
        capture = index[c][:, 0]
        sq = np.bincount(capture, (r ** 2).sum(axis=1))
        count = np.bincount(capture)
        out.update({(c, int(i)): float(np.sqrt(sq[i] / count[i])) for i in np.flatnonzero(count)})
    return out


def _separate(cameras, problem, index, x, pose_of, separated, turned=frozenset()):
    """The views to give a board pose of their own: in each capture seen by several cameras whose
    worst view's rms exceeds :data:`SEPARATE_MIN_PX` and :data:`SEPARATE_MEDIANS` × the median
    view's, that worst view (a wrong pairing, or a chessboard's corners numbered from the other end
    in one camera: the shared pose cannot fit both). A far board's noisy single-camera pose does not
    trip it, unlike a test on the starts' relative poses (measured: 2.3° / 107 mm off at 3 m).
    Also the ``turned`` views (:func:`_turned_views`) still sharing a pose: with few views the
    shared pose drags every view, the median with them, and the rms test alone missed a
    renumbered view (3 captures shared, every view's rms ~5 px)."""
    rms = _view_rms(problem, index, x)
    median = float(np.median(list(rms.values())))
    found = []
    for i in range(len(cameras[0].image_points)):
        sharing = [c for c in range(len(cameras)) if (c, i) in rms and (c, i) not in separated
                   and sum(pose_of.get((k, i)) == pose_of[(c, i)] for k in range(len(cameras))) > 1]
        if len(sharing) < 2:
            continue
        worst = max(sharing, key=lambda c: rms[(c, i)])
        flagged = {c for c in sharing if (c, i) in turned}
        if rms[(worst, i)] > max(SEPARATE_MIN_PX, SEPARATE_MEDIANS * median):
            flagged.add(worst)
        found += [(c, i, rms[(c, i)]) for c in sorted(flagged)]
    return found


#: a view whose own board pose (its camera's calibration, through the rig's start) is turned by
#: more than this from its capture's pose in the other cameras is not the same board pose (a
#: chessboard's corners numbered from the other end: 180°); a far board's noise is a few degrees
TURNED_DEG = 30.0


def _turned_views(cameras, starts, rig_R) -> set:
    """{(camera, capture)}: in each capture seen by several cameras, the views whose board
    rotation in the first camera's frame is more than :data:`TURNED_DEG` from the medoid view's
    (two views: the second)."""
    turned = set()
    for i in range(len(cameras[0].image_points)):
        group = [c for c, cam in enumerate(cameras) if cam.image_points[i] is not None]
        if len(group) < 2:
            continue
        Rs = [rig_R[c].T @ _view_pose(starts[c], cameras[c], i)[0] for c in group]  # board → first camera
        angle = np.array([[rotation_angle_deg(a @ b.T) for b in Rs]
                          for a in Rs])
        medoid = int(np.argmin(angle.sum(axis=1)))
        turned |= {(c, i) for c, a in zip(group, angle[medoid]) if a > TURNED_DEG}
    return turned


def _adjust(cameras, starts, rig_R, rig_t, loss, loss_scale, outlier_threshold, reject_outliers) -> Fit:
    from ..core.geometry import rvecs_from_rotations
    from ..calib.refine import flag_outliers

    models = [s.camera.model for s in starts]
    params = [s.camera.params for s in starts]
    free = [s.camera.free for s in starts]
    separated = []  # (camera, capture, rms)
    turned = _turned_views(cameras, starts, rig_R)
    for round_ in range(SEPARATE_ROUNDS):  # separating a view changes the others' fit a little: look again
        pose_of, poses = _start_poses(cameras, starts, rig_R, rig_t, [(c, i) for c, i, _ in separated])
        problem, index = build_problem(cameras, models, params, free, pose_of)
        x0 = problem.pack(params, rvecs_from_rotations(np.array(rig_R[1:])), np.array(rig_t[1:]),
                          rvecs_from_rotations(poses[0]), poses[1])
        x = _solve(problem, x0, "linear", loss_scale)
        more = _separate(cameras, problem, index, x, pose_of, {(c, i) for c, i, _ in separated}, turned)
        if not more or round_ == SEPARATE_ROUNDS - 1:  # the last round's finds would need one more fit
            break
        separated += more
    if loss != "linear":
        x = _solve(problem, x, loss, loss_scale)
    rejected = []
    if reject_outliers:
        keep = [{i: np.ones(len(cam.image_points[i]), bool) for i in cam.seen} for cam in cameras]
        for c, r in enumerate(problem.camera_residuals(x)):
            flagged, _ = flag_outliers(r, outlier_threshold)
            for m in np.flatnonzero(flagged):
                capture, corner = index[c][m]
                keep[c][capture][corner] = False
                rejected.append((cameras[c].name, int(capture), int(corner), float(np.linalg.norm(r[m]))))
        if rejected:
            p_fit, rig, pose = problem.unpack(x)
            problem, index = build_problem(cameras, models, p_fit, free, pose_of, keep)
            x = _solve(problem, problem.pack(p_fit, rig[:, :3], rig[:, 3:], pose[:, :3], pose[:, 3:]), loss, loss_scale)
    return Fit(problem, x, index, rejected, pose_of, separated)
