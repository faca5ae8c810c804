"""``uwcalib report``, ``uwcalib convert`` and ``uwcalib undistort``: what a calibration file becomes."""

from __future__ import annotations

from pathlib import Path

import click

from ..core.files import atomic_write
from ..core.safety import check_outputs
from ..core.errors import InputError
from ._shared import _check_trusted, _check_working_distance, _force_option, _given_options, _render, cli, trusted_rig


@cli.command("report")
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--out", "--output", "out", required=True, type=click.Path(path_type=Path), help="The HTML file to write.")
@_force_option
def report_command(calibration, out, force) -> None:
    """Write the self-contained HTML report of a saved calibration (YAML or JSON from calibrate)."""
    from ..outputs.html_report import report_from_file

    check_outputs([("--out", out, "html")], [calibration])  # never onto the calibration it reads
    _check_trusted(calibration, force)
    report_from_file(calibration, out)
    click.echo(f"wrote {out}")


@cli.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--out", "--output", "out", required=True, type=click.Path(path_type=Path), help="The calibration file to write (.yaml/.json).")
@click.option("--n-water", type=float, help="Re-evaluate the housing in water of this index (fresh 1.333, sea 1.34).")
@click.option("--working-distance", type=click.FloatRange(min=0, min_open=True),
              help="Fit the file's OpenCV pinhole approximation at this depth (unit of the square size).")
@_force_option
def convert(calibration, out, n_water, working_distance, force) -> None:
    """A housing calibration in other water, or with its OpenCV pinhole approximation at another
    depth, without recalibrating."""
    from ..outputs.convert import converted_record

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
@click.option("--out", "--output", "out", required=True, type=click.Path(path_type=Path), help="Folder for the undistorted images.")
@click.option("--alpha", default=0.0, show_default=True, type=float,
              help="0: crop to valid pixels; 1: keep every source pixel (cv2.getOptimalNewCameraMatrix).")
@click.option("--distance", type=click.FloatRange(min=0, min_open=True),
              help="Behind a port: the scene depth to undistort for (default: the file's working_distance).")
@click.option("--rectify", is_flag=True,
              help="CALIBRATION is a rig file of two pinhole cameras; IMAGES one folder per camera, in the rig's "
                   "order: each rectified (a point's two images on one row) into --out/NAME/.")
@click.option("--quiet", "-q", is_flag=True)
@_force_option
def undistort(calibration, images, out, alpha, distance, rectify, quiet, force) -> None:
    """Undistort images with a calibration file (OpenCV YAML, JSON or ROS camera_info), or rectify
    a stereo pair's with a rig file (--rectify)."""
    from ..outputs.undistort import undistort_images

    if rectify:
        from ..rig.rectify import rectify_images

        if distance is not None:
            raise InputError("--distance: not with --rectify (rectification is for pinhole cameras without a port)")
        rig = trusted_rig(calibration, force)
        written = rectify_images(rig, list(images), out, alpha if "--alpha" in _given_options() else -1.0)
        click.echo("wrote " + ", ".join(f"{len(v)} rectified {name} image(s)" for name, v in written.items())
                   + f" to {out}")
        return
    _check_trusted(calibration, force)

    written = undistort_images(calibration, images[0] if len(images) == 1 else list(images), out, alpha, quiet,
                               distance)
    click.echo(f"wrote {len(written)} undistorted image(s) to {out}")
