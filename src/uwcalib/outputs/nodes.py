"""A calibration file's nodes read strictly: a node of the wrong type is an InputError naming the
file and the node (an integer ``optimizer``, a text ``uncertainty_sigma_px``, an ``image_width``
of 10**400 were internal errors)."""

from __future__ import annotations

import reprlib

import numpy as np

from ..core.errors import InputError


def shown(value) -> str:
    """``repr(value)`` cut to a line's worth (an image_width of 10**400 has 401 digits)."""
    return reprlib.repr(value)


def text_node(record: dict, key: str, where, default: str = "") -> str:
    """A node that holds text (``optimizer``, ``refine_note``, ...): its text, ``default`` where
    the file has none."""
    value = record.get(key)
    if value is None:
        return default
    if not isinstance(value, str):
        raise InputError(f"{where}: {key} {shown(value)} is not text")
    return value


def text_list(record: dict, key: str, where, length: int) -> list[str]:
    """A node listing one text per view (``view_names``): empty where the file has none."""
    value = record.get(key)
    if value is None:
        return []
    if not (isinstance(value, list) and len(value) in (0, length) and all(isinstance(v, str) for v in value)):
        raise InputError(f"{where}: {key} {shown(value)} must be {length} names, one per view")
    return value


def number_node(record: dict, key: str, where, default: float = float("nan")) -> float:
    """A node that holds one number (``uncertainty_sigma_px``, ``corner_weights_floor_px``):
    ``default`` where the file has none; NaN is a number, a bool or a text is not."""
    value = record.get(key)
    if value is None:
        return default
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{where}: {key} {shown(value)} is not a number")
    try:
        return float(value)
    except OverflowError:
        raise InputError(f"{where}: {key} {shown(value)} is not a number a float holds") from None


def numbers_node(record: dict, key: str, where) -> np.ndarray:
    """A node that holds a list of numbers (``history``), flattened: empty where the file has none."""
    value = record.get(key)
    if value is None:
        return np.zeros(0)
    try:
        return np.asarray(value, float).ravel()
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: {key} {shown(value)} must be a list of numbers") from None


#: the largest corner noise σ a file may record, px: a detector whose corners scatter by a thousand
#: pixels has found no board (the verdict refuses an rms above a few px); beyond it the value is
#: an edit or a corruption, and every uncertainty computed from it meaningless
MAX_CORNER_SIGMA_PX = 1e3


def sigma_node(record: dict, key: str, where) -> float:
    """A node recording a corner noise σ in pixels (``uncertainty_sigma_px``, ``rig_sigma_px``):
    finite, positive and at most :data:`MAX_CORNER_SIGMA_PX`; required (the covariance beside it
    was scaled by it)."""
    if record.get(key) is None:
        raise InputError(f"{where}: no {key} (the corner noise σ of its covariance)")
    value = number_node(record, key, where)
    if not 0.0 < value <= MAX_CORNER_SIGMA_PX:  # NaN too
        raise InputError(f"{where}: {key} {shown(value)}: a corner noise σ is a positive number of pixels, at most "
                         f"{MAX_CORNER_SIGMA_PX:g}")
    return value


#: the widest / tallest image a file may describe, px
MAX_IMAGE_SIDE_PX = 1_000_000


def image_side_node(record: dict, key: str, where) -> int | None:
    """A node holding an image's width or height (``image_width``, ``image_height``): a positive
    whole number of pixels, at most :data:`MAX_IMAGE_SIDE_PX`; None where the file has none. A
    quoted ``"640"`` (text in FileStorage and JSON), a ``true``, 640.5 or 0 are refused."""
    value = record.get(key)
    return None if value is None else image_side(value, key, where)


def image_side(value, key: str, where) -> int:
    """:func:`image_side_node` of a value read from a file, ``key`` naming it."""
    if isinstance(value, str):
        raise InputError(f"{where}: {key} {shown(value)} is text, not a number of pixels")
    try:
        number = float(value) if not isinstance(value, (bool, np.bool_)) else float("nan")  # JSON true is not 1 px
    except (TypeError, ValueError, OverflowError):  # 10**400 has no float
        raise InputError(f"{where}: {key} {shown(value)} is not a number of pixels") from None
    if not (np.isfinite(number) and number == int(number) and 0 < number <= MAX_IMAGE_SIDE_PX):
        raise InputError(f"{where}: {key} {shown(value)} must be a positive whole number of pixels (at most "
                         f"{MAX_IMAGE_SIDE_PX})")
    return int(number)
