"""Shared fixtures: the real image sets in ``$UWCALIB_DATA`` (default ``../shared/data``).

A missing set skips the test with a reason, or fails it when ``UWCALIB_REQUIRE_DATA=1`` (CI).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _default_data() -> Path:
    """``../shared/data`` beside this checkout — or beside the repository it was cloned from
    (a CI clone in a temporary folder)."""
    here = REPO.parent / "shared" / "data"
    if here.is_dir():
        return here
    import subprocess

    try:
        origin = subprocess.run(["git", "-C", str(REPO), "config", "--get", "remote.origin.url"],
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        origin = ""
    if origin and "://" not in origin and Path(origin).is_dir():
        beside_origin = Path(origin).resolve().parent / "shared" / "data"
        if beside_origin.is_dir():
            return beside_origin
    return here


DATA = Path(os.environ.get("UWCALIB_DATA") or _default_data())
# the embedded default data set is rendered once per checkout for the tests (shared by workers)
os.environ.setdefault("UWCALIB_CACHE", str(REPO / ".pytest_cache" / "uwcalib-cache"))


def _share_kernel_compilation(lock_dir: Path) -> None:
    """Compile each numba kernel once for all the xdist workers (``make test`` runs two), not once
    per worker: compiling a kernel for a signature holds an inter-process lock of that kernel and
    signature, and a worker that waited for it first looks in numba's on-disk cache, which the
    other worker has just filled (numba's cache is safe to share between processes using one cache
    folder); different kernels still compile side by side. What a kernel computes does not depend
    on it: a kernel loaded from the cache is the compiled one."""
    import fcntl
    import hashlib
    import threading

    from numba.core import dispatcher

    lock_dir.mkdir(parents=True, exist_ok=True)
    depth = threading.local()
    compile_here = dispatcher.Dispatcher.compile

    def compile_shared(self, sig):
        if getattr(depth, "n", 0):  # inside another kernel's compilation: under its lock
            return compile_here(self, sig)
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}{sig}"
        lock = lock_dir / (hashlib.sha1(name.encode()).hexdigest()[:20] + ".lock")
        depth.n = 1
        try:
            with open(lock, "a") as handle:
                fcntl.flock(handle, fcntl.LOCK_EX)  # released when closed
                return compile_here(self, sig)  # numba: in memory, else the disk cache, else compile
        finally:
            depth.n = 0

    dispatcher.Dispatcher.compile = compile_shared


def pytest_configure(config) -> None:
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import numba

        # ``make test`` runs a worker per core: one numba thread each, so the kernels take their
        # serial variants (``models._common.pick``) — no threads fighting for the other worker's
        # core, and the parallel variants compiled only by the test that compares them
        numba.set_num_threads(1)
        if os.name == "posix":
            cache = os.environ.get("NUMBA_CACHE_DIR") or str(REPO / "src" / "uwcalib" / "__pycache__")
            _share_kernel_compilation(Path(cache) / "uwcalib-compile-locks")


LEFT = "opencv-samples-chessboard-9x6/left"
UNDERWATER = "sixer51-underwater-dome-8x6/underwater"


def data_set(relative: str) -> Path:
    path = DATA / relative
    if not path.is_dir():
        message = f"data set {path} not found (set UWCALIB_DATA)"
        if os.environ.get("UWCALIB_REQUIRE_DATA") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def left_dir() -> Path:
    return data_set(LEFT)


@pytest.fixture(scope="session")
def underwater_dir() -> Path:
    return data_set(UNDERWATER)


@pytest.fixture(scope="session")
def left_obs(left_dir):
    import uwcalib

    return uwcalib.detect(left_dir, (9, 6), 1.0, detector="classic", quiet=True)


@pytest.fixture(scope="session")
def synthetic_obs():
    """14 views of a 9x6 board (30 mm squares) through a known 1280x720 camera, corners with
    0.3 px Gaussian noise; seeded. Returns (observations, true theta)."""
    import cv2
    import numpy as np

    import uwcalib
    from uwcalib.detection.images import board_points

    rng = np.random.default_rng(7)
    theta = np.array([1000.0, 1005.0, 645.0, 355.0, -0.28, 0.09, -0.01, 0.0012, -0.0008])
    K, dist = uwcalib.theta_to_opencv(theta)
    board = board_points((9, 6), 30.0)
    centre = board.mean(axis=0)
    obj, img = [], []
    while len(img) < 14:
        rvec = rng.uniform(-0.6, 0.6, 3)
        tvec = np.array([rng.uniform(-150, 150), rng.uniform(-80, 80), rng.uniform(450, 900)])
        R, _ = cv2.Rodrigues(rvec)
        tvec = tvec - R @ centre
        pix, _ = cv2.projectPoints(board, rvec, tvec, K, dist)
        pix = pix.reshape(-1, 2)
        if pix.min() < 10 or pix[:, 0].max() > 1270 or pix[:, 1].max() > 710:
            continue
        obj.append(board)
        img.append(pix + rng.normal(0, 0.3, pix.shape))
    return uwcalib.Observations(obj, img, (1280, 720)), theta


# --- the command line, as the tests run it ----------------------------------------------------------


def run(args, capsys):
    """``uwcalib ARGS`` in-process: (exit status, stdout, stderr)."""
    from uwcalib.cli import main

    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_exit_2(code, err):
    """Bad input's contract: exit status 2 and one line on stderr, no traceback."""
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
