"""The paper's camera, ``opencv5``: pinhole + OpenCV's 5-coefficient Brown–Conrady distortion.

Parameter vector, in the paper's order (Du et al. 2022, Tables 1–3)::

    theta = (fx, fy, u0, v0, k1, k2, k3, p1, p2)

The model itself (its map, Jacobians and inverse) lives in :mod:`uwcalib.models.opencv` with the
other lens models; this module keeps the names the paper's pipeline uses: OpenCV's objects use
``K`` (3×3) and ``dist = (k1, k2, p1, p2, k3)``, and :func:`theta_to_opencv` /
:func:`theta_from_opencv` convert at that one boundary. :func:`distort_normalised` is the plain
numpy formulation of the model — the reference the compiled kernels are tested and timed against.

The paper's Eq. 16/18 print the tangential terms with the roles of p1 and p2 exchanged
(``x_d = x_u + 2 p1 y_u + p2 (r² + 2 x_u²)``). uwcalib implements OpenCV's model so that its
parameters, files and Zhang starting point interoperate with OpenCV; a p1/p2 value from the paper's
tables is therefore not directly comparable with ours.
"""

from __future__ import annotations

import numpy as np

from ..core.geometry import to_camera_frame  # noqa: F401  (re-exported: the pose convention)
from . import OPENCV5
from .opencv import OPENCV5_NAMES, from_opencv, to_opencv

#: Names of the entries of ``theta``, in the paper's order.
PARAM_NAMES: tuple[str, ...] = OPENCV5_NAMES
N_PARAMS = len(PARAM_NAMES)


def theta_to_opencv(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split ``theta`` (9,) into OpenCV's camera matrix ``K`` (3, 3) and ``dist`` (5,)."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (N_PARAMS,):
        raise ValueError(f"theta must have shape ({N_PARAMS},), got {theta.shape}")
    return to_opencv(theta, 5)


def theta_from_opencv(camera_matrix: np.ndarray, dist_coeffs: np.ndarray) -> np.ndarray:
    """Build ``theta`` (9,) from OpenCV's ``K`` (3, 3) and ``dist`` (the first five coefficients
    ``k1, k2, p1, p2, k3``; zero-padded when shorter). The skew ``K[0, 1]`` must be 0."""
    flat = np.asarray(dist_coeffs, dtype=float).ravel()[:5]
    return from_opencv(camera_matrix, flat, 5)


def distort_normalised(theta: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply lens distortion and the camera matrix to normalised coordinates (plain numpy).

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
    """Project camera-frame points through one or many opencv5 cameras.

    theta:      (P, 9) or (9,) — parameter vectors, paper order.
    points_cam: (M, 3) — points in the camera frame (Z > 0).
    Returns pixels (P, M, 2), or (M, 2) for a single theta. Agrees with ``cv2.projectPoints`` with
    zero pose to rounding error.
    """
    points_cam = np.asarray(points_cam, dtype=float)
    if points_cam.ndim != 2 or points_cam.shape[1] != 3:
        raise ValueError(f"points_cam must have shape (M, 3), got {points_cam.shape}")
    return OPENCV5.project(theta, points_cam)
