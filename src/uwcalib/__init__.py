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
from .core.safety import drop_stale_kernel_caches, ensure_numba_cache

ensure_numba_cache()  # before any numba kernel is compiled (a read-only install)
drop_stale_kernel_caches()  # kernels compiled from sources that have changed since
from .models.paper import PARAM_NAMES, project, theta_from_opencv, theta_to_opencv
from .calib.config import CalibrationConfig
from .models import MODEL_NAMES, MODELS, Camera, CameraModel, get_model
from .calib.pipeline import OPTIMIZERS, calibrate
from .calib.result import CalibrationResult
from .detection.observe import detect
from .core.errors import InputError
from .calib.objective import METRICS, ReprojectionObjective
from .core.observations import ImageRecord, Observations
from .outputs import calibfile as _calibfile  # installs CalibrationResult.save's writer
from .rig import Rig, calibrate_rig

__all__ = [
    "METRICS", "MODELS", "MODEL_NAMES", "OPTIMIZERS", "PARAM_NAMES", "CalibrationConfig", "CalibrationResult",
    "Camera", "CameraModel", "get_model", "ImageRecord", "InputError",
    "Observations", "ReprojectionObjective", "Rig", "calibrate", "calibrate_rig", "detect", "project", "theta_from_opencv",
    "theta_to_opencv", "__version__",
]
