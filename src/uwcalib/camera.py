"""Pinhole camera with OpenCV's 5-coefficient Brown–Conrady distortion.

Parameter vector, in the paper's order (Du et al. 2022, Tables 1–3)::

    theta = (fx, fy, u0, v0, k1, k2, k3, p1, p2)

OpenCV's objects use ``K`` (3×3) and ``dist = (k1, k2, p1, p2, k3)``; :func:`theta_to_opencv` and
:func:`theta_from_opencv` convert at that one boundary.

The lens model is OpenCV's (``cv2.projectPoints``), for normalised camera-frame coordinates
``x = X/Z, y = Y/Z`` and ``r² = x² + y²``::

    x'' = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y'' = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
    u = fx x'' + u0,   v = fy y'' + v0

The paper's Eq. 16/18 print the tangential terms with the roles of p1 and p2 exchanged
(``x_d = x_u + 2 p1 y_u + p2 (r² + 2 x_u²)``). uwcalib implements OpenCV's model so that its
parameters, files and Zhang starting point interoperate with OpenCV; a p1/p2 value from the paper's
tables is therefore not directly comparable with ours.
"""

from __future__ import annotations

import numpy as np

#: Names of the entries of ``theta``, in the paper's order.
PARAM_NAMES: tuple[str, ...] = ("fx", "fy", "u0", "v0", "k1", "k2", "k3", "p1", "p2")
N_PARAMS = len(PARAM_NAMES)

# index of each paper-order entry inside OpenCV's dist vector (k1, k2, p1, p2, k3)
_PAPER_DIST_FROM_OPENCV = np.array([0, 1, 4, 2, 3])  # (k1, k2, k3, p1, p2) <- dist[...]
_OPENCV_DIST_FROM_PAPER = np.array([0, 1, 3, 4, 2])  # (k1, k2, p1, p2, k3) <- theta[4:][...]


def theta_to_opencv(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split ``theta`` (9,) into OpenCV's camera matrix ``K`` (3, 3) and ``dist`` (5,)."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (N_PARAMS,):
        raise ValueError(f"theta must have shape ({N_PARAMS},), got {theta.shape}")
    fx, fy, u0, v0 = theta[:4]
    camera_matrix = np.array([[fx, 0.0, u0], [0.0, fy, v0], [0.0, 0.0, 1.0]])
    dist_coeffs = theta[4:][_OPENCV_DIST_FROM_PAPER].copy()
    return camera_matrix, dist_coeffs


def theta_from_opencv(camera_matrix: np.ndarray, dist_coeffs: np.ndarray) -> np.ndarray:
    """Build ``theta`` (9,) from OpenCV's ``K`` (3, 3) and ``dist`` (≥ 5 coefficients, the first
    five being ``k1, k2, p1, p2, k3``; zero-padded when shorter). The skew ``K[0, 1]`` must be 0."""
    camera_matrix = np.asarray(camera_matrix, dtype=float)
    dist = np.zeros(5)
    flat = np.asarray(dist_coeffs, dtype=float).ravel()[:5]
    dist[: flat.size] = flat
    if abs(camera_matrix[0, 1]) > 0:
        raise ValueError("camera matrices with skew are not supported")
    return np.concatenate(
        [[camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]],
         dist[_PAPER_DIST_FROM_OPENCV]]
    )


def distort_normalised(theta: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply lens distortion and the camera matrix to normalised coordinates.

    theta: (P, 9) or (9,) — parameter vectors, paper order.
    xy:    (M, 2) — undistorted normalised coordinates ``(X/Z, Y/Z)``, shared by all candidates.
    Returns pixels (P, M, 2) (or (M, 2) for a single theta).
    """
    theta = np.asarray(theta, dtype=float)
    single = theta.ndim == 1
    theta2 = np.atleast_2d(theta)
    fx, fy, u0, v0, k1, k2, k3, p1, p2 = (theta2[:, i : i + 1] for i in range(N_PARAMS))  # (P, 1)
    x = xy[None, :, 0]  # (1, M)
    y = xy[None, :, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))  # (P, M)
    xy2 = 2.0 * x * y
    xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
    pixels = np.stack([fx * xd + u0, fy * yd + v0], axis=-1)  # (P, M, 2)
    return pixels[0] if single else pixels


def project(theta: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Project camera-frame points through one or many cameras.

    theta:      (P, 9) or (9,) — parameter vectors, paper order.
    points_cam: (M, 3) — points in the camera frame (Z > 0).
    Returns pixels (P, M, 2), or (M, 2) for a single theta. Agrees with ``cv2.projectPoints`` with
    zero pose to rounding error.
    """
    points_cam = np.asarray(points_cam, dtype=float)
    if points_cam.ndim != 2 or points_cam.shape[1] != 3:
        raise ValueError(f"points_cam must have shape (M, 3), got {points_cam.shape}")
    xy = points_cam[:, :2] / points_cam[:, 2:3]  # (M, 2)
    return distort_normalised(theta, xy)


def to_camera_frame(points_board: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """Board-frame points (M, 3) → camera frame (M, 3) with OpenCV's ``rvec`` (Rodrigues) and
    ``tvec``: ``p_cam = R_cam_board @ p_board + t_cam_board``."""
    import cv2

    rotation_cam_board, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
    return np.asarray(points_board, dtype=float) @ rotation_cam_board.T + np.asarray(
        tvec, dtype=float
    ).reshape(1, 3)
