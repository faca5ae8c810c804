"""Stereo and multi-camera rigs: calibration (:func:`calibrate_rig`), the :class:`Rig`,
triangulation with covariance, rig files (OpenCV's stereo nodes) and pairing image folders.

- :mod:`.calibrate` — the input, the per-camera starts, the joint adjustment;
- :mod:`.problem` — the joint least-squares problem (residuals, sparse analytic Jacobian);
- :mod:`.result` — the :class:`Rig`, its covariance and verdict;
- :mod:`.triangulate` — points from pixels in two or more cameras, with covariance;
- :mod:`.files` — YAML / JSON rig files; :mod:`.loading` reads them back (:func:`load_rig`);
- :mod:`.pairing` — captures from image folders (the number in the file names, or the order).
"""

from .calibrate import calibrate_rig
from .loading import load_rig
from .result import Rig

__all__ = ["Rig", "calibrate_rig", "load_rig"]
