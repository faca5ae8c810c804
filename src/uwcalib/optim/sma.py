"""Slime mould algorithm (SMA).

Li, S., Chen, H., Wang, M., Heidari, A. A., Mirjalili, S. (2020). Slime mould algorithm: a new
method for stochastic optimization. Future Generation Computer Systems 111, 300–323. Defined here
as the authors' MATLAB demo ``SMA.m`` does (restated in ``docs/algorithms.md``); the paper being
reproduced (Du et al. 2022) gives the same update as its Eq. 1–6.

Iteration ``t = 1..T``:

1. clip the population to the box and score it (N evaluations);
2. sort; ``bF``, ``wF`` = best and worst fitness of the current population;
3. weights (Eq. 2 of Du et al.), a fresh ``r ~ U(0, 1)`` per individual and dimension:
   ``W = 1 ± r · log10((bF − f_i) / (bF − wF − eps) + 1)``, ``+`` for the better half
   (ranks 1..⌊N/2⌋), ``−`` for the rest;
4. best-so-far ``DF``, ``Xb`` updated from ``bF``;
5. ``a = atanh(1 − t/T)``, ``b = 1 − t/T``;
6. move (Eq. 6): with probability ``z`` an individual is re-drawn uniformly in the box; otherwise
   ``p = tanh|f_i − DF|``, ``vb ~ U(−a, a)^D``, ``vc ~ U(−b, b)^D`` and, per dimension, a fresh
   ``r`` and indices ``A, B`` drawn with replacement:
   ``x_ij = Xb_j + vb_j (W_ij x_Aj − x_Bj)`` if ``r < p``, else ``x_ij = vc_j x_ij``.

No greedy selection; the last move of the run is never scored. N evaluations per iteration.

Decisions (``docs/algorithms.md``):

- ``update="synchronous"`` — every row moves from the population as it was before the move
  (vectorised). ``SMA.m`` updates rows in place, so a later row may read an earlier row's new
  position; that sequential form is available as ``update="sequential"`` (a Python loop over
  individuals, for checking only).
- The degenerate population (``bF == wF``, or infinite fitness) would give ``0/0`` → NaN in the
  weights; there the log term is taken as 0 (``W = 1``).
- The restart draws each coordinate independently, uniformly in the box.

Known property: ``vc · x`` shrinks coordinates toward 0, so SMA is biased toward the origin of the
space it runs in (see :mod:`uwcalib.search_space`).
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from .base import Optimizer, Run

_EPS = np.finfo(float).eps  # MATLAB's eps


class SMA(Optimizer):
    """SMA as in ``SMA.m``. z: restart probability (0.03 in the source)."""

    name = "sma"

    def __init__(self, z: float = 0.03, update: str = "synchronous"):
        if update not in ("synchronous", "sequential"):
            raise ValueError(f"update {update!r}: 'synchronous' or 'sequential'")
        self.z = float(z)
        self.update = update

    def evaluations_per_iteration(self, population: int) -> int:
        return population

    # hook for ORSMA: called after the population is scored, before the weights
    def _after_scoring(self, run: Run, X: np.ndarray, fitness: np.ndarray, t: int):
        return X, fitness

    def _search(self, run: Run) -> Iterator[None]:
        rng = run.rng
        N, D = run.population, run.dim
        X = run.initial_population()
        best_f, best_x = np.inf, np.full(D, np.nan)  # DF, Xb: best of the populations, SMA.m's
        for t in range(1, run.iterations + 1):
            X = run.clip(X)
            fitness = run.evaluate(X)
            X, fitness = self._after_scoring(run, X, fitness, t)
            order = np.argsort(fitness, kind="stable")
            bF, wF = fitness[order[0]], fitness[order[-1]]
            W = sma_weights(fitness, order, bF, wF, rng.random((N, D)))
            if bF < best_f:
                best_f, best_x = float(bF), X[order[0]].copy()
            best_f, best_x = self._after_best(run, best_f, best_x, t)
            a = np.arctanh(1.0 - t / run.iterations)
            b = 1.0 - t / run.iterations
            X = self._move(run, X, fitness, W, best_x, best_f, a, b)
            yield

    def _after_best(self, run: Run, best_f: float, best_x: np.ndarray, t: int):
        return best_f, best_x

    def _move(self, run: Run, X, fitness, W, best_x, best_f, a, b) -> np.ndarray:
        """Eq. 6; the random draws are made in one fixed order for both update modes."""
        rng = run.rng
        N, D = X.shape
        restart = rng.random(N) < self.z
        p = np.tanh(np.abs(fitness - best_f))  # (N,)
        vb = rng.uniform(-a, a, (N, D))
        vc = rng.uniform(-b, b, (N, D))
        r = rng.random((N, D))
        A = rng.integers(0, N, (N, D))
        B = rng.integers(0, N, (N, D))
        fresh = run.uniform(N)
        cols = np.arange(D)
        if self.update == "synchronous":
            explore = best_x + vb * (W * X[A, cols] - X[B, cols])
            new = np.where(r < p[:, None], explore, vc * X)
            new[restart] = fresh[restart]
            return new
        new = X.copy()
        for i in range(N):
            if restart[i]:
                new[i] = fresh[i]
                continue
            explore = best_x + vb[i] * (W[i] * new[A[i], cols] - new[B[i], cols])
            new[i] = np.where(r[i] < p[i], explore, vc[i] * new[i])
        return new


def sma_weights(fitness: np.ndarray, order: np.ndarray, bF: float, wF: float, r: np.ndarray) -> np.ndarray:
    """SMA's weights W (N, D) (Eq. 2 of Du et al.; ``SMA.m``), with the NaN of a degenerate
    population guarded (log term 0). fitness (N,), order: argsort of fitness, r (N, D) ~ U(0, 1)."""
    S = bF - wF - _EPS
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ratio = (bF - fitness) / S
    ratio = np.where(np.isfinite(ratio) & (ratio >= 0), ratio, 0.0)
    log_term = np.log10(ratio + 1.0)[:, None]  # (N, 1)
    sign = np.full(fitness.shape[0], -1.0)
    sign[order[: fitness.shape[0] // 2]] = 1.0
    return 1.0 + sign[:, None] * r * log_term
