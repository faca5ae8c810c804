"""The reprojection-error objective over camera parameters, batched over a population.

Paper Eq. 12 / Eq. 19 (Du et al. 2022): the error between the detected corners ``p_ij`` and their
projections ``p̂(theta, R_i, T_i, P_j)``. As in the paper's implementation, each view's pose
``(R_i, T_i)`` is held fixed (at Zhang's solution), so a candidate is only the lens parameters.
The board points are therefore transformed into each camera frame once, at construction (and
scaled to a representative of their ray, :meth:`~uwcalib.models.CameraModel.normalise`);
scoring a candidate is then the lens model and a distance per corner. Any lens model of
:mod:`uwcalib.models` (``model=``; ``opencv5``, the paper's, by default).

Metrics (``metric=``), with ``e_ij = p_ij − p̂_ij`` in pixels and ``N`` corners in all:

- ``sum``      — Σ_ij ‖e_ij‖, Eq. 19 as printed;
- ``mean``     — Σ_ij ‖e_ij‖ / N, the mean corner distance (the default fitness);
- ``rms``      — √(Σ_ij ‖e_ij‖² / N), the figure ``cv2.calibrateCamera`` returns;
- ``tutorial`` — (1/V) Σ_i √(Σ_j ‖e_ij‖²) / N_i, the figure OpenCV's calibration tutorial prints
  (``cv2.norm(.., NORM_L2) / len``, averaged over the V views) and many papers report.

The kernel (:mod:`uwcalib.models.kernels`) is compiled with numba: one pass over the corners per
candidate, no temporaries; candidates spread over the cores only when the work is large enough to
pay for it. Each candidate's figure is computed independently, so the result does not depend on
the number of threads. It uses fast-math reassociation (the sums may differ from the plain-numpy
reference, :func:`report_metrics`, in the last bits — tested to 1e-12) but not the no-NaN/no-inf
assumptions, so a diverging candidate scores ``inf``.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..core.geometry import views_to_camera_frame
from ..models import OPENCV5, get_model
from ..models._common import pick
from ..models.kernels import score_kernels
from ..core.observations import Observations

METRICS = ("sum", "mean", "rms", "tutorial")
_METRIC_CODE = {name: i for i, name in enumerate(METRICS)}


def check_metric(metric: str) -> str:
    if metric not in _METRIC_CODE:
        raise InputError(f"metric {metric!r}: choose one of {', '.join(METRICS)}")
    return metric


def metric_code(metric: str) -> int:
    return _METRIC_CODE[check_metric(metric)]


class ReprojectionObjective:
    """``f(params (P, D)) -> (P,)``: reprojection error of every corner, poses fixed.

    obs:          the detected corners.
    rvecs, tvecs: (n_views, 3) board → camera poses (Zhang's).
    metric:       one of :data:`METRICS` (see the module docstring).
    model:        the lens model (a name or :class:`~uwcalib.models.CameraModel`).

    Calling it counts the candidates scored in :attr:`nfev`. Non-finite errors (a candidate that
    overflows, or a corner outside the model's domain) score ``inf``.
    """

    def __init__(self, obs: Observations, rvecs: np.ndarray, tvecs: np.ndarray, metric: str = "mean",
                 model=OPENCV5):
        self.metric = check_metric(metric)
        self.model = get_model(model)
        rvecs = np.asarray(rvecs, dtype=float).reshape(-1, 3)
        tvecs = np.asarray(tvecs, dtype=float).reshape(-1, 3)
        if len(rvecs) != obs.n_views or len(tvecs) != obs.n_views:
            raise ValueError(f"{obs.n_views} views but {len(rvecs)} rvecs and {len(tvecs)} tvecs")
        #: (M, 3) every corner's ray in the camera frame, views concatenated
        self.points = np.ascontiguousarray(
            self.model.normalise(views_to_camera_frame(obs.object_points, rvecs, tvecs)))
        #: (M, 2) detected pixels
        self.observed = np.ascontiguousarray(np.concatenate(obs.image_points))
        # the kernel's layout: each coordinate contiguous (its loop vectorises)
        self._columns = tuple(np.ascontiguousarray(self.points[:, i]) for i in range(3)) + tuple(
            np.ascontiguousarray(self.observed[:, i]) for i in range(2))
        self.points_per_view = np.array([len(p) for p in obs.image_points], dtype=np.int64)
        #: (V + 1,) offset of each view's first corner in ``points`` / ``observed``
        self.view_start = np.concatenate([[0], np.cumsum(self.points_per_view)]).astype(np.int64)
        self.view_of_point = np.repeat(np.arange(obs.n_views, dtype=np.int64), self.points_per_view)
        self.n_views = obs.n_views
        self.n_points = int(self.points_per_view.sum())
        self.nfev = 0

    @property
    def xy(self) -> np.ndarray:
        """(M, 2) normalised coordinates X/Z, Y/Z (pinhole models)."""
        return self.points[:, :2] / self.points[:, 2:3]

    def __call__(self, params: np.ndarray) -> np.ndarray:
        return self.evaluate(params, self.metric)

    def evaluate(self, params: np.ndarray, metric: str) -> np.ndarray:
        """Score (P, D) candidates (or one (D,), returning a float) under ``metric``."""
        params = np.asarray(params, dtype=np.float64)
        single = params.ndim == 1
        batch = np.ascontiguousarray(np.atleast_2d(params))
        if batch.shape[1] != self.model.n_params:
            raise ValueError(f"candidates must have shape (P, {self.model.n_params}), got {batch.shape}")
        self.nfev += batch.shape[0]
        kernel = pick(score_kernels(self.model.code), batch.shape[0] * self.n_points)
        out = kernel(self.model.code, batch, *self._columns, self.view_start, metric_code(metric))
        return float(out[0]) if single else out

    def residuals(self, params: np.ndarray) -> np.ndarray:
        """(M, 2) pixel residuals ``projected − detected`` of one candidate (not counted)."""
        return self.model.project(np.asarray(params, dtype=float), self.points) - self.observed

    def metrics(self, params: np.ndarray) -> dict[str, float]:
        """Every metric of one candidate (not counted in :attr:`nfev`)."""
        return report_metrics(self.residuals(params), self.points_per_view)

    def per_view_rms(self, params: np.ndarray) -> np.ndarray:
        sq = (self.residuals(params) ** 2).sum(axis=1)
        return np.sqrt(np.bincount(self.view_of_point, sq, self.n_views) / self.points_per_view)


def report_metrics(residuals: np.ndarray, points_per_view: np.ndarray) -> dict[str, float]:
    """Every metric from residuals (M, 2) of views of ``points_per_view`` corners, concatenated.

    The reference (plain numpy) definitions the compiled kernel is tested against; written once,
    used for every figure a result reports.
    """
    residuals = np.asarray(residuals, dtype=float).reshape(-1, 2)
    points_per_view = np.asarray(points_per_view)
    dist = np.sqrt((residuals**2).sum(axis=1))
    view_sq = np.add.reduceat(dist**2, np.concatenate([[0], np.cumsum(points_per_view)[:-1]])) if len(dist) else dist
    return {
        "sum": float(dist.sum()),
        "mean": float(dist.mean()),
        "rms": float(np.sqrt((dist**2).mean())),
        "tutorial": float(np.mean(np.sqrt(view_sq) / points_per_view)),
    }
