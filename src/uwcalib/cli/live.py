"""``uwcalib live``: the live calibration page over a camera, a video file or a stream."""

from __future__ import annotations

from pathlib import Path

import click

from ..calib.pipeline import OPTIMIZERS
from ..core.errors import InputError
from ..models import MODEL_NAMES
from ._shared import _check_board_options, _target, _target_options, cli


@cli.command()
@click.argument("source")
@click.option("--pattern", help="Chessboard inner corners COLSxROWS, e.g. 9x6.")
@click.option("--square", type=float, help="Square side (the unit of translations).")
@_target_options
@click.option("--model", default="opencv5", show_default=True, type=click.Choice(MODEL_NAMES),
              help="Lens model of the calibration (the live quick one: OpenCV's, opencv5 where OpenCV has no such model).")
@click.option("--optimizer", default=None, type=click.Choice((*OPTIMIZERS, "none")),
              help="The search of \"calibrate now\" (default: calibrate's, orsma).")
@click.option("--max-frames", type=click.IntRange(min=3), default=30, show_default=True,
              help="Keep at most this many frames.")
@click.option("--target-px", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="The worst-cell 1-sigma projection uncertainty (px, at infinity) the progress meter aims at.")
@click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="A video file's playback speed (1: its own frame rate).")
@click.option("--out", "--output", "out", type=click.Path(path_type=Path), default=Path("."), show_default=True,
              help="\"calibrate now\" writes into the next new OUT/calibration-NNN folder.")
@click.option("--no-report", is_flag=True, help="\"calibrate now\" without the HTML report (it takes seconds on 2 cores).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on (localhost unless told).")
@click.option("--port", default=8750, show_default=True, type=click.IntRange(1, 65535))
def live(source, pattern, square, board, squares, marker, dictionary, model, optimizer, max_frames, target_px, speed,
         out, no_report, host, port) -> None:
    """Calibrate from a live camera stream, a video file or a stream URL, on a local web page: the
    frames kept, the coverage and uncertainty, where to put the board next, and "calibrate now"
    (SOURCE: a camera index such as 0, a video file, or a URL such as rtsp://...)."""
    from ..live.server import check_address, make_app, require_server, serve
    from ..live.session import LiveSession

    require_server()
    _check_board_options(board, pattern, square, squares, marker)
    target = _target(pattern, square, board, squares, marker, dictionary)
    if target.kind == "chessboard" and "auto" in str(pattern).lower():
        raise InputError("--pattern auto: not for a live stream; give COLSxROWS (inner corners)")
    if not out.is_dir():
        raise InputError(f"--out {out}: not an existing folder")
    options = {"model": model, **({"optimizer": optimizer} if optimizer else {})}
    session = LiveSession(source, target, options=options, max_frames=max_frames, target_px=target_px, speed=speed)
    try:
        check_address(host, port)  # the source first: it is the likelier mistake
    except InputError:
        session.source.release()
        raise
    app = make_app(session, out, report=not no_report)
    session.start()
    shown = f"[{host}]" if ":" in host else host
    click.echo(f"uwcalib live: {source} ({session.source.size[0]}x{session.source.size[1]}, "
               f"{session.source.fps:g} fps) on http://{shown}:{port}/ (Ctrl-C stops)")
    try:
        serve(app, host, port)
    finally:
        session.stop()
