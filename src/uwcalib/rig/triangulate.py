"""Points from their pixels in two or more cameras of a rig, with their covariance.

Start: the midpoint of the rays (the point nearest every camera's ray in the least-squares sense,
Σ_c (I − d_c d_cᵀ)(X − o_c) = 0, each ray from the camera's own ``unproject``: a housing's
start on the port's outer surface), then Gauss–Newton on the reprojection error through each
camera's ``project`` (Hartley & Zisserman 2004, §12.5: the maximum-likelihood point under
Gaussian pixel noise).

Covariance (N, 3, 3), to first order: the pixel noise, σ² (AᵀA)⁻¹ with A = ∂r/∂X the stacked
(2K × 3) Jacobian of the point's reprojection residuals, plus the calibration's, G Σ_θ Gᵀ with
G = −(AᵀA)⁻¹ Aᵀ B, B = ∂r/∂θ over the lens parameters and rig transforms and Σ_θ the rig's
covariance (Hartley & Zisserman §5.2.1, the implicit function's propagation).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError


class Points(np.ndarray):
    """(N, 3) points in the first camera's frame with ``.covariance`` (N, 3, 3) (board unit²),
    ``.rms_px`` (N,) their reprojection rms, ``.n_cameras`` (N,) how many cameras saw each;
    ``.pixel_covariance`` (N, 3, 3), the pixel noise's part alone, and ``.calibration_jacobian``
    (N, 3, P) = dX/dθ over the rig's calibration parameters (None without the rig's covariance):
    what correlates two points through the calibration (:func:`lengths`)."""

    covariance: np.ndarray
    pixel_covariance: np.ndarray
    calibration_jacobian: np.ndarray | None
    rms_px: np.ndarray
    n_cameras: np.ndarray

    def __array_finalize__(self, obj):
        for name in ("covariance", "pixel_covariance", "calibration_jacobian", "rms_px", "n_cameras"):
            if not hasattr(self, name):
                setattr(self, name, getattr(obj, name, None))


_GAUSS_NEWTON_STEPS = 20


def _check_pixels(rig, pixels) -> tuple[list[str], np.ndarray]:
    if not isinstance(pixels, dict) or not pixels:
        raise InputError("triangulate: give {camera name: pixels (N, 2)}")
    names = []
    for name in pixels:
        if name not in rig.cameras:
            raise InputError(f"triangulate: no camera called {name!r} in the rig ({', '.join(rig.names)})")
        names.append(name)
    arrays = []
    for name in names:
        try:
            px = np.asarray(pixels[name], float)
        except (TypeError, ValueError):
            raise InputError(f"triangulate: camera {name}: pixels must be numbers, (N, 2)") from None
        if px.ndim == 1 and px.shape == (2,):
            px = px[None]
        if px.ndim != 2 or px.shape[1] != 2:
            raise InputError(f"triangulate: camera {name}: pixels must have shape (N, 2), got {px.shape}")
        arrays.append(px)
    if len({len(a) for a in arrays}) != 1:
        raise InputError("triangulate: every camera's pixels need the same number of points (NaN where a camera "
                         "missed one): " + ", ".join(f"{n} {len(a)}" for n, a in zip(names, arrays)))
    return names, np.stack(arrays)  # (K, N, 2)


def triangulate(rig, pixels: dict, sigma_px: float | None = None, calibration: bool = True) -> Points:
    """``pixels``: {camera name: (N, 2)} (a row of NaN where that camera did not see the point);
    every point needs two cameras. A point whose pixels fall outside a model's domain in all but
    one camera comes back NaN (its covariance too). sigma_px: the pixel noise per coordinate (default: the rig's
    residual σ). calibration: add the rig's parameter covariance to the points'. → :class:`Points`."""
    names, px = _check_pixels(rig, pixels)
    K, N = px.shape[:2]
    seen = np.isfinite(px).all(axis=2)  # (K, N)
    counts = seen.sum(axis=0)
    if N and counts.min() < 2:
        raise InputError(f"triangulate: point {int(np.argmin(counts))} is seen by {int(counts.min())} camera(s); "
                         "it needs two")
    X = _midpoint(rig, names, px, seen)
    good = np.isfinite(X).all(axis=1)  # the rays met (not NaN: pixels inside every model's domain)
    for _ in range(_GAUSS_NEWTON_STEPS):
        r, A, _, used = _linearise(rig, names, px, seen, np.where(good[:, None], X, 0.0), want_b=False)
        good &= used >= 2
        H = np.einsum("nri,nrj->nij", A, A)[good]
        g = np.einsum("nri,nr->ni", A, r)[good]
        step = -np.linalg.solve(H, g[..., None])[..., 0]
        X[good] = X[good] + step
        if np.all(np.abs(step) <= 1e-10 * (1.0 + np.abs(X[good]))):
            break
    X[~good] = np.nan
    r, A, B, used = _linearise(rig, names, px, seen, np.where(good[:, None], X, 0.0),
                               want_b=calibration and rig.covariance is not None)
    H_inv = np.full((N, 3, 3), np.nan)
    H_inv[good] = np.linalg.inv(np.einsum("nri,nrj->nij", A[good], A[good]))
    if sigma_px is None:
        sigma_px = rig.covariance["sigma_px"] if rig.covariance is not None else rig.rms / np.sqrt(2.0)
    pixel_cov = float(sigma_px) ** 2 * H_inv
    cov, G = pixel_cov, None
    if B is not None:
        G = -np.einsum("nij,nrj,nrp->nip", H_inv, A, B)  # (N, 3, P)
        cov = cov + np.einsum("nip,pq,njq->nij", G, rig.covariance["matrix"], G)
    out = X.view(Points)
    out.covariance = cov
    out.pixel_covariance = pixel_cov
    out.calibration_jacobian = G
    out.rms_px = np.sqrt((r ** 2).sum(axis=1) / np.maximum(used, 1))
    out.n_cameras = used
    return out


def _to_reference(rig, name, points):
    """Camera ``name``'s frame → the first camera's: x_0 = Rᵀ (x − t)."""
    R, t = rig.extrinsics[name]
    return (points - t) @ R


def _midpoint(rig, names, px, seen) -> np.ndarray:
    N = px.shape[1]
    lhs, rhs = np.zeros((N, 3, 3)), np.zeros((N, 3))
    for k, name in enumerate(names):
        ok = seen[k]
        origins, directions = rig.cameras[name].unproject(np.where(ok[:, None], px[k], 0.0))
        R, _ = rig.extrinsics[name]
        o = _to_reference(rig, name, origins)
        d = directions @ R
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]  # (N, 3, 3)
        use = ok & np.isfinite(d).all(axis=1)
        lhs[use] += P[use]
        rhs[use] += np.einsum("nij,nj->ni", P[use], o[use])
    return np.linalg.solve(lhs + 1e-12 * np.eye(3), rhs[..., None])[..., 0]


def _linearise(rig, names, px, seen, X, want_b: bool):
    """Residuals r (N, 2K), their Jacobian A = ∂r/∂X (N, 2K, 3), B = ∂r/∂θ (N, 2K, P) over the
    rig's calibration parameters (the order of its covariance) or None, and how many cameras each
    point's rows use (N,); rows of a camera that did not see the point (or whose model's domain
    it is outside) are zero."""
    import cv2

    N, K = X.shape[0], len(names)
    r, A = np.zeros((N, 2 * K)), np.zeros((N, 2 * K, 3))
    P = len(rig.covariance["names"]) if want_b else 0
    B = np.zeros((N, 2 * K, P)) if want_b else None
    columns = calibration_columns(rig) if want_b else None
    used = np.zeros(N, int)
    for k, name in enumerate(names):
        cam = rig.cameras[name]
        R, t = rig.extrinsics[name]
        p = X @ R.T + t
        uv, J_point, J_params, ok = cam.model.jacobians(cam.params, p)
        use = seen[k] & ok & np.isfinite(uv).all(axis=1)
        used += use
        rows = slice(2 * k, 2 * k + 2)
        r[use, rows] = uv[use] - px[k, use]
        A[use, rows] = J_point[use] @ R
        if want_b:
            intr_cols, rig_cols = columns[name]
            B[np.ix_(use, np.arange(2 * k, 2 * k + 2), intr_cols)] = J_params[use][:, :, cam.free]
            if rig_cols is not None:
                rvec = cv2.Rodrigues(R)[0]
                _, jac = cv2.Rodrigues(rvec)
                dR = np.asarray(jac).reshape(3, 3, 3)  # [k, row, col]
                d_p_d_rvec = np.einsum("kij,nj->nik", dR, X)
                B[np.ix_(use, np.arange(2 * k, 2 * k + 2), rig_cols[:3])] = (J_point @ d_p_d_rvec)[use]
                B[np.ix_(use, np.arange(2 * k, 2 * k + 2), rig_cols[3:])] = J_point[use]
    return r, A, B, used


def calibration_columns(rig) -> dict:
    """Per camera: (the columns of its free lens parameters, of its (rvec, t) or None) in the rig's
    covariance (:attr:`Rig.covariance` ``names``: ``camera.parameter``, ``camera.rig_rx`` …)."""
    index = {n: i for i, n in enumerate(rig.covariance["names"])}
    out = {}
    for name in rig.names:
        cam = rig.cameras[name]
        intr = np.array([index[f"{name}.{p}"] for p, f in zip(cam.param_names, cam.free) if f], int)
        rig_cols = None
        if name != rig.reference:
            rig_cols = np.array([index[f"{name}.rig_{a}"] for a in ("rx", "ry", "rz", "tx", "ty", "tz")], int)
        out[name] = (intr, rig_cols)
    return out


def lengths(rig, pixels_a: dict, pixels_b: dict, sigma_px: float | None = None):
    """Distances between point pairs (a fish's head and tail) → (lengths (N,), 1-σ (N,)), board unit.

    pixels_a, pixels_b: {camera: (N, 2)} of the pairs' ends. The σ propagates both ends' pixel
    noise (independent) and the rig's calibration covariance Σ_θ, which moves both ends together:
    σ² = uᵀ(Σ_a + Σ_b)u + (uᵀ(G_a − G_b)) Σ_θ (uᵀ(G_a − G_b))ᵀ with u the unit vector a − b and
    G = dX/dθ (:class:`Points`); adding the ends' full covariances instead would ignore that the
    calibration's error is mostly a common shift and overstate σ several times."""
    return lengths_between(rig, triangulate(rig, pixels_a, sigma_px=sigma_px),
                           triangulate(rig, pixels_b, sigma_px=sigma_px))


def lengths_between(rig, a: Points, b: Points, index_a=None, index_b=None):
    """:func:`lengths` of already triangulated points: between ``a[index_a]`` and ``b[index_b]``
    (index arrays (N,); default: all, pairwise) → (lengths (N,), 1-σ (N,)). A point in several
    pairs is triangulated once (``a`` and ``b`` may be the same :class:`Points`)."""
    ia = slice(None) if index_a is None else np.asarray(index_a, int)
    ib = slice(None) if index_b is None else np.asarray(index_b, int)
    d = np.asarray(a)[ia] - np.asarray(b)[ib]
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-300)[:, None]
    var = np.einsum("ni,nij,nj->n", u, a.pixel_covariance[ia] + b.pixel_covariance[ib], u)
    if a.calibration_jacobian is not None:
        g = np.einsum("ni,nip->np", u, a.calibration_jacobian[ia] - b.calibration_jacobian[ib])
        var = var + np.einsum("np,pq,nq->n", g, rig.covariance["matrix"], g)
    return length, np.sqrt(var)
