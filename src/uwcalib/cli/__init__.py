"""Command line: a thin layer over the Python API.

Exit status: 0 success; 2 bad input or usage (one line on stderr naming the culprit, no
traceback); 1 an internal error. Set ``UWCALIB_DEBUG=1`` to see the traceback of an internal error.
"""

from __future__ import annotations

import os
import sys

import click

from ..core.errors import InputError
from ._group import SHOW_COMPILING, cli

# the commands' functions by name (`from uwcalib.cli import calibrate`), imported on first use
_COMMAND_FUNCTIONS = {"calibrate": "calibration", "demo": "experiments", "reproduce": "experiments",
                      "convert": "files", "report_command": "files", "undistort": "files", "advise": "quality",
                      "compare_command": "quality", "uncertainty": "quality", "board_command": "synthetic",
                      "synth": "synthetic", "measure_command": "rigs", "rig_check_command": "rigs",
                      "rig_command": "rigs"}


def __getattr__(name: str):
    if name in _COMMAND_FUNCTIONS:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_COMMAND_FUNCTIONS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_algorithm(text: str) -> bool:
    from ..optim import ALGORITHMS  # numpy: only for the commands that take --optimizers

    return text in ALGORITHMS


_MULTI_VALUE = {"--iterations": str.isdigit, "--optimizers": _is_algorithm, "--distance": _is_number}


#: the commands whose options above take several values
_MULTI_COMMANDS = ("reproduce", "compare", "uncertainty")


def _expand_multi_value(argv: list[str]) -> list[str]:
    """``reproduce --iterations 500 1000`` → ``--iterations 500 --iterations 1000`` (click options
    take one value each); a following token that is not a value of the option ends the list."""
    if not argv or argv[0] not in _MULTI_COMMANDS:
        return argv
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        out.append(token)
        i += 1
        if token in _MULTI_VALUE and i < len(argv):
            out.append(argv[i])  # the first value, checked by click
            i += 1
            while i < len(argv) and _MULTI_VALUE[token](argv[i]):
                out += [token, argv[i]]
                i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the CLI and maps errors to exit statuses (2 bad input, 1 internal)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    SHOW_COMPILING["on"] = sys.stderr.isatty() and not {"-q", "--quiet"} & set(argv)
    from ..core.safety import WRITER
    import shlex

    WRITER["command"] = shlex.join(["uwcalib", *argv])  # kept in the record of what it writes
    sys.unraisablehook = _interrupt_after_callback
    try:
        cli.main(args=_expand_multi_value(argv), prog_name="uwcalib", standalone_mode=False)
    except _NO_ARGS_IS_HELP as exc:  # `uwcalib` alone: the help, as a successful run
        click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
        return 0
    except click.UsageError as exc:
        hint = f" (see: uwcalib {exc.ctx.info_name} --help)" if exc.ctx is not None and exc.ctx.parent else ""
        click.echo(f"uwcalib: error: {exc.format_message()}{hint}", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"uwcalib: error: {exc.format_message()}", err=True)
        return 2
    except InputError as exc:
        click.echo(f"uwcalib: error: {exc.for_command_line()}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("uwcalib: interrupted", err=True)
        return 130
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("uwcalib: interrupted (reproduce: finished runs are kept; re-run the same command to resume)", err=True)
        return 130
    except Exception as exc:  # an internal error: say so on one line, traceback on request
        if os.environ.get("UWCALIB_DEBUG"):
            raise
        click.echo(f"uwcalib: internal error: {type(exc).__name__}: {exc} (set UWCALIB_DEBUG=1 for the traceback)", err=True)
        return 1
    return 0


def _interrupt_after_callback(unraisable) -> None:
    """Ctrl-C that lands inside a C callback (numba's compiler calls back into Python while it
    caches a kernel) cannot propagate there: Python printed a traceback of it and the command ran
    on to the end. Interrupt the main thread again once the callback has returned, so it stops
    as any Ctrl-C does ("interrupted", exit 130); every other unraisable exception as before."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        import _thread
        import threading

        # from another thread, a moment later: raised here, inside the hook, it would be unraisable again
        threading.Timer(0.05, _thread.interrupt_main).start()
        return
    sys.__unraisablehook__(unraisable)


def _entry() -> None:  # console script
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
