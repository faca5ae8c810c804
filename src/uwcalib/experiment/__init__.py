"""The paper's experiment as a grid of independent runs: configuration, seeds, execution, storage.

:mod:`.grid` defines the runs and their seeds; :mod:`.runner` executes them (local processes or a
Dask scheduler), appending each finished run to the store (:mod:`.store`) so an interrupted
experiment resumes where it stopped.
"""

from .grid import ExperimentConfig, RunSpec, run_specs
from .runner import CalibrationProblem, run_grid

__all__ = ["CalibrationProblem", "ExperimentConfig", "RunSpec", "run_grid", "run_specs"]
