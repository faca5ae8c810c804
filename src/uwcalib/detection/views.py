"""One image's detection (:class:`ViewDetection`: a chessboard or a ChArUco board, from the
on-disk cache when it has it) and the views put together into :class:`Observations`, with the
per-image report and the check for a board larger than the pattern."""

from __future__ import annotations

import os
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.observations import LARGER_BOARD_MARKER, ImageRecord, Observations
from ..core.targets import Charuco, Target
from .images import _cache_key, _detect_and_measure, _warn, image_sharpness
from .larger_board import _classic_finds, larger_pattern


@dataclass(frozen=True)
class ViewDetection:
    """What detection found in one image: corners (N, 2) px, their ids on the target (N,) (the
    index into ``target.object_points()``), their 1-σ sigma (N,) px, or all None when not found."""

    corners: np.ndarray | None
    ids: np.ndarray | None
    method: str
    detail: str
    sharpness: float
    sigma: np.ndarray | None


def detect_view(gray: np.ndarray, target: Target, detector: str = "auto", charuco_detector=None) -> ViewDetection:
    """Find ``target`` in one grayscale image (chessboards: :func:`detect_corners`; ChArUco:
    :func:`uwcalib.charuco.find_charuco`)."""
    if isinstance(target, Charuco):
        from .charuco import find_charuco

        corners, ids, detail, sigma = find_charuco(gray, target, charuco_detector)
        return ViewDetection(corners, ids, "charuco" if corners is not None else "", detail,
                             image_sharpness(gray, corners) if corners is not None else float("nan"), sigma)
    corners, method, detail, sharpness, sigma = _detect_and_measure(gray, target.pattern, detector)
    ids = None if corners is None else np.arange(len(corners))
    return ViewDetection(corners, ids, method, detail, sharpness, sigma)


def assemble(views, target: Target, image_size, where: str, *, say=None,
             board_check: str = "raise") -> Observations:
    """Observations from per-image results: ``views`` a list of (label, gray or None, ImageRecord
    when the image was not usable else None, ViewDetection or None); each image's line of the report
    told to ``say`` (a callable, or None: silent)."""
    records: list[ImageRecord] = []
    object_points, image_points, names, corner_sigma, corner_ids = [], [], [], [], []
    template = target.object_points()
    checked: list[tuple[int, str, np.ndarray, np.ndarray]] = []  # (record index, label, gray, corners)
    for label, gray, record, found in views:
        if record is not None:
            records.append(record)
            continue
        if found.corners is None:
            records.append(ImageRecord(label, "not found", detail=found.detail))
            continue
        records.append(ImageRecord(label, "found", method=found.method, detail=found.detail,
                                   sharpness=found.sharpness))
        object_points.append(template[found.ids])
        image_points.append(found.corners)
        corner_sigma.append(found.sigma)
        corner_ids.append(found.ids)
        names.append(label)
        if target.kind == "chessboard" and board_check != "off" and len(checked) < BOARD_CHECK_VIEWS:
            checked.append((len(records) - 1, label, gray, found.corners))
    if checked:
        _check_board_size(checked, records, target.pattern, board_check, say)
        _check_no_markers(checked, target.pattern, board_check, say)
    if say is not None:
        for rec in records:
            extra = f" ({rec.method})" if rec.method else ""
            say(f"  {rec.name}: {rec.status}{extra}")
    if not image_points:
        raise InputError(_nothing_found(views, target, where))
    return Observations(object_points, image_points, image_size, names, records, corner_sigma=corner_sigma,
                        corner_ids=corner_ids)


def _nothing_found(views, target: Target, where: str) -> str:
    """The message when the target is in no image; for a chessboard, the size the images show."""
    n = len(views)
    if target.kind == "charuco":
        return (f"{where}: no {target.describe()} found in any of {n} image(s) (check --squares, --marker and "
                "--dictionary; markers found: " + "; ".join(sorted({v[3].detail for v in views if v[3]}))[:200] + ")")
    from .board_size import find_pattern, sample_evenly

    grays = sample_evenly([v[1] for v in views if v[1] is not None])
    found, _ = find_pattern(grays) if grays else (None, None)
    hint = f"; the images show a {found[0]}x{found[1]} board (--pattern {found[0]}x{found[1]}, or --pattern auto)" \
        if found is not None and set(found) != set(target.pattern) else " (check --pattern: inner corners, cols x rows)"
    return f"{where}: no {target.pattern[0]}x{target.pattern[1]} chessboard found in any of {n} image(s){hint}"


def _check_board_size(checked, records, pattern, board_check: str, say) -> None:
    """:func:`larger_pattern` on the ``checked`` views: raise or record a board larger than ``pattern``."""
    larger = {}
    for index, label, gray, corners in checked:
        size = larger_pattern(gray, corners, pattern)
        if size is not None:
            larger[index] = (label, size)
    if not (2 * len(larger) >= len(checked)):  # most checked views: a sub-grid of a larger board
        return
    # each view shows the board continuing at least this far (SB's sub-grids can be bent, so
    # one view alone may stop short): the union, confirmed by the classic detector if it can
    best = (max(size[0] for _, size in larger.values()), max(size[1] for _, size in larger.values()))
    grays = {i: g for i, _, g, _ in checked}
    index, label = next(iter(larger)), next(iter(larger.values()))[0]
    for i, (name, _) in larger.items():
        if _classic_finds(grays[i], best):
            index, label = i, name
            break
    found = f"{best[0]}x{best[1]}"
    if board_check == "raise":
        raise InputError(
            f"pattern {pattern[0]}x{pattern[1]}: the board in {label} has more inner corners "
            f"({found} found); --pattern {found}? (--force calibrates the {pattern[0]}x{pattern[1]} sub-grid)",
                         param="pattern")
    rec = records[index]
    note = f"{LARGER_BOARD_MARKER}{found} found"
    records[index] = ImageRecord(rec.name, rec.status, rec.method, f"{rec.detail}; {note}" if rec.detail else note,
                                 rec.sharpness, larger_board=(int(best[0]), int(best[1])))
    _warn(f"{label}: the board has more inner corners than --pattern ({found} found)", say)


def _check_no_markers(checked, pattern, board_check: str, say) -> None:
    """A chessboard found in the image of a ChArUco board (its squares' corners are a chessboard's)
    is calibrated on corners the markers pull off the X-junctions (the audit's 10x7 ChArUco set as a
    9x6 chessboard: principal point 2.9 px off, verdict ok): raise naming the board, or with
    ``board_check="record"`` (``--force``) warn. One view is looked at (about 0.07 s at 640x480)."""
    from .board_size import _shrink, marker_family

    family = marker_family([_shrink(checked[0][2])])
    if family is None:
        return
    message = (f"the board in {checked[0][1]} has ArUco markers ({family.rsplit('_', 1)[0]} family) in its squares: "
               f"a ChArUco board of {pattern[0] + 1}x{pattern[1] + 1} squares")
    if board_check == "raise":
        raise InputError(f"pattern {pattern[0]}x{pattern[1]}: {message}; give --board charuco --squares "
                         f"{pattern[0] + 1}x{pattern[1] + 1} --square S --marker M --dictionary D, or --board board.yaml "
                         "(--force calibrates its chessboard corners)", param="pattern")
    _warn(f"{message}, calibrated as a chessboard (--force)", say)


#: how many found views :func:`detect` checks for a board larger than the pattern
BOARD_CHECK_VIEWS = 5


def _cached_detection(cache: Path | None, data: bytes, gray, target: Target, detector: str) -> ViewDetection:
    """:func:`detect_view` of one image, from the cache when it has this image and target."""
    if cache is None:
        return detect_view(gray, target, detector)
    entry = cache / f"{_cache_key(data, target, detector)}.npz"
    if entry.is_file():
        try:
            with np.load(entry, allow_pickle=False) as z:
                found = bool(z["found"])
                return ViewDetection(z["corners"] if found else None, z["ids"] if found else None, str(z["method"]),
                                     str(z["detail"]), float(z["sharpness"]), z["sigma"] if found else None)
        except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile):  # a damaged entry: recomputed
            pass
    view = detect_view(gray, target, detector)
    tmp = entry.with_suffix(f".tmp{os.getpid()}-{threading.get_ident()}.npz")  # the same image twice, on two threads
    try:
        cache.mkdir(parents=True, exist_ok=True)
        found = view.corners is not None
        np.savez(tmp, found=found, corners=view.corners if found else np.zeros((0, 2)),
                 ids=view.ids if found else np.zeros(0, np.int64), method=view.method, detail=view.detail,
                 sharpness=view.sharpness, sigma=view.sigma if found else np.zeros(0))
        os.replace(tmp, entry)
    except OSError:  # a full or read-only disk: no cache entry (and no empty temporary file left)
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return view
