"""The lens models: accuracy on the real sets against OpenCV's own models, and kernel speed inside
an optimiser loop, on an idle machine and with another process keeping one core busy.

    .venv/bin/python benchmarks/bench_models.py [--speed-only | --table-only | --seeds-only | --basins]

(a) Per data set and model: uwcalib's rms (default calibration: search + joint LM) beside
    OpenCV's own fit of the same model to the same corners (cv2.calibrateCamera, with
    CALIB_RATIONAL_MODEL for opencv8; cv2.fisheye.calibrate for kb4), and the 4-fold held-out rms
    (views dealt round-robin, each fold's pose by PnP, the whole pipeline re-run per fold).
(c) The wide models from no start (init none), 10 seeds, on 12 synthetic views through a 175°
    Kannala-Brandt lens (0.3 px noise; the test set on which cv2.fisheye.calibrate cannot start):
    the rms each seed ends at, and for ds its ξ and how far apart its distinct optima project.
(d) The same on the real fisheye sets (`--basins`): ds from 20 seeds on fisheye1 and 10 on
    fisheye2, kb4 from 10 on fisheye1 (50 iterations each): rms and ξ per seed and how many seeds
    share the lowest optimum (the double sphere's basins, issue 21; docs/models.md).
(b) The fixed-pose objective of every model inside an ORSMA run (P = 30, 200 iterations, the
    fisheye1 corners): M point-projections/s of the objective calls, for the serial kernel (the
    one calibrate uses at this size) and the parallel one — idle, then with a busy-loop process
    pinned to nothing (the OS puts it on one of the two cores).
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np

from _common import DATA

SETS = [
    ("opencv left", "opencv-samples-chessboard-9x6/left", (9, 6), 1.0, "classic"),
    ("underwater dome", "sixer51-underwater-dome-8x6/underwater", (8, 6), 30.0, "classic"),
    ("fisheye1", "urban-ocamcalib-fisheye-6x8/fisheye1", (6, 8), 32.5, "auto"),
    ("fisheye2", "urban-ocamcalib-fisheye-6x8/fisheye2", (6, 8), 117.0, "auto"),
]
MODELS = ("opencv5", "opencv8", "kb4", "ds")


def accuracy_table() -> None:
    import uwcalib
    from uwcalib.calib.diagnostics import cross_validate
    from uwcalib.calib.zhang import fisheye_calibrate, zhang_calibrate

    print("(a) rms px (OpenCV's own fit of the model to the same corners in brackets); "
          "4-fold held-out rms px; seconds of the uwcalib calibration")
    print(f"{'data set':<16s} " + "  ".join(f"{m:>34s}" for m in MODELS))
    for label, folder, pattern, square, detector in SETS:
        path = DATA / folder
        if not path.is_dir():
            print(f"{label:<16s} (missing: {path})")
            continue
        obs = uwcalib.detect(path, pattern, square, detector=detector, quiet=True)
        cells = []
        for model in MODELS:
            if model in ("opencv5", "opencv8"):
                opencv = f"{zhang_calibrate(obs, model=model).rms:.4f}"
            elif model == "kb4":
                fe, _ = fisheye_calibrate(obs)
                opencv = "fails" if fe is None else f"{fe.rms:.4f}"
            else:
                opencv = "—"
            t0 = time.perf_counter()
            res = uwcalib.calibrate(obs, model=model)
            seconds = time.perf_counter() - t0
            held = cross_validate(obs, 4, lambda fold, m=model: uwcalib.calibrate(fold, model=m))["held_out_rms"]
            cells.append(f"{res.rms:7.4f} ({opencv:>6s}) held {held:7.4f} {seconds:5.1f}s")
        print(f"{label:<16s} " + "  ".join(f"{c:>34s}" for c in cells), flush=True)


def _busy(stop) -> None:  # pragma: no cover - a load generator
    x = 0.0
    while not stop.is_set():
        for i in range(100000):
            x += i * 1e-9


def kernel_speed(loaded: bool) -> None:
    import uwcalib
    from uwcalib import optim
    from uwcalib.models import get_model
    from uwcalib.models.kernels import score_kernels
    from uwcalib.calib.objective import ReprojectionObjective, metric_code
    from uwcalib.calib.pose_refit import RefitObjective
    from uwcalib.calib.zhang import fisheye_calibrate

    obs = uwcalib.detect(DATA / "urban-ocamcalib-fisheye-6x8/fisheye1", (6, 8), 32.5, quiet=True)
    fe, _ = fisheye_calibrate(obs)
    stop = multiprocessing.Event()
    worker = None
    if loaded:
        worker = multiprocessing.Process(target=_busy, args=(stop,), daemon=True)
        worker.start()
        time.sleep(0.5)
    try:
        print(f"(b) objective inside an ORSMA loop, P=30, 200 iterations, {obs.n_points} corners, "
              f"{'another process busy on one core' if loaded else 'idle machine'}")
        print(f"    {'model':<8s} {'kernel':<9s} {'M proj/s':>9s} {'µs/call':>8s}")
        for name in MODELS:
            model = get_model(name)
            lb, ub, start = model.fov_box(obs.image_size)
            fixed = ReprojectionObjective(obs, fe.rvecs, fe.tvecs, "mean", model)
            for variant, kernel in (("serial", score_kernels(model.code)[1]), ("parallel", score_kernels(model.code)[0])):
                seconds, calls = 0.0, 0

                def f(X):
                    nonlocal seconds, calls
                    t0 = time.perf_counter()
                    out = kernel(model.code, np.ascontiguousarray(X), *fixed._columns, fixed.view_start,
                                 metric_code("mean"))
                    seconds += time.perf_counter() - t0
                    calls += 1
                    return out

                f(np.tile(start, (30, 1)))  # compile
                seconds, calls = 0.0, 0
                optim.minimize("orsma", f, lb, ub, iterations=200, population=30, seed=0)
                per_s = calls * 30 * fixed.n_points / seconds
                print(f"    {name:<8s} {variant:<9s} {per_s / 1e6:9.1f} {seconds / calls * 1e6:8.1f}", flush=True)
        refit = RefitObjective(obs, None, None, "mean", model=get_model("kb4"))
        lb, ub, start = get_model("kb4").fov_box(obs.image_size)
        X = lb + np.random.default_rng(0).random((30, 8)) * (ub - lb)
        refit(X)
        t0 = time.perf_counter()
        for _ in range(20):
            refit(X)
        print(f"    kb4 refit objective (poses from ray homographies, {refit.steps} Gauss-Newton steps): "
              f"{(time.perf_counter() - t0) / 20 * 1e3:.1f} ms per population of 30", flush=True)
        t0 = time.perf_counter()
        uwcalib.calibrate(obs, model="kb4", init="none")
        print(f"    calibrate --model kb4 --init none --refine on fisheye1: {time.perf_counter() - t0:.1f} s", flush=True)
    finally:
        stop.set()
        if worker is not None:
            worker.join(timeout=5)


def seeds_from_no_start() -> None:
    import uwcalib
    from uwcalib.models import KB4, Camera
    from uwcalib.calib.scoring import projection_difference
    from uwcalib.synth.scene import corner_observations

    truth = Camera(KB4, np.array([330.0, 330.5, 645.0, 355.0, 0.02, -0.01, 0.003, -0.0005]), (1280, 720))
    obs = corner_observations(truth, 12, np.random.default_rng(3), max_tilt_deg=60)
    print("(c) init none, 10 seeds, 12 synthetic views through a 175° Kannala-Brandt lens")
    for model in ("kb4", "ds"):
        results = [uwcalib.calibrate(obs, model=model, seed=seed) for seed in range(10)]
        rms = np.array([r.rms for r in results])
        optima = {}
        for r in results:
            optima.setdefault(round(r.rms, 6), r)
        print(f"    {model:<4s} rms per seed: {' '.join(f'{v:.6f}' for v in rms)}  "
              f"({len(optima)} distinct, spread {100 * (rms.max() / rms.min() - 1):.3f} %)")
        if model == "ds" and len(optima) > 1:
            (low, a), (high, b) = sorted(optima.items())[:2]
            print(f"    ds optima: rms {low:.6f} (xi {a.theta[4]:.3f}) and {high:.6f} (xi {b.theta[4]:.3f}); "
                  f"{projection_difference(a.camera, b.camera):.2f} px apart (RMS over the image); "
                  f"from the truth {projection_difference(truth, a.camera):.2f} / {projection_difference(truth, b.camera):.2f} px")


def basins_on_real_sets(iterations: int = 50) -> None:
    import uwcalib

    print(f"(d) init none, {iterations} iterations, on the real fisheye sets: rms (9 decimals) and, for ds, xi per seed")
    for model, name, seeds in (("ds", "fisheye1", 20), ("ds", "fisheye2", 10), ("kb4", "fisheye1", 10)):
        _, folder, pattern, square, detector = next(s for s in SETS if s[0] == name)
        if not (DATA / folder).is_dir():
            print(f"    {name}: skipped, {DATA / folder} not found (set UWCALIB_DATA)")
            continue
        obs = uwcalib.detect(DATA / folder, pattern, square, detector=detector, quiet=True)
        t0 = time.perf_counter()
        results = [uwcalib.calibrate(obs, model=model, iterations=iterations, seed=seed) for seed in range(seeds)]
        seconds = (time.perf_counter() - t0) / seeds
        rms = np.array([r.rms for r in results])
        lowest = rms.min()
        at_lowest = int(np.sum(rms - lowest <= 1e-6 * lowest))
        xi = f"  xi {' '.join(f'{r.theta[4]:.4f}' for r in results)}" if model == "ds" else ""
        print(f"    {model:<4s} {name}: {at_lowest} of {seeds} seeds at the lowest optimum (rms {lowest:.9f}; "
              f"spread {rms.max() / lowest - 1:.1e}){xi}  [{seconds:.1f} s per seed]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed-only", action="store_true")
    parser.add_argument("--table-only", action="store_true")
    parser.add_argument("--seeds-only", action="store_true")
    parser.add_argument("--basins", action="store_true", help="only (d), the real fisheye sets from 10-20 seeds")
    args = parser.parse_args()
    if args.basins:
        basins_on_real_sets()
        return
    if args.seeds_only:
        seeds_from_no_start()
        return
    if not args.speed_only:
        accuracy_table()
        seeds_from_no_start()
    if not args.table_only:
        kernel_speed(loaded=False)
        kernel_speed(loaded=True)


if __name__ == "__main__":
    main()
