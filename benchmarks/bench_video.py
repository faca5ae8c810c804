"""Frame selection from a synthetic hand-held video against evenly spaced frames (issue 13).

    .venv/bin/python benchmarks/bench_video.py [--seeds 0 1 2 3 4] [--duration 60] [--max-frames 10 20]

Per seed: ``synth --video`` (640x360, 25 fps, a 9x6 chessboard held and moved by hand, motion blur,
clear water; rendered once into --out), then

- *selection*: ``detect(video, frames=FrameOptions(max_frames=M))`` — its wall time is compared
  with the video's duration;
- *evenly spaced*: the same number of frames, evenly spaced over the frames where the board is
  found (``FrameOptions(every=1, max_frames=n)``);

each calibrated (opencv5, orsma, 100 iterations, seed 0) and scored against the ground truth:
fx error (%), principal-point error (px), and the projection difference (px: how far the two
cameras put the same rays apart, over the image; :func:`uwcalib.scoring.projection_difference`).
rms is OpenCV's. Medians over the seeds are printed. Every figure is measured here.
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
from uwcalib.models import Camera, get_model
from uwcalib.synth import SynthSpec
from uwcalib.synth.video import synthesize_video


def score(obs, truth_camera) -> tuple[float, float, float, float]:
    """(fx error %, pp error px, projection difference px, OpenCV's rms px) of a calibration of obs."""
    from uwcalib.scoring import projection_difference

    theta = truth_camera.params
    res = uwcalib.calibrate(obs, iterations=100, seed=0)
    return (100 * abs(res.theta[0] - theta[0]) / theta[0], float(np.hypot(*(res.theta[2:4] - theta[2:4]))),
            float(projection_difference(truth_camera, res.camera)), float(res.rms))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_video"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--max-frames", type=int, nargs="+", default=[10, 20])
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
        camera = Camera(get_model(truth["camera"]["model"]), np.asarray(truth["camera"]["theta"]),
                        (truth["camera"]["image_width"], truth["camera"]["image_height"]))
        board = video.parent / "board.yaml"
        for max_frames in args.max_frames:
            t0 = time.perf_counter()
            chosen = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=max_frames), quiet=True)
            seconds = time.perf_counter() - t0
            even = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=chosen.n_views, every=1),
                                  quiet=True)
            selected, spaced = score(chosen, camera), score(even, camera)
            rows.append((max_frames, seconds, selected, spaced))
            print(f"seed {seed}, --max-frames {max_frames}: {len(truth['frames'])} frames ({truth['duration']:g} s); "
                  f"selection: {chosen.n_views} frames in {seconds:.1f} s, fx error {selected[0]:.3f} %, pp error "
                  f"{selected[1]:.2f} px, projection diff {selected[2]:.2f} px, rms {selected[3]:.3f} px; evenly spaced: "
                  f"{even.n_views} frames, fx error {spaced[0]:.3f} %, pp error {spaced[1]:.2f} px, projection diff "
                  f"{spaced[2]:.2f} px, rms {spaced[3]:.3f} px", flush=True)
    for max_frames in args.max_frames:
        group = [r for r in rows if r[0] == max_frames]
        if not group:
            continue
        med = lambda k, i: float(np.median([r[k][i] for r in group]))  # noqa: E731
        print(f"--max-frames {max_frames}, median over {len(group)} seeds: selection time "
              f"{np.median([r[1] for r in group]):.1f} s for {args.duration:g} s of video; fx error: selection "
              f"{med(2, 0):.3f} % vs evenly spaced {med(3, 0):.3f} %; pp error: selection {med(2, 1):.2f} px vs "
              f"{med(3, 1):.2f} px; projection diff: selection {med(2, 2):.2f} px vs {med(3, 2):.2f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
