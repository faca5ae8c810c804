"""The interface every optimiser shares, and the run bookkeeping they all rely on.

An optimiser minimises a *batch* objective ``f(X (P, D)) -> (P,)`` over a box ``[lb, ub]``. It
knows nothing about cameras. Its fixed hyper-parameters are constructor arguments; everything that
changes during a run lives inside :meth:`Optimizer._search`, a generator that yields once at the
end of every iteration. The driver (:meth:`Optimizer.minimize`) does the rest identically for all
algorithms:

- the budget: ``iterations`` and/or ``max_evaluations`` (whichever comes first). Each algorithm
  states an upper bound on the evaluations one iteration costs, so the number of iterations ``T``
  is fixed before the run starts (schedules such as SMA's ``a = atanh(1 − t/T)`` need it) and
  ``nfev`` never exceeds ``max_evaluations``;
- honest counting: every candidate passed to the objective counts (:attr:`Run.nfev`), whatever
  operator produced it;
- the best-so-far point and fitness over *every* candidate scored, and the per-iteration history
  of both the best-so-far fitness and the cumulative evaluations;
- the random stream: one ``numpy.random.Generator`` from the integer seed, used in a fixed order,
  so the same seed gives the same run bit for bit;
- a ``callback(state)`` after each iteration, which stops the run by returning ``True``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from ..core.errors import InputError

BatchObjective = Callable[[np.ndarray], np.ndarray]


@dataclass
class OptimizeResult:
    """What a run found and how.

    x:            (D,) best point ever scored; fun: its fitness.
    nfev:         candidates scored; nit: iterations completed.
    history:      (nit,) best-so-far fitness after each iteration (non-increasing).
    history_nfev: (nit,) cumulative evaluations after each iteration.
    seed:         the integer seed of the run's generator.
    stop_reason:  ``"iterations"``, ``"max_evaluations"`` or ``"callback"``.
    algorithm:    registered name; options: the hyper-parameters used.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    history: np.ndarray
    history_nfev: np.ndarray
    seed: int
    stop_reason: str
    algorithm: str
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class IterationState:
    """Passed to the callback after each iteration."""

    nit: int
    nfev: int
    best_x: np.ndarray
    best_f: float


class Run:
    """One run's problem, budget, random stream and bookkeeping (shared by all algorithms).

    lb, ub: (D,) box; population: N; iterations: T, the number of iterations this run will do.
    """

    def __init__(self, f: BatchObjective, lb, ub, population: int, iterations: int, seed: int, x0=None):
        self._f = f
        self.lb = lb
        self.ub = ub
        self.dim = lb.size
        self.population = population
        self.iterations = iterations
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._width = ub - lb
        self.x0 = None if x0 is None else np.clip(np.asarray(x0, dtype=float).ravel(), lb, ub)
        self.nfev = 0
        self.best_x = np.full(self.dim, np.nan)
        self.best_f = np.inf

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """Score candidates (P, D) → (P,), counting them and tracking the best ever seen.

        Non-finite fitness (NaN, overflow) is treated as ``inf``.
        """
        X = np.ascontiguousarray(X, dtype=float)
        fitness = np.asarray(self._f(X), dtype=float).reshape(-1)
        if fitness.shape != (X.shape[0],):
            raise ValueError(f"objective returned shape {fitness.shape} for {X.shape[0]} candidates")
        self.nfev += X.shape[0]
        i = int(fitness.argmin())
        if not np.isfinite(fitness[i]):  # NaN is what argmin finds first; inf is harmless
            fitness = np.where(np.isfinite(fitness), fitness, np.inf)
            i = int(fitness.argmin())
        if fitness[i] < self.best_f:
            self.best_f = float(fitness[i])
            self.best_x = X[i].copy()
        return fitness

    def uniform(self, n: int) -> np.ndarray:
        """(n, D) points drawn uniformly in the box."""
        return self.to_box(self.rng.random((n, self.dim)))

    def to_box(self, u: np.ndarray) -> np.ndarray:
        """Draws u ~ U(0, 1), shape (..., D), mapped uniformly into the box."""
        return self.lb + u * self._width

    def initial_population(self) -> np.ndarray:
        """(N, D) uniform in the box; the start ``x0``, when given, replaces row 0."""
        X = self.uniform(self.population)
        if self.x0 is not None:
            X[0] = self.x0
        return X

    def clip(self, X: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(X, self.lb), self.ub)


class Optimizer(ABC):
    """Base class: subclasses set :attr:`name` and implement :meth:`_search` and
    :meth:`evaluations_per_iteration`."""

    name: str = ""

    def options(self) -> dict:
        """The hyper-parameters, for provenance."""
        return {k: v for k, v in vars(self).items() if not k.startswith("_")}

    def initial_evaluations(self, population: int) -> int:
        """Evaluations spent before the first iteration (0 for every algorithm here)."""
        return 0

    @abstractmethod
    def evaluations_per_iteration(self, population: int) -> int:
        """An upper bound on the evaluations one iteration costs."""

    @abstractmethod
    def _search(self, run: Run) -> Iterator[None]:
        """Run ``run.iterations`` iterations, scoring through ``run.evaluate``; yield after each."""

    def minimize(
        self,
        f: BatchObjective,
        lb,
        ub,
        *,
        iterations: int | None = None,
        max_evaluations: int | None = None,
        population: int = 30,
        seed: int = 0,
        callback: Callable[[IterationState], bool | None] | None = None,
        x0=None,
    ) -> OptimizeResult:
        """Minimise ``f`` over ``[lb, ub]``.

        iterations / max_evaluations: the budget, whichever comes first (at least one).
        population: N (≥ 2 here; each algorithm may ask for more). seed: int for the run's
        generator. callback(state) → True stops the run. x0: (D,) a point placed in the initial
        population (row 0), e.g. a known starting solution; ``None`` for a purely random start.
        """
        lb = np.asarray(lb, dtype=float).ravel()
        ub = np.asarray(ub, dtype=float).ravel()
        if lb.shape != ub.shape or lb.size == 0:
            raise InputError(f"bounds: lb and ub must be non-empty and of equal length ({lb.size} vs {ub.size})")
        if np.any(lb >= ub):
            raise InputError("bounds: lb must be below ub in every dimension")
        population = _positive_int(population, "population", minimum=self.minimum_population)
        seed = _seed(seed)
        if iterations is None and max_evaluations is None:
            raise InputError("give iterations or max_evaluations (or both)")
        per_iteration = self.evaluations_per_iteration(population)
        first = self.initial_evaluations(population)
        limits = {}
        if iterations is not None:
            limits["iterations"] = _positive_int(iterations, "iterations")
        if max_evaluations is not None:
            max_evaluations = _positive_int(max_evaluations, "max_evaluations")
            limits["max_evaluations"] = (max_evaluations - first) // per_iteration
            if limits["max_evaluations"] < 1:
                raise InputError(
                    f"max_evaluations {max_evaluations}: {self.name} needs {first + per_iteration} "
                    f"for one iteration with population {population}"
                )
        budget_reason = min(limits, key=lambda k: (limits[k], k != "iterations"))
        n_iterations = limits[budget_reason]

        run = Run(f, lb, ub, population, n_iterations, seed, x0)
        history, history_nfev = [], []
        stop_reason = budget_reason
        search = self._search(run)
        for _ in search:
            history.append(run.best_f)
            history_nfev.append(run.nfev)
            if callback is not None and callback(IterationState(len(history), run.nfev, run.best_x.copy(), run.best_f)):
                stop_reason = "callback" if len(history) < n_iterations else budget_reason
                search.close()
                break
            if len(history) >= n_iterations:
                search.close()
                break
        return OptimizeResult(
            x=run.best_x.copy(),
            fun=float(run.best_f),
            nfev=run.nfev,
            nit=len(history),
            history=np.asarray(history),
            history_nfev=np.asarray(history_nfev, dtype=np.int64),
            seed=seed,
            stop_reason=stop_reason,
            algorithm=self.name,
            options=self.options(),
        )

    minimum_population: int = 2


def _positive_int(value, name: str, minimum: int = 1) -> int:
    try:
        ivalue = int(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} {value!r} is not an integer") from None
    if ivalue != value or ivalue < minimum:
        raise InputError(f"{name} {value!r}: must be an integer ≥ {minimum}")
    return ivalue


def _seed(seed) -> int:
    try:
        iseed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"seed {seed!r} is not an integer") from None
    if iseed != seed or iseed < 0:
        raise InputError(f"seed {seed!r}: must be a non-negative integer")
    return iseed
