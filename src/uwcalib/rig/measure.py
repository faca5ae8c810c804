"""Lengths between point pairs measured with a rig (``uwcalib measure``): the EventMeasure-style
use, a fish's head and tail clicked in both images.

The pairs file is CSV with a header: for every camera used, ``NAME_x1, NAME_y1, NAME_x2,
NAME_y2`` (the two ends' pixels in that camera; empty where it did not see them), and optionally
``label``. Every end needs two cameras.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..core.errors import InputError

_ENDS = ("x1", "y1", "x2", "y2")


def read_pairs(path, camera_names) -> tuple[list[str], dict, dict]:
    """→ (labels, pixels of the first ends {camera: (N, 2)}, of the second ends)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"pairs {path}: no such file" if not path.exists() else f"pairs {path}: not a regular file",
                         param="pairs")
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"pairs {path}: not a CSV file ({exc})", param="pairs") from None
    if not rows:
        raise InputError(f"pairs {path}: no rows (a header and one row per pair)", param="pairs")
    header = set(rows[0])
    cameras = [n for n in camera_names if any(f"{n}_{e}" in header for e in _ENDS)]
    for name in cameras:
        missing = [f"{name}_{e}" for e in _ENDS if f"{name}_{e}" not in header]
        if missing:
            raise InputError(f"pairs {path}: column {missing[0]} missing (each camera needs {', '.join(_ENDS)})",
                             param="pairs")
    if len(cameras) < 2:
        raise InputError(f"pairs {path}: columns of at least two of the rig's cameras needed "
                         f"(NAME_x1, NAME_y1, NAME_x2, NAME_y2 for NAME in {', '.join(camera_names)})", param="pairs")
    values = {n: np.full((len(rows), 4), np.nan) for n in cameras}
    for i, row in enumerate(rows, start=2):
        for name in cameras:
            for j, end in enumerate(_ENDS):
                text = (row.get(f"{name}_{end}") or "").strip()
                if not text:
                    continue
                try:
                    values[name][i - 2, j] = float(text)
                except ValueError:
                    raise InputError(f"pairs {path}, line {i}: {name}_{end} {text!r} is not a number",
                                     param="pairs") from None
    labels = [(row.get("label") or f"pair{i + 1}") for i, row in enumerate(rows)]
    return labels, {n: v[:, :2] for n, v in values.items()}, {n: v[:, 2:] for n, v in values.items()}


def measure_pairs(rig, path):
    """Rows ``{label, length, sigma, range}`` (the board's unit; range: the first camera's centre
    to the pair's midpoint) of the pairs file ``path``."""
    from .triangulate import lengths_between

    labels, a, b = read_pairs(path, rig.names)
    try:
        ends_a, ends_b = rig.triangulate(a), rig.triangulate(b)  # once each, for the lengths and the ranges
    except InputError as exc:
        raise InputError.within(f"pairs {path}: ", exc) from None
    _check_measured(rig, path, labels, (a, b), (ends_a, ends_b))
    length, sigma = lengths_between(rig, ends_a, ends_b)
    ranges = np.linalg.norm((np.asarray(ends_a) + np.asarray(ends_b)) / 2.0, axis=1)
    return [{"label": l, "length": float(v), "sigma": float(s), "range": float(r)}
            for l, v, s, r in zip(labels, length, sigma, ranges)]


def _check_measured(rig, path, labels, pixels, ends) -> None:
    """:class:`InputError` naming the first pair an end of which was not triangulated, and why: a
    pixel outside a camera's image, or rays that do not meet in front of the cameras."""
    for which, (px, X) in enumerate(zip(pixels, ends), start=1):
        bad = np.flatnonzero(~np.isfinite(np.asarray(X)).all(axis=1))
        if not len(bad):
            continue
        i = int(bad[0])
        outside = [n for n, p in px.items() if np.isfinite(p[i]).all() and not (
            0 <= p[i, 0] <= rig.cameras[n].image_size[0] - 1 and 0 <= p[i, 1] <= rig.cameras[n].image_size[1] - 1)]
        why = (f"{outside[0]}_x{which}, {outside[0]}_y{which} ({px[outside[0]][i, 0]:g}, {px[outside[0]][i, 1]:g}) "
               f"outside camera {outside[0]}'s {rig.cameras[outside[0]].image_size[0]}x"
               f"{rig.cameras[outside[0]].image_size[1]} image" if outside else
               f"the rays of end {which} do not meet in front of the cameras (not the same point in each image?)")
        more = f" ({len(bad) - 1} more pairs alike)" if len(bad) > 1 else ""
        raise InputError(f"pairs {path}: pair {labels[i]!r} not measured: {why}{more}", param="pairs")


def format_rows(rows) -> str:
    lines = [f"{'pair':<16s} {'length':>12s} {'1-sigma':>10s} {'range':>12s}"]
    for r in rows:
        lines.append(f"{r['label']:<16s} {r['length']:12.4f} {r['sigma']:10.4f} {r['range']:12.1f}")
    return "\n".join(lines)
