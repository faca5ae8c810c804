"""Poses: OpenCV's Rodrigues vectors, the one conversion every stage uses.

A view's pose maps board-frame points into the camera frame: ``p_cam = R_cam_board p_board +
t_cam_board``, ``R = Rodrigues(rvec)`` (``cv2.Rodrigues``). Also a rectangle's border as points
(a board's outline: drawn, rendered).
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


def rotation_angle_deg(R) -> float:
    """The angle of rotation R (3, 3), degrees: arccos((trace R − 1) / 2), the argument clipped to
    [−1, 1] (round-off of an exact rotation)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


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


def rectangle_border(x0: float, y0: float, x1: float, y1: float, per_edge: int) -> np.ndarray:
    """(4·per_edge, 2) points round the rectangle [x0, x1] × [y0, y1] in order, evenly along each
    edge: from (x0, y0) along y = y0, then x = x1, y = y1 and x = x0 back (no point repeated)."""
    t = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    edges = [np.column_stack([x0 + (x1 - x0) * t, np.full_like(t, y0)]),
             np.column_stack([np.full_like(t, x1), y0 + (y1 - y0) * t]),
             np.column_stack([x1 - (x1 - x0) * t, np.full_like(t, y1)]),
             np.column_stack([np.full_like(t, x0), y1 - (y1 - y0) * t])]
    return np.concatenate(edges)
