"""An experiment's results in memory, with the groupings every report uses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..grid import ExperimentConfig


@dataclass
class ExperimentResults:
    """rows: one dict per run (the columns of ``results.csv``), in canonical order; histories by key.

    zhang_theta (9,), zhang_errors: every metric of Zhang's solution. reference_theta (9,),
    reference_errors: the fixed-pose least-squares optimum of the fitness (the reference line).
    """

    config: ExperimentConfig
    rows: list[dict]
    histories: dict[str, dict]
    zhang_theta: np.ndarray
    zhang_errors: dict[str, float]
    reference_theta: np.ndarray
    reference_errors: dict[str, float]
    dataset: str
    #: ground-truth errors (:mod:`uwcalib.scoring`) by run key, and Zhang's; None without truth
    truth: dict[str, dict] | None = None
    truth_zhang: dict | None = None

    @property
    def metric(self) -> str:
        return self.config.metric

    def group(self, coordinates: str, arm: str, budget: int, optimizer: str) -> list[dict]:
        """The runs of one cell, by run index."""
        rows = [r for r in self.rows if r["coordinates"] == coordinates and r["arm"] == arm
                and r["budget"] == budget and r["optimizer"] == optimizer]
        return sorted(rows, key=lambda r: r["run"])

    def values(self, coordinates: str, arm: str, budget: int, optimizer: str, column: str | None = None) -> np.ndarray:
        column = column or f"error_{self.metric}"
        return np.array([r[column] for r in self.group(coordinates, arm, budget, optimizer)])

    @property
    def param_names(self) -> tuple[str, ...]:
        from ...models import get_model

        return get_model(self.config.model).param_names

    def theta(self, row: dict) -> np.ndarray:
        return np.array([row[n] for n in self.param_names])

    @staticmethod
    def median_row(rows: list[dict], column: str) -> dict:
        """The run at the median rank (the lower middle for an even count): a real run."""
        ranked = sorted(rows, key=lambda r: (r[column], r["run"]))
        return ranked[(len(ranked) - 1) // 2]

    @staticmethod
    def best_row(rows: list[dict], column: str) -> dict:
        return min(rows, key=lambda r: (r[column], r["run"]))

    @property
    def primary_arm(self) -> str:
        """The arm tables 2–3, figures and claims use: equal iterations (the paper's) when run."""
        return "iterations" if "iterations" in self.config.arms else "evaluations"

    @property
    def coordinate_suffixes(self) -> dict[str, str]:
        """'' for a single coordinate system, else '_raw', '_unit', ..."""
        coords = self.config.coordinates
        return {c: ("" if len(coords) == 1 else f"_{c}") for c in coords}
