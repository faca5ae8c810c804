"""Frame selection from a synthetic hand-held video against evenly spaced frames (issue 13).

    .venv/bin/python benchmarks/bench_video.py [--seeds 0 1 2 3 4] [--duration 60] [--max-frames 10 20]

Per seed: ``synth --video`` (640x360, 25 fps, a 9x6 chessboard held and moved by hand, motion blur,
clear water; rendered once into --out), then

- *information*: ``detect(video, frames=FrameOptions(max_frames=M))`` — the default selection, by
  the intrinsics' information gain (Kalibr's frame gating; ``uwcalib.frames.information_order``);
  its wall time is compared with the video's duration;
- *coverage*: ``FrameOptions(max_frames=M, selection="coverage")`` — the earlier rule (new image
  cells and tilt);
- *evenly spaced*: as many frames as each selection kept, evenly spaced over the frames where the
  board is found (``FrameOptions(every=1, max_frames=n)``);

each calibrated (opencv5, orsma, 100 iterations, seed 0) and scored against the ground truth.
The headline metric, chosen before any result was seen, is the **projection difference** (px: the
RMS distance between where the true and the estimated camera put the same directions, over a
16-px grid of the image; :func:`uwcalib.scoring.projection_difference`); the fx error (%) and the
principal-point error (px) are printed too. rms is OpenCV's. Medians over the seeds are printed.
Every figure is measured here.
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
from uwcalib.detection.frames import FrameOptions
from uwcalib.models import Camera, get_model
from uwcalib.synth import SynthSpec
from uwcalib.synth.video import synthesize_video


def score(obs, truth_camera) -> tuple[float, float, float, float]:
    """(fx error %, pp error px, projection difference px, OpenCV's rms px) of a calibration of obs."""
    from uwcalib.calib.scoring import projection_difference

    theta = truth_camera.params
    res = uwcalib.calibrate(obs, iterations=100, seed=0)
    return (100 * abs(res.theta[0] - theta[0]) / theta[0], float(np.hypot(*(res.theta[2:4] - theta[2:4]))),
            float(projection_difference(truth_camera, res.camera)), float(res.rms))


def fmt(scores) -> str:
    return (f"projection diff {scores[2]:.3f} px, fx error {scores[0]:.3f} %, pp error {scores[1]:.2f} px, "
            f"rms {scores[3]:.3f} px")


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
            row = {"max_frames": max_frames}
            for selection in ("information", "coverage"):
                t0 = time.perf_counter()
                chosen = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=max_frames, selection=selection),
                                        quiet=True)
                seconds = time.perf_counter() - t0
                even = uwcalib.detect(video, board=board, frames=FrameOptions(max_frames=chosen.n_views, every=1),
                                      quiet=True)
                row[selection], row[f"even-{selection}"] = score(chosen, camera), score(even, camera)
                row[f"{selection}-seconds"], row[f"{selection}-n"] = seconds, chosen.n_views
                print(f"seed {seed}, --max-frames {max_frames}: {len(truth['frames'])} frames ({truth['duration']:g} s); "
                      f"{selection}: {chosen.n_views} frames in {seconds:.1f} s, {fmt(row[selection])}; evenly spaced: "
                      f"{even.n_views} frames, {fmt(row[f'even-{selection}'])}", flush=True)
            rows.append(row)
    for max_frames in args.max_frames:
        group = [r for r in rows if r["max_frames"] == max_frames]
        if not group:
            continue
        for selection in ("information", "coverage"):
            med = lambda key, i: float(np.median([r[key][i] for r in group]))  # noqa: E731
            wins = sum(r[selection][2] < r[f"even-{selection}"][2] for r in group)
            print(f"--max-frames {max_frames}, {selection}, median over {len(group)} seeds: "
                  f"{np.median([r[f'{selection}-n'] for r in group]):g} frames in "
                  f"{np.median([r[f'{selection}-seconds'] for r in group]):.1f} s for {args.duration:g} s of video; "
                  f"projection diff (headline): selection {med(selection, 2):.3f} px vs evenly spaced "
                  f"{med(f'even-{selection}', 2):.3f} px (selection closer in {wins}/{len(group)} seeds); fx error: "
                  f"{med(selection, 0):.3f} % vs {med(f'even-{selection}', 0):.3f} %; pp error: {med(selection, 1):.2f} px "
                  f"vs {med(f'even-{selection}', 1):.2f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
