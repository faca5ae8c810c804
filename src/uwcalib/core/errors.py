"""Errors that mean "the user gave us something we cannot use".

The CLI turns :class:`InputError` into a one-line message and exit status 2; anything else
escaping the library is an internal error (exit status 1).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: a missing or corrupt file, no board found, a malformed option.

    The message names the culprit (a file or a parameter) and fits on one line. ``param``: the
    library parameter the message begins with (``"max_frames 20: ..."``); the command line names
    its option instead (:meth:`for_command_line`: ``"--max-frames 20: ..."``), so the library
    speaks of its parameters and the CLI of its flags.
    """

    def __init__(self, message: str = "", param: str | None = None):
        super().__init__(message)
        self.param = param
        self._within: tuple[str, InputError] | None = None

    @classmethod
    def within(cls, prefix: str, inner: "InputError") -> "InputError":
        """``inner`` with ``prefix`` before its message (``"camera left: "``), its parameter still
        named as an option on the command line."""
        error = cls(prefix + str(inner))
        error._within = (prefix, inner)
        return error

    def __reduce__(self):  # across worker processes, with its parameter (a subclass arrives as an InputError)
        if self._within is not None:
            return InputError.within, self._within
        return InputError, (str(self), self.param)

    def for_command_line(self) -> str:
        """The message with its parameter named as the command line's option."""
        if self._within is not None:
            prefix, inner = self._within
            return prefix + inner.for_command_line()
        text = str(self)
        if self.param and text.startswith(self.param):
            return "--" + self.param.replace("_", "-") + text[len(self.param):]
        return text
