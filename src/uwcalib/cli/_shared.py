"""What the commands share: the ``uwcalib`` group, the target's and the port's options, progress, parsing and checks of option values."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from pathlib import Path

import click

from ..core.targets import check_square
from ..core.targets import DICTIONARIES, MIN_SQUARE, Chessboard, make_target
from ..core.errors import InputError
from ._group import cli  # noqa: F401 - the group the command modules register on
from ..calib.scoring import GroundTruth
from ..calib.search_space import BOUNDS_PRESETS


def _progress_callback(total: int | None, quiet: bool):
    """A callback printing ``iteration k/T, best f`` on a terminal; ``None`` when quiet."""
    if quiet or not sys.stderr.isatty():
        return None
    step = max(1, (total or 100) // 50)

    def show(state) -> bool:
        if state.nit % step == 0 or state.nit == total:
            of = f"/{total}" if total else ""
            sys.stderr.write(f"\r  iteration {state.nit}{of}  best fitness {state.best_f:.6g}  ")
            if state.nit == total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        return False

    return show


def _read_bounds(text: str):
    """``calibrate --bounds``: a box name (the paper's presets and ``fov``, the box from the image
    size alone) or a JSON file's (lb, ub)."""
    names = (*BOUNDS_PRESETS, "fov")
    if text in names:
        return text
    path = Path(text)
    if not path.is_file():
        raise InputError(f"--bounds {text!r}: not a box name ({', '.join(names)}) nor a JSON file")
    from ..core.files import plain_json

    try:
        data = plain_json(path.read_text(), f"--bounds {text}")  # a key given twice refused, not one of them kept
        lb, ub = data["lb"], data["ub"]
        if any(isinstance(v, (str, bool)) for v in (*lb, *ub)):
            raise TypeError  # "1.5" or true: not a bound
        values = [float(v) for v in (*lb, *ub)]
    except InputError:
        raise
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError, OSError):
        raise InputError(f"--bounds {text}: expected a JSON object {{\"lb\": [9 numbers], \"ub\": [9 numbers]}}") from None
    import math

    if not all(math.isfinite(v) and abs(v) <= MAX_BOUND for v in values):
        raise InputError(f"--bounds {text}: every bound must be finite and within ±{MAX_BOUND:g}")
    if len(lb) == len(ub) == 9 and (float(lb[0]) <= 0 or float(lb[1]) <= 0):  # other lengths: calibrate says
        raise InputError(f"--bounds {text}: the focal lengths' lower bounds (fx, fy: the first two) must be positive")
    return lb, ub


#: set by :func:`uwcalib.cli.main`: print numba's compilation progress (a terminal, no --quiet)
def _target_options(f):
    """--board, --squares, --marker, --dictionary (with --pattern and --square: the target)."""
    for option in reversed([
        click.option("--board", "board", help="charuco (with --squares, --square, --marker, --dictionary) or a board "
                     "file (board.yaml, as synth writes); default: a chessboard of --pattern."),
        click.option("--squares", help="ChArUco squares COLSxROWS, e.g. 10x7."),
        click.option("--marker", type=float, help="ChArUco marker side, the unit of --square."),
        click.option("--dictionary", default="DICT_5X5_100", show_default=True, type=click.Choice(DICTIONARIES),
                     help="ChArUco markers' ArUco dictionary."),
    ]):
        f = option(f)
    return f


def _check_board_options(board, pattern, square, squares, marker) -> None:
    """The target options that ``--board`` makes meaningless, refused when given."""
    ignored = ([("--pattern", pattern)] if board == "charuco" else
               [("--pattern", pattern), ("--square", square), ("--squares", squares), ("--marker", marker)]
               if board not in (None, "chessboard") else [("--squares", squares), ("--marker", marker)])
    for option, value in ignored:
        if value is not None:
            raise InputError(f"{option}: not used with {'--board ' + board if board else 'a chessboard'} "
                             f"({'the board file gives the geometry' if board not in (None, 'chessboard', 'charuco') else 'see --help'})")


def _target(pattern, square, board, squares, marker, dictionary):
    """The target of the options (chessboard, ChArUco or a board file); --pattern auto stays auto."""
    from ..detection.images import AUTO_PATTERN

    if board is None and pattern is not None and pattern.strip().lower() == "auto":
        if square is None:
            raise InputError("--square is needed (the side of a square, the unit of translations)")
        return Chessboard(AUTO_PATTERN, _check_square_limit(check_square(square, "--square")))
    if board is None and square is None:
        raise InputError("--square is needed (the side of a square, the unit of translations)")
    if square is not None:
        _check_square_limit(check_square(square, "--square"))
    return make_target(board, pattern=pattern, square=square, squares=squares, marker=marker, dictionary=dictionary)


def _numbers(text: str | None, option: str, count: int) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(map(math.isfinite, values)):
        raise InputError(f"{option} {text!r}: give {count} comma-separated numbers")
    return values


def _port_options(housing, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass, n_water):
    """The port geometry the options give (name → value), checked against the housing."""
    given = {"--port-distance": port_distance, "--glass-thickness": glass_thickness, "--port-tilt": port_tilt,
             "--dome-radii": dome_radii, "--dome-centre": dome_centre, "--n-glass": n_glass, "--n-water": n_water}
    if housing is None:
        named = [k for k, v in given.items() if v is not None]
        if named:
            raise InputError(f"{named[0]}: only with --housing flat or dome")
        return {}
    wrong = {"flat": ("--dome-radii", "--dome-centre"), "dome": ("--port-distance", "--glass-thickness", "--port-tilt")}
    for option in wrong[housing]:
        if given[option] is not None:
            raise InputError(f"{option}: not a parameter of the {housing} port")
    port = {}
    for option, name in (("--port-distance", "port_distance"), ("--glass-thickness", "glass_thickness"),
                         ("--n-glass", "n_glass"), ("--n-water", "n_water")):
        if given[option] is not None:
            port[name] = given[option]
    tilt = _numbers(port_tilt, "--port-tilt", 2)
    if tilt is not None:
        port["port_tilt_x"], port["port_tilt_y"] = tilt
    radii = _numbers(dome_radii, "--dome-radii", 2)
    if radii is not None:
        if not 0 < radii[0] < radii[1]:
            raise InputError(f"--dome-radii {dome_radii}: give inner,outer with 0 < inner < outer")
        port["r_inner"], port["r_outer"] = radii
    centre = _numbers(dome_centre, "--dome-centre", 3)
    if centre is not None:
        port["dome_x"], port["dome_y"], port["dome_z"] = centre
    return port


def _render(record: dict, path: Path, fmt: str | None = None) -> str:
    """The calibration file's text: JSON for ``fmt`` json or a .json path, else OpenCV YAML."""
    from ..outputs.calibfile import to_yaml

    json_file = fmt == "json" or (fmt is None and path.suffix.lower() == ".json")
    return json.dumps(record, indent=2) + "\n" if json_file else to_yaml(record)


#: --square above this is refused (its square overflows the objective's arithmetic long before)
MAX_SQUARE = 1e6


#: a --bounds value beyond this magnitude is refused (a ±1e300 box scores every candidate inf)
MAX_BOUND = 1e9


def check_board_file_beside(path: Path, target, option: str) -> None:
    """A board file about to be written beside an output (``board --out``, ``synth --video``):
    an existing one must describe the same board — images sharing a folder share its board file."""
    from ..core.targets import board_file_text

    if path.is_file() and path.read_text(errors="replace") != board_file_text(target):
        raise InputError(f"{option}: {path} exists and describes another board; write into another folder "
                         "(or remove it)")


@contextlib.contextmanager
def _staged_folder(folder: Path | None, what: str):
    """A new folder to be filled (None: no folder): yields a staging path beside it, moved to
    ``folder`` when the block succeeds and removed when it fails — nothing is left of a failed run."""
    if folder is None:
        yield None
        return
    import shutil
    import tempfile

    staging = Path(tempfile.mkdtemp(prefix=".uwcalib-staging-", dir=folder.absolute().parent))
    try:
        yield staging / "folder"
        os.replace(staging / "folder", folder)
        click.echo(f"wrote {what} to {folder}")
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _check_working_distance(value: float | None) -> None:
    if value is not None and not math.isfinite(value):  # click's FloatRange lets nan and inf through
        raise InputError(f"--working-distance {value}: give the distance, a positive number")


def _given_options() -> set[str]:
    """The options of the running command given on its command line (not defaults): ``--name`` each."""
    from click.core import ParameterSource

    context = click.get_current_context()
    return {"--" + name.replace("_", "-") for name in context.params
            if context.get_parameter_source(name) == ParameterSource.COMMANDLINE}


def _check_square_limit(square: float) -> float:
    if square > MAX_SQUARE:
        raise InputError(f"--square {square:g}: at most {MAX_SQUARE:g} (the unit of translations; use mm or m)")
    return square


def _ground_truth(folder, target, detector, cache_dir, video: bool = False):
    """GroundTruth.of_folder (or of_video: ``synth --video``'s ``<video>.json``), a broken ground
    truth file an input error naming it."""
    if folder is None:  # a list of image files: no folder holding a ground truth
        return None
    where = Path(folder).with_suffix(".json") if video else Path(folder) / "ground_truth.json"
    try:
        if video:
            return GroundTruth.of_video(folder)
        return GroundTruth.of_folder(folder, None, None, detector, cache_dir, board=target)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InputError(f"{where}: not a valid ground truth file ({type(exc).__name__}: {exc})") from None


def _parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if width < 64 or height < 64:
        raise InputError(f"--size {text!r}: at least 64x64")
    return width, height


def _distances(values, option: str = "--distance") -> list[float]:
    """Distances from the command line: positive numbers or ``inf``."""
    out = []
    for text in values:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not value > 0:
            raise InputError(f"{option} {text!r}: give a positive distance (the calibration's length unit) or inf")
        if value < MIN_SQUARE:  # 1e-300: the projections' derivatives overflow; far below any board's square
            raise InputError(f"{option} {text!r}: at least {MIN_SQUARE:g} (the calibration's length unit), or inf")
        out.append(value)
    return out


def _pixel(text: str, camera, option: str) -> tuple[float, float]:
    try:
        u, v = (float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        raise InputError(f"{option} {text!r}: give a pixel as U,V (e.g. 640,360)") from None
    width, height = camera.image_size
    if not (0 <= u <= width - 1 and 0 <= v <= height - 1):
        raise InputError(f"{option} {text!r}: outside the {width}x{height} image")
    return u, v


def _loaded_with_covariance(path):
    from ..outputs.loading import load_calibration

    loaded = load_calibration(path)
    if loaded.covariance is None:
        raise InputError(f"{path}: holds neither an uncertainty_covariance nor the corners to compute one "
                         "(calibrate again with this uwcalib)")
    return loaded


#: downstream commands: a calibration calibrate recorded as not trusted is refused without this
_force_option = click.option("--force", is_flag=True,
                             help="Use a calibration recorded as not trusted (written by calibrate --force).")


def _check_trusted(path, force: bool) -> None:
    """Refuse a calibration file whose recorded verdict is not ok (calibrate --force wrote it);
    with ``force``, warn on stderr and go on."""
    from ..outputs.calibfile import recorded_verdict

    verdict = recorded_verdict(path)
    if verdict is None or verdict[0]:
        return
    if not force:
        raise InputError(f"{path}: not trusted when it was written (verdict: {verdict[1]}); give --force to use it "
                         "anyway")
    click.echo(f"uwcalib: WARNING: {path} is not trusted (verdict: {verdict[1]}); used because of --force", err=True)


def trusted_rig(rig_file, force: bool):
    """The rig of ``rig_file``, refused when its recorded verdict is not ok unless ``force`` (then
    said on stderr), as the commands reading a calibration do."""
    from ..rig import Rig
    from ..rig.loading import load

    rig = load(rig_file, force=force)
    if not isinstance(rig, Rig):
        raise InputError(f"{rig_file}: a single camera's calibration, not a rig file (uwcalib rig --output rig.yaml)")
    if force and rig.verdict is not None and not rig.verdict.ok and rig.verdict.reasons:
        click.echo(f"uwcalib: WARNING: {rig_file} is not trusted (verdict: {rig.verdict}); used because of --force",
                   err=True)
    return rig


class SectionedCommand(click.Command):
    """A command whose ``--help`` lists its options in sections, the basic ones first
    (``sections``: title → option names, without the dashes); the rest under "Other options"."""

    sections: dict[str, tuple[str, ...]] = {}

    def format_options(self, ctx, formatter) -> None:
        records = {}
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx) if isinstance(param, click.Option) else None
            if record is not None:
                records["help" if param is self.get_help_option(ctx) else param.name] = record
        placed: set[str] = set()
        for title, names in self.sections.items():
            rows = [records[n] for n in names if n in records]
            placed.update(names)
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
        rest = [record for name, record in records.items() if name not in placed]
        if rest:
            with formatter.section("Other options"):
                formatter.write_dl(rest)


def sectioned(sections: dict[str, tuple[str, ...]]):
    """A :class:`SectionedCommand` class with these ``sections`` (for ``cli.command(cls=...)``)."""
    return type("Sectioned", (SectionedCommand,), {"sections": sections})
