"""Robust statistics in numpy alone (``scipy.stats`` costs about a second to import)."""

from __future__ import annotations

import numpy as np

#: the MAD of a Gaussian's samples is this many σ (``scipy.special.ndtri(0.75)``; scipy's ``scale="normal"``)
MAD_PER_SIGMA = 0.6744897501960817


def median_abs_deviation(values, normal: bool = False) -> float:
    """The median of |x − median(x)| over the values that are not NaN (``scipy.stats.
    median_abs_deviation(x, nan_policy="omit")``, the same arithmetic); ``normal``: divided by
    :data:`MAD_PER_SIGMA`, a Gaussian's σ. NaN when no value is left."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[~np.isnan(x)]
    if not x.size:
        return float("nan")
    mad = float(np.median(np.abs(x - np.median(x))))
    return mad / MAD_PER_SIGMA if normal else mad
