"""The experiment runner on a small grid of the OpenCV left set (2 optimisers × 2 budgets × 2 runs,
tiny iteration counts, both budget arms)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from uwcalib.models.paper import PARAM_NAMES
from uwcalib.core.errors import InputError
from uwcalib.experiment.grid import ExperimentConfig, run_seed, run_specs
from uwcalib.calib.objective import METRICS
from uwcalib.experiment.report.stats import holm
from uwcalib.experiment.reproduce import reproduce

SMALL = dict(optimizers=("sma", "orsma"), iterations=(15, 30), runs=2, population=10, budget="both")
EXPECTED_FILES = [
    "table1_zhang.md", "table1_zhang.csv", "table2_params_15.md", "table2_params_15.csv",
    "table3_params_30.md", "table3_params_30.csv", "table4_reprojection.md", "table4_reprojection.csv",
    "fig3_convergence_15.png", "fig4_convergence_30.png", "fig5_runs_15.png", "fig6_runs_30.png",
    "stats.md", "claims.md", "results.csv", "histories.jsonl", "manifest.json",
]


def read_rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def without_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def small_run(left_obs, tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "results"
    results = reproduce(obs=left_obs, out=out, jobs=1, **SMALL)
    return out, results


def test_every_output_exists_and_parses(small_run):
    import matplotlib.image

    out, results = small_run
    for name in EXPECTED_FILES:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        if name.endswith(".csv"):
            assert len(read_rows(path)) >= 1
        elif name.endswith(".png"):
            assert matplotlib.image.imread(path).shape[2] in (3, 4)
        elif name.endswith(".json"):
            assert json.loads(path.read_text())["status"] == "complete"
        elif name.endswith(".jsonl"):
            assert all(json.loads(line)["history"] for line in path.read_text().splitlines())
        else:
            assert path.read_text().startswith("# ")
    assert "`mean`" in (out / "table4_reprojection.md").read_text()  # the metric is named


def test_one_csv_row_per_run_with_everything_to_rerun_it(small_run):
    out, results = small_run
    rows = read_rows(out / "results.csv")
    assert len(rows) == 2 * 2 * 2 * 2  # optimisers × budgets × runs × arms
    assert len({r["key"] for r in rows}) == len(rows)
    specs = {s.key: s for s in run_specs(results.config)}
    for r in rows:
        spec = specs[r["key"]]
        assert int(r["seed"]) == run_seed(0, spec.optimizer, spec.arm, spec.budget, spec.run)
        assert all(r[n] != "" for n in PARAM_NAMES)
        if r["arm"] == "evaluations":
            assert int(r["nfev"]) <= results.config.evaluations_for(int(r["budget"]))
        else:
            assert int(r["nit"]) == int(r["budget"])


def test_tables_equal_aggregates_recomputed_from_the_csv(small_run):
    out, _ = small_run
    rows = read_rows(out / "results.csv")
    table4 = read_rows(out / "table4_reprojection.csv")
    assert len(table4) == 2 * 2 * 2 * len(METRICS)
    for cell in table4:
        values = np.array([float(r[f"error_{cell['metric']}"]) for r in rows
                           if r["arm"] == cell["arm"] and r["budget"] == cell["budget"]
                           and r["optimizer"] == cell["optimizer"] and r["coordinates"] == cell["coordinates"]])
        assert float(cell["best"]) == values.min()
        assert float(cell["worst"]) == values.max()
        assert float(cell["median"]) == pytest.approx(np.median(values), rel=1e-15)
        assert float(cell["mean"]) == pytest.approx(values.mean(), rel=1e-15)
        assert float(cell["std"]) == pytest.approx(values.std(ddof=1), rel=1e-12)
    params = read_rows(out / "table2_params_15.csv")
    for p in params:
        cell = [r for r in rows if r["arm"] == "iterations" and r["budget"] == "15" and r["optimizer"] == p["optimizer"]]
        chosen = [r for r in cell if r["run"] == p["run"]][0]
        assert all(float(p[n]) == float(chosen[n]) for n in PARAM_NAMES)
        if p["which"] == "best":
            assert float(p["error_mean"]) == min(float(r["error_mean"]) for r in cell)


def test_jobs_do_not_change_the_numbers(left_obs, small_run, tmp_path):
    out, _ = small_run
    reproduce(obs=left_obs, out=tmp_path / "two", jobs=2, **SMALL)
    assert without_time(read_rows(tmp_path / "two" / "results.csv")) == without_time(read_rows(out / "results.csv"))


def test_dask_local_cluster_gives_identical_rows(left_obs, small_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    out, _ = small_run
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        reproduce(obs=left_obs, out=tmp_path / "dask", executor="dask", scheduler=client, **SMALL)
    assert without_time(read_rows(tmp_path / "dask" / "results.csv")) == without_time(read_rows(out / "results.csv"))


def test_killed_run_resumes_to_the_same_final_csv(left_dir, small_run, tmp_path):
    """Kill the CLI (SIGKILL) once the first results are in; re-run the same command."""
    out, _ = small_run
    target = tmp_path / "killed"
    command = [sys.executable, "-m", "uwcalib.cli", "reproduce", str(left_dir), "--pattern", "9x6", "--square", "1",
               "--optimizers", "sma", "orsma", "--iterations", "15", "30", "--runs", "2", "--population", "10",
               "--jobs", "1", "--out", str(target), "-q"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    csv_path = target / "results.csv"
    while time.time() < deadline:
        if csv_path.is_file() and len(csv_path.read_text().splitlines()) >= 2:
            break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = read_rows(csv_path)
    assert 1 <= len(partial) < 16
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    # the experiment was detected from files here and from observations in small_run: same corners
    assert without_time(read_rows(csv_path)) == without_time(read_rows(out / "results.csv"))


def test_different_settings_in_the_same_folder_are_refused(left_obs, small_run):
    out, _ = small_run
    with pytest.raises(InputError, match="different experiment"):
        reproduce(obs=left_obs, out=out, jobs=1, **{**SMALL, "runs": 3})


def test_bad_experiment_options():
    with pytest.raises(InputError, match="^optimizers"):
        ExperimentConfig(optimizers=("gwo",))
    with pytest.raises(InputError, match="^coordinates"):
        ExperimentConfig(coordinates=("polar",))
    with pytest.raises(InputError, match="^iterations"):
        ExperimentConfig(iterations=(0,))


def test_holm_correction():
    # worked example: p = (0.01, 0.04, 0.03) → sorted 0.01·3, 0.03·2, 0.04·1 → (0.03, 0.06, 0.06)
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # step-down stays monotone


def test_both_objectives_in_their_own_folders(left_obs, tmp_path):
    results = reproduce(obs=left_obs, out=tmp_path / "both", jobs=1, objective="both",
                        **{**SMALL, "budget": "iterations", "runs": 1, "iterations": (10,)})
    assert set(results) == {"fixed", "refit"}
    for name in ("fixed", "refit"):
        manifest = json.loads((tmp_path / "both" / name / "manifest.json").read_text())
        assert manifest["config"]["objective"] == name
    fixed = read_rows(tmp_path / "both" / "fixed" / "results.csv")
    refit = read_rows(tmp_path / "both" / "refit" / "results.csv")
    assert [r["seed"] for r in fixed] == [r["seed"] for r in refit] and len(fixed) == 2  # same seeds
    assert fixed != refit  # a different objective: different runs


def test_cross_validated_held_out_column(left_obs, tmp_path):
    reproduce(obs=left_obs, out=tmp_path / "cv", jobs=1, validate="kfold:3", coordinates="centred",
              **{**SMALL, "budget": "iterations", "runs": 1, "iterations": (20,)})
    rows = read_rows(tmp_path / "cv" / "results.csv")
    held = [float(r["held_out_rms"]) for r in rows]
    assert all(np.isfinite(held)) and min(held) >= 0.5 * min(float(r["error_rms"]) for r in rows)
    cells = [c for c in read_rows(tmp_path / "cv" / "table4_reprojection.csv") if c["metric"] == "held_out_rms"]
    assert len(cells) == 2 and {float(c["best"]) for c in cells} == set(held)
    with pytest.raises(InputError, match="^validate"):
        reproduce(obs=left_obs, out=tmp_path / "bad", jobs=1, validate="kfold:1", **SMALL)
