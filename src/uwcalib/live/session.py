"""A live calibration session (:class:`LiveSession`): frames read, screened and kept on worker
threads, a quick calibration after each kept frame, the state a page shows, and the full
calibration on request.

Four threads: the *reader* decodes frames (a video file at its own rate, times ``speed``; a
camera or stream as they come) into a one-frame slot — a frame still in the slot when the next
arrives is *skipped* (counted), so detection never falls behind the stream; the *detector* screens
the frame in the slot (:func:`uwcalib.detection.frames._screen`), judges it
(:class:`~uwcalib.live.selection.FrameJudge`) and detects a kept one at full resolution
(:func:`uwcalib.detection.views.detect_view`); the *calibrator* recomputes the quick calibration,
the uncertainty map (:func:`~uwcalib.live.guidance.quick_look`) from the latest kept frames
whenever they change; the *advisor* the suggestion at the latest quick calibration
(:func:`~uwcalib.live.guidance.next_view`, seconds: on its own thread so that the quick
calibrations keep up).
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.observations import ImageRecord
from ..detection.frames import _screen, _thread_detector, label, reason_kind
from ..detection.views import assemble, detect_view
from . import guidance
from .picture import live_picture, thumbnail
from .selection import FrameJudge
from .source import open_source

#: the frames kept at most (the issue's target: ≤ 30 for a 60 s dive)
DEFAULT_MAX_FRAMES = 30
#: the worst-cell 1-σ projection uncertainty (px, at infinity) the progress meter aims at
DEFAULT_TARGET_PX = 1.0
#: the handling rate is measured over this many recent frames
RATE_WINDOW = 30
#: a camera or stream that gives no frame this many times in a row, RETRY_SECONDS apart, has stopped
STREAM_RETRIES = 100
RETRY_SECONDS = 0.05
#: after each advice (seconds of work in the interpreter the detector shares), the advisor rests this
#: many times as long: at 1280x720 on 2 cores, advising without a rest cost the detector 40 % of
#: its frames (16.5 against 28 handled per second, the machine loaded)
ADVICE_REST = 1.0
#: dropped frames listed in the state (the latest)
RECENT = 12


@dataclass
class KeptFrame:
    index: int
    gray: np.ndarray
    detection: object  # ViewDetection at full resolution
    reason: str
    thumb: bytes


class LiveSession:
    """Frames from ``source`` (:func:`~uwcalib.live.source.open_source`: a camera index, a video
    file, a stream URL) of ``target`` (a chessboard, ChArUco or board-file target).

    options: :func:`uwcalib.calibrate`'s keywords for :meth:`calibrate_now` (the quick
    calibration uses OpenCV's, of the same model where OpenCV has it). speed: a video file's
    playback rate (1: its own; None: every frame, as fast as they are handled, none skipped —
    for tests and replays). :meth:`start`, then :meth:`state`, :meth:`picture`,
    :meth:`calibrate_now`; :meth:`stop`.
    """

    def __init__(self, source, target, *, options: dict | None = None, max_frames: int = DEFAULT_MAX_FRAMES,
                 target_px: float = DEFAULT_TARGET_PX, speed: float | None = 1.0, detector: str = "auto") -> None:
        if max_frames < guidance.MIN_VIEWS:
            raise InputError(f"max_frames {max_frames}: calibration needs at least {guidance.MIN_VIEWS}",
                             param="max_frames")
        if not 0 < target_px < float("inf"):
            raise InputError(f"target_px {target_px}: a positive uncertainty in px", param="target_px")
        if speed is not None and not 0 < speed <= 1000:  # also NaN
            raise InputError(f"speed {speed}: a playback speed above 0 and at most 1000 (1: the video's own rate)",
                             param="speed")
        self.source = open_source(source)
        self.target = target
        self.options = dict(options or {})
        self.target_px = float(target_px)
        self.speed = speed
        self.detector = detector
        self.judge = FrameJudge(self.source.size, target.object_points(), max_frames)
        self._charuco = _thread_detector(target)
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self._pending = None  # (index, gray) waiting for the detector
        self._latest = (None, None, None)  # (index, gray, corners) of the last handled frame
        self._kept: list[KeptFrame] = []
        self._dropped: dict[int, str] = {}
        self._recent: deque = deque(maxlen=RECENT)
        self._reasons: Counter = Counter()
        self._times: deque = deque(maxlen=RATE_WINDOW)
        self._counts = Counter()  # read, handled, skipped
        self._look = None
        self._advice = None
        self._history: list[dict] = []
        self._flags = {"read_done": False, "detect_done": False, "calib_done": False, "advise_done": False}
        self._errors: list[str] = []
        self._notes: dict[str, str] = {}  # what failed last, by step, until it works again
        self._started = None
        self._threads: list[threading.Thread] = []

    # --- threads -------------------------------------------------------------------------------
    def start(self) -> "LiveSession":
        self._started = time.monotonic()
        for work in (self._read_loop, self._detect_loop, self._calibrate_loop, self._advise_loop):
            thread = threading.Thread(target=self._guarded(work), name=f"uwcalib-live-{work.__name__}", daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        for thread in self._threads:
            thread.join(timeout)
        if not any(t.is_alive() and "read" in t.name for t in self._threads):  # never under a read in progress
            self.source.release()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until a video file has been played to the end, every kept frame is in the quick
        calibration and its advice is given; True when it has."""
        with self._lock:
            return self._lock.wait_for(lambda: self._flags["advise_done"], timeout)

    def _guarded(self, work):
        """``work`` with its failure recorded in the state (a worker must not die silently)."""
        def run():
            try:
                work()
            except Exception as exc:  # noqa: BLE001 - shown on the page and in state()["errors"]
                with self._lock:
                    self._errors.append(f"{work.__name__}: {type(exc).__name__}: {exc}")
            finally:
                self._finish(work.__name__)
        return run

    def _finish(self, name: str) -> None:
        flag = {"_read_loop": "read_done", "_detect_loop": "detect_done", "_calibrate_loop": "calib_done",
                "_advise_loop": "advise_done"}[name]
        with self._lock:
            self._flags[flag] = True
            self._lock.notify_all()

    def _read_loop(self) -> None:
        import cv2

        paced = self.source.kind == "file" and self.speed is not None
        period = 1.0 / (self.source.fps * self.speed) if paced else 0.0
        every_frame = self.source.kind == "file" and self.speed is None
        start, index, failures = time.monotonic(), 0, 0
        while not self._stop.is_set():
            if paced and (delay := start + index * period - time.monotonic()) > 0:
                self._stop.wait(delay)
            ok, frame = self.source.capture.read()
            if not ok or frame is None:
                failures += 1
                if self.source.kind == "file":
                    break
                if failures > STREAM_RETRIES:
                    with self._lock:
                        self._errors.append(f"{self.source.name}: no frame for {STREAM_RETRIES * RETRY_SECONDS:g} s; "
                                            "the stream has stopped")
                    break
                self._stop.wait(RETRY_SECONDS)
                continue
            failures = 0
            gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
            self._offer(index, gray, every_frame)
            index += 1

    def _offer(self, index: int, gray: np.ndarray, wait: bool) -> None:
        """Put a frame in the detector's slot; the one still there is skipped (or, ``wait``, waited for)."""
        with self._lock:
            if wait:
                self._lock.wait_for(lambda: self._pending is None or self._stop.is_set())
            if self._pending is not None:
                self._counts["skipped"] += 1
            self._pending = (index, gray)
            self._counts["read"] += 1
            self._lock.notify_all()

    def _detect_loop(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._pending is not None or self._flags["read_done"] or self._stop.is_set())
                if self._stop.is_set() or self._pending is None:
                    return
                (index, gray), self._pending = self._pending, None
                self._lock.notify_all()
            self._handle(index, gray)

    def _handle(self, index: int, gray: np.ndarray) -> None:
        screened = _screen(gray, self.target, index, self._charuco())
        with self._lock:
            rough = None if self._look is None else self._look["rough"]
        decision = self.judge.judge(screened, rough)
        kept = None
        if decision.keep:
            found = detect_view(gray, self.target, self.detector, self._charuco())
            if found.corners is None:
                self.judge.forget(screened)
                decision = type(decision)(False, f"not found at full resolution ({found.detail})")
            else:
                kept = KeptFrame(index, gray, found, decision.reason, thumbnail(gray, found.corners))
        with self._lock:
            self._counts["handled"] += 1
            self._times.append(time.monotonic())
            self._latest = (index, gray, screened.corners)
            if kept is not None:
                self._kept.append(kept)
            else:
                self._dropped[index] = decision.reason
                self._recent.append((index, decision.reason))
                self._reasons[reason_kind(decision.reason)] += 1
            self._lock.notify_all()

    def _calibrate_loop(self) -> None:
        done = 0
        while True:
            with self._lock:
                self._lock.wait_for(lambda: len(self._kept) != done or self._flags["detect_done"] or self._stop.is_set())
                if self._stop.is_set() or len(self._kept) == done:
                    return
                kept = list(self._kept)
            done = len(kept)
            if done < guidance.MIN_VIEWS:
                continue
            look = self._attempt("quick calibration", lambda: guidance.quick_look(
                self._observations(kept), self.options.get("model", "opencv5"), self.target_px))
            if look is None:
                continue
            with self._lock:
                self._look = look
                self._history.append({"kept": done, "worst_cell_px": _number(look["worst_cell_px"]),
                                      "median_px": _number(look["median_px"]), "seconds": self._elapsed()})
                self._lock.notify_all()

    def _advise_loop(self) -> None:
        advised = None
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._look is not advised or self._flags["calib_done"] or self._stop.is_set())
                if self._stop.is_set() or self._look is advised:
                    return
                advised = self._look
            began = time.monotonic()
            advice = self._attempt("next view", lambda: guidance.next_view(advised))
            with self._lock:
                self._advice = advice if advice is not None else self._advice
            if not self._flags["detect_done"]:  # a rest as long as the work times ADVICE_REST: the detector's share
                self._stop.wait(ADVICE_REST * (time.monotonic() - began))

    def _attempt(self, what: str, work):
        """``work()``, or None with its failure noted in the state (a degenerate set of views must
        not end the session: the next kept frame tries again)."""
        try:
            value = work()
        except Exception as exc:  # noqa: BLE001 - the note says what failed
            with self._lock:
                self._notes[what] = f"{what} failed: {exc}" if isinstance(exc, InputError) else \
                    f"{what} failed: {type(exc).__name__}: {exc}"
            return None
        with self._lock:
            self._notes.pop(what, None)
        return value

    def _observations(self, kept: list[KeptFrame]):
        views = [(label(k.index), k.gray, None, k.detection) for k in kept]
        return assemble(views, self.target, self.source.size, self.source.name, board_check="off")

    def _elapsed(self) -> float:
        return 0.0 if self._started is None else time.monotonic() - self._started

    # --- what the page shows -------------------------------------------------------------------
    def state(self) -> dict:
        """The session as plain JSON-ready values (module doc; uncertainties in px, worst-direction
        1-σ projection uncertainty at infinity)."""
        with self._lock:
            look, advice, counts = self._look, self._advice, dict(self._counts)
            state = {
                "source": {"name": self.source.name, "kind": self.source.kind, "fps": self.source.fps,
                           "image_size": list(self.source.size)},
                "running": not self._flags["advise_done"], "finished": self._flags["read_done"],
                "frames": {"read": counts.get("read", 0), "handled": counts.get("handled", 0),
                           "skipped": counts.get("skipped", 0), "kept": len(self._kept),
                           "dropped": len(self._dropped)},
                "rate_fps": self._rate(), "seconds": self._elapsed(),
                "kept": [{"index": k.index, "name": label(k.index), "reason": k.reason,
                          "thumb": f"/thumb/{k.index}.jpg"} for k in self._kept],
                "dropped_reasons": dict(self._reasons),
                "recent_dropped": [{"index": i, "name": label(i), "reason": r} for i, r in self._recent],
                "history": list(self._history), "errors": list(self._errors),
                "notes": list(self._notes.values()),
                "target_px": self.target_px,
            }
            last_drop = self._recent[-1][1] if self._recent else None
        state.update(_look_state(look, advice))
        state["cue"] = guidance.cue(advice, len(state["kept"]), last_drop)
        return state

    def _rate(self) -> float:
        """Frames handled per second over the last :data:`RATE_WINDOW` (0 before two)."""
        times = self._times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def picture(self) -> bytes:
        """JPEG of the latest handled frame, corners and the suggested next outline drawn."""
        with self._lock:
            index, gray, corners = self._latest
            advice = self._advice
        outline = None
        if advice is not None and advice["suggestions"]:
            outline = advice["suggestions"][0]["outline"]
        return live_picture(gray, corners, outline, "" if index is None else label(index))

    def thumb(self, index: int) -> bytes | None:
        with self._lock:
            return next((k.thumb for k in self._kept if k.index == index), None)

    # --- the full calibration ------------------------------------------------------------------
    def kept_observations(self):
        """Observations of the kept frames (full-resolution corners), in frame order."""
        with self._lock:
            kept = sorted(self._kept, key=lambda k: k.index)
        if len(kept) < guidance.MIN_VIEWS:
            raise InputError(f"{len(kept)} frame(s) kept so far; calibration needs at least {guidance.MIN_VIEWS}")
        return self._observations(kept), kept

    def calibrate_now(self, out_folder, force: bool = False, report: bool = True) -> dict:
        """The full :func:`uwcalib.calibrate` of the kept frames (``options``), written into
        ``out_folder`` (new or empty; nothing replaced): ``calibration.yaml``, ``report.html`` and
        ``frames/`` (the kept frames as PNG, ``frames.csv``, ``board.yaml``); ``report=False``: no
        HTML report. An untrusted verdict writes nothing unless ``force``. Returns what was written, the rms and the verdict."""
        from .writing import calibrate_and_write

        obs, kept = self.kept_observations()
        with self._lock:
            lines = self._report(kept)
        return calibrate_and_write(obs, {k.index: k.gray for k in kept}, lines, self.target, self.options,
                                   Path(out_folder), force, report)

    def _report(self, kept: list[KeptFrame]) -> list[ImageRecord]:
        """Every handled frame's line for ``frames.csv``: kept (why) or skipped (why), in order."""
        lines = {k.index: ImageRecord(label(k.index), "found", detail=k.reason) for k in kept}
        lines.update({i: ImageRecord(label(i), "skipped", detail=r) for i, r in self._dropped.items()})
        return [lines[i] for i in sorted(lines)]


def _look_state(look: dict | None, advice: dict | None) -> dict:
    """The quick calibration's and the advice's part of :meth:`LiveSession.state`."""
    if look is None:
        return {"calibration": None, "coverage": None, "uncertainty": None, "suggestion": None, "progress": 0.0,
                "missing_tilts": []}
    result = look["result"]
    suggestion = None
    if advice is not None and advice["suggestions"]:
        s = advice["suggestions"][0]
        suggestion = {"cell": list(s["cell"]), "region": s["region"], "distance": float(s["distance"]),
                      "tilt": s["tilt"], "worst_px_after": _number(s["worst_px"]),
                      "outline": [[_number(round(float(u), 1)), _number(round(float(v), 1))] for u, v in s["outline"]]}
    cells = [[_number(v) for v in row] for row in look["cells_px"]]
    return {
        "calibration": {"views": len(result.per_view_rms), "model": result.model, "rms_px": float(result.rms),
                        "parameters": dict(zip(result.param_names, map(float, result.camera.params)))},
        "coverage": {"covered_fraction": look["coverage"]["covered_fraction"],
                     "empty_cells": [list(c) for c in look["coverage"]["empty_cells"]],
                     "cells": look["coverage"]["cells"]},
        "uncertainty": {"worst_cell_px": _number(look["worst_cell_px"]), "median_px": _number(look["median_px"]),
                        "distance": "infinity", "cells_px": cells,
                        "metric": "worst-direction 1-sigma projection uncertainty (px)"},
        "suggestion": suggestion, "missing_tilts": [] if advice is None else list(advice["missing_tilts"]),
        "progress": float(look["progress"]),
    }


def _number(value) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None
