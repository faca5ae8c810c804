"""Scoring a calibration against ground truth (data sets made by ``uwcalib synth``).

- **parameter error** — relative focal error |f̂ − f|/f (%), principal-point error ‖ĉ − c‖ (px);
- **projection difference** — the RMS, over a dense grid of image directions (every 16 px), of the
  distance between where the true and the estimated camera put the same direction. Like mrcal's
  projection difference but without mrcal's fit of a compensating rotation, so a focal error
  counts in full;
- **held-out error** — the RMS reprojection error (OpenCV's `rms`) on held-out views of the same
  camera (``holdout/``), each view's pose re-solved by PnP with the estimated intrinsics.

With a flat port the images have no true pinhole camera: parameter errors and the projection
difference are then not defined (``None``), and the held-out error is the honest score.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .camera import theta_to_opencv
from .observations import Observations

GRID_STEP_PX = 16


def projection_difference(theta_true: np.ndarray, theta_est: np.ndarray, image_size) -> float:
    """RMS px distance between the true and estimated projections of a grid of directions."""
    from .camera import distort_normalised
    from .synth.rays import undistort_exact

    width, height = image_size
    u, v = np.meshgrid(np.arange(0, width, GRID_STEP_PX, dtype=float), np.arange(0, height, GRID_STEP_PX, dtype=float))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    K, dist = theta_to_opencv(theta_true)
    distorted = np.column_stack([(pixels[:, 0] - K[0, 2]) / K[0, 0], (pixels[:, 1] - K[1, 2]) / K[1, 1]])
    directions, ok = undistort_exact(distorted, dist)
    estimated = distort_normalised(np.asarray(theta_est, float), directions[ok])
    return float(np.sqrt(((estimated - pixels[ok]) ** 2).sum(axis=1).mean()))


def holdout_rms(theta_est: np.ndarray, holdout: Observations) -> float:
    """OpenCV-style RMS over all held-out corners, each view's pose by PnP with ``theta_est``."""
    import cv2

    K, dist = theta_to_opencv(theta_est)
    total, count = 0.0, 0
    for obj, img in zip(holdout.object_points, holdout.image_points):
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            return float("nan")
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
        projected, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        total += float(((projected.reshape(-1, 2) - img) ** 2).sum())
        count += len(img)
    return float(np.sqrt(total / count))


class GroundTruth:
    """The truth of a synthetic data set folder, and its held-out views (detected lazily)."""

    def __init__(self, folder, record: dict, pattern, square, detector: str = "auto", cache_dir=None):
        self.folder = Path(folder)
        self.record = record
        self.theta = np.asarray(record["camera"]["theta"], dtype=float)
        self.image_size = (int(record["camera"]["image_width"]), int(record["camera"]["image_height"]))
        self.pinhole_exact = bool(record.get("pinhole_model_exact", True))
        self._pattern, self._square, self._detector, self._cache = pattern, square, detector, cache_dir
        self._holdout: Observations | None = None

    @classmethod
    def of_folder(cls, folder, pattern, square, detector: str = "auto", cache_dir=None) -> "GroundTruth | None":
        from .synth.dataset import load_ground_truth

        if folder is None or not Path(folder).is_dir():
            return None
        record = load_ground_truth(folder)
        return None if record is None else cls(folder, record, pattern, square, detector, cache_dir)

    def holdout(self) -> Observations | None:
        from .detection import detect
        from .synth.dataset import HOLDOUT_DIR

        folder = self.folder / HOLDOUT_DIR
        if self._holdout is None and folder.is_dir() and any(folder.iterdir()):
            self._holdout = detect(folder, self._pattern, self._square, detector=self._detector,
                                   cache_dir=self._cache, quiet=True)
        return self._holdout

    def score(self, theta_est: np.ndarray) -> dict[str, float | None]:
        """Every ground-truth error of an estimated theta (9,) (None where undefined)."""
        theta_est = np.asarray(theta_est, dtype=float)
        out: dict[str, float | None] = {"fx_error_pct": None, "fy_error_pct": None, "pp_error_px": None,
                                        "projection_diff_px": None, "holdout_rms_px": None}
        if self.pinhole_exact:
            out["fx_error_pct"] = float(100 * abs(theta_est[0] - self.theta[0]) / self.theta[0])
            out["fy_error_pct"] = float(100 * abs(theta_est[1] - self.theta[1]) / self.theta[1])
            out["pp_error_px"] = float(np.hypot(*(theta_est[2:4] - self.theta[2:4])))
            out["projection_diff_px"] = projection_difference(self.theta, theta_est, self.image_size)
        holdout = self.holdout()
        if holdout is not None and holdout.n_views:
            out["holdout_rms_px"] = holdout_rms(theta_est, holdout)
        return out


GROUND_TRUTH_FIELDS = ("fx_error_pct", "fy_error_pct", "pp_error_px", "projection_diff_px", "holdout_rms_px")
GROUND_TRUTH_LABELS = {"fx_error_pct": "fx error %", "fy_error_pct": "fy error %", "pp_error_px": "pp error px",
                       "projection_diff_px": "projection diff px", "holdout_rms_px": "held-out rms px"}
