"""Errors that mean "the user gave us something we cannot use".

The CLI turns :class:`InputError` into a one-line message and exit status 2; anything else
escaping the library is an internal error (exit status 1).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: a missing or corrupt file, no board found, a malformed option.

    The message names the culprit (a file or an option) and fits on one line.
    """
