"""The claim checks, on results built to match the paper's own Table 4: each claim must then come
out as the paper states it (except the one the paper's arithmetic gets wrong)."""

import numpy as np

from uwcalib.models.paper import PARAM_NAMES
from uwcalib.experiment.grid import ExperimentConfig
from uwcalib.calib.objective import METRICS
from uwcalib.experiment.report.claims import claim_rows
from uwcalib.experiment.report.data import ExperimentResults

PAPER_TABLE4 = {  # Du et al. 2022, Table 4
    (500, "soa"): 0.48638793, (500, "pso"): 0.05919811, (500, "sma"): 0.01477718, (500, "orsma"): 0.00891584,
    (1000, "soa"): 0.6670664, (1000, "pso"): 0.04475725, (1000, "sma"): 0.01948457, (1000, "orsma"): 0.00998466,
}
SPREAD = {"orsma": 1e-5, "sma": 1e-4, "pso": 1e-2, "soa": 5e-2}  # "ORSMA fluctuates least, then SMA"


def paper_like_results(runs=10):
    config = ExperimentConfig(runs=runs, budget="iterations")
    rows = []
    for (budget, optimizer), value in PAPER_TABLE4.items():
        offsets = np.linspace(-1, 1, runs) * SPREAD[optimizer]
        for run, off in enumerate(offsets):
            row = {"key": f"{optimizer}|iterations|{budget}|raw|{run}", "optimizer": optimizer, "arm": "iterations",
                   "budget": budget, "run": run, "coordinates": "raw", "seed": run, "nit": budget, "nfev": 0,
                   "stop_reason": "iterations", "fitness": value + off, "wall_time_s": 0.0}
            row.update({f"error_{m}": value + off for m in METRICS})
            row.update({n: 0.0 for n in PARAM_NAMES})
            rows.append(row)
    zhang = {m: 0.10989962 for m in METRICS}
    return ExperimentResults(config, rows, {}, np.zeros(9), zhang, np.zeros(9), zhang, "paper-like")


def test_claims_hold_on_the_papers_own_numbers():
    verdicts = {row[0]: row[3] for row in claim_rows(paper_like_results(), "raw")}
    assert all(v != "—" for v in verdicts.values())
    for claim, verdict in verdicts.items():
        if "35.76" in claim:
            # the paper's own figures give 91.89 − 46.13 = 45.76 pp: 10.0 pp off its text
            assert verdict in ("holds", "direction only"), claim
        else:
            assert verdict == "holds", (claim, verdict)


def test_claims_fail_when_the_numbers_say_otherwise():
    results = paper_like_results()
    for row in results.rows:  # make every optimiser worse than Zhang
        for m in METRICS:
            row[f"error_{m}"] += 1.0
    verdicts = {row[0]: row[3] for row in claim_rows(results, "raw")}
    reductions = [v for c, v in verdicts.items() if "reduces the error relative to Zhang" in c]
    assert reductions and all(v == "does not hold" for v in reductions)
    assert verdicts["500 iterations: PSO, SMA and ORSMA each reduce the error below Zhang's"] == "does not hold"


def test_percentage_verdicts():
    from uwcalib.experiment.report.claims import _pct_verdict

    assert _pct_verdict(46.13, 40.0) == "holds"          # within 9.2 pp
    assert _pct_verdict(5.34, 0.043) == "direction only"  # right sign, a hundredth of the size
    assert _pct_verdict(91.89, -185.5) == "does not hold"
