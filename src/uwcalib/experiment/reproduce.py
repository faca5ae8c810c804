"""``reproduce``: the paper's experiment (Du et al. 2022, Section 6) from one call.

Zhang's calibration (Table 1), then every optimiser for each iteration budget, repeated; the
tables, statistics, figures and the paper's claims checked, written to one folder. The grid is
resumable: re-running with the same ``out`` skips the runs already in ``results.csv``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ..core.version import __version__
from ..core.files import atomic_write, ensure_folder
from ..detection.observe import detect
from ..core.errors import InputError
from .grid import ExperimentConfig, run_specs
from .runner import CalibrationProblem, default_jobs, run_grid
from .store import ResultStore
from ..calib.objective import METRICS, ReprojectionObjective
from ..core.observations import Observations
from ..calib.refine import fixed_pose_optimum
from .report import ExperimentResults, OutputPaths
from .report.claims import write_claims
from .report.figures import write_figures
from .report.stats import write_stats
from .report.tables import write_params_tables, write_table1, write_table4
from ..calib.scoring import SCORES, GroundTruth
from ..calib.search_space import COORDINATES, preset_bounds
from ..models import Camera, get_model
from ..calib.zhang import opencv_calibration


def corners_fingerprint(obs: Observations) -> str:
    """sha256 of what the experiment depends on: image size, view names, board and image points."""
    h = hashlib.sha256(f"{obs.image_size}".encode())
    for name, obj, img in zip(obs.names, obs.object_points, obs.image_points):
        h.update(name.encode())
        h.update(np.ascontiguousarray(obj, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(img, dtype=np.float64).tobytes())
    return h.hexdigest()


def _versions() -> dict:
    import cv2
    import matplotlib
    import numba
    import scipy

    return {"uwcalib": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "opencv": cv2.__version__, "numba": numba.__version__,
            "matplotlib": matplotlib.__version__}


def _check_experiment_folder(out: Path, images) -> None:
    """``--out``: new, empty, or an experiment uwcalib wrote there (its ``manifest.json``, as
    uwcalib wrote it) to resume — never a user's folder, whose ``stats.md`` or ``results.csv``
    would be replaced, and never the images' folder."""
    from ..core.safety import RECORD, check_output_folder, owned

    if isinstance(images, (str, os.PathLike)):
        check_output_folder(out, input_folders=[Path(images)])
    def ours(name: str) -> bool:  # what a run stopped before its manifest leaves: cache, record, temporaries
        return name in (".uwcalib-cache", RECORD) or name.startswith(f"{RECORD}.")

    if out.is_dir() and not all(ours(p.name) for p in out.iterdir()) and not owned(OutputPaths(out).manifest):
        raise InputError(f"out {out}: the folder holds files but no experiment uwcalib wrote (its manifest.json) "
                         "to resume; give a new or empty folder", param="out")


#: the keywords of :func:`reproduce` that define the experiment's numbers (:class:`ExperimentConfig`,
#: ``start`` and ``validate`` as the command line names them) and how it runs (:class:`Execution`)
EXPERIMENT_KEYWORDS = ("optimizers", "iterations", "runs", "population", "metric", "bounds", "budget",
                       "coordinates", "seed", "start", "objective", "validate", "model")
EXECUTION_KEYWORDS = ("jobs", "executor", "scheduler", "quiet", "progress")


@dataclasses.dataclass(frozen=True)
class Execution:
    """How an experiment runs, not what it computes (the numbers never depend on it): local worker
    processes (default: the cores) or a dask ``scheduler`` (an address or a
    ``dask.distributed.Client``), the detection report on stderr unless ``quiet``, and a
    ``progress(line)`` callback."""

    jobs: int | None = None
    executor: str = "local"
    scheduler: object = None
    quiet: bool = True
    progress: object = None

    def checked(self) -> "Execution":
        if self.executor not in ("local", "dask"):
            raise InputError(f"executor {self.executor!r}: choose local or dask", param="executor")
        if self.executor == "dask" and self.scheduler is None:
            raise InputError("executor dask needs --scheduler tcp://HOST:PORT", param="executor")
        if self.executor != "dask" and self.scheduler is not None:
            raise InputError(f"scheduler {self.scheduler}: only with --executor dask (the local executor has no "
                             "scheduler)", param="scheduler")
        jobs = default_jobs() if self.jobs is None else int(self.jobs)
        if jobs < 1:
            raise InputError(f"jobs {jobs}: must be at least 1", param="jobs")
        return dataclasses.replace(self, jobs=jobs)


def experiment_config(optimizers=("pso", "soa", "sma", "orsma"), iterations=(500, 1000), runs: int = 10,
                      population: int = 30, metric: str = "mean", bounds: str = "paper", budget: str = "both",
                      coordinates="raw", seed: int = 0, start: str = "random", objective: str = "fixed",
                      model: str = "opencv5") -> ExperimentConfig:
    """The :class:`ExperimentConfig` of :func:`reproduce`'s keywords (checked there)."""
    if start not in ("random", "zhang"):
        raise InputError(f"start {start!r}: choose random or zhang", param="start")
    coords = COORDINATES if coordinates == "all" else (coordinates,) if isinstance(coordinates, str) else tuple(coordinates)
    return ExperimentConfig(
        optimizers=tuple(optimizers), iterations=tuple(int(t) for t in iterations), runs=int(runs),
        population=int(population), metric=metric, bounds=bounds, budget=budget, coordinates=tuple(coords),
        seed=int(seed), include_start=(start == "zhang"), objective=objective, model=model,
    )


def _scored(truth, lens, theta, image_size) -> dict:
    """The ground-truth errors of one run's camera; every one None for a run whose parameters are no
    camera (the paper's box reaches fx ≤ 0 for a camera of fx < 500 px: a run may end there)."""
    try:
        camera = Camera(lens, theta, image_size)
    except InputError:
        return dict.fromkeys(SCORES)
    return truth.score(camera)


def reproduce(images=None, *, pattern=None, square=None, obs: Observations | None = None, out="results",
              detector: str = "auto", command: str | None = None, dataset_label: str | None = None,
              **settings) -> ExperimentResults:
    """Run (or resume) the experiment and write every output into ``out``.

    images + pattern + square, or obs: the data. ``settings``, the experiment (each optional, the
    paper's protocol by default): optimizers (pso, soa, sma, orsma), iterations ((500, 1000)), runs
    (10), population (30), metric ("mean"), bounds ("paper"), seed (0), model ("opencv5");
    coordinates: ``"raw"`` (the paper's), ``"unit"``, ``"centred"``, ``"all"`` or a sequence of
    them. budget: ``"iterations"`` (the paper's equal iterations), ``"evaluations"`` (equal
    evaluations: ORSMA's (2N + 1)·T for everyone) or ``"both"``. objective: ``"fixed"`` (poses at
    Zhang's, the paper's implementation), ``"refit"`` (poses re-solved per candidate) or ``"both"``
    (``out/fixed`` and ``out/refit``; returns a dict of the two). validate: ``"kfold:K"`` or
    ``"loo"`` — every run is also repeated without each fold and scored on it by PnP (the
    ``held_out_rms`` column; K times the work). start: ``"random"`` (the initial population drawn
    in the box, as the paper's SOA results imply) or ``"zhang"`` (Zhang's solution is one of the
    initial individuals). And how it runs (:class:`Execution`): jobs (local worker processes,
    default: the cores), executor (``"local"`` or ``"dask"``), scheduler (an address or a
    ``dask.distributed.Client``), quiet (True), progress (a callable taking a line).
    """
    unknown = sorted(set(settings) - set(EXPERIMENT_KEYWORDS) - set(EXECUTION_KEYWORDS))
    if unknown:
        raise TypeError(f"reproduce() got an unexpected keyword argument {unknown[0]!r}")
    if settings.get("objective") == "both":  # each objective in its own folder: out/fixed, out/refit
        common = dict(pattern=pattern, square=square, obs=obs, detector=detector, command=command,
                      dataset_label=dataset_label)
        return {name: reproduce(images, out=Path(out) / name, **common, **{**settings, "objective": name})
                for name in ("fixed", "refit")}
    validate = settings.pop("validate", None)
    if validate:  # its form before any work (the number of views is known after the detection)
        from ..calib.diagnostics import parse_validation

        parse_validation(validate, None)
    config = experiment_config(**{k: v for k, v in settings.items() if k in EXPERIMENT_KEYWORDS})
    run = Execution(**{k: v for k, v in settings.items() if k in EXECUTION_KEYWORDS}).checked()
    quiet, metric = run.quiet, config.metric
    _check_experiment_folder(Path(out), images)
    out = ensure_folder(out)
    paths = OutputPaths(out)

    truth = None
    if obs is None:
        if images is None:  # the embedded default: rendered once, cached
            from ..synth import default_dataset

            images, pattern, square = default_dataset(quiet=quiet), (9, 6), 30.0
            dataset_label = dataset_label or "default synthetic set"
        if pattern is None or square is None:
            raise InputError("IMAGES_DIR needs --pattern and --square")
        obs = detect(images, pattern, square, detector=detector, cache_dir=out / ".uwcalib-cache", quiet=quiet)
        truth = GroundTruth.of_folder(images, pattern, square, detector, out / ".uwcalib-cache")
        label = dataset_label or Path(images).name if isinstance(images, (str, os.PathLike)) else "images"
    else:
        label = dataset_label or "observations"
    obs.require_views(3)
    if validate:
        from ..calib.diagnostics import parse_validation

        folds = parse_validation(validate, obs.n_views)
        if obs.n_views - int(np.ceil(obs.n_views / folds)) < 3:
            raise InputError(f"validate {validate}: leaves fewer than 3 training views", param="validate")
        config = dataclasses.replace(config, validate_folds=folds)

    lens = get_model(config.model)
    zhang, why = opencv_calibration(obs, lens)
    if zhang is None:
        raise InputError(f"model {lens.name}: the experiment starts from OpenCV's calibration, which failed "
                         f"here ({why})", param="model")
    lb, ub = preset_bounds(config.bounds, zhang.theta, obs.image_size) if config.bounds == "paper" else \
        lens.tight_box(zhang.theta, obs.image_size)
    reference_objective = ReprojectionObjective(obs, zhang.rvecs, zhang.tvecs, metric, lens)
    reference_theta = fixed_pose_optimum(reference_objective, zhang.theta, metric, lb, ub)
    fingerprint = corners_fingerprint(obs)

    manifest = {
        "command": command or " ".join(sys.argv),
        "config": config.as_dict(),
        "dataset": {"label": label, "images": None if images is None else str(images), "n_views": obs.n_views,
                    "n_points": obs.n_points, "image_size": list(obs.image_size), "views": list(obs.names),
                    "corners_sha256": fingerprint,
                    "detection": [r.as_dict() for r in obs.report]},
        "seeds": {"master": config.seed, "per_run": "column `seed` of results.csv; "
                  "uwcalib.experiment.grid.run_seed(master, optimizer, arm, budget, run)"},
        "zhang": {"theta": zhang.theta.tolist(), "rms_opencv": zhang.rms},
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "machine": platform.machine(), "cpus": os.cpu_count()},
    }
    if paths.manifest.is_file():
        try:
            previous = json.loads(paths.manifest.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError):
            previous = None
        if not isinstance(previous, dict):
            raise InputError(f"{paths.manifest}: a corrupt manifest (not a JSON object); delete it or choose "
                             "another --out")
        if previous.get("config") != manifest["config"] or previous.get("dataset", {}).get("corners_sha256") != fingerprint:
            raise InputError(f"out {out}: holds results of a different experiment (other settings or data); "
                             "choose another --out or delete it", param="out")
    manifest["status"] = "running"
    atomic_write(paths.manifest, json.dumps(manifest, indent=2) + "\n")

    problem = CalibrationProblem(obs, zhang.theta, zhang.rvecs, zhang.tvecs, lb, ub, metric, config.population,
                                 include_start=config.include_start, objective_name=config.objective,
                                 validate_folds=config.validate_folds, model=lens.name)
    specs = run_specs(config)
    store = ResultStore(paths.results_csv, paths.histories, lens.param_names)
    t0 = time.perf_counter()
    rows = run_grid(config, problem, specs, store, jobs=run.jobs, executor=run.executor, scheduler=run.scheduler,
                    progress=run.progress)
    store.finalise([s.key for s in specs])

    results = ExperimentResults(
        config=config, rows=[rows[s.key] for s in specs], histories=store.histories(),
        zhang_theta=zhang.theta, zhang_errors=reference_objective.metrics(zhang.theta),
        reference_theta=reference_theta, reference_errors=reference_objective.metrics(reference_theta),
        dataset=label,
    )
    if truth is not None:
        results.truth = {row["key"]: _scored(truth, lens, results.theta(row), obs.image_size) for row in results.rows}
        results.truth_zhang = truth.score(Camera(lens, zhang.theta, obs.image_size))
    write_table1(results, paths)
    write_params_tables(results, paths)
    write_table4(results, paths)
    write_stats(results, paths)
    write_claims(results, paths)
    write_figures(results, paths)
    manifest["status"] = "complete"
    manifest["runs"] = len(specs)
    manifest["grid_seconds_this_session"] = round(time.perf_counter() - t0, 3)
    manifest["reference"] = {"metric": metric, "theta": reference_theta.tolist(),
                             "errors": {m: results.reference_errors[m] for m in METRICS}}
    atomic_write(paths.manifest, json.dumps(manifest, indent=2) + "\n")
    return results
