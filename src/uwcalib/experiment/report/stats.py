"""``stats.md``: reductions relative to Zhang, distance from the least-squares reference, and
pairwise Mann–Whitney U tests (ORSMA against each other optimiser, Holm-corrected), for the
paper's equal-iterations arm and the equal-evaluations arm."""

from __future__ import annotations

import numpy as np
from scipy.stats import mannwhitneyu

from ...core.files import atomic_write
from .data import ExperimentResults
from .paths import OutputPaths
from .tables import markdown_table

FOCUS = "orsma"
ALPHA = 0.05


def reduction(zhang: float, value: float) -> float:
    """Percentage reduction of the error relative to Zhang's (negative: the error grew)."""
    return 100.0 * (zhang - value) / zhang


def holm(pvalues: list[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (step-down, monotone, capped at 1)."""
    p = np.asarray(pvalues, dtype=float)
    order = np.argsort(p)
    adjusted = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(p) - rank) * p[i])
        adjusted[i] = min(1.0, running)
    return adjusted.tolist()


def comparisons(results: ExperimentResults, coordinates: str, arm: str, budget: int) -> list[dict]:
    """ORSMA vs each other optimiser in one cell: medians, U, raw and Holm p, verdict."""
    if FOCUS not in results.config.optimizers:
        return []
    mine = results.values(coordinates, arm, budget, FOCUS)
    out = []
    for other in results.config.optimizers:
        if other == FOCUS:
            continue
        theirs = results.values(coordinates, arm, budget, other)
        if mine.size == 0 or theirs.size == 0:
            continue
        test = mannwhitneyu(mine, theirs, alternative="two-sided")
        u, p = float(test.statistic), float(test.pvalue)
        if not np.isfinite(p):  # every value tied
            p = 1.0
        out.append({"other": other, "median_focus": float(np.median(mine)), "median_other": float(np.median(theirs)),
                    "U": u, "p": p})
    for row, adjusted in zip(out, holm([r["p"] for r in out])):
        row["p_holm"] = adjusted
        if adjusted >= ALPHA:
            row["verdict"] = "no significant difference"
        elif row["median_focus"] < row["median_other"]:
            row["verdict"] = f"{FOCUS} lower"
        else:
            row["verdict"] = f"{FOCUS} higher"
    return out


def write_stats(results: ExperimentResults, paths: OutputPaths) -> None:
    cfg = results.config
    metric = results.metric
    zhang = results.zhang_errors[metric]
    reference = results.reference_errors[metric]
    md = [f"# Statistics ({results.dataset})\n\n",
          f"Fitness and error metric: `{metric}`. Zhang: {zhang:.8g} px; least-squares optimum of the "
          f"fitness with Zhang's poses (reference line): {reference:.8g} px "
          f"({reduction(zhang, reference):.3f} % below Zhang — the most any optimiser can gain from this "
          f"objective near Zhang's solution). {cfg.runs} runs per cell; population {cfg.population}; "
          f"bounds `{cfg.bounds}`; objective `{cfg.objective}` (the reference line always holds the poses at "
          f"Zhang's: with `refit` the true optimum can be lower).\n"]
    for coordinates in cfg.coordinates:
        md.append(f"\n## coordinates `{coordinates}`\n")
        for arm in cfg.arms:
            arm_text = ("equal iterations (the paper's protocol)" if arm == "iterations"
                        else "equal function evaluations: (2N + 1)·T, ORSMA's count for T iterations")
            md.append(f"\n### {arm_text}\n\n")
            table = []
            for budget in cfg.iterations:
                for optimizer in cfg.optimizers:
                    values = results.values(coordinates, arm, budget, optimizer)
                    if values.size == 0:
                        continue
                    nfev = np.median([r["nfev"] for r in results.group(coordinates, arm, budget, optimizer)])
                    table.append([budget, optimizer, int(nfev), reduction(zhang, float(np.median(values))),
                                  reduction(zhang, float(values.min())), reduction(zhang, float(values.mean())),
                                  100.0 * (float(np.median(values)) / reference - 1.0)])
            md.append(markdown_table(
                ["T", "optimizer", "median nfev", "reduction vs Zhang, median run (%)", "best run (%)",
                 "mean (%)", "median above reference (%)"], table))
            for budget in cfg.iterations:
                rows = comparisons(results, coordinates, arm, budget)
                if not rows:
                    continue
                md.append(f"\nMann–Whitney U (two-sided), {FOCUS} vs each, T = {budget}, Holm-corrected over "
                          f"{len(rows)} comparisons, α = {ALPHA}:\n\n")
                md.append(markdown_table(
                    ["other", f"median {FOCUS}", "median other", "U", "p", "p (Holm)", "verdict"],
                    [[r["other"], r["median_focus"], r["median_other"], r["U"], r["p"], r["p_holm"], r["verdict"]]
                     for r in rows]))
    if FOCUS not in cfg.optimizers:
        md.append(f"\n(no pairwise tests: {FOCUS} was not among the optimisers run)\n")
    atomic_write(paths.stats, "".join(md))
