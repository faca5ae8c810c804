"""Board-level decoding of a ChArUco board's markers (turbid water): the markers' outlines found
as OpenCV's rejected candidates, linked into the board's lattice and decoded together, or the
board's squares found as a chessboard under blur (:func:`decode_markers`,
:func:`decode_on_chessboard`; :mod:`.charuco` calls them when OpenCV's own detector leaves corners
out). Below the notes on the method."""

from __future__ import annotations

import numpy as np

from ..core.targets import Charuco


def _on_one_line(grid_index: np.ndarray) -> bool:
    """Whether the grid positions (N, 2) are collinear (no homography, no pose from them)."""
    centred = grid_index - grid_index.mean(axis=0)
    return bool(np.linalg.svd(centred.astype(float), compute_uv=False)[-1] < 1e-9)


def _outlines(corners, grid_index, quads):
    """The quads (K, 4, 2), given in grid-index units (inner corner (i, j) at (i, j)), in pixels:
    each by a homography (grid index → px) fitted to the corners within 1.5 squares of its centre
    (2.5 when fewer than 4 are, or not on one line); None for a quad with too few corners near."""
    import cv2

    corners, grid_index = np.asarray(corners, float), np.asarray(grid_index, float)
    outlines = []
    for quad in quads:
        centre = quad.mean(axis=0)
        for reach in (1.5, 2.5):
            near = np.abs(grid_index - centre).max(axis=1) <= reach
            if near.sum() >= 4 and not _on_one_line(grid_index[near]):
                H, _ = cv2.findHomography(grid_index[near], corners[near], 0)
                break
        else:
            H = None
        outlines.append(None if H is None else cv2.perspectiveTransform(quad.reshape(-1, 1, 2), H).reshape(4, 2))
    return outlines


# --- the method --------------------------------------------------------
#
# In turbid water the forward-scatter blur (σ ≈ 2–3 px) and the shot noise leave a marker's
# 5 × 5 bits at ~3 px each too faint to decode one marker at a time, and OpenCV's decoder then
# finds nothing — or, worse, a wrong id. The markers' outlines (dark squares) are still found by
# its contour step (with a low adaptive-threshold constant) as *rejected candidates*. They lie on
# the board's marker lattice, so the ids are decoded for all of them at once: the candidates are
# linked into a lattice (each predicted from its linked neighbours' homography), then every
# placement of that lattice on the board (4 rotations × the offsets where every candidate lands
# on a marker square) is scored by the correlation of all the candidates' soft bits with the
# markers' codes there, summed. The placement is accepted only when that sum stands
# DECODE_MIN_Z standard deviations (of a wrong placement's score) above both zero and the next
# placement's: a wrong id then needs many markers to be misread the same way at once.

#: the adaptive-threshold constant and window sizes of the candidate search (OpenCV's default constant is 7)
CANDIDATE_THRESHOLD_CONSTANT = 2.0
CANDIDATE_WINDOWS = (7, 31, 8)
#: a lattice needs this many linked candidates to be placed
DECODE_MIN_MARKERS = 3
#: how far (standard deviations of a wrong placement's score) the best placement must lead
DECODE_MIN_Z = 6.0
#: a lattice whose linked markers alone place it this surely is read further, around them
EXTEND_MIN_Z = 2.0
#: a linked candidate's corners must lie within this fraction of the marker's side of the prediction
LINK_TOLERANCE = 0.2
#: a thresholded outline is a few px too large or small (blur), so its homography misjudges the
#: scale: the lattice is linked with the marker's outline taken as each of these × its side, the
#: largest lattice kept
OUTLINE_SCALES = (0.8, 0.9, 1.0, 1.1, 1.25)
#: lattice steps (in squares) tried from a linked marker to find the next, nearest first
_STEPS = sorted({(du, dv) for du in range(-4, 5) for dv in range(-4, 5)
                 if (du + dv) % 2 == 0 and (du, dv) != (0, 0) and abs(du) + abs(dv) <= 4},
                key=lambda d: (abs(d[0]) + abs(d[1]), d))
_ROTATIONS = (np.array([[1, 0], [0, 1]]), np.array([[0, -1], [1, 0]]), np.array([[-1, 0], [0, -1]]),
              np.array([[0, 1], [-1, 0]]))


class BoardLayout:
    """The markers of a ChArUco board: object corners (K, 4, 2) in OpenCV's board frame, ids (K,),
    codes (K, n, n) as ±1 (white +1), and the square (col, row) each sits in."""

    def __init__(self, target: Charuco) -> None:
        import cv2

        board = target.opencv_board()
        self.square, self.marker = float(target.square), float(target.marker)
        self.corners = np.array([np.asarray(c, float)[:, :2] for c in board.getObjPoints()])
        self.ids = np.asarray(board.getIds(), int).ravel()
        dictionary = board.getDictionary()
        self.bits = int(dictionary.markerSize)
        codes = [cv2.aruco.Dictionary.getBitsFromByteList(dictionary.bytesList[k:k + 1], self.bits) for k in self.ids]
        self.codes = np.array([2.0 * np.asarray(c, float).reshape(self.bits, self.bits) - 1.0 for c in codes])
        self.cells = np.round(self.corners.mean(axis=1) / self.square - 0.5).astype(int)
        self.by_cell = {tuple(c): k for k, c in enumerate(self.cells)}
        half = self.marker / 2
        #: a marker's corners about its centre, in the order OpenCV gives them
        self.canonical = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])


def _soft_bits(gray: np.ndarray, quad: np.ndarray, bits: int) -> np.ndarray:
    """(bits, bits) the marker's cells read through the quad (corners in the marker's order),
    zero-mean and unit rms: the mean of each cell's central half."""
    import cv2

    cells, px = bits + 2, 8
    side = cells * px
    target = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float32)
    H = cv2.getPerspectiveTransform(quad.astype(np.float32), target)
    warp = cv2.warpPerspective(gray, H, (side, side), flags=cv2.INTER_LINEAR).astype(np.float64)
    means = warp.reshape(cells, px, cells, px)[:, px // 4:3 * px // 4, :, px // 4:3 * px // 4].mean(axis=(1, 3))
    inner = means[1:-1, 1:-1] - means[1:-1, 1:-1].mean()
    return inner / (np.sqrt(np.mean(inner**2)) + 1e-9)


def rolled_quads(quads: np.ndarray) -> np.ndarray:
    """(N, 4, 4, 2): ``[j, r]`` is ``np.roll(quads[j], -r, axis=0)``, quad j's corners started at
    its corner r (quads (N, 4, 2)) — every corner order :func:`_link` compares, computed once."""
    return np.stack([np.roll(quads, -r, axis=1) for r in range(4)], axis=1)


def _link(quads: np.ndarray, seed: int, layout: BoardLayout, outline_scale: float = 1.0,
          rolled: np.ndarray | None = None) -> dict:
    """{lattice cell (u, v) in squares: (candidate index, corner shift)} — the candidates reached
    from ``seed`` by lattice steps, each predicted by the homography of the linked markers within
    4 squares (an outline taken as ``outline_scale`` × the marker's side); a candidate's corners
    ``np.roll(quads[index], -shift, axis=0)`` are in the seed's corner order. rolled: the quads'
    :func:`rolled_quads` (computed here when not given; :func:`decode_markers` gives it for
    every seed at once).

    The outlines of all the steps (:data:`_STEPS`) from a cell are predicted in one call, and
    their nearest candidates found in one array operation; the steps are then taken in order as
    before (each link marks its candidate used for the next)."""
    import cv2
    from collections import deque

    if rolled is None:
        rolled = rolled_quads(quads)
    canonical = layout.canonical * outline_scale
    centres = quads.mean(axis=1)
    linked = {(0, 0): (seed, 0)}
    used = {seed}
    queue = deque([(0, 0)])
    while queue:
        cell = queue.popleft()
        near = [c for c in linked if max(abs(c[0] - cell[0]), abs(c[1] - cell[1])) <= 4]
        src = np.concatenate([canonical + layout.square * np.array(c, float) for c in near])
        dst = np.concatenate([rolled[linked[c][0], linked[c][1]] for c in near])
        if len(near) < 4:  # an affine map: a homography of one or two noisy outlines extrapolates badly
            A, _ = cv2.estimateAffine2D(src, dst, method=cv2.LMEDS) if len(near) > 1 else \
                (cv2.estimateAffine2D(src, dst, method=cv2.LMEDS)[0], None)
            H = None if A is None else np.vstack([A, [0.0, 0.0, 1.0]])
        else:
            H = cv2.findHomography(src, dst, 0)[0]
        if H is None:
            continue
        steps = [(cell[0] + du, cell[1] + dv) for du, dv in _STEPS]
        steps = [new for new in steps if new not in linked]
        if not steps:
            continue
        outlines = canonical[None] + layout.square * np.array(steps, float)[:, None, :]  # (S, 4, 2)
        predicted = cv2.perspectiveTransform(outlines.reshape(-1, 1, 2), H).reshape(-1, 4, 2)
        tolerance = LINK_TOLERANCE * np.linalg.norm(predicted - np.roll(predicted, 1, axis=1), axis=2).mean(axis=1)
        distance = np.linalg.norm(centres[None] - predicted.mean(axis=1)[:, None], axis=2)  # (S, N)
        nearest = np.argmin(distance, axis=1)
        for s, new in enumerate(steps):
            j = int(nearest[s])
            if j in used or distance[s, j] > tolerance[s]:
                continue
            shift = int(np.argmin(np.abs(rolled[j] - predicted[s]).max(axis=(1, 2))))
            if np.linalg.norm(rolled[j, shift] - predicted[s], axis=1).max() > tolerance[s]:
                continue
            linked[new] = (j, shift)
            used.add(j)
            queue.append(new)
    return linked


def _place(cells: np.ndarray, score: np.ndarray, layout: BoardLayout, n_required: int | None = None):
    """The surest placement of lattice cells (N, 2) on the board: ``(z, rotation, marker rows of the
    first n_required cells)`` or None when they fit nowhere. score (N, 4, markers): each cell's
    correlation with each marker's code, per rotation. The first ``n_required`` cells (default
    all) must land on marker squares; the others add their correlation where they do. z: how far
    the best placement's summed correlation leads the next (or zero), in standard deviations of a
    wrong placement's (the correlations' spreads over the codes, summed in variance, over the
    cells it counts)."""
    n_required = len(cells) if n_required is None else n_required
    spread = score.var(axis=(1, 2))  # (N,)
    placements = []
    for rho, R in enumerate(_ROTATIONS):
        turned = cells @ R.T
        for offset in {tuple(layout.cells[k] - turned[0]) for k in range(len(layout.ids))}:
            ks = [layout.by_cell.get((int(u + offset[0]), int(v + offset[1]))) for u, v in turned]
            if None in ks[:n_required]:
                continue
            on = [i for i, k in enumerate(ks) if k is not None]
            total = float(sum(score[i, rho, ks[i]] for i in on))
            placements.append((total, float(np.sqrt(spread[on].sum())), rho, ks))
    if not placements:
        return None
    placements.sort(key=lambda p: -p[0])
    total, sd, rho, ks = placements[0]
    runner_up = max(0.0, placements[1][0]) if len(placements) > 1 else 0.0
    return (total - runner_up) / sd, rho, ks[:n_required]


def _unlinked_cells(gray, quads, linked: dict, scale: float, layout: BoardLayout, orders):
    """The marker cells within 2 lattice steps of the linked ones but not linked, whose outline
    (predicted by the homography of all linked outlines) lies in the image: ``(cells (E, 2),
    correlations (E, 4 rotations, markers))``."""
    import cv2

    canonical = layout.canonical * scale
    cells = np.array(list(linked))
    src = np.concatenate([canonical + layout.square * np.array(c, float) for c in linked])
    dst = np.concatenate([np.roll(quads[j], -shift, axis=0) for j, shift in linked.values()])
    H = cv2.findHomography(src, dst, 0)[0] if len(linked) >= 4 else None
    if H is None:
        return np.zeros((0, 2), int), np.zeros((0, 4, len(layout.ids)))
    height, width = gray.shape[:2]
    taken = set(linked)
    extra_cells, extra_score = [], []
    for u in range(cells[:, 0].min() - 2, cells[:, 0].max() + 3):
        for v in range(cells[:, 1].min() - 2, cells[:, 1].max() + 3):
            if (u + v) % 2 or (u, v) in taken or np.abs(cells - (u, v)).max(axis=1).min() > 2:
                continue
            quad = cv2.perspectiveTransform((canonical + layout.square * np.array([u, v], float))
                                            .reshape(-1, 1, 2), H).reshape(4, 2)
            if quad.min() < 2 or (quad[:, 0] > width - 3).any() or (quad[:, 1] > height - 3).any():
                continue
            extra_cells.append((u, v))
            extra_score.append([(_soft_bits(gray, quad[order], layout.bits)[None] * layout.codes).mean(axis=(1, 2))
                                for order in orders])
    if not extra_cells:
        return np.zeros((0, 2), int), np.zeros((0, 4, len(layout.ids)))
    return np.array(extra_cells), np.array(extra_score)


def decode_markers(gray: np.ndarray, target: Charuco, layout: BoardLayout | None = None):
    """``(marker corners (K, 4, 2) in each marker's own order, ids (K,), detail)`` by board-level
    decoding (the section comment above), or ``(None, None, why)`` when no placement is sure.
    Every lattice the candidates form (from each seed, at each of :data:`OUTLINE_SCALES`) is
    placed; the surest placement of any is kept."""
    import cv2

    layout = BoardLayout(target) if layout is None else layout
    params = cv2.aruco.DetectorParameters()
    params.adaptiveThreshConstant = CANDIDATE_THRESHOLD_CONSTANT
    params.adaptiveThreshWinSizeMin, params.adaptiveThreshWinSizeMax, params.adaptiveThreshWinSizeStep = CANDIDATE_WINDOWS
    found, _, rejected = cv2.aruco.ArucoDetector(target.aruco_dictionary(), params).detectMarkers(gray)
    quads = [np.asarray(q, float).reshape(4, 2) for q in list(found) + list(rejected)]
    if len(quads) < DECODE_MIN_MARKERS:
        return None, None, f"{len(quads)} marker candidates"
    quads = np.array(quads)
    rolled = rolled_quads(quads)
    lattices, seen = [], set()
    for scale in OUTLINE_SCALES:
        covered: set = set()
        for seed in range(len(quads)):
            if seed in covered:
                continue
            linked = _link(quads, seed, layout, scale, rolled)
            members = frozenset(j for j, _ in linked.values())
            covered |= members
            if len(linked) >= DECODE_MIN_MARKERS and members not in seen:
                seen.add(members)
                lattices.append((linked, scale))
    if not lattices:
        return None, None, f"{len(quads)} marker candidates, fewer than {DECODE_MIN_MARKERS} on any lattice"
    return _decode_lattices(gray, quads, lattices, layout, f"{len(quads)} marker candidates")


def _decode_lattices(gray, quads: np.ndarray, lattices, layout: BoardLayout, what: str, extend: bool = True):
    """``(marker corners (K, 4, 2) in each marker's own order, ids (K,), detail)`` of the surest
    placement (:func:`_place`) of any of the lattices, or ``(None, None, why)`` when none is sure
    (:data:`DECODE_MIN_Z`). lattices: ``(linked, scale)`` pairs, linked as :func:`_link` gives it,
    of the quads (N, 4, 2); extend: read the unlinked cells around a lattice too
    (:func:`_unlinked_cells`). what: the evidence, for the detail."""
    # orders[rho][i]: the lattice corner that is the marker's corner i when the lattice is turned by rho
    orders = [np.array([int(np.argmin(np.linalg.norm(layout.canonical @ R.T - c, axis=1))) for c in layout.canonical])
              for R in _ROTATIONS]
    cache: dict = {}

    def correlations(j: int, order: np.ndarray) -> np.ndarray:  # (n_markers,) candidate j read in this corner order
        key = (j, tuple(order))
        if key not in cache:
            cache[key] = (_soft_bits(gray, quads[j][order], layout.bits)[None] * layout.codes).mean(axis=(1, 2))
        return cache[key]

    best = None  # (z, quads in marker order, ids, n linked)
    for linked, scale in lattices:
        cells = np.array(list(linked))
        score = np.array([[correlations(j, (order + shift) % 4) for order in orders] for j, shift in linked.values()])
        placed = _place(cells, score, layout)
        if extend and placed is not None and placed[0] >= EXTEND_MIN_Z:
            # more evidence: the lattice cells around the linked ones, read where the lattice puts them
            # (markers whose outline was not found; off the board in some placements, adding nothing there)
            extra_cells, extra_score = _unlinked_cells(gray, quads, linked, scale, layout, orders)
            if len(extra_cells):
                wider = _place(np.vstack([cells, extra_cells]), np.concatenate([score, extra_score]), layout, len(cells))
                placed = max(placed, wider, key=lambda p: p[0])
        if placed is not None and (best is None or placed[0] > best[0]):
            z, rho, ks = placed
            per = score[np.arange(len(cells)), rho, ks[:len(cells)]]
            keep = per > 0  # a linked candidate that disagrees with its code is no marker of the board
            ordered = np.array([quads[j][(orders[rho] + shift) % 4] for j, shift in linked.values()])
            best = (z, ordered[keep], layout.ids[np.asarray(ks[:len(cells)])[keep]], len(linked))
    if best is None:
        return None, None, f"{what}, no lattice fits on the board"
    z, marker_corners, marker_ids, n_linked = best
    if z < DECODE_MIN_Z:
        return None, None, f"{what}, {len(lattices)} lattices, no sure placement (best {z:.1f} σ < {DECODE_MIN_Z:g})"
    return marker_corners, marker_ids, f"{len(marker_ids)} of {n_linked} linked markers decoded on the board ({z:.0f} σ)"


#: the blurs (σ, px) under which the board's squares are looked for as a chessboard
#: (:func:`decode_on_chessboard`): enough to wash out a far board's marker bits
CHESSBOARD_BLURS = (2.0, 3.0)


def decode_on_chessboard(gray: np.ndarray, target: Charuco, layout: BoardLayout | None = None):
    """Board-level decoding on the lattice of the board's squares, for views where not even the
    markers' outlines are found (a far board in turbid water): ``(marker corners (K, 4, 2), ids
    (K,), detail)`` as :func:`decode_markers` gives them, or ``(None, None, why)``.

    Blurred (:data:`CHESSBOARD_BLURS`) until the markers are grey blobs, a ChArUco board is a
    chessboard of its inner corners, which ``cv2.findChessboardCorners`` finds whole (its black
    squares are solid and ~1.4 × a marker's side). Its corners give every square's marker outline
    (:func:`_outlines`); the squares of each colour are one lattice, read and placed on the board
    like linked candidates (:func:`_decode_lattices`): the wrong colour (black squares) and the
    wrong one of the two 180° turns of the grid correlate with no code, so only the board's own
    markers read in place reach :data:`DECODE_MIN_Z`."""
    import cv2

    layout = BoardLayout(target) if layout is None else layout
    cols, rows = target.inner_corners
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    for sigma in CHESSBOARD_BLURS:
        blurred = cv2.GaussianBlur(gray, (0, 0), sigma)
        ok, corners = cv2.findChessboardCorners(blurred, (cols, rows), flags)
        if ok:
            break
    else:
        return None, None, f"no {cols}x{rows} chessboard under blur"
    corners = cv2.cornerSubPix(blurred, corners.astype(np.float32), (3, 3), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)).reshape(-1, 2)
    grid_index = np.array([(i, j) for j in range(rows) for i in range(cols)], float)
    (ax, ay), (bx, by) = corners[1] - corners[0], corners[cols] - corners[0]
    if ax * by - ay * bx < 0:
        # a grid found mirrored: a board's printed face is seen unmirrored, its rows running
        # clockwise from its columns in the image as in the board's frame
        corners = corners.reshape(rows, cols, 2)[::-1].reshape(-1, 2)
    # the squares (u, v), u = 0..cols, between inner corners (u - 1, v - 1) and (u, v); a marker's
    # outline in the square's middle, in the lattice's corner order (layout.canonical)
    cells = np.array([(u, v) for v in range(rows + 1) for u in range(cols + 1)])
    outlines = _outlines(corners, grid_index, layout.canonical[None] / layout.square + (cells - 0.5)[:, None])
    height, width = gray.shape[:2]
    inside = [q is not None and q.min() >= 2 and (q[:, 0] <= width - 3).all() and (q[:, 1] <= height - 3).all()
              for q in outlines]
    quads = np.array([q if ok else np.zeros((4, 2)) for q, ok in zip(outlines, inside)])
    lattices = []
    for parity in (0, 1):
        linked = {(int(u), int(v)): (k, 0) for k, (u, v) in enumerate(cells) if (u + v) % 2 == parity and inside[k]}
        if len(linked) >= DECODE_MIN_MARKERS:
            lattices.append((linked, 1.0))
    if not lattices:
        return None, None, "a chessboard under blur, but its squares are out of the image"
    return _decode_lattices(gray, quads, lattices, layout, f"a {cols}x{rows} chessboard under blur (σ {sigma:g} px)",
                            extend=False)
