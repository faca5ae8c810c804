"""Population-based optimisers over a box, knowing nothing about cameras.

Every optimiser minimises a batch objective ``f(X (P, D)) -> (P,)``; see :mod:`.base` for the
shared interface and budget rules. :data:`ALGORITHMS` maps the registered names to classes;
:func:`make` builds one with options, :func:`minimize` runs one.
"""

from __future__ import annotations

from .base import IterationState, Optimizer, OptimizeResult, Run
from .orsma import ORSMA, SMAWithOBL, SMAWithONP
from .pso import PSO, PSOLDW
from .sma import SMA
from .soa import SOA, SOACode
from ..core.errors import InputError

ALGORITHMS: dict[str, type[Optimizer]] = {
    cls.name: cls for cls in (SMA, ORSMA, SMAWithONP, SMAWithOBL, SOA, SOACode, PSO, PSOLDW)
}


def make(name: str, **options) -> Optimizer:
    """The optimiser registered as ``name``, with its hyper-parameters overridden by ``options``."""
    try:
        cls = ALGORITHMS[name]
    except KeyError:
        raise InputError(f"optimizer {name!r}: choose one of {', '.join(ALGORITHMS)}") from None
    try:
        return cls(**options)
    except TypeError as exc:  # an option the class does not take
        if "unexpected keyword argument" not in str(exc):
            raise
        option = str(exc).rsplit(" ", 1)[-1]
        raise InputError(f"optimizer {name}: unknown option {option} (its hyper-parameters: the docstring of "
                         f"{cls.__module__}.{cls.__name__})") from None


def minimize(name: str, f, lb, ub, *, options: dict | None = None, **budget) -> OptimizeResult:
    """``make(name, **options).minimize(f, lb, ub, **budget)``."""
    return make(name, **(options or {})).minimize(f, lb, ub, **budget)


__all__ = ["ALGORITHMS", "IterationState", "Optimizer", "OptimizeResult", "Run", "make", "minimize"]
