"""Robustness where OpenCV's local solver is fragile: starts without Zhang's closed form.

    .venv/bin/python benchmarks/bench_robustness.py [--seeds 50] [--iterations 100]

For the OpenCV left, underwater dome-port and wide-angle ROV sets: OpenCV's own calibration
(closed-form start + LM) gives the reference RMS. Then, per seed:

- **LM alone from a random start**: cv2.calibrateCamera with CALIB_USE_INTRINSIC_GUESS from
  fx = fy ~ U(0.3, 2) × width, principal point within 5 % of the centre, k1 ~ U(−0.6, 0.2), other
  coefficients 0 (the box of opencv/opencv#4339-style failures);
- **uwcalib, init="none"**: ORSMA over the field-of-view box (no Zhang), pose-refit objective,
  then the joint LM refinement (``never_worse=False``: OpenCV's result is not used as a fallback).

A run "reaches the optimum" when its RMS is within 1e-6 relative of OpenCV's. Prints the rates and
the time per run.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _common import DATA, lm_from_random_start

SETS = {
    "OpenCV left": ("opencv-samples-chessboard-9x6/left", (9, 6)),
    "underwater dome": ("sixer51-underwater-dome-8x6/underwater", (8, 6)),
    "ROV wide-angle": ("bluerov-playground-wideangle-7x5", (7, 5)),
}


def main() -> int:
    import uwcalib
    from uwcalib.calib.zhang import zhang_calibrate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--iterations", type=int, default=100)
    args = parser.parse_args()
    print(f"{'data set':16s} {'OpenCV rms':>11s} {'LM from random starts':>24s} "
          f"{'uwcalib init=none + refine':>28s} {'s/run':>7s}")
    for name, (relative, pattern) in SETS.items():
        folder = DATA / relative
        if not folder.is_dir():
            print(f"{name:16s} (missing: {folder})")
            continue
        obs = uwcalib.detect(folder, pattern, 1.0, quiet=True)
        reference = zhang_calibrate(obs).rms
        tolerance = reference * (1 + 1e-6)
        rng = np.random.default_rng(0)
        lm = [lm_from_random_start(obs, rng)[1] for _ in range(args.seeds)]
        ours, seconds = [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            res = uwcalib.calibrate(obs, optimizer="orsma", iterations=args.iterations, seed=seed, objective="refit",
                                    init="none", refine=True, never_worse=False, include_start=False)
            seconds.append(time.perf_counter() - t0)
            ours.append(res.rms)
        lm_ok = sum(r <= tolerance for r in lm)
        our_ok = sum(r <= tolerance for r in ours)
        print(f"{name:16s} {reference:11.6f} {lm_ok:>10d}/{args.seeds} reach "
              f"({100 * (1 - lm_ok / args.seeds):4.1f} % fail) {our_ok:>10d}/{args.seeds} reach "
              f"({100 * (1 - our_ok / args.seeds):4.1f} % fail) {np.median(seconds):7.2f}", flush=True)
        if our_ok < args.seeds:
            print("    uwcalib misses: " + ", ".join(f"{r / reference - 1:.2e}" for r in ours if r > tolerance))
    return 0


if __name__ == "__main__":
    sys.exit(main())
