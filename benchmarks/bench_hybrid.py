"""Metaheuristic + refinement against OpenCV on synthetic scenarios with ground truth.

    .venv/bin/python benchmarks/bench_hybrid.py [--seeds 20] [--iterations 200]

Scenarios, built with uwcalib's synthetic module (poses by ``uwcalib.synth.scene.sample_poses``,
exact projections, Gaussian corner noise of 0.3 px per axis; no rendering): ``mild`` (the default
1280x720 camera, 14 views), ``wide`` (strong wide-angle distortion, fx 560, k1 −0.42), ``few``
(4 views), ``outliers`` (14 views, 5 % of the corners moved 4–15 px). Each seed draws new poses and
noise, and 6 held-out views of the same camera.

Methods: OpenCV's calibrateCamera; LM alone from a random start (the box of bench_robustness.py);
ORSMA alone (fixed poses, centred coordinates); ORSMA + refinement with the fixed and the refit
objective; ``init="none"`` + refit + refinement (never_worse off); and, on ``outliers``,
refinement with the soft-L1 loss. Columns: how often the RMS is within 1e-6 of OpenCV's (the
optimum it finds from its closed-form start), median |fx error| (%), median principal-point error
(px), median held-out RMS (px, poses by PnP), median seconds.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _common import lm_from_random_start

SCENARIOS = {
    "mild": dict(theta=[1000.0, 1002.0, 646.5, 356.0, -0.28, 0.09, -0.01, 0.0012, -0.0008], views=14, outliers=0.0),
    "wide": dict(theta=[560.0, 561.0, 641.0, 362.0, -0.42, 0.22, -0.06, 0.0008, -0.0005], views=14, outliers=0.0),
    "few": dict(theta=[1000.0, 1002.0, 646.5, 356.0, -0.28, 0.09, -0.01, 0.0012, -0.0008], views=4, outliers=0.0),
    "outliers": dict(theta=[1000.0, 1002.0, 646.5, 356.0, -0.28, 0.09, -0.01, 0.0012, -0.0008], views=14, outliers=0.05),
}


def make_views(theta, n_views, rng, noise=0.3, outliers=0.0):
    import uwcalib
    from uwcalib.detection.images import board_points
    from uwcalib.synth.scene import project_points, sample_poses

    camera = uwcalib.Camera(uwcalib.get_model("opencv5"), np.asarray(theta, float), (1280, 720))
    board = board_points((9, 6), 30.0)
    poses = sample_poses(n_views, camera, (1280, 720), (9, 6), 30.0, 30.0, rng)
    image_points = []
    for R, t in poses:
        pix = project_points(board @ R.T + t, camera) + rng.normal(0, noise, (len(board), 2))
        if outliers:
            mask = rng.random(len(board)) < outliers
            angle = rng.uniform(0, 2 * np.pi, mask.sum())
            pix[mask] += rng.uniform(4, 15, mask.sum())[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
        image_points.append(pix)
    return uwcalib.Observations([board] * n_views, image_points, (1280, 720))


def main() -> int:
    import uwcalib
    from uwcalib.calib.scoring import holdout_rms
    from uwcalib.calib.zhang import zhang_calibrate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=200)
    args = parser.parse_args()
    it = args.iterations
    methods = {
        "OpenCV calibrateCamera": None,
        "LM from a random start": None,
        "ORSMA alone (fixed)": dict(objective="fixed"),
        "ORSMA + refine (fixed)": dict(objective="fixed", refine=True),
        "ORSMA + refine (refit)": dict(objective="refit", refine=True),
        "init=none + refine": dict(objective="refit", init="none", refine=True, never_worse=False, include_start=False),
        "ORSMA + refine soft_l1": dict(objective="fixed", refine=True, loss="soft_l1"),
    }
    print(f"{args.seeds} seeds per scenario, metaheuristics {it} iterations, population 30")
    header = f"{'scenario':9s} {'method':24s} {'reach':>7s} {'fx err %':>9s} {'pp err px':>10s} {'held-out px':>12s} {'s':>6s}"
    print(header)
    for scenario, spec in SCENARIOS.items():
        table = {m: {"reach": 0, "fx": [], "pp": [], "held": [], "s": []} for m in methods}
        for seed in range(args.seeds):
            rng = np.random.default_rng(1000 + seed)
            truth = np.array(spec["theta"])
            obs = make_views(truth, spec["views"], rng, outliers=spec["outliers"])
            held = make_views(truth, 6, rng)
            t0 = time.perf_counter()
            zhang = zhang_calibrate(obs)
            zhang_s = time.perf_counter() - t0
            for name, kwargs in methods.items():
                if name == "ORSMA + refine soft_l1" and not spec["outliers"]:
                    continue
                t0 = time.perf_counter()
                if name == "OpenCV calibrateCamera":
                    theta, rms, seconds = zhang.theta, zhang.rms, zhang_s
                elif name == "LM from a random start":
                    theta, rms = lm_from_random_start(obs, rng)
                    seconds = time.perf_counter() - t0
                else:
                    res = uwcalib.calibrate(obs, optimizer="orsma", iterations=it, seed=seed, **kwargs)
                    theta, rms, seconds = res.theta, res.rms, time.perf_counter() - t0
                row = table[name]
                row["reach"] += rms <= zhang.rms * (1 + 1e-6)
                row["fx"].append(100 * abs(theta[0] / truth[0] - 1))
                row["pp"].append(float(np.hypot(*(theta[2:4] - truth[2:4]))))
                row["held"].append(holdout_rms(theta, held) if np.all(np.isfinite(theta)) else np.inf)
                row["s"].append(seconds)
        for name, row in table.items():
            if not row["s"]:
                continue
            print(f"{scenario:9s} {name:24s} {row['reach']:>3d}/{args.seeds:<3d} {np.median(row['fx']):9.3g} "
                  f"{np.median(row['pp']):10.3g} {np.median(row['held']):12.4g} {np.median(row['s']):6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
