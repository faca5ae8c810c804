"""Every file an experiment writes, named in one place."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


def _file(name: str) -> property:
    """The path of ``name`` in the experiment's folder, as a property."""
    return property(lambda self: self.out / name, doc=f"``out / {name!r}``")


@dataclass(frozen=True)
class OutputPaths:
    """Paths inside an experiment's ``--out`` folder.

    Budget-specific files follow the paper's numbering for the first two iteration budgets
    (Tables 2–3, Figures 3–6: 500 and 1000 by default); further budgets reuse the second number
    with their own budget in the name. ``suffix`` (e.g. ``"_raw"``) separates coordinate systems
    when an experiment has several.
    """

    out: Path

    results_csv = _file("results.csv")
    histories = _file("histories.jsonl")
    manifest = _file("manifest.json")
    stats = _file("stats.md")
    claims = _file("claims.md")

    def table1(self, ext: str) -> Path:
        return self.out / f"table1_zhang.{ext}"

    def params_table(self, index: int, budget: int, ext: str) -> Path:
        number = 2 if index == 0 else 3
        return self.out / f"table{number}_params_{budget}.{ext}"

    def table4(self, ext: str) -> Path:
        return self.out / f"table4_reprojection.{ext}"

    def convergence_figure(self, index: int, budget: int, suffix: str = "") -> Path:
        number = 3 if index == 0 else 4
        return self.out / f"fig{number}_convergence_{budget}{suffix}.png"

    def truth_figure(self, suffix: str = "") -> Path:
        return self.out / f"fig7_ground_truth{suffix}.png"

    def runs_figure(self, index: int, budget: int, suffix: str = "") -> Path:
        number = 5 if index == 0 else 6
        return self.out / f"fig{number}_runs_{budget}{suffix}.png"
