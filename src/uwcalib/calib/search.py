"""Stage 2 of :func:`uwcalib.calibrate`: a metaheuristic of :mod:`uwcalib.optim` over the free
parameters, in the search space's coordinates."""

from __future__ import annotations

import numpy as np

from .. import optim
from .search_space import SearchSpace


def run_search(fitness, start, free, lb, ub, config, optimizer: str, callback=None):
    """Stage 2: the metaheuristic ``optimizer`` over the free parameters in the box (lb, ub), in
    ``config.coordinates``, scoring whole populations with ``fitness(params (P, D)) -> (P,)``;
    → (the best full parameter vector (D,), the optimiser's result)."""
    space = SearchSpace(lb[free], ub[free], start[free], config.coordinates)

    def physical(Z):  # search coordinates (P, D_free) → full parameter vectors (P, D)
        X = np.broadcast_to(start, (np.atleast_2d(Z).shape[0], start.size)).copy()
        X[:, free] = space.to_physical(np.atleast_2d(Z))
        return X

    solver = optim.make(optimizer, **dict(config.optimizer_options))
    run = solver.minimize(
        lambda Z: fitness(physical(Z)), space.search_lb, space.search_ub,
        iterations=config.iterations, max_evaluations=config.max_evaluations, population=config.population,
        seed=config.seed, callback=callback, x0=space.to_search(space.start) if config.include_start else None,
    )
    return physical(run.x)[0], run
