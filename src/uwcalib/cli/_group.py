"""The ``uwcalib`` command group, light to import: a command's module (and with it numpy, numba,
scipy, OpenCV) is imported only when that command runs or shows its own help, so ``uwcalib
--help`` and ``uwcalib --version`` start in a fraction of a second (issue 21)."""

from __future__ import annotations

import importlib
import textwrap

import click

from ..core.version import __version__

#: command → (its module in this package, the one-line summary ``uwcalib --help`` shows: the
#: start of the command's own help, checked by tests/test_cli.py)
COMMANDS = {
    "advise": ("quality", "Which board placements (image region, distance, tilt) would lower the worst "
                          "projection uncertainty most"),
    "board": ("synthetic", "Draw a chessboard or ChArUco board to print at its true size"),
    "calibrate": ("calibration", "Calibrate from pictures of a chessboard or ChArUco board"),
    "compare": ("quality", "Projection difference of two calibrations of one camera"),
    "convert": ("files", "A housing calibration in other water, or with its OpenCV pinhole approximation at "
                         "another depth"),
    "demo": ("experiments", "Calibrate the embedded synthetic data set with every optimiser"),
    "live": ("live", "Calibrate from a live camera stream, a video file or a stream URL, on a local web page"),
    "measure": ("rigs", "Lengths between point pairs seen by a rig's cameras, with their 1-sigma"),
    "report": ("files", "Write the self-contained HTML report of a saved calibration"),
    "reproduce": ("experiments", "The paper's experiment: Zhang, then each optimiser per budget, repeated"),
    "rig": ("rigs", "Calibrate a stereo or multi-camera rig"),
    "rig-check": ("rigs", "The board's known lengths re-measured by a rig in captures not used to calibrate it"),
    "synth": ("synthetic", "Render calibration images of a known camera"),
    "uncertainty": ("quality", "1-sigma projection uncertainty of a calibration over the image"),
    "undistort": ("files", "Undistort images with a calibration file"),
}

#: set by :func:`uwcalib.cli.main` from the terminal and ``-q``: numba's compilation reported
SHOW_COMPILING = {"on": False}


class LazyGroup(click.Group):
    """A group whose commands are imported on first use (click's documented lazy-loading pattern)."""

    def list_commands(self, ctx) -> list[str]:
        return sorted(set(COMMANDS) | set(self.commands))

    def get_command(self, ctx, name):
        if name not in self.commands and name in COMMANDS:
            importlib.import_module(f"{__package__}.{COMMANDS[name][0]}")  # registers its commands on `cli`
        return self.commands.get(name)

    def format_commands(self, ctx, formatter) -> None:
        """The command list from :data:`COMMANDS`, without importing the commands."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = [(name, textwrap.shorten(COMMANDS[name][1] + ".", limit, placeholder="...")) for name in names
                if name in COMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="uwcalib")
@click.pass_context
def cli(ctx) -> None:
    """Underwater camera calibration: Zhang's method refined by metaheuristics (Du et al. 2022)."""
    if SHOW_COMPILING["on"]:  # here, not at import: only a command that runs imports numba
        from ..models._common import compile_progress

        ctx.with_resource(compile_progress(lambda line: click.echo(line, err=True)))
