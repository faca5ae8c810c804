"""Where the search runs changes what the origin-biased operators do: every algorithm in every
coordinate system, on the calibration objective.

    .venv/bin/python benchmarks/bench_coordinates.py [--runs 5] [--iterations 1000]

OpenCV's 13-view left set, poses fixed at Zhang's, ``rms`` metric, ``tight`` box, population 30,
random initial population (Zhang's solution *not* included, as in the paper). Zhang's intrinsics
are the least-squares optimum of this objective, so the figure printed is how far above it each
run ends: (final rms / Zhang rms − 1), median and worst over the runs.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from _common import LEFT


def main() -> int:
    import uwcalib
    from uwcalib.calib.search_space import COORDINATES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--iterations", type=int, default=1000)
    args = parser.parse_args()
    obs = uwcalib.detect(LEFT, (9, 6), 1.0, detector="classic", quiet=True)
    print(f"rms above Zhang's optimum (relative), {args.iterations} iterations, {args.runs} seeds: median / worst")
    print(f"{'algorithm':9s}" + "".join(f"{c:>24s}" for c in COORDINATES))
    for name in uwcalib.OPTIMIZERS[1:]:
        cells = []
        for coordinates in COORDINATES:
            excess = []
            for seed in range(args.runs):
                res = uwcalib.calibrate(obs, optimizer=name, iterations=args.iterations, metric="rms",
                                        coordinates=coordinates, include_start=False, seed=seed)
                excess.append(res.metrics["rms"] / res.zhang_metrics["rms"] - 1)
            cells.append(f"{np.median(excess):10.2e} / {max(excess):9.2e}")
        print(f"{name:9s}" + "".join(f"{c:>24s}" for c in cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
