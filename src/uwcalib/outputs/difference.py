"""Two calibrations of the same camera compared where it matters: in the image, at a distance.

Like mrcal's ``mrcal.projection_diff`` / ``mrcal-show-projection-diff``
(http://mrcal.secretsauce.net/differencing.html): grid the image; unproject each pixel with
camera A to a point at each distance (``origin + distance · direction``, so non-central models
work); find the one rigid motion (R, t) of the camera frame that best maps A's points onto B's
pixels (two calibrations' camera frames differ by a motion the boards do not pin down, and it moves
every pixel: mrcal's "implied transformation"); project ``R p + t`` with B; the difference
``|q_B − q_A|`` (px) is what calibration A would mis-project if B were the truth. At infinity only
the rotation is fitted (a translation does not move a point at infinity); with finite distances the
translation too, as mrcal does — the same frame shift the uncertainty includes, so the two are
comparable at every distance.

Against the combined uncertainty (both files carrying a covariance, :mod:`uwcalib.uncertainty`):
``σ_comb`` is the worst-direction 1-σ of ``Σ_A + Σ_B`` at the pixel, and ``k = |Δq| / σ_comb``.
For two calibrations that differ by noise only, ``k`` has the median of a Rayleigh variable,
≈ 1.18 (less after the rotation fit); the verdict "exceeds the uncertainty" is ``median k > 2``.

Simplified from mrcal: one transformation for all the distances asked for (as mrcal with several
distances), fitted over the whole image — weighted by ``1/σ_comb²`` when both uncertainties are known
(mrcal's ``use_uncertainties``), unweighted otherwise (mrcal then uses a focus radius).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..core.geometry import rotations
from ..calib.uncertainty import image_grid, projection_covariance, ray_points, worst_direction_stdev

#: the verdict's threshold on the median of |Δq| / σ_comb
EXCEEDS_K = 2.0


def _moved(points, x):
    """points moved by x = (rvec, t) (6,) or rvec (3,)."""
    x = np.asarray(x, float)
    moved = points @ rotations(x[:3].reshape(1, 3))[0].T
    return moved + x[3:] if x.size == 6 else moved


def projection_difference(camera_a, camera_b, distances=(np.inf,), cov_a=None, cov_b=None, cols: int = 48) -> dict:
    """Projection difference of two cameras over a ``cols``-wide grid of the image, per distance.

    distances: (K,) in the calibrations' length unit (``inf`` allowed). cov_a, cov_b: the
    :func:`~uwcalib.uncertainty.calibration_covariance` matrices, or None. Returns ``{"u", "v",
    "distances", "rotation_deg", "rvec", "translation" (3,) (zero when every distance is inf), "rows": [per distance: {"distance", "diff" (rows, cols) px,
    "sigma" (rows, cols) px or None, "k" or None, "median_px", "max_px", "median_sigma_px",
    "median_k", "exceeds"}]}``.
    """
    if tuple(camera_a.image_size) != tuple(camera_b.image_size):
        raise InputError(f"the two calibrations have different image sizes {camera_a.image_size} and "
                         f"{camera_b.image_size}: not the same camera")
    distances = np.asarray(distances, dtype=float).ravel()
    if distances.size == 0 or np.any(~(distances > 0)):
        raise InputError("distance: give positive distances (or inf)", param="distance")
    u, v = image_grid(camera_a.image_size, cols)
    uu, vv = np.meshgrid(u, v)
    pixels = np.column_stack([uu.ravel(), vv.ravel()])  # (P, 2)
    P = len(pixels)
    K = len(distances)
    all_pixels = np.tile(pixels, (K, 1))  # (K P, 2)
    all_distances = np.repeat(distances, P)
    points = ray_points(camera_a, all_pixels, all_distances)  # (K P, 3)
    with_sigma = cov_a is not None and cov_b is not None
    if with_sigma:
        var = (projection_covariance(camera_a, cov_a, all_pixels, all_distances)
               + projection_covariance(camera_b, cov_b, all_pixels, all_distances))
        sigma = worst_direction_stdev(var)
        weight = 1.0 / np.where(np.isfinite(sigma) & (sigma > 0), sigma, np.inf)
    else:
        var, sigma, weight = None, None, np.ones(len(points))
    usable = np.isfinite(points).all(axis=1) & np.isfinite(camera_b.project(points)).all(axis=1) & (weight > 0)
    if usable.sum() < 3:
        raise InputError("the two calibrations share no part of the image where both can project")
    from scipy.optimize import least_squares

    def residuals(x):
        q = camera_b.project(_moved(points[usable], x))
        r = (q - all_pixels[usable]) * weight[usable, None]
        return np.where(np.isfinite(r), r, 1e3).ravel()

    finite = bool(np.isfinite(distances).any())  # a translation moves only points at finite distances
    x = least_squares(residuals, np.zeros(6 if finite else 3), method="lm", x_scale="jac", xtol=1e-14, ftol=1e-14).x
    rvec, translation = x[:3], (x[3:] if finite else np.zeros(3))
    diff_vec = camera_b.project(_moved(points, x)) - all_pixels  # (K P, 2)
    diff = np.linalg.norm(diff_vec, axis=1)
    rows = []
    shape = uu.shape
    for k, d in enumerate(distances):
        part = slice(k * P, (k + 1) * P)
        row = {"distance": float(d), "diff": diff[part].reshape(shape), "median_px": float(np.nanmedian(diff[part])),
               "max_px": float(np.nanmax(diff[part])), "sigma": None, "k": None, "median_sigma_px": None,
               "median_k": None, "exceeds": None}
        if with_sigma:
            ratio = diff[part] / sigma[part]
            row.update(sigma=sigma[part].reshape(shape), k=ratio.reshape(shape),
                       median_sigma_px=float(np.nanmedian(sigma[part])), median_k=float(np.nanmedian(ratio)))
            row["exceeds"] = bool(row["median_k"] > EXCEEDS_K)
        rows.append(row)
    return {"u": u, "v": v, "distances": distances, "rvec": rvec, "translation": translation,
            "rotation_deg": float(np.degrees(np.linalg.norm(rvec))), "rows": rows}


def _distance_text(d: float) -> str:
    return "inf" if np.isinf(d) else f"{d:g}"


def format_difference(result: dict) -> str:
    """The table of :func:`projection_difference`: per distance, median and max |Δq| (px) and,
    with both uncertainties, the median combined 1-σ and the median ratio k."""
    with_sigma = result["rows"][0]["sigma"] is not None
    head = f"{'distance':>9s}  {'median |dq| px':>14s}  {'max |dq| px':>11s}"
    if with_sigma:
        head += f"  {'median 1-sigma px':>17s}  {'median k':>8s}  verdict"
    lines = [f"implied transformation removed (fitted over all distances): rotation {result['rotation_deg']:.4f} deg, "
             f"translation {np.linalg.norm(result['translation']):.4g} (the calibrations' length unit)", head]
    for row in result["rows"]:
        line = f"{_distance_text(row['distance']):>9s}  {row['median_px']:14.4g}  {row['max_px']:11.4g}"
        if with_sigma:
            verdict = "exceeds the uncertainty" if row["exceeds"] else "within the uncertainty"
            line += f"  {row['median_sigma_px']:17.4g}  {row['median_k']:8.3g}  {verdict}"
        lines.append(line)
    if with_sigma:
        lines.append(f"1-sigma: worst direction of the two calibrations' summed projection covariances; "
                     f"k = |dq| / 1-sigma; 'exceeds' when the median k > {EXCEEDS_K:g}")
    else:
        lines.append("no uncertainty comparison: a file carries no covariance and no corners to compute one")
    return "\n".join(lines)
