"""Outputs never destroy inputs: the checks every command runs before it computes anything.

:func:`check_outputs` refuses (``InputError``, exit 2) to write onto an input file, onto
anything that is not a regular file or absent (a device such as ``/dev/null``, a FIFO, a folder),
the same path twice in one command, or into a folder that is missing or not writable.
"""

from __future__ import annotations

import os
import tempfile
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
    try:
        fd, tmp = tempfile.mkstemp(prefix=".uwcalib-probe-", dir=folder)
    except OSError as exc:
        raise InputError(f"{option} {folder}: cannot write in this folder ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        os.unlink(tmp)
    except OSError:
        pass


def check_output_file(path, option: str = "--output") -> Path:
    """An output file: absent or a regular file, not a folder, its folder existing and writable."""
    from .calibfile import check_output_path

    path = check_output_path(path, option)
    check_writable_folder(path.parent, option)
    return path


def check_outputs(outputs: Iterable[tuple[str, Path | None]], inputs: Iterable[Path] = ()) -> None:
    """Every ``(option, path)`` output (``None`` skipped) is writable, not an input and not given twice."""
    inputs = [Path(p) for p in inputs]
    seen: list[tuple[str, Path]] = []
    for option, path in outputs:
        if path is None:
            continue
        path = check_output_file(path, option)
        for source in inputs:
            if _same_file(path, source):
                raise InputError(f"{option} {path}: is an input file; refusing to overwrite it")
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
    package = Path(__file__).resolve().parent
    cache = package / "__pycache__"
    if os.access(cache if cache.is_dir() else package, os.W_OK):
        return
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

    package = Path(__file__).resolve().parent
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
