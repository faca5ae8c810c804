"""Outputs never destroy inputs: the checks every command runs before it computes anything.

:func:`check_outputs` refuses (``InputError``, exit 2) to write onto an input file, onto
anything that is not a regular file or absent (a device such as ``/dev/null``, a FIFO, a folder),
onto an existing file that uwcalib did not write in the same format (:func:`replaceable`: a
re-run replaces its own calibration, report or plot, never a photo, a user's file, or a JSON
with HTML), the same path twice in one command, or into a folder that is missing or not writable.
Folders are written only when new or empty (:func:`check_new_folder`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from .errors import InputError


def _key(path: Path) -> str:
    """A comparable identity: the resolved absolute path (symlinks followed)."""
    try:
        return str(Path(path).resolve())
    except (OSError, RuntimeError):
        return os.path.abspath(path)


def _same_file(a: Path, b: Path) -> bool:
    if _key(a) == _key(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_writable_folder(folder: Path, option: str) -> None:
    """Create and remove a temporary file in ``folder``: a read-only folder fails now, not after
    the whole computation."""
    import tempfile  # here, not at the top: every ``import uwcalib`` reads this module

    try:
        fd, tmp = tempfile.mkstemp(prefix=".uwcalib-probe-", dir=folder)
    except OSError as exc:
        raise InputError(f"{option} {folder}: cannot write in this folder ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        os.unlink(tmp)
    except OSError:
        pass


#: the bytes read from each end of an existing file to tell what it is and who wrote it
SNIFF_BYTES = 65536
#: what each output format is called in a refusal
FORMATS = {"video": "a video", "yaml": "a YAML file", "json": "a JSON file", "html": "an HTML report",
           "png": "a PNG image", "pdf": "a PDF file", "text": "a text file"}
#: the format an output of this suffix is written in, where the option does not fix it
_SUFFIX_FORMATS = {".json": "json", ".yaml": "yaml", ".yml": "yaml", ".html": "html", ".htm": "html",
                   ".png": "png", ".pdf": "pdf"}


#: uwcalib's name as it appears in its outputs (a PDF's info strings are UTF-16)
_MARKS = (b"uwcalib", "uwcalib".encode("utf-16-be"))


def format_of(head: bytes) -> str:
    """The format of a file from its first bytes: png, pdf, html, json, or yaml for other text."""
    start = head.lstrip()[:15].lower()
    if head.startswith(b"\x89PNG"):
        return "png"
    if head.startswith(b"%PDF"):
        return "pdf"
    if start.startswith((b"<!doctype html", b"<html")):
        return "html"
    if start.startswith((b"{", b"[")):
        return "json"
    return "yaml" if b"\0" not in head else "binary"


def replaceable(path: Path, fmt: str) -> bool:
    """Whether existing file ``path`` is one uwcalib wrote in format ``fmt`` (every uwcalib output
    names uwcalib near its start or, for a PDF, its end: a version node, a comment, a PNG's
    Software text, a PDF's Creator)."""
    if fmt == "video":  # no tag inside a video: uwcalib's (synth --video) has its ground truth beside it
        return replaceable(path.with_suffix(".json"), "json")
    try:
        with open(path, "rb") as fh:
            head = fh.read(SNIFF_BYTES)
            size = fh.seek(0, os.SEEK_END)
            fh.seek(max(size - SNIFF_BYTES, len(head)))
            tail = fh.read(SNIFF_BYTES)
    except OSError:
        return False
    written = format_of(head)
    same = written == fmt or (fmt == "text" and written == "yaml")
    return same and any(mark in part for mark in _MARKS for part in (head, tail))


def check_output_file(path, option: str = "--output", fmt: str | None = None) -> Path:
    """An output file: absent, or a regular file uwcalib wrote in the same format (``fmt``; by
    default from the suffix), not a folder, its folder existing and writable."""
    from .files import check_output_path

    path = check_output_path(path, option)
    fmt = fmt or _SUFFIX_FORMATS.get(path.suffix.lower(), "text")
    if path.is_file() and not replaceable(path, fmt):
        raise InputError(f"{option} {path}: exists and is not {FORMATS.get(fmt, fmt)} uwcalib wrote; refusing to "
                         "replace it (remove it or choose another name)")
    check_writable_folder(path.parent, option)
    return path


def check_new_folder(folder, option: str) -> Path:
    """A folder to fill: absent (its parent existing) or empty — never a folder with files in it,
    whose old files would mix with the new ones."""
    folder = Path(folder)
    if folder.is_dir() and any(folder.iterdir()):
        raise InputError(f"{option} {folder}: the folder exists and is not empty; give a new or empty folder")
    if os.path.lexists(folder) and not folder.is_dir():
        raise InputError(f"{option} {folder}: exists and is not a folder")
    return folder


def check_outputs(outputs: Iterable[tuple], inputs: Iterable[Path] = ()) -> None:
    """Every ``(option, path)`` or ``(option, path, format)`` output (``None`` skipped) is
    writable (:func:`check_output_file`), not an input and not given twice."""
    inputs = [Path(p) for p in inputs]
    seen: list[tuple[str, Path]] = []
    for option, path, *fmt in outputs:
        if path is None:
            continue
        path = Path(path)
        for source in inputs:  # the more telling refusal first
            if _same_file(path, source):
                raise InputError(f"{option} {path}: is an input file; refusing to overwrite it")
        path = check_output_file(path, option, *fmt)
        for other_option, other in seen:
            if _same_file(path, other):
                raise InputError(f"{option} {path}: the same file as {other_option}; give different paths")
        seen.append((option, path))


def check_output_folder(folder, inputs: Iterable[Path] = (), input_folders: Iterable[Path] = (),
                        option: str = "--out") -> None:
    """An output folder: not one of the input folders, not holding an input file it would replace."""
    folder = Path(folder)
    for source in input_folders:
        if Path(source).is_dir() and _same_file(folder, Path(source)):
            raise InputError(f"{option} {folder}: is the input folder; the outputs would replace the originals")
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{option} {folder}: exists and is not a folder")
    for source in inputs:
        if _same_file(folder, Path(source).parent):
            raise InputError(f"{option} {folder}: holds the input {source}; the output would replace it")


def ensure_numba_cache() -> None:
    """A read-only install (no writable ``__pycache__`` beside the package): point numba's cache
    at a writable temporary folder, else compiling a ``cache=True`` kernel raises at import time
    (even ``uwcalib --version`` died). Does nothing when ``NUMBA_CACHE_DIR`` is set."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package = Path(__file__).resolve().parent.parent  # uwcalib/, this file is in uwcalib/core/
    cache = package / "__pycache__"
    if os.access(cache if cache.is_dir() else package, os.W_OK):
        return
    import tempfile

    uid = os.getuid() if hasattr(os, "getuid") else "user"
    folder = Path(tempfile.gettempdir()) / f"uwcalib-numba-cache-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(folder)


def drop_stale_kernel_caches() -> None:
    """Delete numba's cached kernels when any of the package's sources changed since they were
    compiled. numba checks only the file that defines a cached kernel, not the modules whose
    functions it inlines (every lens model is inlined into the kernels of :mod:`uwcalib.models`,
    :mod:`uwcalib.pose_refit` and the renderer): after an upgrade or an edit of ``models/kb4.py``
    a stale kernel would run silently. A digest of the sources that use numba, kept beside the
    caches, decides."""
    import hashlib

    package = Path(__file__).resolve().parent.parent  # uwcalib/, this file is in uwcalib/core/
    digest = hashlib.sha256()
    for source in sorted(package.rglob("*.py")):
        try:
            text = source.read_bytes()
        except OSError:
            return
        if b"numba" in text:  # the modules that define or inline compiled kernels
            digest.update(source.name.encode() + text)
    stamp_root = Path(os.environ["NUMBA_CACHE_DIR"]) if os.environ.get("NUMBA_CACHE_DIR") else package / "__pycache__"
    stamp = stamp_root / "uwcalib-sources.sha256"
    current = digest.hexdigest()
    try:
        if stamp.is_file() and stamp.read_text().strip() == current:
            return
        roots = [stamp_root] if os.environ.get("NUMBA_CACHE_DIR") else [p for p in package.rglob("__pycache__")]
        for root in roots:
            for cached in (*root.rglob("*.nbi"), *root.rglob("*.nbc")):
                cached.unlink(missing_ok=True)
        stamp_root.mkdir(parents=True, exist_ok=True)
        stamp.write_text(current + "\n")
    except OSError:  # a read-only cache: nothing to drop, nothing to stamp
        return
