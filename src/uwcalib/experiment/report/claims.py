"""``claims.md``: every quantitative claim of the paper's Section 6 and Conclusions, checked.

Du et al. (2022) report, for 500 and 1000 iterations: error reductions relative to Zhang of
46.13 / 86.55 / 91.89 % (PSO / SMA / ORSMA, 500) and 59.27 / 82.27 / 91.47 % (1000); that ORSMA
"improves 35.76 %, 5.34 %, 32.2 % and 9.2 %" on PSO and SMA — differences of those reductions in
percentage points (their own figures give 45.76, not 35.76, for PSO at 500); that SOA greatly
increases the error; that ORSMA is best; that over 10 runs SMA and ORSMA are generally superior to
PSO and SOA and ORSMA to SMA; and that ORSMA fluctuates least, followed by SMA.

Ours come from the equal-iterations arm, the paper's protocol, using the *median* run of each cell
(the paper's Table 4 gives one run per optimiser; Figures 5–6 ten). Verdicts:

- a percentage claim **holds** when ours is within ±max(1, 20 % of the paper's figure) percentage
  points of it (±9.2 pp for 46.13 %, ±1.07 pp for 5.34 pp);
  **direction only** when it has the paper's sign but not its size; **does not hold** otherwise;
- a comparative claim **holds** or **does not hold** as the medians (or standard deviations)
  order; "superior" claims also report the Mann–Whitney p-value.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import mannwhitneyu

from ...core.files import atomic_write
from .data import ExperimentResults
from .paths import OutputPaths
from .stats import reduction
from .tables import markdown_table

def tolerance_pp(paper: float) -> float:
    """How far (percentage points) ours may be from the paper's figure for the claim to hold."""
    return max(1.0, 0.2 * abs(paper))

#: (budget, optimiser) → the paper's reduction relative to Zhang, %
PAPER_REDUCTIONS = {
    (500, "pso"): 46.13, (500, "sma"): 86.55, (500, "orsma"): 91.89,
    (1000, "pso"): 59.27, (1000, "sma"): 82.27, (1000, "orsma"): 91.47,
}
#: (budget, other) → the paper's "ORSMA improves X % on other" (percentage points of reduction)
PAPER_IMPROVEMENTS = {(500, "pso"): 35.76, (500, "sma"): 5.34, (1000, "pso"): 32.2, (1000, "sma"): 9.2}


def _pct_verdict(paper: float, ours: float) -> str:
    if abs(ours - paper) <= tolerance_pp(paper):
        return "holds"
    if np.sign(ours) == np.sign(paper) and ours != 0:
        return "direction only"
    return "does not hold"


def claim_rows(results: ExperimentResults, coordinates: str) -> list[list]:
    cfg, metric = results.config, results.metric
    zhang = results.zhang_errors[metric]
    rows = []

    def med(budget, optimizer):
        values = results.values(coordinates, results.primary_arm, budget, optimizer)
        return float(np.median(values)) if values.size else None

    def missing(budget, *optimizers) -> str | None:
        if budget not in cfg.iterations:
            return f"not run (add {budget} to --iterations)"
        absent = [o for o in optimizers if o not in cfg.optimizers]
        return f"not run (add {', '.join(absent)} to --optimizers)" if absent else None

    for (budget, optimizer), paper in PAPER_REDUCTIONS.items():
        claim = f"{budget} iterations: {optimizer.upper()} reduces the error relative to Zhang by {paper} %"
        why = missing(budget, optimizer)
        if why:
            rows.append([claim, f"{paper} %", why, "—"])
            continue
        ours = reduction(zhang, med(budget, optimizer))
        rows.append([claim, f"{paper} %", f"{ours:.3f} %", _pct_verdict(paper, ours)])

    for (budget, other), paper in PAPER_IMPROVEMENTS.items():
        claim = (f"{budget} iterations: ORSMA improves on {other.upper()} by {paper} percentage points of reduction"
                 + (" (the paper's own Table 4 gives 45.76)" if (budget, other) == (500, "pso") else "")
                 + (" — also the Conclusions' \"reduces the error by 32.2 % and 9.2 %\"" if budget == 1000 else ""))
        why = missing(budget, "orsma", other)
        if why:
            rows.append([claim, f"{paper} pp", why, "—"])
            continue
        ours = reduction(zhang, med(budget, "orsma")) - reduction(zhang, med(budget, other))
        rows.append([claim, f"{paper} pp", f"{ours:.3f} pp", _pct_verdict(paper, ours)])

    for budget in (500, 1000):
        claim = f"{budget} iterations: SOA greatly increases the reprojection error (above Zhang's)"
        why = missing(budget, "soa")
        if why:
            rows.append([claim, "increase", why, "—"])
        else:
            ours = med(budget, "soa")
            rows.append([claim, "increase", f"median {ours:.6g} vs Zhang {zhang:.6g} px",
                         "holds" if ours > zhang else "does not hold"])

        claim = f"{budget} iterations: PSO, SMA and ORSMA each reduce the error below Zhang's"
        why = missing(budget, "pso", "sma", "orsma")
        if why:
            rows.append([claim, "reduction", why, "—"])
        else:
            meds = {o: med(budget, o) for o in ("pso", "sma", "orsma")}
            text = ", ".join(f"{o} {v:.6g}" for o, v in meds.items()) + f" vs Zhang {zhang:.6g} px"
            rows.append([claim, "reduction", text, "holds" if all(v < zhang for v in meds.values()) else "does not hold"])

        claim = f"{budget} iterations: ORSMA has the lowest error of the four"
        why = missing(budget, "pso", "soa", "sma", "orsma")
        if why:
            rows.append([claim, "ORSMA best", why, "—"])
        else:
            meds = {o: med(budget, o) for o in ("pso", "soa", "sma", "orsma")}
            winner = min(meds, key=meds.get)
            rows.append([claim, "ORSMA best", f"lowest median: {winner} ({meds[winner]:.6g} px)",
                         "holds" if winner == "orsma" else "does not hold"])

        claim = f"{budget} iterations, {cfg.runs} runs: SMA and ORSMA are generally superior to PSO and SOA"
        why = missing(budget, "pso", "soa", "sma", "orsma")
        if why:
            rows.append([claim, "superior", why, "—"])
        else:
            pairs = [(a, b) for a in ("sma", "orsma") for b in ("pso", "soa")]
            ok = all(med(budget, a) < med(budget, b) for a, b in pairs)
            ps = [mannwhitneyu(results.values(coordinates, results.primary_arm, budget, a),
                               results.values(coordinates, results.primary_arm, budget, b)).pvalue for a, b in pairs]
            text = "; ".join(f"{a}<{b}: {'yes' if med(budget, a) < med(budget, b) else 'no'} (p={p:.2g})"
                             for (a, b), p in zip(pairs, ps))
            rows.append([claim, "superior", text, "holds" if ok else "does not hold"])

        claim = f"{budget} iterations, {cfg.runs} runs: ORSMA is better than SMA"
        why = missing(budget, "sma", "orsma")
        if why:
            rows.append([claim, "better", why, "—"])
        else:
            a, b = results.values(coordinates, results.primary_arm, budget, "orsma"), results.values(coordinates, results.primary_arm, budget, "sma")
            p = mannwhitneyu(a, b).pvalue
            better = np.median(a) < np.median(b)
            verdict = ("holds" if better and p < 0.05 else "direction only (not significant)" if better else "does not hold")
            rows.append([claim, "better", f"median {np.median(a):.6g} vs {np.median(b):.6g} px (p={p:.2g})", verdict])

        claim = f"{budget} iterations, {cfg.runs} runs: ORSMA fluctuates least, followed by SMA (PSO and SOA sharply)"
        why = missing(budget, "pso", "soa", "sma", "orsma")
        if why:
            rows.append([claim, "std order", why, "—"])
        else:
            std = {o: float(np.std(results.values(coordinates, results.primary_arm, budget, o), ddof=1))
                   if cfg.runs > 1 else 0.0 for o in ("pso", "soa", "sma", "orsma")}
            order = sorted(std, key=std.get)
            text = " < ".join(f"{o} {std[o]:.3g}" for o in order)
            rows.append([claim, "orsma < sma < pso, soa", text,
                         "holds" if order[:2] == ["orsma", "sma"] else "does not hold"])
    return rows


def write_claims(results: ExperimentResults, paths: OutputPaths) -> None:
    cfg, metric = results.config, results.metric
    md = [f"# The paper's claims, checked ({results.dataset})\n\n",
          f"Du et al. 2022, Section 6 and Conclusions, against this experiment: lens model `{cfg.model}`"
          f"{' (the paper’s)' if cfg.model == 'opencv5' else ' (the paper used opencv5)'}, fitness and error `{metric}`, "
          f"bounds `{cfg.bounds}`, objective `{cfg.objective}`, population {cfg.population}, {cfg.runs} runs, "
          f"equal-iterations arm, "
          f"median run per cell. Zhang's error here: {results.zhang_errors[metric]:.8g} px "
          f"(the paper's: 0.10989962, metric not stated). A percentage claim holds within ±max(1, 20 % of "
          f"the paper's figure) percentage points; \"direction only\": right sign, wrong size. The least-squares optimum of "
          f"the fitness is {reduction(results.zhang_errors[metric], results.reference_errors[metric]):.3f} % "
          f"below Zhang's: no optimiser can reduce the error by more on this objective near Zhang's "
          f"solution.\n"]
    for coordinates in cfg.coordinates:
        rows = claim_rows(results, coordinates)
        held = sum(r[3] == "holds" for r in rows)
        checked = sum(r[3] != "—" for r in rows)
        md.append(f"\n## coordinates `{coordinates}`: {held} of {checked} checked claims hold\n\n")
        md.append(markdown_table(["claim", "paper", "ours", "verdict"], rows))
    atomic_write(paths.claims, "".join(md))
