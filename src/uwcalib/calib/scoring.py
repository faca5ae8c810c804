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

from ..models import Camera, OPENCV5, get_model
from ..core.observations import Observations

#: a synthetic set's ground truth (written by :mod:`uwcalib.synth.dataset`) and its hold-out views' folder
GROUND_TRUTH = "ground_truth.json"
HOLDOUT_DIR = "holdout"

GRID_STEP_PX = 16


def projection_difference(truth: Camera, estimate: Camera) -> float:
    """RMS px distance between the true and estimated projections of a grid of directions (the
    rays of the true camera's pixels, every 16 px); any two models."""
    width, height = truth.image_size
    u, v = np.meshgrid(np.arange(0, width, GRID_STEP_PX, dtype=float), np.arange(0, height, GRID_STEP_PX, dtype=float))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    _, directions = truth.unproject(pixels)
    ok = np.all(np.isfinite(directions), axis=1)
    estimated = estimate.project(directions[ok])
    err = ((estimated - pixels[ok]) ** 2).sum(axis=1)
    return float(np.sqrt(np.nanmean(err))) if np.isfinite(err).any() else float("nan")


def pnp_poses(camera: Camera, obs: Observations) -> tuple[np.ndarray, np.ndarray] | None:
    """Every view's pose with ``camera``'s intrinsics held: rvecs (V, 3), tvecs (V, 3), or None.

    Pinhole models: ``cv2.solvePnP`` + ``solvePnPRefineLM`` with OpenCV's own model. Others: PnP on
    the unprojected directions (within 80° of the axis; a housing's rays in water, their origins
    on the port neglected), then Gauss–Newton on the model's own reprojection error
    (:class:`uwcalib.pose_refit.RefitObjective`, 20 steps)."""
    import cv2

    model = camera.model
    rvecs, tvecs = [], []
    if model.opencv == "pinhole":
        K, dist = camera.to_opencv()
        for obj, img in zip(obs.object_points, obs.image_points):
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
            if not ok:
                return None
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
            rvecs.append(rvec.ravel())
            tvecs.append(tvec.ravel())
        return np.array(rvecs), np.array(tvecs)
    from .pose_refit import RefitObjective

    for obj, img in zip(obs.object_points, obs.image_points):
        _, directions = camera.unproject(img)  # a housing's: the rays in water, origins ignored for the start
        ok = np.isfinite(directions).all(axis=1) & (directions[:, 2] > 0.17)
        if ok.sum() < 4:
            return None
        normalised = directions[ok, :2] / directions[ok, 2:3]
        good, rvec, tvec = cv2.solvePnP(obj[ok], normalised, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not good:
            return None
        rvecs.append(rvec.ravel())
        tvecs.append(tvec.ravel())
    refit = RefitObjective(obs, np.array(rvecs), np.array(tvecs), "rms", steps=20, model=model)
    return refit.poses(camera.params)


def holdout_rms(camera, holdout: Observations) -> float:
    """OpenCV-style RMS over all held-out corners, each view's pose by :func:`pnp_poses` with
    ``camera``'s intrinsics (a :class:`~uwcalib.models.Camera`, or an opencv5 theta (9,))."""
    if not isinstance(camera, Camera):
        camera = Camera(OPENCV5, np.asarray(camera, float), holdout.image_size)
    poses = pnp_poses(camera, holdout)
    if poses is None:
        return float("nan")
    from .objective import ReprojectionObjective

    errors = ReprojectionObjective(holdout, *poses, metric="rms", model=camera.model)
    return errors.metrics(camera.params)["rms"]


#: the errors :meth:`GroundTruth.score` gives (None where undefined)
SCORES = ("fx_error_pct", "fy_error_pct", "pp_error_px", "projection_diff_px", "holdout_rms_px")


class GroundTruth:
    """The truth of a synthetic data set folder, and its held-out views (detected lazily)."""

    def __init__(self, folder, record: dict, pattern, square, detector: str = "auto", cache_dir=None, board=None):
        self.folder = Path(folder)
        self.record = record
        self.theta = np.asarray(record["camera"]["theta"], dtype=float)
        self.image_size = (int(record["camera"]["image_width"]), int(record["camera"]["image_height"]))
        self.camera = Camera(get_model(record["camera"].get("model", "opencv5")), self.theta, self.image_size)
        self.pinhole_exact = bool(record.get("pinhole_model_exact", True))
        behind = record.get("camera_behind_port")
        #: the exact camera of images rendered through a port (a housing model), or None
        self.housed = None if not behind else Camera(get_model(behind["model"]), behind["theta"], self.image_size)
        self._pattern, self._square, self._detector, self._cache = pattern, square, detector, cache_dir
        self._board = board
        self._holdout: Observations | None = None
        self._holdout_allowed = True

    @classmethod
    def of_video(cls, video) -> "GroundTruth | None":
        """The truth of a video made by ``synth --video`` (``<video>.json`` beside it, with its
        camera and per-frame truth), or None when there is none. No held-out views: the errors
        against the camera only."""
        import json

        from ..core.errors import InputError

        path = Path(video).with_suffix(".json")
        if not path.is_file():
            return None
        try:
            record = _truth_json(path, lambda d: isinstance(d, dict) and "frames" in d and "camera" in d)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            raise InputError(f"{path}: not a valid ground-truth file") from None
        if not (isinstance(record, dict) and "frames" in record and "camera" in record):
            return None  # some other JSON beside the video
        truth = cls(path.parent, record, None, None)
        truth._holdout_allowed = False
        return truth

    @classmethod
    def of_folder(cls, folder, pattern, square, detector: str = "auto", cache_dir=None,
                  board=None) -> "GroundTruth | None":
        if folder is None or not Path(folder).is_dir():
            return None
        record = load_ground_truth(folder)
        return None if record is None else cls(folder, record, pattern, square, detector, cache_dir, board)

    def holdout(self) -> Observations | None:
        from ..detection.observe import detect

        folder = self.folder / HOLDOUT_DIR
        if self._holdout is None and self._holdout_allowed and folder.is_dir() and any(folder.iterdir()):
            self._holdout = detect(folder, self._pattern, self._square, board=self._board, detector=self._detector,
                                   cache_dir=self._cache, quiet=True, board_check="off")
        return self._holdout

    def score(self, estimate) -> dict[str, float | None]:
        """Every ground-truth error of an estimated camera (a :class:`~uwcalib.models.Camera`, or
        an opencv5 theta (9,)); None where undefined. The focal and principal-point errors need
        the same model as the truth; the projection difference and held-out error do not."""
        if not isinstance(estimate, Camera):
            estimate = Camera(OPENCV5, np.asarray(estimate, float), self.image_size)
        est = estimate.params
        out: dict[str, float | None] = dict.fromkeys(SCORES)
        truth = self.housed if (self.housed is not None and estimate.model.name == self.housed.model.name) else None
        if truth is not None:  # a housing calibrated on images rendered through the same kind of port
            out["fx_error_pct"] = float(100 * abs(est[0] - truth.params[0]) / truth.params[0])
            out["fy_error_pct"] = float(100 * abs(est[1] - truth.params[1]) / truth.params[1])
            out["pp_error_px"] = float(np.hypot(*(est[2:4] - truth.params[2:4])))
        elif self.pinhole_exact:
            if estimate.model.name == self.camera.model.name:
                out["fx_error_pct"] = float(100 * abs(est[0] - self.theta[0]) / self.theta[0])
                out["fy_error_pct"] = float(100 * abs(est[1] - self.theta[1]) / self.theta[1])
                out["pp_error_px"] = float(np.hypot(*(est[2:4] - self.theta[2:4])))
            out["projection_diff_px"] = projection_difference(self.camera, estimate)
        holdout = self.holdout()
        if holdout is not None and holdout.n_views:
            out["holdout_rms_px"] = holdout_rms(estimate, holdout)
        return out


GROUND_TRUTH_FIELDS = ("fx_error_pct", "fy_error_pct", "pp_error_px", "projection_diff_px", "holdout_rms_px")
GROUND_TRUTH_LABELS = {"fx_error_pct": "fx error %", "fy_error_pct": "fy error %", "pp_error_px": "pp error px",
                       "projection_diff_px": "projection diff px", "holdout_rms_px": "held-out rms px"}


def load_ground_truth(folder) -> dict | None:
    """The ground truth of a folder made by ``synth`` (or ``None``). A ``ground_truth.json`` that
    is not one — a JSON without synth's ``uwcalib_version`` and ``camera`` nodes, a user's own
    file of that name — is no ground truth: ignored, the folder calibrated as any other."""
    import json

    path = Path(folder) / GROUND_TRUTH
    if not path.is_file():
        return None
    try:
        data = _truth_json(path, _is_synth_truth)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return None  # not JSON: not synth's
    return data if _is_synth_truth(data) else None


def _is_synth_truth(data) -> bool:
    return isinstance(data, dict) and "uwcalib_version" in data and "camera" in data


def _truth_json(path: Path, ours):
    """The JSON of ``path`` (JSON's errors raised); where ``ours(data)`` (synth wrote it) a key
    given twice is an InputError naming it — a user's own JSON of the same name is left to be
    ignored."""
    import json

    from ..core.files import plain_json

    text = path.read_text()
    data = json.loads(text)
    if ours(data):
        plain_json(text, str(path), "a ground-truth file")
    return data
