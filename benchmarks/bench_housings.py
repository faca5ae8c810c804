"""Refractive housings against the pinhole that absorbs refraction (issue: flat and dome ports).

    .venv/bin/python benchmarks/bench_housings.py [--seeds 5] [--part all|flat|water|dome|starts|speed]

flat   — synthetic flat port (10 mm … 50 mm to the glass, 8 mm acrylic, fresh water), a wide
         (fx 1000 px) and a narrow (fx 2400 px) lens on 1280x960 with k1 = −0.05, k2 = 0.01:
         20 training views at 0.5–1.5 m (40 mm squares; narrow: 16.7), 20 test views at 2–4 m
         (120 mm squares; narrow: 50),
         0.3 px noise. Each camera's held-out rms (poses by PnP through it) on the far views, and
         the 3-D error of the corners those poses place (mm); the true camera's as the floor.
         Fits: OpenCV's pinhole (opencv5), the flat port with the geometry given (lens free), and
         the flat port with d free as well.
board  — the flat part again with a 12x9 training board of 30 mm squares (twice the corners, more
         of the image): how much of the 3-D error is the calibration's noise.
water  — the same, the test views in sea water (n 1.345): the pinhole as calibrated, the flat
         model re-evaluated with n_water = 1.345 (no recalibration), the truth.
dome   — the shared sixer51 set: joint air + water dome fit (offset, Jacobian and jackknife σ);
         4-fold held-out rms against the pinhole's; an underwater-only all-free fit.
starts — LM from random starts in the search box against a global search (ORSMA, refit
         objective) + LM, on the flat port (d free) and the anchored dome: success rate and time.
speed  — compiled forward projection per 48-corner view on one core; calibration times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import DATA


def _poses_error(camera, obs, true_poses):
    """(held-out rms px, median 3-D corner error mm) of views posed by PnP through ``camera``."""
    import cv2

    from uwcalib.calib.objective import ReprojectionObjective
    from uwcalib.calib.scoring import pnp_poses

    poses = pnp_poses(camera, obs)
    rms = ReprojectionObjective(obs, *poses, "rms", camera.model).metrics(camera.params)["rms"]
    errors = []
    for obj, rvec, tvec, (R, t) in zip(obs.object_points, *poses, true_poses):
        placed = obj @ cv2.Rodrigues(rvec)[0].T + tvec
        errors.append(np.linalg.norm(placed - (obj @ R.T + t), axis=1))
    return rms, float(np.median(np.concatenate(errors)))


def _flat_sets(fx, d, seed, n_water_test=1.333, noise_px=0.3, pattern=(9, 6), square=40.0):
    from uwcalib.models import Camera, get_model
    from uwcalib.synth import FlatPort
    from uwcalib.synth.scene import corner_views

    lens = Camera(get_model("opencv5"), [fx, fx, 640.0, 480.0, -0.05, 0.01, 0.0, 0.0, 0.0], (1280, 960))
    port = FlatPort(distance=d, thickness=8.0, n_glass=1.49, n_water=1.333)
    rng = np.random.default_rng(seed)
    scale = 1000.0 / fx  # the boards fill as much of a narrow lens's image
    train, _ = corner_views(lens, 20, rng, pattern=pattern, square=square * scale, port=port, distance=(500, 1500),
                            noise_px=noise_px)
    test_port = FlatPort(distance=d, thickness=8.0, n_glass=1.49, n_water=n_water_test)
    test, test_poses = corner_views(lens, 20, rng, square=120.0 * scale, port=test_port, distance=(2000, 4000),
                                    noise_px=noise_px)
    return lens, port, test_port, train, test, test_poses


def part_flat(seeds, water_change=False, noise_px=0.3, pattern=(9, 6), square=40.0):
    import uwcalib
    from uwcalib.calib.housings import with_water
    from uwcalib.synth import housed

    label = "water change (test in n 1.345)" if water_change else "flat port, train 0.5–1.5 m, test 2–4 m"
    label += f", training board {pattern[0]}x{pattern[1]} of {square:g} mm squares"
    print(f"\n== {label}, corner noise {noise_px:g} px: far held-out rms px / median 3-D corner error mm, "
          f"median over {seeds} seeds ==")
    print(f"{'lens':>7s} {'d mm':>5s} | {'truth':>15s} | {'pinhole':>15s} | {'flat, d given':>15s} | "
          f"{'flat, d free':>15s} | d free: estimate ± σ")
    for fx in (1000.0, 2400.0):
        for d in (10.0, 30.0, 50.0):
            rows = {k: [] for k in ("truth", "pinhole", "given", "free")}
            estimates = []
            for seed in range(seeds):
                lens, port, test_port, train, test, poses = _flat_sets(fx, d, seed, 1.345 if water_change else 1.333,
                                                                       noise_px, pattern, square)
                geometry = {"port_distance": d, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
                pinhole = uwcalib.calibrate(train, optimizer="zhang").camera
                given = uwcalib.calibrate(train, housing="flat", port=geometry)
                free = uwcalib.calibrate(train, housing="flat", port=geometry, free=("d",))
                cameras = {"truth": housed(lens, test_port), "pinhole": pinhole, "given": given.camera,
                           "free": free.camera}
                if water_change:
                    cameras["given"] = with_water(given.camera, 1.345)
                    cameras["free"] = with_water(free.camera, 1.345)
                for key, camera in cameras.items():
                    rows[key].append(_poses_error(camera, test, poses))
                estimates.append((free.theta[9], free.std_theta[9]))
            cells = [f"{np.median([r[0] for r in rows[k]]):7.4f} /{np.median([r[1] for r in rows[k]]):6.2f}"
                     for k in ("truth", "pinhole", "given", "free")]
            est = np.array(estimates)
            ratio = np.median([r[1] for r in rows["given"]]) / np.median([r[1] for r in rows["pinhole"]])
            print(f"{fx:7.0f} {d:5.0f} | " + " | ".join(cells)
                  + f" | {np.median(est[:, 0]):.1f} ± {np.median(est[:, 1]):.1f} (spread {est[:, 0].std():.1f})"
                  + f" | 3-D flat (d given) / pinhole {ratio:.2f}")


def part_flat_k1k2(seeds):
    """The wide lens again, both models' distortion restricted to k1, k2 (k3, p1, p2 held at 0 —
    the synthetic lens's true values, and a common choice behind a flat port): OpenCV's pinhole with
    CALIB_FIX_K3 | CALIB_ZERO_TANGENT_DIST, the flat model with fix=("k3", "p1", "p2")."""
    import cv2

    import uwcalib
    from uwcalib.models import Camera, get_model
    from uwcalib.synth import housed

    print(f"\n== flat port, wide lens, distortion k1, k2 only (both models), noise 0.3 px: far held-out rms px / "
          f"3-D mm, median over {seeds} seeds ==")
    opencv5 = get_model("opencv5")
    for d in (10.0, 30.0, 50.0):
        rows = {k: [] for k in ("truth", "pinhole", "flat")}
        for seed in range(seeds):
            lens, _, test_port, train, test, poses = _flat_sets(1000.0, d, seed)
            geometry = {"port_distance": d, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
            _, K, dist, _, _ = cv2.calibrateCamera([o.astype(np.float32) for o in train.object_points],
                                                   [i.astype(np.float32) for i in train.image_points], train.image_size,
                                                   None, None, flags=cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST)
            cameras = {"truth": housed(lens, test_port),
                       "pinhole": Camera(opencv5, opencv5.from_opencv(K, dist.ravel()), train.image_size),
                       "flat": uwcalib.calibrate(train, housing="flat", port=geometry, fix=("k3", "p1", "p2")).camera}
            for key, camera in cameras.items():
                rows[key].append(_poses_error(camera, test, poses))
        med = {k: (np.median([r[0] for r in v]), np.median([r[1] for r in v])) for k, v in rows.items()}
        print(f"d {d:4.0f} mm | " + " | ".join(f"{k} {m[0]:.4f} / {m[1]:5.2f}" for k, m in med.items())
              + f" | flat / pinhole 3-D {med['flat'][1] / med['pinhole'][1]:.2f}")


def part_dome():
    import uwcalib
    root = DATA / "sixer51-underwater-dome-8x6"
    water = uwcalib.detect(root / "underwater", pattern=(8, 6), square=30.0, quiet=True)
    air = uwcalib.detect(root / "air", pattern=(8, 6), square=30.0, quiet=True)
    geometry = {"r_inner": 43.552, "r_outer": 47.302, "n_glass": 1.495, "n_water": 1.333}
    print("\n== sixer51 dome: joint air + water fit (opencv5 lens; offset = dome centre in the camera frame, mm) ==")
    t0 = time.perf_counter()
    joint = uwcalib.calibrate(water, housing="dome", air=air, port=geometry, jackknife=True, validate="kfold:4")
    seconds = time.perf_counter() - t0
    c, s_jac, s_jk = joint.theta[9:12], joint.std_theta[9:12], joint.housing["std_jackknife"][9:12]
    print(f"offset ({c[0]:+.2f}, {c[1]:+.2f}, {c[2]:+.2f}) mm; 1-σ Jacobian ({s_jac[0]:.2f}, {s_jac[1]:.2f}, "
          f"{s_jac[2]:.2f}), jackknife ({s_jk[0]:.2f}, {s_jk[1]:.2f}, {s_jk[2]:.2f}) — jackknife / Jacobian "
          f"{np.median(s_jk / s_jac):.1f}×")
    pinhole = uwcalib.calibrate(water, optimizer="zhang", validate="kfold:4")
    print(f"rms on the water views: dome {joint.rms:.4f} px, pinhole {pinhole.rms:.4f} px; 4-fold held-out rms: "
          f"dome {joint.validation['held_out_rms']:.4f} px, pinhole {pinhole.validation['held_out_rms']:.4f} px "
          f"(the air views in every fold); air views rms {joint.housing['air_rms']:.4f} px")
    print(f"(fit + jackknife + 4 folds: {seconds:.1f} s)")
    loose = uwcalib.calibrate(water, housing="dome", port=geometry, free=("offset",))
    print(f"underwater only, offset free: offset ({', '.join(f'{v:+.1f}' for v in loose.theta[9:12])}) mm, "
          f"verdict: {loose.verdict}")


def part_starts(n_starts, seeds):
    """LM from random starts against ORSMA + LM."""
    import uwcalib
    from uwcalib.calib.refine import JointProblem, least_squares_refine

    print(f"\n== LM from {n_starts} random starts vs ORSMA (refit objective) + LM ==")
    _, _, _, train, _, _ = _flat_sets(1000.0, 30.0, 0)
    geometry = {"port_distance": 30.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
    best = uwcalib.calibrate(train, housing="flat", port=geometry, free=("d",))
    cases = [("flat, d free", train, None, best, geometry, ("d",))]
    root = DATA / "sixer51-underwater-dome-8x6"
    water = uwcalib.detect(root / "underwater", pattern=(8, 6), square=30.0, quiet=True)
    air = uwcalib.detect(root / "air", pattern=(8, 6), square=30.0, quiet=True)
    dome_geometry = {"r_inner": 43.552, "r_outer": 47.302, "n_glass": 1.495, "n_water": 1.333}
    cases.append(("dome + air", water, air, uwcalib.calibrate(water, housing="dome", air=air, port=dome_geometry),
                  dome_geometry, ("offset",)))
    for name, obs, air_obs, reference, geo, free_names in cases:
        model = reference.camera.model
        free = reference.camera.free
        lb, ub = model.tight_box(reference.start, obs.image_size)
        rng = np.random.default_rng(0)
        from uwcalib.calib.housings import _joined, housing_start

        joined, mask = _joined(obs, air_obs)
        port_free = free.copy()
        port_free[:model.n_lens] = False
        variants = {}
        for label, randomised in (("port random, lens from OpenCV", port_free), ("everything random", free)):
            lm_rms, t0 = [], time.perf_counter()
            for _ in range(n_starts):
                start = reference.start.copy()
                start[randomised] = rng.uniform(lb[randomised], ub[randomised])
                params0, (rv, tv), air_poses, _, _ = housing_start(obs, air_obs, model, start[model.n_lens:])
                params0[randomised] = start[randomised]
                all_r = np.concatenate([rv, air_poses[0]]) if air_obs is not None else rv
                all_t = np.concatenate([tv, air_poses[1]]) if air_obs is not None else tv
                p, r, t = least_squares_refine(joined, model, params0, all_r, all_t, free=free, air=mask,
                                               method="normal")
                problem = JointProblem(joined, model, p, free, mask)
                residuals = problem.residuals(problem.pack(p, r, t)).reshape(-1, 2)[~mask[problem.view]]
                lm_rms.append(float(np.sqrt(np.mean(residuals ** 2) * 2)))
            variants[label] = (lm_rms, (time.perf_counter() - t0) / n_starts)
        global_rms, t0 = [], time.perf_counter()
        for seed in range(seeds):
            res = uwcalib.calibrate(obs, housing=model.housing, air=air_obs, port=geo, free=free_names,
                                    optimizer="orsma", iterations=40, population=20, seed=seed)
            global_rms.append(res.rms)
        global_seconds = (time.perf_counter() - t0) / seeds
        best = min(reference.rms, *global_rms, *(v for values, _ in variants.values() for v in values))
        hit = lambda values: sum(v <= best * (1 + 1e-6) for v in values)  # noqa: E731
        print(f"{name}: best rms {best:.6f} px (LM from uwcalib's start: {reference.rms:.6f})")
        for label, (values, seconds) in variants.items():
            print(f"  LM from {n_starts} random starts ({label}, in the tight box): {hit(values)}/{n_starts} reach it "
                  f"(worst {max(values):.6f} px; {seconds:.2f} s each)")
        print(f"  ORSMA 40x20 + LM (population seeded with uwcalib's start; tight box): {hit(global_rms)}/{seeds} reach it (worst "
              f"{max(global_rms):.6f} px; {global_seconds:.1f} s each)")


def part_speed():
    import uwcalib
    from uwcalib.models import Camera, get_model
    from uwcalib.models.housing import port_vector
    from uwcalib.models.kernels import score_kernels
    from uwcalib.calib.objective import ReprojectionObjective

    print("\n== speed (one core, serial kernels) ==")
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-300, 300, 48), rng.uniform(-200, 200, 48), rng.uniform(600, 1500, 48)])
    for kind in ("flat", "dome"):
        model = get_model(f"opencv5+{kind}")
        params = np.concatenate([[1000.0, 1000.0, 640.0, 480.0, -0.05, 0.01, 0, 0, 0],
                                 port_vector(kind, {"dome_x": 1.0, "dome_z": 5.0} if kind == "dome" else None)])
        cols = [np.ascontiguousarray(points[:, i]) for i in range(3)] + [np.zeros(48), np.zeros(48)]
        kernel = score_kernels(model.code)[1]
        batch = np.ascontiguousarray(np.tile(params, (200, 1)))
        view_start = np.array([0, 48])
        kernel(model.code, batch, *cols, view_start, 2)
        t0 = time.perf_counter()
        for _ in range(20):
            kernel(model.code, batch, *cols, view_start, 2)
        per_view = (time.perf_counter() - t0) / (20 * 200) * 1e6
        print(f"{kind}: forward projection {per_view:.1f} µs per 48-corner view")
    _, _, _, train, _, _ = _flat_sets(1000.0, 30.0, 0)
    geometry = {"port_distance": 30.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
    for free in ((), ("d",)):
        uwcalib.calibrate(train, housing="flat", port=geometry, free=free)
        t0 = time.perf_counter()
        uwcalib.calibrate(train, housing="flat", port=geometry, free=free)
        print(f"flat-port calibration, 20 views, free {free or 'lens only'}: {time.perf_counter() - t0:.2f} s")
    root = DATA / "sixer51-underwater-dome-8x6"
    water = uwcalib.detect(root / "underwater", pattern=(8, 6), square=30.0, quiet=True)
    air = uwcalib.detect(root / "air", pattern=(8, 6), square=30.0, quiet=True)
    geometry = {"r_inner": 43.552, "r_outer": 47.302, "n_glass": 1.495, "n_water": 1.333}
    uwcalib.calibrate(water, housing="dome", air=air, port=geometry)
    t0 = time.perf_counter()
    uwcalib.calibrate(water, housing="dome", air=air, port=geometry)
    print(f"joint air + water dome calibration, sixer51 (25 + 13 views): {time.perf_counter() - t0:.2f} s")
    t0 = time.perf_counter()
    uwcalib.calibrate(water, optimizer="zhang")
    print(f"(OpenCV's pinhole calibration of the 25 water views: {time.perf_counter() - t0:.2f} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--part", default="all",
                        choices=("all", "flat", "k1k2", "board", "water", "dome", "starts", "speed"))
    args = parser.parse_args()
    if args.part in ("all", "speed"):
        part_speed()
    if args.part in ("all", "flat"):
        part_flat(args.seeds)
        part_flat(args.seeds, noise_px=0.0)  # the models' own error, without the noise's
        part_flat_k1k2(args.seeds)
    if args.part == "k1k2":
        part_flat_k1k2(args.seeds)
    if args.part in ("all", "board"):  # a board with twice the corners, covering more of the image
        part_flat(args.seeds, pattern=(12, 9), square=30.0)
    if args.part in ("all", "water"):
        part_flat(args.seeds, water_change=True)
        part_flat(args.seeds, water_change=True, noise_px=0.0)
    if args.part in ("all", "dome"):
        part_dome()
    if args.part in ("all", "starts"):
        part_starts(args.starts, args.seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
