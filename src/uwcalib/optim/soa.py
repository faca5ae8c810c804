"""Seagull optimisation algorithm (SOA), in its two circulating forms.

Dhiman, G., Kumar, V. (2019). Seagull optimization algorithm: Theory and its applications for
large-scale industrial engineering problems. Knowledge-Based Systems 165, 169–196.

``soa`` — the 2019 paper's equations (as mealpy's ``OriginalSOA``), per iteration ``t = 1..T``
after scoring the population (N evaluations) and updating the best ``P_best``:

    A = fc − t·fc/T  (fc = 2);  C = A·P_i;  B = 2·A²·rd  (rd ~ U(0, 1), one per individual)
    M = B·(P_best − P_i);  D = |C + M|
    k ~ U(0, 2π) per individual;  r = u·e^(k·v)  (u = v = 1)
    x = r cos k,  y = r sin k,  z = r k;  P_i = x·y·z·D + P_best, clipped to the box.

No greedy step. ``|x·y·z|`` reaches ~1e8 on ``k ∈ [0, 2π]``, so most moves land on the box edge —
consistent with Du et al.'s Table 2, where SOA's fx and fy sit exactly on the edge of the box.

``soa-code`` — the authors' distributed MATLAB code, which is structurally different (WOA-like),
per individual ``i`` and dimension ``j``:

    Fc = 2 − t·2/T;  A1 = 2·Fc·r1 − Fc;  ll = (Fc − 1)·r2 + 1
    D = Fc·x_ij + A1·(P_j − x_ij);  x_ij = D·e^ll·cos(2π·ll) + P_j, clipped at the next scoring.

Du et al. do not say which form they ran; Table 2's on-the-edge focal lengths point to ``soa``.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from .base import Optimizer, Run


class SOA(Optimizer):
    """The 2019 paper's SOA. fc: control frequency (2); u, v: spiral constants (1, 1)."""

    name = "soa"

    def __init__(self, fc: float = 2.0, u: float = 1.0, v: float = 1.0):
        self.fc = float(fc)
        self.u = float(u)
        self.v = float(v)

    def evaluations_per_iteration(self, population: int) -> int:
        return population

    def _search(self, run: Run) -> Iterator[None]:
        rng = run.rng
        N = run.population
        X = run.initial_population()
        for t in range(1, run.iterations + 1):
            X = run.clip(X)
            run.evaluate(X)
            best = run.best_x
            A = self.fc - t * self.fc / run.iterations
            B = 2.0 * A * A * rng.random((N, 1))
            D = np.abs(A * X + B * (best - X))
            k = rng.uniform(0.0, 2.0 * np.pi, (N, 1))
            r = self.u * np.exp(k * self.v)
            X = run.clip((r * np.cos(k)) * (r * np.sin(k)) * (r * k) * D + best)
            yield


class SOACode(Optimizer):
    """SOA as in the authors' distributed MATLAB code (see the module docstring)."""

    name = "soa-code"

    def evaluations_per_iteration(self, population: int) -> int:
        return population

    def _search(self, run: Run) -> Iterator[None]:
        rng = run.rng
        N, D = run.population, run.dim
        X = run.initial_population()
        for t in range(1, run.iterations + 1):
            X = run.clip(X)
            run.evaluate(X)
            leader = run.best_x
            Fc = 2.0 - t * 2.0 / run.iterations
            A1 = 2.0 * Fc * rng.random((N, D)) - Fc
            ll = (Fc - 1.0) * rng.random((N, D)) + 1.0
            dist = Fc * X + A1 * (leader - X)
            X = dist * np.exp(ll) * np.cos(2.0 * np.pi * ll) + leader
            yield
