"""uwcalib — underwater camera calibration from checkerboard pictures.

Detect the corners (:func:`detect`), calibrate with Zhang's method, and refine the intrinsics and
distortion with a metaheuristic (:func:`calibrate`) — the method of Du, Zhu, Wang, Yu and Guo,
"Underwater Camera Calibration Method Based on Improved Slime Mold Algorithm", Sustainability
2022, 14, 5752.
"""

from __future__ import annotations

from .core.version import __version__

import os as _os

# FFmpeg (inside OpenCV) reads its log level once, when it first opens a file: quiet, so that an
# unreadable video is uwcalib's one-line error, not FFmpeg's chatter (a user's own setting wins)
_os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

from . import _old_paths

_old_paths.install()  # uwcalib.pipeline, uwcalib.uncertainty ... answered by the modules at their new paths
from .core.kernel_cache import drop_stale_kernel_caches, ensure_numba_cache

ensure_numba_cache()  # before any numba kernel is compiled (a read-only install)
drop_stale_kernel_caches()  # kernels compiled from sources that have changed since
# The public names, imported on first use (PEP 562): ``import uwcalib`` and ``uwcalib --help`` stay
# free of numba, scipy.optimize and matplotlib (issue 21: --help took 1.4 s); ``uwcalib.calibrate``
# and ``from uwcalib import calibrate`` work as before.
_LAZY = {
    "PARAM_NAMES": "models.paper", "project": "models.paper", "theta_from_opencv": "models.paper", "theta_to_opencv": "models.paper",
    "CalibrationConfig": "calib.config",
    "MODEL_NAMES": "models", "MODELS": "models", "Camera": "models", "CameraModel": "models", "get_model": "models",
    "OPTIMIZERS": "calib.pipeline", "CalibrationResult": "calib.result", "calibrate": "calib.pipeline",
    "detect": "detection.observe",
    "InputError": "core.errors",
    "METRICS": "calib.objective", "ReprojectionObjective": "calib.objective",
    "ImageRecord": "core.observations", "Observations": "core.observations",
    "Rig": "rig", "calibrate_rig": "rig", "load": "rig.loading",
}


#: subpackages and old module paths read as attributes (``uwcalib.optim.minimize``, ``uwcalib.uncertainty``)
_SUBMODULES = {"core", "models", "optim", "detection", "calib", "outputs", "rig", "synth", "experiment", "cli",
               *_old_paths.OLD_PATHS}


def __getattr__(name: str):
    import importlib

    module = _LAZY.get(name)
    if module is None:
        if name in _SUBMODULES and "." not in name:
            value = importlib.import_module(f".{name}", __name__)
            globals()[name] = value
            return value
        raise AttributeError(f"module 'uwcalib' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "METRICS", "MODELS", "MODEL_NAMES", "OPTIMIZERS", "PARAM_NAMES", "CalibrationConfig", "CalibrationResult",
    "Camera", "CameraModel", "get_model", "ImageRecord", "InputError",
    "Observations", "ReprojectionObjective", "Rig", "calibrate", "calibrate_rig", "detect", "load", "project", "theta_from_opencv",
    "theta_to_opencv", "__version__",
]
