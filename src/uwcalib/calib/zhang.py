"""OpenCV's own calibration of a lens model: the closed-form start of the pinhole models (Zhang's
method), and the figure uwcalib's result is never worse than.

- ``opencv5`` — ``cv2.calibrateCameraExtended`` with default flags (closed-form homography start,
  then Levenberg–Marquardt over intrinsics, ``k1, k2, p1, p2, k3`` and every view's pose): the
  paper's Table 1 (Du et al. 2022, Section 6) and the start of every optimiser;
- ``opencv8`` — the same with ``CALIB_RATIONAL_MODEL``;
- ``kb4`` — ``cv2.fisheye.calibrate`` (``RECOMPUTE_EXTRINSIC | FIX_SKEW``), which has no reliable
  closed-form start and fails on some corner sets ("the view is degenerate"): then ``None``;
- ``ds`` — none in OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models import OPENCV5, get_model
from ..core.observations import Observations


@dataclass(frozen=True)
class ZhangSolution:
    """OpenCV's calibration of a set of observations.

    theta:         (D,) the model's parameters (paper order for opencv5); camera_matrix (3, 3);
                   dist_coeffs OpenCV order.
    rms:           OpenCV's RMS reprojection error over all corners, px (metric ``rms``).
    per_view_rms:  (n_views,) per-view RMS, px.
    rvecs, tvecs:  (n_views, 3) each: board → camera pose of each view (Rodrigues, square units).
    std_intrinsics: (D,) standard deviations from OpenCV's Jacobian (opencv5, opencv8), else None.
    model:         the model's name; method: what produced it.
    """

    theta: np.ndarray
    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    std_intrinsics: np.ndarray | None
    model: str = "opencv5"
    method: str = "cv2.calibrateCamera"


def zhang_calibrate(obs: Observations, flags: int = 0, model=OPENCV5) -> ZhangSolution:
    """Calibrate ``obs`` with ``cv2.calibrateCameraExtended`` (pinhole models; ``flags`` added to
    the model's own)."""
    import cv2

    model = get_model(model)
    obs.require_views(3)
    # float64 points: OpenCV takes them as they are (float32 would round sub-pixel input)
    object_points = [np.ascontiguousarray(p, dtype=np.float64) for p in obs.object_points]
    image_points = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in obs.image_points]
    if model.n_dist == 8:
        flags |= cv2.CALIB_RATIONAL_MODEL
    (rms, camera_matrix, dist, rvecs, tvecs, std_int, _std_ext, per_view) = cv2.calibrateCameraExtended(
        object_points, image_points, obs.image_size, None, None, flags=flags
    )
    dist = np.asarray(dist, dtype=float).ravel()[:model.n_dist]
    std_int = np.asarray(std_int, dtype=float).ravel()
    # OpenCV's order (fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, ...) → the model's
    order = [0, 1, 2, 3, 4, 5, 8, 6, 7] + ([9, 10, 11] if model.n_dist == 8 else [])
    return ZhangSolution(
        theta=model.from_opencv(camera_matrix, dist),
        camera_matrix=np.asarray(camera_matrix, dtype=float),
        dist_coeffs=dist,
        rms=float(rms),
        per_view_rms=np.asarray(per_view, dtype=float).ravel(),
        rvecs=np.asarray(rvecs, dtype=float).reshape(-1, 3),
        tvecs=np.asarray(tvecs, dtype=float).reshape(-1, 3),
        std_intrinsics=std_int[order],
        model=model.name,
        method="cv2.calibrateCamera" + (" (CALIB_RATIONAL_MODEL)" if model.n_dist == 8 else ""),
    )


def fisheye_calibrate(obs: Observations) -> tuple[ZhangSolution | None, str]:
    """``cv2.fisheye.calibrate`` of ``obs`` → (solution, "") or (None, OpenCV's reason)."""
    import cv2

    from ..models import KB4
    from .objective import ReprojectionObjective

    obs.require_views(3)
    object_points = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 3) for p in obs.object_points]
    image_points = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in obs.image_points]
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    try:
        rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(object_points, image_points, obs.image_size, None, None,
                                                        flags=flags, criteria=criteria)
    except cv2.error as exc:
        return None, opencv_reason(exc)
    params = KB4.from_opencv(K, D)
    rvecs = np.asarray(rvecs, float).reshape(-1, 3)
    tvecs = np.asarray(tvecs, float).reshape(-1, 3)
    errors = ReprojectionObjective(obs, rvecs, tvecs, "rms", model=KB4)
    if not np.all(np.isfinite(params)):
        return None, "non-finite result"
    return ZhangSolution(theta=params, camera_matrix=np.asarray(K, float), dist_coeffs=np.asarray(D, float).ravel(),
                         rms=float(rms), per_view_rms=errors.per_view_rms(params), rvecs=rvecs, tvecs=tvecs,
                         std_intrinsics=None, model="kb4", method="cv2.fisheye.calibrate"), ""


def opencv_reason(exc) -> str:
    """One line from a ``cv2.error``: OpenCV's own explanation without the source path."""
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    detail = " ".join(line.lstrip("> ").strip() for line in lines[1:])
    head = lines[0].split("error:", 1)[-1].strip() if lines else "cv2.error"
    return f"cv2.fisheye.calibrate: {detail or head}"


def opencv_calibration(obs: Observations, model) -> tuple[ZhangSolution | None, str]:
    """OpenCV's calibration of ``obs`` with ``model`` → (solution, "") or (None, why not)."""
    import cv2

    model = get_model(model)
    if model.opencv == "pinhole":
        try:
            return zhang_calibrate(obs, model=model), ""
        except cv2.error as exc:
            return None, opencv_reason(exc).replace("cv2.fisheye.calibrate", "cv2.calibrateCamera")
    if model.opencv == "fisheye":
        return fisheye_calibrate(obs)
    return None, f"OpenCV has no {model.name} model"
