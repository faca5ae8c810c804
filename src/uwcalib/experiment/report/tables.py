"""The paper's Tables 1–4 as Markdown and CSV (each file written by one function)."""

from __future__ import annotations

import csv
import io

import numpy as np

from ...core.files import atomic_write
from ...calib.objective import METRICS
from .data import ExperimentResults
from .paths import OutputPaths

STATISTICS = ("best", "median", "mean", "std", "worst")


def markdown_table(header: list[str], rows: list[list]) -> str:
    cells = [[_fmt(c) for c in row] for row in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in cells]
    return "\n".join(lines) + "\n"


def csv_text(header: list[str], rows: list[list]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([[repr(float(c)) if isinstance(c, (float, np.floating)) else c for c in row] for row in rows])
    return buffer.getvalue()


def _fmt(value) -> str:
    if isinstance(value, (float, np.floating)):
        return "nan" if not np.isfinite(value) else f"{value:.8g}"
    return str(value)


def summary_statistics(values: np.ndarray) -> dict[str, float]:
    """best, median, mean, std (sample, ddof = 1; 0 for one run), worst."""
    values = np.asarray(values, dtype=float)
    return {
        "best": float(values.min()), "median": float(np.median(values)), "mean": float(values.mean()),
        "std": float(values.std(ddof=1)) if values.size > 1 else 0.0, "worst": float(values.max()),
    }


def write_table1(results: ExperimentResults, paths: OutputPaths) -> None:
    """Zhang's parameters and error under every metric (paper Table 1), and the reference line."""
    header = ["quantity", "Zhang (cv2.calibrateCamera)", f"least-squares optimum of `{results.metric}`"]
    rows = [[name, results.zhang_theta[i], results.reference_theta[i]] for i, name in enumerate(results.param_names)]
    rows += [[f"error `{m}` (px)", results.zhang_errors[m], results.reference_errors[m]] for m in METRICS]
    title = (f"# Table 1 — Zhang's calibration ({results.dataset})\n\n"
             f"Poses fixed at Zhang's; the right column is the local least-squares optimum of the fitness "
             f"`{results.metric}` (the reference line of Table 4).\n\n")
    atomic_write(paths.table1("md"), title + markdown_table(header, rows))
    atomic_write(paths.table1("csv"), csv_text(["quantity", "zhang", "reference"], rows))


def write_params_tables(results: ExperimentResults, paths: OutputPaths) -> None:
    """Each optimiser's parameters, best and median run, per iteration budget (Tables 2–3)."""
    metric_column = f"error_{results.metric}"
    for index, budget in enumerate(results.config.iterations):
        md = [f"# Table {2 if index == 0 else 3} — parameters after {budget} iterations ({results.dataset})\n\n"
              f"Best and median run (by `{results.metric}`) of {results.config.runs} runs per optimiser.\n"]
        csv_rows = []
        for coordinates in results.config.coordinates:
            columns, picked = [], []
            for optimizer in results.config.optimizers:
                rows = results.group(coordinates, results.primary_arm, budget, optimizer)
                if not rows:
                    continue
                for label, row in (("best", results.best_row(rows, metric_column)),
                                   ("median", results.median_row(rows, metric_column))):
                    columns.append(f"{optimizer} {label} (run {row['run']})")
                    picked.append(row)
                    csv_rows.append([coordinates, optimizer, label, row["run"], row["seed"]]
                                    + [row[n] for n in results.param_names] + [row[metric_column]])
            table = [[name] + [row[name] for row in picked] for name in results.param_names]
            table.append([f"error `{results.metric}` (px)"] + [row[metric_column] for row in picked])
            md.append(f"\n## coordinates `{coordinates}`\n\n" + markdown_table(["parameter", *columns], table))
        atomic_write(paths.params_table(index, budget, "md"), "".join(md))
        atomic_write(paths.params_table(index, budget, "csv"), csv_text(
            ["coordinates", "optimizer", "which", "run", "seed", *results.param_names, f"error_{results.metric}"], csv_rows))


def table4_rows(results: ExperimentResults) -> list[list]:
    """[coordinates, arm, budget, optimizer, metric, best, median, mean, std, worst, runs] per cell."""
    out = []
    for coordinates in results.config.coordinates:
        for arm in results.config.arms:
            for budget in results.config.iterations:
                for optimizer in results.config.optimizers:
                    rows = results.group(coordinates, arm, budget, optimizer)
                    if not rows:
                        continue
                    for metric in METRICS:
                        s = summary_statistics([r[f"error_{metric}"] for r in rows])
                        out.append([coordinates, arm, budget, optimizer, metric, *(s[k] for k in STATISTICS), len(rows)])
                    if results.config.validate_folds:
                        s = summary_statistics([r["held_out_rms"] for r in rows])
                        out.append([coordinates, arm, budget, optimizer, "held_out_rms",
                                    *(s[k] for k in STATISTICS), len(rows)])
    return out


def truth_rows(results: ExperimentResults) -> list[list]:
    """Like :func:`table4_rows`, for the ground-truth errors (``metric`` = the error's name)."""
    from ...calib.scoring import GROUND_TRUTH_FIELDS

    out = []
    if results.truth is None:
        return out
    for coordinates in results.config.coordinates:
        for arm in results.config.arms:
            for budget in results.config.iterations:
                for optimizer in results.config.optimizers:
                    rows = results.group(coordinates, arm, budget, optimizer)
                    for field in GROUND_TRUTH_FIELDS:
                        values = [results.truth[r["key"]][field] for r in rows]
                        if not rows or any(v is None for v in values):
                            continue
                        s = summary_statistics(values)
                        out.append([coordinates, arm, budget, optimizer, field, *(s[k] for k in STATISTICS), len(rows)])
    return out


def write_table4(results: ExperimentResults, paths: OutputPaths) -> None:
    """Reprojection error per optimiser × budget: best, median, mean, std, worst (Table 4)."""
    rows = table4_rows(results)
    truth = truth_rows(results)
    header = ["coordinates", "arm", "budget", "optimizer", "metric", *STATISTICS, "runs"]
    atomic_write(paths.table4("csv"), csv_text(header, rows + truth))
    md = [f"# Table 4 — reprojection error ({results.dataset})\n\n",
          f"Over {results.config.runs} runs per cell; std is the sample standard deviation. Arm `iterations`: "
          f"the budget is the iteration count (the paper's protocol); arm `evaluations`: every optimiser gets "
          f"the evaluations ORSMA uses in that many iterations, (2N + 1)·T. The fitness the optimisers "
          f"minimised is `{results.metric}`; the other metrics are of the same final parameters.\n\n"
          f"Zhang: " + ", ".join(f"`{m}` {results.zhang_errors[m]:.8g}" for m in METRICS) + " px.  "
          f"Least-squares optimum of `{results.metric}` (reference line): "
          + ", ".join(f"`{m}` {results.reference_errors[m]:.8g}" for m in METRICS) + " px.\n"]
    shown = (results.metric, *[m for m in METRICS if m != results.metric])
    if results.config.validate_folds:
        shown = (*shown, "held_out_rms")
    for metric in shown:
        label = (" (the fitness)" if metric == results.metric else
                 f" — {results.config.validate_folds}-fold cross-validation, poses by PnP (OpenCV `rms`)"
                 if metric == "held_out_rms" else "")
        md.append(f"\n## metric `{metric}`{label}, px\n\n")
        table = [[r[0], r[1], r[2], r[3], *r[5:10]] for r in rows if r[4] == metric]
        md.append(markdown_table(["coordinates", "arm", "budget", "optimizer", *STATISTICS], table))
    if truth:
        from ...calib.scoring import GROUND_TRUTH_FIELDS, GROUND_TRUTH_LABELS

        md.append("\n## against ground truth (synthetic data; uwcalib.scoring)\n\nZhang: " + ", ".join(
            f"{GROUND_TRUTH_LABELS[k]} {v:.4g}" for k, v in results.truth_zhang.items() if v is not None) + ".\n")
        for field in GROUND_TRUTH_FIELDS:
            table = [[r[0], r[1], r[2], r[3], *r[5:10]] for r in truth if r[4] == field]
            if table:
                md.append(f"\n### {GROUND_TRUTH_LABELS[field]}\n\n")
                md.append(markdown_table(["coordinates", "arm", "budget", "optimizer", *STATISTICS], table))
    atomic_write(paths.table4("md"), "".join(md))
