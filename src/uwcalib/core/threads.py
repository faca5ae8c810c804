"""BLAS on the calling thread, for the small matrices of detection (and of calibration).

Every matrix uwcalib multiplies or factorises is small (a corner's patch: 19 × 5 000; a
calibration: a few hundred unknowns), and its parallel work is its own (threads over images,
numba over points). OpenBLAS's threads on such matrices cost, on a machine whose other core is
busy, hundreds of times the work (measured on the 2-core machine under load: a 5329 × 19
JᵀJ of :func:`uwcalib.detection.charuco.board_model_fit` 71 ms on OpenBLAS's threads, 0.34 ms
on one; a calibration's 243 × 243 Cholesky 0.8 ms on one thread, 460 ms on two).
"""

from __future__ import annotations

import functools


def single_threaded_blas():
    """A context in which BLAS/LAPACK run on the calling thread (``threadpoolctl``); entering it
    costs ~1 ms (it looks up the loaded BLAS libraries)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def blas_on_one_thread(fn):
    """``fn`` run inside :func:`single_threaded_blas` (the limit is the process's: a caller that
    already holds it, e.g. :func:`uwcalib.detect` around its worker threads, keeps it)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_threaded_blas():
            return fn(*args, **kwargs)

    return wrapper
