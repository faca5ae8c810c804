"""Speed of the calibration objective and of the optimisers, against mealpy in the same process.

    .venv/bin/python benchmarks/bench_speed.py        (or: make bench, which installs mealpy)

Prints (a) objective throughput, point-projections per second, P = 30, OpenCV's 13-view left set,
for the compiled kernel and for a plain-numpy formulation; (b) wall time of one 500-iteration,
P = 30 run of each uwcalib optimiser on that objective, split into objective and optimiser time;
(c) the same for mealpy 3's OriginalSMA, OriginalSOA and OriginalPSO on the identical objective
(mealpy scores one candidate per call), and the ratios. mealpy is GPL: an optional `bench` extra.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from _common import best_time, left_problem

P = 30
ITERATIONS = 500
REPEAT = 3  # each run is timed REPEAT times; the fastest is reported


class Timed:
    """Wraps a batch objective, accumulating the time spent inside it."""

    def __init__(self, f):
        self.f, self.seconds, self.candidates = f, 0.0, 0

    def __call__(self, X):
        t0 = time.perf_counter()
        out = self.f(X)
        self.seconds += time.perf_counter() - t0
        self.candidates += len(X)
        return out


def objective_throughput(objective, lb, ub) -> None:
    from uwcalib.models.paper import distort_normalised

    rng = np.random.default_rng(0)
    thetas = rng.uniform(lb, ub, (P, 9))
    objective(thetas)  # compile
    calls = 2000
    seconds = best_time(lambda: [objective(thetas) for _ in range(calls)])
    per_s = calls * P * objective.n_points / seconds
    print(f"(a) objective, P={P}, {objective.n_points} corners: {per_s / 1e6:8.1f} M point-projections/s "
          f"(compiled kernel, {seconds / calls * 1e6:.1f} µs per population)")

    def numpy_objective(T):
        err = distort_normalised(T, objective.xy) - objective.observed
        return np.sqrt((err**2).sum(-1)).mean(-1)

    np.testing.assert_allclose(numpy_objective(thetas), objective(thetas), rtol=1e-12)
    calls_np = 300
    seconds_np = best_time(lambda: [numpy_objective(thetas) for _ in range(calls_np)])
    per_s_np = calls_np * P * objective.n_points / seconds_np
    print(f"    plain numpy formulation:         {per_s_np / 1e6:8.1f} M point-projections/s "
          f"(kernel {per_s / per_s_np:.1f}x faster)")


def ours(objective, lb, ub) -> dict[str, tuple[float, float]]:
    from uwcalib import optim

    print(f"\n(b) uwcalib optimisers, {ITERATIONS} iterations, P={P} (seconds: total / objective / optimiser)")
    shares = {}
    for name in optim.ALGORITHMS:
        runs = []
        for _ in range(REPEAT):  # the fastest of REPEAT identical runs
            timed = Timed(objective)
            t0 = time.perf_counter()
            res = optim.minimize(name, timed, lb, ub, iterations=ITERATIONS, population=P, seed=0)
            runs.append((time.perf_counter() - t0, timed))
        total, timed = min(runs, key=lambda run: run[0])
        shares[name] = (total, total - timed.seconds)
        print(f"    {name:9s} {total:7.3f} / {timed.seconds:7.3f} / {total - timed.seconds:7.3f}"
              f"   nfev {res.nfev:6d}  best mean {res.fun:.6f} px")
    return shares


def mealpy_runs(objective, lb, ub, shares) -> None:
    try:
        import mealpy
        from mealpy import FloatVar, PSO, SMA, SOA
    except ImportError:
        print("\n(c) mealpy not installed: pip install -e '.[bench]' (GPL, benchmark only)")
        return
    print(f"\n(c) mealpy {mealpy.__version__}, same objective, one candidate per call "
          "(seconds: total / objective / optimiser)")
    peers = {"sma": SMA.OriginalSMA, "soa": SOA.OriginalSOA, "pso": PSO.OriginalPSO}
    for ours_name, cls in peers.items():
        runs = []
        for _ in range(REPEAT):
            timed = Timed(objective)

            def single(x, timed=timed):
                return float(timed(np.asarray(x, dtype=float)[None, :])[0])

            problem = {"obj_func": single, "bounds": FloatVar(lb=lb.tolist(), ub=ub.tolist()),
                       "minmax": "min", "log_to": None}
            model = cls(epoch=ITERATIONS, pop_size=P)
            t0 = time.perf_counter()
            model.solve(problem, seed=0)
            runs.append((time.perf_counter() - t0, timed, model))
        total, timed, model = min(runs, key=lambda run: run[0])
        optimiser = total - timed.seconds
        our_total, our_optimiser = shares[ours_name]
        print(f"    {cls.__name__:12s} {total:7.3f} / {timed.seconds:7.3f} / {optimiser:7.3f}   nfev {timed.candidates:6d}"
              f"  best {model.g_best.target.fitness:.6f} px")
        print(f"      uwcalib {ours_name}: {mealpy_ratio(total, our_total)} faster in total, "
              f"optimiser share {mealpy_ratio(optimiser, our_optimiser)} faster")
        if ours_name == "sma":
            for name in ("sma", "orsma"):
                print(f"      optimiser share of uwcalib {name} vs OriginalSMA: "
                      f"{mealpy_ratio(optimiser, shares[name][1])} faster (target ≥ 50x)")


def mealpy_ratio(theirs: float, mine: float) -> str:
    return f"{theirs / mine:.0f}x" if mine > 0 else "n/a"


def main() -> int:
    import numba

    obs, zhang, objective, lb, ub = left_problem("mean")
    print(f"uwcalib speed benchmark — numba {numba.__version__}, {numba.get_num_threads()} threads, "
          f"{obs.n_views} views")
    objective_throughput(objective, lb, ub)
    shares = ours(objective, lb, ub)
    mealpy_runs(objective, lb, ub, shares)
    return 0


if __name__ == "__main__":
    sys.exit(main())
