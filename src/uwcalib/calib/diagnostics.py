"""Which image is bad, how sure the parameters are, and the held-out error.

- :func:`view_diagnostics` — per view: every metric, the board's sharpness, flags with reasons
  (an error that is an outlier among the views by robust z-score; a blurred board);
- :func:`coverage` — which cells of the image hold no corner;
- :func:`intrinsic_uncertainty` — standard deviations of the lens parameters (and of each pose)
  from the model's analytic Jacobian at the solution, as OpenCV's ``calibrateCameraExtended``
  computes them: σ² = ‖r‖² / (2M − n), cov = σ² (JᵀJ)⁻¹ over all parameters and poses;
- :func:`cross_validate` — k-fold or leave-one-out: calibrate without each fold, re-solve the
  held-out views' poses by PnP with the fold's intrinsics, report their error and the spread of
  the parameters across folds.
"""

from __future__ import annotations

import numpy as np

from ..models import OPENCV5, get_model
from ..core.errors import InputError
from .objective import report_metrics
from ..core.observations import Observations

#: a view is flagged when its RMS has a modified z-score (0.6745 (x − median) / MAD) above this
Z_OUTLIER = 3.5
#: a board is flagged as blurred when its edge width is above this many px *and* an outlier (z)
BLUR_PX = 3.0
#: edge widths from this up are OpenCV's "could not measure" sentinel, not a blur
SHARPNESS_SENTINEL_PX = 1000.0


def robust_z(values: np.ndarray) -> np.ndarray:
    """Modified z-scores (Iglewicz & Hoaglin): 0.6745 (x − median) / MAD; 0 when MAD is 0."""
    from ..core.robust import median_abs_deviation

    values = np.asarray(values, dtype=float)
    if not np.isfinite(values).any():
        return np.zeros_like(values)
    mad = median_abs_deviation(values)
    return np.zeros_like(values) if not mad > 0 else 0.6745 * (values - np.nanmedian(values)) / mad


def view_diagnostics(obs: Observations, residuals: np.ndarray) -> list[dict]:
    """One dict per view: name, corners, every metric (px), sharpness (px), z-score, flags.

    residuals: (M, 2) px, views concatenated in ``obs`` order (the result's final poses).
    """
    counts = [len(p) for p in obs.image_points]
    per_view = np.split(np.asarray(residuals), np.cumsum(counts)[:-1])
    # cv2.estimateChessboardSharpness returns a sentinel (9999 px) where it cannot measure: unknown
    sharpness = {r.name: (r.sharpness if r.sharpness < SHARPNESS_SENTINEL_PX else float("nan")) for r in obs.report}
    rows = []
    sigmas = obs.corner_sigma if obs.corner_sigma else [None] * obs.n_views
    for name, e, n, sigma in zip(obs.names, per_view, counts, sigmas):
        m = report_metrics(e, [n])
        rows.append({"name": name, "corners": n, **{f"error_{k}": v for k, v in m.items()},
                     "sharpness_px": float(sharpness.get(name, float("nan"))),
                     # the detector's own 1-σ per axis (uwcalib.corners), median over the view's corners
                     "corner_sigma_px": float(np.median(sigma)) if sigma is not None and len(sigma) else float("nan")})
    z_error = robust_z([r["error_rms"] for r in rows])
    z_sharp = robust_z([r["sharpness_px"] for r in rows])
    for row, ze, zs in zip(rows, z_error, z_sharp):
        row["z_error"] = float(ze)
        flags = []
        if ze > Z_OUTLIER:
            flags.append(f"error: rms {row['error_rms']:.3g} px is an outlier among the views (robust z {ze:.1f})")
        if row["sharpness_px"] > BLUR_PX and zs > Z_OUTLIER:
            flags.append(f"blurred: edge width {row['sharpness_px']:.2f} px (robust z {zs:.1f})")
        row["flags"] = flags
    return rows


def coverage(obs: Observations, cells: tuple[int, int] = (6, 4)) -> dict:
    """Corner counts on a ``cols x rows`` grid of image cells, and which cells have none."""
    width, height = obs.image_size
    points = np.concatenate(obs.image_points)
    cx = np.clip((points[:, 0] / width * cells[0]).astype(int), 0, cells[0] - 1)
    cy = np.clip((points[:, 1] / height * cells[1]).astype(int), 0, cells[1] - 1)
    counts = np.zeros((cells[1], cells[0]), dtype=int)
    np.add.at(counts, (cy, cx), 1)
    empty = [(int(c), int(r)) for r, c in zip(*np.nonzero(counts == 0))]
    return {"cells": list(cells), "counts": counts.tolist(), "empty_cells": empty,
            "covered_fraction": float((counts > 0).mean())}


#: the largest dense Jacobian (bytes) built for the parameters' standard deviations: ~600 views of
#: a 9x6 board (3003 views asked a report for 43.6 GiB)
MAX_JACOBIAN_BYTES = 2 * 1024**3


def check_problem_size(n_views: int, n_corners: int, n_params: int, where: str = "the views") -> None:
    """InputError (``where`` first) when the dense Jacobian of ``n_views`` views holding
    ``n_corners`` corners, ``n_params`` lens parameters, exceeds :data:`MAX_JACOBIAN_BYTES`
    — checked before anything of that size is allocated."""
    need = 8 * 2 * n_corners * (n_params + 6 * n_views)
    if need > MAX_JACOBIAN_BYTES:
        raise InputError(f"{where}: {n_views} views, {n_corners} corners: more than uwcalib computes with (the "
                         f"parameters' standard deviations need a {need / 2**30:.1f} GiB Jacobian, at most "
                         f"{MAX_JACOBIAN_BYTES / 2**30:g} GiB)")


def jacobian(obs: Observations, theta, rvecs, tvecs, model=OPENCV5, free=None, air=None,
             sqrt_weight=None) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (2M,) and their dense Jacobian (2M, D_free + 6V): columns the free lens
    parameters (the model's order), then every view's rvec, then every tvec — the model's analytic
    derivatives (:class:`uwcalib.refine.JointProblem`; rows weighted by ``sqrt_weight`` (M,))."""
    from .refine import JointProblem

    check_problem_size(obs.n_views, obs.n_points, get_model(model).n_params)  # air: a mask of obs's views
    problem = JointProblem(obs, model, theta, free, air, sqrt_weight)
    x = problem.pack(theta, rvecs, tvecs)
    return problem.residuals(x), problem.jacobian(x).toarray()


def intrinsic_uncertainty(obs: Observations, theta, rvecs, tvecs, model=OPENCV5, free=None, air=None,
                          sqrt_weight=None) -> dict:
    """Standard deviations: ``{"theta": (D,) model order (0 for a fixed parameter), "rvecs":
    (V, 3), "tvecs": (V, 3), "sigma_px", "names", "covariance" (D_free + 6V square)}``.
    air: the views in air of a joint air + water housing fit (:class:`uwcalib.refine.JointProblem`).
    sqrt_weight: (M,) the weights of a weighted fit (:func:`uwcalib.refine.corner_weights`): the
    covariance is then σ̂² (JᵀWJ)⁻¹, σ̂ that of a corner of weight 1."""
    model = get_model(model)
    free = np.ones(model.n_params, bool) if free is None else np.asarray(free, bool)
    r, J = jacobian(obs, theta, rvecs, tvecs, model, free, air, sqrt_weight)
    dof = r.size - J.shape[1]
    if dof <= 0:
        raise InputError("too few corners to estimate uncertainties")
    sigma2 = float(r @ r) / dof
    # columns scaled to unit norm before the pseudo-inverse (Jacobi): its cut-off is then relative
    # to each unknown's own scale, so σ/value does not depend on the unit of the square size (the
    # translations' columns shrink as 1/unit; unscaled, their directions were cut at large units)
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    cov = sigma2 * np.linalg.pinv(Js.T @ Js) / np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    V = obs.n_views
    n = int(free.sum())
    std_theta = np.zeros(model.n_params)
    std_theta[free] = std[:n]
    return {"theta": std_theta, "rvecs": std[n:n + 3 * V].reshape(V, 3), "tvecs": std[n + 3 * V:].reshape(V, 3),
            "sigma_px": float(np.sqrt(sigma2)), "names": list(model.param_names), "covariance": cov}


def parse_validation(text: str, n_views: int | None) -> int | None:
    """``"loo"`` → n_views folds; ``"kfold:K"`` → K (2 ≤ K ≤ n_views). ``n_views`` None: the form
    alone is checked (before the views are known), and None returned for ``"loo"``."""
    if text == "loo":
        return n_views
    if isinstance(text, str) and text.startswith("kfold:"):
        try:
            k = int(text.split(":", 1)[1])
        except ValueError:
            k = 0
        if 2 <= k <= (k if n_views is None else n_views):
            return k
    limit = "K ≥ 2" if n_views is None else f"2 ≤ K ≤ {n_views} views"
    raise InputError(f"validate {text!r}: give loo or kfold:K with {limit}", param="validate")


def cross_validate(obs: Observations, folds: int, calibrate_fn) -> dict:
    """Calibrate without each fold (views dealt round-robin), score the held-out views by PnP.

    calibrate_fn(observations) → a result with ``camera`` (and ``theta``). Returns the held-out
    RMS over all held-out corners (OpenCV's definition), per fold, and the spread (std) of θ across
    folds.
    """
    from .scoring import holdout_rms

    if obs.n_views - int(np.ceil(obs.n_views / folds)) < 3:
        raise InputError(f"validate: {folds} folds leave fewer than 3 training views", param="validate")
    assignment = np.arange(obs.n_views) % folds
    per_fold, thetas, squares, count = [], [], 0.0, 0
    for k in range(folds):
        held = [i for i in range(obs.n_views) if assignment[i] == k]
        train = [i for i in range(obs.n_views) if assignment[i] != k]
        res = calibrate_fn(obs.subset(train))
        rms = holdout_rms(getattr(res, "camera", None) or res.theta, obs.subset(held))
        n = sum(len(obs.image_points[i]) for i in held)
        squares += rms * rms * n
        count += n
        per_fold.append({"fold": k, "held_out_views": [obs.names[i] for i in held], "held_out_rms": rms})
        thetas.append(res.theta)
    thetas = np.array(thetas)
    return {"folds": folds, "held_out_rms": float(np.sqrt(squares / count)), "per_fold": per_fold,
            "theta_std": thetas.std(axis=0, ddof=1).tolist(), "theta_mean": thetas.mean(axis=0).tolist()}
