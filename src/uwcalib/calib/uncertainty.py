"""How far a projected point may be off: the calibration's covariance propagated to pixels.

The method is mrcal's (http://mrcal.secretsauce.net/uncertainty.html, ``mrcal.projection_uncertainty``
and ``mrcal-show-projection-uncertainty``), in its "mean-frames" form (mrcal 2.x):

1. the covariance of every unknown (free lens parameters and every view's pose) is
   ``σ² (JᵀJ)⁻¹`` with ``J`` the analytic joint Jacobian at the solution
   (:class:`uwcalib.refine.JointProblem`) and σ the corner noise (by default OpenCV's estimate
   ``‖r‖² / (2M − n)``); the poses are marginalised by the Schur complement of their blocks
   (block-diagonal, 6×6 per view), formed view by view from a QR of the pose columns so that no
   normal matrix is inverted (cond(J)² would exceed double precision for the double sphere);
2. a perturbed calibration (lens parameters *and* poses moved by noise) has its own camera frame.
   A point fixed in the world (fixed relative to the boards) is carried into the perturbed camera
   frame by the boards: ``p' = mean_i (R'_i R_iᵀ (p − t_i) + t'_i)``. Linearised this is one small
   rigid motion ``δp = ω × p + τ`` with ``ω = mean_i ω_i`` (the views' rotation perturbations)
   and ``τ = mean_i (δt_i − ω_i × t_i)``: the *frame shift*. Its 6 terms and the lens parameters
   form ``z = (params, ω, τ)``, whose covariance (D + 6 square) is all a calibration file needs
   to carry (:func:`calibration_covariance`);
3. the pixel of the point is ``q = project(params, p + ω × p + τ)``; its 2×2 covariance is
   ``G Σ_z Gᵀ`` with ``G = [∂q/∂params, −∂q/∂p [p]×, ∂q/∂p]`` and the reported figure is the
   1-σ of the worst direction, √(largest eigenvalue) — mrcal's ``worst_direction_stdev``.

Points are built through the generic camera API only — ``p = origin + distance · direction``
from :meth:`Camera.unproject`, pixels and derivatives from ``model.jacobians`` — so non-central
models (refractive housings, non-zero ray origins) work unchanged. Distance ``inf`` is a point
1e9 units along the ray (the translation τ then drops out, as in mrcal's ``atinfinity``).

Simplified from mrcal: one camera (the camera frame is the reference); the plain mean over all
views (mrcal weights nothing either in mean-frames; its later "cross-reprojection" method is not
implemented); the noise is one σ for all corners (mrcal's default too, the detector's per-corner
σ is not used as weights).

:func:`jackknife_projection` cross-checks the prediction on real data by re-solving without each
view; ``benchmarks/bench_projection_uncertainty.py`` checks it against ≥ 100 noise realisations.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..core.geometry import rotations, rotations_and_jacobians

#: the names of the frame-shift terms appended to the lens parameters in the covariance
FRAME_NAMES = ("frame_wx", "frame_wy", "frame_wz", "frame_tx", "frame_ty", "frame_tz")
#: units along the ray standing for "at infinity"
FAR = 1e9
#: the method recorded in the calibration files
METHOD = "mrcal mean-frames, poses marginalised (Schur complement)"
#: a direction of the (column-scaled) lens parameters whose singular value is below this fraction
#: of the largest is not determined by the corners: its variance (> 1/RANK_TOL² times the best
#: determined one) would swamp every other term in double precision (~√eps), so it is left out
#: (a pseudo-inverse) and reported by name (:func:`undetermined_parameters`). The double sphere at
#: ξ = 0 is such a case: there (fx, fy, ξ, α) move together without changing any projection.
RANK_TOL = 1e-8


def _skew(v) -> np.ndarray:
    """[v]× for v (..., 3) → (..., 3, 3), so that [v]× w = v × w."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _rotation_rates(rvecs) -> tuple[np.ndarray, np.ndarray]:
    """R (V, 3, 3) and W (V, 3, 3): the small camera-frame rotation ω = W δrvec of each view
    (δR = [ω]× R, so [W[:, k]]× = ∂R/∂rvec_k Rᵀ)."""
    R, dR = rotations_and_jacobians(rvecs)
    A = np.einsum("vkij,vlj->vkil", dR, R)  # (V, k, 3, 3) skew matrices ∂R/∂r_k Rᵀ
    W = np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], axis=-1)  # (V, k, 3): vee of each
    return R, np.swapaxes(W, 1, 2)  # (V, 3 xyz, 3 k)


def calibration_covariance(obs, camera, rvecs, tvecs, sigma_px: float | None = None, air=None,
                           sqrt_weight=None) -> dict:
    """The covariance of ``z = (lens parameters, frame shift ω, τ)`` at a solution.

    camera: the calibrated :class:`~uwcalib.models.Camera` (its ``free`` mask says which
    parameters were estimated; a fixed one has zero variance). rvecs, tvecs (V, 3): the solution's
    poses. sigma_px: corner noise (1-σ per axis, px); by default OpenCV's estimate from the
    residuals, ``σ² = ‖r‖² / (2M − n)``. Returns ``{"covariance": (D+6, D+6) in the parameters'
    units (σ² included), "names": D + 6 names, "sigma_px", "intrinsic": (D, D) the lens block
    (poses marginalised), "method"}``. air: (V,) bool, a housing's views in air of a joint fit
    (:class:`uwcalib.refine.JointProblem`): their corners constrain the lens, not the port.
    sqrt_weight: (M,) the weights of a weighted fit (:func:`uwcalib.refine.corner_weights`; σ is
    then that of a corner of weight 1).
    """
    blocks = view_blocks(obs, camera, rvecs, tvecs, air=air, sqrt_weight=sqrt_weight)
    if sigma_px is None:
        dof = 2 * blocks.n_points - (blocks.n + 6 * blocks.n_views)
        if dof <= 0:
            raise InputError(f"too few corners ({blocks.n_points}) for the {blocks.n + 6 * blocks.n_views} unknowns "
                             "of an uncertainty")
        sigma_px = np.sqrt(blocks.squares / dof)
    return combine_blocks([blocks], camera, sigma_px)


def view_blocks(obs, camera, rvecs, tvecs, lens_scale=None, air=None, sqrt_weight=None):
    """What each view contributes to the covariance, summed over ``obs``' views (a
    :class:`types.SimpleNamespace`): the triangular factor ``R`` (n, n) of the lens columns with
    the views' pose directions projected out, the frame-shift sums ``LK`` (6, n) and ``LCL`` (6, 6)
    (unnormalised by the view count), ``n_views``, ``n_points``, ``squares`` (‖r‖²) and
    ``lens_scale`` (n,) — the column scaling everything is in (computed here unless given, so that
    blocks of other views can be added: :func:`combine_blocks`).

    Every unknown is scaled to a unit column of J first (the rational model's columns span ~30
    orders of magnitude); the poses are eliminated view by view with a QR of the view's 6 pose
    columns — the Schur complement S = A − Σ B_i C_i⁻¹ B_iᵀ as the normal matrix of the lens columns
    with each view's pose directions projected out — so no normal matrix (whose condition is
    cond(J)²) is ever inverted.
    """
    from types import SimpleNamespace

    from scipy.sparse import diags

    from .refine import JointProblem

    problem = JointProblem(obs, camera.model, camera.params, camera.free, air, sqrt_weight)
    x = problem.pack(camera.params, rvecs, tvecs)
    r = problem.residuals(x)
    J = problem.jacobian(x)
    n, V = problem.n_free, problem.n_views
    scale = np.sqrt(np.asarray(J.multiply(J).sum(axis=0)).ravel())
    scale[scale == 0] = 1.0
    if lens_scale is not None:
        scale[:n] = lens_scale
    J = J @ diags(1.0 / scale)
    J_lens = J[:, :n].toarray()  # (2M, n)
    counts = np.array([len(p) for p in obs.image_points])
    starts = np.concatenate([[0], np.cumsum(2 * counts)])
    reduced = np.empty_like(J_lens)
    _, W = _rotation_rates(rvecs)
    tvecs = np.asarray(tvecs, float).reshape(-1, 3)
    # the frame shift, per view: ω = W_i δr_i, τ = δt_i + [t_i]× W_i δr_i (summed here, averaged later)
    L = np.zeros((V, 6, 6))
    L[:, :3, :3] = W
    L[:, 3:, :3] = _skew(tvecs) @ W
    L[:, 3:, 3:] = np.eye(3)
    LK, LCL = np.zeros((6, n)), np.zeros((6, 6))
    for i in range(V):
        rows = slice(starts[i], starts[i + 1])
        cols = np.r_[n + 3 * i:n + 3 * i + 3, n + 3 * V + 3 * i:n + 3 * V + 3 * i + 3]  # rvec, tvec
        Q, Rq = np.linalg.qr(J[rows][:, cols].toarray())
        QtA = Q.T @ J_lens[rows]
        reduced[rows] = J_lens[rows] - Q @ QtA
        R_inv = np.linalg.inv(Rq)
        Li = L[i] / scale[cols]  # acting on the scaled pose unknowns
        LK += Li @ (R_inv @ QtA)  # L_i C_i⁻¹ B_iᵀ
        LCL += Li @ (R_inv @ R_inv.T) @ Li.T  # L_i C_i⁻¹ L_iᵀ
    return SimpleNamespace(R=np.linalg.qr(reduced, mode="r"), LK=LK, LCL=LCL, n=n, n_views=V, n_points=int(counts.sum()),
                           squares=float(r @ r), lens_scale=scale[:n].copy())


def combine_blocks(blocks, camera, sigma_px: float) -> dict:
    """The :func:`calibration_covariance` record of the views of several :func:`view_blocks` (all
    in the same ``lens_scale``), at corner noise ``sigma_px``."""
    R = np.vstack([b.R for b in blocks])
    _, sv, Vt = np.linalg.svd(R, full_matrices=False)
    keep = sv > sv[0] * RANK_TOL
    S_inv = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep]  # scaled lens covariance / σ²
    V = sum(b.n_views for b in blocks)
    E = sum(b.LK for b in blocks).T / V  # Σ_i B_i C_i⁻¹ L_iᵀ with the mean's 1/V  (n, 6)
    cov_ff = sum(b.LCL for b in blocks) / V**2 + E.T @ S_inv @ E
    scale = blocks[0].lens_scale
    cov_af = -(S_inv @ E) / scale[:, None]
    S_inv = S_inv / np.outer(scale, scale)
    model = camera.model
    D = model.n_params
    full = np.zeros((D + 6, D + 6))
    free = np.flatnonzero(camera.free)
    full[np.ix_(free, free)] = S_inv
    full[np.ix_(free, D + np.arange(6))] = cov_af
    full[np.ix_(D + np.arange(6), free)] = cov_af.T
    full[D:, D:] = cov_ff
    sigma2 = float(sigma_px) ** 2
    full *= sigma2
    return {"covariance": full, "names": [*model.param_names, *FRAME_NAMES], "sigma_px": float(np.sqrt(sigma2)),
            "intrinsic": full[:D, :D].copy(), "method": METHOD,
            "undetermined": _undetermined_names(Vt[~keep], free, model.param_names)}


def _undetermined_names(null_rows, free, names) -> list[str]:
    """The parameter names taking part (weight > 5 %) in the left-out directions ``null_rows``
    (k, n_free) of the scaled lens parameters, in the model's order."""
    if len(null_rows) == 0:
        return []
    weight = (np.asarray(null_rows) ** 2).sum(axis=0)
    return [names[free[j]] for j in range(len(free)) if weight[j] > 0.05]


def undetermined_parameters(obs, camera, rvecs, tvecs, air=None, sqrt_weight=None) -> list[str]:
    """The lens parameters the corners do not determine (a combination of them can move without
    changing the fit, :data:`RANK_TOL`), left out of the covariance; [] when all are determined."""
    blocks = view_blocks(obs, camera, rvecs, tvecs, air=air, sqrt_weight=sqrt_weight)
    _, sv, Vt = np.linalg.svd(blocks.R, full_matrices=False)
    return _undetermined_names(Vt[sv <= sv[0] * RANK_TOL], np.flatnonzero(camera.free), camera.model.param_names)


def undetermined_note(names) -> str:
    """One line saying which parameters are not determined (empty for none)."""
    if not names:
        return ""
    return (f"warning: the corners do not determine {', '.join(names)} (a combination of them changes no "
            "projection); the uncertainty leaves that combination out")


def check_covariance(covariance, camera, where: str = "covariance") -> np.ndarray:
    """The (D+6, D+6) covariance array for ``camera``, or :class:`InputError` naming ``where``."""
    try:
        cov = np.asarray(covariance, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: not a matrix of numbers") from None
    size = camera.model.n_params + 6
    if cov.shape != (size, size) or not np.isfinite(cov).all():
        raise InputError(f"{where}: expected a finite {size}x{size} matrix for {camera.model.name} "
                         f"({camera.model.n_params} parameters + 6 frame-shift terms), got shape {cov.shape}")
    if not is_covariance(cov):
        raise InputError(f"{where}: not a covariance (not symmetric positive semi-definite: a negative variance "
                         "or round-off from a parameter the calibration does not determine)")
    return cov


def is_covariance(cov, tol: float = 1e-6) -> bool:
    """Whether ``cov`` is symmetric positive semi-definite up to round-off (relative ``tol``, in
    the scale of its own standard deviations; a zero row — a fixed parameter — is allowed)."""
    cov = np.asarray(cov, dtype=float)
    d = np.diag(cov)
    if (d < 0).any():
        return False
    sd = np.sqrt(d)
    sd_safe = np.where(sd > 0, sd, 1.0)
    corr = cov / np.outer(sd_safe, sd_safe)
    if not np.allclose(corr, corr.T, rtol=0, atol=tol):
        return False
    zero = sd == 0
    if np.abs(corr[zero]).max(initial=0.0) > tol:  # a zero variance with non-zero covariances
        return False
    return bool(np.linalg.eigvalsh((corr + corr.T) / 2).min() >= -tol * max(1, len(d)))


def ray_points(camera, pixels, distance) -> np.ndarray:
    """Camera-frame points (N, 3) at ``distance`` (scalar or (N,); ``inf`` allowed) along the
    rays of ``pixels`` (N, 2): ``origin + distance · direction`` (NaN where a pixel has no ray)."""
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    distance = np.broadcast_to(np.asarray(distance, dtype=float), (len(pixels),))
    if np.any(~(distance > 0)):
        raise InputError("distance: must be positive (or inf)")
    origins, directions = camera.unproject(pixels)
    d = np.where(np.isinf(distance), FAR, distance)
    return origins + d[:, None] * directions


def projection_covariance(camera, covariance, pixels, distance, frame_shift: bool = True) -> np.ndarray:
    """2×2 covariances (N, 2, 2), px², of projecting the world points seen at ``pixels`` (N, 2)
    at ``distance`` (scalar or (N,), in the calibration's length unit; ``inf``): the gradient
    ``G = [∂q/∂params, −∂q/∂p [p]×, ∂q/∂p]`` against ``covariance`` (:func:`calibration_covariance`).
    frame_shift=False ignores the frame terms (the lens block alone, for comparison)."""
    cov = check_covariance(covariance, camera)
    points = ray_points(camera, pixels, distance)
    distance = np.broadcast_to(np.asarray(distance, dtype=float), (len(points),))
    ok = np.isfinite(points).all(axis=1)
    out = np.full((len(points), 2, 2), np.nan)
    if not ok.any():
        return out
    p = points[ok]
    _, J_point, J_params, good = camera.model.jacobians(camera.params, p)
    G_rot = -np.einsum("nij,njk->nik", J_point, _skew(p))
    G_trans = np.where(np.isinf(distance[ok])[:, None, None], 0.0, J_point)
    if frame_shift:
        G = np.concatenate([J_params, G_rot, G_trans], axis=2)  # (n, 2, D + 6)
    else:
        G = np.concatenate([J_params, np.zeros_like(G_rot), np.zeros_like(G_trans)], axis=2)
    var = np.einsum("nik,kl,njl->nij", G, cov, G)
    var[~good] = np.nan
    out[ok] = var
    return out


def worst_direction_stdev(var) -> np.ndarray:
    """1-σ (px) along the worst direction of 2×2 covariances (..., 2, 2): √(largest eigenvalue)."""
    var = np.asarray(var, dtype=float)
    a, b, c = var[..., 0, 0], var[..., 0, 1], var[..., 1, 1]
    half_trace = (a + c) / 2
    return np.sqrt(np.maximum(half_trace + np.sqrt(np.maximum(((a - c) / 2) ** 2 + b * b, 0.0)), 0.0))


def image_grid(image_size, cols: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Pixel centres of a ``cols`` × (proportional rows) grid spanning the image from edge to edge:
    (u (cols,), v (rows,)), OpenCV's pixel convention."""
    width, height = image_size
    rows = max(2, int(round(cols * height / width)))
    return np.linspace(0, width - 1, cols), np.linspace(0, height - 1, rows)


def uncertainty_map(camera, covariance, distance, cols: int = 48, frame_shift: bool = True) -> dict:
    """The worst-direction 1-σ projection uncertainty (px) over a grid of the image at one
    distance: ``{"u" (cols,), "v" (rows,), "sigma" (rows, cols) px, "distance"}``."""
    u, v = image_grid(camera.image_size, cols)
    uu, vv = np.meshgrid(u, v)
    pixels = np.column_stack([uu.ravel(), vv.ravel()])
    sigma = worst_direction_stdev(projection_covariance(camera, covariance, pixels, distance, frame_shift))
    return {"u": u, "v": v, "sigma": sigma.reshape(uu.shape), "distance": float(distance)}


def uncertainty_vs_distance(camera, covariance, pixel, distances) -> np.ndarray:
    """Worst-direction 1-σ (px) at one ``pixel`` (2,) for each of ``distances`` (K,) → (K,)."""
    distances = np.asarray(distances, dtype=float).ravel()
    pixels = np.repeat(np.asarray(pixel, dtype=float).reshape(1, 2), len(distances), axis=0)
    return worst_direction_stdev(projection_covariance(camera, covariance, pixels, distances))


def shifted_projection(camera, params, rvecs0, tvecs0, rvecs, tvecs, pixels, distance) -> np.ndarray:
    """Where another solution (``params``, poses ``rvecs``/``tvecs``) projects the world points
    that the solution (``camera``, ``rvecs0``/``tvecs0``) sees at ``pixels`` at ``distance``: the
    exact (not linearised) mean-frames map ``p' = mean_i (R_i R0_iᵀ (p − t0_i) + t_i)`` then the
    other lens. (N, 2) px. The views of both solutions must correspond one to one."""
    p = ray_points(camera, pixels, distance)  # (N, 3)
    R0, R = rotations(rvecs0), rotations(rvecs)
    t0, t = np.asarray(tvecs0, float).reshape(-1, 3), np.asarray(tvecs, float).reshape(-1, 3)
    relative = np.einsum("vij,vkj->vik", R, R0)  # R_i R0_iᵀ
    shift = (t - np.einsum("vij,vj->vi", relative, t0)).mean(axis=0)
    far = np.isinf(np.broadcast_to(np.asarray(distance, float), (len(p),)))
    moved = p @ relative.mean(axis=0).T + np.where(far[:, None], 0.0, shift)
    return camera.model.project(params, moved)


def jackknife_projection(obs, camera, rvecs, tvecs, pixels, distance) -> np.ndarray:
    """Delete-one-view jackknife of the projection (a cross-check of the linear prediction on
    real data): re-solve (joint LM from the solution) without each view, carry the points by
    :func:`shifted_projection` with the remaining views, and return the jackknife 2×2 covariance
    ``(V−1)/V Σ (q_i − q̄)(q_i − q̄)ᵀ`` per pixel, (N, 2, 2) px²."""
    from .refine import least_squares_refine

    V = obs.n_views
    rvecs, tvecs = np.asarray(rvecs, float).reshape(-1, 3), np.asarray(tvecs, float).reshape(-1, 3)
    projections = []
    for i in range(V):
        keep = [j for j in range(V) if j != i]
        params, r, t = least_squares_refine(obs.subset(keep), camera.model, camera.params, rvecs[keep], tvecs[keep],
                                            free=camera.free)
        projections.append(shifted_projection(camera, params, rvecs[keep], tvecs[keep], r, t, pixels, distance))
    q = np.stack(projections)  # (V, N, 2)
    d = q - q.mean(axis=0)
    return (V - 1) / V * np.einsum("vni,vnj->nij", d, d)


def typical_distance(obs, rvecs, tvecs) -> float:
    """The median distance of the corners from the camera's centre (the calibration's length unit)."""
    R = rotations(rvecs)
    t = np.asarray(tvecs, float).reshape(-1, 3)
    return float(np.median(np.concatenate([np.linalg.norm(p @ R[i].T + t[i], axis=1)
                                           for i, p in enumerate(obs.object_points)])))


def is_covariance_shaped(covariance, camera) -> bool:
    """Whether ``covariance`` is a finite (D+6)² matrix of numbers for ``camera`` (PSD or not)."""
    try:
        cov = np.asarray(covariance, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    size = camera.model.n_params + 6
    return cov.shape == (size, size) and bool(np.isfinite(cov).all())


def cell_summary(grid: dict, cells=(6, 4)) -> np.ndarray:
    """The largest 1-σ (px) of an :func:`uncertainty_map` in each cell of a ``cols × rows`` grid
    of the image (the coverage grid of :func:`uwcalib.diagnostics.coverage`), (rows, cols)."""
    u, v, sigma = grid["u"], grid["v"], grid["sigma"]
    width, height = u[-1] + 1, v[-1] + 1
    col = np.clip((u / width * cells[0]).astype(int), 0, cells[0] - 1)
    row = np.clip((v / height * cells[1]).astype(int), 0, cells[1] - 1)
    out = np.full((cells[1], cells[0]), np.nan)
    for r in range(cells[1]):
        for c in range(cells[0]):
            block = sigma[np.ix_(row == r, col == c)]
            if np.isfinite(block).any():
                out[r, c] = np.nanmax(block)
    return out


def format_map(grid: dict, cells=(6, 4), empty_cells=()) -> str:
    """Text summary of an :func:`uncertainty_map`: median / max and where, then the per-cell max
    (``*`` marks a coverage cell with no corner)."""
    sigma = grid["sigma"]
    d = grid["distance"]
    at = f"at {'infinity' if np.isinf(d) else f'distance {d:.4g}'}"
    if not np.isfinite(sigma).any():
        return f"{at}: no pixel of the grid has a ray the model projects back (no uncertainty to show)"
    where = np.unravel_index(np.nanargmax(sigma), sigma.shape)
    centre = sigma[sigma.shape[0] // 2, sigma.shape[1] // 2]
    lines = [f"{at}: 1-sigma projection uncertainty (worst direction, px) "
             f"median {np.nanmedian(sigma):.3g}, centre {_figure(centre)}, max {np.nanmax(sigma):.3g} at pixel "
             f"({grid['u'][where[1]]:.0f}, {grid['v'][where[0]]:.0f})",
             f"  max per cell of a {cells[0]}x{cells[1]} grid (rows top to bottom; * = no corner in the cell; "
             "- = no ray):"]
    empty = {tuple(c) for c in empty_cells}
    for r, row in enumerate(cell_summary(grid, cells)):
        lines.append(("   " + " ".join(f"{_figure(v):>7}{'*' if (c, r) in empty else ' '}"
                                       for c, v in enumerate(row))).rstrip())
    return "\n".join(lines)


def _figure(value) -> str:
    """A 1-σ for the text: 3 significant digits, ``-`` where there is none (no ray)."""
    return f"{value:.3g}" if np.isfinite(value) else "-"
