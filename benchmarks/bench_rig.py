"""Rig calibration against OpenCV's stereo recipes on the same corners (issue 24).

1. OpenCV's sample pairs (``opencv-samples-chessboard-9x6``, left01.jpg ↔ right01.jpg, 13 pairs):
   training rms (OpenCV's definition over both cameras' corners) and the epipolar error of
   ``stereo_calib.cpp`` (the distance of each undistorted corner from its partner's epipolar line,
   px; mean and rms over both images) of
   - ``stereoCalibrate`` with ``CALIB_USE_INTRINSIC_GUESS`` from each camera's ``calibrateCamera``
     (the joint LM over both lenses, R, T and the poses of the joint captures),
   - the tutorial recipe: ``calibrateCamera`` per camera, then ``stereoCalibrate`` with
     ``CALIB_FIX_INTRINSIC`` (R, T alone),
   - ``uwcalib.calibrate_rig``.
2. Simulated rigs (:func:`uwcalib.synth.rig.simulate_rig`: two 1280×960 cameras 300 mm apart
   converging 4.6°, a 9×6 board of 40 mm squares, 0.25 px noise, 26 captures of which half show the
   board in both cameras; 5 random rigs), in air and behind flat ports (8 mm acrylic at 20 mm, in
   water; OpenCV's recipes fit pinholes to the refracted corners, uwcalib the housing with the
   port's known geometry): baseline and rotation error against the truth, and the length error of
   40 scale bars of 1 m at 1–4 m, triangulated from clean pixels (so the error is the
   calibration's), each rig's bars by the same triangulation (:meth:`uwcalib.rig.Rig.triangulate`).
   OpenCV's recipes use each camera's views for ``calibrateCamera`` and the joint captures for
   ``stereoCalibrate``; uwcalib every capture in one adjustment (and, to see what the captures of
   one camera bring, the joint captures alone).

    .venv/bin/python benchmarks/bench_rig.py [--rigs 5] [--water/--no-water] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import DATA  # noqa: E402

PAIRS = DATA / "opencv-samples-chessboard-9x6"
PORT = {"port_distance": 20.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}


def _f32(points):
    return [np.asarray(p, np.float32) for p in points]


def opencv_recipes(captures, sizes):
    """{recipe: (rms, M1, D1, M2, D2, R, T)} of OpenCV's two recipes on ``captures``."""
    import cv2

    names = list(captures)
    single = {}
    for n in names:
        obj = [o for o in captures[n][0] if o is not None]
        img = [p for p in captures[n][1] if p is not None]
        _, K, D, _, _ = cv2.calibrateCamera(_f32(obj), _f32(img), tuple(sizes[n]), None, None)
        single[n] = (K, D)
    joint = [i for i in range(len(captures[names[0]][1])) if all(captures[n][1][i] is not None for n in names)]
    obj = _f32([captures[names[0]][0][i] for i in joint])
    img1 = _f32([captures[names[0]][1][i] for i in joint])
    img2 = _f32([captures[names[1]][1][i] for i in joint])
    out = {}
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    for recipe, flags in (("stereoCalibrate USE_INTRINSIC_GUESS", cv2.CALIB_USE_INTRINSIC_GUESS),
                          ("tutorial (per camera, then FIX_INTRINSIC)", cv2.CALIB_FIX_INTRINSIC)):
        (K1, D1), (K2, D2) = single[names[0]], single[names[1]]
        rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(obj, img1, img2, K1.copy(), D1.copy(), K2.copy(),
                                                              D2.copy(), tuple(sizes[names[0]]), flags=flags,
                                                              criteria=criteria)
        out[recipe] = (float(rms), K1, D1.ravel(), K2, D2.ravel(), R, T.ravel())
    return out, joint


def _rig_of(names, K1, D1, K2, D2, R, T, sizes):
    from uwcalib import theta_from_opencv
    from uwcalib.models import Camera, get_model
    from uwcalib.rig import Rig

    model = get_model("opencv5")
    cams = {names[0]: Camera(model, theta_from_opencv(K1, D1[:5]), sizes[names[0]]),
            names[1]: Camera(model, theta_from_opencv(K2, D2[:5]), sizes[names[1]])}
    return Rig(names=list(names), cameras=cams, extrinsics={names[0]: (np.eye(3), np.zeros(3)), names[1]: (R, T)},
               rms=float("nan"))


def epipolar_error(captures, joint, K1, D1, K2, D2, R, T):
    """stereo_calib.cpp's check: each corner undistorted (P = its camera matrix), its distance from
    the epipolar line of its partner, px; → (mean, rms) over both images' corners."""
    import cv2

    from uwcalib.rig.files import skew

    names = list(captures)
    F = np.linalg.inv(K2).T @ skew(T) @ R @ np.linalg.inv(K1)
    distances = []
    for i in joint:
        u1 = cv2.undistortPoints(captures[names[0]][1][i].reshape(-1, 1, 2), K1, D1, P=K1).reshape(-1, 2)
        u2 = cv2.undistortPoints(captures[names[1]][1][i].reshape(-1, 1, 2), K2, D2, P=K2).reshape(-1, 2)
        h1, h2 = np.column_stack([u1, np.ones(len(u1))]), np.column_stack([u2, np.ones(len(u2))])
        for a, b, Fm in ((h1, h2, F), (h2, h1, F.T)):  # lines in image 2 of image-1 points, and back
            lines = a @ Fm.T
            distances.append(np.abs((lines * b).sum(axis=1)) / np.hypot(lines[:, 0], lines[:, 1]))
    d = np.concatenate(distances)
    return float(d.mean()), float(np.sqrt((d ** 2).mean()))


def real_pairs():
    from uwcalib.rig import calibrate_rig
    from uwcalib.rig.pairing import captures_from_folders

    if not PAIRS.is_dir():
        print(f"skipped the real pairs: {PAIRS} is absent (set UWCALIB_DATA)")
        return
    captures, sizes, labels, pairing = captures_from_folders({"left": PAIRS / "left", "right": PAIRS / "right"},
                                                             (9, 6), 25.0)
    print(f"OpenCV's sample pairs ({pairing.how}), 9x6, 25 mm squares")
    recipes, joint = opencv_recipes(captures, sizes)
    t0 = time.perf_counter()
    rig = calibrate_rig(captures, sizes, capture_names=labels)
    seconds = time.perf_counter() - t0
    rows = [(name, rms, *epipolar_error(captures, joint, K1, D1, K2, D2, R, T))
            for name, (rms, K1, D1, K2, D2, R, T) in recipes.items()]
    K1, D1 = rig.cameras["left"].to_opencv()
    K2, D2 = rig.cameras["right"].to_opencv()
    rows.append((f"uwcalib.calibrate_rig ({seconds:.1f} s)", rig.rms,
                 *epipolar_error(captures, joint, K1, D1, K2, D2, *rig.extrinsics["right"])))
    print(f"  {'method':<44s} {'rms px':>9s} {'epipolar mean px':>17s} {'epipolar rms px':>16s}")
    for name, rms, mean, rms_e in rows:
        print(f"  {name:<44s} {rms:9.6f} {mean:17.6f} {rms_e:16.6f}")
    print(f"  baseline {rig.baseline('right'):.4f} mm ± {rig.sigma_baseline['right']:.3g} (1σ), rotation "
          f"{rig.rotation_deg('right'):.4f}° ± {rig.sigma_rotation_deg['right']:.3g}°; verdict: {rig.verdict}")
    best = min(r[1] for r in rows[:-1])
    print(f"  ratios (uwcalib / stereoCalibrate USE_INTRINSIC_GUESS): rms {rows[-1][1] / rows[0][1]:.6f}, epipolar "
          f"mean {rows[-1][2] / rows[0][2]:.4f}; uwcalib rms ≤ OpenCV's best: {rows[-1][1] <= best * (1 + 1e-9)}")


def _rig_errors(rig, sim, bars):
    """(baseline error mm, rotation error deg, length error rms % over the bars, predicted 1σ length % (rms over the bars))."""
    import cv2

    R, t = rig.extrinsics["right"]
    R0, t0 = sim.extrinsics["right"]
    rotation = float(np.degrees(np.linalg.norm(cv2.Rodrigues(R @ R0.T)[0])))
    baseline = float(np.linalg.norm(t) - np.linalg.norm(t0))
    ends = bars.reshape(-1, 3)
    pixels = {n: sim.cameras[n].project(ends @ sim.extrinsics[n][0].T + sim.extrinsics[n][1]) for n in sim.names}
    a = {n: px[0::2] for n, px in pixels.items()}
    b = {n: px[1::2] for n, px in pixels.items()}
    lengths, sigma = rig.lengths(a, b, sigma_px=0.0)  # clean pixels: the calibration's σ alone
    true = np.linalg.norm(bars[:, 0] - bars[:, 1], axis=1)
    error = 100.0 * np.sqrt(np.mean((lengths / true - 1.0) ** 2))
    predicted = 100.0 * np.sqrt(np.mean((sigma / true) ** 2)) if rig.covariance is not None else float("nan")
    return baseline, rotation, error, predicted


def visible_bars(sim, bars):
    """The bars (n, 2, 3) whose both ends are inside both cameras' images (as a measured fish must be)."""
    ends = bars.reshape(-1, 3)
    inside = np.ones(len(ends), bool)
    for n in sim.names:
        uv = sim.cameras[n].project(ends @ sim.extrinsics[n][0].T + sim.extrinsics[n][1])
        w, h = sim.cameras[n].image_size
        inside &= np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= h - 1)
    return bars[inside.reshape(-1, 2).all(axis=1)]


def simulated(n_rigs: int, water: bool, seed: int):
    from uwcalib.rig import calibrate_rig
    from uwcalib.synth.rig import default_cameras, scale_bars, simulate_rig

    where = "behind flat ports (8 mm acrylic at 20 mm), in water" if water else "in air"
    print(f"\nsimulated rigs {where}: 300 mm baseline, converging 4.6°, 9x6 board of 40 mm, 0.25 px, "
          f"{n_rigs} rigs (seed {seed})")
    root = np.random.SeedSequence(seed)
    table = {}
    for k, child in enumerate(root.spawn(n_rigs)):
        rng = np.random.default_rng(child)
        cameras = default_cameras(housing="flat" if water else None, port=PORT if water else None, rng=rng)
        n_captures = int(rng.integers(24, 31))
        sim = simulate_rig(rng, cameras, n_captures=n_captures, both_fraction=0.5)
        bars = visible_bars(sim, scale_bars(rng, 200, 1000.0, (1000.0, 4000.0), cameras_centre=[150.0, 0.0, 0.0]))[:40]
        sizes = {n: c.image_size for n, c in sim.cameras.items()}
        recipes, joint = opencv_recipes(sim.captures, sizes)
        for name, (rms, K1, D1, K2, D2, R, T) in recipes.items():
            rig = _rig_of(sim.names, K1, D1, K2, D2, R, T, sizes)
            table.setdefault(name, []).append((rms, *_rig_errors(rig, sim, bars)))
        t0 = time.perf_counter()
        rig = calibrate_rig(sim.captures, sizes, housing="flat" if water else None, port=PORT if water else None)
        seconds = time.perf_counter() - t0
        joint_sq = sum(np.nansum(rig.per_capture_rms[n][joint] ** 2) * 54 for n in rig.names)
        joint_rms = float(np.sqrt(joint_sq / (2 * 54 * len(joint))))
        table.setdefault("uwcalib.calibrate_rig", []).append((joint_rms, *_rig_errors(rig, sim, bars)))
        only = {n: ([sim.captures[n][0][i] for i in joint], [sim.captures[n][1][i] for i in joint]) for n in sim.names}
        rig_joint = calibrate_rig(only, sizes, housing="flat" if water else None, port=PORT if water else None)
        table.setdefault("uwcalib, joint captures only", []).append((rig_joint.rms, *_rig_errors(rig_joint, sim, bars)))
        print(f"  rig {k}: {n_captures} captures, {len(joint)} joint; calibrate_rig {seconds:.1f} s, rms over all "
              f"corners {rig.rms:.4f} px; verdict: {rig.verdict}")
    print(f"  {'method':<44s} {'rms(joint) px':>13s} {'|Δbaseline| mm':>15s} {'Δrotation °':>12s} "
          f"{'length err rms %':>17s} {'(per rig)':<40s} {'pred. 1σ %':>10s}")
    medians = {}
    for name, rows in table.items():
        rows = np.array(rows)
        medians[name] = float(np.median(rows[:, 3]))
        per_rig = " ".join(f"{v:.3f}" for v in rows[:, 3])
        pred = f"{np.median(rows[:, 4]):10.3f}" if np.isfinite(rows[:, 4]).all() else f"{'-':>10s}"
        print(f"  {name:<44s} {np.median(rows[:, 0]):13.4f} {np.median(np.abs(rows[:, 1])):15.4f} "
              f"{np.median(rows[:, 2]):12.4f} {medians[name]:8.3f} (med) {per_rig:<40s} {pred}")
    ours = np.array(table["uwcalib.calibrate_rig"])[:, 3]
    opencv = {n: np.array(rows)[:, 3] for n, rows in table.items() if not n.startswith("uwcalib")}
    better_name = min(opencv, key=lambda n: medians[n])
    ratio = ours / opencv[better_name]
    print(f"  length error, uwcalib / OpenCV's better recipe ({better_name}): medians {medians['uwcalib.calibrate_rig'] / medians[better_name]:.3f}; "
          f"per rig {' '.join(f'{r:.2f}' for r in ratio)} (median {np.median(ratio):.3f}, uwcalib lower on "
          f"{int((ratio < 1).sum())} of {len(ratio)}); worst rig {ours.max():.3f} % vs {opencv[better_name].max():.3f} %")
    predicted = np.array(table["uwcalib.calibrate_rig"])[:, 4]
    print(f"  uwcalib's predicted 1σ length (rms over rigs) {np.sqrt(np.mean(predicted ** 2)):.3f} % vs the empirical "
          f"length error (rms over rigs) {np.sqrt(np.mean(ours ** 2)):.3f} %")
    return table


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--water", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args(argv)
    real_pairs()
    simulated(args.rigs, False, args.seed)
    if args.water:
        simulated(args.rigs, True, args.seed)


if __name__ == "__main__":
    main()
