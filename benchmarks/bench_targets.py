"""Issue 13's "done when" figures for targets: ChArUco vs chessboard on the same poses, a
partial-view calibration, and --pattern auto on the shared real sets. Every figure printed is
measured here, nothing is expected.

    .venv/bin/python benchmarks/bench_targets.py [--out /tmp/bench_targets] [--seeds 0 1 2] [--partial-seeds 1 2 3]

(a) ``synth --board charuco|chessboard --water W --occlusion 0.3``, per seed (the same poses, the
    same occluders for both boards): views where each detector finds the board, corners, wrong ids
    (corners > 2 px from the exact projection of their id), detection time per view, and the
    calibration's focal (fx, %) and principal-point (px) errors against the ground truth;
(b) a ChArUco set in which every view is partial (``--occlusion 1``): the share of corners missing per
    view, and the same errors;
(c) ``--pattern auto`` on the four real sets in $UWCALIB_DATA (default ../shared/data).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import uwcalib
from uwcalib.core.errors import InputError
from uwcalib.calib.scoring import GroundTruth
from uwcalib.synth import SynthSpec, synthesize

REPO = Path(__file__).resolve().parents[1]


def calibrate_and_score(folder: Path, obs) -> str:
    truth = GroundTruth.of_folder(folder, None, None, board=folder / "board.yaml")
    try:
        res = uwcalib.calibrate(obs, iterations=100, seed=0)
    except InputError as exc:
        return f"no calibration ({exc})"
    score = truth.score(res.camera)
    return (f"fx error {score['fx_error_pct']:.3f} %, pp error {score['pp_error_px']:.2f} px, "
            f"rms {res.rms:.3f} px (OpenCV's rms)")


def render(out: Path, **spec) -> Path:
    if not (out / "ground_truth.json").is_file():
        synthesize(out, SynthSpec(**spec))
    return out


def wrong_ids(folder: Path, obs) -> int:
    """Corners farther than 2 px from the exact projection of their id (ground_truth.json): a wrong
    id is at least a square away."""
    import json

    truth = {v["name"]: np.asarray(v["corners"]) for v in json.loads((folder / "ground_truth.json").read_text())["views"]}
    return int(sum((np.linalg.norm(px - truth[name][ids], axis=1) > 2.0).sum()
                   for name, ids, px in zip(obs.names, obs.corner_ids, obs.image_points)))


def part_a(root: Path, seeds, waters) -> None:
    print("(a) ChArUco vs chessboard, the same poses, --occlusion 0.3 (14 views)")
    for seed in seeds:
        for water in waters:
            views = {}
            for board in ("charuco", "chessboard"):
                folder = render(root / f"{board}-{water}-occ03-seed{seed}", seed=seed, views=14, holdout_views=0,
                                board=board, water=water, occlusion=0.3)
                t0 = time.perf_counter()
                try:
                    obs = uwcalib.detect(folder, board=folder / "board.yaml", quiet=True, cache_dir=None)
                except InputError as exc:
                    print(f"  seed {seed} {water:8s} {board:10s}: nothing found ({exc})")
                    views[board] = set()
                    continue
                seconds = (time.perf_counter() - t0) / len(obs.report)
                views[board] = {r.name for r in obs.report if r.status == "found"}
                print(f"  seed {seed} {water:8s} {board:10s}: board found in {len(views[board])}/{len(obs.report)} views, "
                      f"{obs.n_points} corners, {wrong_ids(folder, obs)} wrong ids, {seconds:.2f} s per view; "
                      + calibrate_and_score(folder, obs))
            missed = sorted(views["chessboard"] - views["charuco"])
            print(f"  seed {seed} {water:8s} views the chessboard finds and ChArUco misses: "
                  f"{', '.join(m.removesuffix('.png') for m in missed) or 'none'}")


def part_b(root: Path, seeds) -> None:
    print("(b) every view partial: ChArUco, --occlusion 1 (14 views, clear water)")
    for seed in seeds:
        folder = render(root / f"charuco-clear-occ1-seed{seed}", seed=seed, views=14, holdout_views=0,
                        board="charuco", water="clear", occlusion=1.0)
        obs = uwcalib.detect(folder, board=folder / "board.yaml", quiet=True)
        total = 54
        missing = np.array([1.0 - len(ids) / total for ids in obs.corner_ids])
        print(f"  seed {seed}: {obs.n_views}/{len(obs.report)} views; corners missing per view: min {missing.min():.0%}, "
              f"median {np.median(missing):.0%}, max {missing.max():.0%}; " + calibrate_and_score(folder, obs))


def part_c() -> None:
    from uwcalib.detection.board_size import pattern_of_images
    from uwcalib.detection.images import list_images

    data = Path(os.environ.get("UWCALIB_DATA") or REPO.parent / "shared" / "data")
    print(f"(c) --pattern auto on the real sets in {data}")
    for name in ("opencv-samples-chessboard-9x6/left", "sixer51-underwater-dome-8x6/underwater",
                 "bluerov-playground-wideangle-7x5", "urban-ocamcalib-fisheye-6x8/fisheye1",
                 "urban-ocamcalib-fisheye-6x8/fisheye2"):
        folder = data / name
        if not folder.is_dir():
            print(f"  {name}: missing")
            continue
        t0 = time.perf_counter()
        pattern = pattern_of_images(list_images(folder), str(folder))
        print(f"  {name}: {pattern[0]}x{pattern[1]} ({time.perf_counter() - t0:.1f} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_targets"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--partial-seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--waters", nargs="+", default=["turbid", "coastal"])
    parser.add_argument("--parts", default="abc")
    args = parser.parse_args()
    if "a" in args.parts:
        part_a(args.out, args.seeds, args.waters)
    if "b" in args.parts:
        part_b(args.out, args.partial_seeds)
    if "c" in args.parts:
        part_c()
    return 0


if __name__ == "__main__":
    sys.exit(main())
