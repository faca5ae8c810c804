"""Frames handled by ``uwcalib live`` at three resolutions (issue 26; docs/live.md's table).

    .venv/bin/python benchmarks/bench_live.py [--hold 1.0] [--fps 30] [--sizes 640x480 1280x720 1920x1080] [--own-rate-only]

The 13 OpenCV sample images (``$UWCALIB_DATA/opencv-samples-chessboard-9x6/left``), each held
``--hold`` seconds, written as an mp4 per size (``cv2.VideoWriter``, mp4v; the images resized),
then played through a :class:`uwcalib.live.LiveSession` (optimizer zhang) twice: at the video's
own rate (``speed=1``: frames skipped when the detector is busy) and as fast as frames are
handled (``speed=None``: none skipped). Printed per run: frames read, handled, skipped, kept, the
rate handled (frames handled / seconds until the detector finished), the quick calibrations made.
Every figure is measured here; the machine's load average is printed before and after (its other
work moves them).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2

from uwcalib.core.targets import Chessboard
from uwcalib.live import LiveSession

DATA = Path(os.environ.get("UWCALIB_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")
LEFT = DATA / "opencv-samples-chessboard-9x6" / "left"


def write_video(path: Path, size: tuple[int, int], hold_s: float, fps: float) -> int:
    files = sorted(LEFT.glob("*.jpg"))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    frames = 0
    for file in files:
        image = cv2.resize(cv2.imread(str(file)), size)
        for _ in range(max(1, round(hold_s * fps))):
            writer.write(image)
            frames += 1
    writer.release()
    return frames


def play(path: Path, speed: float | None) -> str:
    session = LiveSession(path, Chessboard((9, 6), 1.0), options={"optimizer": "zhang"}, speed=speed)
    start = time.monotonic()
    session.start()
    with session._lock:
        session._lock.wait_for(lambda: session._flags["detect_done"], 300)
    seconds = time.monotonic() - start
    session.wait(60)
    state = session.state()
    session.stop()
    f = state["frames"]
    return (f"speed {speed}: {f['read']} read, {f['handled']} handled ({f['handled'] / seconds:.1f} /s over "
            f"{seconds:.1f} s), {f['skipped']} skipped, {f['kept']} kept, {len(state['history'])} quick calibrations")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hold", type=float, default=1.0, help="seconds each image is held")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--sizes", nargs="+", default=["640x480", "1280x720", "1920x1080"])
    parser.add_argument("--own-rate-only", action="store_true", help="only speed=1 (the video's own rate)")
    args = parser.parse_args()
    if not LEFT.is_dir():
        print(f"{LEFT}: not found (set UWCALIB_DATA)", file=sys.stderr)
        return 2
    print(f"load average before: {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as folder:
        for text in args.sizes:
            size = tuple(int(v) for v in text.split("x"))
            path = Path(folder) / f"left-{text}.mp4"
            n = write_video(path, size, args.hold, args.fps)
            print(f"{text}: {n} frames at {args.fps:g} fps ({n / args.fps:.1f} s)")
            for speed in (1.0,) if args.own_rate_only else (1.0, None):
                print("  " + play(path, speed), flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
