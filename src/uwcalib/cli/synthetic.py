"""``uwcalib synth`` (a synthetic set or video with ground truth) and ``uwcalib board`` (a board to print)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click
import numpy as np

from ..core.safety import check_new_folder, check_outputs
from ..core.targets import check_square, parse_pattern
from ..core.page import PRINTER_MARGIN
from ..core.targets import DICTIONARIES
from ..core.errors import InputError
from ..models import MODEL_NAMES
from ..models.housing import DEFAULTS as _PORT  # the port's defaults: one for synth and calibrate
from ._shared import (_check_board_options, _check_trusted, _given_options, _numbers, _parse_size, _target, _target_options,
                      check_board_file_beside, cli)


#: the models synth renders (auto chooses among calibrations, it is no lens)
_RENDERED_MODELS = tuple(m for m in MODEL_NAMES if m != "auto")


def _names(cameras: int) -> list[str]:
    from ..synth.rendered_rig import camera_names

    return camera_names(cameras)


def _model_option(models, rig: bool, cameras: int):
    """--model: one model (a single camera), or with --rig one for all or {name: model}."""
    from ..rig.command import parse_per_camera

    if rig:
        return parse_per_camera(models, _names(cameras), "--model", "opencv5")
    if len(models) > 1 or any("=" in m for m in models):
        raise InputError(f"--model {models[-1]}: one model for a single camera (NAME=MODEL is for --rig)")
    model = models[0] if models else "opencv5"
    if model not in _RENDERED_MODELS:
        raise InputError(f"--model {model!r}: choose one of {', '.join(_RENDERED_MODELS)}")
    return model


def _models_of(model, cameras: int) -> list[str]:
    """The model of every camera rendered (--model's value: one model, or {name: model} of a rig)."""
    return [model] if isinstance(model, str) else [model.get(n, "opencv5") for n in _names(cameras)]


def _synth_rig(out, spec, cameras: int, baseline: float, converge: float, model, quiet: bool) -> None:
    """synth --rig: the rig rendered into OUT (checked new or empty)."""
    from ..synth.rendered_rig import RigSpec, synthesize_rig

    rig = RigSpec(cameras=cameras, baseline=baseline, converge=converge, model=model)
    truth = synthesize_rig(out, spec, rig, quiet=quiet or not sys.stderr.isatty())
    whole = sum(len(c["seen_by"]) == cameras for c in truth["captures"])
    click.echo(f"wrote a rig of {cameras} cameras to {out}: {', '.join(f'{n}/' for n in truth['names'])} "
               f"({spec.views} captures each, {whole} whole in every camera's image; {spec.target.describe()}), "
               "ground_truth.json in each, board.yaml and rig_ground_truth.json")


def _synth_rig_video(folder, spec, rig_options, timing, offsets, quiet: bool) -> None:
    """synth --rig --video FOLDER: one video per camera, their clocks offset (checked new or empty)."""
    from ..synth.rendered_rig import RigSpec
    from ..synth.video_rig import synthesize_video_rig

    cameras, baseline, converge, model = rig_options
    check_new_folder(folder, "--video", create_parents=True)
    rig = RigSpec(cameras=cameras, baseline=baseline, converge=converge, model=model)
    truth = synthesize_video_rig(folder, spec, rig, timing[0], timing[1], list(offsets),
                                 quiet=quiet or not sys.stderr.isatty())
    clocks = ", ".join(f"{n} {v:+g} s" for n, v in truth["offsets_s"].items())
    click.echo(f"wrote a rig of {cameras} cameras' videos to {folder}: {', '.join(f'{n}.mp4' for n in truth['names'])} "
               f"({spec.image_size[0]}x{spec.image_size[1]}, {timing[1]:g} fps, {spec.target.describe()}; clocks "
               f"t_first = t_cam + offset: {clocks}), NAME.json each, board.yaml and rig_ground_truth.json")


@cli.command()
@click.option("--out", "--output", "out", type=click.Path(path_type=Path), help="Folder to write (created); not with --video.")
@click.option("--video", "video", type=click.Path(path_type=Path),
              help="Render a video instead (.mp4/.avi): a hand-held board, motion blur; VIDEO.json beside it. With "
                   "--rig a folder: VIDEO/NAME.mp4 per camera, the board kept moving, clocks set by --offset.")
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
@click.option("--model", "model", multiple=True,
              help=f"Lens model of the rendered camera: {', '.join(_RENDERED_MODELS)} (default opencv5; not with --camera, "
                   "whose model is used); with --rig one for every camera or NAME=MODEL per camera (repeatable).")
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
@click.option("--rig", "rig", is_flag=True,
              help="Render a rig instead: OUT/left, OUT/right, OUT/cam2 ... (one folder per camera, --views captures "
                   "numbered alike, about half whole in every camera) and OUT/rig_ground_truth.json.")
@click.option("--cameras", default=2, show_default=True, type=click.IntRange(2, 8), help="With --rig: how many cameras.")
@click.option("--baseline", default=300.0, show_default=True, type=float,
              help="With --rig: the distance between neighbouring cameras, mm (in a row along x).")
@click.option("--converge", default=4.6, show_default=True, type=float,
              help="With --rig: the angle between neighbouring cameras' axes, degrees (each turned towards the first).")
@click.option("--offset", "offset", multiple=True,
              help="With --rig --video: NAME=SECONDS, camera NAME's clock on the first's (t_first = t_NAME + SECONDS: "
                   "it starts recording SECONDS after the first; repeatable; default 0).")
@click.option("--force", is_flag=True, help="With --camera: a calibration recorded as not trusted (calibrate --force).")
@click.option("--quiet", "-q", is_flag=True)
def synth(out, video, duration, fps, seed, views, holdout_views, size, pattern, square, camera_file, model, fov, water,
          port, port_distance, glass_thickness, port_tilt, dome_radii, dome_centre, n_glass, n_water, board, marker,
          dictionary, occlusion, rig, cameras, baseline, converge, offset, force, quiet) -> None:
    """Render calibration images of a known camera (or with --rig a rig of cameras), with
    ground_truth.json and board.yaml."""
    from ..outputs.calibfile import load
    from ..synth import DomePort, FlatPort, SynthSpec, synthesize

    image_size = _parse_size(size)
    params = None
    given = _given_options()
    port_options = {"flat": ("--port-distance", "--glass-thickness", "--port-tilt"), "dome": ("--dome-radii", "--dome-centre")}
    for names, used, why in ((("--size", "--model", "--fov"), camera_file is not None, "--camera (the file gives the camera)"),
                             (("--views", "--holdout-views"), video is not None, "--video (it has --duration and --fps)"),
                             (("--duration", "--fps"), video is None, "--out (still images: --views)"),
                             (("--cameras", "--baseline", "--converge"), not rig, "a single camera (they describe --rig)"),
                             (("--force",), camera_file is None, "no --camera (it forces a camera file's use)"),
                             (("--holdout-views",), rig,
                              "--rig (captures of every camera in OUT/NAME; each camera its model's default)"),
                             (("--offset",), not (rig and video is not None),
                              "anything but --rig --video (it sets the clocks of a rig's videos)"),
                             (("--marker", "--dictionary"), board != "charuco", "a chessboard (--board charuco has markers)"),
                             (("--n-glass", "--n-water", *port_options["flat"], *port_options["dome"]), port == "none",
                              "--port none (no port: the water's index does not refract the image)"),
                             (port_options["dome"], port == "flat", "--port flat (those are the dome's)"),
                             (port_options["flat"], port == "dome", "--port dome (those are the flat port's)")):
        ignored = [name for name in names if name in given] if used else []
        if ignored:
            raise InputError(f"{ignored[0]}: not used with {why}")
    if rig and camera_file is not None:
        raise InputError("--camera: not used with --rig (each camera of a rig is its model's default)")
    model = _model_option(model, rig, cameras)
    if camera_file is not None:
        _check_trusted(camera_file, force)  # a camera calibrate refused is not the truth of a data set either
        record = load(camera_file)
        model, params = record["camera_model"], tuple(record["params"])
        if record.get("image_width") and record.get("image_height"):
            image_size = (int(record["image_width"]), int(record["image_height"]))
        if "+" in model and port != "none":
            raise InputError(f"--port: {camera_file} is already a camera behind a port ({model})")
    elif fov is not None and fov >= 170 and {"opencv5", "opencv8"} & set(_models_of(model, cameras)):
        raise InputError(f"--fov {fov:g}: a pinhole model cannot see 170 degrees or more; use --model kb4 or ds")
    flat = None
    if port != "none":
        from ..models.housing import MAX_REFRACTIVE_INDEX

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
                     model=model if isinstance(model, str) else "opencv5", fov=fov, params=params, board=board,
                     marker=marker, dictionary=dictionary,
                     occlusion=occlusion)
    spec.target  # a bad board fails before any rendering
    if (out is None) == (video is None):
        raise InputError("synth: give --out DIR (still images) or --video FILE (a video), one of them")
    if video is not None and rig:
        _synth_rig_video(video, spec, (cameras, baseline, converge, model), (duration, fps), offset, quiet)
        return
    if video is not None:
        from ..synth.video import synthesize_video

        check_outputs([("--video", video, "video"), ("--video", video.with_suffix(".json"), "json"),
                       ("--video", video.parent / "board.yaml", "yaml")], [] if camera_file is None else [camera_file])
        check_board_file_beside(video.parent / "board.yaml", spec.target, "--video")
        truth = synthesize_video(video, spec, duration, fps, quiet=quiet or not sys.stderr.isatty())
        click.echo(f"wrote {video} ({len(truth['frames'])} frames, {spec.image_size[0]}x{spec.image_size[1]}, "
                   f"{spec.target.describe()}), {video.with_suffix('.json')} and {video.parent / 'board.yaml'}")
        return
    check_new_folder(out, "--out", create_parents=True)  # old views would mix with the new ones
    if rig:
        _synth_rig(out, spec, cameras, baseline, converge, model, quiet)
        return
    synthesize(out, spec, quiet=quiet or not sys.stderr.isatty())  # per-view progress on a terminal only
    click.echo(f"wrote {views} views, {holdout_views} held-out views, ground_truth.json and board.yaml "
               f"({spec.target.describe()}) to {out}")


@cli.command("board")
@click.option("--out", "--output", "out", required=True, type=click.Path(path_type=Path), help="The image to write: .png or .pdf.")
@click.option("--pattern", help="Chessboard inner corners COLSxROWS (default 9x6 without --board).")
@click.option("--square", type=float, default=20.0, show_default=True, help="Square side, mm (the printed size).")
@_target_options
@click.option("--paper", default="a4", show_default=True, type=click.Choice(("a4", "letter", "none")),
              help="The page: the paper's size (portrait or landscape, whichever fits; a scale bar below the board), "
                   "or none (the page is the board).")
@click.option("--dpi", default=300, show_default=True, type=click.IntRange(72, 1200), help="Print resolution.")
@click.option("--margin", default=0.5, show_default=True, type=click.FloatRange(0.0, 5.0),
              help="White quiet zone around the board, in squares.")
def board_command(out, pattern, square, board, squares, marker, dictionary, paper, dpi, margin) -> None:
    """Draw a chessboard or ChArUco board to print at its true size (and its board file beside it)."""
    from ..core.page import BoardTooLarge, board_page, page_bytes, paper_named, square_pixels
    from ..core.safety import write_files
    from ..core.targets import board_file_text

    suffix = out.suffix.lower()
    if suffix not in (".png", ".pdf"):
        raise InputError(f"--out {out}: give a .png or .pdf file")
    _check_board_options(board, pattern, square if "--square" in _given_options() else None, squares, marker)
    board_file = out.with_suffix(".yaml")
    check_outputs([("--out", out, suffix[1:]), ("--out", board_file, "yaml")],
                  [Path(board)] if board not in (None, "charuco") else [])
    target = _target(pattern or ("9x6" if board is None else None), square, board, squares, marker, dictionary)
    check_board_file_beside(board_file, target, "--out")
    px_per_square = square_pixels(target.square, dpi)
    if px_per_square < 8:
        raise InputError(f"--dpi {dpi}: {px_per_square} px per {target.square:g} mm square, too few to print (at least 8)")
    try:
        page = board_page(target, paper_named(paper), dpi, margin)  # its size checked before it is drawn
    except BoardTooLarge as exc:
        raise InputError(_too_large(exc, board)) from None
    write_files([(out, page_bytes(page, suffix[1:])), (board_file, board_file_text(target))], "--out")
    click.echo(f"wrote {out} ({target.describe()}; {page.describe()}; squares {page.square_mm:.2f} mm = "
               f"{page.square_px} px at {page.dpi:.2f} dpi: print at 100 %, not fit to page) and {board_file}")


def _too_large(exc, board) -> str:
    """A board too large for its paper, said with the options that made it and those that fix it."""
    target, from_file = exc.target, board not in (None, "chessboard", "charuco")
    size = "x".join(map(str, target.squares if board == "charuco" else target.inner_corners))
    given = (f"--board {board}" if from_file else
             f"{'--squares' if board == 'charuco' else '--pattern'} {size} --square {target.square:g}")
    width, height = exc.size_mm
    if not exc.largest_square:
        fix = "use fewer squares, or --paper none"
    elif board == "charuco":
        marker = math.floor(target.marker * exc.largest_square / target.square)
        fix = f"use --square {exc.largest_square} --marker {marker} or smaller, or --paper none"
    else:
        fix = (f"use a board file with a square of {exc.largest_square} or smaller, or --paper none" if from_file
               else f"use --square {exc.largest_square} or smaller, or --paper none")
    return (f"{given}: the board is {width:.0f} x {height:.0f} mm with its quiet zone, larger than "
            f"{exc.paper.describe()} less {PRINTER_MARGIN:g} mm margins and the scale bar; {fix}")
