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


def compile_pair(py_func, **options):
    """(parallel, serial) compiled variants of one kernel, both cached on disk.

    The serial one is compiled from a renamed copy of the function: numba's cache index does not
    tell the two apart by their flags, only by the function's qualified name.
    """
    parallel = numba.njit(parallel=True, cache=True, **options)(py_func)
    code = py_func.__code__.replace(co_name=py_func.__name__ + "_serial",
                                    co_qualname=py_func.__qualname__ + "_serial")
    clone = types.FunctionType(code, py_func.__globals__, code.co_name, py_func.__defaults__, py_func.__closure__)
    clone.__qualname__ = py_func.__qualname__ + "_serial"
    clone.__module__ = py_func.__module__
    serial = numba.njit(cache=True, **options)(clone)
    return parallel, serial


def pick(pair, work: int):
    """The variant of ``pair`` for ``work`` point projections."""
    return pair[1] if work < SERIAL_BELOW else pair[0]
