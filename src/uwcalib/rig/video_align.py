"""The fine stage of a clock offset's estimate: the offset at which the rig's relative rotation
is most constant.

A rigid rig sees the board turned by ``R_cam(t) = R_rig R_first(t)`` at every instant ``t``, so
at the true offset ``R_cam(t − offset) R_first(t)ᵀ`` is the same rotation for every frame of the
first camera; at a wrong one it wanders as fast as the board turns. Near the rate correlation's
estimate (:mod:`.video_sync`; within :data:`WINDOW_FRAMES`), at candidate offsets
:data:`STEP_FRAMES` apart, the camera's board rotation is interpolated (slerp between its frames at
most ``MAX_GAP_FRAMES`` apart) at each frame time of the first camera, and the spread of
``R_cam R_firstᵀ`` about its mean (a clipped mean of squared angles: a pose that flipped counts as
much as :data:`CLIP_FACTOR` × the median angle) is the cost; the least is refined by a parabola.
Its 1-σ is the spread of that minimum over a block bootstrap of the first camera's frames, as
the coarse stage's. Every camera is posed by ``cv2.solvePnP`` with its own quick calibration, so
the cost needs no rig calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the candidate offsets: within this many frames of the coarse estimate, this far apart
WINDOW_FRAMES, STEP_FRAMES = 1.0, 0.05
#: an angle counts at most this × the median angle at the best offset
CLIP_FACTOR = 3.0
#: the fewest frames compared at an offset
MIN_FRAMES = 8


@dataclass(frozen=True)
class Poses:
    """A camera's board rotations: ``frames`` (M,) increasing frame indices, ``rotations`` (M, 3,
    3), its video's ``fps``."""

    frames: np.ndarray
    rotations: np.ndarray
    fps: float


def _interpolated(poses: Poses, times: np.ndarray, max_gap: int):
    """Quaternions (n, 4) of ``poses`` slerped at ``times`` (its clock) and where they exist."""
    from scipy.spatial.transform import Rotation

    position = times * poses.fps
    k = np.searchsorted(poses.frames, position)
    ok = (k > 0) & (k < len(poses.frames))
    lo, hi = np.clip(k - 1, 0, len(poses.frames) - 1), np.clip(k, 0, len(poses.frames) - 1)
    gap = poses.frames[hi] - poses.frames[lo]
    ok &= (gap <= max_gap) & (gap > 0)
    fraction = np.where(ok, (position - poses.frames[lo]) / np.maximum(gap, 1), 0.0)
    start = Rotation.from_matrix(poses.rotations[lo])
    turn = Rotation.from_matrix(poses.rotations[hi]) * start.inv()
    out = (Rotation.from_rotvec(turn.as_rotvec() * fraction[:, None]) * start).as_quat()
    return out, ok


def _relative(reference: Poses, camera: Poses, lags: np.ndarray, max_gap: int):
    """(L, n, 4) quaternions of R_cam R_firstᵀ at each lag and (L, n) where they exist."""
    from scipy.spatial.transform import Rotation

    first = Rotation.from_matrix(reference.rotations).inv()
    times = reference.frames / reference.fps
    quats, valid = [], []
    for lag in lags:
        q, ok = _interpolated(camera, times - lag, max_gap)
        quats.append((Rotation.from_quat(q) * first).as_quat())
        valid.append(ok)
    return np.array(quats), np.array(valid)


def _costs(quats: np.ndarray, valid: np.ndarray, weights: np.ndarray, clip: float | None):
    """(L,) the clipped weighted mean squared angle (rad²) of each lag's rotations about their mean,
    and the clip used (from the best lag's median angle when ``clip`` is None)."""
    from scipy.spatial.transform import Rotation

    angles = np.full(valid.shape, np.nan)
    for k in range(len(quats)):
        w = weights * valid[k]
        if (w > 0).sum() < MIN_FRAMES:
            continue
        mean = Rotation.from_quat(quats[k][w > 0]).mean(weights=w[w > 0])
        angles[k, w > 0] = (Rotation.from_quat(quats[k][w > 0]) * mean.inv()).magnitude()
    if clip is None:
        medians = np.nanmedian(np.where(weights > 0, angles, np.nan), axis=1) if np.isfinite(angles).any() else None
        if medians is None or not np.isfinite(medians).any():
            return np.full(len(quats), np.inf), None
        clip = CLIP_FACTOR * float(np.nanmin(medians))
    squared = np.minimum(np.nan_to_num(angles, nan=0.0), clip) ** 2
    w = weights[None] * valid * np.isfinite(angles)
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = (w * squared).sum(axis=1) / w.sum(axis=1)
    return np.where(np.isfinite(cost) & ((w > 0).sum(axis=1) >= MIN_FRAMES), cost, np.inf), clip


def _minimum(cost: np.ndarray, lags: np.ndarray) -> float | None:
    k = int(np.argmin(cost))
    if not np.isfinite(cost[k]):
        return None
    if 0 < k < len(cost) - 1 and np.isfinite(cost[k - 1:k + 2]).all():
        a, b, c = cost[k - 1:k + 2]
        curvature = a - 2 * b + c
        if curvature > 0:
            return float(lags[k] + 0.5 * (a - c) / curvature * (lags[1] - lags[0]))
    return float(lags[k])


def refine(reference: Poses, camera: Poses, coarse: float, max_gap: int, bootstrap: int, block_s: float,
           seed: int = 0) -> tuple[float, float, float] | None:
    """(offset s, its 1-σ s, the rms angle, degrees, of R_cam R_firstᵀ about its mean there) at
    which R_cam R_firstᵀ is most constant near ``coarse`` (module doc), or None when too few frames
    compare or the least cost is at the window's edge."""
    period = 1.0 / reference.fps
    lags = coarse + np.arange(-WINDOW_FRAMES, WINDOW_FRAMES + 1e-9, STEP_FRAMES) * period
    quats, valid = _relative(reference, camera, lags, max_gap)
    ones = np.ones(len(reference.frames))
    cost, clip = _costs(quats, valid, ones, None)
    best = int(np.argmin(cost))
    if clip is None or not np.isfinite(cost[best]) or best in (0, len(lags) - 1):
        return None
    seconds = _minimum(cost, lags)
    rng = np.random.default_rng(seed)
    blocks = np.floor(reference.frames / reference.fps / block_s).astype(int)
    ids = np.unique(blocks)
    peaks = []
    for _ in range(bootstrap):
        counts = np.bincount(rng.integers(0, len(ids), len(ids)), minlength=len(ids))
        found = _minimum(_costs(quats, valid, counts[np.searchsorted(ids, blocks)].astype(float), clip)[0], lags)
        if found is not None:
            peaks.append(found)
    return seconds, float(np.std(peaks)) if len(peaks) > 1 else float("nan"), float(np.degrees(np.sqrt(cost[best])))
