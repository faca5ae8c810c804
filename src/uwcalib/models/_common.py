"""What the compiled lens kernels share: fast-math flags, serial/parallel variants, and the progress
lines a first run prints while numba compiles."""

from __future__ import annotations

import contextlib
import math
import threading
import time
import types

import numba

# Fast-math without the no-NaN / no-inf assumptions, so a diverging candidate still scores inf.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: below this many point projections per call (about 1.5 ms on one core) a kernel runs on the
#: calling thread: a parallel
#: launch waits for every worker, and on a machine whose other core is busy that wait costs
#: milliseconds against microseconds of work (measured: ``benchmarks/bench_speed.py``)
SERIAL_BELOW = 1 << 19

#: horizontal field-of-view range of the no-calibration boxes (``fov_box``), degrees
FOV_RANGE_PINHOLE = (30.0, 150.0)
FOV_RANGE_FISHEYE = (90.0, 240.0)


@numba.njit(inline="always")
def solve_small(A, b, x):  # pragma: no cover - compiled
    """x = A⁻¹ b for a small n×n system (n = len(b)) by Gaussian elimination with partial
    pivoting (LAPACK's getrf/getrs, unblocked), in place on A and b. Returns False when A is
    singular (a zero or non-finite pivot). numba's ``np.linalg.solve`` took tens of seconds to
    compile inside the kernels (measured, issue 21); this compiles in about one. Used by the
    corner fit (9 × 9) and the pose refit (the 8 × 8 ray homography, the 6 × 6 pose step)."""
    n = b.shape[0]
    for c in range(n):
        pivot = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[pivot, c]):
                pivot = r
        if A[pivot, c] == 0.0 or not math.isfinite(A[pivot, c]):
            return False
        if pivot != c:
            for j in range(n):
                A[c, j], A[pivot, j] = A[pivot, j], A[c, j]
            b[c], b[pivot] = b[pivot], b[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for j in range(c, n):
                A[r, j] -= f * A[c, j]
            b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, n):
            acc -= A[c, j] * x[j]
        x[c] = acc / A[c, c]
    return True


def _clone(py_func, suffix: str, constants: dict | None = None):
    """A copy of ``py_func`` under another qualified name (numba's cache tells compiled variants
    apart by name only, not by flags or globals), with ``constants`` added to its globals."""
    code = py_func.__code__.replace(co_name=py_func.__name__ + suffix, co_qualname=py_func.__qualname__ + suffix)
    namespace = py_func.__globals__ if not constants else {**py_func.__globals__, **constants}
    clone = types.FunctionType(code, namespace, code.co_name, py_func.__defaults__, py_func.__closure__)
    clone.__qualname__ = py_func.__qualname__ + suffix
    clone.__module__ = py_func.__module__
    return clone


def compile_pair(py_func, constants: dict | None = None, suffix: str = "", **options):
    """(parallel, serial) compiled variants of one kernel, both cached on disk. ``constants``:
    globals the kernel reads as compile-time constants (e.g. its lens model's code, so the model
    dispatch is folded away)."""
    # error_model "numpy": a division by zero gives inf/NaN (a candidate then scores inf) instead of
    # raising — without the per-division check the loops vectorise (measured: 5× on the kernels)
    options.setdefault("error_model", "numpy")
    parallel = numba.njit(parallel=True, cache=True, **options)(
        _clone(py_func, suffix, constants) if (constants or suffix) else py_func)
    serial = numba.njit(cache=True, **options)(_clone(py_func, suffix + "_serial", constants))
    return parallel, serial


def pick(pair, work: int):
    """The variant of ``pair`` for ``work`` point projections: the serial one below
    :data:`SERIAL_BELOW`, and whenever numba runs one thread (``numba.set_num_threads(1)``, as
    ``reproduce``'s worker processes and the test workers do: a parallel launch on one thread only
    adds its overhead, and its compilation)."""
    return pair[1] if work < SERIAL_BELOW or numba.get_num_threads() == 1 else pair[0]


#: s into compiling a kernel after the first (that said at once) before :func:`compile_progress` says so
LATER_KERNEL_SAID = 1.0


@contextlib.contextmanager
def compile_progress(report, every: float = 3.0):
    """While inside, ``report(line)`` is told when numba compiles a kernel (a cache miss: the first
    run after an install or an edit), then every ``every`` seconds while it still compiles, and
    the total at the end — so a first run is not a silent wait (issue 21). Kernels loaded from
    numba's cache report nothing."""
    from numba.core import event

    state = {"depth": 0, "since": 0.0, "total": 0.0, "last": 0.0, "kernels": 0}
    lock = threading.Lock()
    done = threading.Event()

    class _Listener(event.Listener):
        def on_start(self, ev) -> None:
            with lock:
                state["depth"] += 1
                if state["depth"] > 1:
                    return
                now = time.perf_counter()
                first = state["kernels"] == 0
                # a later kernel is said after LATER_KERNEL_SAID s, not ``every``: the work before it
                # (writing, a process pool's start) was silent too (the demo's longest silence was
                # 5.3 s: 2.3 s after its renders, then 3 s of compiling the corner fit)
                state["since"], state["last"] = now, now if first else now - every + LATER_KERNEL_SAID
                state["kernels"] += 1
            if first:
                report("compiling kernels, once (cached for the next runs): ~20-60 s on a fresh install")

        def on_end(self, ev) -> None:
            with lock:
                state["depth"] -= 1
                if state["depth"] == 0:
                    state["total"] += time.perf_counter() - state["since"]

    def tick() -> None:
        while not done.wait(0.25):
            with lock:
                now = time.perf_counter()
                busy = state["depth"] > 0 and now - state["last"] >= every
                if busy:
                    state["last"] = now
                    elapsed = state["total"] + now - state["since"]
            if busy:
                report(f"  compiling kernels: {elapsed:.0f} s")

    ticker = threading.Thread(target=tick, name="uwcalib-compile-progress", daemon=True)
    listener = _Listener()
    ticker.start()
    try:
        with event.install_listener("numba:compile", listener):
            yield
    finally:
        done.set()
        ticker.join()
        if state["kernels"]:
            report(f"compiled {state['kernels']} kernel(s) in {state['total']:.0f} s (cached: not again)")
