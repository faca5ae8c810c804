"""The figures of issue 21 ("a fresh machine passes make test, and every command is fast from its
first run"), measured in one run, with OpenCV's time for the same work beside them where there is one.

    .venv/bin/python benchmarks/bench_first_run.py            # fresh-kernel and warm figures
    .venv/bin/python benchmarks/bench_first_run.py --busy     # ... and again with one core kept busy
    .venv/bin/python benchmarks/bench_first_run.py --make-test   # also `make test` from a fresh clone (minutes)

"Fresh" is a first run as a new clone sees it: an empty ``NUMBA_CACHE_DIR`` (no compiled kernel),
an empty ``UWCALIB_CACHE`` (the demo's data set not yet rendered) and ``--no-cache`` (corners
detected again); the install itself (``pip``) is not included. "Warm" is the same command run again.
Each command runs on a pseudo-terminal, as a user's would, so its progress lines are printed and
timed: ``gap`` is the longest silence between two lines of output. ``--busy`` starts one process
spinning on a core and reports each warm figure's ratio against the idle one (target ≤ 1.3×).
The machine's other load is printed with the figures (it is shared: read them as upper bounds).
"""

from __future__ import annotations

import argparse
import os
import pty
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import DATA, LEFT, REPO

UWCALIB = [str(Path(sys.executable).with_name("uwcalib"))]
FISHEYE1 = DATA / "urban-ocamcalib-fisheye-6x8" / "fisheye1"


def on_terminal(argv: list[str], env: dict | None = None, cwd: Path | None = None) -> tuple[float, float, int, list[str]]:
    """Run ``argv`` on a pseudo-terminal: (seconds, longest gap between output lines, exit status, lines)."""
    main, child = pty.openpty()
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=child, stderr=child, env=env, cwd=cwd, close_fds=True)
    os.close(child)
    last, gap, buffer = t0, 0.0, b""
    while True:
        ready, _, _ = select.select([main], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(main, 65536)
            except OSError:  # the child closed the terminal
                chunk = b""
            if not chunk:
                break
            now = time.perf_counter()
            if b"\n" in chunk or b"\r" in chunk:  # a line (or a progress bar's refresh) was shown
                gap, last = max(gap, now - last), now
            buffer += chunk
        elif proc.poll() is not None:
            break
    proc.wait()
    end = time.perf_counter()
    os.close(main)
    lines = buffer.decode(errors="replace").replace("\r\n", "\n").replace("\r", "\n").splitlines()
    return end - t0, max(gap, end - last), proc.returncode, lines


def fresh_env(root: Path) -> dict:
    """The environment of a first run: empty numba and uwcalib caches under ``root``."""
    for name in ("numba", "uwcalib"):
        shutil.rmtree(root / name, ignore_errors=True)
        (root / name).mkdir(parents=True)
    return {**os.environ, "NUMBA_CACHE_DIR": str(root / "numba"), "UWCALIB_CACHE": str(root / "uwcalib")}


def opencv_calibrate_seconds(folder: Path, pattern: tuple[int, int], fisheye: bool = False) -> float:
    """OpenCV's own calibration (cv2.calibrateCamera or cv2.fisheye.calibrate) of the same corners."""
    import cv2
    import numpy as np

    import uwcalib

    obs = uwcalib.detect(folder, pattern, 1.0, quiet=True)
    t0 = time.perf_counter()
    if fisheye:
        objects = [p.reshape(-1, 1, 3).astype(np.float64) for p in obs.object_points]
        images = [p.reshape(-1, 1, 2).astype(np.float64) for p in obs.image_points]
        cv2.fisheye.calibrate(objects, images, obs.image_size, np.eye(3), np.zeros(4),
                              flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW)
    else:
        cv2.calibrateCamera(obs.object_points, obs.image_points, obs.image_size, None, None)
    return time.perf_counter() - t0


def spin() -> subprocess.Popen:
    """A process keeping one core busy."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min) {five:.1f} (5 min) on {os.cpu_count()} cores"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", action="store_true", help="also the warm figures with one core kept busy")
    parser.add_argument("--make-test", action="store_true", help="also `make test` from a fresh clone (minutes)")
    parser.add_argument("--skip-auto", action="store_true", help="not --model auto (the slowest warm figure)")
    parser.add_argument("--quick", action="store_true", help="not reproduce, synth --video nor --model auto")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="uwcalib-bench-first-run-"))
    out = work / "out"
    print(f"uwcalib bench_first_run: {load()}")
    rows: list[tuple[str, float, float | None, str, float | None]] = []  # what, s, target, gap, opencv s

    def row(what, argv, target, env=None, opencv=None, cwd=None, repeat=1):
        runs = []
        for _ in range(repeat):  # the fastest of ``repeat`` runs
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir(parents=True)
            runs.append(on_terminal(argv, env=env, cwd=cwd))
        seconds, gap, status, lines = min(runs)
        if status != 0:
            print(f"  {what}: exit status {status}\n    " + "\n    ".join(lines[-5:]))
        rows.append((what, seconds, target, gap, opencv))
        print(f"  {what:<44} {seconds:7.2f} s  (target {target} s, longest silence {gap:.1f} s)", flush=True)
        return seconds

    quickstart = [*UWCALIB, "calibrate", str(LEFT), "--pattern", "9x6", "--square", "1", "--output", str(out / "calib.yaml")]
    auto = [*UWCALIB, "calibrate", str(FISHEYE1), "--pattern", "6x8", "--square", "32.5", "--model", "auto",
            "--output", str(out / "auto.yaml")]
    reproduce = [*UWCALIB, "reproduce", "--out", str(out / "reproduce")]
    video = [*UWCALIB, "synth", "--video", str(out / "board.mp4"), "--board", "charuco", "--duration", "20"]
    cv_left = opencv_calibrate_seconds(LEFT, (9, 6))

    print("fresh (empty NUMBA_CACHE_DIR and UWCALIB_CACHE, corners detected again):")
    fresh = fresh_env(work / "fresh")
    row("uwcalib demo (fresh)", [*UWCALIB, "demo"], 60, env=fresh)
    fresh = fresh_env(work / "fresh")
    row("Quickstart calibrate (fresh)", [*quickstart, "--no-cache"], 15, env=fresh, opencv=cv_left)

    def warm(suffix=""):
        print(f"warm{suffix}:")
        figures = [row(f"uwcalib --help{suffix}", [*UWCALIB, "--help"], 0.3, repeat=5),
                   row(f"uwcalib --version{suffix}", [*UWCALIB, "--version"], 0.3, repeat=5),
                   row(f"cached calibrate, left set{suffix}", quickstart, 1.0, opencv=cv_left)]
        if not args.quick:
            figures += [row(f"reproduce, full protocol{suffix}", reproduce, 10),
                        row(f"synth --video charuco 20 s{suffix}", video, 60)]
        if not (args.skip_auto or args.quick) and FISHEYE1.is_dir():
            figures.append(row(f"--model auto, fisheye1{suffix}", auto, 45,
                               opencv=opencv_calibrate_seconds(FISHEYE1, (6, 8), fisheye=True)))
        return figures

    # "warm" is the same command run again: first each command once, briefly, untimed, so that every
    # kernel it needs is compiled (the kernels are the same whatever the runs and iterations)
    row("Quickstart calibrate (compiling, not timed)", quickstart, None)
    if not args.quick:
        row("reproduce, 1 run x 2 iterations (compiling, not timed)",
            [*reproduce[:-1], str(out / "reproduce-compile"), "--runs", "1", "--iterations", "2"], None)
        row("synth --video 1 s (compiling, not timed)", [*video[:-2], "--duration", "1"], None)
    if not (args.skip_auto or args.quick) and FISHEYE1.is_dir():
        row("--model auto, 2 iterations (compiling, not timed)", [*auto, "--iterations", "2"], None)
    idle = warm()
    if args.busy:
        spinner = spin()
        try:
            busy = warm(" (one core busy)")
        finally:
            spinner.kill()
        print("with one core busy / idle (target ≤ 1.3):")
        for (what, *_), a, b in zip(rows[-len(busy):], idle, busy):
            print(f"  {what:<44} {b / a:5.2f}×")
    if args.make_test:
        clone = work / "clone"
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        env = {**fresh_env(work / "test"), "PYTEST_ADDOPTS": "-p no:cacheprovider"}
        subprocess.run(["make", str(Path(".venv") / ".uwcalib-installed.stamp")], cwd=clone, check=True)
        t0 = time.perf_counter()
        status = subprocess.run(["make", "test"], cwd=clone, env=env).returncode
        rows.append(("make test, fresh clone (pytest)", time.perf_counter() - t0, 150, 0.0, None))
        print(f"  make test (fresh clone, empty NUMBA_CACHE_DIR): {rows[-1][1]:.0f} s, exit {status} (target 150 s)")
    print(f"\n{'figure':<48} {'s':>8} {'target':>7} {'silence':>8} {'OpenCV s':>9}")
    for what, seconds, target, gap, opencv in rows:
        cv = f"{opencv:9.3f}" if opencv is not None else f"{'-':>9}"
        print(f"{what:<48} {seconds:8.2f} {target if target is not None else '-':>7} {gap:8.1f} {cv}")
    print(f"(OpenCV: cv2.calibrateCamera / cv2.fisheye.calibrate of the same corners, in this process; {load()})")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
