"""Poses: OpenCV's Rodrigues vectors, the one conversion every stage uses.

A view's pose maps board-frame points into the camera frame: ``p_cam = R_cam_board p_board +
t_cam_board``, ``R = Rodrigues(rvec)`` (``cv2.Rodrigues``).
"""

from __future__ import annotations

import numpy as np


def rotations(rvecs) -> np.ndarray:
    """Rodrigues vectors (V, 3) → rotation matrices (V, 3, 3)."""
    return rotations_and_jacobians(rvecs)[0]


def rotations_and_jacobians(rvecs) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices (V, 3, 3) and their derivatives dR/d rvec_k, (V, 3, 3, 3) indexed
    ``[view, k, row, col]`` — ``cv2.Rodrigues``' own Jacobian."""
    import cv2

    rvecs = np.asarray(rvecs, dtype=float).reshape(-1, 3)
    R = np.empty((len(rvecs), 3, 3))
    dR = np.empty((len(rvecs), 3, 3, 3))
    for v, rvec in enumerate(rvecs):
        Rv, jac = cv2.Rodrigues(rvec.reshape(3, 1))
        R[v] = Rv
        dR[v] = np.asarray(jac).reshape(3, 3, 3)  # row k: d vec(R)/d rvec_k, vec row-major
    return R, dR


def rvecs_from_rotations(R) -> np.ndarray:
    """Rotation matrices (V, 3, 3) → Rodrigues vectors (V, 3)."""
    import cv2

    return np.stack([cv2.Rodrigues(np.asarray(Rv, float))[0].ravel() for Rv in np.asarray(R).reshape(-1, 3, 3)])


def to_camera_frame(points_board, rvec, tvec) -> np.ndarray:
    """Board-frame points (M, 3) → camera frame (M, 3) with one view's ``rvec`` and ``tvec``."""
    R = rotations(np.asarray(rvec, float).reshape(1, 3))[0]
    return np.asarray(points_board, dtype=float) @ R.T + np.asarray(tvec, dtype=float).reshape(1, 3)


def views_to_camera_frame(object_points, rvecs, tvecs) -> np.ndarray:
    """Every view's board points in its camera frame, concatenated (M, 3)."""
    R = rotations(rvecs)
    tvecs = np.asarray(tvecs, dtype=float).reshape(-1, 3)
    return np.concatenate([np.asarray(p, float) @ R[v].T + tvecs[v] for v, p in enumerate(object_points)])
