"""File-system helpers every layer writes through: an output path checked, a folder made, a file
written whole or not at all (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import InputError


def check_output_path(path, option: str | None = None) -> Path:
    """An output file: absent or a regular file, not a folder, in a folder that exists (else
    :class:`InputError`, naming ``option`` when given)."""
    path = Path(path)
    name = f"{option} {path}" if option else f"{path}"
    if path.is_dir():
        raise InputError(f"{name}: is a folder, expected a file name")
    if os.path.lexists(path) and not path.is_file():
        raise InputError(f"{name}: exists and is not a regular file (a device, FIFO or broken link); "
                         "refusing to replace it")
    if not path.parent.is_dir():
        raise InputError(f"{name}: folder {path.parent} does not exist")
    return path


def ensure_folder(path, option: str = "--out") -> Path:
    """Create folder ``path`` (and its parents) or raise :class:`InputError` naming ``option``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot create the folder ({exc.strerror})") from None
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = check_output_path(path)  # refuses a device, FIFO or folder: os.replace would replace it
    mode = "wb" if isinstance(data, bytes) else "w"
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise InputError(f"{path}: cannot write in {path.parent} ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())  # a full disk fails here, before the rename
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write ({exc.strerror or exc}); nothing written") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
