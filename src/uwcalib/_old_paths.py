"""Old import paths, kept for users' scripts and for code written before the layers.

Up to version 0.1 most modules sat flat in ``uwcalib/`` (``uwcalib.pipeline``, ``uwcalib.uncertainty``,
``uwcalib.calibfile`` ...); they now live in their layer (docs/architecture.md). ``import
uwcalib.uncertainty`` still works: this finder answers the old names with the module at its new
path (the same module object, so ``uwcalib.uncertainty is uwcalib.calib.uncertainty``). No file
sits at an old path, so git follows the moved files. uwcalib's own code uses the new paths
(tests/test_layers.py checks it). ``uwcalib.detection`` is a package now; its ``__init__``
forwards the old module's names.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

#: old module (under ``uwcalib.``) -> its module now
OLD_PATHS: dict[str, str] = {
    "errors": "core.errors",
    "geometry": "core.geometry",
    "observations": "core.observations",
    "targets": "core.targets",
    "safety": "core.safety",
    "camera": "models.paper",
    "charuco": "detection.charuco",
    "corners": "detection.corners",
    "board_size": "detection.board_size",
    "frames": "detection.frames",
    "config": "calib.config",
    "objective": "calib.objective",
    "search_space": "calib.search_space",
    "pipeline": "calib.pipeline",
    "refine": "calib.refine",
    "pose_refit": "calib.pose_refit",
    "zhang": "calib.zhang",
    "diagnostics": "calib.diagnostics",
    "verdict": "calib.verdict",
    "uncertainty": "calib.uncertainty",
    "scoring": "calib.scoring",
    "refraction": "calib.housings",
    "calibfile": "outputs.calibfile",
    "undistort": "outputs.undistort",
    "difference": "outputs.difference",
    "advise": "outputs.advise",
    "report.calibration": "outputs.html_report",
    "report.quality": "outputs.quality_figures",
    "report": "experiment.report",
    "report.data": "experiment.report.data",
    "report.paths": "experiment.report.paths",
    "report.tables": "experiment.report.tables",
    "report.stats": "experiment.report.stats",
    "report.claims": "experiment.report.claims",
    "report.figures": "experiment.report.figures",
    "reproduce": "experiment.reproduce",
    "compare": "experiment.demo",
}


class _OldPathFinder:
    """A meta-path finder and its loader (the import protocol's methods; importlib.abc's base
    classes would import importlib.resources: 0.13 s of every start)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname.startswith("uwcalib.") and fullname[len("uwcalib."):] in OLD_PATHS:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        module = importlib.import_module("uwcalib." + OLD_PATHS[spec.name[len("uwcalib."):]])
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module):
        # the import system has just set the alias's spec on the real module: put the real one back
        module.__spec__ = module.__spec__.loader_state


def install() -> None:
    """Answer the old names (first on ``sys.meta_path``: a stale folder at an old path, left
    by an older install, must not win as a namespace package)."""
    if not any(isinstance(f, _OldPathFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _OldPathFinder())
