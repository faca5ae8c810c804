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
3. With ``--rendered``, rendered rigs (:func:`uwcalib.synth.rendered_rig.synthesize_rig`, as
   ``uwcalib synth --rig`` makes them: 1280×960 images of the same 9×6 board of 40 mm at synth's
   distances, 300 mm baseline, converging 4.6°, half the captures whole in both cameras, the rest
   whole in one only; in air a clean render, in water ``clear`` water behind the same flat port),
   each in a temporary folder: the corners detected once (:func:`uwcalib.rig.pairing.captures_from_folders`),
   then scored as the simulated rigs are, the truth read back from ``rig_ground_truth.json`` and
   each camera's ``ground_truth.json``; also the detected corners' error against the exact projections.
   ``--corner-noise`` adds Gaussian noise to the detected corners (the renders' corners are far
   more precise than real images'), the same noisy corners for every method, a table per level
   (``--noise-draws`` draws of it per rig, each a row of the table).

    .venv/bin/python benchmarks/bench_rig.py [--rigs 5] [--water/--no-water] [--seed 0]
        [--no-simulated] [--rendered [--rendered-rigs 5] [--rendered-seed 1] [--views 26] [--corner-noise 0 0.25] [--noise-draws 4]]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import DATA  # noqa: E402

PAIRS = DATA / "opencv-samples-chessboard-9x6"
PORT = {"port_distance": 20.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
#: the rendered rigs' images (the simulated rigs')
RENDER_SIZE = (1280, 960)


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


def _subset(captures, indices):
    """The captures ``indices`` only (every list of each camera: points, pixels and σ where given)."""
    return {n: tuple([part[i] for i in indices] for part in parts) for n, parts in captures.items()}


def _joint_rms(rig, captures, joint):
    """uwcalib's rms over the joint captures' corners (what ``stereoCalibrate`` fits), px."""
    squares = corners = 0
    for n in rig.names:
        counts = np.array([len(captures[n][1][i]) for i in joint])
        squares += np.nansum(rig.per_capture_rms[n][joint] ** 2 * counts)
        corners += counts.sum()
    return float(np.sqrt(squares / corners))


def _score_methods(table, captures, sizes, truth, bars, housing):
    """OpenCV's two recipes and uwcalib (every capture, and the joint captures alone) on the same
    ``captures``, each scored against ``truth`` (names, cameras, extrinsics) on ``bars``; a row per
    method appended to ``table`` → (uwcalib's rig, its seconds, the joint captures)."""
    from uwcalib.rig import calibrate_rig

    recipes, joint = opencv_recipes(captures, sizes)
    for name, (rms, K1, D1, K2, D2, R, T) in recipes.items():
        rig = _rig_of(truth.names, K1, D1, K2, D2, R, T, sizes)
        table.setdefault(name, []).append((rms, *_rig_errors(rig, truth, bars)))
    t0 = time.perf_counter()
    rig = calibrate_rig(captures, sizes, **housing)
    seconds = time.perf_counter() - t0
    table.setdefault("uwcalib.calibrate_rig", []).append((_joint_rms(rig, captures, joint), *_rig_errors(rig, truth, bars)))
    rig_joint = calibrate_rig(_subset(captures, joint), sizes, **housing)
    table.setdefault("uwcalib, joint captures only", []).append((rig_joint.rms, *_rig_errors(rig_joint, truth, bars)))
    return rig, seconds, joint


def _housing(water: bool) -> dict:
    return {"housing": "flat", "port": PORT} if water else {}


def simulated(n_rigs: int, water: bool, seed: int):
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
        rig, seconds, joint = _score_methods(table, sim.captures, sizes, sim, bars, _housing(water))
        print(f"  rig {k}: {n_captures} captures, {len(joint)} joint; calibrate_rig {seconds:.1f} s, rms over all "
              f"corners {rig.rms:.4f} px; verdict: {rig.verdict}")
    _print_table(table)
    return table


def _print_table(table, digits: int = 3):
    """The methods' medians over the rigs, the length errors per rig, uwcalib against OpenCV's
    better recipe, and uwcalib's predicted 1σ length against the error found."""
    print(f"  {'method':<44s} {'rms(joint) px':>13s} {'|Δbaseline| mm':>15s} {'Δrotation °':>12s} "
          f"{'length err rms %':>17s} {'(per rig)':<40s} {'pred. 1σ %':>10s}")
    medians = {}
    for name, rows in table.items():
        rows = np.array(rows)
        medians[name] = float(np.median(rows[:, 3]))
        per_rig = " ".join(f"{v:.{digits}f}" for v in rows[:, 3])
        pred = f"{np.median(rows[:, 4]):10.{digits}f}" if np.isfinite(rows[:, 4]).all() else f"{'-':>10s}"
        print(f"  {name:<44s} {np.median(rows[:, 0]):13.4f} {np.median(np.abs(rows[:, 1])):15.4f} "
              f"{np.median(rows[:, 2]):12.4f} {medians[name]:8.{digits}f} (med) {per_rig:<40s} {pred}")
    ours = np.array(table["uwcalib.calibrate_rig"])[:, 3]
    opencv = {n: np.array(rows)[:, 3] for n, rows in table.items() if not n.startswith("uwcalib")}
    better_name = min(opencv, key=lambda n: medians[n])
    ratio = ours / opencv[better_name]
    print(f"  length error, uwcalib / OpenCV's better recipe ({better_name}): medians {medians['uwcalib.calibrate_rig'] / medians[better_name]:.3f}; "
          f"per rig {' '.join(f'{r:.2f}' for r in ratio)} (median {np.median(ratio):.3f}, uwcalib lower on "
          f"{int((ratio < 1).sum())} of {len(ratio)}); worst rig {ours.max():.{digits}f} % vs {opencv[better_name].max():.{digits}f} %")
    predicted = np.array(table["uwcalib.calibrate_rig"])[:, 4]
    print(f"  uwcalib's predicted 1σ length (rms over rigs) {np.sqrt(np.mean(predicted ** 2)):.{digits}f} % vs the empirical "
          f"length error (rms over rigs) {np.sqrt(np.mean(ours ** 2)):.{digits}f} %")


@dataclass
class TrueRig:
    """A rendered rig's truth, as :func:`_rig_errors` and :func:`visible_bars` read a simulated
    one: names, cameras[name] (the exact camera of its images: behind the port in water) and
    extrinsics[name] (R, t), x_name = R x_first + t."""

    names: list
    cameras: dict
    extrinsics: dict


def true_rig(folder: Path) -> TrueRig:
    """The truth ``synth --rig`` wrote into ``folder``: rig_ground_truth.json's poses, each camera
    folder's ground_truth.json's camera."""
    from uwcalib.calib.scoring import load_ground_truth
    from uwcalib.models import Camera, get_model
    from uwcalib.rig.truth import RIG_GROUND_TRUTH, load_rig_truth

    poses = load_rig_truth(folder / RIG_GROUND_TRUTH)["poses"]
    cameras = {}
    for name in poses:
        truth = load_ground_truth(folder / name)
        exact = truth["camera_behind_port"] or truth["camera"]
        size = (truth["camera"]["image_width"], truth["camera"]["image_height"])
        cameras[name] = Camera(get_model(exact["model"]), np.asarray(exact["theta"], float), size)
    return TrueRig(list(poses), cameras, poses)


def corner_error(folder: Path, captures) -> float:
    """rms px of the detected corners against the exact projections in ground_truth.json (a view
    whose corners are numbered from the other end compared in that order), over every camera."""
    from uwcalib.calib.scoring import load_ground_truth

    squares = []
    for name, parts in captures.items():
        views = load_ground_truth(folder / name)["views"]
        for found, view in zip(parts[1], views):
            if found is not None:
                exact = np.asarray(view["corners"], float)
                squares.append(min(((found - exact) ** 2).sum(axis=1).mean(),
                                   ((found - exact[::-1]) ** 2).sum(axis=1).mean()))
    return float(np.sqrt(np.mean(squares)))


def board_depths(record) -> np.ndarray:
    """The board centre's depth in the first camera, mm, per capture of rig_ground_truth.json."""
    import cv2

    columns, rows = record["board"]["pattern"]
    centre = np.array([(columns - 1) / 2, (rows - 1) / 2, 0.0]) * record["square"]
    return np.array([(cv2.Rodrigues(np.asarray(c["rvec"], float))[0] @ centre + c["tvec"])[2]
                     for c in record["captures"]])


def with_noise(captures, sigma_px: float, rng):
    """The captures with Gaussian noise of ``sigma_px`` per coordinate added to every corner (and
    without the detector's σ, which no longer describes them); ``sigma_px`` 0: as they are."""
    if sigma_px == 0:
        return captures
    return {n: (parts[0], [None if p is None else p + sigma_px * rng.standard_normal(p.shape) for p in parts[1]])
            for n, parts in captures.items()}


def rendered(n_rigs: int, water: bool, seed: int, views: int, noises=(0.0,), draws: int = 1):
    """``synth --rig`` rigs (rendered images, detected corners) scored as :func:`simulated` scores
    its rigs, once per corner noise of ``noises`` (px, added to the detected corners, ``draws``
    draws of it per rig, each a row; 0: as detected); each rig rendered into a temporary folder,
    deleted after."""
    from uwcalib.rig.pairing import captures_from_folders
    from uwcalib.synth.dataset import SynthSpec
    from uwcalib.synth.rays import FlatPort
    from uwcalib.synth.rendered_rig import RigSpec, synthesize_rig
    from uwcalib.synth.rig import scale_bars

    where = "behind flat ports (8 mm acrylic at 20 mm), in clear water" if water else "in air (a clean render)"
    print(f"\nrendered rigs (synth --rig) {where}: {RENDER_SIZE[0]}x{RENDER_SIZE[1]}, 300 mm baseline, converging "
          f"4.6°, 9x6 board of 40 mm at synth --rig's distances, {views} captures (half whole in both cameras), "
          f"{n_rigs} rigs (seeds {seed}-{seed + n_rigs - 1})")
    port = FlatPort(PORT["port_distance"], PORT["glass_thickness"], 1.0, PORT["n_glass"], PORT["n_water"])
    tables = {noise: {} for noise in noises}
    for k in range(n_rigs):
        spec = SynthSpec(seed=seed + k, views=views, image_size=RENDER_SIZE, square=40.0,
                         water="clear" if water else "none", port=port if water else None)
        with tempfile.TemporaryDirectory(prefix="bench_rig_") as tmp:
            folder = Path(tmp) / "rig"
            t0 = time.perf_counter()
            record = synthesize_rig(folder, spec, RigSpec())
            rendering = time.perf_counter() - t0
            truth = true_rig(folder)
            captures, sizes, _, _ = captures_from_folders({n: folder / n for n in truth.names}, (9, 6), 40.0)
            detected = corner_error(folder, captures)
        rng = np.random.default_rng(seed + k)
        bars = visible_bars(truth, scale_bars(rng, 200, 1000.0, (1000.0, 4000.0), cameras_centre=[150.0, 0.0, 0.0]))[:40]
        found = {n: sum(p is not None for p in captures[n][1]) for n in truth.names}
        depths = board_depths(record)
        print(f"  rig {k}: rendered in {rendering:.0f} s, board centres at {depths.min():.0f}-{depths.max():.0f} mm; "
              f"board found in {', '.join(f'{v} {n}' for n, v in found.items())} views; corner error (detected − "
              f"exact) rms {detected:.4f} px")
        for noise, table in tables.items():
            for _ in range(draws if noise else 1):
                noisy = with_noise(captures, noise, rng)
                rig, seconds, joint = _score_methods(table, noisy, sizes, truth, bars, _housing(water))
                print(f"    corners + {noise:g} px noise: {len(joint)} joint; calibrate_rig {seconds:.1f} s, rms over "
                      f"all corners {rig.rms:.4f} px; verdict: {rig.verdict}")
    for noise, table in tables.items():
        print(f"  corners as detected{f' + {noise:g} px Gaussian noise, {draws} draws a rig' if noise else ''}:")
        _print_table(table, digits=4)
        print("  length error rms over every row: " + "; ".join(
            f"{name} {np.sqrt(np.mean(np.array(rows)[:, 3] ** 2)):.4f} %" for name, rows in table.items()))
    return tables


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--water", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--simulated", action=argparse.BooleanOptionalAction, default=True,
                        help="the real pairs and the simulated rigs (projected corners)")
    parser.add_argument("--rendered", action=argparse.BooleanOptionalAction, default=False,
                        help="rendered rigs too (synth --rig; minutes a rig)")
    parser.add_argument("--rendered-rigs", type=int, default=5)
    parser.add_argument("--rendered-seed", type=int, default=1)
    parser.add_argument("--views", type=int, default=26, help="captures per rendered rig")
    parser.add_argument("--corner-noise", type=float, nargs="+", default=[0.0],
                        help="px of Gaussian noise added to the rendered rigs' detected corners, a table each")
    parser.add_argument("--noise-draws", type=int, default=1, help="draws of each --corner-noise above 0 per rig")
    args = parser.parse_args(argv)
    if args.simulated:
        real_pairs()
        simulated(args.rigs, False, args.seed)
        if args.water:
            simulated(args.rigs, True, args.seed)
    if args.rendered:
        rendered(args.rendered_rigs, False, args.rendered_seed, args.views, args.corner_noise, args.noise_draws)
        if args.water:
            rendered(args.rendered_rigs, True, args.rendered_seed, args.views, args.corner_noise, args.noise_draws)


if __name__ == "__main__":
    main()
