"""Particle swarm optimisation (global best), with constriction-equivalent or decreasing inertia.

Kennedy, J., Eberhart, R. (1995). Particle swarm optimization. Proc. ICNN'95, 1942–1948.
Constants: Clerc, M., Kennedy, J. (2002), IEEE TEVC 6(1):58–73; Eberhart & Shi (2000).
Linearly decreasing inertia: Shi, Y., Eberhart, R. (1998), Proc. IEEE ICEC, 69–73.

Iteration ``t = 1..T``: score the swarm (N evaluations), update personal and global bests
synchronously, then

    v = w v + c1 r1 ⊙ (pbest − x) + c2 r2 ⊙ (gbest − x)   (r1, r2 per particle and dimension)
    v clamped to ± vmax_fraction (ub − lb);  x = x + v;  x clipped to the box, and the velocity
    zeroed on clipped coordinates.

``pso`` — w = 0.7298, c1 = c2 = 1.49618 (constriction-equivalent). ``pso-ldw`` — w from 0.9 to 0.4
linearly over the run, c1 = c2 = 2. Velocities start at zero (decision, ``initial_velocity="zero"``;
``"uniform"`` draws them in ± vmax). mealpy's ``OriginalPSO`` (w = 0.4, c = 2.05, greedy moves, no
clamp) is a different, non-canonical variant.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..core.errors import InputError
from .base import Optimizer, Run


class PSO(Optimizer):
    """Global-best PSO. ``w_end`` ≠ ``w`` gives linearly decreasing inertia from ``w`` to ``w_end``."""

    name = "pso"

    def __init__(
        self,
        w: float = 0.7298,
        w_end: float | None = None,
        c1: float = 1.49618,
        c2: float = 1.49618,
        vmax_fraction: float = 0.5,
        initial_velocity: str = "zero",
    ):
        if initial_velocity not in ("zero", "uniform"):
            raise InputError(f"initial_velocity {initial_velocity!r}: 'zero' or 'uniform'")
        self.w = float(w)
        self.w_end = float(w if w_end is None else w_end)
        self.c1 = float(c1)
        self.c2 = float(c2)
        self.vmax_fraction = float(vmax_fraction)
        self.initial_velocity = initial_velocity

    def evaluations_per_iteration(self, population: int) -> int:
        return population

    def _search(self, run: Run) -> Iterator[None]:
        rng = run.rng
        N, D = run.population, run.dim
        vmax = self.vmax_fraction * (run.ub - run.lb)
        X = run.initial_population()
        V = rng.uniform(-vmax, vmax, (N, D)) if self.initial_velocity == "uniform" else np.zeros((N, D))
        pbest_x, pbest_f = X.copy(), np.full(N, np.inf)
        T = run.iterations
        for t in range(1, T + 1):
            fitness = run.evaluate(X)
            better = fitness < pbest_f
            pbest_x[better], pbest_f[better] = X[better], fitness[better]
            gbest = pbest_x[np.argmin(pbest_f)]
            w = self.w + (self.w_end - self.w) * ((t - 1) / (T - 1) if T > 1 else 0.0)
            r1, r2 = rng.random((N, D)), rng.random((N, D))
            V = np.clip(w * V + self.c1 * r1 * (pbest_x - X) + self.c2 * r2 * (gbest - X), -vmax, vmax)
            moved = X + V
            X = run.clip(moved)
            V[X != moved] = 0.0
            yield


class PSOLDW(PSO):
    """PSO with linearly decreasing inertia 0.9 → 0.4 and c1 = c2 = 2 (Shi & Eberhart 1998)."""

    name = "pso-ldw"

    def __init__(self, w: float = 0.9, w_end: float = 0.4, c1: float = 2.0, c2: float = 2.0, **options):
        super().__init__(w=w, w_end=w_end, c1=c1, c2=c2, **options)
