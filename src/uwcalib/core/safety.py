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
import time
from pathlib import Path
from typing import Iterable

from .errors import InputError
from .kernel_cache import drop_stale_kernel_caches, ensure_numba_cache  # noqa: F401  (moved; still importable from here)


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
    """Whether existing file ``path`` is one uwcalib wrote (:func:`owned`: its folder's record
    holds this file's exact hash) and in format ``fmt`` (a re-run replaces its calibration, never
    with an HTML report). Finding ``uwcalib`` in a file proves nothing: a user's ``run.sh`` that
    calls uwcalib names it too."""
    if not owned(path):
        return False
    if fmt == "video":
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(SNIFF_BYTES)
    except OSError:
        return False
    written = format_of(head)
    return written == fmt or (fmt == "text" and written == "yaml")


# --- ownership by record: what uwcalib wrote, and the replace that checks it at the last moment ---

#: in every folder uwcalib writes a file into: the record of the files it wrote there (JSON: file
#: name → sha256 and size of the bytes written). A file is uwcalib's only while its bytes still
#: hash to the recorded value: a user's file, or uwcalib's file after a user edited it, is never
#: replaced. Deleting the record makes uwcalib refuse to replace its old outputs (never the reverse).
RECORD = ".uwcalib-written.json"
_RECORD_KIND = "uwcalib written files"


def _sha256_file(path: Path, limit: int | None = None) -> tuple[str, int] | None:
    """(sha256, size) of the file's bytes (its first ``limit`` bytes), None when unreadable."""
    import hashlib

    digest, size = hashlib.sha256(), 0
    try:
        with open(path, "rb") as fh:
            while block := fh.read(1 << 20 if limit is None else min(1 << 20, limit - size)):
                digest.update(block)
                size += len(block)
    except OSError:
        return None
    return digest.hexdigest(), size


def _read_record(folder: Path) -> dict:
    import json

    try:
        data = json.loads((Path(folder) / RECORD).read_text())
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return {}
    files = data.get("files") if isinstance(data, dict) and data.get("kind") == _RECORD_KIND else None
    return files if isinstance(files, dict) else {}


def _owned_as(actual: Path, name: str, folder: Path) -> bool:
    """Whether the regular file ``actual`` holds the bytes uwcalib recorded for ``name`` in ``folder``."""
    if os.path.islink(actual) or not os.path.isfile(actual):
        return False
    entry = _read_record(folder).get(name)
    if not isinstance(entry, dict):
        return False
    if entry.get("journal"):  # a file uwcalib appends to: ours while it starts with what it recorded
        size = entry.get("size")
        found = _sha256_file(actual, size) if isinstance(size, int) and size > 0 else None
        return found is not None and list(found) == [entry.get("sha256"), size]
    found = _sha256_file(actual)
    return found is not None and [found[0], found[1]] == [entry.get("sha256"), entry.get("size")]


def owned(path) -> bool:
    """Whether uwcalib wrote existing file ``path``, as it is now (see :data:`RECORD`)."""
    path = Path(path)
    return _owned_as(path, path.name, path.parent)


def _record_written(folder: Path, entries: dict) -> None:
    """Add ``{name: (sha256, size)}`` to ``folder``'s record: under a lock of the folder (two runs
    writing into one folder do not lose each other's entries), written whole to a temporary file
    and renamed over the old record — a run killed at any moment leaves the old record or the new
    one, never a record cut short (which would make uwcalib disown, and so refuse to replace or
    resume, every file it wrote there)."""
    import json
    import tempfile

    folder = Path(folder)
    try:
        lock = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        lock = None
    try:
        if lock is not None:
            try:
                import fcntl

                fcntl.flock(lock, fcntl.LOCK_EX)  # released when closed
            except (ImportError, OSError):
                pass
        record_path = folder / RECORD
        if os.path.islink(record_path):
            return  # never write through a link: the files stay unowned (safe)
        _remove_stale_records(folder)
        files = _read_record(folder)
        stamp = {"written_at": round(time.time(), 3), "written_by": _command()}
        for name, (sha, size, *journal) in entries.items():
            files[name] = {"sha256": sha, "size": size, **({"journal": True} if journal and journal[0] else {}), **stamp}
        text = json.dumps({"kind": _RECORD_KIND, "files": files}, indent=1, sort_keys=True) + "\n"
        try:
            fd, tmp = tempfile.mkstemp(prefix=RECORD + ".", dir=folder)
        except OSError:
            return  # a folder we could write a file into but not the record: the files stay unowned (safe)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(text.encode())
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, record_path)
        except OSError:
            Path(tmp).unlink(missing_ok=True)
    finally:
        if lock is not None:
            os.close(lock)


#: what is writing, as the record keeps it: the command line ``uwcalib.cli.main`` runs, else the
#: Python program (its name)
WRITER = {"command": None}


def _command() -> str:
    """What is writing (:data:`WRITER`), shortened to 160 characters."""
    import sys

    text = WRITER["command"] or f"the Python program {Path(sys.argv[0]).name if sys.argv and sys.argv[0] else '?'}"
    return text if len(text) <= 160 else text[:157] + "..."


def replaced_note(path: Path, entry: dict | None, now: float | None = None) -> str:
    """``replaced calib.yaml, written 3 min ago by uwcalib calibrate …`` from the record's entry of
    the file replaced (what uwcalib says whenever it replaces one of its outputs)."""
    age = ""
    if isinstance(entry, dict) and isinstance(entry.get("written_at"), (int, float)):
        seconds = max(0.0, (time.time() if now is None else now) - float(entry["written_at"]))
        age = (f", written {seconds:.0f} s ago" if seconds < 120 else f", written {seconds / 60:.0f} min ago"
               if seconds < 7200 else f", written {seconds / 3600:.0f} h ago" if seconds < 172800
               else f", written {seconds / 86400:.0f} days ago")
    by = f" by {entry['written_by']}" if isinstance(entry, dict) and isinstance(entry.get("written_by"), str) else ""
    return f"replaced {path}{age}{by}"


def _remove_stale_records(folder: Path) -> None:
    """Temporary records (``.uwcalib-written.json.XXXXXXXX``, mkstemp's 8 characters) a killed
    writer left; called under the folder's lock, when no other writer can be half-way."""
    import re

    stale = re.compile(re.escape(RECORD) + r"\.[a-z0-9_]{8}")
    try:
        names = [entry.name for entry in os.scandir(folder)
                 if stale.fullmatch(entry.name) and entry.is_file(follow_symlinks=False)]
    except OSError:
        return
    for name in names:
        try:
            os.unlink(folder / name)
        except OSError:
            pass


def _renameat2_noreplace():
    """libc's renameat2(…, RENAME_NOREPLACE) where there is one (Linux), else None."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        function = libc.renameat2
    except (OSError, AttributeError, ImportError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]

    def rename(src: Path, dst: Path) -> None:
        if function(-100, os.fsencode(src), -100, os.fsencode(dst), 1) != 0:  # AT_FDCWD, RENAME_NOREPLACE
            err = ctypes.get_errno()
            raise OSError(err, os.strerror(err), str(dst))

    return rename


def _move_noreplace(src: Path, dst: Path) -> None:
    """Move file ``src`` to ``dst`` (same folder) unless ``dst`` exists — one system call that
    fails with FileExistsError when anything appeared at ``dst`` meanwhile: link() (then unlink
    ``src``), else renameat2(RENAME_NOREPLACE), else an exclusive create and a rename over it."""
    import errno

    try:
        os.link(src, dst, follow_symlinks=False)
    except FileExistsError:
        raise
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK, errno.ENOSYS, errno.EACCES):
            raise
        rename = _renameat2_noreplace()
        try:
            if rename is None:
                raise OSError(errno.ENOSYS, "no renameat2")
            rename(src, dst)
            return
        except FileExistsError:
            raise
        except OSError:
            os.close(os.open(dst, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))  # ours now, or FileExistsError
            os.replace(src, dst)
            return
    os.unlink(src)


def _stage(path: Path, data: str | bytes) -> tuple[Path, str, int]:
    """``data`` written and synced to a temporary file beside ``path``: (its path, sha256, size).
    A full disk fails here, before anything is replaced."""
    import hashlib
    import tempfile

    raw = data.encode() if isinstance(data, str) else bytes(data)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise InputError(f"{path}: cannot write in {path.parent} ({exc.strerror or exc}); nothing written") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write ({exc.strerror or exc}); nothing written") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp), hashlib.sha256(raw).hexdigest(), len(raw)


def _not_ours(path: Path) -> InputError:
    return InputError(f"{path}: exists and is not a file uwcalib wrote (or it was changed since); refusing to "
                      "replace it (remove it or choose another name)")


def _swap_in(tmp: Path, path: Path) -> Path | None:
    """Put finished file ``tmp`` at ``path``. An existing ``path`` is first moved aside (one
    rename: exactly what is there at that moment) and checked there: not uwcalib's, it is moved
    back and refused. Returns the aside copy of the replaced file (None: there was none), deleted by
    the caller once every output of the command is in place."""
    import tempfile

    aside = None
    if os.path.lexists(path):
        aside = Path(tempfile.mktemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
        try:
            os.rename(path, aside)  # atomic: whatever is at path now, a link as a link
        except FileNotFoundError:
            aside = None  # removed meanwhile: nothing to replace
        except OSError as exc:
            raise InputError(f"{path}: cannot replace it ({exc.strerror or exc}); nothing written") from None
        if aside is not None and not _owned_as(aside, path.name, path.parent):
            _restore(aside, path)
            raise _not_ours(path)
    try:
        _move_noreplace(tmp, path)
    except FileExistsError:
        if aside is not None:
            raise InputError(f"{path}: a file appeared there during the run; it was left as it is, and the previous "
                             f"uwcalib output kept as {aside}") from None
        raise InputError(f"{path}: a file appeared there during the run; refusing to replace it, nothing "
                         "written") from None
    except BaseException as exc:  # an interruption included: the file that was there goes back
        if aside is not None:
            _restore(aside, path)
        if isinstance(exc, OSError):
            raise InputError(f"{path}: cannot write ({exc.strerror or exc}); nothing written") from None
        raise
    return aside


def _restore(aside: Path, path: Path) -> None:
    try:
        _move_noreplace(aside, path)
    except OSError:
        raise InputError(f"{path}: a file appeared there during the run; the file that was there is kept as "
                         f"{aside}") from None


def write_files(items, option: str | None = None) -> list[str]:
    """Write every ``(path, data)`` of one command, all or none: each is staged (written and synced
    beside its destination), then each is put in place replacing only a file uwcalib wrote
    (:func:`owned`, checked at the replace itself, :func:`_swap_in`); when one cannot be placed,
    those already placed are undone. The files are then added to their folders' records. Returns a
    :func:`replaced_note` for each earlier output it replaced (the commands print them)."""

    items = [(check_output_path(path, option), data) for path, data in items]
    staged: list[tuple[Path, Path, str, int]] = []
    try:
        for path, data in items:
            staged.append((path, *_stage(path, data)))
    except BaseException:
        for _, tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    placed: list[tuple[Path, Path | None]] = []
    records = {folder: _read_record(folder) for folder in {path.parent for path, _ in items if os.path.lexists(path)}}
    previous = {path: records[path.parent].get(path.name) for path, _ in items if os.path.lexists(path)}
    try:
        for path, tmp, _, _ in staged:
            placed.append((path, _swap_in(tmp, path)))
    except BaseException:
        for path, aside in reversed(placed):  # undo: our new file out, the old one (if any) back
            try:
                os.unlink(path)
            except OSError:
                pass
            if aside is not None:
                _restore(aside, path)
        raise
    finally:
        for _, tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)
    folders: dict[Path, dict] = {}
    for path, tmp, sha, size in staged:
        folders.setdefault(path.parent, {})[path.name] = (sha, size)
    for folder, entries in folders.items():
        _record_written(folder, entries)
    notes = []
    for path, aside in placed:
        if aside is not None:
            aside.unlink(missing_ok=True)
            notes.append(replaced_note(path, previous.get(path)))
    return notes


def append_journal(path, text: str) -> None:
    """Append ``text`` to ``path``, a file uwcalib grows run by run (an experiment's
    ``results.csv``): created when absent (never over a file that appeared meanwhile), appended to
    only while it is uwcalib's (its record holds the hash of the bytes it had written, a prefix of
    the file), the record moved on after each append — a kill between the two leaves a file that
    still starts with the recorded bytes."""
    path = Path(path)
    data = text.encode()
    if not os.path.lexists(path):
        tmp, sha, size = _stage(path, data)
        try:
            _move_noreplace(tmp, path)
        except FileExistsError:
            raise _not_ours(path) from None
        finally:
            tmp.unlink(missing_ok=True)
        _record_written(path.parent, {path.name: (sha, size, True)})
        return
    if not owned(path):
        raise _not_ours(path)
    try:
        with open(path, "ab") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    found = _sha256_file(path)
    if found is not None:
        _record_written(path.parent, {path.name: (*found, True)})


def place_file(tmp, path) -> None:
    """A file another library wrote (matplotlib, OpenCV's VideoWriter) at temporary ``tmp`` beside
    ``path``, moved in place through the same guard as :func:`write_files` and recorded."""
    tmp, path = Path(tmp), Path(path)
    found = _sha256_file(tmp)
    if found is None:
        raise InputError(f"{path}: cannot read back the file just written; nothing written")
    try:
        aside = _swap_in(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    _record_written(path.parent, {path.name: found})
    if aside is not None:
        aside.unlink(missing_ok=True)


def check_output_file(path, option: str = "--output", fmt: str | None = None) -> Path:
    """An output file: absent, or a regular file uwcalib wrote in the same format (``fmt``; by
    default from the suffix), not a folder, its folder existing and writable."""

    path = check_output_path(path, option)
    fmt = fmt or _SUFFIX_FORMATS.get(path.suffix.lower(), "text")
    if path.is_file() and not replaceable(path, fmt):
        raise InputError(f"{option} {path}: exists and is not {FORMATS.get(fmt, fmt)} uwcalib wrote; refusing to "
                         "replace it (remove it or choose another name)")
    check_writable_folder(path.parent, option)
    return path


def check_new_folder(folder, option: str, create_parents: bool = False) -> Path:
    """A folder to fill: absent (its parent existing, unless ``create_parents``: the caller makes
    them) or empty — never a folder with files in it, whose old files would mix with the new ones."""
    folder = Path(folder)
    if folder.is_dir() and any(folder.iterdir()):
        raise InputError(f"{option} {folder}: the folder exists and is not empty; give a new or empty folder")
    if os.path.lexists(folder) and not folder.is_dir():
        raise InputError(f"{option} {folder}: exists and is not a folder")
    if not create_parents and not folder.absolute().parent.is_dir():
        raise InputError(f"{option} {folder}: folder {folder.absolute().parent} does not exist")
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


def path_text(value, name: str = "path") -> str:
    """A file path given as ``str`` or ``os.PathLike`` (never bytes, a number or None), as text;
    else :class:`InputError` naming ``name``."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value:
        raise InputError(f"{name} {value!r}: a file path (str or pathlib.Path)", param=name)
    return value


def check_output_path(path, option: str | None = None) -> Path:
    """An output file: absent or a regular file, not a folder, in a folder that exists (else
    :class:`InputError`, naming ``option`` when given)."""
    text = path_text(path, option or "path")
    path = Path(text)
    name = f"{option} {path}" if option else f"{path}"
    if text.endswith(("/", os.sep)) or path.is_dir():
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
