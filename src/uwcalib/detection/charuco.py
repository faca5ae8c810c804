"""ChArUco corners in one image: OpenCV's detector, board-level decoding in turbid water, then
uwcalib's X-junction refinement.

``cv2.aruco.CharucoDetector`` finds the ArUco markers, identifies the board from their ids and
interpolates the chessboard corners between them (any part of the board: the view may be
occluded or leave the frame). Where that does not give every corner it is tried again on the
CLAHE-enhanced image (hazy water; as the chessboard detector's ``auto`` does), and then the
markers are decoded together on the board's lattice (:func:`decode_markers`: turbid water, where
single markers cannot be read; the corners of every decoded marker's square are then predicted
and kept if they refine to X-junctions) — on the markers' outlines, or where not even those are
found (a far board), on the board's squares found as a chessboard under blur
(:func:`decode_on_chessboard`). The attempt keeping the most corners wins.

Each corner's id gives its place on the grid, which is what :func:`uwcalib.corners.refine_partial`
needs to refine it like a chessboard corner: first in a disc that stays clear of the markers
(:func:`clear_radius`), then over the whole X-junction disc with the markers masked out of the
fit (:func:`markers_masked`), keeping per corner the fit with the smaller 1-σ; where that is
still above :data:`MODEL_FIT_BIAS_PX`, by fitting the board's own picture, markers and all
(:func:`board_model_fit`). Doubtful corners are dropped (:func:`_checked`).
"""

from __future__ import annotations

import functools

import numpy as np

from .corners import FIT_RADIUS, MIN_PARTIAL_CORNERS, local_grid_steps, refine_partial
from ..core.targets import Charuco
from ..core.threads import blas_on_one_thread
from .charuco_decode import LINK_TOLERANCE, BoardLayout, _on_one_line, _outlines, decode_markers, decode_on_chessboard
from .charuco_decode import rolled_quads  # noqa: F401  (moved; still importable from here)

#: a view needs at least this many ChArUco corners to be used (a pose has 6 unknowns)
MIN_CORNERS = max(6, MIN_PARTIAL_CORNERS)


def clear_radius(target: Charuco) -> float:
    """The radius around an inner corner, × the square, free of marker pixels: the marker sits
    (square − marker)/2 inside each white square, so its nearest point is √2 times that away."""
    return float(min(0.5, np.sqrt(2.0) * (target.square - target.marker) / 2.0 / target.square))


def detector_for(target: Charuco):
    """A ``cv2.aruco.CharucoDetector`` for the board (markers refined with the board's layout)."""
    import cv2

    params = cv2.aruco.CharucoParameters()
    params.tryRefineMarkers = True
    return cv2.aruco.CharucoDetector(target.opencv_board(), params)


@blas_on_one_thread
def find_charuco(gray: np.ndarray, target: Charuco, detector=None):
    """``(corners (M, 2) px or None, ids (M,) int or None, detail)`` of one grayscale image; the
    corners refined (:func:`refine_partial`) — with their 1-σ ``sigma`` (M,) px as a 4th item.

    Up to three attempts, each a later one only where the earlier left corners missing: OpenCV's
    detector on the image, on its CLAHE-enhanced version, and board-level decoding
    (:func:`decode_markers`, with OpenCV's markers that agree with it). Every attempt's corners
    are refined and checked (:func:`_checked`); the one keeping the most corners wins."""
    from .images import _clahe

    detector = detector_for(target) if detector is None else detector
    total = target.inner_corners[0] * target.inner_corners[1]
    attempts = []  # (corners, ids, sigma, detail, markers) per attempt that gave corners

    def attempt(found, how="", grown=None):
        corners, ids, marker_corners, marker_ids = found
        n_markers = 0 if marker_ids is None else len(marker_ids)
        if ids is None or len(ids) < MIN_CORNERS:
            n = 0 if ids is None else len(ids)
            return (f"{how}{n_markers} markers, {n} corners (needs {MIN_CORNERS})" if n_markers
                    else f"{how}no {target.dictionary} markers")
        result = _checked(gray, target, corners, ids, f"{how}{n_markers} markers", grown)
        if result[0] is not None:
            attempts.append(result + (len(result[1]),))
        return result[3]

    first = detector.detectBoard(gray)
    details = [attempt(first)]
    if first[1] is None or len(first[1]) < total:
        # hazy, low-contrast water: the markers on a CLAHE-enhanced image
        details.append(attempt(detector.detectBoard(_clahe(gray)), "CLAHE: "))
    if not attempts or max(a[-1] for a in attempts) < total:
        # turbid water: the markers decoded together, on the board's lattice
        # and where that leaves corners missing, on the lattice of the board's squares (a far board)
        layout = BoardLayout(target)
        for how, decode in (("board decoding", decode_markers), ("board decoding on the squares", decode_on_chessboard)):
            if attempts and max(a[-1] for a in attempts) >= total:
                break
            marker_corners, marker_ids, why = decode(gray, target, layout)
            if marker_corners is None:
                details.append(f"{how}: {why}")
                continue
            marker_corners, marker_ids = _with_agreeing(marker_corners, marker_ids, first[2], first[3], target)
            found = detector.detectBoard(gray, None, None, [m.reshape(1, 4, 2).astype(np.float32) for m in marker_corners],
                                         marker_ids.reshape(-1, 1).astype(np.int32))
            corners, ids, grown = _with_square_corners(found[0], found[1], marker_corners, marker_ids, target)
            details.append(attempt((corners, ids, marker_corners, marker_ids), f"{how} ({why}): ", grown))
    if not attempts:
        return None, None, "; ".join(details), None
    corners, ids, sigma, detail, _ = max(attempts, key=lambda a: a[-1])
    return corners, ids, detail, sigma


def _checked(gray, target: Charuco, corners, ids, detail: str, grown=None):
    """``(corners, ids, sigma, detail)`` — OpenCV's ChArUco corners refined
    (:func:`refine_partial`), the doubtful ones dropped; corners None when too few are left.
    grown: (N,) bool, the corners predicted from a single marker (:func:`_with_square_corners`),
    which must also be X-junctions once refined (:func:`uwcalib.detection.xcorner_scores`)."""
    from .images import XCORNER_MIN_SCORE, xcorner_scores

    ids = np.asarray(ids, dtype=np.int64).ravel()
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    grown = np.zeros(len(ids), bool) if grown is None else np.asarray(grown, bool)
    order = np.argsort(ids)
    ids, corners, grown = ids[order], corners[order], grown[order]
    if grown.any():
        # a corner predicted from one marker's outline may be hidden (an occluder, off the image)
        height, width = gray.shape[:2]
        inside = (corners[:, 0] >= 3) & (corners[:, 1] >= 3) & (corners[:, 0] <= width - 4) & (corners[:, 1] <= height - 4)
        ids, corners, grown = ids[inside], corners[inside], grown[inside]
        if len(ids) < MIN_CORNERS:
            return None, None, None, f"{detail}, {len(ids)} corners in the image"
    cols = target.inner_corners[0]
    grid_index = np.column_stack([ids % cols, ids // cols])
    if min(np.ptp(grid_index, axis=0)) == 0 or _on_one_line(grid_index):
        return None, None, None, f"{detail}, {len(ids)} corners on one line of the board"
    clear = clear_radius(target)
    refined, sigma = refine_partial(gray, corners, grid_index, clear)
    # again over the whole X-junction disc, the markers masked out of the fit (more pixels than the
    # marker-free disc: what blurred, noisy corners need); per corner, the fit with the smaller 1-σ
    masked = markers_masked(gray, refined, grid_index, target, clear)
    disagree = np.zeros(len(ids), bool)
    if masked is not None:
        wide, wide_sigma = refine_partial(gray, refined, grid_index, clear, masked, FIT_RADIUS)
        # the two fits estimate the same point: where they disagree beyond their 1-σ (3 σ + 0.05 px)
        # the model does not hold there (an occluder's edge across the disc, a marker in it)
        disagree = (np.linalg.norm(wide - refined, axis=1)
                    > DISAGREE_SIGMAS * np.sqrt(sigma**2 + wide_sigma**2) + DISAGREE_MIN_PX)
        better = wide_sigma < sigma
        refined, sigma = np.where(better[:, None], wide, refined), np.where(better, wide_sigma, sigma)
    # where those are uncertain (far, blurred boards), against the board's own picture around each
    # corner, markers and all: taken wherever it succeeds and agrees with them (in turbid water
    # the X-junction fits err more than their 1-σ says: 0.34 px rms against 0.2 px on a tilted
    # view, so the smaller 1-σ does not choose); where the two disagree the picture is not the
    # board's there (an occluder across the patch) and the X-junction fit is kept
    model, model_sigma = board_model_fit(gray, refined, grid_index, target,
                                         (sigma > MODEL_FIT_BIAS_PX) & _neighbours_found(grid_index, target))
    better = np.isfinite(model_sigma) & (np.linalg.norm(model - refined, axis=1)
                                         <= DISAGREE_SIGMAS * np.hypot(sigma, model_sigma) + DISAGREE_MIN_PX)
    refined = np.where(better[:, None], model, refined)
    sigma = np.where(better, np.hypot(model_sigma, MODEL_FIT_BIAS_PX), sigma)
    # a view may show any part of the board, so a doubtful corner is dropped, not kept: one whose
    # fit leaves it uncertain (a far or steeply foreshortened board, where markers crowd the fit
    # disc), one whose two fits disagree, one predicted from a marker that is no X-junction, then
    # one off the grid of its neighbours
    certain = (sigma <= MAX_CORNER_SIGMA_PX) & ~disagree
    if disagree.any():
        detail += f", {int(disagree.sum())} whose two fits disagree dropped"
    if grown.any():
        not_x = grown & (xcorner_scores(gray, refined) < XCORNER_MIN_SCORE)
        certain &= ~not_x
        if not_x.any():
            detail += f", {int(not_x.sum())} predicted corners not X-junctions dropped"
    keep = certain.copy()
    if certain.sum() >= MIN_CORNERS and not _on_one_line(grid_index[certain]):
        keep[certain] = grid_consistent(refined[certain], grid_index[certain])
    detail = f"{detail}, {int(keep.sum())} corners"
    if (sigma > MAX_CORNER_SIGMA_PX).any():
        detail += f"; {int((sigma > MAX_CORNER_SIGMA_PX).sum())} with sigma > {MAX_CORNER_SIGMA_PX:g} px dropped"
    if (certain & ~keep).any():
        detail += f"; {int((certain & ~keep).sum())} off the grid of their neighbours dropped"
    if keep.sum() < MIN_CORNERS or _on_one_line(grid_index[keep]):
        return None, None, None, detail + " (too few, or on one line)"
    return refined[keep], ids[keep], sigma[keep], detail


def _neighbours_found(grid_index: np.ndarray, target: Charuco) -> np.ndarray:
    """(N,) bool: the corners whose 8 grid neighbours on the board were all found — the square
    around each (:func:`board_model_fit`'s patch) is then neither hidden by an occluder nor out
    of the image, as far as the corners tell."""
    cols, rows = target.inner_corners
    found = {(int(i), int(j)) for i, j in grid_index}
    return np.array([all((i + di, j + dj) in found for di in (-1, 0, 1) for dj in (-1, 0, 1)
                         if 0 <= i + di < cols and 0 <= j + dj < rows) for i, j in grid_index.astype(int).tolist()], bool)


#: the board-model fit is run only on corners whose X-junction fits leave them more uncertain
#: than this (px), and this is added (in quadrature) to its own 1-σ: its error beyond its 1-σ on
#: near boards (coastal renders, from the exact corners: 0.01–0.06 px rms against 0.005–0.03 px)
MODEL_FIT_BIAS_PX = 0.03
#: the model's board picture: pixels per square, and the supersampling of each image pixel
MODEL_TEXTURE_PX = 120
MODEL_SUPERSAMPLE = 4
#: at most this many samples along the patch's side (a near board's patch is sampled less finely)
MODEL_MAX_SAMPLES = 160
#: the prior (px) on each term of the model's displacement beyond the shift, over the patch
MODEL_WARP_PRIOR_PX = 0.1
#: the model's picture is drawn this much (px) beyond its patch before it is blurred (a blur of
#: up to a third of it is then whole inside the patch)
MODEL_PAD_PX = 12


@functools.lru_cache(maxsize=4)
def _board_texture(target: Charuco) -> np.ndarray:
    """(H, W) float32 reflectance in [0, 1] of the board's squares, MODEL_TEXTURE_PX per square."""
    from ..core.targets import board_image

    return board_image(target, MODEL_TEXTURE_PX, margin_squares=0).astype(np.float32) / 255.0


@blas_on_one_thread  # its JᵀJ: 70 ms on OpenBLAS's threads on a busy machine, 0.3 ms on one
def board_model_fit(gray, corners, grid_index, target: Charuco, which=None, iters: int = 6):
    """``(corners (N, 2), sigma (N,))``: each corner (of those ``which`` selects, (N,) bool;
    default all) refined by fitting the board's own picture (:func:`_board_texture`: its squares
    and its markers' bits, known once the ids are) to the image within one square of it —
    Lucas & Kanade's image alignment (1981) against a rendered template, as Datta, Kim & Kanade
    (2009, "Accurate camera calibration using iterative refinement of control points") refine a
    pattern's control points. Where the X-junction fit sees only the white gap between a corner
    and its markers, this uses every edge of the markers too.

    The picture is mapped into the image by the homography (grid index → px) of the corners
    within 2 grid steps, then warped by a displacement quadratic over the patch: the shift at
    the corner, which is the answer, and 10 terms more, each held to MODEL_WARP_PRIOR_PX by a
    prior (with the shift alone the fit was biased towards the board's middle by 1–5 × 10⁻⁴ of
    the distance on the benchmark's renders, from the exact corners; the prior keeps the
    image's noise out of the shift, and leaves 1–3 × 10⁻⁴ of that bias in turbid renders, ~0 in
    coastal ones). It is integrated over each pixel (MODEL_SUPERSAMPLE² samples, fewer on a
    large patch), blurred by a Gaussian, and fitted as ``(gain + gain gradient) · picture +
    offset + illumination gradient`` by Gauss–Newton in all of these and the blur. sigma: 1-σ
    px per axis from the fit's covariance (residual variance, inflated by the residuals' lag-1
    correlation); ``inf`` where the fit failed or was not run (the corner is then unchanged)."""
    import cv2

    from .corners import _correlation_factor

    texture = _board_texture(target)
    image = np.asarray(gray, np.float64)
    height, width = image.shape[:2]
    corners = np.asarray(corners, float).reshape(-1, 2)
    grid_index = np.asarray(grid_index, float).reshape(-1, 2)
    which = np.ones(len(corners), bool) if which is None else np.asarray(which, bool)
    # texture pixel (x, y) → grid index: the inner corner (i, j) lies at (i + 1, j + 1) squares
    p = float(MODEL_TEXTURE_PX)
    to_index = np.array([[1 / p, 0.0, 0.5 / p - 1.0], [0.0, 1 / p, 0.5 / p - 1.0], [0.0, 0.0, 1.0]])
    out, sigma = corners.copy(), np.full(len(corners), np.inf)
    for k in np.flatnonzero(which):
        near = np.abs(grid_index - grid_index[k]).max(axis=1) <= 2
        if near.sum() < 5 or _on_one_line(grid_index[near]):
            continue
        H, _ = cv2.findHomography(grid_index[near], corners[near], 0)
        if H is None:
            continue
        probe = cv2.perspectiveTransform((grid_index[k] + np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
                                         .reshape(-1, 1, 2), H).reshape(3, 2)
        centre, step = probe[0], float(np.linalg.norm(probe[1:] - probe[0], axis=1).min())
        if not (np.isfinite(probe).all() and 4.0 <= step <= 0.5 * min(width, height)):
            continue
        R = int(np.ceil(step))
        x0, y0, n = int(round(centre[0])) - R, int(round(centre[1])) - R, 2 * R + 1
        if x0 < 0 or y0 < 0 or x0 + n > width or y0 + n > height:
            continue
        patch = image[y0:y0 + n, x0:x0 + n].ravel()
        # the picture is drawn MODEL_PAD_PX wider on each side, so that its blur is whole in the patch
        pad = MODEL_PAD_PX
        wide = n + 2 * pad
        ss = int(np.clip(MODEL_MAX_SAMPLES // wide, 1, MODEL_SUPERSAMPLE))
        sub = (np.arange(wide * ss) + 0.5) / ss - 0.5 - pad  # the samples' offsets (px) from the patch's first pixel
        X, Y = np.meshgrid(x0 + sub, y0 + sub)
        v, u = np.mgrid[-R:R + 1, -R:R + 1] / R
        terms = [np.ones_like(u), u, v, u * u, u * v, v * v]  # of the displacement, per pixel
        U, V = (X - centre[0]) / R, (Y - centre[1]) / R
        sample_terms = np.stack([np.ones_like(U), U, V, U * U, U * V, V * V])  # and per sample
        Hinv = np.linalg.inv(H @ to_index)
        shift = np.zeros((2, len(terms)))  # the displacement's coefficients in x and y
        blur, photometric, ok = 1.5, None, True
        for _ in range(iters):
            # the picture at x − displacement(x), supersampled, each pixel's samples averaged
            sx = X - np.tensordot(shift[0], sample_terms, 1)
            sy = Y - np.tensordot(shift[1], sample_terms, 1)
            w = Hinv[2, 0] * sx + Hinv[2, 1] * sy + Hinv[2, 2]
            if not (np.abs(w) > 1e-12).all():  # the patch reaches the board's horizon
                ok = False
                break
            map_x = ((Hinv[0, 0] * sx + Hinv[0, 1] * sy + Hinv[0, 2]) / w).astype(np.float32)
            map_y = ((Hinv[1, 0] * sx + Hinv[1, 1] * sy + Hinv[1, 2]) / w).astype(np.float32)
            sharp = cv2.resize(cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                         borderValue=1.0), (wide, wide), interpolation=cv2.INTER_AREA).astype(np.float64)
            inner = (slice(pad, pad + n), slice(pad, pad + n))
            picture = cv2.GaussianBlur(sharp, (0, 0), blur)[inner]
            basis = np.c_[picture.ravel(), np.ones(n * n), u.ravel(), v.ravel(), (picture * u).ravel(), (picture * v).ravel()]
            if photometric is None:
                photometric = np.linalg.solve(basis.T @ basis + 1e-9 * np.eye(basis.shape[1]), basis.T @ patch)
            gy, gx = np.gradient(picture)
            wider = cv2.GaussianBlur(sharp, (0, 0), blur + 0.05)[inner]
            a = photometric[0]
            J = np.c_[tuple([-a * gx.ravel() * f.ravel() for f in terms] + [-a * gy.ravel() * f.ravel() for f in terms]
                            + [a * (wider - picture).ravel() / 0.05]) + (basis,)]
            residual = patch - basis @ photometric
            m = len(terms)
            # Gauss–Newton, the displacement's terms beyond the shift held to MODEL_WARP_PRIOR_PX
            # (a prior: with the image's noise they would otherwise add it to the shift)
            normal, gradient = J.T @ J, J.T @ residual
            noise = float(residual @ residual) / (n * n)
            for axis in (0, 1):
                rows = np.arange(axis * m + 1, axis * m + m)
                normal[rows, rows] += noise / MODEL_WARP_PRIOR_PX**2
                gradient[rows] -= noise / MODEL_WARP_PRIOR_PX**2 * shift[axis, 1:]
            delta = np.linalg.solve(normal + 1e-9 * np.eye(len(normal)), gradient)
            shift += delta[:2 * m].reshape(2, m)
            blur = float(np.clip(blur + delta[2 * m], 0.3, min(0.5 * R, pad / 3)))
            photometric = photometric + delta[2 * m + 1:]
            if not np.isfinite(shift).all() or np.abs(shift[:, 0]).max() > 0.25 * step:
                ok = False
                break
            if np.abs(delta[[0, m]]).max() < 0.005:
                break
        if not ok or photometric[0] <= 0:
            continue
        residual = (patch - basis @ photometric).reshape(n, n)
        power = float((residual**2).sum()) + 1e-12
        cov = np.linalg.pinv(normal) * power / (n * n - J.shape[1])
        rho = 0.5 * ((residual[:, 1:] * residual[:, :-1]).sum() + (residual[1:] * residual[:-1]).sum()) / power
        out[k] = centre + shift[:, 0]
        sigma[k] = float(np.sqrt(max(0.5 * (cov[0, 0] + cov[m, m]), 0.0)) * _correlation_factor(np.array(rho)))
    return out, sigma


def markers_masked(gray, corners, grid_index, target: Charuco, clear: float):
    """A float copy of ``gray`` with every marker near the corners set to NaN (the X-junction fit
    skips those pixels), or None when no marker could be placed. Each marker's outline comes from
    a homography (grid index → px) fitted to the corners within 1.5 squares of its centre (2.5
    when fewer than 4 are), grown by twice the image's blur (the fit's, median over the corners)
    + 0.5 px, at most 3/4 of the white gap around the marker, so that its blurred halo is out too."""
    import cv2

    from .corners import _MAX_RADIUS, _MIN_RADIUS, fit_xjunctions

    corners = np.asarray(corners, float)
    steps = local_grid_steps(corners, grid_index)
    normals = (np.arctan2(steps["along_row"][:, 1], steps["along_row"][:, 0]) + np.pi / 2,
               np.arctan2(steps["along_col"][:, 1], steps["along_col"][:, 0]) + np.pi / 2)
    fit = fit_xjunctions(gray, corners, normals, np.clip(clear * steps["spacing"], _MIN_RADIUS, _MAX_RADIUS))
    blur = float(np.nanmedian(fit["blur"])) if np.isfinite(fit["blur"]).any() else 1.0
    layout = BoardLayout(target)
    gap = (layout.square - layout.marker) / 2 / layout.square  # the white gap, × the square
    mask = np.zeros(gray.shape[:2], np.uint8)
    placed = 0
    # the markers' corners in grid-index units
    for outline in _outlines(corners, grid_index, layout.corners / layout.square - 1.0):
        if outline is None:
            continue
        middle = outline.mean(axis=0)
        half_side = 0.5 * float(np.linalg.norm(outline - np.roll(outline, 1, axis=0), axis=1).mean())
        square_px = half_side * 2 / (layout.marker / layout.square)
        margin = min(2.0 * blur + 0.5, 0.75 * gap * square_px)
        grown = middle + (outline - middle) * (1.0 + margin / max(half_side, 1e-6))
        cv2.fillPoly(mask, [np.round(grown * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
        placed += 1
    if not placed:
        return None
    image = gray.astype(np.float64)
    image[mask.astype(bool)] = np.nan
    return image




def _with_square_corners(corners, ids, marker_corners, marker_ids, target: Charuco):
    """OpenCV's corners interpolated between decoded markers (``corners``, ``ids``: it needs two
    markers beside a corner) plus the other corners of every decoded marker's square, each
    predicted by the homography of the decoded markers within 2 squares of it (the marker's own
    affine map when it has no neighbour): ``(corners (N, 2), ids (N,), grown (N,) bool)``."""
    import cv2

    layout = BoardLayout(target)
    row = {int(k): i for i, k in enumerate(layout.ids)}
    cols, rows = target.inner_corners
    have = set() if ids is None else {int(k) for k in np.asarray(ids).ravel()}
    marker_cells = np.array([layout.cells[row[int(k)]] for k in marker_ids])
    extra_corners, extra_ids = [], []
    for c, r in marker_cells:
        near = np.abs(marker_cells - (c, r)).max(axis=1) <= 2
        src = layout.corners[[row[int(k)] for k in marker_ids[near]]].reshape(-1, 2)
        dst = np.asarray(marker_corners, float)[near].reshape(-1, 2)
        if near.sum() >= 2:
            H = cv2.findHomography(src, dst, 0)[0]
        else:
            A = cv2.estimateAffine2D(src, dst, method=cv2.LMEDS)[0]
            H = None if A is None else np.vstack([A, [0.0, 0.0, 1.0]])
        if H is None:
            continue
        for i in (c - 1, c):
            for j in (r - 1, r):
                corner_id = j * cols + i
                if 0 <= i < cols and 0 <= j < rows and corner_id not in have:
                    have.add(corner_id)
                    point = np.array([[[(i + 1) * layout.square, (j + 1) * layout.square]]])
                    extra_corners.append(cv2.perspectiveTransform(point, H).reshape(2))
                    extra_ids.append(corner_id)
    base_corners = np.zeros((0, 2)) if ids is None else np.asarray(corners, float).reshape(-1, 2)
    base_ids = np.zeros(0, np.int64) if ids is None else np.asarray(ids, np.int64).ravel()
    grown = np.r_[np.zeros(len(base_ids), bool), np.ones(len(extra_ids), bool)]
    if not extra_ids:
        return base_corners, base_ids, grown
    return np.vstack([base_corners, np.array(extra_corners)]), np.r_[base_ids, np.array(extra_ids, np.int64)], grown


def _with_agreeing(marker_corners, marker_ids, cv_corners, cv_ids, target: Charuco):
    """The decoded markers plus those of OpenCV's own decoding (``cv_corners``, ``cv_ids``) that
    are not among them and lie where the decoded markers' homography puts their id (within
    :data:`LINK_TOLERANCE` of the side); OpenCV's others are dropped."""
    import cv2

    if cv_ids is None or not len(cv_ids):
        return marker_corners, marker_ids
    layout = BoardLayout(target)
    row = {int(k): i for i, k in enumerate(layout.ids)}
    H, _ = cv2.findHomography(layout.corners[[row[int(k)] for k in marker_ids]].reshape(-1, 2),
                              np.asarray(marker_corners, float).reshape(-1, 2), 0)
    if H is None:
        return marker_corners, marker_ids
    extra_corners, extra_ids = [], []
    for quad, k in zip(cv_corners, np.asarray(cv_ids).ravel()):
        quad = np.asarray(quad, float).reshape(4, 2)
        if int(k) in set(marker_ids.tolist()) or int(k) not in row:
            continue
        predicted = cv2.perspectiveTransform(layout.corners[row[int(k)]].reshape(-1, 1, 2), H).reshape(4, 2)
        side = float(np.linalg.norm(predicted - np.roll(predicted, 1, axis=0), axis=1).mean())
        if np.linalg.norm(quad - predicted, axis=1).max() <= LINK_TOLERANCE * side:
            extra_corners.append(quad)
            extra_ids.append(int(k))
    if not extra_ids:
        return marker_corners, marker_ids
    return (np.concatenate([marker_corners, np.array(extra_corners)]),
            np.concatenate([marker_ids, np.array(extra_ids, dtype=marker_ids.dtype)]))




#: ChArUco corners whose 1-σ (from the X-junction fit) is above this are dropped
MAX_CORNER_SIGMA_PX = 0.5
#: and those whose marker-free and masked whole-disc fits lie farther apart than this many
#: combined standard deviations plus DISAGREE_MIN_PX
DISAGREE_SIGMAS = 3.0
DISAGREE_MIN_PX = 0.05
#: a refined corner farther than this (px) from where its neighbours put it, and than
#: OFF_GRID_FACTOR × the view's median such distance, is dropped
OFF_GRID_MIN_PX = 0.3
OFF_GRID_FACTOR = 5.0


def grid_consistent(corners: np.ndarray, grid_index: np.ndarray) -> np.ndarray:
    """(N,) bool: the corners that agree with the grid of their neighbours. The worst one is
    dropped while it lies more than max(OFF_GRID_MIN_PX, OFF_GRID_FACTOR × the median) from the
    prediction of the others' local homography (:func:`uwcalib.corners.local_grid_steps`): a fit
    pulled onto a marker's edge on a steeply foreshortened board, or a corner beside an occluder."""
    from .corners import local_grid_steps

    keep = np.ones(len(corners), bool)
    while MIN_CORNERS < keep.sum():
        idx = np.flatnonzero(keep)
        if _on_one_line(grid_index[idx]):
            break
        miss = np.linalg.norm(corners[idx] - local_grid_steps(corners[idx], grid_index[idx])["predicted"], axis=1)
        worst = int(np.argmax(miss))
        if miss[worst] <= max(OFF_GRID_MIN_PX, OFF_GRID_FACTOR * float(np.median(miss))):
            break
        keep[idx[worst]] = False
    return keep
