"""Detection's small matrices on one BLAS thread against OpenBLAS's own threads, in one process.

    .venv/bin/python benchmarks/bench_detection_threads.py [--repeat 3]

:func:`uwcalib.detection.charuco.board_model_fit` (the ChArUco corners' board-model fit: a
Gauss-Newton whose JᵀJ is ~5 000 × 19) on a far, blurred, noisy ChArUco board (24 px squares, as
``tests/test_targets.py::test_the_board_model_fit_finds_far_blurred_corners`` draws it), run as
shipped (BLAS on the calling thread, :mod:`uwcalib.core.threads`) and as its body alone (its
``__wrapped__``: OpenBLAS's default threads). Prints the best of ``--repeat`` wall times of
each, their ratio, whether the two gave the same corners, and the machine's load average (the
machine is shared: the threaded figure depends on what else runs).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from _common import best_time


def far_blurred_board(px: int = 24, seed: int = 0):
    """(8-bit image, exact inner corners (54, 2), the target): a 10x7 ChArUco board drawn by
    OpenCV, tilted, at low contrast, blurred and noisy (:func:`uwcalib.synth.flat.blurred_charuco_view`)."""
    from uwcalib.core.targets import Charuco
    from uwcalib.synth.flat import blurred_charuco_view

    target = Charuco((10, 7), 30.0, 22.0)
    return (*blurred_charuco_view(target, px, seed), target)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    from uwcalib.detection.charuco import board_model_fit

    gray, truth, target = far_blurred_board()
    ids = np.arange(len(truth))
    start = truth + np.random.default_rng(1).normal(0, 0.5, truth.shape)
    grid_index = np.c_[ids % 9, ids // 9]
    results = {}

    def run(name, fn):
        results[name] = fn(gray, start, grid_index, target)

    one = best_time(lambda: run("one", board_model_fit), args.repeat)
    threaded = best_time(lambda: run("threaded", board_model_fit.__wrapped__), args.repeat)
    same = all(np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True) for a, b in zip(results["one"], results["threaded"]))
    rms = float(np.sqrt(np.mean(np.sum((results["one"][0] - truth) ** 2, axis=1))))
    print(f"board_model_fit, {len(truth)} corners of a 24 px-square blurred ChArUco board "
          f"(best of {args.repeat}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores):")
    print(f"  BLAS on one thread (as shipped) {one:.3f} s")
    print(f"  OpenBLAS's threads              {threaded:.3f} s")
    print(f"  ratio threaded / one thread     {threaded / one:.1f}x")
    print(f"  same corners and sigmas: {same}; corner rms against the truth {rms:.3f} px")


if __name__ == "__main__":
    main()
