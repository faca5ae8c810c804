"""uwcalib — underwater camera calibration from checkerboard pictures.

Detect the corners (:func:`detect`), calibrate with Zhang's method, and refine the intrinsics and
distortion with a metaheuristic (:func:`calibrate`) — the method of Du, Zhu, Wang, Yu and Guo,
"Underwater Camera Calibration Method Based on Improved Slime Mold Algorithm", Sustainability
2022, 14, 5752.
"""

from __future__ import annotations

__version__ = "0.1.0"

import os as _os

# FFmpeg (inside OpenCV) reads its log level once, when it first opens a file: quiet, so that an
# unreadable video is uwcalib's one-line error, not FFmpeg's chatter (a user's own setting wins)
_os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

from .safety import drop_stale_kernel_caches, ensure_numba_cache

ensure_numba_cache()  # before any numba kernel is compiled (a read-only install)
drop_stale_kernel_caches()  # kernels compiled from sources that have changed since
from .camera import PARAM_NAMES, project, theta_from_opencv, theta_to_opencv
from .config import CalibrationConfig
from .models import MODEL_NAMES, MODELS, Camera, CameraModel, get_model
from .pipeline import OPTIMIZERS, CalibrationResult, calibrate
from .detection import detect
from .errors import InputError
from .objective import METRICS, ReprojectionObjective
from .observations import ImageRecord, Observations
from .rig import Rig, calibrate_rig

__all__ = [
    "METRICS", "MODELS", "MODEL_NAMES", "OPTIMIZERS", "PARAM_NAMES", "CalibrationConfig", "CalibrationResult",
    "Camera", "CameraModel", "get_model", "ImageRecord", "InputError",
    "Observations", "ReprojectionObjective", "Rig", "calibrate", "calibrate_rig", "detect", "project", "theta_from_opencv",
    "theta_to_opencv", "__version__",
]
