"""uwcalib's optimisers against mealpy's on shifted test functions, and the centre-bias check.

    .venv/bin/python benchmarks/bench_functions.py [--runs 10] [--iterations 500]

(make bench installs the GPL peers mealpy and opfunu.) For each function (10-D, population 30):
the median and IQR of the final error over the runs for uwcalib's ``sma``, ``soa``, ``pso`` and
mealpy's ``OriginalSMA``, ``OriginalSOA``, ``OriginalPSO``, with the two-sided Mann–Whitney U
p-value of each pair — the algorithms are not identical (algorithms.md lists the differences), so
a significant difference is expected where the definitions differ, but a gross one flags a bug.
Then, for every uwcalib algorithm, the shifted/unshifted ratio (Kudela 2022): the median error on
the shifted sphere divided by that on the plain sphere — far above 1 means the algorithm is
drawn to the origin of its coordinates.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from scipy.stats import mannwhitneyu

D = 10
P = 30
SHIFT = np.random.default_rng(123).uniform(-0.8, 0.8, D)


def functions():
    """name → (batch f, half-width of the box, optimum value)."""
    fs = {
        "shifted sphere": (lambda X: ((X - 100 * SHIFT) ** 2).sum(1), 100.0, 0.0),
        "shifted rastrigin": (
            lambda X: 10 * D + (((X - 5.12 * SHIFT) ** 2) - 10 * np.cos(2 * np.pi * (X - 5.12 * SHIFT))).sum(1),
            5.12, 0.0),
    }
    try:
        from opfunu.cec_based import cec2022
    except ImportError:
        print("(opfunu not installed: CEC 2022 functions skipped)")
        return fs
    for number in (1, 4, 6, 10):
        problem = getattr(cec2022, f"F{number}2022")(ndim=D)
        fs[f"CEC2022 F{number}"] = (
            lambda X, p=problem: np.array([p.evaluate(x) for x in X]), 100.0, float(problem.f_global))
    return fs


def ours(name, f, half, iterations, seed):
    from uwcalib import optim

    box = (-half * np.ones(D), half * np.ones(D))
    return optim.minimize(name, f, *box, iterations=iterations, population=P, seed=seed).fun


def theirs(cls, f, half, iterations, seed):
    from mealpy import FloatVar

    problem = {"obj_func": lambda x: float(f(np.asarray(x)[None])[0]),
               "bounds": FloatVar(lb=[-half] * D, ub=[half] * D), "minmax": "min", "log_to": None}
    model = cls(epoch=iterations, pop_size=P)
    model.solve(problem, seed=seed)
    return model.g_best.target.fitness


def summary(errors) -> str:
    q1, med, q3 = np.percentile(errors, [25, 50, 75])
    return f"{med:10.3g} [{q1:9.3g}, {q3:9.3g}]"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=500)
    args = parser.parse_args()
    fs = functions()

    try:
        from mealpy import PSO, SMA, SOA

        peers = {"sma": SMA.OriginalSMA, "soa": SOA.OriginalSOA, "pso": PSO.OriginalPSO}
    except ImportError:
        peers = {}
        print("(mealpy not installed: only uwcalib's algorithms are run)")

    print(f"final error f − f*, D={D}, population {P}, {args.iterations} iterations, {args.runs} runs: "
          "median [IQR]")
    print(f"{'function':18s} {'algorithm':9s} {'uwcalib':>33s} {'mealpy':>33s}  Mann–Whitney p")
    for fname, (f, half, fstar) in fs.items():
        for name in ("sma", "soa", "pso"):
            mine = [ours(name, f, half, args.iterations, s) - fstar for s in range(args.runs)]
            line = f"{fname:18s} {name:9s} {summary(mine):>33s}"
            if name in peers:
                other = [theirs(peers[name], f, half, args.iterations, s) - fstar for s in range(args.runs)]
                p = mannwhitneyu(mine, other, alternative="two-sided").pvalue
                line += f" {summary(other):>33s}  {p:.3g}"
            print(line, flush=True)

    from uwcalib import optim

    print(f"\ncentre-bias check: median final error over {args.runs} runs, sphere in a ±100 box")
    print(f"{'algorithm':9s} {'plain sphere':>13s} {'shifted':>13s} {'shifted/plain':>14s}")
    plain = lambda X: (X**2).sum(1)  # noqa: E731
    shifted = fs["shifted sphere"][0]
    for name in optim.ALGORITHMS:
        a = np.median([ours(name, plain, 100.0, args.iterations, s) for s in range(args.runs)])
        b = np.median([ours(name, shifted, 100.0, args.iterations, s) for s in range(args.runs)])
        ratio = b / a if a > 0 else np.inf
        print(f"{name:9s} {a:13.3g} {b:13.3g} {ratio:14.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
