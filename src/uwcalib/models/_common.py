"""What the compiled lens kernels share: fast-math flags and serial/parallel variants."""

from __future__ import annotations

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
    """The variant of ``pair`` for ``work`` point projections."""
    return pair[1] if work < SERIAL_BELOW else pair[0]
