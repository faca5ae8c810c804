"""matplotlib for files only: the Agg backend, text never parsed as mathtext; a figure saved whole or not at all."""

import os
import tempfile
from pathlib import Path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # file names and labels are text, never mathtext: a `$...$` in a name must not be parsed
    matplotlib.rcParams["text.parse_math"] = False
    return plt


def _save(fig, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120, format="png", metadata={"Software": "uwcalib"})
        from ..core.files import _umask

        os.chmod(tmp, 0o666 & ~_umask())
        from ..core.safety import place_file

        place_file(tmp, path)  # replaces only a plot uwcalib wrote
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
