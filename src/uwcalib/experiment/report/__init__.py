"""Reporting an experiment: tables (:mod:`.tables`), statistics (:mod:`.stats`), the paper's claims
checked (:mod:`.claims`) and figures (:mod:`.figures`); every output path comes from
:mod:`.paths`. Each output file is produced by one function."""

from .data import ExperimentResults
from .paths import OutputPaths

__all__ = ["ExperimentResults", "OutputPaths"]
