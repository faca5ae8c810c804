"""The runs of an experiment and their seeds.

An experiment crosses optimisers × budgets × coordinate systems × run indices. A *budget* is an
arm and a size: ``("iterations", T)`` — T iterations, the paper's protocol; ``("evaluations", T)``
— every optimiser gets the evaluations ORSMA spends in T iterations, ``(2N + 1)·T``, the equal-cost
comparison.

Seeds: one master seed; each run's seed is drawn from ``numpy.random.SeedSequence(master,
spawn_key=(optimizer, arm, T, run))`` (names hashed with CRC-32), so a run's seed depends on what
it is, not on the order or the process it runs in. The coordinate system is not in the key: the
same run index uses the same seed in ``raw``, ``unit`` and ``centred`` (paired comparisons).
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.errors import InputError
from ..calib.objective import METRICS
from ..optim import ALGORITHMS, make
from ..calib.search_space import BOUNDS_PRESETS, COORDINATES

ARMS = ("iterations", "evaluations")
BUDGETS = ("iterations", "evaluations", "both")
#: the optimiser whose evaluation count defines the equal-evaluations arm
REFERENCE_OPTIMIZER = "orsma"


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid. ``iterations`` / ``max_evaluations``: its budget (one may be None)."""

    optimizer: str
    arm: str
    budget: int
    run: int
    coordinates: str
    seed: int
    iterations: int | None
    max_evaluations: int | None

    @property
    def key(self) -> str:
        """Unique name of the run inside its experiment."""
        return f"{self.optimizer}|{self.arm}|{self.budget}|{self.coordinates}|{self.run}"


@dataclass(frozen=True)
class ExperimentConfig:
    """What defines an experiment's numbers (not how fast it runs: jobs and executor are not here)."""

    optimizers: tuple[str, ...] = ("pso", "soa", "sma", "orsma")
    iterations: tuple[int, ...] = (500, 1000)
    runs: int = 10
    population: int = 30
    metric: str = "mean"
    bounds: str = "paper"
    budget: str = "both"
    coordinates: tuple[str, ...] = ("raw",)
    seed: int = 0
    include_start: bool = False
    optimizer_options: dict = field(default_factory=dict)
    objective: str = "fixed"
    #: cross-validation folds per run (0: none): each run is repeated without each fold and scored
    #: on it, the ``held_out_rms`` column
    validate_folds: int = 0
    #: the lens model (``opencv5``: the paper's)
    model: str = "opencv5"

    def __post_init__(self) -> None:
        from ..models import MODELS

        if self.model not in MODELS:
            raise InputError(f"model {self.model!r}: choose one of {', '.join(MODELS)}", param="model")
        if self.bounds == "paper" and self.model != "opencv5":
            raise InputError(f"bounds paper: the paper's box is for opencv5 (--model {self.model}: --bounds tight)",
                             param="bounds")
        for name in self.optimizers:
            if name not in ALGORITHMS:
                raise InputError(f"optimizers {name!r}: choose from {', '.join(ALGORITHMS)}", param="optimizers")
        if not self.optimizers or len(set(self.optimizers)) != len(self.optimizers):
            raise InputError("optimizers: give one or more distinct optimisers", param="optimizers")
        if not self.iterations or any(int(t) < 1 for t in self.iterations) or len(set(self.iterations)) != len(self.iterations):
            raise InputError("iterations: give one or more distinct positive iteration counts", param="iterations")
        if int(self.runs) < 1:
            raise InputError(f"runs {self.runs}: must be at least 1", param="runs")
        if int(self.population) < 2:
            raise InputError(f"population {self.population}: must be at least 2", param="population")
        if self.metric not in METRICS:
            raise InputError(f"metric {self.metric!r}: choose one of {', '.join(METRICS)}", param="metric")
        if self.bounds not in BOUNDS_PRESETS:
            raise InputError(f"bounds {self.bounds!r}: choose one of {', '.join(BOUNDS_PRESETS)}", param="bounds")
        if self.budget not in BUDGETS:
            raise InputError(f"budget {self.budget!r}: choose one of {', '.join(BUDGETS)}", param="budget")
        for c in self.coordinates:
            if c not in COORDINATES:
                raise InputError(f"coordinates {c!r}: choose one of {', '.join(COORDINATES)} or all",
                                 param="coordinates")
        if self.objective not in ("fixed", "refit"):
            raise InputError(f"objective {self.objective!r}: choose fixed, refit or both", param="objective")
        if int(self.seed) < 0:
            raise InputError(f"seed {self.seed}: must be a non-negative integer", param="seed")

    @property
    def arms(self) -> tuple[str, ...]:
        return ARMS if self.budget == "both" else (self.budget,)

    def evaluations_for(self, iterations: int) -> int:
        """The equal-evaluations budget matching ``iterations`` of ORSMA: ``(2N + 1)·T``."""
        return make(REFERENCE_OPTIMIZER).evaluations_per_iteration(self.population) * int(iterations)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["optimizers"], d["iterations"], d["coordinates"] = list(self.optimizers), list(self.iterations), list(self.coordinates)
        if self.model == "opencv5":  # the paper's: manifests written before models existed stay valid
            d.pop("model")
        return d


def _crc(text: str) -> int:
    return zlib.crc32(text.encode())


def run_seed(master: int, optimizer: str, arm: str, budget: int, run: int) -> int:
    """The integer seed of one run (see the module docstring)."""
    sequence = np.random.SeedSequence(int(master), spawn_key=(_crc(optimizer), _crc(arm), int(budget), int(run)))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def run_specs(config: ExperimentConfig) -> list[RunSpec]:
    """Every run of the experiment, in a canonical order."""
    specs = []
    for coordinates in config.coordinates:
        for arm in config.arms:
            for budget in config.iterations:
                for optimizer in config.optimizers:
                    for run in range(config.runs):
                        iterations = int(budget) if arm == "iterations" else None
                        evaluations = config.evaluations_for(budget) if arm == "evaluations" else None
                        specs.append(RunSpec(
                            optimizer, arm, int(budget), run, coordinates,
                            run_seed(config.seed, optimizer, arm, budget, run), iterations, evaluations,
                        ))
    return specs
