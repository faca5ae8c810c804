"""Zhang's calibration: OpenCV's ``calibrateCamera`` with the 5-coefficient model.

This is the paper's Table 1 (Du et al. 2022, Section 6) and the starting point of every
optimiser: ``cv2.calibrateCameraExtended`` with default flags (closed-form homography start,
then Levenberg–Marquardt over intrinsics, ``k1, k2, p1, p2, k3`` and every view's pose).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import theta_from_opencv
from .observations import Observations


@dataclass(frozen=True)
class ZhangSolution:
    """OpenCV's calibration of a set of observations.

    theta:         (9,) paper order; camera_matrix (3, 3); dist_coeffs (5,) OpenCV order.
    rms:           OpenCV's RMS reprojection error over all corners, px (metric ``rms``).
    per_view_rms:  (n_views,) OpenCV's per-view RMS, px.
    rvecs, tvecs:  (n_views, 3) each: board → camera pose of each view (Rodrigues, square units).
    std_intrinsics: (9,) standard deviations in paper order, from OpenCV's Jacobian.
    """

    theta: np.ndarray
    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    std_intrinsics: np.ndarray


def zhang_calibrate(obs: Observations, flags: int = 0) -> ZhangSolution:
    """Calibrate ``obs`` with ``cv2.calibrateCameraExtended`` (default: ``flags=0``)."""
    import cv2

    obs.require_views(3)
    # float64 points: OpenCV takes them as they are (float32 would round sub-pixel input)
    object_points = [np.ascontiguousarray(p, dtype=np.float64) for p in obs.object_points]
    image_points = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in obs.image_points]
    (rms, camera_matrix, dist, rvecs, tvecs, std_int, _std_ext, per_view) = cv2.calibrateCameraExtended(
        object_points, image_points, obs.image_size, None, None, flags=flags
    )
    dist = np.asarray(dist, dtype=float).ravel()[:5]
    std_int = np.asarray(std_int, dtype=float).ravel()
    # OpenCV's order (fx, fy, cx, cy, k1, k2, p1, p2, k3, ...) → paper order
    std_paper = std_int[[0, 1, 2, 3, 4, 5, 8, 6, 7]]
    return ZhangSolution(
        theta=theta_from_opencv(camera_matrix, dist),
        camera_matrix=np.asarray(camera_matrix, dtype=float),
        dist_coeffs=dist,
        rms=float(rms),
        per_view_rms=np.asarray(per_view, dtype=float).ravel(),
        rvecs=np.asarray(rvecs, dtype=float).reshape(-1, 3),
        tvecs=np.asarray(tvecs, dtype=float).reshape(-1, 3),
        std_intrinsics=std_paper,
    )
