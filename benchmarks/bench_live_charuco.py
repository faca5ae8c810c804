"""Issue 26's "Done when" evidence for ``uwcalib live``: a rendered 60 s ChArUco video played live,
and a scripted replay of "follow the suggestions" against "take frames evenly" (docs/live.md).

    PYTHONPATH=src taskset -c 0 .venv/bin/python benchmarks/bench_live_charuco.py [--part live|replay|both]
        [--cache DIR] [--seeds 0 1 2 3 4] [--pool 240] [--frames 30] [--noise 0.1]
        [--figure docs/images/live-suggestions.png]

live: ``uwcalib synth --video charuco-60s-seed0.mp4 --board charuco --duration 60 --seed 0`` rendered once
into ``--cache`` (default ``$UWCALIB_CACHE`` or the user cache folder, ``live-charuco-60s-seed0/``;
the render's wall time is kept beside it in ``render.txt`` and printed on every run), played through
a :class:`uwcalib.live.LiveSession` at its own rate (``speed=1``), then "calibrate now" (the
session's :func:`uwcalib.calibrate` of the kept frames). Beside it the offline video calibration
as ``uwcalib calibrate charuco-60s-seed0.mp4 --board board.yaml`` does it (``uwcalib.detect(video,
board=..., frames=FrameOptions(max_frames=30))`` + ``uwcalib.calibrate``). Both with calibrate's
defaults (opencv5, optimizer orsma) and scored against ``charuco-60s-seed0.json`` (fx error %, principal
point error px).

replay: per seed a pool of ``--pool`` board holds drawn as ``synth --video`` draws them (60 %
near the middle, tilted up to 15°; the rest over the 3 × 3 grid, up to 45°:
:func:`uwcalib.synth.scene.sample_poses`), in a random order standing for time, their ChArUco
corners projected through the video's camera (opencv5, 1280 × 720) with Gaussian noise of
``--noise`` px. Frames are added one at a time: (a) *suggested* — the hold whose corners are
nearest (mean distance, px) to the advisor's suggestion at the current quick calibration
(:func:`uwcalib.live.guidance.next_view`, the board the page draws in yellow), (b) *even* — every
(pool / frames)-th hold in time order; both start from the same first three even holds. After each
addition the page's metric: the worst cell's worst-direction 1-σ projection uncertainty at
infinity (:func:`uwcalib.live.guidance.quick_look`, px). Prints the table per seed and the median
over seeds, saves the figure. Run on one core (``taskset -c 0``; OpenBLAS/OpenMP to one thread).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
VIDEO_NAME = "charuco-60s-seed0.mp4"
SYNTH_ARGS = ["--board", "charuco", "--duration", "60", "--seed", "0"]
OPTIONS = {"model": "opencv5"}  # calibrate's defaults otherwise (orsma), as `uwcalib calibrate` and `uwcalib live`


# --- the rendered video ----------------------------------------------------------------------------
def cache_folder(given: Path | None) -> Path:
    from uwcalib.synth.dataset import cache_root

    return (given or cache_root()) / "live-charuco-60s-seed0"


def rendered_video(folder: Path) -> tuple[Path, str]:
    """The cached video (rendered now, whole or not at all, when missing) and how long it took."""
    video = folder / VIDEO_NAME
    if not (video.is_file() and video.with_suffix(".json").is_file()):
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".live-charuco.", dir=folder.parent))
        print(f"rendering {video} once (about 10 s of video per 100 s on this machine) ...", flush=True)
        began = time.monotonic()
        command = [sys.executable, "-c", "from uwcalib.cli import _entry; _entry()", "synth", "--video",
                   str(staging / VIDEO_NAME), *SYNTH_ARGS, "-q"]
        subprocess.run(command, check=True)
        seconds, cpu = time.monotonic() - began, resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
        (staging / "render.txt").write_text(f"rendered in {seconds:.0f} s wall time, {cpu:.0f} s user CPU (uwcalib "
                                            f"synth --video {VIDEO_NAME} {' '.join(SYNTH_ARGS)})\n")
        staging.rename(folder)
    note = (folder / "render.txt").read_text().strip() if (folder / "render.txt").is_file() else "render time unknown"
    return video, note


def errors(truth, params) -> str:
    score = truth.score(np.asarray(params, float))
    return f"fx error {score['fx_error_pct']:.3f} %, fy error {score['fy_error_pct']:.3f} %, " \
           f"principal point error {score['pp_error_px']:.2f} px"


def live_part(cache: Path | None) -> None:
    from uwcalib.calib.scoring import GroundTruth
    from uwcalib.core.targets import load_board

    video, note = rendered_video(cache_folder(cache))
    print(f"video: {video} ({note})")
    target, truth = load_board(video.parent / "board.yaml"), GroundTruth.of_video(video)
    live = play_live(video, target)
    print(f"live (speed 1): {live['frames']} ; kept {live['kept']} (the issue: <= 30); "
          f"dropped by reason {live['reasons']}" + "".join(f"; error: {e}" for e in live["errors"]))
    print(f"  calibrate now: {live['views']} views, rms {live['rms']:.3f} px, verdict {live['verdict']} "
          f"({live['seconds']:.0f} s); {errors(truth, live['params'])}")
    offline = calibrate_offline(video, target, truth)
    print(f"offline (uwcalib calibrate {VIDEO_NAME} --board board.yaml): {offline['views']} frames chosen, "
          f"rms {offline['rms']:.3f} px ({offline['seconds']:.0f} s detection + calibration); "
          f"{errors(truth, offline['params'])}")


def play_live(video: Path, target) -> dict:
    from uwcalib.live import LiveSession

    session = LiveSession(video, target, options=OPTIONS, speed=1.0).start()
    session.wait(600)
    state = session.state()
    with tempfile.TemporaryDirectory() as out:
        began = time.monotonic()
        written = session.calibrate_now(Path(out) / "calibration-001", force=True, report=False)
        seconds = time.monotonic() - began
    session.stop()
    f = state["frames"]
    fps = state["source"]["fps"]
    return {"frames": f"{f['read']} read, {f['handled']} handled ({f['handled'] * fps / max(f['read'], 1):.1f} per "
                      f"second of video), {f['skipped']} skipped", "kept": f["kept"], "reasons": state["dropped_reasons"],
            "views": written["views"], "rms": written["rms_px"], "verdict": written["verdict"],
            "params": list(written["parameters"].values()), "seconds": seconds, "errors": state["errors"]}


def calibrate_offline(video: Path, target, truth) -> dict:
    import uwcalib
    from uwcalib.detection.frames import FrameOptions

    began = time.monotonic()
    obs = uwcalib.detect(video, board=target, frames=FrameOptions(), quiet=True)
    result = uwcalib.calibrate(obs, ground_truth=truth, **OPTIONS)
    return {"views": obs.n_views, "rms": float(result.rms), "params": result.camera.params,
            "seconds": time.monotonic() - began}


# --- the scripted replay ---------------------------------------------------------------------------
def pool_of_holds(seed: int, n: int, noise_px: float):
    """(object points (N, 3), [(image points (N, 2)) per hold], image size, (holds,) bool: near the
    middle): ``synth --video``'s mix of holds, in a random order, projected through its camera with
    Gaussian noise."""
    from uwcalib.synth.dataset import SynthSpec, _camera
    from uwcalib.synth.scene import sample_poses
    from uwcalib.synth.video import CENTRAL_SHARE

    spec = SynthSpec(board="charuco", seed=seed)
    camera, board = _camera(spec), spec.target.object_points()
    rng = np.random.default_rng(seed)
    central = rng.random(n) < CENTRAL_SHARE
    args = (camera, spec.image_size, spec.pattern, spec.square, spec.square, rng)
    near = iter(sample_poses(int(central.sum()), *args, max_tilt_deg=15.0, cells=(4,)))
    sweep = iter(sample_poses(int((~central).sum()), *args))
    poses = [next(near) if c else next(sweep) for c in central]
    pixels = [camera.project(board @ R.T + t) + rng.normal(0.0, noise_px, (len(board), 2)) for R, t in poses]
    return board, pixels, spec.image_size, central


def observations(board, pixels, chosen, image_size):
    from uwcalib.core.observations import Observations

    return Observations([board] * len(chosen), [pixels[i] for i in chosen], tuple(image_size),
                        names=[f"hold{i:04d}" for i in chosen])


def nearest_to_suggestion(look, board, pixels, taken) -> int:
    """The untaken hold whose corners lie nearest (mean px) the advisor's suggested board."""
    from uwcalib.live import guidance

    advice = guidance.next_view(look)
    if not advice["suggestions"]:
        raise RuntimeError("the advisor gave no suggestion")
    s = advice["suggestions"][0]
    wanted = look["result"].camera.project(board @ np.asarray(s["R"]).T + np.asarray(s["t"]))
    distance = [np.inf if i in taken else float(np.linalg.norm(p - wanted, axis=1).mean()) for i, p in enumerate(pixels)]
    return int(np.argmin(distance))


def replay(seed: int, n_pool: int, n_frames: int, noise_px: float) -> dict[str, list[float]]:
    """Per strategy: the worst-cell 1-σ (px) after 3 .. n_frames frames, and the share of its
    frames from the holds near the middle."""
    from uwcalib.live import guidance

    board, pixels, size, central = pool_of_holds(seed, n_pool, noise_px)
    even = [int(i) for i in np.round(np.linspace(0, n_pool - 1, n_frames))]
    curves = {}
    for strategy in ("suggested", "even"):
        chosen, curve = list(even[:guidance.MIN_VIEWS]), []
        while True:
            look = guidance.quick_look(observations(board, pixels, chosen, size))
            curve.append(look["worst_cell_px"])
            if len(chosen) == n_frames:
                break
            chosen.append(even[len(chosen)] if strategy == "even" else
                          nearest_to_suggestion(look, board, pixels, set(chosen)))
        curves[strategy] = curve
        curves[f"{strategy} central"] = float(central[chosen].mean())
    return curves


def replay_part(seeds, n_pool: int, n_frames: int, noise_px: float, figure: Path | None) -> None:
    from uwcalib.live import guidance

    print(f"replay: pools of {n_pool} holds (synth --video's mix), corner noise {noise_px:g} px; worst cell's "
          "worst-direction 1-sigma projection uncertainty at infinity, px")
    runs = {}
    for seed in seeds:
        began = time.monotonic()
        runs[seed] = replay(seed, n_pool, n_frames, noise_px)
        print(f"  seed {seed}: {time.monotonic() - began:.0f} s; frames from holds near the middle: suggested "
              f"{100 * runs[seed]['suggested central']:.0f} %, even {100 * runs[seed]['even central']:.0f} %", flush=True)
    frames = list(range(guidance.MIN_VIEWS, n_frames + 1))
    print_table(frames, runs)
    print_summary(frames, runs)
    if figure is not None:
        plot(frames, runs, noise_px, n_pool, figure)
        print(f"figure: {figure}")


def print_table(frames, runs) -> None:
    seeds = list(runs)
    head = " | ".join(f"s{seed} sugg | s{seed} even" for seed in seeds)
    print(f"| frames | {head} | median sugg | median even |")
    print("|---" * (1 + 2 * len(seeds) + 2) + "|")
    for k, n in enumerate(frames):
        cells = [f"{runs[s][strategy][k]:.3g}" for s in seeds for strategy in ("suggested", "even")]
        medians = [f"{np.median([runs[s][strategy][k] for s in seeds]):.3g}" for strategy in ("suggested", "even")]
        print(f"| {n} | {' | '.join(cells)} | {' | '.join(medians)} |")


def print_summary(frames, runs) -> None:
    """Per seed: the frames the suggestions need to reach what the even frames reach with all of theirs."""
    parts = []
    for seed, curves in runs.items():
        goal = curves["even"][-1]
        needed = next(n for n, v in zip(frames, curves["suggested"]) if v <= goal) if min(curves["suggested"]) <= goal else None
        ratio = curves["even"][-1] / curves["suggested"][-1]
        parts.append(f"seed {seed}: {needed if needed is not None else 'more than ' + str(frames[-1])} frames "
                     f"(even / suggested at {frames[-1]}: {ratio:.2f})")
    print(f"frames the suggestions need to reach the even strategy's {frames[-1]}-frame worst cell: " + "; ".join(parts))


def plot(frames, runs, noise_px: float, n_pool: int, path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=110)
    for strategy, colour, name in (("suggested", "tab:blue", "following the suggestions"),
                                   ("even", "tab:orange", "taking frames evenly in time")):
        curves = np.array([runs[s][strategy] for s in runs])
        for curve in curves:
            ax.plot(frames, curve, color=colour, alpha=0.3, lw=1)
        ax.plot(frames, np.median(curves, axis=0), color=colour, lw=2.5,
                label=f"{name} (median of {len(curves)} seeds; thin: each seed)")
    ax.set_yscale("log")
    top = 20 * noise_px / 0.1
    ax.set_ylim(top=top)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}" if f"{v:g}"[0] in "25" else ""))
    ax.set_xlabel("frames kept")
    ax.set_ylabel("worst-cell 1-σ projection uncertainty (px, at infinity)")
    ax.set_title(f"Scripted replay: {n_pool} ChArUco holds per seed, corner noise {noise_px:g} px\n"
                 f"(both start from the same 3 frames: up to {max(r['even'][0] for r in runs.values()):.0f} px, "
                 "off the scale)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("live", "replay", "both"), default="both")
    parser.add_argument("--cache", type=Path, help="where the rendered video is kept (default: uwcalib's cache)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--pool", type=int, default=240, help="board holds per replay pool")
    parser.add_argument("--frames", type=int, default=30, help="frames added in the replay")
    parser.add_argument("--noise", type=float, default=0.1, help="replay corner noise, px (1-sigma per axis)")
    parser.add_argument("--figure", type=Path, default=REPO / "docs" / "images" / "live-suggestions.png")
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores, "
          f"CPUs allowed {len(os.sched_getaffinity(0))}", flush=True)
    if args.part in ("live", "both"):
        live_part(args.cache)
    if args.part in ("replay", "both"):
        replay_part(args.seeds, args.pool, args.frames, args.noise, args.figure)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
