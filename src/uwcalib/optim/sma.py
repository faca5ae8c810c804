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
- The degenerate population: ``bF == wF`` gives a log term of 0 (``W = 1``) thanks to ``eps``; a
  population with infinite fitness (a candidate that overflows) would give ``inf/inf`` → NaN,
  so infinite members get a log term of 0 and the finite ones are weighed among themselves.
- The restart draws each coordinate independently, uniformly in the box.

Known property: ``vc · x`` shrinks coordinates toward 0, so SMA is biased toward the origin of the
space it runs in (see :mod:`uwcalib.search_space`).
"""

from __future__ import annotations

import functools
import math
from typing import Iterator

import numpy as np

from ..core.errors import InputError
from .base import Optimizer, Run

_EPS = np.finfo(float).eps  # MATLAB's eps


class SMA(Optimizer):
    """SMA as in ``SMA.m``. z: restart probability (0.03 in the source)."""

    name = "sma"

    def __init__(self, z: float = 0.03, update: str = "synchronous"):
        if update not in ("synchronous", "sequential"):
            raise InputError(f"update {update!r}: 'synchronous' or 'sequential'")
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
            # this iteration's random numbers, in one fixed order:
            # the weights' r, vb, vc, the branch r (each (N, D)); A, B; the restart draw (N,)
            u = rng.random((4, N, D))
            A, B = rng.integers(0, N, (2, N, D))  # with replacement, per individual and dimension
            restart = rng.random(N) < self.z
            W = sma_weights(fitness, order, bF, wF, u[0])
            if bF < best_f:
                best_f, best_x = float(bF), X[order[0]].copy()
            best_f, best_x = self._after_best(run, best_f, best_x, t)
            a = math.atanh(1.0 - t / run.iterations)
            b = 1.0 - t / run.iterations
            X = self._move(run, X, fitness, W, best_x, best_f, a, b, u[1:], A, B, restart)
            yield

    def _after_best(self, run: Run, best_f: float, best_x: np.ndarray, t: int):
        return best_f, best_x

    def _move(self, run: Run, X, fitness, W, best_x, best_f, a, b, u, A, B, restart) -> np.ndarray:
        """Eq. 6. u: (3, N, D) uniforms for vb, vc and the branch; A, B (N, D) indices; restart (N,)."""
        D = X.shape[1]
        p = np.tanh(np.abs(fitness - best_f))[:, None]  # (N, 1)
        vb = (2.0 * a) * u[0] - a  # U(-a, a)
        vc = (2.0 * b) * u[1] - b  # U(-b, b)
        r = u[2]
        n_fresh = int(np.count_nonzero(restart))
        fresh = run.uniform(n_fresh) if n_fresh else None
        cols = np.arange(D)
        if self.update == "synchronous":
            new = np.where(r < p, best_x + vb * (W * X[A, cols] - X[B, cols]), vc * X)
            if n_fresh:
                new[restart] = fresh
            return new
        new = X.copy()
        for i, k in zip(np.flatnonzero(restart), range(n_fresh)):
            new[i] = fresh[k]
        for i in np.flatnonzero(~restart):
            explore = best_x + vb[i] * (W[i] * new[A[i], cols] - new[B[i], cols])
            new[i] = np.where(r[i] < p[i], explore, vc[i] * new[i])
        return new


def sma_weights(fitness: np.ndarray, order: np.ndarray, bF: float, wF: float, r: np.ndarray) -> np.ndarray:
    """SMA's weights W (N, D) (Eq. 2 of Du et al.; ``SMA.m``), with the NaN of a degenerate
    population guarded (log term 0). fitness (N,), order: argsort of fitness, r (N, D) ~ U(0, 1)."""
    if np.isfinite(wF):
        ratio = (bF - fitness) / (bF - wF - _EPS)  # in [0, 1): the denominator is ≤ −eps
    else:  # infinite fitness in the population: finite members by their rank among the finite
        finite = np.isfinite(fitness)
        worst_finite = fitness[finite].max() if finite.any() else bF
        with np.errstate(invalid="ignore"):
            ratio = np.where(finite, (bF - fitness) / (bF - worst_finite - _EPS), 0.0)
        ratio = np.where(np.isfinite(ratio), ratio, 0.0)
    n = fitness.shape[0]
    signed_log = np.empty(n)
    signed_log[order] = np.log10(ratio[order] + 1.0) * _half_signs(n)  # + better half, − the rest
    return 1.0 + r * signed_log[:, None]


@functools.lru_cache(maxsize=64)
def _half_signs(n: int) -> np.ndarray:
    """(n,) +1 for ranks 1..⌊n/2⌋, −1 for the rest (read-only)."""
    signs = np.where(np.arange(n) < n // 2, 1.0, -1.0)
    signs.flags.writeable = False
    return signs
