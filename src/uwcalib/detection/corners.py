"""Sub-pixel chessboard corner refinement: a blurred X-junction model fitted per corner.

:func:`refine_corners` takes the coarse corners of a detected board (``findChessboardCorners`` or
``findChessboardCornersSB``) and returns refined positions and a per-corner 1-σ uncertainty.

1. **Support adapted to each corner.** Every corner's support is set by its own grid spacing
   (the distance to its nearest grid neighbour, of the 8 around it), so squares that shrink
   toward a fisheye's edge or under foreshortening get smaller windows; no window is tuned per
   data set.
2. **A start the grid agrees with.** ``cv2.cornerSubPix`` is run with a half-window of 0.4 × the
   spacing. Where that lands further than :data:`SUSPECT_MISS` × the spacing from where the
   corner's grid neighbours put it (a homography fitted to the block around it, the corner
   itself left out), half-windows of 0.3 and 0.5 × are tried too and the candidate nearest the
   prediction is kept: small windows are noise-limited and fail on blurred boards, large ones
   can jump to a neighbouring corner or stay on a grossly misplaced coarse corner — a criterion
   the data answer, not a tuned window.
3. **A model fitted over the whole neighbourhood.** Within a disc of radius 0.5 × the spacing
   the image is fitted, by Levenberg–Marquardt on the raw pixels, with a blurred X-junction::

       I(x) = a + b · erf(d1 / (√2 s)) · erf(d2 / (√2 s)) + gx · dx + gy · dy

   ``d1, d2`` the signed distances of pixel x to the two edges through the corner (their
   directions free, so any perspective or shear), ``s`` the blur, ``a, b`` the level and contrast,
   ``gx, gy`` an illumination gradient (underwater lighting is never even). This is the
   least-squares (maximum-likelihood under Gaussian pixel noise) estimator, using every pixel of
   the neighbourhood rather than the gradients alone, so it degrades slowly with noise: it is
   what makes turbid-water corners usable. The model is point-symmetric about the corner, as is
   a real X-junction under a locally affine map, so an unmodelled (symmetric) blur shape leaves
   no bias. Edge curvature does: a straight-line fit to an edge bent by κ (1/px) over a disc of
   radius R sits about κR²/3 off its tangent (the mean of t² along it), and the corner moves
   with it (at the edge of a fisheye image, κ ≈ 1/200–1/500 px⁻¹ and R ≈ 8 px: an estimated
   0.04–0.1 px; not corrected).
   The pass over the disc evaluates erf and its Gaussian from one exponential
   (:func:`_erf_gauss`); the fit runs on every 2nd pixel and row until a step moves the corner
   less than 0.05 px, then on every pixel until 0.01 px (the estimate is the dense fit's: a
   sparse disc aliases sharp edges).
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

from ..models._common import solve_small

#: model-fit disc radius, × the corner's grid spacing
FIT_RADIUS = 0.5
#: cornerSubPix half-windows tried for the start, × the corner's grid spacing
START_WINDOWS = (0.3, 0.4, 0.5)
#: fit-disc radius limits, px. Larger discs were tried, sampled every 2nd or 3rd pixel to keep the
#: cost: that aliases sharp edges (measured on clean renders: worst corner 0.43 px with 40, 0.1 px with 20)
_MIN_RADIUS, _MAX_RADIUS = 3.0, 20.0
_NPARAM = 9
#: the fit stops at a step that would move the corner less than this, px, and takes it (measured:
#: stopping at 0.03 px instead leaves corners up to 0.025 px, p99 0.002–0.01 px, from these)
STEP_TOL = 0.01
#: the same for the first, sparse stage of the fit (every 2nd pixel and row)
COARSE_TOL = 0.05
#: a cornerSubPix start (0.4 × spacing) further than this from its grid prediction, × the
#: spacing, is suspect: the other START_WINDOWS are tried for it and the one nearest the prediction kept
SUSPECT_MISS = 0.15
#: corners :func:`refine_partial` needs: each one's neighbours must fit a homography (4 points)
MIN_PARTIAL_CORNERS = 5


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
    # h33 = 1 (the corner's own homogeneous weight: finite, it is in the image): 16 equations in 8
    # unknowns per corner, by batched normal equations
    rows_x = np.stack([u, v, one, zero, zero, zero, -x * u, -x * v], -1)
    rows_y = np.stack([zero, zero, zero, u, v, one, -y * u, -y * v], -1)
    M = np.concatenate([rows_x, rows_y], axis=1)  # (N, 16, 8)
    Mt = M.transpose(0, 2, 1)
    normal, rhs = Mt @ M, Mt @ np.concatenate([x, y], axis=1)[..., None]
    with np.errstate(all="ignore"):
        try:
            h = np.linalg.solve(normal, rhs)[..., 0]
        except np.linalg.LinAlgError:  # some block degenerate (collinear corners): no prediction for it alone
            h = np.full((len(M), 8), np.nan)
            good = np.linalg.cond(normal) < 1e12
            h[good] = np.linalg.solve(normal[good], rhs[good])[..., 0]
    pred = np.stack([h[:, 2], h[:, 5]], 1) * scale[:, 0] + centre[:, 0]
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
def _erf_gauss(z):  # pragma: no cover - compiled
    """(erf z, exp(−z²)) with one exponential: Abramowitz & Stegun 7.1.26, |error of erf| ≤ 1.5e-7
    (1e-5 grey levels at a contrast of 100: far below any image noise). Odd in z, as erf is, so
    the junction model stays point-symmetric and its approximation moves no corner."""
    x = abs(z)
    gauss = math.exp(-x * x)
    t = 1.0 / (1.0 + 0.3275911 * x)
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    e = 1.0 - poly * gauss
    return (e if z >= 0.0 else -e), gauss


@numba.njit(cache=True, fastmath={"reassoc", "contract"})
def _normal_matrix(Jt, e, n, A, g):  # pragma: no cover - compiled
    """A = Jᵀ J (9, 9) and g = Jᵀ e of the first ``n`` rows of Jᵀ ``Jt`` (9, ≥ n): dot products over
    contiguous rows, which the compiler vectorises (the reassociation it needs changes the sums
    only in their last bits)."""
    for i in range(_NPARAM):
        gi = 0.0
        for k in range(n):
            gi += Jt[i, k] * e[k]
        g[i] = gi
        for j in range(i + 1):
            aij = 0.0
            for k in range(n):
                aij += Jt[i, k] * Jt[j, k]
            A[i, j] = aij
            A[j, i] = aij


@numba.njit(cache=True)
def _pass(img, p, cx, cy, R, step, A, g, res, Jt, e):  # pragma: no cover - compiled
    """One pass over the fit disc (centre cx, cy, radius R px, every ``step``-th pixel and row) at
    parameters ``p``: the residual sum of squares and the pixel count; fills the normal matrix
    ``A`` (9, 9) and gradient ``g`` (9,) of the model below (the Jacobian's rows go to ``Jt``
    (9, ≥ pixels), the residuals to ``e``), and, when ``res`` is not empty, the residual image
    (2⌈R⌉+1)² (NaN outside the disc) for :func:`_lag1`.

    Model: I = a + b·erf(d1/√2s)·erf(d2/√2s) + gx·dx + gy·dy, p = (x, y, θ1, θ2, s, a, b, gx, gy),
    d_k = cos θ_k·dx + sin θ_k·dy the signed distance to edge k."""
    H, W = img.shape
    r = int(math.ceil(R))
    xi, yi = int(round(cx)), int(round(cy))
    c1, s1, c2, s2 = math.cos(p[2]), math.sin(p[2]), math.cos(p[3]), math.sin(p[3])
    s = p[4]
    inv = 1.0 / (math.sqrt(2.0) * s)
    k = math.sqrt(2.0 / math.pi) / s
    a0, b0, gx, gy = p[5], p[6], p[7], p[8]
    keep = res.shape[0] > 0
    if keep:
        res[:, :] = np.nan
    cost = 0.0
    n = np.int64(0)  # typed int64 from the start: a literal 0 compiled _normal_matrix for Literal[int](0) too
    R2 = R * R
    for y in range(max(0, yi - r), min(H, yi + r + 1), step):
        dy = y - p[1]
        for x in range(max(0, xi - r), min(W, xi + r + 1), step):
            if (x - cx) ** 2 + (y - cy) ** 2 > R2:
                continue
            value = img[y, x]
            if value != value:  # NaN: a pixel masked out (a ChArUco marker)
                continue
            dx = x - p[0]
            d1, d2 = c1 * dx + s1 * dy, c2 * dx + s2 * dy
            z1, z2 = d1 * inv, d2 * inv
            e1, q1 = _erf_gauss(z1)
            e2, q2 = _erf_gauss(z2)
            de1, de2 = b0 * k * q1 * e2, b0 * k * q2 * e1
            Jt[0, n] = -(de1 * c1 + de2 * c2) - gx
            Jt[1, n] = -(de1 * s1 + de2 * s2) - gy
            Jt[2, n] = de1 * (-s1 * dx + c1 * dy)
            Jt[3, n] = de2 * (-s2 * dx + c2 * dy)
            Jt[4, n] = -(de1 * d1 + de2 * d2) / s
            Jt[5, n] = 1.0
            Jt[6, n] = e1 * e2
            Jt[7, n] = dx
            Jt[8, n] = dy
            r_ = value - (a0 + b0 * e1 * e2 + gx * dx + gy * dy)
            e[n] = r_
            cost += r_ * r_
            if keep:
                res[y - yi + r, x - xi + r] = r_
            n += 1
    _normal_matrix(Jt, e, n, A, g)
    return cost, n


@numba.njit(cache=True)
def _lag1(res):  # pragma: no cover - compiled
    """Mean lag-1 autocorrelation (horizontal and vertical) of a residual image (NaN = no pixel)."""
    side = res.shape[0]
    num, den = 0.0, 0.0
    for i in range(side):
        for j in range(side):
            v = res[i, j]
            if v != v:
                continue
            den += v * v
            if j + 1 < side and res[i, j + 1] == res[i, j + 1]:
                num += 0.5 * v * res[i, j + 1]
            if i + 1 < side and res[i + 1, j] == res[i + 1, j]:
                num += 0.5 * v * res[i + 1, j]
    if den <= 0.0:
        return 0.0
    return num / den


@numba.njit(cache=True)
def _copy(src, dst):  # pragma: no cover - compiled
    """dst ← src, element by element (1-D or 2-D, the same shape): a slice assignment compiles numba's
    shape-mismatch message, 2-4 s per call site (measured, issue 21)."""
    flat_src, flat_dst = src.reshape(-1), dst.reshape(-1)
    for i in range(flat_src.shape[0]):
        flat_dst[i] = flat_src[i]


@numba.njit(cache=True, error_model="numpy")
def _solve(M, b):  # pragma: no cover - compiled
    """x with M x = b, M (n, n), b (n,), on copies (:func:`uwcalib.models._common.solve_small`:
    numba's ``np.linalg.solve`` and ``lstsq`` took 40 s to compile in :func:`fit_all` for 9 × 9
    systems, measured in issue 21). A singular M gives NaN, which :func:`_refine` reads as a
    failed fit (where ``solve`` raised)."""
    n = b.shape[0]
    x = np.empty(n)
    if not solve_small(M.copy(), b.copy(), x):
        for i in range(n):
            x[i] = np.nan
    return x


@numba.njit(cache=True)
def _lm(img, p, cx, cy, R, step, iters, tol, work):  # pragma: no cover - compiled
    """Levenberg–Marquardt on the model of :func:`_pass` from ``p`` (updated in place) at pixel
    step ``step``; returns (cost, n). It stops when a step would move the corner less than ``tol``
    px (and change the blur by less than 10 %) with the damping no larger than at the start (after
    a rejected step a small step only means a large damping): that step is taken without another
    pass, and ``A``, ``g``, ``res`` and the cost are those of the pass before it. work: the
    caller's arrays (A, g, res, trial_res, Jt, e), A and g written for it."""
    A, g, res, trial_res, Jt, e = work
    lam = 1e-3
    q = p.copy()
    A2 = np.empty((_NPARAM, _NPARAM))
    g2 = np.empty(_NPARAM)
    M = np.empty((_NPARAM, _NPARAM))
    cost, n = np.inf, 0
    # one pass per iteration, at the trial point q (the first at p): one call site of _pass, which
    # the compiler inlines (two took 10 s to compile)
    for it in range(iters + 1):
        cq, nq = _pass(img, q, cx, cy, R, step, A2, g2, trial_res, Jt, e)
        if it == 0 or (cq < cost and nq == n):
            _copy(q, p)
            _copy(A2, A)
            _copy(g2, g)
            _copy(trial_res, res)
            cost, n = cq, nq
            if it > 0:
                lam *= 0.3
        else:
            lam *= 10.0
            if lam > 1e6:
                break
        if it == iters:
            break
        _copy(A, M)
        for a in range(_NPARAM):
            M[a, a] += lam * (A[a, a] + 1e-12)
        delta = _solve(M, g)
        for a in range(_NPARAM):
            q[a] = p[a] + delta[a]
        q[4] = min(max(q[4], 0.3), 0.5 * R)
        if lam <= 1e-3 and abs(delta[0]) < tol and abs(delta[1]) < tol and abs(q[4] - p[4]) < 0.1 * p[4]:
            _copy(q, p)  # small because converged, not because damped after a rejected step
            break
    return cost, n


@numba.njit(cache=True, nogil=True)
def fit_all(img, starts, a1, a2, radii, s0, iters, out):  # pragma: no cover - compiled
    """Fit every corner (see :func:`fit_xjunctions`), serially: images are refined in parallel
    (one per thread, :func:`uwcalib.detection.detect`), which keeps both cores busy whatever the
    board size and does not oversubscribe a busy machine."""
    N = starts.shape[0]
    none = np.empty((0, 0))
    A = np.zeros((_NPARAM, _NPARAM))
    g = np.zeros(_NPARAM)
    unit_x, unit_y = np.zeros(_NPARAM), np.zeros(_NPARAM)
    unit_x[0], unit_y[1] = 1.0, 1.0
    for i in range(N):
        cx, cy, R = starts[i, 0], starts[i, 1], radii[i]
        p = np.zeros(_NPARAM)
        p[0], p[1], p[2], p[3], p[4] = cx, cy, a1[i], a2[i], s0
        # the linear parameters (a, b, gx, gy) by least squares, the others held: with them at 0
        # the pass's g holds J^T I for their columns. Then LM on every 2nd pixel and row to
        # COARSE_TOL, and on every pixel (the estimate: a sparse disc aliases sharp edges)
        coarse = 2 if R >= 6.0 else 1
        side = 2 * int(math.ceil(R)) + 1
        Jt, e = np.empty((_NPARAM, side * side)), np.empty(side * side)
        _pass(img, p, cx, cy, R, coarse, A, g, none, Jt, e)
        linear = A[5:, 5:].copy()
        for a in range(4):
            linear[a, a] += 1e-9
        p_linear = _solve(linear, g[5:].copy())
        for a in range(4):
            p[5 + a] = p_linear[a]
        res, trial_res = np.empty((side, side)), np.empty((side, side))
        cost, n = 0.0, 0
        # one call site of _lm with one type of step: each call site is inlined and a literal step
        # is another specialisation (measured: 9 s of compilation each)
        for fine in (False, True):
            if fine or coarse > 1:
                cost, n = _lm(img, p, cx, cy, R, 1 if fine else coarse, iters, STEP_TOL if fine else COARSE_TOL,
                              (A, g, res if fine else none, trial_res if fine else none, Jt, e))
        for a in range(_NPARAM):
            out[i, a] = p[a]
        out[i, _NPARAM] = cost
        out[i, _NPARAM + 1] = n
        dof = max(n - _NPARAM, 1)
        # the position's variances: the first two columns of A^-1, scaled by the residual variance
        var_x, var_y = _solve(A, unit_x)[0], _solve(A, unit_y)[1]
        out[i, _NPARAM + 2] = math.sqrt(max(0.5 * (var_x + var_y) * cost / dof, 0.0))
        out[i, _NPARAM + 3] = _lag1(res)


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
    # always float64 (an 8-bit image's values exactly): one compiled fit_all, not one per image dtype
    # (the 8-bit chessboard and the masked float ChArUco image each compiled the whole fit: measured
    # on a fresh numba cache, loaded machine, 103 s for the first and 29 s more for the second)
    fit_all(np.ascontiguousarray(gray, dtype=np.float64), starts, a1, a2,
            np.ascontiguousarray(radii, dtype=np.float64), 1.5, int(iters), out)
    rho = out[:, _NPARAM + 3]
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
    start = subpix(gray8, corners, START_WINDOWS[1] * scale * spacing)
    predicted = predict(start)
    start_miss = np.linalg.norm(start - predicted, axis=1)
    suspect = np.flatnonzero(start_miss > SUSPECT_MISS * spacing)
    if len(suspect):  # blur or a neighbour pulled the window: the candidate the grid agrees with
        others = [f for f in START_WINDOWS if f != START_WINDOWS[1]]
        candidates = np.stack([start[suspect]] + [subpix(gray8, corners[suspect], f * scale * spacing[suspect])
                                                  for f in others])  # (C, S, 2)
        miss = np.linalg.norm(candidates - predicted[suspect][None], axis=-1)
        pick = np.argmin(miss, axis=0)
        start[suspect] = candidates[pick, np.arange(len(suspect))]
        start_miss[suspect] = miss[pick, np.arange(len(suspect))]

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
