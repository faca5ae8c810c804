"""Frame selection from a synthetic hand-held video against evenly spaced frames (issue 13).

    .venv/bin/python benchmarks/bench_video.py [--seeds 0 1 2 3 4] [--duration 60] [--max-frames 20]

Per seed: ``synth --video`` (640x360, 25 fps, a 9x6 chessboard held and moved by hand, motion blur,
clear water; rendered once into --out), then

- *selection*: ``detect(video, frames=FrameOptions(max_frames=M))`` — its wall time is compared
  with the video's duration;
- *evenly spaced*: the same number of frames, evenly spaced over the frames where the board is
  found (``FrameOptions(every=1, max_frames=n)``);

each calibrated (opencv5, orsma, 100 iterations, seed 0) and scored against the ground truth:
fx error (%), principal-point error (px). Medians over the seeds are printed. Every figure is
measured here.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import uwcalib
from uwcalib.frames import FrameOptions
from uwcalib.synth import SynthSpec
from uwcalib.synth.video import synthesize_video


def score(obs, theta) -> tuple[float, float, float]:
    res = uwcalib.calibrate(obs, iterations=100, seed=0)
    return (100 * abs(res.theta[0] - theta[0]) / theta[0], float(np.hypot(*(res.theta[2:4] - theta[2:4]))),
            float(res.rms))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_video"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--max-frames", type=int, default=20)
    parser.add_argument("--render-only", action="store_true")
    args = parser.parse_args()
    print(f"cpus available: {len(os.sched_getaffinity(0))}; load average {os.getloadavg()[0]:.1f}")
    rows = []
    for seed in args.seeds:
        video = args.out / f"seed{seed}" / "dive.mp4"
        if not video.with_suffix(".json").is_file():
            t0 = time.perf_counter()
            synthesize_video(video, SynthSpec(seed=seed, image_size=(640, 360), water="clear"), args.duration, 25.0)
            print(f"seed {seed}: rendered {video} in {time.perf_counter() - t0:.0f} s", flush=True)
        if args.render_only:
            continue
        truth = json.loads(video.with_suffix(".json").read_text())
        theta = np.asarray(truth["camera"]["theta"])
        board = video.parent / "board.yaml"
        t0 = time.perf_counter()
        chosen = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=args.max_frames), quiet=True)
        seconds = time.perf_counter() - t0
        even = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=chosen.n_views, every=1), quiet=True)
        selected, spaced = score(chosen, theta), score(even, theta)
        rows.append((seconds, selected, spaced))
        print(f"seed {seed}: {len(truth['frames'])} frames ({truth['duration']:g} s); selection: {chosen.n_views} frames "
              f"in {seconds:.1f} s, fx error {selected[0]:.3f} %, pp error {selected[1]:.2f} px, rms {selected[2]:.3f} px; "
              f"evenly spaced: {even.n_views} frames, fx error {spaced[0]:.3f} %, pp error {spaced[1]:.2f} px, "
              f"rms {spaced[2]:.3f} px (rms: OpenCV's)", flush=True)
    if rows:
        med = lambda k, i: float(np.median([r[k][i] for r in rows]))  # noqa: E731
        print(f"median over {len(rows)} seeds: selection time {np.median([r[0] for r in rows]):.1f} s for "
              f"{args.duration:g} s of video; fx error: selection {med(1, 0):.3f} % vs evenly spaced {med(2, 0):.3f} %; "
              f"pp error: selection {med(1, 1):.2f} px vs evenly spaced {med(2, 1):.2f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
