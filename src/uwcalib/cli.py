"""Command line: a thin layer over the Python API.

Exit status: 0 success; 2 bad input or usage (one line on stderr naming the culprit, no
traceback); 1 an internal error. Set ``UWCALIB_DEBUG=1`` to see the traceback of an internal error.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from pathlib import Path

import click
import numpy as np

from . import __version__
from .pipeline import DEFAULT_COORDINATES, OPTIMIZERS, calibrate as run_calibration
from .calibfile import atomic_write
from .safety import check_new_folder, check_outputs
from .verdict import verdict_of
from .detection import DETECTORS, check_square, detect, parse_pattern
from .frames import DEFAULT_MAX_FRAMES
from .targets import DICTIONARIES, Chessboard, board_image, make_target
from .errors import InputError
from .models import MODEL_NAMES
from .models.housing import DEFAULTS as _PORT  # the port's defaults: one for synth and calibrate
from .objective import METRICS
from .experiment.grid import BUDGETS
from .optim import ALGORITHMS
from .scoring import GroundTruth
from .search_space import BOUNDS_PRESETS, COORDINATES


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
    if text in BOUNDS_PRESETS:
        return text
    path = Path(text)
    if not path.is_file():
        raise InputError(f"--bounds {text!r}: not a preset ({', '.join(BOUNDS_PRESETS)}) nor a JSON file")
    try:
        data = json.loads(path.read_text())
        lb, ub = data["lb"], data["ub"]
        values = [float(v) for v in (*lb, *ub)]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError, OSError):
        raise InputError(f"--bounds {text}: expected a JSON object {{\"lb\": [9 numbers], \"ub\": [9 numbers]}}") from None
    import math

    if not all(math.isfinite(v) and abs(v) <= MAX_BOUND for v in values):
        raise InputError(f"--bounds {text}: every bound must be finite and within ±{MAX_BOUND:g}")
    if len(lb) == len(ub) == 9 and (float(lb[0]) <= 0 or float(lb[1]) <= 0):  # other lengths: calibrate says
        raise InputError(f"--bounds {text}: the focal lengths' lower bounds (fx, fy: the first two) must be positive")
    return lb, ub


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="uwcalib")
def cli() -> None:
    """Underwater camera calibration: Zhang's method refined by metaheuristics (Du et al. 2022)."""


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
    from .detection import AUTO_PATTERN

    if board is None and pattern is not None and pattern.strip().lower() == "auto":
        if square is None:
            raise InputError("--square is needed (the side of a square, the unit of translations)")
        return Chessboard(AUTO_PATTERN, _check_square_limit(check_square(square, "--square")))
    if board is None and square is None:
        raise InputError("--square is needed (the side of a square, the unit of translations)")
    if square is not None:
        _check_square_limit(check_square(square, "--square"))
    return make_target(board, pattern=pattern, square=square, squares=squares, marker=marker, dictionary=dictionary)


@cli.command()
@click.argument("images", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--pattern", help="Chessboard inner corners COLSxROWS, e.g. 9x6, or auto (found from the images).")
@click.option("--square", type=float, help="Square side (the unit of translations).")
@_target_options
@click.option("--max-frames", type=click.IntRange(min=3), default=DEFAULT_MAX_FRAMES, show_default=True,
              help="Video: at most this many frames.")
@click.option("--every", type=click.IntRange(min=1), help="Video: every N-th frame (plain sampling, no selection).")
@click.option("--start", type=float, default=0.0, show_default=True, help="Video: from this time, s.")
@click.option("--stop", type=float, help="Video: up to this time, s.")
@click.option("--save-frames", type=click.Path(path_type=Path), help="Video: write the chosen frames, frames.csv and board.yaml here.")
@click.option("--optimizer", default=None, type=click.Choice((*OPTIMIZERS, "none")),
              help="The search: a metaheuristic, zhang (OpenCV alone) or none (the start refined by LM). "
                   "Default: orsma; none with --housing.")
@click.option("--iterations", default=500, show_default=True, type=click.IntRange(min=1))
@click.option("--max-evaluations", type=click.IntRange(min=1), help="Evaluation budget (whichever comes first).")
@click.option("--population", default=30, show_default=True, type=click.IntRange(min=2, max=100_000))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option("--metric", default="mean", show_default=True, type=click.Choice(METRICS), help="Fitness to minimise.")
@click.option("--housing", type=click.Choice(("flat", "dome")),
              help="A refractive port around the --model lens (lengths below in the unit of --square).")
@click.option("--port-distance", type=float, help="flat: centre of projection to the glass's inner face (default 10).")
@click.option("--glass-thickness", type=float, help="flat: the glass (default 10).")
@click.option("--port-tilt", help="flat: the port normal's x,y components (about the tilt in radians; default 0,0).")
@click.option("--dome-radii", help="dome: inner,outer radius (default 50,55).")
@click.option("--dome-centre", help="dome: the spheres' centre x,y,z in the camera frame (default 0,0,0).")
@click.option("--n-glass", type=float, help="Refractive index of the port (default 1.49, acrylic).")
@click.option("--n-water", type=float, help="Refractive index of the water (default 1.333, fresh; sea 1.34).")
@click.option("--free", "free_port", help="Port parameters to estimate, comma-separated: d, tilt, thickness, offset, "
              "radii, n_water or a parameter's name. Default: none (with --air: d, or the dome's offset).")
@click.option("--air", "air_images", type=click.Path(path_type=Path),
              help="Views of the same camera and board in air: a joint air + water fit, the lens in common.")
@click.option("--jackknife", is_flag=True, help="Also leave-one-view-out standard deviations (one refit per view).")
@click.option("--working-distance", type=click.FloatRange(min=0, min_open=True),
              help="Housing: the distance (unit of --square) of the OpenCV pinhole approximation written as "
                   "camera_matrix/distortion_coefficients (default: the boards' median distance).")
@click.option("--bounds", default="tight", show_default=True, help="tight, paper, or a JSON file {lb: [9], ub: [9]}.")
@click.option("--coordinates", default=DEFAULT_COORDINATES, show_default=True, type=click.Choice(COORDINATES))
@click.option("--random-start", is_flag=True, help="Do not put Zhang's solution in the initial population (the paper's way).")
@click.option("--model", default="opencv5", show_default=True, type=click.Choice(MODEL_NAMES),
              help="Lens model: opencv5 (the paper's), opencv8 (rational), kb4 (fisheye), ds (double sphere, >180 deg), "
                   "auto (pick by held-out error).")
@click.option("--fix", "fix", help="Parameters held at the start, comma-separated (e.g. k3 or p1,p2).")
@click.option("--objective", "objective_name", default=None, type=click.Choice(("fixed", "refit")),
              help="fixed: poses held at Zhang's (the paper; default with --init zhang); refit: poses re-solved per "
                   "candidate (default with --init none).")
@click.option("--init", default=None, type=click.Choice(("zhang", "none")),
              help="zhang: OpenCV's calibration as the start (pinhole default); none: a box from the image size, poses from "
                   "homographies, the refit objective (kb4/ds default).")
@click.option("--refine/--no-refine", default=True, show_default=True,
              help="Finish with a joint LM of intrinsics and poses (never worse than OpenCV); --no-refine: the "
                   "metaheuristic's own answer with fixed poses (the paper's method).")
@click.option("--loss", default="linear", show_default=True, type=click.Choice(("linear", "soft_l1", "huber", "cauchy")),
              help="Loss of the refinement (robust ones after the LM).")
@click.option("--loss-scale", default=1.0, show_default=True, type=click.FloatRange(min=0, min_open=True), help="px.")
@click.option("--weights", default="none", show_default=True, type=click.Choice(("none", "detector")),
              help="detector: weight each corner by the detector's sigma (and a floor estimated from the residuals) "
                   "in the joint LM; helps in turbid water. none: every corner the same (OpenCV).")
@click.option("--reject-outliers", is_flag=True, help="Drop corners beyond 3 robust sigmas and calibrate once more.")
@click.option("--detector", default="auto", show_default=True, type=click.Choice(DETECTORS))
@click.option("--output", default="calib.yaml", show_default=True, type=click.Path(path_type=Path), help="OpenCV YAML file.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Also write the calibration as JSON.")
@click.option("--ros", "ros_path", type=click.Path(path_type=Path), help="Also write a ROS camera_info YAML (ost.yaml layout).")
@click.option("--validate", help="Held-out error by cross-validation: kfold:K or loo.")
@click.option("--drop-flagged", is_flag=True, help="Calibrate again without the flagged views and report the change.")
@click.option("--report", "report_path", type=click.Path(path_type=Path), help="Also write a self-contained HTML report.")
@click.option("--no-cache", is_flag=True, help="Detect again instead of reading the corner cache.")
@click.option("--force", is_flag=True, help="Write the calibration even when its verdict is not ok (recorded in the file).")
@click.option("--quiet", "-q", is_flag=True, help="No report or progress on stderr.")
def calibrate(images, pattern, square, board, squares, marker, dictionary, max_frames, every, start, stop,
              save_frames, optimizer, iterations, max_evaluations, population, seed, metric,
              housing, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass, n_water, free_port,
              air_images, jackknife, working_distance, bounds, coordinates, random_start, model, fix, objective_name,
              init, refine, loss, loss_scale, weights,
              reject_outliers, detector, output, json_path, ros_path, validate, drop_flagged, report_path, no_cache, force,
              quiet) -> None:
    """Calibrate from pictures of a chessboard or ChArUco board (IMAGES: a folder, image files or a video)."""
    from .detection import list_images
    from .frames import FrameOptions, Video, is_video

    _check_board_options(board, pattern, square, squares, marker)
    target = _target(pattern, square, board, squares, marker, dictionary)
    if validate is not None and validate != "loo" and not validate.startswith("kfold:"):
        raise InputError(f"--validate {validate!r}: give loo or kfold:K")
    if ros_path is not None and model == "ds":  # before the work, not after it
        raise InputError("--ros: ROS camera_info has no double-sphere model (use --model opencv5, opencv8 or kb4)")
    if ros_path is not None and housing is not None:
        raise InputError("--ros: ROS camera_info has no refractive port model (the YAML's camera_matrix and "
                         "distortion_coefficients hold an OpenCV pinhole approximation)")
    if optimizer == "zhang":  # OpenCV's calibration alone: the search's options would be ignored silently
        ignored = sorted(_given_options() & {"--iterations", "--population", "--seed", "--bounds", "--random-start",
                                             "--refine", "--max-evaluations", "--coordinates"})
        if ignored:
            shown = "--refine/--no-refine" if ignored[0] == "--refine" else ignored[0]
            raise InputError(f"{shown}: not used by --optimizer zhang (OpenCV's calibration alone); drop it, or "
                             "choose a search optimizer")
    bounds_text, bounds = bounds, _read_bounds(bounds)
    source = images[0] if len(images) == 1 else list(images)
    video = len(images) == 1 and is_video(source)
    if not video:
        given = [name for name, value, default in (("--every", every, None), ("--start", start, 0.0),
                                                   ("--stop", stop, None), ("--save-frames", save_frames, None),
                                                   ("--max-frames", max_frames, DEFAULT_MAX_FRAMES))
                 if value != default]
        if given:
            raise InputError(f"{given[0]}: only for a video input ({source} is not one)")
    if video:
        Video(source)  # readable, before any work
        inputs = [Path(source)]
    else:
        inputs = list_images(source)  # every output is checked against these before computing
    if not isinstance(bounds, str):
        inputs.append(Path(bounds_text))
    if board not in (None, "charuco"):
        inputs.append(Path(board))
    check_outputs([("--output", output, "json" if output.suffix.lower() == ".json" else "yaml"),
                   ("--json", json_path, "json"), ("--ros", ros_path, "yaml"), ("--report", report_path, "html")],
                  inputs)
    if save_frames is not None:  # the frames, frames.csv and board.yaml: into a new or empty folder
        check_new_folder(save_frames, "--save-frames")
        if not save_frames.absolute().parent.is_dir():
            raise InputError(f"--save-frames {save_frames}: folder {save_frames.absolute().parent} does not exist")
    port = _port_options(housing, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass,
                         n_water)
    _check_working_distance(working_distance)
    if (free_port or air_images is not None or jackknife or working_distance) and housing is None:
        raise InputError("--free, --air, --jackknife and --working-distance need --housing flat or dome")
    free_names = tuple(n.strip() for n in free_port.split(",") if n.strip()) if free_port else ()
    if housing is not None:  # the housing's options checked before the detection's work
        from .config import CalibrationConfig

        CalibrationConfig.build(model=model, housing=housing, port=port, free=free_names, refine=refine, init=init,
                                objective=objective_name, bounds=bounds)
        lengths = {"flat": (("--port-distance", "port_distance"), ("--glass-thickness", "glass_thickness")),
                   "dome": (("--dome-radii", "r_inner"),)}[housing]
        missing = [option for option, name in lengths if name not in port]
        if missing:  # a default of 10 "in the unit of --square" is a 10 m port at --square 0.03
            raise InputError(f"{' and '.join(missing)}: required with --housing {housing}, in the unit of --square "
                             f"(here {square:g} per square): the port's lengths are not guessed")
    frames = FrameOptions(max_frames=max_frames, every=every, start=start, stop=stop) if video else None
    cache_dir = None if no_cache else output.parent / ".uwcalib-cache"
    with _staged_folder(save_frames, "the chosen frames, frames.csv and board.yaml") as staging:
        obs = detect(source, board=target, detector=detector, cache_dir=cache_dir, quiet=quiet,
                     board_check="record" if force else "raise", frames=frames, save_frames=staging)
        air = None
        if air_images is not None:
            air = detect(air_images, board=target, detector=detector, cache_dir=cache_dir, quiet=quiet,
                         board_check="record" if force else "raise")
        housing_options = {} if housing is None else {
            "housing": housing, "port": port, "air": air, "jackknife": jackknife, "free": free_names}
        truth = (_ground_truth(source, target, detector, cache_dir, video=True) if video else
                 _ground_truth(None if isinstance(source, list) else source, target, detector, cache_dir))
        result = run_calibration(
            obs, optimizer=optimizer, iterations=iterations, population=population, seed=seed, metric=metric,
            bounds=bounds, max_evaluations=max_evaluations, coordinates=coordinates,
            include_start=not random_start, callback=_progress_callback(iterations, quiet), ground_truth=truth,
            model=model, fix=tuple(n.strip() for n in fix.split(",") if n.strip()) if fix else (),
            objective=objective_name, init=init, refine=refine, loss=loss, loss_scale=loss_scale, weights=weights,
            reject_outliers=reject_outliers, validate=validate, drop_flagged=drop_flagged, **housing_options,
        )
        found = sum(r.status == "found" for r in obs.report)
        verdict = verdict_of(result)
        if not verdict.ok and not force:
            raise InputError(f"calibration not trusted, nothing written: {verdict} (--force writes it anyway)")
        click.echo(f"{found}/{len(obs.report)} images used, {obs.n_points} corners")
        click.echo(result.summary())
        click.echo(f"verdict: {verdict}")
        # every output rendered first, then written: a failure while rendering writes nothing
        from .calibfile import result_record, ros_camera_info

        record = result_record(result, working_distance)
        record["verdict"] = str(verdict)
        record["verdict_ok"] = int(verdict.ok)
        contents = [(output, _render(record, output))]
        if json_path is not None:
            contents.append((json_path, _render(record, json_path, "json")))
        if ros_path is not None:
            contents.append((ros_path, ros_camera_info(result)))
        if report_path is not None:
            from .report.calibration import calibration_report_html

            used = obs.subset([obs.names.index(n) for n in result.view_names]) if result.dropped_views else obs
            contents.append((report_path, calibration_report_html(result, used)))
        from .safety import write_files

        write_files(contents)  # all or none, each replacing only a file uwcalib wrote
        for path, _ in contents:
            click.echo(f"wrote {path}")


#: downstream commands: a calibration calibrate recorded as not trusted is refused without this
_force_option = click.option("--force", is_flag=True,
                             help="Use a calibration recorded as not trusted (written by calibrate --force).")


def _check_trusted(path, force: bool) -> None:
    """Refuse a calibration file whose recorded verdict is not ok (calibrate --force wrote it);
    with ``force``, warn on stderr and go on."""
    from .calibfile import recorded_verdict

    verdict = recorded_verdict(path)
    if verdict is None or verdict[0]:
        return
    if not force:
        raise InputError(f"{path}: not trusted when it was written (verdict: {verdict[1]}); give --force to use it "
                         "anyway")
    click.echo(f"uwcalib: WARNING: {path} is not trusted (verdict: {verdict[1]}); used because of --force", err=True)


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
    from .calibfile import to_yaml

    json_file = fmt == "json" or (fmt is None and path.suffix.lower() == ".json")
    return json.dumps(record, indent=2) + "\n" if json_file else to_yaml(record)


#: --square above this is refused (its square overflows the objective's arithmetic long before)
MAX_SQUARE = 1e6
#: a --bounds value beyond this magnitude is refused (a ±1e300 box scores every candidate inf)
MAX_BOUND = 1e9


def check_board_file_beside(path: Path, target, option: str) -> None:
    """A board file about to be written beside an output (``board --out``, ``synth --video``):
    an existing one must describe the same board — images sharing a folder share its board file."""
    from .targets import board_file_text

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


@cli.command()
@click.argument("images", required=False, type=click.Path(path_type=Path))
@click.option("--pattern", help="Inner corners COLSxROWS, e.g. 9x6 (with IMAGES).")
@click.option("--square", type=float, help="Square side (with IMAGES).")
@click.option("--runs", default=10, show_default=True, type=click.IntRange(min=1))
@click.option("--iterations", multiple=True, type=click.IntRange(min=1), help="Budgets, e.g. --iterations 500 1000 (default).")
@click.option("--optimizers", multiple=True, type=click.Choice(ALGORITHMS), help="Default: pso soa sma orsma.")
@click.option("--population", default=30, show_default=True, type=click.IntRange(min=2, max=100_000))
@click.option("--metric", default="mean", show_default=True, type=click.Choice(METRICS), help="Fitness and reported error.")
@click.option("--bounds", default="paper", show_default=True, type=click.Choice(BOUNDS_PRESETS))
@click.option("--budget", default="both", show_default=True, type=click.Choice(BUDGETS),
              help="Equal iterations (the paper's), equal evaluations, or both.")
@click.option("--coordinates", default="raw", show_default=True, type=click.Choice((*COORDINATES, "all")))
@click.option("--start", default="random", show_default=True, type=click.Choice(("random", "zhang")),
              help="Initial population: random in the box, or with Zhang's solution in it.")
@click.option("--objective", "objective_name", default="fixed", show_default=True,
              type=click.Choice(("fixed", "refit", "both")),
              help="fixed: poses at Zhang's (the paper); refit: re-solved per candidate; both: OUT/fixed and OUT/refit.")
@click.option("--validate", help="kfold:K or loo: a held-out error per run (K times the work).")
@click.option("--model", "model", default="opencv5", show_default=True,
              type=click.Choice(("opencv5", "opencv8", "kb4", "ds")),
              help="Lens model (opencv5: the paper's; others start from OpenCV's own fit of that model, --bounds tight).")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0), help="Master seed of the grid.")
@click.option("--jobs", type=click.IntRange(min=1), help="Local worker processes (default: the cores).")
@click.option("--executor", default="local", show_default=True, type=click.Choice(("local", "dask")))
@click.option("--scheduler", help="Dask scheduler address tcp://HOST:PORT (with --executor dask).")
@click.option("--detector", default="auto", show_default=True, type=click.Choice(DETECTORS))
@click.option("--out", default="results", show_default=True, type=click.Path(path_type=Path))
@click.option("--quiet", "-q", is_flag=True, help="No report or progress on stderr.")
def reproduce(images, pattern, square, runs, iterations, optimizers, population, metric, bounds, budget,
              coordinates, start, objective_name, validate, model, seed, jobs, executor, scheduler, detector, out,
              quiet) -> None:
    """The paper's experiment: Zhang, then each optimiser per budget, repeated; tables, figures, claims."""
    from .reproduce import reproduce as run_experiment
    from .experiment.runner import stderr_progress

    if images is not None and (pattern is None or square is None):
        raise InputError("IMAGES needs --pattern and --square")
    results = run_experiment(
        images, pattern=parse_pattern(pattern) if pattern else None,
        square=check_square(square, "--square") if square is not None else None,
        out=out, optimizers=optimizers or ("pso", "soa", "sma", "orsma"), iterations=iterations or (500, 1000),
        runs=runs, population=population, metric=metric, bounds=bounds, budget=budget, coordinates=coordinates,
        start=start, objective=objective_name, validate=validate, model=model, seed=seed, jobs=jobs, executor=executor, scheduler=scheduler,
        detector=detector, quiet=quiet, progress=stderr_progress(quiet), command="uwcalib " + " ".join(sys.argv[1:]),
    )
    for name, res in (results.items() if isinstance(results, dict) else [(None, results)]):
        folder = out / name if name else out
        click.echo(f"{len(res.rows)} runs ({res.config.objective} objective); Zhang `{metric}` "
                   f"{res.zhang_errors[metric]:.6g} px, least-squares optimum with fixed poses "
                   f"{res.reference_errors[metric]:.6g} px")
        click.echo(f"wrote {folder}/: table1_zhang, table2/3_params, table4_reprojection (.md/.csv), stats.md, "
                   f"claims.md, fig3-7, results.csv, manifest.json")


def _parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if width < 64 or height < 64:
        raise InputError(f"--size {text!r}: at least 64x64")
    return width, height


@cli.command()
@click.option("--out", type=click.Path(path_type=Path), help="Folder to write (created); not with --video.")
@click.option("--video", "video", type=click.Path(path_type=Path),
              help="Render a video instead (.mp4/.avi): a hand-held board, motion blur; VIDEO.json beside it.")
@click.option("--duration", default=60.0, show_default=True, type=float, help="With --video: seconds.")
@click.option("--fps", default=25.0, show_default=True, type=float, help="With --video: frames per second.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option("--views", default=14, show_default=True, type=click.IntRange(min=3))
@click.option("--holdout-views", default=6, show_default=True, type=click.IntRange(min=0),
              help="Extra views in OUT/holdout/ for held-out scoring.")
@click.option("--size", default="1280x720", show_default=True, help="WIDTHxHEIGHT.")
@click.option("--pattern", default="9x6", show_default=True, help="Inner corners COLSxROWS.")
@click.option("--square", default=30.0, show_default=True, type=float, help="Square side, mm.")
@click.option("--camera", "camera_file", type=click.Path(path_type=Path), help="Calibration file (YAML/JSON) to use as the camera.")
@click.option("--model", default="opencv5", show_default=True, type=click.Choice(tuple(m for m in MODEL_NAMES if m != "auto")),
              help="Lens model of the rendered camera (ignored with --camera, whose model is used).")
@click.option("--fov", type=click.FloatRange(min=10, max=240), help="Horizontal field of view, degrees (default: 65 "
              "for the pinhole models, 170 for kb4 and ds).")
@click.option("--water", default="clear", show_default=True, type=click.Choice(("none", "clear", "coastal", "turbid")))
@click.option("--port", default="none", show_default=True, type=click.Choice(("none", "flat", "dome")),
              help="Render through a port (the housing model's own maths, as calibrate --housing uses).")
@click.option("--port-distance", default=_PORT["flat"]["port_distance"], show_default=True, type=float,
              help="flat: lens to glass, mm.")
@click.option("--glass-thickness", default=_PORT["flat"]["glass_thickness"], show_default=True, type=float,
              help="flat: mm.")
@click.option("--port-tilt", default="0,0", show_default=True, help="flat: the normal's x,y components.")
@click.option("--dome-radii", default=f"{_PORT['dome']['r_inner']:g},{_PORT['dome']['r_outer']:g}", show_default=True,
              help="dome: inner,outer radius, mm (calibrate's default).")
@click.option("--dome-centre", default="0,0,0", show_default=True, help="dome: centre x,y,z in the camera frame, mm.")
@click.option("--n-glass", default=_PORT["flat"]["n_glass"], show_default=True, type=float,
              help="Acrylic 1.49, glass 1.52.")
@click.option("--n-water", default=_PORT["flat"]["n_water"], show_default=True, type=float,
              help="Fresh water 1.333 (calibrate's default), sea 1.34.")
@click.option("--board", "board", default="chessboard", show_default=True, type=click.Choice(("chessboard", "charuco")),
              help="The target: a chessboard of --pattern, or a ChArUco board of --pattern + 1 squares per side.")
@click.option("--marker", type=float, help="ChArUco marker side, mm (default 22/30 of --square).")
@click.option("--dictionary", default="DICT_5X5_100", show_default=True, type=click.Choice(DICTIONARIES))
@click.option("--occlusion", default=0.0, show_default=True, type=click.FloatRange(0.0, 1.0),
              help="Fraction of the views (with --video: of the holds) with 20-50 % of the board hidden (an occluder, "
                   "or partly out of frame).")
@click.option("--quiet", "-q", is_flag=True)
def synth(out, video, duration, fps, seed, views, holdout_views, size, pattern, square, camera_file, model, fov, water,
          port, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass, n_water, board, marker,
          dictionary, occlusion, quiet) -> None:
    """Render calibration images of a known camera, with ground_truth.json and board.yaml."""
    from .calibfile import load
    from .synth import DomePort, FlatPort, SynthSpec, synthesize

    image_size = _parse_size(size)
    params = None
    given = _given_options()
    for names, used, why in ((("--size", "--model", "--fov"), camera_file is not None, "--camera (the file gives the camera)"),
                             (("--views", "--holdout-views"), video is not None, "--video (it has --duration and --fps)")):
        ignored = [name for name in names if name in given] if used else []
        if ignored:
            raise InputError(f"{ignored[0]}: not used with {why}")
    if camera_file is not None:
        record = load(camera_file)
        model, params = record["camera_model"], tuple(record["params"])
        if record.get("image_width") and record.get("image_height"):
            image_size = (int(record["image_width"]), int(record["image_height"]))
        if "+" in model and port != "none":
            raise InputError(f"--port: {camera_file} is already a camera behind a port ({model})")
    elif fov is not None and model in ("opencv5", "opencv8") and fov >= 170:
        raise InputError(f"--fov {fov:g}: a pinhole model cannot see 170 degrees or more; use --model kb4 or ds")
    flat = None
    if port != "none":
        from .models.housing import MAX_REFRACTIVE_INDEX

        for name, value in (("--n-glass", n_glass), ("--n-water", n_water)):
            if not 1.0 <= value <= MAX_REFRACTIVE_INDEX:
                raise InputError(f"{name} {value:g}: a refractive index is between 1 and {MAX_REFRACTIVE_INDEX:g}")
    if port == "flat":
        for name, value in (("--port-distance", port_distance), ("--glass-thickness", glass_thickness)):
            if not value > 0:
                raise InputError(f"{name} {value:g}: must be positive")
        flat = FlatPort(port_distance, glass_thickness, 1.0, n_glass, n_water,
                        tilt=tuple(_numbers(port_tilt, "--port-tilt", 2)))
    elif port == "dome":
        radii = _numbers(dome_radii, "--dome-radii", 2)
        centre = _numbers(dome_centre, "--dome-centre", 3)
        if not 0 < radii[0] < radii[1]:
            raise InputError(f"--dome-radii {dome_radii}: give inner,outer with 0 < inner < outer")
        if np.linalg.norm(centre) >= radii[0]:
            raise InputError(f"--dome-centre {dome_centre}: the camera must be inside the dome (|centre| < inner radius)")
        flat = DomePort(radii[0], radii[1], n_glass, n_water, tuple(centre))
    spec = SynthSpec(seed=seed, views=views, holdout_views=holdout_views, image_size=image_size,
                     pattern=parse_pattern(pattern), square=check_square(square, "--square"), water=water, port=flat,
                     model=model, fov=fov, params=params, board=board, marker=marker, dictionary=dictionary,
                     occlusion=occlusion)
    spec.target  # a bad board fails before any rendering
    if (out is None) == (video is None):
        raise InputError("synth: give --out DIR (still images) or --video FILE (a video), one of them")
    if video is not None:
        from .synth.video import synthesize_video

        check_outputs([("--video", video, "video"), ("--video", video.with_suffix(".json"), "json"),
                       ("--video", video.parent / "board.yaml", "yaml")], [] if camera_file is None else [camera_file])
        check_board_file_beside(video.parent / "board.yaml", spec.target, "--video")
        truth = synthesize_video(video, spec, duration, fps, quiet=quiet or not sys.stderr.isatty())
        click.echo(f"wrote {video} ({len(truth['frames'])} frames, {spec.image_size[0]}x{spec.image_size[1]}, "
                   f"{spec.target.describe()}), {video.with_suffix('.json')} and {video.parent / 'board.yaml'}")
        return
    check_new_folder(out, "--out")  # old views would mix with the new ones
    synthesize(out, spec, quiet=quiet or not sys.stderr.isatty())  # per-view progress on a terminal only
    click.echo(f"wrote {views} views, {holdout_views} held-out views, ground_truth.json and board.yaml "
               f"({spec.target.describe()}) to {out}")


@cli.command("board")
@click.option("--out", required=True, type=click.Path(path_type=Path), help="The image to write: .png or .pdf.")
@click.option("--pattern", help="Chessboard inner corners COLSxROWS (default 9x6 without --board).")
@click.option("--square", type=float, default=30.0, show_default=True, help="Square side, mm (the printed size).")
@_target_options
@click.option("--dpi", default=300, show_default=True, type=click.IntRange(72, 1200), help="Print resolution.")
@click.option("--margin", default=0.5, show_default=True, type=click.FloatRange(0.0, 5.0),
              help="White quiet zone around the board, in squares.")
def board_command(out, pattern, square, board, squares, marker, dictionary, dpi, margin) -> None:
    """Draw a chessboard or ChArUco board to print at its true size (and its board file beside it)."""
    from .targets import save_board

    suffix = out.suffix.lower()
    if suffix not in (".png", ".pdf"):
        raise InputError(f"--out {out}: give a .png or .pdf file")
    _check_board_options(board, pattern, square if "--square" in _given_options() else None, squares, marker)
    board_file = out.with_suffix(".yaml")
    check_outputs([("--out", out, suffix[1:]), ("--out", board_file, "yaml")],
                  [Path(board)] if board not in (None, "charuco") else [])
    target = _target(pattern or ("9x6" if board is None else None), square, board, squares, marker, dictionary)
    check_board_file_beside(board_file, target, "--out")
    px_per_square = int(round(target.square / 25.4 * dpi))
    if px_per_square < 8:
        raise InputError(f"--dpi {dpi}: {px_per_square} px per {target.square:g} mm square, too few to print (at least 8)")
    image = board_image(target, px_per_square, margin)  # its size checked before it is drawn
    from io import BytesIO

    from PIL import Image, PngImagePlugin

    buffer = BytesIO()
    if suffix == ".pdf":
        Image.fromarray(image).save(buffer, format="PDF", resolution=float(dpi), creator="uwcalib")
    else:
        info = PngImagePlugin.PngInfo()
        info.add_text("Software", "uwcalib")  # safety.replaceable: a re-run may replace it
        Image.fromarray(image).save(buffer, format="PNG", dpi=(dpi, dpi), pnginfo=info)
    atomic_write(out, buffer.getvalue())
    save_board(board_file, target)
    width_mm, height_mm = (v / dpi * 25.4 for v in image.shape[::-1])
    click.echo(f"wrote {out} ({target.describe()}; {width_mm:.0f} x {height_mm:.0f} mm at {dpi} dpi: print at 100 %) "
               f"and {board_file}")


@cli.command()
@click.option("--iterations", default=500, show_default=True, type=click.IntRange(min=1))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option("--quiet", "-q", is_flag=True)
def demo(iterations, seed, quiet) -> None:
    """Calibrate the embedded synthetic data set with every optimiser; compare with ground truth."""
    from .compare import compare, format_table
    from .synth import default_dataset

    folder = default_dataset(quiet=quiet)
    truth = GroundTruth.of_folder(folder, (9, 6), 30.0, cache_dir=folder / ".uwcalib-cache")
    obs = detect(folder, (9, 6), 30.0, cache_dir=folder / ".uwcalib-cache", quiet=True)
    found = sum(r.status == "found" for r in obs.report)
    click.echo(f"default synthetic set {folder}: {found}/{len(obs.report)} views, {obs.n_points} corners; "
               f"{iterations} iterations, seed {seed}, fitness mean, centred coordinates, tight box")
    click.echo(format_table(compare(obs, iterations=iterations, seed=seed, ground_truth=truth)))


@cli.command("report")
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--out", required=True, type=click.Path(path_type=Path), help="The HTML file to write.")
@_force_option
def report_command(calibration, out, force) -> None:
    """Write the self-contained HTML report of a saved calibration (YAML or JSON from calibrate)."""
    from .report.calibration import report_from_file

    check_outputs([("--out", out, "html")], [calibration])  # never onto the calibration it reads
    _check_trusted(calibration, force)
    report_from_file(calibration, out)
    click.echo(f"wrote {out}")


@cli.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--out", required=True, type=click.Path(path_type=Path), help="The calibration file to write (.yaml/.json).")
@click.option("--n-water", type=float, help="Re-evaluate the housing in water of this index (fresh 1.333, sea 1.34).")
@click.option("--working-distance", type=click.FloatRange(min=0, min_open=True),
              help="Fit the file's OpenCV pinhole approximation at this depth (unit of the square size).")
@_force_option
def convert(calibration, out, n_water, working_distance, force) -> None:
    """A housing calibration in other water, or with its OpenCV pinhole approximation at another
    depth, without recalibrating."""
    from .refraction import converted_record

    if n_water is None and working_distance is None:
        raise InputError("convert: give --n-water and/or --working-distance (nothing to change)")
    _check_working_distance(working_distance)
    check_outputs([("--out", out, "json" if out.suffix.lower() == ".json" else "yaml")], [calibration])
    _check_trusted(calibration, force)
    record = converted_record(calibration, n_water, working_distance)
    atomic_write(out, _render(record, out))
    click.echo(f"{record['converted_from']}\n{record['opencv_approximation']}\nwrote {out}")


@cli.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.argument("images", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Folder for the undistorted images.")
@click.option("--alpha", default=0.0, show_default=True, type=float,
              help="0: crop to valid pixels; 1: keep every source pixel (cv2.getOptimalNewCameraMatrix).")
@click.option("--distance", type=click.FloatRange(min=0, min_open=True),
              help="Behind a port: the scene depth to undistort for (default: the file's working_distance).")
@click.option("--quiet", "-q", is_flag=True)
@_force_option
def undistort(calibration, images, out, alpha, distance, quiet, force) -> None:
    """Undistort images with a calibration file (OpenCV YAML, JSON or ROS camera_info)."""
    from .undistort import undistort_images

    _check_trusted(calibration, force)

    written = undistort_images(calibration, images[0] if len(images) == 1 else list(images), out, alpha, quiet,
                               distance)
    click.echo(f"wrote {len(written)} undistorted image(s) to {out}")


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
    from .uncertainty import load_calibration

    loaded = load_calibration(path)
    if loaded.covariance is None:
        raise InputError(f"{path}: holds neither an uncertainty_covariance nor the corners to compute one "
                         "(calibrate again with this uwcalib)")
    return loaded


@cli.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--distance", "distances", multiple=True,
              help="Distance(s) of the points, the calibration's length unit (that of --square), or inf; several "
                   "allowed (--distance 500 1000 inf). Default: the median distance of the calibration's corners, "
                   "and infinity.")
@click.option("--vs-distance-at", "vs_at", help="U,V: also the uncertainty against distance along this pixel's ray.")
@click.option("--cols", default=48, show_default=True, type=click.IntRange(4, 400), help="Grid columns over the image.")
@click.option("--plot", "plot", type=click.Path(path_type=Path),
              help="Write the heat map (first distance) as PNG; with --vs-distance-at also PLOT-vs-distance.png.")
@click.option("--jackknife", is_flag=True, help="Cross-check: delete-one-view jackknife at the first distance "
                                                "(re-solves once per view; needs the file's corners).")
@_force_option
def uncertainty(calibration, distances, vs_at, cols, plot, jackknife, force) -> None:
    """1-sigma projection uncertainty of a calibration over the image (mrcal's method: the
    covariance at the solution, the poses marginalised, the reference-frame shift included)."""
    from .diagnostics import coverage
    from . import uncertainty as U

    vs_plot = None if plot is None or not vs_at else plot.with_name(plot.stem + "-vs-distance.png")
    check_outputs([("--plot", plot, "png"), ("--plot", vs_plot, "png")], [calibration])
    _check_trusted(calibration, force)
    loaded = _loaded_with_covariance(calibration)
    camera = loaded.camera
    pixel = _pixel(vs_at, camera, "--vs-distance-at") if vs_at else None
    board = None if loaded.obs is None else U.typical_distance(loaded.obs, loaded.rvecs, loaded.tvecs)
    values = _distances(distances) if distances else [*([board] if board is not None else []), float("inf")]
    empty = coverage(loaded.obs)["empty_cells"] if loaded.obs is not None else []
    click.echo(f"{calibration}: model {camera.model.name}, covariance {loaded.source}, corner noise sigma "
               f"{loaded.sigma_px:.3g} px" + ("" if board is None else f", median corner distance {board:.4g}"))
    if loaded.undetermined:
        click.echo(U.undetermined_note(loaded.undetermined))
    grids = [U.uncertainty_map(camera, loaded.covariance, d, cols) for d in values]
    for grid in grids:
        click.echo(U.format_map(grid, empty_cells=empty))
    if pixel is not None:
        reference = board if board is not None else 1.0
        curve = np.geomspace(0.1 * reference, 100 * reference, 40)
        sigma = U.uncertainty_vs_distance(camera, loaded.covariance, pixel, curve)
        at_inf = U.uncertainty_vs_distance(camera, loaded.covariance, pixel, [np.inf])[0]
        click.echo(f"1-sigma (worst direction, px) along the ray of pixel ({pixel[0]:g}, {pixel[1]:g}):")
        for d, s in list(zip(curve, sigma))[::4]:
            click.echo(f"  distance {d:10.4g}: {s:.3g} px")
        click.echo(f"  infinity        : {at_inf:.3g} px")
    if jackknife:
        if loaded.obs is None:
            raise InputError(f"--jackknife: {calibration} holds no corners to re-solve")
        uu, vv = np.meshgrid(*U.image_grid(camera.image_size, 12))
        pixels = np.column_stack([uu.ravel(), vv.ravel()])
        jk = U.worst_direction_stdev(U.jackknife_projection(loaded.obs, camera, loaded.rvecs, loaded.tvecs, pixels,
                                                            values[0]))
        predicted = U.worst_direction_stdev(U.projection_covariance(camera, loaded.covariance, pixels, values[0]))
        ratio = jk / predicted
        click.echo(f"jackknife over {loaded.obs.n_views} views at {values[0]:.4g}, {len(pixels)} pixels: jackknife / "
                   f"predicted 1-sigma median {np.nanmedian(ratio):.3g}, range {np.nanmin(ratio):.3g}-{np.nanmax(ratio):.3g}")
    if plot is not None:
        from .report.quality import save_figure, uncertainty_map_figure, vs_distance_figure

        corners = None if loaded.obs is None else np.concatenate(loaded.obs.image_points)
        save_figure(uncertainty_map_figure(grids[0], camera.image_size, corners, empty), plot)
        click.echo(f"wrote {plot}")
        if vs_plot is not None:
            save_figure(vs_distance_figure(curve, {f"pixel ({pixel[0]:g}, {pixel[1]:g})": sigma}, board), vs_plot)
            click.echo(f"wrote {vs_plot}")


@cli.command("compare")
@click.argument("first", type=click.Path(path_type=Path))
@click.argument("second", type=click.Path(path_type=Path))
@click.option("--distance", "distances", multiple=True,
              help="Distance(s), the calibrations' length unit, or inf (default: inf); several allowed.")
@click.option("--cols", default=48, show_default=True, type=click.IntRange(4, 400), help="Grid columns over the image.")
@click.option("--plot", "plot", type=click.Path(path_type=Path), help="Write the difference maps as PNG.")
@_force_option
def compare_command(first, second, distances, cols, plot, force) -> None:
    """Projection difference of two calibrations of one camera (mrcal's projection_diff: the best-fit
    rotation removed), set against their combined 1-sigma uncertainty when both carry it."""
    from .difference import format_difference, projection_difference
    from .uncertainty import load_calibration

    check_outputs([("--plot", plot, "png")], [first, second])
    _check_trusted(first, force)
    _check_trusted(second, force)
    a, b = load_calibration(first), load_calibration(second)
    values = _distances(distances) if distances else [float("inf")]
    result = projection_difference(a.camera, b.camera, values, a.covariance, b.covariance, cols)
    click.echo(f"A {first} ({a.camera.model.name}), B {second} ({b.camera.model.name}); |dq|: A's pixels carried to B")
    click.echo(format_difference(result))
    if plot is not None:
        from .report.quality import difference_figure, save_figure

        save_figure(difference_figure(result, a.camera.image_size, (Path(first).stem, Path(second).stem)), plot)
        click.echo(f"wrote {plot}")


@cli.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--top", default=3, show_default=True, type=click.IntRange(1, 24), help="How many suggestions.")
@click.option("--distance", "distance", help="Where the uncertainty is scored, the calibration's length unit, or inf "
                                            "(default: inf).")
@click.option("--plot", "plot", type=click.Path(path_type=Path), help="Write the suggestions drawn on the image as PNG.")
@_force_option
def advise(calibration, top, distance, plot, force) -> None:
    """Which board placements (image region, distance, tilt) would lower the worst projection
    uncertainty most, from the calibration's own views."""
    from .advise import advise as run_advise, format_advice
    from .uncertainty import load_calibration

    check_outputs([("--plot", plot, "png")], [calibration])
    _check_trusted(calibration, force)
    loaded = load_calibration(calibration)
    if loaded.obs is None:
        raise InputError(f"{calibration}: holds no corners and poses (calibrate again with this uwcalib)")
    score_at = _distances([distance])[0] if distance is not None else None
    advice = run_advise(loaded.obs, loaded.camera, loaded.rvecs, loaded.tvecs, score_at, top,
                        sqrt_weight=loaded.sqrt_weight)
    click.echo(format_advice(advice))
    if plot is not None:
        from .report.quality import advice_figure, save_figure

        save_figure(advice_figure(advice, loaded.camera.image_size, np.concatenate(loaded.obs.image_points)), plot)
        click.echo(f"wrote {plot}")


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_MULTI_VALUE = {"--iterations": str.isdigit, "--optimizers": lambda t: t in ALGORITHMS, "--distance": _is_number}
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
        click.echo(f"uwcalib: error: {exc}", err=True)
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


def _entry() -> None:  # console script
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
