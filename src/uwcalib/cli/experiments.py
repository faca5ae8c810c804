"""``uwcalib reproduce`` (the paper's experiment) and ``uwcalib demo`` (every optimiser on the embedded set)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..detection.images import DETECTORS
from ..detection.observe import detect
from ..core.targets import check_square, parse_pattern
from ..core.errors import InputError
from ..calib.objective import METRICS
from ..experiment.grid import BUDGETS
from ..optim import ALGORITHMS
from ..calib.scoring import GroundTruth
from ..calib.search_space import BOUNDS_PRESETS, COORDINATES
from ._shared import cli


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
@click.option("--out", "--output", "out", default="results", show_default=True, type=click.Path(path_type=Path))
@click.option("--quiet", "-q", is_flag=True, help="No report or progress on stderr.")
def reproduce(images, pattern, square, runs, iterations, optimizers, population, metric, bounds, budget,
              coordinates, start, objective_name, validate, model, seed, jobs, executor, scheduler, detector, out,
              quiet) -> None:
    """The paper's experiment: Zhang, then each optimiser per budget, repeated; tables, figures, claims."""
    from ..experiment.reproduce import reproduce as run_experiment
    from ..experiment.runner import stderr_progress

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


@cli.command()
@click.option("--iterations", default=500, show_default=True, type=click.IntRange(min=1))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option("--quiet", "-q", is_flag=True)
def demo(iterations, seed, quiet) -> None:
    """Calibrate the embedded synthetic data set with every optimiser; compare with ground truth."""
    from ..experiment.demo import compare, format_table
    from ..synth import default_dataset

    folder = default_dataset(quiet=quiet)
    truth = GroundTruth.of_folder(folder, (9, 6), 30.0, cache_dir=folder / ".uwcalib-cache")
    obs = detect(folder, (9, 6), 30.0, cache_dir=folder / ".uwcalib-cache", quiet=quiet)  # a line per view
    if not quiet:
        click.echo("detecting the held-out views (once: cached)", err=True)
    truth.holdout()  # here, not silently inside the first calibration
    found = sum(r.status == "found" for r in obs.report)
    click.echo(f"default synthetic set {folder}: {found}/{len(obs.report)} views, {obs.n_points} corners; "
               f"{iterations} iterations, seed {seed}, fitness mean, centred coordinates, tight box")
    progress = None if quiet else (lambda line: click.echo(line, err=True))
    click.echo(format_table(compare(obs, iterations=iterations, seed=seed, ground_truth=truth, progress=progress)))
