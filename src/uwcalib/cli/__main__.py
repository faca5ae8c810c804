"""``python -m uwcalib.cli``: the command line."""

from . import _entry

_entry()
