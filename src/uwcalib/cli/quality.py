"""``uwcalib uncertainty``, ``uwcalib compare`` and ``uwcalib advise``: how good a calibration is."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ..core.safety import check_outputs
from ..core.errors import InputError
from ._shared import _check_trusted, _distances, _force_option, _loaded_with_covariance, _pixel, cli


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
    from ..calib.diagnostics import coverage
    from ..calib import uncertainty as U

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
        from ..outputs.quality_figures import save_figure, uncertainty_map_figure, vs_distance_figure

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
    from ..outputs.difference import format_difference, projection_difference
    from ..outputs.loading import load_calibration

    check_outputs([("--plot", plot, "png")], [first, second])
    _check_trusted(first, force)
    _check_trusted(second, force)
    a, b = load_calibration(first), load_calibration(second)
    values = _distances(distances) if distances else [float("inf")]
    result = projection_difference(a.camera, b.camera, values, a.covariance, b.covariance, cols)
    click.echo(f"A {first} ({a.camera.model.name}), B {second} ({b.camera.model.name}); |dq|: A's pixels carried to B")
    click.echo(format_difference(result))
    if plot is not None:
        from ..outputs.quality_figures import difference_figure, save_figure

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
    from ..outputs.advise import advise as run_advise, format_advice
    from ..outputs.loading import load_calibration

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
        from ..outputs.quality_figures import advice_figure, save_figure

        save_figure(advice_figure(advice, loaded.camera.image_size, np.concatenate(loaded.obs.image_points)), plot)
        click.echo(f"wrote {plot}")
