"""Sub-pixel chessboard corner refinement: a blurred X-junction model fitted per corner.

:func:`refine_corners` takes the coarse corners of a detected board (``findChessboardCorners`` or
``findChessboardCornersSB``) and returns refined positions and a per-corner 1-σ uncertainty.

1. **Support adapted to each corner.** Every corner's support is set by its own grid spacing
   (the distance to its nearest grid neighbour, of the 8 around it), so squares that shrink
   toward a fisheye's edge or under foreshortening get smaller windows; no window is tuned per
   data set.
2. **A start the grid agrees with.** ``cv2.cornerSubPix`` is run with half-windows of 0.3, 0.4
   and 0.5 × the spacing. Small windows are noise-limited and fail on blurred boards; large ones
   can jump to a neighbouring corner or stay on a grossly misplaced coarse corner. Per corner the
   candidate nearest to where its grid neighbours put it (a homography fitted to the 5 × 5 block
   around it, the corner itself left out) is kept: a criterion the data answer, not a tuned
   window.
3. **A model fitted over the whole neighbourhood.** Within a disc of radius 0.5 × the spacing
   the image is fitted, by Levenberg–Marquardt on the raw pixels, with a blurred X-junction::

       I(x) = a + b · erf(d1 / (√2 s)) · erf(d2 / (√2 s)) + gx · dx + gy · dy

   ``d1, d2`` the signed distances of pixel x to the two edges through the corner (their
   directions free, so any perspective or shear), ``s`` the blur, ``a, b`` the level and contrast,
   ``gx, gy`` an illumination gradient (underwater lighting is never even). This is the
   least-squares (maximum-likelihood under Gaussian pixel noise) estimator, using every pixel of
   the neighbourhood rather than the gradients alone, so it degrades slowly with noise: it is
   what makes turbid-water corners usable. The model is point-symmetric about the corner, as is
   a real X-junction under any smooth local distortion (curved edges included, to second
   order), so unmodelled blur shape or edge curvature leaves no first-order bias.
4. **Uncertainty.** ``sigma`` is the 1-σ standard error of the fitted position, px, per axis (the
   mean of the x and y variances of ``σ̂² (JᵀJ)⁻¹``, σ̂² the residual variance of the fit),
   inflated by the residual correlation between neighbouring pixels (noise after blur,
   demosaicing or JPEG is not white; see :func:`_correlation_factor`). It grows with noise and
   blur and shrinks with contrast and support. A corner whose fit fails (no saddle, moved more
   than a quarter of the spacing, blur out of range) keeps its grid-consistent ``cornerSubPix``
   start, with ``sigma`` = the distance from that start to the grid prediction (at least 0.1 px).

References read for this design: ROCHADE (Placht et al., ECCV 2014: per-corner support from the
local square size, saddle point of a smoothed image), libcbdetect (Geiger et al., ICRA 2012:
gradient-orthogonality refinement with edge orientations), Urban et al. 2015 (improved
OCamCalib: ROCHADE's refinement for fisheye images) and mrcal's mrgingham (saddle fit on a
downsampled, blurred image, with per-corner decimation level as a quality signal).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: model-fit disc radius, × the corner's grid spacing
FIT_RADIUS = 0.5
#: cornerSubPix half-windows tried for the start, × the corner's grid spacing
START_WINDOWS = (0.3, 0.4, 0.5)
#: fit-disc radius limits, px. The upper one is MAX_DENSE_RADIUS: a sparser (strided) disc aliases
#: sharp edges (measured on clean renders: worst corner 0.43 px with 40, 0.1 px with 20)
_MIN_RADIUS, _MAX_RADIUS = 3.0, 20.0
_NPARAM = 9
#: corners :func:`refine_partial` needs: each one's neighbours must fit a homography (4 points)
MIN_PARTIAL_CORNERS = 5
#: fit discs up to this radius (px) use every pixel; larger ones every k-th pixel and row
MAX_DENSE_RADIUS = 20.0


def grid_spacing(corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Per corner, the distance (px) to its nearest grid neighbour of the 8 around it, (N,)."""
    cols, rows = pattern
    g = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    best = np.full((rows, cols), np.inf)
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        ia, ja = np.s_[: rows - dr], np.s_[max(0, -dc): cols - max(0, dc)]
        ib, jb = np.s_[dr:], np.s_[max(0, -dc) + dc: cols - max(0, dc) + dc]
        d = np.linalg.norm(g[ia, ja] - g[ib, jb], axis=-1)
        best[ia, ja] = np.minimum(best[ia, ja], d)
        best[ib, jb] = np.minimum(best[ib, jb], d)
    return best.ravel()


def subpix(gray: np.ndarray, corners: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``cv2.cornerSubPix`` with a half-window per corner (px, integer ≥ 2), (N, 2)."""
    import cv2

    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    pts = np.asarray(corners, dtype=np.float32).reshape(-1, 2)
    out = pts.copy()
    half = np.clip(np.round(half), 2, 30).astype(int)
    for h in np.unique(half):
        idx = np.flatnonzero(half == h)
        out[idx] = cv2.cornerSubPix(gray, pts[idx].reshape(-1, 1, 2).copy(), (int(h), int(h)), (-1, -1),
                                    criteria).reshape(-1, 2)
    return out.astype(np.float64)


def grid_prediction(corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Where each corner's neighbours put it, (N, 2): a homography (direct linear transform, all
    corners at once) from the grid indices of the 3 × 3 block around it — shifted inward at the
    board's border — to their pixels, the corner itself left out."""
    cols, rows = pattern
    c = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    r0, c0 = np.clip(i - 1, 0, rows - 3), np.clip(j - 1, 0, cols - 3)
    di, dj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    bi = (r0[..., None, None] + di).reshape(rows * cols, 9)
    bj = (c0[..., None, None] + dj).reshape(rows * cols, 9)
    own = (bi == i.reshape(-1, 1)) & (bj == j.reshape(-1, 1))
    order = np.argsort(own, axis=1, kind="stable")[:, :8]  # the 8 others
    bi, bj = np.take_along_axis(bi, order, 1), np.take_along_axis(bj, order, 1)
    # normalised source coordinates (grid indices relative to the corner) and targets
    u, v = (bj - j.reshape(-1, 1)).astype(float), (bi - i.reshape(-1, 1)).astype(float)
    xy = c[bi, bj]
    centre = xy.mean(axis=1, keepdims=True)
    scale = np.linalg.norm(xy - centre, axis=-1).mean(axis=1)[:, None, None] + 1e-12
    x, y = ((xy - centre) / scale)[..., 0], ((xy - centre) / scale)[..., 1]
    one, zero = np.ones_like(u), np.zeros_like(u)
    rows_x = np.stack([u, v, one, zero, zero, zero, -x * u, -x * v, -x], -1)
    rows_y = np.stack([zero, zero, zero, u, v, one, -y * u, -y * v, -y], -1)
    _, _, vt = np.linalg.svd(np.concatenate([rows_x, rows_y], axis=1))
    h = vt[:, -1].reshape(-1, 3, 3)
    p = h[:, :, 2]  # the corner is at grid offset (0, 0)
    pred = p[:, :2] / p[:, 2:3] * scale[:, 0] + centre[:, 0]
    bad = ~np.isfinite(pred).all(axis=1)
    pred[bad] = c.reshape(-1, 2)[bad]
    return pred


def _edge_normals(corners: np.ndarray, pattern: tuple[int, int]):
    """Initial normals of the two edges through each corner: perpendicular to the grid rows and
    columns there (radians), (N,), (N,)."""
    cols, rows = pattern
    g = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    along_row, along_col = np.gradient(g, axis=1), np.gradient(g, axis=0)
    a1 = np.arctan2(along_row[..., 1], along_row[..., 0]) + np.pi / 2
    a2 = np.arctan2(along_col[..., 1], along_col[..., 0]) + np.pi / 2
    return a1.ravel(), a2.ravel()



@numba.njit(cache=True)
def model_row(p, x, y, J):  # pragma: no cover - compiled
    dx, dy = x - p[0], y - p[1]
    c1, s1, c2, s2 = math.cos(p[2]), math.sin(p[2]), math.cos(p[3]), math.sin(p[3])
    s = p[4]
    d1, d2 = c1 * dx + s1 * dy, c2 * dx + s2 * dy
    z1, z2 = d1 / (math.sqrt(2.0) * s), d2 / (math.sqrt(2.0) * s)
    e1, e2 = math.erf(z1), math.erf(z2)
    k = math.sqrt(2.0 / math.pi) / s
    g1, g2 = k * math.exp(-z1 * z1), k * math.exp(-z2 * z2)
    de1, de2 = p[6] * g1 * e2, p[6] * e1 * g2
    J[0] = -(de1 * c1 + de2 * c2) - p[7]
    J[1] = -(de1 * s1 + de2 * s2) - p[8]
    J[2] = de1 * (-s1 * dx + c1 * dy)
    J[3] = de2 * (-s2 * dx + c2 * dy)
    J[4] = -(de1 * d1 + de2 * d2) / s
    J[5] = 1.0
    J[6] = e1 * e2
    J[7] = dx
    J[8] = dy
    return p[5] + p[6] * e1 * e2 + p[7] * dx + p[8] * dy

@numba.njit(cache=True)
def _stride(R):  # pragma: no cover - compiled
    """Pixel step within the fit disc: every pixel up to R = MAX_DENSE_RADIUS px, then sparser, so
    that a fit costs at most about π·MAX_DENSE_RADIUS² pixels."""
    return max(1, int(math.ceil(R / MAX_DENSE_RADIUS)))


@numba.njit(cache=True)
def accumulate(img, p, cx, cy, R, H, W, A, g, Jrow, want):  # pragma: no cover - compiled
    r = int(math.ceil(R))
    step = _stride(R)
    xi, yi = int(round(cx)), int(round(cy))
    cost = 0.0
    n = 0
    if want:
        A[:, :] = 0.0
        g[:] = 0.0
    for y in range(max(0, yi - r), min(H, yi + r + 1), step):
        for x in range(max(0, xi - r), min(W, xi + r + 1), step):
            if (x - cx) ** 2 + (y - cy) ** 2 > R * R:
                continue
            if img[y, x] != img[y, x]:  # NaN: a pixel masked out (a ChArUco marker)
                continue
            f = model_row(p, float(x), float(y), Jrow)
            res = img[y, x] - f
            cost += res * res
            n += 1
            if want:
                for a in range(_NPARAM):
                    g[a] += Jrow[a] * res
                    for b in range(a + 1):
                        A[a, b] += Jrow[a] * Jrow[b]
    if want:
        for a in range(_NPARAM):
            for b in range(a):
                A[b, a] = A[a, b]
    return cost, n

@numba.njit(cache=True)
def lag1(img, p, cx, cy, R, H, W, Jrow):  # pragma: no cover - compiled
    """Mean lag-1 autocorrelation of the residuals (horizontal and vertical)."""
    r = int(math.ceil(R))
    xi, yi = int(round(cx)), int(round(cy))
    side = 2 * r + 1
    res = np.full((side, side), np.nan)
    for y in range(max(0, yi - r), min(H, yi + r + 1)):
        for x in range(max(0, xi - r), min(W, xi + r + 1)):
            if (x - cx) ** 2 + (y - cy) ** 2 <= R * R:
                res[y - yi + r, x - xi + r] = img[y, x] - model_row(p, float(x), float(y), Jrow)
    num, den, cnt = 0.0, 0.0, 0
    for i in range(side):
        for j in range(side):
            v = res[i, j]
            if v != v:
                continue
            den += v * v
            cnt += 1
            if j + 1 < side and res[i, j + 1] == res[i, j + 1]:
                num += 0.5 * v * res[i, j + 1]
            if i + 1 < side and res[i + 1, j] == res[i + 1, j]:
                num += 0.5 * v * res[i + 1, j]
    if den <= 0.0:
        return 0.0
    return num / den

@numba.njit(cache=True, parallel=True)
def fit_all(img, starts, a1, a2, radii, s0, iters, out):  # pragma: no cover - compiled
    H, W = img.shape
    N = starts.shape[0]
    for i in numba.prange(N):
        cx, cy, R = starts[i, 0], starts[i, 1], radii[i]
        p = np.zeros(_NPARAM)
        p[0], p[1], p[2], p[3], p[4] = cx, cy, a1[i], a2[i], s0
        A = np.zeros((_NPARAM, _NPARAM))
        g = np.zeros(_NPARAM)
        Jrow = np.zeros(_NPARAM)
        # the linear parameters (a, b, gx, gy) by least squares, the others held
        accumulate(img, p, cx, cy, R, H, W, A, g, Jrow, True)
        L = A[5:, 5:] + 1e-9 * np.eye(4)
        # g holds J^T (I - f) with f using a = b = gx = gy = 0, i.e. J^T I: solve for them
        p[5:] = np.linalg.solve(L, g[5:])
        cost, n = accumulate(img, p, cx, cy, R, H, W, A, g, Jrow, True)
        lam = 1e-3
        q = np.empty(_NPARAM)
        A2 = np.zeros((_NPARAM, _NPARAM))
        g2 = np.zeros(_NPARAM)
        for _ in range(iters):
            M = A.copy()
            for a in range(_NPARAM):
                M[a, a] += lam * (A[a, a] + 1e-12)
            step = np.linalg.solve(M, g)
            q[:] = p + step
            q[4] = min(max(q[4], 0.3), 0.5 * R)
            cq, _n = accumulate(img, q, cx, cy, R, H, W, A2, g2, Jrow, True)
            if cq < cost:
                converged = cost - cq < 1e-6 * cost or (abs(step[0]) < 1e-3 and abs(step[1]) < 1e-3)
                p[:] = q
                A[:, :] = A2
                g[:] = g2
                cost = cq
                lam *= 0.3
                if converged:
                    break
            else:
                lam *= 10.0
                if lam > 1e6:
                    break
        out[i, :_NPARAM] = p
        out[i, _NPARAM] = cost
        out[i, _NPARAM + 1] = n
        dof = max(n - _NPARAM, 1)
        cov = np.linalg.pinv(A) * (cost / dof)
        out[i, _NPARAM + 2] = math.sqrt(max(0.5 * (cov[0, 0] + cov[1, 1]), 0.0))
        out[i, _NPARAM + 3] = lag1(img, p, cx, cy, R, H, W, Jrow)


def _correlation_factor(rho: np.ndarray) -> np.ndarray:
    """Inflation of a white-noise standard error for residuals with lag-1 correlation ``rho`` in x
    and y (a separable AR(1) field: variance of a mean × (1 + ρ) / (1 − ρ) per axis)."""
    rho = np.clip(rho, 0.0, 0.9)
    return (1.0 + rho) / (1.0 - rho)


def fit_xjunctions(gray: np.ndarray, starts: np.ndarray, normals: tuple[np.ndarray, np.ndarray], radii: np.ndarray,
                   iters: int = 20) -> dict:
    """Fit the blurred X-junction model around each start (N, 2) within ``radii`` (N,) px, from
    the initial edge normals ``normals`` ((N,), (N,) radians).

    Returns arrays: ``xy`` (N, 2), ``blur`` s px, ``contrast`` b, ``sigma`` 1-σ px per axis, ``cost``
    (weighted residual sum of squares), ``pixels`` used, ``rho`` residual lag-1 correlation.
    """
    starts = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 2)
    a1, a2 = (np.ascontiguousarray(a, dtype=np.float64) for a in normals)
    out = np.zeros((len(starts), _NPARAM + 4))
    fit_all(np.ascontiguousarray(gray, dtype=np.float64), starts, a1, a2,
                  np.ascontiguousarray(radii, dtype=np.float64), 1.5, int(iters), out)
    rho = out[:, _NPARAM + 3]
    stride = np.maximum(1, np.ceil(np.asarray(radii, dtype=np.float64) / MAX_DENSE_RADIUS).astype(int))
    rho = np.sign(rho) * np.abs(rho) ** stride  # the correlation at the pixel step the fit used
    return {"xy": out[:, :2].copy(), "blur": out[:, 4].copy(), "contrast": out[:, 6].copy(),
            "sigma": out[:, _NPARAM + 2] * _correlation_factor(rho), "cost": out[:, _NPARAM].copy(),
            "pixels": out[:, _NPARAM + 1].copy(), "rho": rho}


def refine_corners(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]):
    """Refined corners (N, 2) px and their 1-σ uncertainty (N,) px per axis; see the module doc.

    gray: the 8-bit (or float) grayscale image; corners: (N, 2) coarse inner corners in OpenCV's
    order (row by row), N = cols × rows of ``pattern``.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    return _refine(gray, corners, grid_spacing(corners, pattern), lambda ref: grid_prediction(ref, pattern),
                   lambda start: _edge_normals(start, pattern))


def refine_partial(gray: np.ndarray, corners: np.ndarray, grid_index: np.ndarray, clear: float = FIT_RADIUS,
                   fit_image: np.ndarray | None = None, fit_clear: float | None = None):
    """:func:`refine_corners` for any subset of a grid's corners (a ChArUco view, an occluded board).

    corners: (N, 2) coarse pixels; grid_index: (N, 2) integer (col, row) of each corner on the
    board's grid. The grid neighbours that :func:`refine_corners` reads off the full grid come
    here from a homography of the grid indices fitted, per corner, to the detected corners of
    the 5 × 5 block around it (the corner itself left out; all other corners when the block has
    fewer than 5): its prediction, its steps along the row and the column (the spacing and the
    edge directions). clear: the radius around a corner, × the spacing, holding nothing but
    the X-junction (0.5 on a chessboard; less on a ChArUco board, whose markers come closer) —
    the fit disc and the start windows scale with it. fit_image / fit_clear: the model is fitted
    to this float image instead, in a disc of fit_clear × the spacing (its NaN pixels — masked
    markers — left out of the fit); the start windows still scale with ``clear``.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    index = np.asarray(grid_index, dtype=np.float64).reshape(-1, 2)
    if len(corners) < MIN_PARTIAL_CORNERS:
        raise ValueError(f"refine_partial needs at least {MIN_PARTIAL_CORNERS} corners, got {len(corners)}")
    steps = local_grid_steps(corners, index)
    spacing = steps["spacing"]
    normals = (np.arctan2(steps["along_row"][:, 1], steps["along_row"][:, 0]) + np.pi / 2,
               np.arctan2(steps["along_col"][:, 1], steps["along_col"][:, 0]) + np.pi / 2)
    return _refine(gray, corners, spacing, lambda ref: local_grid_steps(ref, index)["predicted"],
                   lambda start: normals, clear, fit_image, fit_clear)


def local_grid_steps(corners: np.ndarray, grid_index: np.ndarray, half: int = 2) -> dict:
    """Per corner (N,): ``predicted`` (N, 2) where its neighbours put it, ``along_row`` /
    ``along_col`` (N, 2) the pixel step to the next corner of its row / column, ``spacing`` (N,)
    the shortest of the steps to its 8 neighbours; from a homography grid index → pixel fitted
    to the corners within ``half`` grid steps (itself excluded)."""
    import cv2

    n = len(corners)
    out = {"predicted": corners.copy(), "along_row": np.zeros((n, 2)), "along_col": np.zeros((n, 2))}
    overall, _ = cv2.findHomography(grid_index, corners, 0)
    if overall is None:
        raise ValueError("local_grid_steps: the corners' grid indices are degenerate (on one line?)")
    for k in range(n):
        near = np.abs(grid_index - grid_index[k]).max(axis=1) <= half
        near[k] = False
        if near.sum() < 5:
            near = np.ones(n, bool)
            near[k] = False
        H, _ = cv2.findHomography(grid_index[near], corners[near], 0)
        if H is None:
            H = overall
        probe = grid_index[k] + np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        q = np.c_[probe, np.ones(3)] @ H.T
        q = q[:, :2] / q[:, 2:3]
        out["predicted"][k] = q[0]
        out["along_row"][k], out["along_col"][k] = q[1] - q[0], q[2] - q[0]
    r, c = out["along_row"], out["along_col"]
    out["spacing"] = np.min(np.stack([np.linalg.norm(v, axis=1) for v in (r, c, r + c, r - c)]), axis=0)
    bad = ~np.isfinite(out["predicted"]).all(axis=1)
    out["predicted"][bad] = corners[bad]
    return out


def _refine(gray, corners, spacing, predict, normals_of, clear: float = FIT_RADIUS, fit_image=None,
            fit_clear: float | None = None):
    """The steps 2–4 of the module doc: ``predict(reference (N, 2)) -> (N, 2)`` the grid's
    prediction of each corner, ``normals_of(start (N, 2))`` its initial edge normals; the fit on
    ``fit_image`` (default ``gray``) within ``fit_clear`` (default ``clear``) × the spacing."""
    gray = np.asarray(gray)
    scale = clear / FIT_RADIUS
    gray8 = gray if gray.dtype == np.uint8 else np.clip(gray, 0, 255).astype(np.uint8)
    candidates = np.stack([subpix(gray8, corners, f * scale * spacing) for f in START_WINDOWS])  # (C, N, 2)
    reference = np.median(candidates, axis=0)
    predicted = predict(reference)
    miss = np.linalg.norm(candidates - predicted[None], axis=-1)  # (C, N)
    pick = np.argmin(miss, axis=0)
    start = candidates[pick, np.arange(len(corners))]
    start_miss = miss[pick, np.arange(len(corners))]

    radii = np.clip((clear if fit_clear is None else fit_clear) * spacing, _MIN_RADIUS, _MAX_RADIUS)
    fit = fit_xjunctions(gray if fit_image is None else fit_image, start, normals_of(start), radii)
    moved = np.linalg.norm(fit["xy"] - start, axis=1)
    ok = (
        np.isfinite(fit["xy"]).all(axis=1)
        & np.isfinite(fit["sigma"])
        & (moved <= 0.25 * spacing)
        & (fit["blur"] > 0.3)
        & (fit["blur"] < 0.5 * radii)
        & (np.abs(fit["contrast"]) > 0)
    )
    xy = np.where(ok[:, None], fit["xy"], start)
    sigma = np.where(ok, fit["sigma"], np.maximum(start_miss, 0.1))
    return xy, sigma
