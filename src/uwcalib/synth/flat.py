"""A board drawn flat and warped by a homography, with its exact corners: no lens, no rays — a
quick image for the detectors' tests and benchmarks (the rendered sets are :mod:`.dataset`'s)."""

from __future__ import annotations

import numpy as np


def blurred_charuco_view(target, px: int, seed: int, ids=None) -> tuple[np.ndarray, np.ndarray]:
    """(uint8 image, exact pixel of every inner corner (N, 2)): the ChArUco ``target`` drawn by
    OpenCV at ``px`` pixels per square (``ids`` on it: the board's own by default), tilted, at low
    contrast, blurred (σ 2 px) and noisy (8 grey levels, from ``seed``) as in turbid water."""
    import cv2

    board = target.opencv_board() if ids is None else cv2.aruco.CharucoBoard(
        target.squares, target.square, target.marker, target.aruco_dictionary(), np.asarray(ids))
    w, h = target.squares[0] * px + 2 * px, target.squares[1] * px + 2 * px
    flat = board.generateImage((w, h), marginSize=px).astype(float)
    H = cv2.getPerspectiveTransform(np.float32([[0, 0], [w, 0], [w, h], [0, h]]),
                                    np.float32([[60, 40], [w + 20, 70], [w - 10, h + 30], [40, h + 60]]))
    image = 50 + cv2.warpPerspective(flat, H, (w + 80, h + 120), borderValue=255) / 255 * 70
    image = cv2.GaussianBlur(image, (0, 0), 2.0) + np.random.default_rng(seed).normal(0, 8, (h + 120, w + 80))
    cols, rows = target.inner_corners
    grid = np.array([[(i + 2) * px - 0.5, (j + 2) * px - 0.5] for j in range(rows) for i in range(cols)])
    corners = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), H).reshape(-1, 2)
    return np.clip(np.round(image), 0, 255).astype(np.uint8), corners
