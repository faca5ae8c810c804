"""Figures 3–6 of the paper: convergence curves and per-run errors (matplotlib, Agg backend).

Colours follow the paper: PSO yellow, SOA blue, SMA green, ORSMA red. Each function writes one
PNG (whole or not at all) and returns the matplotlib figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .data import ExperimentResults
from .paths import OutputPaths
from ...outputs.plotting import _pyplot, _save  # moved; still importable from here

COLOURS = {
    "pso": "#e6b400", "soa": "#1f77b4", "sma": "#2ca02c", "orsma": "#d62728",
    "sma+onp": "#9467bd", "sma+obl": "#8c564b", "soa-code": "#17becf", "pso-ldw": "#bcbd22",
}
LABELS = {"pso": "PSO", "soa": "SOA", "sma": "SMA", "orsma": "ORSMA"}


def _wants_log(values) -> bool:
    values = np.asarray([v for v in np.ravel(values) if np.isfinite(v)])
    return values.size > 0 and values.min() > 0 and values.max() / values.min() > 20


def _reference_lines(ax, results: ExperimentResults) -> None:
    m = results.metric
    ax.axhline(results.zhang_errors[m], color="black", lw=1, ls="--", label=f"Zhang ({results.zhang_errors[m]:.4g})")
    ax.axhline(results.reference_errors[m], color="grey", lw=1, ls=":",
               label=f"least-squares optimum ({results.reference_errors[m]:.4g})")


EXCESS_FLOOR = 1e-12  # relative excess plotted at least this (values at the optimum, to rounding)


def _excess(values, results: ExperimentResults):
    """Relative excess over the least-squares optimum of the fitness, floored for a log axis."""
    reference = results.reference_errors[results.metric]
    return np.maximum(np.asarray(values, dtype=float) / reference - 1.0, EXCESS_FLOOR)


def convergence_figure(results: ExperimentResults, coordinates: str, budget: int, path: Path):
    """Best-so-far fitness against iterations and against evaluations (median run, IQR band), and
    the median's relative excess over the least-squares optimum (log), where small differences show."""
    plt = _pyplot()
    fig, (by_iter, by_eval, excess) = plt.subplots(1, 3, figsize=(16, 4.6),
                                                   gridspec_kw={"width_ratios": [5, 5, 4]})
    by_eval.sharey(by_iter)
    everything = []
    for optimizer in results.config.optimizers:
        rows = results.group(coordinates, results.primary_arm, budget, optimizer)
        if not rows:
            continue
        h = np.array([results.histories[r["key"]]["history"] for r in rows])  # (runs, T)
        n = np.array([results.histories[r["key"]]["history_nfev"] for r in rows])
        q1, med, q3 = np.percentile(h, [25, 50, 75], axis=0)
        it = np.arange(1, h.shape[1] + 1)
        evals = np.median(n, axis=0)
        colour = COLOURS.get(optimizer, None)
        label = LABELS.get(optimizer, optimizer)
        for ax, x in ((by_iter, it), (by_eval, evals)):
            ax.plot(x, med, color=colour, lw=1.6, label=label)
            ax.fill_between(x, q1, q3, color=colour, alpha=0.2, lw=0)
        excess.plot(it, _excess(med, results), color=colour, lw=1.6, label=label)
        everything.append(h)
    for ax in (by_iter, by_eval):
        _reference_lines(ax, results)
        ax.grid(alpha=0.3)
    if everything and _wants_log(np.concatenate([e.ravel() for e in everything])):
        by_iter.set_yscale("log")
    by_iter.set_xlabel("iteration")
    by_eval.set_xlabel("function evaluations")
    by_iter.set_ylabel(f"best-so-far fitness: {results.metric} error (px)")
    by_iter.legend(fontsize=8)
    excess.set_yscale("log")
    excess.set_xlabel("iteration")
    excess.set_ylabel("median above the least-squares optimum (relative)")
    excess.axhline(max(results.zhang_errors[results.metric] / results.reference_errors[results.metric] - 1,
                       EXCESS_FLOOR), color="black", lw=1, ls="--", label="Zhang")
    excess.legend(fontsize=8)
    excess.grid(alpha=0.3)
    fig.suptitle(f"Convergence, {budget} iterations — median of {results.config.runs} runs, IQR shaded "
                 f"({results.dataset}, {coordinates} coordinates)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return fig


def runs_figure(results: ExperimentResults, coordinates: str, budget: int, path: Path):
    """The final error of each run per optimiser (paper Figures 5–6), and a box plot."""
    plt = _pyplot()
    fig, (lines, boxes, excess) = plt.subplots(1, 3, figsize=(16, 4.6),
                                               gridspec_kw={"width_ratios": [5, 3, 4]})
    boxes.sharey(lines)
    data, names = [], []
    for optimizer in results.config.optimizers:
        values = results.values(coordinates, results.primary_arm, budget, optimizer)
        if values.size == 0:
            continue
        colour = COLOURS.get(optimizer, None)
        lines.plot(np.arange(1, values.size + 1), values, marker="o", ms=4, color=colour,
                   label=LABELS.get(optimizer, optimizer))
        excess.plot(np.arange(1, values.size + 1), _excess(values, results), marker="o", ms=4, color=colour)
        data.append(values)
        names.append(LABELS.get(optimizer, optimizer))
    _reference_lines(lines, results)
    if data:
        parts = boxes.boxplot(data, tick_labels=names, patch_artist=True)
        for patch, optimizer in zip(parts["boxes"], [o for o in results.config.optimizers
                                                      if results.values(coordinates, results.primary_arm, budget, o).size]):
            patch.set_facecolor(COLOURS.get(optimizer, "white"))
            patch.set_alpha(0.5)
        boxes.axhline(results.zhang_errors[results.metric], color="black", lw=1, ls="--")
        if _wants_log(np.concatenate(data)):
            lines.set_yscale("log")
    lines.set_xlabel("run")
    lines.set_ylabel(f"final error: {results.metric} error (px)")
    lines.set_xticks(np.arange(1, results.config.runs + 1))
    lines.legend(fontsize=8, loc="best")
    excess.set_yscale("log")
    excess.set_xlabel("run")
    excess.set_xticks(np.arange(1, results.config.runs + 1))
    excess.set_ylabel("above the least-squares optimum (relative)")
    excess.axhline(max(results.zhang_errors[results.metric] / results.reference_errors[results.metric] - 1,
                       EXCESS_FLOOR), color="black", lw=1, ls="--", label="Zhang")
    excess.legend(fontsize=8)
    for ax in (lines, boxes, excess):
        ax.grid(alpha=0.3)
    fig.suptitle(f"Reprojection error of each run, {budget} iterations ({results.dataset}, {coordinates} coordinates)",
                 fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return fig


def truth_figure(results: ExperimentResults, coordinates: str, path: Path):
    """Ground-truth errors per optimiser and budget: projection difference and held-out rms."""
    from ...calib.scoring import GROUND_TRUTH_LABELS

    plt = _pyplot()
    fields = [f for f in ("projection_diff_px", "holdout_rms_px", "fx_error_pct")
              if results.truth_zhang.get(f) is not None]
    fig, axes = plt.subplots(1, len(fields), figsize=(5.5 * len(fields), 4.6), squeeze=False)
    for ax, field in zip(axes[0], fields):
        data, labels, colours = [], [], []
        for budget in results.config.iterations:
            for optimizer in results.config.optimizers:
                rows = results.group(coordinates, results.primary_arm, budget, optimizer)
                if rows:
                    data.append([results.truth[r["key"]][field] for r in rows])
                    labels.append(f"{LABELS.get(optimizer, optimizer)}\n{budget}")
                    colours.append(COLOURS.get(optimizer, "white"))
        parts = ax.boxplot(data, tick_labels=labels, patch_artist=True)
        for patch, colour in zip(parts["boxes"], colours):
            patch.set_facecolor(colour)
            patch.set_alpha(0.5)
        ax.axhline(results.truth_zhang[field], color="black", lw=1, ls="--", label="Zhang")
        if _wants_log(np.concatenate([np.asarray(d, float) for d in data])):
            ax.set_yscale("log")
        ax.set_title(GROUND_TRUTH_LABELS[field], fontsize=10)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Against ground truth ({results.dataset}, {coordinates} coordinates)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return fig


def write_figures(results: ExperimentResults, paths: OutputPaths) -> list[Path]:
    written = []
    for coordinates, suffix in results.coordinate_suffixes.items():
        for index, budget in enumerate(results.config.iterations):
            p = paths.convergence_figure(index, budget, suffix)
            convergence_figure(results, coordinates, budget, p)
            q = paths.runs_figure(index, budget, suffix)
            runs_figure(results, coordinates, budget, q)
            written += [p, q]
        if results.truth is not None:
            r = paths.truth_figure(suffix)
            truth_figure(results, coordinates, r)
            written.append(r)
    return written
