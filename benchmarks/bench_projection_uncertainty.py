"""Is the predicted projection uncertainty right, does advise help, is a split half within the noise?

    .venv/bin/python benchmarks/bench_projection_uncertainty.py [--realisations 200] [--part synthetic advise split]

synthetic — a known camera per model (opencv5, opencv8, kb4, ds; 1280x720), 14 fixed views
  (uwcalib.synth.scene.sample_poses), N realisations of 0.3 px Gaussian corner noise, each
  re-solved by the joint LM. The empirical 1-σ (worst direction) of the projection of the world
  points seen at a 24-column grid of pixels (carried into each solution's frame by the boards:
  uncertainty.shifted_projection) against the predicted 1-σ from ONE noisy realisation's own
  solution and its own σ estimate (what a user gets), at the median corner distance and at 4× it.
  Prints the ratio predicted/empirical: median and worst over the image; also without the frame
  shift, and the delete-one-view jackknife of that one realisation.
advise — the shared underwater set (sixer51 dome, 25 views, opencv5 by OpenCV + joint LM): the
  uncertainty per coverage cell at the median corner distance and at infinity, where the empty
  cells rank, the top-3 suggestions (scored at infinity, advise's default); then each
  suggestion taken as a synthetic view (its corners through the calibrated camera + noise at the
  calibration's σ, 20 noise seeds), re-solved, and the measured drop of the worst 1-σ against
  the predicted one; the same for the three together. Also the jackknife on the real views.
split — the OpenCV left set, odd and even views calibrated separately; their projection
  difference against the combined uncertainty (uwcalib.difference).
housing — once refractive housings exist (uwcalib.models.housing_model; skipped before): opencv5
  behind a dome and a flat port (non-central rays), the lens free and the port fixed, the same
  prediction-against-realisations check, and what ignoring the port (the bare lens) costs at 0.5-4 m.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from _common import DATA, LEFT

UNDERWATER = DATA / "sixer51-underwater-dome-8x6" / "underwater"
THETAS = {"opencv5": None,  # uwcalib.synth.dataset.DEFAULT_THETA
          "opencv8": [1000.0, 1005.0, 645.0, 355.0, -0.28, 0.09, -0.01, 0.0012, -0.0008, 0.01, 0.0, 0.0],
          "kb4": [600.0, 600.0, 640.0, 360.0, 0.02, -0.01, 0.002, -0.0005],
          "ds": [350.0, 350.0, 640.0, 360.0, 0.3, 0.6]}


def _grid(camera, cols):
    from uwcalib.calib.uncertainty import image_grid

    uu, vv = np.meshgrid(*image_grid(camera.image_size, cols))
    return np.column_stack([uu.ravel(), vv.ravel()])


def _within(ratio, tolerance: float = 0.2) -> float:
    """The fraction of ``ratio`` within 1 − tolerance … 1 / (1 − tolerance) (0.8–1.25 for 20 %)."""
    return float(np.mean((ratio >= 1 - tolerance) & (ratio <= 1 / (1 - tolerance))))


def synthetic(realisations: int, rng) -> None:
    import uwcalib
    from uwcalib.calib import uncertainty as U
    from uwcalib.detection.images import board_points
    from uwcalib.core.geometry import rvecs_from_rotations
    from uwcalib.models import Camera, get_model
    from uwcalib.calib.refine import least_squares_refine
    from uwcalib.synth.dataset import DEFAULT_THETA
    from uwcalib.synth.scene import project_points, sample_poses

    board = board_points((9, 6), 30.0)
    print(f"== synthetic: 14 views, 0.3 px noise, {realisations} realisations; 1-sigma worst direction, "
          "ratio = predicted / empirical over a 24x14 pixel grid")
    print("  'one noisy solution': predicted from one realisation's own solution and sigma estimate (what a user gets);")
    print("  'truth': predicted at the true camera and poses with sigma 0.3 (mrcal's test); worst = farthest from 1")
    print("  'in 20%': the fraction of the grid where the ratio is within 0.8-1.25")
    print(f"{'model':8s} {'distance':>9s} {'median':>7s} {'worst':>7s} {'min':>6s} {'max':>6s} {'in 20%':>6s}  "
          f"{'truth: median':>13s} {'worst':>6s} {'in 20%':>6s}  {'no frame shift: median':>22s}  "
          f"{'jackknife/pred median':>21s}")
    for name, theta in THETAS.items():
        camera = Camera(get_model(name), DEFAULT_THETA if theta is None else theta, (1280, 720))
        poses = sample_poses(14, camera, camera.image_size, (9, 6), 30.0, 30.0, rng)
        R = np.stack([p[0] for p in poses])
        t = np.stack([p[1] for p in poses])
        r0 = rvecs_from_rotations(R)
        exact = [project_points(board @ Ri.T + ti, camera) for Ri, ti in zip(R, t)]

        def noisy():
            return uwcalib.Observations([board] * 14, [p + rng.normal(0, 0.3, p.shape) for p in exact], camera.image_size)

        first = noisy()
        params, r1, t1 = least_squares_refine(first, camera.model, camera.params, r0, t)
        solved = Camera(camera.model, params, camera.image_size)
        cov = U.calibration_covariance(first, solved, r1, t1)["covariance"]
        exact_obs = uwcalib.Observations([board] * 14, exact, camera.image_size)
        cov_truth = U.calibration_covariance(exact_obs, camera, r0, t, sigma_px=0.3)["covariance"]
        solutions = [least_squares_refine(noisy(), camera.model, camera.params, r0, t) for _ in range(realisations)]
        pixels = _grid(camera, 24)
        board_distance = U.typical_distance(first, r1, t1)
        for distance in (board_distance, 4 * board_distance):
            q = np.stack([U.shifted_projection(camera, p, r0, t, r, tt, pixels, distance) for p, r, tt in solutions])
            d = q - q.mean(axis=0)
            empirical = U.worst_direction_stdev(np.einsum("kni,knj->nij", d, d) / (len(q) - 1))
            predicted = U.worst_direction_stdev(U.projection_covariance(solved, cov, pixels, distance))
            ratio = predicted / empirical
            worst = ratio[np.argmax(np.abs(np.log(ratio)))]
            truth = U.worst_direction_stdev(U.projection_covariance(camera, cov_truth, pixels, distance)) / empirical
            truth_worst = truth[np.argmax(np.abs(np.log(truth)))]
            naive_q = np.stack([camera.model.project(p, U.ray_points(camera, pixels, distance)) for p, _, _ in solutions])
            nd = naive_q - naive_q.mean(axis=0)
            naive_emp = U.worst_direction_stdev(np.einsum("kni,knj->nij", nd, nd) / (len(q) - 1))
            naive = U.worst_direction_stdev(U.projection_covariance(solved, cov, pixels, distance, frame_shift=False))
            coarse = pixels[::7]
            jack = U.worst_direction_stdev(U.jackknife_projection(first, solved, r1, t1, coarse, distance))
            jack_ratio = jack / U.worst_direction_stdev(U.projection_covariance(solved, cov, coarse, distance))
            print(f"{name:8s} {distance:9.4g} {np.median(ratio):7.3f} {worst:7.3f} {ratio.min():6.3f} {ratio.max():6.3f} "
                  f"{_within(ratio):6.1%}  {np.median(truth):13.3f} {truth_worst:6.3f} {_within(truth):6.1%}  "
                  f"{np.median(naive / naive_emp):22.3f}  {np.median(jack_ratio):21.3f}")


def advise_underwater(rng, seeds: int = 20) -> None:
    import uwcalib
    from uwcalib.calib import uncertainty as U
    from uwcalib.outputs.advise import advise, format_advice, worst_uncertainty
    from uwcalib.core.geometry import rvecs_from_rotations
    from uwcalib.models import Camera
    from uwcalib.calib.refine import least_squares_refine

    if not UNDERWATER.is_dir():
        print(f"== advise: skipped, {UNDERWATER} not found (set UWCALIB_DATA)")
        return
    obs = uwcalib.detect(UNDERWATER, (8, 6), 30.0, quiet=True)
    res = uwcalib.calibrate(obs, optimizer="zhang", seed=0)
    camera = res.camera
    cov = res.covariance["covariance"]
    board = U.typical_distance(obs, res.rvecs, res.tvecs)
    print(f"\n== advise: {UNDERWATER.name}, {obs.n_views} views, opencv5, rms {res.rms:.4g} px (OpenCV's), "
          f"corner sigma {res.covariance['sigma_px']:.3g} px, median corner distance {board:.4g} mm")
    empty = res.coverage["empty_cells"]
    for distance in (board, np.inf):
        grid = U.uncertainty_map(camera, cov, distance)
        print(U.format_map(grid, empty_cells=empty))
        cells = U.cell_summary(grid)
        order = np.argsort(-cells.ravel())
        ranks = [int(np.flatnonzero(order == r * cells.shape[1] + c)[0]) + 1 for c, r in empty]
        covered = np.ones(cells.shape, bool)
        for c, r in empty:
            covered[r, c] = False
        print(f"  empty cells {empty}: ranks {ranks} of {cells.size} by the cell's max 1-sigma; the highest cell is "
              f"{tuple(int(x) for x in np.unravel_index(order[0], cells.shape)[::-1])}; mean of the cells' max: empty "
              f"{cells[~covered].mean():.3g} px, covered {cells[covered].mean():.3g} px")
    advice = advise(obs, camera, res.rvecs, res.tvecs)
    print(format_advice(advice))
    in_empty = [tuple(s["cell"]) in {tuple(e) for e in empty} for s in advice["suggestions"]]
    print(f"suggestions in an empty cell: {in_empty}")
    sigma = res.covariance["sigma_px"]
    cases = [[s] for s in advice["suggestions"]] + [advice["suggestions"]]
    print(f"taking the suggested views (synthetic corners through the calibrated camera + {sigma:.3g} px noise, "
          f"{seeds} seeds), re-solving, measuring the worst 1-sigma:")
    for case in cases:
        views = [(advice["board"], s["pixels"], s["R"], s["t"]) for s in case]
        predicted = advice["worst_px"] - worst_uncertainty(obs, camera, res.rvecs, res.tvecs, advice["distance"], sigma,
                                                           views)
        measured = []
        for _ in range(seeds):
            pixels = [camera.project(advice["board"] @ s["R"].T + s["t"]) + rng.normal(0, sigma, s["pixels"].shape)
                      for s in case]
            grown = uwcalib.Observations([*obs.object_points, *[advice["board"]] * len(case)],
                                         [*obs.image_points, *pixels], obs.image_size)
            r0 = np.vstack([res.rvecs, rvecs_from_rotations(np.stack([s["R"] for s in case]))])
            t0 = np.vstack([res.tvecs, np.stack([s["t"] for s in case])])
            params, r, t = least_squares_refine(grown, camera.model, camera.params, r0, t0)
            after = Camera(camera.model, params, camera.image_size)
            measured.append(advice["worst_px"] - worst_uncertainty(grown, after, r, t, advice["distance"]))
        measured = np.array(measured)
        label = "+".join(str(advice["suggestions"].index(s) + 1) for s in case)
        print(f"  view(s) {label:6s}: predicted drop {predicted:.3g} px, measured {measured.mean():.3g} px "
              f"(range {measured.min():.3g}-{measured.max():.3g}); measured/predicted {measured.mean() / predicted:.3f}")
    pixels = _grid(camera, 12)
    jack = U.worst_direction_stdev(U.jackknife_projection(obs, camera, res.rvecs, res.tvecs, pixels, board))
    ratio = jack / U.worst_direction_stdev(U.projection_covariance(camera, cov, pixels, board))
    print(f"jackknife over the {obs.n_views} real views / predicted, at {board:.4g} mm: median {np.median(ratio):.3g}, "
          f"range {ratio.min():.3g}-{ratio.max():.3g} (noise alone would give ~1: the rest is what the model misses)")


def split_half() -> None:
    import uwcalib
    from uwcalib.calib import uncertainty as U
    from uwcalib.outputs.difference import format_difference, projection_difference

    if not LEFT.is_dir():
        print(f"== split: skipped, {LEFT} not found (set UWCALIB_DATA)")
        return
    obs = uwcalib.detect(LEFT, (9, 6), 1.0, detector="classic", quiet=True)
    halves = [list(range(0, obs.n_views, 2)), list(range(1, obs.n_views, 2))]
    results = [uwcalib.calibrate(obs.subset(h), optimizer="zhang") for h in halves]
    board = U.typical_distance(obs.subset(halves[0]), results[0].rvecs, results[0].tvecs)
    print(f"\n== split: {LEFT.name}, views {[obs.names[i] for i in halves[0]]} vs {[obs.names[i] for i in halves[1]]}, "
          f"opencv5; rms {results[0].rms:.4g} / {results[1].rms:.4g} px (OpenCV's); distances in squares")
    diff = projection_difference(results[0].camera, results[1].camera, [board, 4 * board, np.inf],
                                 results[0].covariance["covariance"], results[1].covariance["covariance"])
    print(format_difference(diff))


#: the ports of the housing part (the geometry of tests/test_housing.py on main)
PORTS = {"flat": {"port_distance": 25.0, "port_tilt_x": 0.03, "port_tilt_y": -0.02, "glass_thickness": 8.0,
                  "n_glass": 1.49, "n_water": 1.333},
         "dome": {"dome_x": 1.5, "dome_y": -2.0, "dome_z": 6.0, "r_inner": 43.552, "r_outer": 47.302,
                  "n_glass": 1.495, "n_water": 1.333}}


def housing(realisations: int, rng) -> None:
    import uwcalib
    from uwcalib import models
    from uwcalib.calib import uncertainty as U
    from uwcalib.detection.images import board_points
    from uwcalib.outputs.difference import projection_difference
    from uwcalib.core.geometry import rvecs_from_rotations
    from uwcalib.calib.refine import least_squares_refine
    from uwcalib.synth.scene import sample_poses

    if not hasattr(models, "housing_model"):
        print("\n== housing: skipped, this uwcalib has no refractive housings yet")
        return
    from uwcalib.models.housing import port_vector

    lens = [900.0, 905.0, 642.0, 478.0, -0.08, 0.02, 0.0, 0.001, -0.0008]
    board = board_points((9, 6), 30.0)
    print(f"\n== housing: opencv5 behind a port, 12 views, 0.3 px noise, {realisations} realisations, lens free, port "
          "fixed; ratio = predicted (at the truth) / empirical, 8x6 grid, at the median corner distance")
    for kind, port in PORTS.items():
        model = models.housing_model("opencv5", kind)
        free = np.zeros(model.n_params, bool)
        free[:len(lens)] = True
        camera = models.Camera(model, np.concatenate([lens, port_vector(kind, port)]), (1280, 960), free)
        poses = sample_poses(12, camera, camera.image_size, (9, 6), 30.0, 30.0, rng)
        R = np.stack([p[0] for p in poses])
        t = np.stack([p[1] for p in poses])
        r0 = rvecs_from_rotations(R)
        exact = [camera.project(board @ Ri.T + ti) for Ri, ti in zip(R, t)]
        obs = uwcalib.Observations([board] * 12, exact, camera.image_size)
        cov = U.calibration_covariance(obs, camera, r0, t, sigma_px=0.3)["covariance"]
        distance = U.typical_distance(obs, r0, t)
        pixels = _grid(camera, 8)
        predicted = U.worst_direction_stdev(U.projection_covariance(camera, cov, pixels, distance))
        solutions = [least_squares_refine(uwcalib.Observations([board] * 12, [p + rng.normal(0, 0.3, p.shape)
                                                                              for p in exact], camera.image_size),
                                          model, camera.params, r0, t, free=free) for _ in range(realisations)]
        q = np.stack([U.shifted_projection(camera, p, r0, t, r, tt, pixels, distance) for p, r, tt in solutions])
        d = q - q.mean(axis=0)
        ratio = predicted / U.worst_direction_stdev(np.einsum("kni,knj->nij", d, d) / (len(q) - 1))
        bare = models.Camera(model.lens_model, lens, camera.image_size)
        diff = projection_difference(camera, bare, [500.0, 1000.0, 2000.0, 4000.0], cols=16)
        costs = ", ".join(f"{row['distance']:g} mm {row['median_px']:.3g} px" for row in diff["rows"])
        print(f"{kind:5s} distance {distance:.4g} mm: median predicted 1-sigma {np.median(predicted):.3g} px; ratio "
              f"median {np.median(ratio):.3f}, range {ratio.min():.3f}-{ratio.max():.3f}, in 20% {_within(ratio):.1%}")
        print(f"      the bare lens against the housing (median |dq|, implied transformation removed): {costs}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realisations", type=int, default=200)
    parser.add_argument("--part", nargs="+", default=["synthetic", "advise", "split", "housing"],
                        choices=["synthetic", "advise", "split", "housing"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    if "synthetic" in args.part:
        synthetic(args.realisations, rng)
    if "advise" in args.part:
        advise_underwater(rng)
    if "split" in args.part:
        split_half()
    if "housing" in args.part:
        housing(args.realisations, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
