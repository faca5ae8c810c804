"""ORSMA — SMA with optimal-neighbourhood perturbation (ONP) and opposition-based learning (OBL).

Du, Zhu, Wang, Yu, Guo (2022). Underwater Camera Calibration Method Based on Improved Slime Mold
Algorithm. Sustainability 14, 5752, Sections 3–5. No code was published; the paper is the
definition (restated in ``docs/algorithms.md``). SMA itself: :mod:`uwcalib.optim.sma`.

Iteration ``t`` (the order of Section 5: score, perturb the best, opposition, then move):

1. clip and score the population (N evaluations), as SMA;
2. **ONP** (Eq. 7–8) on the best-so-far ``X*``: with probability 0.5,
   ``X~ = X* + 0.5 · rand1 · X*`` is scored (1 evaluation) and replaces ``X*`` only if better
   (greedy); otherwise ``X~ = X*`` and nothing is scored;
3. **OBL** (Eq. 9–11, generalised OBL with dynamic bounds): with probability ``jumping_rate``
   (always at ``t = 1``, which is the paper's opposition at initialisation),
   ``X' = k (A + B) − X`` with ``A, B`` the per-dimension minimum and maximum of the current
   population and ``k ~ U(0, 1)``; coordinates leaving the box are re-drawn uniformly in it;
   ``X'`` is scored (N evaluations) and the best N of ``X ∪ X'`` form the population;
4. the SMA weights, best update and move, on that population.

At most ``2N + 1`` evaluations per iteration against SMA's N: "equal iterations" comparisons give
ORSMA about twice the budget, which is why ``max_evaluations`` exists.

Decisions (``docs/algorithms.md``), each an option:

- ``onp_rand="vector"`` — ``rand1`` drawn per dimension (``"scalar"``: one draw for all);
- ``obl_k="individual"`` — one ``k`` per opposite individual (``"dimension"``: per coordinate);
- ``jumping_rate=1.0`` — OBL every iteration, as Section 5.4 reads (Rahnamayan et al. 2008 used 0.3);
- ``onp`` / ``obl`` switch each operator, so ``sma+onp`` and ``sma+obl`` measure them one at a time.

Note: ONP's step ``0.5 · rand1 · X*`` is relative to ``X*`` itself and one-sided (0 to +50 % of each
coordinate), so, like SMA's ``vc · x``, it depends on where the origin of the search space is.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .base import Run
from .sma import SMA


class ORSMA(SMA):
    """SMA + ONP + OBL (Du et al. 2022). See the module docstring for every option."""

    name = "orsma"

    def __init__(
        self,
        z: float = 0.03,
        update: str = "synchronous",
        onp: bool = True,
        obl: bool = True,
        jumping_rate: float = 1.0,
        onp_rand: str = "vector",
        obl_k: str = "individual",
    ):
        super().__init__(z=z, update=update)
        if onp_rand not in ("vector", "scalar"):
            raise InputError(f"onp_rand {onp_rand!r}: 'vector' or 'scalar'")
        if obl_k not in ("individual", "dimension"):
            raise InputError(f"obl_k {obl_k!r}: 'individual' or 'dimension'")
        if not 0.0 <= jumping_rate <= 1.0:
            raise InputError(f"jumping_rate {jumping_rate!r} must be in [0, 1]")
        self.onp = bool(onp)
        self.obl = bool(obl)
        self.jumping_rate = float(jumping_rate)
        self.onp_rand = onp_rand
        self.obl_k = obl_k

    def evaluations_per_iteration(self, population: int) -> int:
        return population + (population if self.obl else 0) + (1 if self.onp else 0)

    def _after_scoring(self, run: Run, X, fitness, t):
        N, D = X.shape
        k_size = N if self.obl_k == "individual" else N * D
        # this iteration's ONP and OBL random numbers, one block in a fixed order:
        # rand2, rand1 (D), the jumping draw, k (N or N·D), the re-draws of out-of-box opposites (N·D)
        u = run.rng.random(D + 2 + k_size + N * D)
        if self.onp:
            rand1 = u[1 : D + 1] if self.onp_rand == "vector" else np.full(D, u[1])
            perturb_best(run, u[0], rand1)
        if self.obl and (t == 1 or u[D + 1] < self.jumping_rate):
            k = u[D + 2 : D + 2 + k_size].reshape(N, -1)
            fresh = run.to_box(u[D + 2 + k_size :].reshape(N, D))
            X, fitness = opposition_step(run, X, fitness, k, fresh)
        return X, fitness

    def _after_best(self, run: Run, best_f, best_x, t):
        # X* for the move is the best point ever scored, ONP's accepted perturbations included
        if run.best_f < best_f:
            return run.best_f, run.best_x.copy()
        return best_f, best_x


def perturb_best(run: Run, rand2: float, rand1: np.ndarray) -> None:
    """ONP, Eq. 7–8, on the best point scored so far: if ``rand2 < 0.5``, score
    ``X* + 0.5 · rand1 · X*`` (clipped to the box); ``run.evaluate`` keeps it only if better
    (Eq. 8's greedy choice). rand1: (D,)."""
    if rand2 < 0.5:
        candidate = run.clip(run.best_x + 0.5 * rand1 * run.best_x)
        run.evaluate(candidate[None, :])


def opposition_step(run: Run, X: np.ndarray, fitness: np.ndarray, k: np.ndarray, fresh: np.ndarray):
    """Generalised opposition with dynamic bounds (Eq. 11) and best-N-of-2N selection.

    X (N, D) scored population with ``fitness`` (N,); k (N, 1) or (N, D) ~ U(0, 1); fresh (N, D)
    uniform points of the box, used where an opposite falls outside it.
    Returns the selected (N, D) population and its fitness, best first.
    """
    low, high = X.min(axis=0), X.max(axis=0)  # A_j, B_j: the population's current extent
    opposite = k * (low + high) - X
    outside = (opposite < run.lb) | (opposite > run.ub)
    if outside.any():  # re-drawn uniformly in the static box
        opposite = np.where(outside, fresh, opposite)
    opposite_fitness = run.evaluate(opposite)
    pool_fitness = np.concatenate((fitness, opposite_fitness))
    keep = np.argsort(pool_fitness, kind="stable")[: X.shape[0]]
    return np.concatenate((X, opposite))[keep], pool_fitness[keep]


class SMAWithONP(ORSMA):
    """SMA + ONP only (the ablation ``sma+onp``)."""

    name = "sma+onp"

    def __init__(self, **options):
        options.setdefault("obl", False)
        super().__init__(**options)


class SMAWithOBL(ORSMA):
    """SMA + OBL only (the ablation ``sma+obl``)."""

    name = "sma+obl"

    def __init__(self, **options):
        options.setdefault("onp", False)
        super().__init__(**options)
