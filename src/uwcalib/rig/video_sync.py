"""The clock offsets of a rig's videos: given, or estimated from the board's motion.

Convention: a camera's offset is where its video's clock stands on the first camera's,
``t_first = t_cam + offset`` (s); a camera whose offset is +0.3 started recording 0.3 s after the
first. Frame ``i`` of a video of ``fps`` frames per second is at ``t_cam = i / fps``.

The estimate compares what every camera sees alike wherever it stands: how fast the board
*turns*. Each camera's board poses come from ``cv2.solvePnP`` with that camera's own quick
calibration (``cv2.calibrateCamera`` on frames chosen by the coverage rule of
:mod:`uwcalib.detection.frames`); the angle between the rotations of two frames at most
:data:`MAX_GAP_FRAMES` apart, over their time apart, is the board's rotation rate (°/s) at the
time between them. A rigid rig sees the same rotation, conjugated by its own fixed rotation, so
the same angle: the signal does not depend on the viewpoint (the centroid's speed or the board's
apparent size would). The rates of a camera are compared with the first camera's at candidate
offsets a quarter of a frame apart (the camera's signal linearly interpolated at the first's
sample times), by their correlation over the samples both have; the best is refined by a
parabola through it and its neighbours. Its 1-σ is the spread of that peak over a block
bootstrap (:data:`BOOTSTRAP` resamplings of the first camera's samples in blocks of
:data:`BLOCK_SECONDS`). No estimate (an :class:`InputError`) when the board hardly turns, when
too few samples overlap, or when the peak is weak, at the edge of the search, or not unique
(another peak about as significant, unless the rig's relative rotation, below, is far steadier
at one of them).
That coarse estimate is then refined (:mod:`.video_align`) to the offset, within a frame of it,
at which the rig's relative rotation between the cameras' board poses is most constant; its
1-σ, by the same bootstrap, replaces the coarse one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.geometry import rotation_angle_deg
from ..core.errors import InputError

#: a rotation rate between frames at most this far apart (a frame without the board bridged)
MAX_GAP_FRAMES = 2
#: candidate offsets a quarter of the first camera's frame period apart
LAG_STEPS_PER_FRAME = 4
#: the offsets searched leave at least this share of the shorter video overlapping the first
MIN_OVERLAP_SHARE = 0.5
#: the fewest rate samples both cameras must have at an offset
MIN_SAMPLES = 12
#: the board must turn faster than this somewhere (°/s) for its motion to tell the clocks apart
STILL_DEG_S = 5.0
#: the weakest correlation peak taken, its least significance (Fisher z √(n − 3)), and how much
#: more significant than any other peak (two frames or more away, a dip of as much between) it must be
MIN_PEAK, MIN_Z = 0.3, 3.0
MIN_Z_MARGIN = 2.0
#: rate peaks that match alike are told apart when the rig's relative rotation is this much steadier
#: (rms angle) at one than at any other
SETTLE_RATIO = 0.5
#: the bootstrap of the peak's 1-σ (the fine stage's: FINE_BOOTSTRAP resamplings)
BOOTSTRAP, BLOCK_SECONDS, FINE_BOOTSTRAP = 200, 1.0, 100
#: the most a given offset may be, s, and the largest offset searched for
MAX_OFFSET_S, MAX_SEARCH_S = 3600.0, 30.0
#: candidate offsets correlated at a time
LAG_CHUNK = 256


def parse_offsets(values, cameras: list[str]) -> dict[str, float]:
    """``["right=0.12"]`` or {"right": 0.12} → {"right": 0.12} (seconds, ``t_first = t_cam +
    offset``); the reference camera's offset, when given, must be 0."""
    from .pairing import parse_assignments

    try:
        pairs = dict(values) if isinstance(values, dict) else parse_assignments(values or (), "offset", "right=0.12")
    except InputError as exc:  # its message begins with "offset": the command line names its option
        raise InputError(str(exc), param="offset") from None
    out = {}
    for name, text in pairs.items():
        if name not in cameras:
            raise InputError(f"offset {name}={text}: no camera called {name!r} (cameras: {', '.join(cameras)})",
                             param="offset")
        try:
            if isinstance(text, bool):
                raise TypeError
            value = float(text)
        except (TypeError, ValueError):
            raise InputError(f"offset {name}={text}: not a number of seconds", param="offset") from None
        if not (math.isfinite(value) and abs(value) <= MAX_OFFSET_S):
            raise InputError(f"offset {name}={text}: seconds, a finite number at most {MAX_OFFSET_S:g} either way",
                             param="offset")
        if name == cameras[0] and value != 0:
            raise InputError(f"offset {name}={text}: {name} is the reference clock (its offset is 0)",
                             param="offset")
        out[name] = value
    return out


@dataclass(frozen=True)
class Offset:
    """One camera's clock offset, s (``t_first = t_cam + seconds``): ``sigma`` its 1-σ (0 when
    given), ``fps`` the camera's frame rate (for the offset in frames), ``peak`` the correlation
    at the estimate and ``samples`` the rate samples it was compared over (estimates only)."""

    seconds: float
    sigma: float = 0.0
    fps: float = 0.0
    given: bool = True
    peak: float = float("nan")
    samples: int = 0
    method: str = ""

    def describe(self, name: str) -> str:
        if self.given:
            return f"{name} offset {self.seconds:+.4f} s (given)"
        return (f"{name} offset {self.seconds:+.4f} ± {self.sigma:.4f} s ({self.seconds * self.fps:+.2f} ± "
                f"{self.sigma * self.fps:.2f} frames at {self.fps:g} fps; estimated from {self.method}: rate "
                f"correlation {self.peak:.2f} over {self.samples} samples, 1-σ by block bootstrap)")


@dataclass(frozen=True)
class RateSignal:
    """A camera's board rotation rate: ``times`` (s, its own clock) and ``rates`` (°/s); ``fps``
    and ``duration`` (s) of its video; ``poses`` the rotations themselves."""

    times: np.ndarray
    rates: np.ndarray
    fps: float
    duration: float
    #: the board rotations the rates came from (:class:`.video_align.Poses`), for the fine stage
    poses: object = None


def rotation_rates(indices, rotations, fps: float, duration: float) -> RateSignal:
    """The rate signal from board rotations (3, 3) at frame ``indices`` (increasing; module doc)."""
    times, rates = [], []
    for k in range(len(indices) - 1):
        gap = indices[k + 1] - indices[k]
        if gap > MAX_GAP_FRAMES:
            continue
        turn = rotations[k + 1] @ rotations[k].T
        angle = rotation_angle_deg(turn)
        times.append((indices[k] + indices[k + 1]) / 2 / fps)
        rates.append(angle * fps / gap)
    from .video_align import Poses

    poses = Poses(np.asarray(indices), np.asarray(rotations).reshape(-1, 3, 3), fps)
    return RateSignal(np.asarray(times), np.asarray(rates), fps, duration, poses)


def board_rotations(corners_by_frame: dict, object_points: np.ndarray, image_size, rough_frames):
    """(frame indices, rotations) of the board by ``cv2.solvePnP`` with a quick calibration from
    ``rough_frames`` (frame indices); ``corners_by_frame``: {index: (corners (N, 2), ids or None)}.
    None when the quick calibration fails."""
    import cv2

    def points(index):
        corners, ids = corners_by_frame[index]
        obj = object_points if ids is None else object_points[ids]
        return np.asarray(obj, np.float32), np.asarray(corners, np.float32)

    pairs = [points(i) for i in rough_frames]
    try:
        rms, K, dist, _, _ = cv2.calibrateCamera([o for o, _ in pairs], [c for _, c in pairs],
                                                 tuple(int(v) for v in image_size), None, None)
    except cv2.error:
        return None
    if not (np.isfinite(rms) and rms < 5.0 and np.isfinite(K).all()):
        return None
    indices, rotations = [], []
    guess = None  # the previous frame's pose: the next frame's start, so that a nearly frontal board's pose
    for index in sorted(corners_by_frame):  # does not flip between the two solutions a plane allows
        obj, img = points(index)
        if len(obj) < 6:
            continue
        use = guess is not None and index - indices[-1] <= MAX_GAP_FRAMES
        ok, rvec, tvec = cv2.solvePnP(obj.astype(np.float64), img.astype(np.float64), K, dist,
                                      *(guess if use else (None, None)), useExtrinsicGuess=use)
        if ok:
            indices.append(index)
            rotations.append(cv2.Rodrigues(rvec)[0])
            guess = (rvec.copy(), tvec.copy())
    return indices, rotations


def _at(signal: RateSignal, times: np.ndarray) -> np.ndarray:
    """``signal`` linearly interpolated at ``times`` (its clock); NaN where its neighbouring samples
    are more than MAX_GAP_FRAMES frames apart or ``times`` is outside it."""
    t, r = signal.times, signal.rates
    k = np.searchsorted(t, times)
    inside = (k > 0) & (k < len(t))
    lo, hi = np.clip(k - 1, 0, len(t) - 1), np.clip(k, 0, len(t) - 1)
    near = inside & (t[hi] - t[lo] <= MAX_GAP_FRAMES / signal.fps + 1e-9)
    out = np.interp(times, t, r)
    out[~near] = np.nan
    return out


def _correlations(x: np.ndarray, Y: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted correlation of ``x`` (n,) with each row of ``Y`` (L, n) (NaN: no sample) under each
    row of ``weights`` (B, n) → ((B, L) correlations, (L,) samples per lag)."""
    mask = np.isfinite(Y)
    Y0 = np.where(mask, Y, 0.0)
    W = weights[:, None, :] * mask[None]  # (B, L, n)
    n = W.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = (W * x).sum(axis=2) / n, (W * Y0).sum(axis=2) / n
        sxy = (W * x * Y0).sum(axis=2) / n - mx * my
        sxx = (W * x * x).sum(axis=2) / n - mx * mx
        syy = (W * Y0 * Y0).sum(axis=2) / n - my * my
        r = sxy / np.sqrt(np.maximum(sxx * syy, 0.0))
    return np.where(np.isfinite(r), r, -np.inf), mask.sum(axis=1)


def _other_peaks(curve: np.ndarray, margin: float) -> np.ndarray:
    """Where ``curve`` has a local maximum that a dip of at least ``margin`` separates from its
    global maximum (a peak of its own, not a shoulder of the best one)."""
    best = int(np.argmax(curve))
    inner = np.r_[False, (curve[1:-1] >= curve[:-2]) & (curve[1:-1] >= curve[2:]), False]
    out = np.zeros(len(curve), bool)
    for k in np.flatnonzero(inner & np.isfinite(curve)):
        between = curve[min(k, best):max(k, best) + 1]
        out[k] = k != best and np.min(between) <= curve[k] - margin
    return out


def _peak(curve: np.ndarray, lags: np.ndarray, k: int | None = None) -> float:
    """The lag of ``curve``'s maximum (or of its point ``k``), refined by the parabola through it
    and its neighbours."""
    k = int(np.argmax(curve)) if k is None else k
    if 0 < k < len(curve) - 1 and np.isfinite(curve[k - 1:k + 2]).all():
        a, b, c = curve[k - 1:k + 2]
        denominator = a - 2 * b + c
        if denominator < 0:
            return float(lags[k] + 0.5 * (a - c) / denominator * (lags[1] - lags[0]))
    return float(lags[k])


def estimate_offset(reference: RateSignal, signal: RateSignal, name: str, seed: int = 0) -> Offset:
    """Camera ``name``'s offset against the reference camera from their rate signals (module doc)."""
    for who, s in (("the reference camera", reference), (f"camera {name}", signal)):
        if len(s.rates) < MIN_SAMPLES:
            raise InputError(f"camera {name}: cannot estimate its clock offset: the board is found in too few "
                             f"neighbouring frames of {who} ({len(s.rates)} rate samples, at least {MIN_SAMPLES}); "
                             f"give offset {name}=SECONDS", param="offset")
        if not np.nanmax(s.rates) > STILL_DEG_S:
            raise InputError(f"camera {name}: cannot estimate its clock offset: the board hardly turns in {who}'s "
                             f"video (at most {np.nanmax(s.rates):.2g}°/s, at least {STILL_DEG_S:g} needed); give "
                             f"offset {name}=SECONDS", param="offset")
    shorter = min(reference.duration, signal.duration)
    step = 1.0 / (reference.fps * LAG_STEPS_PER_FRAME)
    # overlap of [0, D_ref] and [L, L + D_cam] at least MIN_OVERLAP_SHARE of the shorter video
    low = MIN_OVERLAP_SHARE * shorter - signal.duration
    high = reference.duration - MIN_OVERLAP_SHARE * shorter
    lags = np.arange(math.floor(low / step), math.ceil(high / step) + 1) * step
    lags = lags[np.abs(lags) <= MAX_SEARCH_S]
    x = reference.rates
    curve, counts = np.full(len(lags), -np.inf), np.zeros(len(lags), int)
    for start in range(0, len(lags), LAG_CHUNK):  # a chunk of lags at a time: memory ∝ LAG_CHUNK × samples
        part = slice(start, start + LAG_CHUNK)
        Y = np.array([_at(signal, reference.times - lag) for lag in lags[part]])
        values, counts[part] = _correlations(x, Y, np.ones((1, len(x))))
        curve[part] = np.where(counts[part] >= MIN_SAMPLES, values[0], -np.inf)
    refuse = f"camera {name}: its clock offset is not determined by the board's motion ({{}}); give offset {name}=SECONDS"
    if not np.isfinite(curve).any():
        raise InputError(refuse.format(f"fewer than {MIN_SAMPLES} rate samples overlap at any offset"),
                         param="offset")
    # the peak chosen by its significance, the Fisher z √(n − 3): a large overlap's match beats a
    # few samples' chance one
    with np.errstate(invalid="ignore"):
        score = np.where(np.isfinite(curve), np.arctanh(np.clip(curve, -0.999, 0.999)) * np.sqrt(counts - 3.0),
                         -np.inf)
    best = int(np.argmax(score))
    away = _other_peaks(score, MIN_Z_MARGIN) & (np.abs(lags - lags[best]) >= 2.0 / reference.fps)
    if curve[best] < MIN_PEAK or score[best] < MIN_Z:
        raise InputError(refuse.format(f"the best correlation of the rotation rates is {curve[best]:.2f} over "
                                       f"{counts[best]} samples (Fisher z·√(n−3) {score[best]:.2g}; at least "
                                       f"{MIN_PEAK:g} and {MIN_Z:g})"), param="offset")
    if best in (0, len(lags) - 1):
        raise InputError(refuse.format("the best match is at the edge of the offsets searched"), param="offset")
    rivals = [int(k) for k in np.flatnonzero(away) if score[k] > score[best] - MIN_Z_MARGIN]
    if rivals:
        best = _settle(reference, signal, [best, *rivals], (lags, curve, counts), refuse)
    seconds = _peak(curve, lags, best)
    window = slice(max(0, best - 2 * LAG_STEPS_PER_FRAME), best + 2 * LAG_STEPS_PER_FRAME + 1)
    Y = np.array([_at(signal, reference.times - lag) for lag in lags[window]])
    sigma = _bootstrap_sigma(x, Y, lags[window], reference, seed)
    method = "the board's rotation rate"
    if reference.poses is not None and signal.poses is not None:
        from .video_align import refine

        fine = refine(reference.poses, signal.poses, seconds, MAX_GAP_FRAMES, FINE_BOOTSTRAP, BLOCK_SECONDS, seed)
        if fine is not None:
            seconds, sigma, _ = fine
            method += ", refined where the rig's relative rotation is most constant"
    return Offset(seconds, sigma, signal.fps, False, float(curve[best]), int(counts[best]), method)


def _settle(reference: RateSignal, signal: RateSignal, candidates: list[int], curves, refuse: str) -> int:
    """Of rate peaks that match alike (``candidates``, positions in ``lags``), the one at which the
    rig's relative rotation is far the most constant (rms angle at most :data:`SETTLE_RATIO` × any
    other's: :mod:`.video_align`); else the refusal ``refuse`` naming the two best."""
    lags, curve, counts = curves
    spread = {}
    if reference.poses is not None and signal.poses is not None:
        from .video_align import refine

        for k in candidates:
            fine = refine(reference.poses, signal.poses, _peak(curve, lags, k), MAX_GAP_FRAMES, 0, BLOCK_SECONDS)
            spread[k] = fine[2] if fine is not None else math.inf
    order = sorted(candidates, key=lambda k: spread.get(k, math.inf))
    first, second = order[0], order[1]
    if math.isfinite(spread.get(first, math.inf)) and spread[first] <= SETTLE_RATIO * spread.get(second, math.inf):
        return first
    a, b = sorted((first, second), key=lambda k: -curve[k])
    said = (f"; the rig's relative rotation as steady at both: {spread[a]:.2g}° and {spread[b]:.2g}° rms"
            if a in spread and b in spread else "")
    raise InputError(refuse.format(f"offsets {lags[a]:+.3f} s and {lags[b]:+.3f} s match alike: correlation "
                                   f"{curve[a]:.2f} over {counts[a]} samples and {curve[b]:.2f} over {counts[b]}"
                                   + said), param="offset")


def _bootstrap_sigma(x, Y, lags, reference: RateSignal, seed: int) -> float:
    """The 1-σ of the peak's lag over a block bootstrap of the reference's samples (module doc);
    each resampling's peak searched among ``lags`` (within two frames of the estimate; ``Y``: the
    camera's rates there)."""
    rng = np.random.default_rng(seed)
    blocks = np.floor(reference.times / BLOCK_SECONDS).astype(int)
    ids = np.unique(blocks)
    draws = rng.choice(ids, size=(BOOTSTRAP, len(ids)))
    weights = np.array([np.bincount(np.searchsorted(ids, d), minlength=len(ids))[np.searchsorted(ids, blocks)]
                        for d in draws], float)
    curves, _ = _correlations(x, Y, weights)
    peaks = [_peak(c, lags) for c in curves if np.isfinite(c).any()]
    return float(np.std(peaks)) if len(peaks) > 1 else float("nan")
