"""The reprojection-error objective over camera parameters, batched over a population.

Paper Eq. 12 / Eq. 19 (Du et al. 2022): the error between the detected corners ``p_ij`` and their
projections ``p̂(theta, R_i, T_i, P_j)``. As in the paper's implementation, each view's pose
``(R_i, T_i)`` is held at Zhang's solution, so a candidate is only the 9 intrinsics ``theta``.
The board points are therefore transformed into each camera frame and divided by depth once, at
construction; scoring a candidate is then the lens model and a distance per corner.

Metrics (``metric=``), with ``e_ij = p_ij − p̂_ij`` in pixels and ``N`` corners in all:

- ``sum``      — Σ_ij ‖e_ij‖, Eq. 19 as printed;
- ``mean``     — Σ_ij ‖e_ij‖ / N, the mean corner distance (the default fitness);
- ``rms``      — √(Σ_ij ‖e_ij‖² / N), the figure ``cv2.calibrateCamera`` returns;
- ``tutorial`` — (1/V) Σ_i √(Σ_j ‖e_ij‖²) / N_i, the figure OpenCV's calibration tutorial prints
  (``cv2.norm(.., NORM_L2) / len``, averaged over the V views) and many papers report.

The kernel is compiled with numba: one pass over the corners per candidate, candidates spread
over the cores, no temporaries. Each candidate's figure is computed independently, so the result
does not depend on the number of threads. It uses fast-math reassociation (the sums may differ
from the plain-numpy reference, :func:`report_metrics`, in the last bits — tested to 1e-12) but
not the no-NaN/no-inf assumptions, so a diverging candidate scores ``inf``.
"""

from __future__ import annotations

import numba
import numpy as np

from .camera import N_PARAMS, distort_normalised, to_camera_frame
from .observations import Observations

METRICS = ("sum", "mean", "rms", "tutorial")
_METRIC_CODE = {name: i for i, name in enumerate(METRICS)}


# Fast-math without the no-NaN / no-inf assumptions, so a diverging candidate still scores inf.
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@numba.njit(inline="always", fastmath=_FASTMATH)
def _squared_error(theta, x, y, u_obs, v_obs):  # pragma: no cover - compiled
    """‖p̂ − p‖² of one corner: OpenCV's model (see :mod:`uwcalib.camera`) at normalised (x, y)."""
    r2 = x * x + y * y
    radial = 1.0 + r2 * (theta[4] + r2 * (theta[5] + r2 * theta[6]))
    xy2 = 2.0 * x * y
    du = theta[0] * (x * radial + theta[7] * xy2 + theta[8] * (r2 + 2.0 * x * x)) + theta[2] - u_obs
    dv = theta[1] * (y * radial + theta[7] * (r2 + 2.0 * y * y) + theta[8] * xy2) + theta[3] - v_obs
    return du * du + dv * dv


@numba.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def _score(thetas, xy, observed, view_start, metric):  # pragma: no cover - compiled
    """thetas (P, 9), xy (M, 2) normalised, observed (M, 2) px, view_start (V + 1,) → (P,)."""
    n_candidates = thetas.shape[0]
    n_points = xy.shape[0]
    n_views = view_start.shape[0] - 1
    out = np.empty(n_candidates)
    for p in numba.prange(n_candidates):
        theta = thetas[p]
        if metric == 3:  # tutorial
            acc = 0.0
            for v in range(n_views):
                sq = 0.0
                for m in range(view_start[v], view_start[v + 1]):
                    sq += _squared_error(theta, xy[m, 0], xy[m, 1], observed[m, 0], observed[m, 1])
                acc += np.sqrt(sq) / (view_start[v + 1] - view_start[v])
            value = acc / n_views
        elif metric == 2:  # rms
            sq = 0.0
            for m in range(n_points):
                sq += _squared_error(theta, xy[m, 0], xy[m, 1], observed[m, 0], observed[m, 1])
            value = np.sqrt(sq / n_points)
        else:  # sum, mean
            dist = 0.0
            for m in range(n_points):
                dist += np.sqrt(_squared_error(theta, xy[m, 0], xy[m, 1], observed[m, 0], observed[m, 1]))
            value = dist if metric == 0 else dist / n_points
        out[p] = value if np.isfinite(value) else np.inf
    return out


def check_metric(metric: str) -> str:
    from .errors import InputError

    if metric not in _METRIC_CODE:
        raise InputError(f"metric {metric!r}: choose one of {', '.join(METRICS)}")
    return metric


class ReprojectionObjective:
    """``f(thetas (P, 9)) -> (P,)``: reprojection error of every corner, poses fixed.

    obs:          the detected corners.
    rvecs, tvecs: (n_views, 3) board → camera poses (Zhang's).
    metric:       one of :data:`METRICS` (see the module docstring).

    Calling it counts the candidates scored in :attr:`nfev`. Non-finite errors (a candidate that
    overflows) score ``inf``.
    """

    def __init__(self, obs: Observations, rvecs: np.ndarray, tvecs: np.ndarray, metric: str = "mean"):
        self.metric = check_metric(metric)
        rvecs = np.asarray(rvecs, dtype=float).reshape(-1, 3)
        tvecs = np.asarray(tvecs, dtype=float).reshape(-1, 3)
        if len(rvecs) != obs.n_views or len(tvecs) != obs.n_views:
            raise ValueError(f"{obs.n_views} views but {len(rvecs)} rvecs and {len(tvecs)} tvecs")
        points_cam = np.concatenate(
            [to_camera_frame(obj, r, t) for obj, r, t in zip(obs.object_points, rvecs, tvecs)]
        )  # (M, 3)
        #: (M, 2) undistorted normalised coordinates X/Z, Y/Z of every corner, views concatenated
        self.xy = np.ascontiguousarray(points_cam[:, :2] / points_cam[:, 2:3])
        #: (M, 2) detected pixels
        self.observed = np.ascontiguousarray(np.concatenate(obs.image_points))
        self.points_per_view = np.array([len(p) for p in obs.image_points], dtype=np.int64)
        #: (V + 1,) offset of each view's first corner in ``xy`` / ``observed``
        self.view_start = np.concatenate([[0], np.cumsum(self.points_per_view)]).astype(np.int64)
        self.view_of_point = np.repeat(np.arange(obs.n_views, dtype=np.int64), self.points_per_view)
        self.n_views = obs.n_views
        self.n_points = int(self.points_per_view.sum())
        self.nfev = 0

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        return self.evaluate(thetas, self.metric)

    def evaluate(self, thetas: np.ndarray, metric: str) -> np.ndarray:
        """Score (P, 9) candidates (or one (9,), returning a float) under ``metric``."""
        thetas = np.asarray(thetas, dtype=np.float64)
        single = thetas.ndim == 1
        batch = np.ascontiguousarray(np.atleast_2d(thetas))
        if batch.shape[1] != N_PARAMS:
            raise ValueError(f"candidates must have shape (P, {N_PARAMS}), got {batch.shape}")
        self.nfev += batch.shape[0]
        out = _score(batch, self.xy, self.observed, self.view_start, _METRIC_CODE[check_metric(metric)])
        return float(out[0]) if single else out

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """(M, 2) pixel residuals ``projected − detected`` of one candidate (not counted)."""
        return distort_normalised(np.asarray(theta, dtype=float), self.xy) - self.observed

    def metrics(self, theta: np.ndarray) -> dict[str, float]:
        """Every metric of one candidate (not counted in :attr:`nfev`)."""
        return report_metrics(self.residuals(theta), self.points_per_view)

    def per_view_rms(self, theta: np.ndarray) -> np.ndarray:
        sq = (self.residuals(theta) ** 2).sum(axis=1)
        return np.sqrt(np.bincount(self.view_of_point, sq, self.n_views) / self.points_per_view)


def report_metrics(residuals: np.ndarray, points_per_view: np.ndarray) -> dict[str, float]:
    """Every metric from residuals (M, 2) of views of ``points_per_view`` corners, concatenated.

    The reference (plain numpy) definitions the compiled kernel is tested against.
    """
    residuals = np.asarray(residuals, dtype=float).reshape(-1, 2)
    points_per_view = np.asarray(points_per_view)
    dist = np.sqrt((residuals**2).sum(axis=1))
    views = np.split(dist, np.cumsum(points_per_view)[:-1])
    return {
        "sum": float(dist.sum()),
        "mean": float(dist.mean()),
        "rms": float(np.sqrt((dist**2).mean())),
        "tutorial": float(np.mean([np.sqrt((d**2).sum()) / len(d) for d in views])),
    }
