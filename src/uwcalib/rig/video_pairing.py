"""Captures from a rig's videos, one per camera: every frame screened for the board (the video
screening of :mod:`uwcalib.detection.frames`), the clocks put together (offsets given, or
estimated from the board's motion: :mod:`.video_sync`), frames of the cameras paired whose times
on the first camera's clock are within half of its frame period, and the captures to calibrate
from chosen by the video frame-selection rules.

Choice: each camera's frames are screened and chosen as ``uwcalib calibrate video.mp4`` chooses
them (:func:`uwcalib.detection.frames.choose`: blurred and moving frames out, near-duplicates
out, by the intrinsics' information gain or coverage). A capture holding a frame some camera
chose is a candidate; in it, every camera's frame that is sharp and still (chosen, or skipped
only as a near-duplicate or as adding little) is kept. Candidates seen by more cameras come first
(then by how many cameras chose them), up to ``max_frames``; a capture some cameras miss stays as
the evidence of the cameras that see the board. The kept frames are then detected at full
resolution (:func:`uwcalib.detection.views.detect_view`), optionally with each other camera's frame
on the other side of the first camera's frame time: its corners are then interpolated to that time
(:func:`interpolate_corners`, when ``VideoSync(interpolate=True)``, ``--interpolate``; by default
the paired frame whole, up to half a frame apart).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..detection.frames import DEFAULT_MAX_FRAMES, FrameOptions, Video, choose, label, screen_frames
from .pairing import Pairing
from .video_sync import Offset, board_rotations, estimate_offset, rotation_rates

#: a frame skipped for one of these reasons is still sharp and still, usable in a capture
USABLE_REASONS = ("near-duplicate", "adds little")
#: the quick calibration of the rotation signal: this many frames by the coverage rule
ROUGH_FRAMES = 15


@dataclass(frozen=True)
class VideoSync:
    """How a rig's videos are put together: ``offsets`` {camera: s} given (``t_first = t_cam +
    offset``; a camera not named is estimated), at most ``max_frames`` captures, chosen by
    ``selection`` (``"information"`` or ``"coverage"``, as for one video)."""

    offsets: dict = field(default_factory=dict)
    max_frames: int = DEFAULT_MAX_FRAMES
    selection: str = "information"
    #: each other camera's corners interpolated to the first camera's frame time, between its two
    #: frames nearest that time (default False: its nearest frame whole, up to half a frame apart;
    #: measured better on one clock offset and worse on another, docs/rigs.md "Videos")
    interpolate: bool = False


@dataclass
class _Track:
    """One camera's video screened: the video, the screening per frame index, the choice."""

    video: Video
    screened: dict
    chosen: set
    why: dict

    def usable(self, index) -> bool:
        if index is None or index not in self.screened or self.screened[index].corners is None:
            return False
        return index in self.chosen or self.why.get(index, "").startswith(USABLE_REASONS)


def _screen(path, target, sync: VideoSync, name: str) -> _Track:
    try:
        video = Video(path)
        options = FrameOptions(max_frames=sync.max_frames, selection=sync.selection)
        screened = screen_frames(video, target, options, lambda n: None)
    except InputError as exc:
        raise InputError.within(f"camera {name}: ", exc) from None
    chosen, why = choose(screened, video.size, sync.max_frames, target.object_points(), sync.selection)
    return _Track(video, {s.index: s for s in screened}, set(chosen), why)


def _duration(track: _Track) -> float:
    return (max(track.screened, default=0) + 1) / track.video.fps


def _rate_signal(track: _Track, target, name: str):
    from ..detection.frames import coverage_order

    found = [s for s in track.screened.values() if s.corners is not None]
    rough = [found[k].index for k in coverage_order(found, track.video.size, ROUGH_FRAMES, {}, float("inf"))] \
        if len(found) >= 3 else []
    posed = board_rotations({s.index: (s.corners, s.ids) for s in found}, target.object_points(),
                            track.video.size, rough) if len(rough) >= 3 else None
    if posed is None:
        raise InputError(f"camera {name}: cannot estimate its clock offset: no quick calibration from its frames "
                         f"({len(found)} with the board); give offset {name}=SECONDS", param="offset")
    return rotation_rates(posed[0], posed[1], track.video.fps, _duration(track))


def clock_offsets(tracks: dict, target, given: dict) -> dict[str, Offset]:
    """Every camera's :class:`Offset` (the first's 0): the given ones, the rest estimated."""
    names = list(tracks)
    out = {names[0]: Offset(0.0, fps=tracks[names[0]].video.fps)}
    reference = None
    for name in names[1:]:
        if name in given:
            out[name] = Offset(float(given[name]), fps=tracks[name].video.fps)
            continue
        if reference is None:
            reference = _rate_signal(tracks[names[0]], target, names[0])
        out[name] = estimate_offset(reference, _rate_signal(tracks[name], target, name), name)
    return out


def pair_frames(tracks: dict, offsets: dict) -> list[dict]:
    """Captures as {camera: frame index}: the first camera's every frame, each other camera's frame
    nearest in time (on the first's clock) when within half the first's frame period (each frame
    used once, the nearest first); a frame paired with none is a capture of its own."""
    names = list(tracks)
    first = tracks[names[0]]
    period = 1.0 / first.video.fps
    n_first = max(first.screened, default=-1) + 1
    captures = [{names[0]: i} for i in range(n_first)]
    alone = []
    for name in names[1:]:
        fps = tracks[name].video.fps
        frames = np.array(sorted(tracks[name].screened), int)
        times = frames / fps + offsets[name].seconds  # on the first camera's clock
        nearest = np.rint(times / period).astype(int)
        gap = np.abs(times - nearest * period)
        taken = {}
        for k in np.argsort(gap, kind="stable"):
            i = int(nearest[k])
            if gap[k] < 0.5 * period and 0 <= i < n_first and i not in taken:
                taken[i] = int(frames[k])
        for i, j in taken.items():
            captures[i][name] = j
        alone += [{name: int(j)} for j in set(frames.tolist()) - set(taken.values())]
    return captures + sorted(alone, key=lambda c: next(iter(c.values())))


def neighbour_frames(tracks: dict, offsets: dict, captures: list[dict]) -> dict:
    """{(camera, capture index): (its other frame nearest the first camera's frame time, weight)}
    for every camera but the first in every capture holding the first's frame: the frame on the
    other side of that time, and its weight in a linear interpolation, the time's distance from
    the paired frame in frame periods (below 0.5)."""
    names = list(tracks)
    first_fps = tracks[names[0]].video.fps
    out = {}
    for i, capture in enumerate(captures):
        if names[0] not in capture:
            continue
        time = capture[names[0]] / first_fps  # on the first camera's clock
        for name in names[1:]:
            if name not in capture:
                continue
            frames = (time - offsets[name].seconds) * tracks[name].video.fps  # on this camera's frame count
            lag = frames - capture[name]
            if abs(lag) > 1e-6:
                out[(name, i)] = (capture[name] + (1 if lag > 0 else -1), float(abs(lag)))
    return out


#: an interpolation keeps at least this share of the paired frame's corners (those both frames
#: found), else the paired frame is used whole
MIN_SHARED_CORNERS = 0.5
#: nor is a frame interpolated whose corners' median step to the neighbour's exceeds this share of
#: the board's extent in the image (a chessboard found numbered from its other end in one frame
#: moves every corner by about the board's size)
MAX_STEP = 0.2


def interpolate_corners(found, other, weight: float):
    """The corners of ``found`` (a :class:`~uwcalib.detection.views.ViewDetection`) moved
    ``weight`` of the way to where ``other`` (the camera's neighbouring frame) saw the same corner
    ids, σ combined as for a weighted mean of independent positions; ``found`` itself when
    ``other`` lost the board or too many of its corners (:data:`MIN_SHARED_CORNERS`), or when its
    corners stepped by more than :data:`MAX_STEP` of the board's extent."""
    from dataclasses import replace

    if other is None or other.corners is None:
        return found
    rows = {int(c): r for r, c in enumerate(other.ids)}
    keep = np.array([r for r, c in enumerate(found.ids) if int(c) in rows], int)
    if len(keep) < max(4, MIN_SHARED_CORNERS * len(found.ids)):
        return found
    there = np.array([rows[int(c)] for c in found.ids[keep]], int)
    span = np.ptp(found.corners[keep], axis=0).max()
    if np.median(np.linalg.norm(other.corners[there] - found.corners[keep], axis=1)) > MAX_STEP * span:
        return found  # a board moved that far in a frame, or found numbered from its other end: not interpolated
    corners = (1.0 - weight) * found.corners[keep] + weight * other.corners[there]
    sigma = None if found.sigma is None else found.sigma[keep]
    if sigma is not None and other.sigma is not None:
        sigma = np.hypot((1.0 - weight) * sigma, weight * other.sigma[there])
    return replace(found, corners=corners, ids=found.ids[keep], sigma=sigma)


def choose_captures(tracks: dict, captures: list[dict], max_frames: int) -> list[dict]:
    """The captures to calibrate from, each reduced to its cameras' usable frames (module doc)."""
    names = list(tracks)
    candidates = []
    for position, capture in enumerate(captures):
        chose = sum(capture.get(n) in tracks[n].chosen for n in names)
        kept = {n: capture[n] for n in names if tracks[n].usable(capture.get(n))}
        if chose and kept:
            candidates.append((-len(kept), -chose, position, kept))
    candidates.sort(key=lambda c: c[:3])
    picked = sorted(candidates[:max_frames], key=lambda c: c[2])
    return [kept for *_, kept in picked]


def _detect(track: _Track, target, detector: str, wanted: set) -> dict:
    """{frame index: ViewDetection} of the ``wanted`` frames at full resolution."""
    from ..detection.images import in_order
    from ..detection.frames import _thread_detector
    from ..detection.views import detect_view

    charuco = _thread_detector(target)
    frames = track.video.frames(0.0, None, wanted)
    return dict(in_order(lambda item: (item[0], detect_view(item[1], target, detector, charuco())), frames))


def captures_from_videos(videos: dict, target, *, detector: str = "auto", sync: VideoSync = VideoSync()):
    """Detect the board in each camera's video and pair the frames (module doc) → (captures for
    :func:`uwcalib.calibrate_rig`, image sizes per camera, capture labels, the :class:`Pairing`,
    the offsets {camera: :class:`Offset`})."""
    if len(videos) < 2:
        raise InputError("a rig needs at least two cameras' videos (NAME=VIDEO ...)")
    tracks = {name: _screen(path, target, sync, name) for name, path in videos.items()}
    offsets = clock_offsets(tracks, target, sync.offsets)
    paired = pair_frames(tracks, offsets)
    chosen = choose_captures(tracks, paired, sync.max_frames)
    between = neighbour_frames(tracks, offsets, chosen) if sync.interpolate else {}
    detected = {n: _detect(t, target, detector, {c[n] for c in chosen if n in c} |
                           {k for (m, _), (k, _) in between.items() if m == n}) for n, t in tracks.items()}
    template = target.object_points()
    captures, table = {}, {}
    interpolated = {name: 0 for name in videos}
    for name in videos:
        obj, img, sigma, names = [], [], [], []
        for i, capture in enumerate(chosen):
            found = detected[name].get(capture.get(name))
            if (name, i) in between and found is not None and found.corners is not None:
                k, weight = between[(name, i)]
                mixed = interpolate_corners(found, detected[name].get(k), weight)
                interpolated[name] += mixed is not found
                found = mixed
            ok = found is not None and found.corners is not None
            obj.append(template[found.ids] if ok else None)
            img.append(found.corners if ok else None)
            sigma.append(found.sigma if ok else None)
            names.append(label(capture[name]) if ok else None)
        captures[name] = (obj, img, sigma) if any(s is not None for s in sigma) else (obj, img)
        table[name] = names
    labels = ["+".join(f"{n}@{table[n][i]}" for n in videos if table[n][i] is not None) for i in range(len(chosen))]
    keep = [i for i, text in enumerate(labels) if text]  # a capture whose every frame lost the board at full size
    captures = {n: tuple([c[i] for i in keep] for c in parts) for n, parts in captures.items()}
    table = {n: [names[i] for i in keep] for n, names in table.items()}
    labels = [labels[i] for i in keep]
    how = _how(list(videos), offsets, paired, table)
    if sync.interpolate and any(interpolated.values()):
        how += "; corners interpolated to the first camera's frame times between the two nearest frames: " + \
            ", ".join(f"{name} in {count} captures" for name, count in interpolated.items() if count)
    sizes = {n: t.video.size for n, t in tracks.items()}
    return captures, sizes, labels, Pairing(labels, table, how), offsets


def _how(names: list[str], offsets: dict, paired: list[dict], table: dict) -> str:
    """The summary's line: the offsets, the frames paired, the captures kept."""
    both = sum(len(c) == len(names) for c in paired)
    n = len(next(iter(table.values())))
    every = sum(all(table[c][i] is not None for c in names) for i in range(n))
    clocks = "; ".join(offsets[name].describe(name) + _near_half(offsets[name], offsets[names[0]].fps)
                       for name in names[1:])
    return (f"videos paired by time (t_{names[0]} = t_cam + offset): {clocks}; {both} frames of {names[0]} paired "
            f"with a frame of every camera within half a frame period; {n} captures chosen, {every} with the board "
            f"in every camera" + (f", {n - every} in some cameras only" if every < n else ""))


def _near_half(offset: Offset, fps: float) -> str:
    """A warning when an estimated offset lies within its 1-σ of half a frame of the first camera
    (at ``fps``): its frames may then be paired a frame off, "" otherwise."""
    if offset.given or not offset.sigma > 0:
        return ""
    frames = offset.seconds * fps
    if abs(frames - np.floor(frames) - 0.5) >= offset.sigma * fps:
        return ""
    return (" [within its 1-σ of half a frame: its frames may be paired a frame off; give the offset, or film at a "
            "higher frame rate]")
