"""``uwcalib calibrate``."""

from __future__ import annotations

from pathlib import Path

import click

from ..calib.pipeline import DEFAULT_COORDINATES, OPTIMIZERS, calibrate as run_calibration
from ..calib.result import calibration_summary
from ..core.safety import check_new_folder, check_outputs
from ..calib.verdict import verdict_of
from ..detection.images import DETECTORS
from ..detection.observe import detect
from ..detection.frames import DEFAULT_MAX_FRAMES
from ..core.errors import InputError
from ..models import MODEL_NAMES
from ..calib.objective import METRICS
from ..calib.search_space import COORDINATES
from ._shared import (_check_board_options, _check_working_distance, _ground_truth, _port_options, _progress_callback,
                      _given_options, _read_bounds, _render, _staged_folder, _target, _target_options, cli, sectioned)

#: ``calibrate --help``: the options a first calibration needs first
HELP_SECTIONS = {
    "Basic options": ("pattern", "square", "output", "json_path", "model", "quiet", "force", "help"),
    "Targets (ChArUco, board files)": ("board", "squares", "marker", "dictionary", "detector"),
    "Outputs": ("report_path", "ros_path", "no_cache"),
    "Search (the metaheuristic)": ("optimizer", "iterations", "max_evaluations", "population", "seed", "metric",
                                   "bounds", "coordinates", "random_start"),
    "Refinement and robustness": ("refine", "objective_name", "init", "fix", "loss", "loss_scale", "weights",
                                  "reject_outliers", "drop_flagged", "validate"),
    "Housings (flat and dome ports)": ("housing", "port_distance", "glass_thickness", "port_tilt", "dome_radii",
                                       "dome_centre", "n_glass", "n_water", "free_port", "air_images", "jackknife",
                                       "working_distance"),
    "Video": ("max_frames", "every", "start", "stop", "save_frames"),
}


@cli.command(cls=sectioned(HELP_SECTIONS))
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
@click.option("--bounds", default="tight", show_default=True, help="The search box: tight (around OpenCV's start), fov (from the image size and a field-of-view "
                   "range: no start needed, the default with --init none), paper (the paper's, opencv5), or a JSON "
                   "file {lb: [D], ub: [D]} in the model's parameter order.")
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
@click.option("--output", "--out", "output", default="calib.yaml", show_default=True, type=click.Path(path_type=Path), help="OpenCV YAML file.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Also write the calibration as JSON.")
@click.option("--ros", "ros_path", type=click.Path(path_type=Path), help="Also write a ROS camera_info YAML (ost.yaml layout).")
@click.option("--validate", help="Held-out error by cross-validation: kfold:K or loo.")
@click.option("--drop-flagged", is_flag=True, help="Calibrate again without the flagged views and report the change.")
@click.option("--report", "report_path", type=click.Path(path_type=Path), help="Also write a self-contained HTML report.")
@click.option("--no-cache", is_flag=True, help="Detect again instead of reading the corner cache.")
@click.option("--force", is_flag=True, help="Write the calibration even when its verdict is not ok (recorded in the file).")
@click.option("--quiet", "-q", is_flag=True,
              help="One line (the files written, the rms, the verdict) instead of the summary; no progress or "
                   "detection report.")
def calibrate(images, pattern, square, board, squares, marker, dictionary, max_frames, every, start, stop,
              save_frames, optimizer, iterations, max_evaluations, population, seed, metric,
              housing, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass, n_water, free_port,
              air_images, jackknife, working_distance, bounds, coordinates, random_start, model, fix, objective_name,
              init, refine, loss, loss_scale, weights,
              reject_outliers, detector, output, json_path, ros_path, validate, drop_flagged, report_path, no_cache, force,
              quiet) -> None:
    """Calibrate from pictures of a chessboard or ChArUco board (IMAGES: a folder, image files or a video)."""
    from ..detection.images import list_images
    from ..detection.frames import FrameOptions, Video
    from ..detection.images import is_video

    _check_board_options(board, pattern, square, squares, marker)
    target = _target(pattern, square, board, squares, marker, dictionary)
    if validate is not None and validate != "loo" and not validate.startswith("kfold:"):
        raise InputError(f"--validate {validate!r}: give loo or kfold:K")
    if ros_path is not None and model == "ds":  # before the work, not after it
        raise InputError("--ros: ROS camera_info has no double-sphere model (use --model opencv5, opencv8 or kb4)")
    if ros_path is not None and model == "auto":
        from ..calib.config import CalibrationConfig
        from ..models import get_model

        without = [m for m in CalibrationConfig().auto_models if get_model(m).ros is None]
        if without:  # the choice might fall on it, after the whole run
            raise InputError(f"--ros: --model auto may choose {', '.join(without)}, which ROS camera_info has no model "
                             "for; give --model (opencv5, opencv8 or kb4) with --ros, or drop --ros")
    if ros_path is not None and housing is not None:
        raise InputError("--ros: ROS camera_info has no refractive port model (the YAML's camera_matrix and "
                         "distortion_coefficients hold an OpenCV pinhole approximation)")
    if optimizer == "zhang":  # OpenCV's calibration alone: the search's options would be ignored silently
        ignored = sorted(_given_options() & {"--iterations", "--population", "--seed", "--bounds", "--random-start",
                                             "--refine", "--max-evaluations", "--coordinates", "--metric",
                                             "--objective-name"})
        if ignored:
            shown = {"--refine": "--refine/--no-refine", "--objective-name": "--objective"}.get(ignored[0], ignored[0])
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
    port = _port_options(housing, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass,
                         n_water)
    _check_working_distance(working_distance)
    if (free_port or air_images is not None or jackknife or working_distance) and housing is None:
        raise InputError("--free, --air, --jackknife and --working-distance need --housing flat or dome")
    free_names = tuple(n.strip() for n in free_port.split(",") if n.strip()) if free_port else ()
    if housing is not None:  # the housing's options checked before the detection's work
        from ..calib.config import CalibrationConfig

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
    # the ground truth beside the images (or the video) read before the detection's work: a broken
    # file is named at once, not after every image is detected (it is only read here; its held-out
    # views are detected when scored)
    truth = (_ground_truth(source, target, detector, cache_dir, video=True) if video else
             _ground_truth(None if isinstance(source, list) else source, target, detector, cache_dir))
    with _staged_folder(save_frames, "the chosen frames, frames.csv and board.yaml") as staging:
        obs = detect(source, board=target, detector=detector, cache_dir=cache_dir, quiet=quiet,
                     board_check="record" if force else "raise", frames=frames, save_frames=staging)
        if obs.n_views < 3 and detector != "auto":  # name the detector chosen, and the one that tries both
            raise InputError(f"{source}: the {detector} detector found the board in {obs.n_views} of {len(obs.report)} "
                             "image(s); calibration needs at least 3 (--detector auto tries the classic and the SB "
                             "detectors)")
        air = None
        if air_images is not None:
            air = detect(air_images, board=target, detector=detector, cache_dir=cache_dir, quiet=quiet,
                         board_check="record" if force else "raise")
        housing_options = {} if housing is None else {
            "housing": housing, "port": port, "air": air, "jackknife": jackknife, "free": free_names}
        result = run_calibration(
            obs, optimizer=optimizer, iterations=iterations, population=population, seed=seed, metric=metric,
            bounds=bounds, max_evaluations=max_evaluations, coordinates=coordinates,
            include_start=not random_start, callback=_progress_callback(iterations, quiet), ground_truth=truth,
            progress=None if quiet else (lambda line: click.echo(line, err=True)),
            model=model, fix=tuple(n.strip() for n in fix.split(",") if n.strip()) if fix else (),
            objective=objective_name, init=init, refine=refine, loss=loss, loss_scale=loss_scale, weights=weights,
            reject_outliers=reject_outliers, validate=validate, drop_flagged=drop_flagged, **housing_options,
        )
        verdict = verdict_of(result)
        if not quiet:
            click.echo(calibration_summary(result, obs))  # a refused calibration's too: what was refused
        if not verdict.ok and not force:
            raise InputError(f"calibration not trusted, nothing written: {verdict} (--force writes it anyway)")
        if not quiet:
            click.echo(f"verdict: {verdict}")
        # every output rendered first, then written: a failure while rendering writes nothing
        from ..outputs.calibfile import result_record, ros_camera_info

        record = result_record(result, working_distance)  # the verdict included
        contents = [(output, _render(record, output))]
        if json_path is not None:
            contents.append((json_path, _render(record, json_path, "json")))
        if ros_path is not None:
            contents.append((ros_path, ros_camera_info(result)))
        if report_path is not None:
            from ..outputs.html_report import calibration_report_html

            used = obs.subset([obs.names.index(n) for n in result.view_names]) if result.dropped_views else obs
            contents.append((report_path, calibration_report_html(result, used)))
        from ..core.safety import write_files

        replaced = write_files(contents)  # all or none, each replacing only a file uwcalib wrote
        if quiet:  # one line: what was written, how good, whether to trust it
            click.echo(f"wrote {', '.join(str(path) for path, _ in contents)} ({result.model}, rms {result.rms:.6g} px, "
                       f"verdict: {verdict})" + "".join(f"; {note}" for note in replaced))
        else:
            click.echo("\n".join([f"wrote {path}" for path, _ in contents] + replaced))
