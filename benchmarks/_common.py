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
    from uwcalib.objective import ReprojectionObjective
    from uwcalib.search_space import preset_bounds
    from uwcalib.zhang import zhang_calibrate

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
