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
does not depend on the number of threads.
"""

from __future__ import annotations

import numba
import numpy as np

from .camera import N_PARAMS, distort_normalised, to_camera_frame
from .observations import Observations

METRICS = ("sum", "mean", "rms", "tutorial")
_METRIC_CODE = {name: i for i, name in enumerate(METRICS)}


@numba.njit(parallel=True, cache=True, fastmath=False)
def _score(thetas, xy, observed, view_of_point, n_views, points_per_view, metric):  # pragma: no cover - compiled
    """thetas (P, 9), xy (M, 2) normalised, observed (M, 2) px, view_of_point (M,) → (P,)."""
    n_candidates = thetas.shape[0]
    n_points = xy.shape[0]
    out = np.empty(n_candidates)
    for p in numba.prange(n_candidates):
        fx, fy, u0, v0, k1, k2, k3, p1, p2 = (
            thetas[p, 0], thetas[p, 1], thetas[p, 2], thetas[p, 3], thetas[p, 4],
            thetas[p, 5], thetas[p, 6], thetas[p, 7], thetas[p, 8],
        )
        total_dist = 0.0
        total_sq = 0.0
        view_sq = np.zeros(n_views)
        for m in range(n_points):
            x = xy[m, 0]
            y = xy[m, 1]
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xy2 = 2.0 * x * y
            xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
            du = fx * xd + u0 - observed[m, 0]
            dv = fy * yd + v0 - observed[m, 1]
            sq = du * du + dv * dv
            if metric == 0 or metric == 1:
                total_dist += np.sqrt(sq)
            elif metric == 2:
                total_sq += sq
            else:
                view_sq[view_of_point[m]] += sq
        if metric == 0:
            out[p] = total_dist
        elif metric == 1:
            out[p] = total_dist / n_points
        elif metric == 2:
            out[p] = np.sqrt(total_sq / n_points)
        else:
            acc = 0.0
            for v in range(n_views):
                acc += np.sqrt(view_sq[v]) / points_per_view[v]
            out[p] = acc / n_views
        if not np.isfinite(out[p]):
            out[p] = np.inf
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
        out = _score(
            batch, self.xy, self.observed, self.view_of_point, self.n_views,
            self.points_per_view, _METRIC_CODE[check_metric(metric)],
        )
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
