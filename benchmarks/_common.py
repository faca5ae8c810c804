"""Helpers shared by the benchmark scripts (not part of the package or the test run)."""

from __future__ import annotations

import os
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("UWCALIB_DATA", REPO.parent / "shared" / "data"))
LEFT = DATA / "opencv-samples-chessboard-9x6" / "left"


def left_problem(metric: str = "mean"):
    """The calibration objective on OpenCV's 13-view left set, with Zhang's poses and tight box."""
    import uwcalib
    from uwcalib.calib.objective import ReprojectionObjective
    from uwcalib.calib.search_space import preset_bounds
    from uwcalib.calib.zhang import zhang_calibrate

    if not LEFT.is_dir():
        raise SystemExit(f"benchmark needs {LEFT} (set UWCALIB_DATA)")
    obs = uwcalib.detect(LEFT, (9, 6), 1.0, detector="classic", quiet=True)
    zhang = zhang_calibrate(obs)
    objective = ReprojectionObjective(obs, zhang.rvecs, zhang.tvecs, metric)
    lb, ub = preset_bounds("tight", zhang.theta, obs.image_size)
    return obs, zhang, objective, lb, ub


def best_time(fn, repeat: int = 3) -> float:
    """Smallest wall time of ``repeat`` calls of ``fn()`` (seconds)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def lm_from_random_start(obs, rng):
    """OpenCV's LM (calibrateCamera, CALIB_USE_INTRINSIC_GUESS) from a random start: fx = fy ~
    U(0.3, 2) × width, principal point within 5 % of the centre, k1 ~ U(−0.6, 0.2), other
    coefficients 0. Returns (theta (9,), rms); (NaN, inf) when OpenCV gives up."""
    import cv2
    import numpy as np

    from uwcalib import theta_from_opencv

    w, h = obs.image_size
    f = rng.uniform(0.3, 2.0) * w
    K = np.array([[f, 0, w / 2 + rng.uniform(-0.05, 0.05) * w], [0, f, h / 2 + rng.uniform(-0.05, 0.05) * h], [0, 0, 1]])
    dist = np.array([[rng.uniform(-0.6, 0.2), 0, 0, 0, 0]], dtype=float)
    try:
        rms, K, dist, *_ = cv2.calibrateCamera(obs.object_points, obs.image_points, obs.image_size, K, dist,
                                              flags=cv2.CALIB_USE_INTRINSIC_GUESS)
    except cv2.error:
        return np.full(9, np.nan), float("inf")
    return theta_from_opencv(K, dist.ravel()), float(rms)
