"""Which frames of a live stream to keep: the video frame-selection rules of
:mod:`uwcalib.detection.frames`, applied to one frame at a time as it arrives.

A screened frame (:func:`uwcalib.detection.frames._screen`: the board found at screening
resolution, its edge width, outline and tilt) is dropped when it shows no board; when it is
blurred (edge width above :data:`~uwcalib.detection.frames.BLUR_FACTOR` × the median of the frames
with a board so far); when its board moves (faster than
:data:`~uwcalib.detection.frames.MOVING_FACTOR` × the median speed so far, at least
:data:`~uwcalib.detection.frames.MIN_MOVING_PX` px per frame, from
:func:`~uwcalib.detection.frames.board_speeds`); when its outline is within
:data:`~uwcalib.detection.frames.DUPLICATE_PX_FRACTION` of the image diagonal of a kept frame's
(a near-duplicate); once ``max_frames`` are kept; and, once a rough calibration exists, when it
adds less than :data:`~uwcalib.detection.frames.MIN_GAIN_NATS` of information about the
intrinsics (:func:`~uwcalib.detection.frames.frame_information`: Kalibr's gating, which is online
by nature). Every other frame is kept, with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..detection.frames import (BLUR_FACTOR, DUPLICATE_PX_FRACTION, MIN_GAIN_NATS, MIN_MOVING_PX, MOVING_FACTOR,
                                Screened, board_speeds, frame_information, label)


@dataclass(frozen=True)
class Decision:
    """``keep`` or not, and why (the words of :mod:`uwcalib.detection.frames`' report)."""

    keep: bool
    reason: str


class FrameJudge:
    """The keep-or-drop rules of the module doc, with what they remember: the edge widths and
    speeds of the frames with a board, the previous one, the kept frames' screenings."""

    def __init__(self, image_size, object_points, max_frames: int, min_gain_nats: float = MIN_GAIN_NATS) -> None:
        self.image_size = tuple(image_size)
        self.object_points = np.asarray(object_points, float)
        self.max_frames = max_frames
        self.min_gain_nats = min_gain_nats
        self.diagonal = math.hypot(*self.image_size)
        self.widths: list[float] = []
        self.speeds: list[float] = []
        self.previous: Screened | None = None
        self.kept: list[Screened] = []
        self._information = None  # (rough, kept count, summed information of the kept frames)

    def judge(self, s: Screened, rough=None) -> Decision:
        """The decision for screened frame ``s``; rough: (K, dist) of a first calibration (OpenCV's
        5 distortion terms) or None. Kept frames are remembered (:meth:`forget` undoes one)."""
        if s.corners is None:
            return Decision(False, "no board")
        speed = self._speed(s)
        self.widths.append(s.edge_width)
        limit = BLUR_FACTOR * float(np.nanmedian(self.widths)) if np.isfinite(self.widths).any() else math.inf
        if not s.edge_width <= limit:
            return Decision(False, f"blurred (edge width {s.edge_width:.2f} px > {limit:.2f} px)")
        fastest = max(MIN_MOVING_PX, MOVING_FACTOR * float(np.median(self.speeds))) if self.speeds else math.inf
        if speed > fastest:
            return Decision(False, f"moving ({speed:.1f} px/frame > {fastest:.1f})")
        near = self._nearest_kept(s)
        if near is not None and near[1] < DUPLICATE_PX_FRACTION:
            return Decision(False, f"near-duplicate of {label(near[0].index)}")
        if len(self.kept) >= self.max_frames:
            return Decision(False, f"enough frames ({self.max_frames} kept)")
        gain = self._gain(s, rough)
        if gain is not None and gain < self.min_gain_nats:
            return Decision(False, f"adds little (information gain {gain:.3g} nats)")
        self.kept.append(s)
        where = "the first" if near is None else \
            f"outline {100 * near[1]:.0f} % of the diagonal from {label(near[0].index)}"
        gained = "" if gain is None else f", information gain {gain:.2f} nats"
        return Decision(True, f"kept: sharp (edge width {s.edge_width:.2f} px), {where}{gained}")

    def forget(self, s: Screened) -> None:
        """Undo the keeping of ``s`` (its full-resolution detection failed)."""
        self.kept = [k for k in self.kept if k is not s]

    def _speed(self, s: Screened) -> float:
        """Px per frame of the board since the previous frame with a board (NaN: too far back)."""
        previous, self.previous = self.previous, s
        if previous is None:
            return float("nan")
        speed = float(board_speeds([previous, s])[1])
        if np.isfinite(speed):
            self.speeds.append(speed)
        return speed

    def _nearest_kept(self, s: Screened):
        """(kept screening, its outline's mean corner distance / image diagonal) nearest ``s``'s."""
        if not self.kept:
            return None
        outlines = np.array([k.outline for k in self.kept])
        distance = np.linalg.norm(outlines - s.outline, axis=2).mean(axis=1) / self.diagonal
        best = int(np.argmin(distance))
        return self.kept[best], float(distance[best])

    def _gain(self, s: Screened, rough) -> float | None:
        """½ log of the ratio of the intrinsics' information (log det) with and without ``s``
        (nats), at the rough calibration; None without one."""
        if rough is None or len(self.kept) < 3:
            return None
        K, dist = rough
        if self._information is None or self._information[0] is not rough or self._information[1] != len(self.kept):
            info = frame_information(self.kept, self.object_points, K, dist)
            self._information = (rough, len(self.kept), np.nansum(info, axis=0))
        total = self._information[2]
        new = frame_information([s], self.object_points, K, dist)[0]
        if not np.isfinite(new).all():
            return None
        scale = np.sqrt(np.abs(np.diag(total)))
        scale[~(scale > 0)] = 1.0
        total, new = total / np.outer(scale, scale), new / np.outer(scale, scale)
        total = total + 1e-9 * np.eye(len(total))
        return 0.5 * float(np.linalg.slogdet(total + new)[1] - np.linalg.slogdet(total)[1])
