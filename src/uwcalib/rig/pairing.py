"""Captures from image folders, one per camera: images paired by the number in their file names
(``left01.jpg`` ↔ ``right01.jpg``: the last run of digits in the name), or by order when the
names carry no number unique within each folder and the counts match. An image whose partner is
missing, or in which the board was not found, stays as evidence of its own camera (None for the
others), as :func:`uwcalib.calibrate_rig` takes it."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import PurePath

from ..core.errors import InputError


@dataclass
class Pairing:
    """keys: one label per capture; table[camera]: per capture the image name or None; how: one
    line for the summary."""

    keys: list[str]
    table: dict[str, list]
    how: str


def parse_assignments(tokens, what: str, example: str = "left=LEFT_DIR") -> dict[str, str]:
    """``["left=DIR", "right=DIR"]`` → {"left": "DIR", "right": "DIR"} (``what`` names the argument,
    ``example`` shows one in the message of a malformed token)."""
    out = {}
    for token in tokens:
        name, sep, value = str(token).partition("=")
        if not sep or not name or not value:
            raise InputError(f"{what} {token!r}: expected NAME=VALUE (e.g. {example})")
        if name in out:
            raise InputError(f"{what}: camera {name!r} given twice")
        out[name] = value
    return out


def _number(name: str) -> int | None:
    digits = re.findall(r"\d+", PurePath(name).stem)
    return int(digits[-1]) if digits else None


def pair_names(names_by_camera: dict[str, list[str]]) -> Pairing:
    """Pair every camera's image names into captures (see the module docstring)."""
    cameras = list(names_by_camera)
    numbered = {}
    for cam in cameras:
        numbers = [_number(n) for n in names_by_camera[cam]]
        if None in numbers or len(set(numbers)) != len(numbers):
            numbered = None
            break
        numbered[cam] = dict(zip(numbers, names_by_camera[cam]))
    if numbered is not None:
        keys = sorted(set().union(*(set(m) for m in numbered.values())))
        table = {cam: [numbered[cam].get(k) for k in keys] for cam in cameras}
        complete = sum(all(table[c][i] is not None for c in cameras) for i in range(len(keys)))
        how = (f"paired by the number in the file names: {len(keys)} captures, {complete} with an image from every "
               "camera" + (f", {len(keys) - complete} from some cameras only" if complete < len(keys) else ""))
        return Pairing([str(k) for k in keys], table, how)
    counts = {cam: len(names_by_camera[cam]) for cam in cameras}
    if len(set(counts.values())) != 1:
        raise InputError("cannot pair the images: their names carry no number unique within each folder and the "
                         "counts differ (" + ", ".join(f"{c} {n}" for c, n in counts.items()) + ")")
    table = {cam: sorted(names_by_camera[cam]) for cam in cameras}
    n = counts[cameras[0]]
    return Pairing([str(i + 1) for i in range(n)], table,
                   f"paired by order (the file names carry no unique number): {n} captures")


def captures_from_folders(folders: dict, pattern=(9, 6), square: float = 1.0, *, detector: str = "auto",
                          quiet: bool = True, cache_dir=None, board=None):
    """Detect the board (``board``: a target or board file instead of the chessboard of
    ``pattern`` and ``square``; ChArUco views may be partial) in each camera's folder and pair the
    images (:func:`pair_names`) →
    (captures for :func:`uwcalib.calibrate_rig` (with the detector's corner σ where it gives one),
    image sizes per camera, capture labels, the :class:`Pairing`)."""
    from ..detection.observe import detect

    if len(folders) < 2:
        raise InputError("a rig needs at least two cameras' folders (NAME=FOLDER ...)")
    detected = {}
    for cam, folder in folders.items():
        try:
            detected[cam] = detect(folder, pattern, square, board=board, detector=detector, quiet=quiet,
                                   cache_dir=cache_dir)
        except InputError as exc:
            raise InputError.within(f"camera {cam}: ", exc) from None
    pairing = pair_names({cam: [r.name for r in obs.report] or list(obs.names) for cam, obs in detected.items()})
    captures, sizes = {}, {}
    for cam, obs in detected.items():
        index = {name: v for v, name in enumerate(obs.names)}
        obj, img, sigma = [], [], []
        for name in pairing.table[cam]:
            v = index.get(name) if name is not None else None
            obj.append(None if v is None else obs.object_points[v])
            img.append(None if v is None else obs.image_points[v])
            sigma.append(None if v is None or not obs.corner_sigma else obs.corner_sigma[v])
        captures[cam] = (obj, img, sigma) if obs.corner_sigma else (obj, img)
        sizes[cam] = obs.image_size
    labels = ["+".join(dict.fromkeys(str(pairing.table[c][i]) for c in folders if pairing.table[c][i] is not None))
              for i in range(len(pairing.keys))]  # one name when every camera's image is called alike
    return captures, sizes, labels, pairing
