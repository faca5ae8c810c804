"""Do the Jacobian standard deviations match the real spread of the estimates?

    .venv/bin/python benchmarks/bench_uncertainty.py [--realisations 200]

14 fixed synthetic views of the default camera (poses from uwcalib.synth.scene); for each of N
realisations of Gaussian corner noise (0.3 px per axis), calibrate (OpenCV / Zhang) and record θ.
Prints, per parameter, the empirical standard deviation of the estimates, the median of the
predicted ones (uwcalib.diagnostics.intrinsic_uncertainty, OpenCV's formula) and their ratio.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main() -> int:
    import uwcalib
    from uwcalib.models.paper import PARAM_NAMES
    from uwcalib.detection.images import board_points
    from uwcalib.calib.diagnostics import intrinsic_uncertainty
    from uwcalib.synth.dataset import DEFAULT_THETA
    from uwcalib.synth.scene import project_points, sample_poses
    from uwcalib.calib.zhang import zhang_calibrate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realisations", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    camera = uwcalib.Camera(uwcalib.get_model("opencv5"), DEFAULT_THETA, (1280, 720))
    board = board_points((9, 6), 30.0)
    poses = sample_poses(14, camera, (1280, 720), (9, 6), 30.0, 30.0, rng)
    exact = [project_points(board @ R.T + t, camera) for R, t in poses]
    estimates, predicted = [], []
    for _ in range(args.realisations):
        obs = uwcalib.Observations([board] * 14, [p + rng.normal(0, 0.3, p.shape) for p in exact], (1280, 720))
        z = zhang_calibrate(obs)
        estimates.append(z.theta)
        predicted.append(intrinsic_uncertainty(obs, z.theta, z.rvecs, z.tvecs)["theta"])
    empirical = np.std(estimates, axis=0, ddof=1)
    median_predicted = np.median(predicted, axis=0)
    print(f"{args.realisations} noise realisations, 14 views, 0.3 px per axis")
    print(f"{'param':6s} {'empirical std':>14s} {'predicted std':>14s} {'ratio':>7s}")
    for name, e, p in zip(PARAM_NAMES, empirical, median_predicted):
        print(f"{name:6s} {e:14.4g} {p:14.4g} {p / e:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
