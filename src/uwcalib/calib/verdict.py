"""Is a calibration trustworthy? :func:`assess` → :class:`Verdict` (``ok`` and the reasons).

Every check names the likely fix. They use only what any calibration result carries (``theta``,
``param_names``, ``std_theta``, ``bounds``, ``camera_matrix``, ``rms``, ``per_view_rms``,
``rvecs``, ``image_size``, ``image_points``, ``detection``); a missing or ``None`` attribute skips
the checks that need it.

=============================  ============================================================  ====================================
check                          fails when                                                    likely fix
=============================  ============================================================  ====================================
finite                         a parameter, the camera matrix or an error is NaN/inf         check --bounds / the input corners
board larger than --pattern    detection found a bigger grid of inner corners                ``--pattern 9x6?``
corners inside the image       > 1 % of the corners lie more than 2 px outside image_size    image_size wrong or (width, height) swapped
distinct views                 fewer than ``MIN_DISTINCT_VIEWS`` views differ by ≥ 1 px     take more, different pictures
tilt diversity                 all board normals within ``MIN_TILT_SPREAD_DEG`` of each other add views tilted 20–45° both ways
plausible camera               fx, fy ≤ 0; horizontal field of view outside                  check --pattern / --square; add tilted views
                               ``FOV_RANGE_DEG``; fx/fy outside ``ASPECT_RANGE``;
                               principal point outside the image
conditioning                   std(fx)/fx or std(fy)/fy above ``MAX_REL_STD_FOCAL``           add tilted views, closer views
box edge                       a parameter sits on its search-box bound                     widen --bounds
residuals                      rms above ``max(MAX_RMS_PX, MAX_RMS_DIAGONAL × diagonal)``,   check --pattern, --drop-flagged,
                               or ``MAX_RMS_PER_SIGMA`` × the detector's corner σ            ``--model`` wider or ``auto``
=============================  ============================================================  ====================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..core.observations import LARGER_BOARD_MARKER, ImageRecord  # the marker: moved; still importable from here
from ..models import get_model

#: at least this many views must differ (mean corner displacement ≥ DUPLICATE_PX)
MIN_DISTINCT_VIEWS = 3
DUPLICATE_PX = 1.0
#: the largest angle between two views' board normals must reach this (Zhang's method needs
#: non-parallel board planes: with parallel ones the focal length is unobservable)
MIN_TILT_SPREAD_DEG = 10.0
#: a pinhole camera's horizontal field of view, degrees
FOV_RANGE_DEG = (5.0, 170.0)
#: fx / fy (square-ish pixels)
ASPECT_RANGE = (0.5, 2.0)
#: relative standard deviation of fx or fy (from the Jacobian) above which the fit is ill-conditioned
MAX_REL_STD_FOCAL = 0.05
#: residuals: the detector's noise is ~0.1–0.5 px; a right model fits well below this
MAX_RMS_PX = 2.0
MAX_RMS_DIAGONAL = 1e-3
#: residuals against the detector's own noise: rms / (median per-corner σ of the detector) above
#: this fails — a second camera in the set, another board, a wrong model (measured on the real
#: sets: 5.5–14.1, two cameras mixed 53, left at --square 1e6 38; docs/trust.md); only where
#: the rms is also above MIN_RMS_FOR_SIGMA_CHECK_PX
MAX_RMS_PER_SIGMA = 20.0
MIN_RMS_FOR_SIGMA_CHECK_PX = 0.3
#: image coverage: fewer of the coverage grid's cells (diagnostics.coverage, 6x4) holding a corner
#: fails (the real sets: 17–23 of 24 cells)
MIN_COVERED_FRACTION = 0.5
#: projection uncertainty (mrcal's method, the boards' median distance): the median over the
#: image of the worst-direction 1σ above this fails (the lens is extrapolated where no board was;
#: the real sets: 0.05–0.34 px)
MAX_PROJECTION_MEDIAN_PX = 1.0
#: corners further outside the image than this (px) count as outside; more than this share fails
OUTSIDE_PX = 2.0
MAX_OUTSIDE_FRACTION = 0.01
#: a parameter within this fraction of its box width from a bound is on the edge
EDGE_FRACTION = 1e-6


@dataclass
class Verdict:
    """``ok``, and when not, one reason per failed check, each naming the likely fix."""

    ok: bool
    reasons: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        return "ok" if self.ok else "; ".join(self.reasons)

    def __bool__(self) -> bool:
        return self.ok

    def as_dict(self) -> dict:
        return {"ok": bool(self.ok), "reasons": list(self.reasons)}


def _get(result, name):
    value = getattr(result, name, None)
    return value


def _array(value):
    if value is None:
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _names(result, n: int) -> list[str]:
    names = _get(result, "param_names")
    if names is not None and len(names) == n:
        return [str(x) for x in names]
    from ..models.paper import PARAM_NAMES

    return list(PARAM_NAMES) if n == len(PARAM_NAMES) else [f"theta[{i}]" for i in range(n)]


def _check_finite(result, reasons):
    bad = []
    for name in ("theta", "camera_matrix", "rms", "per_view_rms", "std_theta"):
        value = _array(_get(result, name))
        if value is None:
            continue
        if name == "std_theta":
            continue  # a NaN std is a conditioning problem, judged below
        if value.size and not np.isfinite(value).all():
            bad.append(name)
    if bad:
        reasons.append(f"non-finite result ({', '.join(bad)} NaN or inf): the fit diverged; "
                       "check --bounds and the input corners")
    return not bad


def _check_board(result, reasons):
    for record in _get(result, "detection") or []:
        if not isinstance(record, ImageRecord):  # a calibration file's entry, or a record-like object
            record = ImageRecord.from_dict(record if isinstance(record, dict) else getattr(record, "__dict__", {}))
        if record.larger_board is not None:
            found = f"{record.larger_board[0]}x{record.larger_board[1]}"
            name = record.name
            reasons.append(f"the board has more inner corners than the pattern ({found} found in {name}): "
                           f"--pattern {found}?")
            return


def _image_size(result):
    size = _get(result, "image_size")
    try:
        width, height = (float(v) for v in size)
    except (TypeError, ValueError):
        return None
    return (width, height) if width > 0 and height > 0 else None


def _check_inside(result, size, reasons):
    points = _get(result, "image_points")
    if size is None or not points:
        return
    try:
        pts = np.concatenate([np.asarray(p, float).reshape(-1, 2) for p in points])
    except (TypeError, ValueError):
        return
    if not pts.size:
        return
    width, height = size
    outside = outside_image(pts, size)
    if outside.mean() > MAX_OUTSIDE_FRACTION:
        hint = ""
        if pts[:, 0].max() <= height and pts[:, 1].max() <= width:
            hint = " (swapped? image_size is (width, height))"
        reasons.append(f"{int(outside.sum())} of {len(pts)} corners lie outside the {width:.0f}x{height:.0f} image: "
                       f"the image_size is wrong{hint}")


def outside_image(points: np.ndarray, size) -> np.ndarray:
    """(M,) bool: the pixels (M, 2) further than ``OUTSIDE_PX`` outside an image of ``size`` (width, height)."""
    lo, (width, height) = -0.5 - OUTSIDE_PX, size
    return ((points[:, 0] < lo) | (points[:, 1] < lo) | (points[:, 0] > width - 0.5 + OUTSIDE_PX)
            | (points[:, 1] > height - 0.5 + OUTSIDE_PX))


def _distinct_views(points) -> int:
    """How many views differ from every earlier kept one by at least DUPLICATE_PX (mean corner move)."""
    kept: list[np.ndarray] = []
    for p in points:
        p = np.asarray(p, float).reshape(-1, 2)
        if not any(q.shape == p.shape and float(np.linalg.norm(q - p, axis=1).mean()) < DUPLICATE_PX for q in kept):
            kept.append(p)
    return len(kept)


def _check_views(result, reasons):
    points = _get(result, "image_points")
    if points:
        try:
            distinct = _distinct_views(points)
        except (TypeError, ValueError):
            distinct = len(points)
        if distinct < MIN_DISTINCT_VIEWS:
            reasons.append(f"only {distinct} distinct view(s) among {len(points)} (the same picture repeated?): "
                           f"take at least {MIN_DISTINCT_VIEWS} pictures of the board in different positions and tilts")
            return
    rvecs = _array(_get(result, "rvecs"))
    if rvecs is None or rvecs.ndim != 2 or rvecs.shape[1] != 3 or len(rvecs) < 2 or not np.isfinite(rvecs).all():
        return
    import cv2

    normals = np.array([cv2.Rodrigues(r)[0][:, 2] for r in rvecs])
    cosines = np.clip(np.abs(normals @ normals.T), -1.0, 1.0)
    spread = float(np.degrees(np.arccos(cosines.min())))
    if spread < MIN_TILT_SPREAD_DEG:
        tilt = float(np.degrees(np.arccos(np.clip(np.abs(normals[:, 2]), 0, 1))).max())
        reasons.append(f"insufficient tilt: the board planes differ by at most {spread:.1f} degrees "
                       f"(largest tilt from the optical axis {tilt:.1f}), so the focal length is unobservable: "
                       "add tilted views (20-45 degrees, about both axes)")


def _check_camera(result, size, reasons):
    K = _array(_get(result, "camera_matrix"))
    if K is None or K.shape != (3, 3) or not np.isfinite(K).all():
        return
    fx, fy, u0, v0 = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if fx <= 0 or fy <= 0:
        reasons.append(f"non-physical focal length (fx={fx:.4g}, fy={fy:.4g}): check --bounds (fx, fy > 0)")
        return
    if size is None:
        return
    width, height = size
    camera = _get(result, "camera")
    fov, fov_range = math.degrees(2.0 * math.atan(width / (2.0 * fx))), FOV_RANGE_DEG
    if camera is not None and getattr(camera.model, "opencv", "pinhole") != "pinhole":
        # a fisheye model: the angle of the rays through the left and right edges of the image
        _, rays = camera.unproject(np.array([[0.0, v0], [width - 1.0, v0]]))
        if np.isfinite(rays).all():
            fov = math.degrees(sum(math.acos(max(-1.0, min(1.0, z))) for z in rays[:, 2]))
        fov_range = (FOV_RANGE_DEG[0], camera.model.max_fov_deg)
    if not fov_range[0] <= fov <= fov_range[1]:
        reasons.append(f"implausible field of view {fov:.3g} degrees (fx={fx:.5g} px for a {width:.0f} px wide "
                       f"image; expected {fov_range[0]:g}-{fov_range[1]:g}): check --pattern and add tilted views")
    if not ASPECT_RANGE[0] <= fx / fy <= ASPECT_RANGE[1]:
        reasons.append(f"implausible aspect fx/fy={fx / fy:.3g}: add tilted views, check the image size")
    if not (0 <= u0 <= width and 0 <= v0 <= height):
        reasons.append(f"principal point ({u0:.4g}, {v0:.4g}) outside the {width:.0f}x{height:.0f} image: "
                       "add views covering the image, check --bounds")


def _focal_coupled(name) -> bool:
    """Whether the model called ``name`` has a focal length that trades off with another
    parameter (:attr:`CameraModel.focal_coupled`: the double sphere's)."""
    try:
        return get_model(name).lens.focal_coupled
    except InputError:
        return False


def _check_conditioning(result, reasons):
    theta = _array(_get(result, "theta"))
    std = _array(_get(result, "std_theta"))
    K = _array(_get(result, "camera_matrix"))
    if theta is None or std is None or std.shape != theta.shape:
        return
    names = _names(result, theta.size)
    if _focal_coupled(_get(result, "model")):
        # the double sphere's fx and ξ trade off (near the axis only fx / (1 + ξ) is seen): their
        # individual spreads say nothing about how well the camera is determined
        return
    worst = []
    for focal, k_index in (("fx", 0), ("fy", 1)):
        if focal in names:
            i = names.index(focal)
            value = theta[i]
        elif K is not None and K.shape == (3, 3) and theta.size >= 2:
            i, value = k_index, K[k_index, k_index]
        else:
            continue
        if not np.isfinite(std[i]):
            worst.append(f"std({focal}) undefined (rank-deficient Jacobian)")
        elif value != 0 and abs(std[i] / value) > MAX_REL_STD_FOCAL:
            worst.append(f"std({focal})/{focal} = {abs(std[i] / value):.1%}")
    if worst:
        reasons.append(f"ill-conditioned: {', '.join(worst)} (limit {MAX_REL_STD_FOCAL:.0%}): "
                       "add tilted views and views filling the image")


def _check_edges(result, reasons):
    theta = _array(_get(result, "theta"))
    bounds = _get(result, "bounds")
    if theta is None or bounds is None:
        return
    try:
        lb, ub = (np.asarray(b, float).ravel() for b in bounds)
    except (TypeError, ValueError):
        return
    if lb.shape != theta.shape or ub.shape != theta.shape:
        return
    width = ub - lb
    tol = EDGE_FRACTION * np.where(np.isfinite(width), np.abs(width), 0.0)
    # a refined result may leave the box entirely: only a parameter *on* a bound is held by it
    on_edge = ((np.abs(theta - lb) <= tol) | (np.abs(ub - theta) <= tol)) & (width > 0)
    if on_edge.any():
        names = _names(result, theta.size)
        held = ", ".join(f"{names[i]}={theta[i]:.5g}" for i in np.flatnonzero(on_edge))
        reasons.append(f"parameters on the search-box edge ({held}): widen --bounds")


def _check_residuals(result, size, reasons):
    rms = _get(result, "rms")
    try:
        rms = float(rms)
    except (TypeError, ValueError):
        return
    if not np.isfinite(rms):
        return
    limit = MAX_RMS_PX if size is None else max(MAX_RMS_PX, MAX_RMS_DIAGONAL * math.hypot(*size))
    if rms > limit:
        reasons.append(f"residuals far above the detector's noise (rms {rms:.3g} px > {limit:.3g}): "
                       "check --pattern and --square, drop bad views (--drop-flagged), or the lens does not fit the "
                       f"model: {model_fix(result)}")


def model_fix(result) -> str:
    """What to try when the result's model does not fit the lens: ``--model`` the model's wider
    one (:attr:`~uwcalib.models.CameraModel.wider`) or ``--model auto``; after ``auto``, the
    models it compared."""
    compared = [row["model"] for row in _get(result, "model_selection") or [] if isinstance(row, dict)]
    if compared:
        return f"--model auto compared {', '.join(compared)}"
    camera = _get(result, "camera")
    wider = getattr(getattr(getattr(camera, "model", None), "lens", None), "wider", None)
    return f"try --model {wider}, or --model auto" if wider else "try --model kb4 or --model ds, or --model auto"


def _detector_sigma(result) -> float:
    """The detector's median per-corner σ (px) of the corners used, NaN when not recorded."""
    sigma = _get(result, "corner_sigma")
    try:
        values = np.concatenate([np.asarray(v, float).ravel() for v in sigma]) if sigma else np.zeros(0)
    except (TypeError, ValueError):
        return float("nan")
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.median(values)) if values.size else float("nan")


def _projection_sigma(result) -> tuple[float, float]:
    """(median, max) over the image of the worst-direction 1σ projection uncertainty (px) at the
    boards' median distance; NaN when the result has no covariance."""
    covariance = _get(result, "covariance")
    camera = _get(result, "camera")
    if not isinstance(covariance, dict) or camera is None or _get(result, "object_points") is None:
        return float("nan"), float("nan")
    try:
        from .uncertainty import typical_distance, uncertainty_map

        distance = typical_distance(result, result.rvecs, result.tvecs)
        sigma = uncertainty_map(camera, covariance["covariance"], distance, cols=16)["sigma"]
    except (InputError, np.linalg.LinAlgError, ValueError, KeyError):  # a covariance that cannot be
        # evaluated: the conditioning check judges it (a bug in the map still raises, not a silent ok)
        return float("nan"), float("nan")
    sigma = np.asarray(sigma, float)
    if not np.isfinite(sigma).any():
        return float("inf"), float("inf")
    return float(np.nanmedian(sigma)), float(np.nanmax(sigma))


def evidence(result) -> dict:
    """The figures the unit-free checks read: ``sigma_px`` (detector), ``rms_per_sigma``,
    ``covered_cells`` of ``cells``, ``rel_std_fx``, ``projection_median_px`` / ``projection_max_px``."""
    sigma = _detector_sigma(result)
    try:
        rms = float(_get(result, "rms"))
    except (TypeError, ValueError):
        rms = float("nan")
    cover = _get(result, "coverage") or {}
    cells = cover.get("cells") or [0, 0]
    n_cells = int(cells[0]) * int(cells[1]) if len(cells) == 2 else 0
    covered = n_cells - len(cover.get("empty_cells", [])) if n_cells else 0
    theta, std = _array(_get(result, "theta")), _array(_get(result, "std_theta"))
    rel = float(abs(std[0] / theta[0])) if theta is not None and std is not None and std.shape == theta.shape \
        and theta.size and theta[0] else float("nan")
    median, worst = _projection_sigma(result)
    return {"sigma_px": sigma, "rms_per_sigma": rms / sigma if sigma > 0 else float("nan"), "cells": n_cells,
            "covered_cells": covered, "rel_std_fx": rel, "projection_median_px": median, "projection_max_px": worst}


def _check_evidence(result, reasons):
    """The unit-free checks: residuals against the detector's σ, coverage, projection uncertainty."""
    e = evidence(result)
    rms = e["rms_per_sigma"] * e["sigma_px"]  # NaN when either is missing
    if np.isfinite(e["rms_per_sigma"]) and e["rms_per_sigma"] > MAX_RMS_PER_SIGMA and rms > MIN_RMS_FOR_SIGMA_CHECK_PX:
        reasons.append(f"residuals {e['rms_per_sigma']:.3g}x the detector's own corner noise (rms {rms:.3g} px, "
                       f"detector sigma {e['sigma_px']:.3g} px; limit {MAX_RMS_PER_SIGMA:g}x): views of another camera "
                       f"or another board in the set, a wrong --pattern, or a model that does not fit: {model_fix(result)}; "
                       "check the per-view rms (the flagged views; --report)")
    if e["cells"] and e["covered_cells"] < MIN_COVERED_FRACTION * e["cells"]:
        reasons.append(f"the board covered only {e['covered_cells']} of {e['cells']} image cells: the lens is "
                       "extrapolated elsewhere; add views with the board near every edge and corner of the image")
    if np.isfinite(e["projection_median_px"]) or e["projection_median_px"] == float("inf"):
        if e["projection_median_px"] > MAX_PROJECTION_MEDIAN_PX:
            reasons.append(f"projection uncertainty {e['projection_median_px']:.3g} px (median over the image, 1-sigma; "
                           f"max {e['projection_max_px']:.3g} px; limit {MAX_PROJECTION_MEDIAN_PX:g} px): add views "
                           "covering the image, tilted and closer")


def _check_port(result, reasons):
    housing = _get(result, "housing")
    lines = housing.get("not_identifiable") if isinstance(housing, dict) else None
    if lines:
        names = ", ".join(line.split(" = ", 1)[0] for line in lines)
        more = "more views in air" if housing.get("air_views") else "views in air (--air)"
        reasons.append(f"the port's {names} not determined by these views (see the model check): hold "
                       f"{'it' if len(lines) == 1 else 'them'} at the known geometry (leave out of --free) or add "
                       f"{more}")


def assess(result) -> Verdict:
    """The :class:`Verdict` on a calibration result (see the module docstring for the checks)."""
    reasons: list[str] = []
    size = _image_size(result)
    finite = _check_finite(result, reasons)
    _check_board(result, reasons)
    _check_inside(result, size, reasons)
    _check_views(result, reasons)
    if finite:
        _check_camera(result, size, reasons)
        _check_conditioning(result, reasons)
        _check_edges(result, reasons)
        _check_residuals(result, size, reasons)
        _check_evidence(result, reasons)
        _check_port(result, reasons)
    return Verdict(not reasons, reasons)


def verdict_of(result) -> Verdict:
    """``result.verdict`` when the pipeline set one, else :func:`assess` of it."""
    existing = getattr(result, "verdict", None)
    return existing if existing is not None else assess(result)
