"""``uwcalib rig``, ``measure``, ``rig-check``: stereo and multi-camera rigs (:mod:`uwcalib.rig`)."""

from __future__ import annotations

from pathlib import Path

import click

from ..core.errors import InputError
from ..core.safety import check_outputs
from ..core.targets import check_square, parse_pattern
from ..detection.frames import DEFAULT_MAX_FRAMES
from ..detection.images import DETECTORS
from ._shared import (_check_board_options, _check_square_limit, _force_option, _target, _target_options, cli,
                      trusted_rig)


@cli.command("rig")
@click.argument("cameras", nargs=-1, required=True)
@click.option("--pattern", help="Chessboard inner corners COLSxROWS (default 9x6).")
@click.option("--square", type=float, help="Square side (the unit of the rig's translations); a board file gives its own.")
@_target_options
@click.option("--model", "models", multiple=True,
              help="Lens model of every camera (opencv5, opencv8, kb4, ds, auto), or per camera NAME=MODEL (repeatable).")
@click.option("--housing", "housings", multiple=True,
              help="A port around every camera's lens (flat, dome), or per camera NAME=flat (repeatable).")
@click.option("--port", multiple=True, help="The port's known geometry NAME=VALUE (repeatable; e.g. port_distance=20 "
              "glass_thickness=8 n_glass=1.49 n_water=1.333; lengths in the unit of --square).")
@click.option("--detector", default="auto", show_default=True, type=click.Choice(DETECTORS))
@click.option("--output", "--out", "output", default="rig.yaml", show_default=True, type=click.Path(path_type=Path), help="OpenCV YAML file.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Also write the rig as JSON.")
@click.option("--ros", "ros_dir", type=click.Path(path_type=Path),
              help="Also a ROS stereo pair: FOLDER/NAME.yaml camera_info files, rectified (two pinhole cameras).")
@click.option("--kalibr", "kalibr_path", type=click.Path(path_type=Path),
              help="Also a Kalibr camchain (kb4 and ds cameras, opencv5 ones whose k3 is 0: Kalibr's radtan has "
                   "none; translations in metres).")
@click.option("--square-unit", default="mm", show_default=True, type=click.Choice(["mm", "cm", "m"]),
              help="The unit of --square, for the camchain's metres.")
@click.option("--report", "report_path", type=click.Path(path_type=Path),
              help="Also write a self-contained HTML report of the rig.")
@click.option("--offset", "offsets", multiple=True,
              help="Videos: NAME=SECONDS, where camera NAME's video clock stands on the first camera's "
                   "(t_first = t_NAME + SECONDS: +0.2 if NAME started 0.2 s after the first; repeatable). A camera "
                   "without one has its offset estimated from the board's motion, reported with its 1-sigma.")
@click.option("--max-frames", type=int,
              help=f"Videos: at most this many captures (default {DEFAULT_MAX_FRAMES}), chosen as calibrate chooses "
                   "a video's frames.")
@click.option("--interpolate", is_flag=True,
              help="Videos: each camera's corners interpolated to the first camera's frame time between its two "
                   "nearest frames, instead of its nearest frame whole (up to half a frame apart).")
@click.option("--no-cache", is_flag=True, help="Detect again instead of reading the corner cache.")
@click.option("--force", is_flag=True, help="Write a rig whose verdict is not ok (recorded as not trusted).")
@click.option("--quiet", "-q", is_flag=True, help="No detection report on stderr.")
def rig_command(cameras, pattern, square, board, squares, marker, dictionary, models, housings, port, detector, output,
                json_path, ros_dir, kalibr_path, square_unit, report_path, offsets, max_frames, interpolate, no_cache,
                force, quiet) -> None:
    """Calibrate a stereo or multi-camera rig: NAME=FOLDER per camera (the first the reference),
    images paired by the number in their file names (or by order when the counts match); or
    NAME=VIDEO per camera, frames paired by time (--offset, or the offsets estimated from the
    board's motion), captures seen by some cameras only kept as their evidence. A
    rig_ground_truth.json beside the camera folders or videos (synth --rig) scores the rig against it."""
    from ..rig.command import RigNotTrusted, RigOutputs, rig_from_folders
    from ..rig.video_pairing import VideoSync

    target = None
    _check_board_options(board, pattern, square, squares, marker)
    if board is not None:  # ChArUco or a board file: partial views kept
        target = _target(pattern, square, board, squares, marker, dictionary)
        if board != "charuco":
            check_outputs([("--output", output), ("--json", json_path), ("--report", report_path)], [Path(board)])
    elif square is None:
        raise InputError("--square is needed (the side of a square, the unit of the rig's translations)")
    else:
        square = _check_square_limit(check_square(square, "--square"))
    outputs = RigOutputs(output, json_path, ros_dir, kalibr_path, report_path, square_unit, force)
    videos = None
    if offsets or max_frames is not None or interpolate:
        videos = VideoSync(offsets=list(offsets), max_frames=DEFAULT_MAX_FRAMES if max_frames is None else max_frames,
                           interpolate=interpolate)
    try:
        rig, how, replaced, scored = rig_from_folders(
            cameras, pattern or "9x6", square, models, detector, outputs, quiet=quiet,
            cache_dir=None if no_cache else output.parent / ".uwcalib-cache", housings=housings, port=port,
            board=target, videos=videos)
    except RigNotTrusted as refused:  # what was refused, then why
        click.echo(f"{refused.how}\n{refused.rig.summary()}" + (f"\n{refused.scored}" if refused.scored else ""))
        raise
    if not rig.verdict.ok:
        click.echo("uwcalib: warning: the rig is not trusted (--force): written with its verdict; measure and "
                   "rig-check refuse it without --force", err=True)
    others = [str(p) for p in (json_path, kalibr_path, report_path) if p] + (
        [f"{ros_dir}/{{{','.join(rig.names)}}}.yaml"] if ros_dir else [])
    click.echo(f"{how}\n{rig.summary()}" + (f"\n{scored}" if scored else "") + f"\nwrote {output}"
               + "".join(f" and {p}" for p in others) + "".join(f"\n{note}" for note in replaced))


@cli.command("measure")
@click.argument("rig_file", type=click.Path(path_type=Path))
@click.option("--pairs", required=True, type=click.Path(path_type=Path),
              help="CSV: NAME_x1,NAME_y1,NAME_x2,NAME_y2 per camera (the ends' pixels), optional label.")
@_force_option
def measure_command(rig_file, pairs, force) -> None:
    """Lengths between point pairs seen by a rig's cameras, with their 1-sigma (the rig's
    calibration covariance and pixel noise), in the unit of the rig's --square. RIG_FILE: a rig
    file, a Kalibr camchain (mm) or a folder of a ROS stereo pair (rig --ros)."""
    from ..rig.measure import format_rows, measure_pairs

    click.echo(format_rows(measure_pairs(trusted_rig(rig_file, force), pairs)))


@cli.command("rig-check")
@click.argument("rig_file", type=click.Path(path_type=Path))
@click.argument("cameras", nargs=-1, required=True)
@click.option("--pattern", help="Chessboard inner corners COLSxROWS (default 9x6).")
@click.option("--square", type=float, help="Square side (the unit of the rig); a board file gives its own.")
@_target_options
@click.option("--detector", default="auto", show_default=True, type=click.Choice(DETECTORS))
@click.option("--plot", "plot_path", type=click.Path(path_type=Path), help="Also draw error against range (PNG).")
@click.option("--quiet", "-q", is_flag=True, help="No detection report on stderr.")
@_force_option
def rig_check_command(rig_file, cameras, pattern, square, board, squares, marker, dictionary, detector, plot_path,
                      quiet, force) -> None:
    """The board's known lengths re-measured by a rig in captures not used to calibrate it
    (NAME=FOLDER per camera, or two folders for the rig's two cameras): error in % against distance.
    RIG_FILE: a rig file, a Kalibr camchain (mm) or a folder of a ROS stereo pair (rig --ros). A
    ChArUco board (--board) is measured on the corners two cameras both saw, partial views too."""
    from ..rig.check import format_rows, plot_rows, rig_check
    from ..rig.command import parse_assignments

    target = None
    _check_board_options(board, pattern, square, squares, marker)
    if board is not None:
        target = _target(pattern, square, board, squares, marker, dictionary)
    elif square is None:
        raise InputError("--square is needed (the side of a square, the unit of the rig)")
    else:
        square = _check_square_limit(check_square(square, "--square"))
    check_outputs([("--plot", plot_path, "png")], [rig_file] + ([Path(board)] if board not in (None, "charuco") else []))
    rig = trusted_rig(rig_file, force)
    if all("=" not in c for c in cameras) and len(cameras) == len(rig.names):
        cameras = [f"{n}={c}" for n, c in zip(rig.names, cameras)]
    rows, how = rig_check(rig, parse_assignments(cameras, "camera"), parse_pattern(pattern or "9x6"),
                          square if target is None else 1.0, detector=detector, quiet=quiet, board=target)
    if plot_path:
        plot_rows(rows, plot_path)
    click.echo(f"{how}\n{format_rows(rows)}" + (f"\nwrote {plot_path}" if plot_path else ""))
