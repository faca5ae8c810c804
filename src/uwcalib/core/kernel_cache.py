"""numba's on-disk kernel cache: where it can be written, and dropped when the sources changed.

Both run at ``import uwcalib`` (before any kernel compiles).
"""

from __future__ import annotations

import os
from pathlib import Path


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
