"""Wall time of the paper's default grid, and of the same grid through mealpy, in one session.

    .venv/bin/python benchmarks/bench_reproduce.py [--jobs 2]

The default protocol (PSO, SOA, SMA, ORSMA × {500, 1000} iterations × 10 runs, P = 30, paper box,
raw coordinates, equal-iterations arm) on OpenCV's 13-view left set, corner detection cached, via
``uwcalib.reproduce``; then mealpy 3's OriginalPSO, OriginalSOA, OriginalSMA (mealpy has no ORSMA)
over the same 3 × 2 × 10 runs on the identical objective, serially — compared with the same three
optimisers' share of uwcalib's grid (summed run times from results.csv).
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import LEFT


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--skip-mealpy", action="store_true")
    args = parser.parse_args()
    from uwcalib.experiment.reproduce import reproduce

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "grid"
        reproduce(LEFT, pattern=(9, 6), square=1.0, out=Path(tmp) / "warm", runs=1, iterations=(5,),
                  optimizers=("sma",), jobs=1, budget="iterations")  # detection cache, numba cache
        t0 = time.perf_counter()
        reproduce(LEFT, pattern=(9, 6), square=1.0, out=out, jobs=args.jobs, budget="iterations")
        grid = time.perf_counter() - t0
        with open(out / "results.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    print(f"uwcalib reproduce, default grid ({len(rows)} runs, --jobs {args.jobs}, equal-iterations arm): "
          f"{grid:.1f} s wall (target < 30 s)")
    per_optimizer = {}
    for r in rows:
        per_optimizer[r["optimizer"]] = per_optimizer.get(r["optimizer"], 0.0) + float(r["wall_time_s"])
    print("  summed run times: " + ", ".join(f"{k} {v:.2f} s" for k, v in per_optimizer.items()))
    if args.skip_mealpy:
        return 0
    try:
        from mealpy import PSO, SMA, SOA, FloatVar
    except ImportError:
        print("mealpy not installed (make bench installs it): no comparison")
        return 0
    from uwcalib.calib.objective import ReprojectionObjective
    from uwcalib.calib.search_space import preset_bounds
    from uwcalib.calib.zhang import zhang_calibrate

    import uwcalib

    obs = uwcalib.detect(LEFT, (9, 6), 1.0, quiet=True)
    zhang = zhang_calibrate(obs)
    objective = ReprojectionObjective(obs, zhang.rvecs, zhang.tvecs, "mean")
    lb, ub = preset_bounds("paper", zhang.theta, obs.image_size)
    problem = {"obj_func": lambda x: float(objective(np.asarray(x)[None])[0]),
               "bounds": FloatVar(lb=lb.tolist(), ub=ub.tolist()), "minmax": "min", "log_to": None}
    peers = {"pso": PSO.OriginalPSO, "soa": SOA.OriginalSOA, "sma": SMA.OriginalSMA}
    t0 = time.perf_counter()
    theirs = {}
    for name, cls in peers.items():
        t1 = time.perf_counter()
        for budget in (500, 1000):
            for run in range(10):
                cls(epoch=budget, pop_size=30).solve(problem, seed=run)
        theirs[name] = time.perf_counter() - t1
    total = time.perf_counter() - t0
    ours = sum(per_optimizer[k] for k in peers)
    print(f"mealpy, same 3 optimisers × 2 budgets × 10 runs, serial: {total:.1f} s "
          "(" + ", ".join(f"{k} {v:.1f} s" for k, v in theirs.items()) + ")")
    print(f"  uwcalib's summed run time for the same 60 runs: {ours:.2f} s → {total / ours:.0f}x less compute")
    return 0


if __name__ == "__main__":
    sys.exit(main())
