"""Executing the grid: in this process, in local worker processes, or on a Dask scheduler.

Every run is a pure function of (problem, run spec): the same numbers wherever it runs. Local
workers are started with ``spawn`` (no fork after numba's threads exist) and each uses one numba
thread, so ``--jobs N`` uses N cores without oversubscription; the objective's value does not
depend on the thread count (tested).
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Callable, Iterable

import numpy as np

from .. import optim
from ..calib.objective import METRICS, ReprojectionObjective
from ..core.observations import Observations
from ..calib.search_space import SearchSpace
from .grid import ExperimentConfig, RunSpec
from .store import ResultStore


@dataclass
class CalibrationProblem:
    """Everything a run needs, picklable: the corners, Zhang's solution and the box.

    start: (9,) Zhang's theta; rvecs, tvecs: (n_views, 3) Zhang's poses; lb, ub: (9,) the box.
    """

    obs: Observations
    start: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    metric: str
    population: int
    include_start: bool = False
    optimizer_options: dict | None = None
    objective_name: str = "fixed"
    validate_folds: int = 0
    model: str = "opencv5"

    @property
    def param_names(self) -> tuple[str, ...]:
        from ..models import get_model

        return get_model(self.model).param_names

    def objective(self):
        """The fitness: poses fixed at Zhang's, or re-solved per candidate (``refit``)."""
        cached = getattr(self, "_objective", None)
        if cached is None:
            if self.objective_name == "refit":
                from ..calib.pose_refit import RefitObjective

                cached = RefitObjective(self.obs, self.rvecs, self.tvecs, self.metric, model=self.model)
            else:
                cached = ReprojectionObjective(self.obs, self.rvecs, self.tvecs, self.metric, self.model)
            self._objective = cached
        return cached

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_objective", None)
        return state


def _search(problem: CalibrationProblem, spec: RunSpec, objective, start):
    space = SearchSpace(problem.lb, problem.ub, start, spec.coordinates)
    solver = optim.make(spec.optimizer, **((problem.optimizer_options or {}).get(spec.optimizer, {})))
    result = solver.minimize(
        space.wrap(objective), space.search_lb, space.search_ub,
        iterations=spec.iterations, max_evaluations=spec.max_evaluations,
        population=problem.population, seed=spec.seed,
        x0=space.to_search(space.start) if problem.include_start else None,
    )
    return result, space.to_physical(result.x)


def held_out_rms(problem: CalibrationProblem, spec: RunSpec) -> float:
    """The run repeated without each of ``validate_folds`` folds of views (dealt round-robin; the
    fold's own Zhang poses and start, the experiment's box and the run's seed), scored on the views
    left out with PnP poses: OpenCV-style RMS over all held-out corners."""
    from types import SimpleNamespace

    from ..calib.diagnostics import cross_validate
    from ..core.errors import InputError
    from ..models import Camera, get_model
    from ..calib.pose_refit import RefitObjective
    from ..calib.zhang import opencv_calibration

    model = get_model(problem.model)

    def calibrate_fold(train):
        zhang, why = opencv_calibration(train, model)
        if zhang is None:
            raise InputError(f"validate: OpenCV's {model.name} calibration of a fold failed ({why})", param="validate")
        if problem.objective_name == "refit":
            objective = RefitObjective(train, zhang.rvecs, zhang.tvecs, problem.metric, model=model)
        else:
            objective = ReprojectionObjective(train, zhang.rvecs, zhang.tvecs, problem.metric, model)
        _, theta = _search(problem, spec, objective, zhang.theta)
        return SimpleNamespace(theta=theta, camera=Camera(model, theta, train.image_size))

    return cross_validate(problem.obs, problem.validate_folds, calibrate_fold)["held_out_rms"]


def execute(problem: CalibrationProblem, spec: RunSpec) -> tuple[dict, dict]:
    """Run one spec → (results row, history record)."""
    objective = problem.objective()
    t0 = time.perf_counter()
    result, theta = _search(problem, spec, objective, problem.start)
    wall = time.perf_counter() - t0
    errors = objective.metrics(theta)
    row = {
        "key": spec.key, "optimizer": spec.optimizer, "arm": spec.arm, "budget": spec.budget, "run": spec.run,
        "coordinates": spec.coordinates, "seed": spec.seed, "nit": result.nit, "nfev": result.nfev,
        "stop_reason": result.stop_reason, "fitness": float(result.fun),
        **{f"error_{m}": float(errors[m]) for m in METRICS},
        "held_out_rms": held_out_rms(problem, spec) if problem.validate_folds else float("nan"),
        **{name: float(v) for name, v in zip(problem.param_names, theta)},
        "wall_time_s": float(wall),
    }
    history = {"key": spec.key, "history": result.history.tolist(), "history_nfev": result.history_nfev.tolist()}
    return row, history


_WORKER_PROBLEM: CalibrationProblem | None = None


def _watch_parent(parent: int) -> None:  # pragma: no cover - runs in a worker
    """End this worker when the process that started it is gone (a SIGKILL of ``reproduce``
    leaves no orphans computing on: the finished runs are on disk, a re-run resumes)."""
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def _init_worker(problem: CalibrationProblem) -> None:
    global _WORKER_PROBLEM
    import threading

    import numba

    numba.set_num_threads(1)
    _WORKER_PROBLEM = problem
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()


def _execute_in_worker(spec: RunSpec):
    return execute(_WORKER_PROBLEM, spec)


def run_grid(
    config: ExperimentConfig,
    problem: CalibrationProblem,
    specs: list[RunSpec],
    store: ResultStore,
    *,
    jobs: int = 1,
    executor: str = "local",
    scheduler=None,
    progress: Callable[[int, int, dict], None] | None = None,
) -> dict[str, dict]:
    """Execute every spec not already in ``store``; returns all rows by key.

    executor: ``"local"`` (``jobs`` processes; 1 = this process) or ``"dask"`` (``scheduler``: an
    address ``tcp://HOST:PORT`` or a ``dask.distributed.Client``). progress(done, total, row) is
    called after each finished run.
    """
    done = store.rows()
    todo = [s for s in specs if s.key not in done]
    total, finished = len(specs), len(specs) - len(todo)

    def record(row, history):
        nonlocal finished
        store.append(row, history)
        done[row["key"]] = row
        finished += 1
        if progress is not None:
            progress(finished, total, row)

    if not todo:
        return done
    if executor == "dask":
        _run_dask(problem, todo, scheduler, record)
    elif jobs <= 1:
        for spec in todo:
            record(*execute(problem, spec))
    else:
        _run_processes(problem, todo, jobs, record)
    return done


def _run_processes(problem, todo: Iterable[RunSpec], jobs: int, record) -> None:
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"),
                               initializer=_init_worker, initargs=(problem,))
    try:
        pending = {pool.submit(_execute_in_worker, spec) for spec in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                record(*future.result())
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_dask(problem, todo, scheduler, record) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the environment
        from ..core.errors import InputError

        raise InputError("executor dask needs dask.distributed: pip install 'uwcalib[dask]'",
                         param="executor") from None
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        shared = client.scatter(problem, broadcast=True)
        futures = [client.submit(execute, shared, spec, pure=False) for spec in todo]
        for future in as_completed(futures):
            record(*future.result())
    finally:
        if own:
            client.close()


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def stderr_progress(quiet: bool):
    """A progress line (run, best error, ETA) on a terminal; ``None`` when quiet or not a tty."""
    if quiet or not sys.stderr.isatty():
        return None
    started = time.perf_counter()
    first: list[int] = []

    def show(done: int, total: int, row: dict) -> None:
        if not first:
            first.append(done - 1)
        elapsed = time.perf_counter() - started
        rate = (done - first[0]) / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("nan")
        sys.stderr.write(
            f"\r  [{done}/{total}] {row['optimizer']} {row['arm']} {row['budget']} {row['coordinates']} "
            f"run {row['run']}: fitness {row['fitness']:.6g}  ETA {eta:5.0f} s   "
        )
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show
