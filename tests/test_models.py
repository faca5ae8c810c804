"""The lens models (uwcalib.models): OpenCV's reference projections, analytic Jacobians against
finite differences, inverses, and calibrations with each model on real and synthetic fisheye data."""

from __future__ import annotations

import numpy as np
import pytest

import uwcalib
from uwcalib.models import KB4, MODELS, OPENCV5, OPENCV8, Camera
from uwcalib.calib.zhang import fisheye_calibrate, zhang_calibrate

from conftest import data_set

PARAMS = {
    "opencv5": np.array([800.0, 810.0, 640.0, 360.0, -0.28, 0.09, -0.01, 0.0012, -0.0008]),
    "opencv8": np.array([800.0, 810.0, 640.0, 360.0, -0.28, 0.09, -0.01, 0.0012, -0.0008, 0.01, -0.02, 0.003]),
    "kb4": np.array([400.0, 405.0, 640.0, 360.0, 0.02, -0.01, 0.003, -0.001]),
    "ds": np.array([400.0, 402.0, 640.0, 360.0, 0.6, 0.6]),
}
FISHEYE = "urban-ocamcalib-fisheye-6x8"


def _points(seed=0, n=400, wide=False):
    rng = np.random.default_rng(seed)
    points = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.7, 0.7, n), rng.uniform(0.8, 2, n)])
    if wide:  # a quarter of them 93–107° off axis
        side = np.hypot(points[: n // 4, 0], points[: n // 4, 1])
        points[: n // 4, 2] = -rng.uniform(0.05, 0.3, n // 4) * side
    return points


def test_pinhole_models_match_cv2_project_points():
    import cv2

    points = _points()
    for model in (OPENCV5, OPENCV8):
        K, dist = model.to_opencv(PARAMS[model.name])
        # reference: cv2.projectPoints(points, rvec=0, tvec=0, K, dist)
        reference = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)[0].reshape(-1, 2)
        np.testing.assert_allclose(model.project(PARAMS[model.name], points), reference, atol=1e-9)


def test_kb4_matches_cv2_fisheye_project_points():
    import cv2

    points = _points()
    K, D = KB4.to_opencv(PARAMS["kb4"])
    reference = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)[0].reshape(-1, 2)
    np.testing.assert_allclose(KB4.project(PARAMS["kb4"], points), reference, atol=1e-9)


@pytest.mark.parametrize("name", list(MODELS))
def test_analytic_jacobians_match_finite_differences(name):
    model, params = MODELS[name], PARAMS[name]
    points = _points(1, 60, wide=name in ("kb4", "ds"))
    pixels, J_point, J_params, ok = model.jacobians(params, points)
    assert ok.all()
    for i in range(3):
        step = np.zeros(3)
        step[i] = 1e-6
        numeric = (model.project(params, points + step) - model.project(params, points - step)) / 2e-6
        np.testing.assert_allclose(J_point[:, :, i], numeric, rtol=1e-5, atol=1e-4)
    for i in range(model.n_params):
        step = np.zeros(model.n_params)
        step[i] = 1e-6 * max(1.0, abs(params[i]))
        numeric = (model.project(params + step, points) - model.project(params - step, points)) / (2 * step[i])
        np.testing.assert_allclose(J_params[:, :, i], numeric, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("name", list(MODELS))
def test_unproject_inverts_project(name):
    model, params = MODELS[name], PARAMS[name]
    camera = Camera(model, params, (1280, 720))
    u, v = np.meshgrid(np.linspace(100, 1180, 19), np.linspace(60, 660, 11))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    origins, directions = camera.unproject(pixels)
    assert np.all(origins == 0) and np.all(np.isfinite(directions))
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(camera.project(directions), pixels, atol=1e-9)


def test_fisheye_models_see_beyond_90_degrees_and_pinholes_do_not():
    behind_the_side = np.array([[1.0, 0.2, -0.3]])
    for name in ("kb4", "ds"):
        pixel = MODELS[name].project(PARAMS[name], behind_the_side)
        assert np.isfinite(pixel).all()
        _, direction = Camera(MODELS[name], PARAMS[name], (1280, 720)).unproject(pixel)
        np.testing.assert_allclose(direction[0], behind_the_side[0] / np.linalg.norm(behind_the_side), atol=1e-9)
    assert np.isnan(OPENCV5.project(PARAMS["opencv5"], behind_the_side)).all()


def test_joint_problem_sparse_jacobian_matches_finite_differences(synthetic_obs):
    from uwcalib.calib.refine import JointProblem

    obs = synthetic_obs[0].subset(range(4))
    zhang = zhang_calibrate(obs)
    for model, params in ((OPENCV5, zhang.theta), (KB4, np.array([*zhang.theta[:4], 0.0, 0.0, 0.0, 0.0]))):
        problem = JointProblem(obs, model, params)
        x = problem.pack(params, zhang.rvecs, zhang.tvecs)
        J = problem.jacobian(x).toarray()
        for column in range(0, J.shape[1], 3):
            step = np.zeros_like(x)
            step[column] = 1e-6 * max(1.0, abs(x[column]))
            numeric = (problem.residuals(x + step) - problem.residuals(x - step)) / (2 * step[column])
            np.testing.assert_allclose(J[:, column], numeric, rtol=1e-4, atol=1e-3)


def test_opencv5_figures_unchanged_on_the_left_set(left_obs):
    """opencv5 through the model-generic core: the default calibration is never worse than OpenCV's
    own, and lands on its optimum (to the last digits)."""
    res = uwcalib.calibrate(left_obs, iterations=50)
    zhang = zhang_calibrate(left_obs)
    assert res.model == "opencv5" and res.theta.shape == (9,) and res.dist_coeffs.shape == (5,)
    assert res.rms <= zhang.rms and res.rms == pytest.approx(zhang.rms, rel=1e-12)


def _fisheye_obs(name):
    square = 32.5 if name == "fisheye1" else 117.0
    return uwcalib.detect(data_set(f"{FISHEYE}/{name}"), (6, 8), square, quiet=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fisheye1", "fisheye2"])
def test_fisheye_sets_kb4_and_opencv8_at_least_as_good_as_opencv(name):
    obs = _fisheye_obs(name)
    opencv_rational = zhang_calibrate(obs, model=OPENCV8)
    opencv_fisheye, why = fisheye_calibrate(obs)
    kb4 = uwcalib.calibrate(obs, model="kb4", iterations=100, never_worse=False)  # our own search + LM only
    rational = uwcalib.calibrate(obs, model="opencv8", iterations=50)
    pinhole = uwcalib.calibrate(obs, model="opencv5", iterations=50)
    ds = uwcalib.calibrate(obs, model="ds", iterations=100)
    if opencv_fisheye is not None:
        assert kb4.rms <= opencv_fisheye.rms * 1.001
    assert rational.rms <= opencv_rational.rms * 1.001
    assert ds.rms < pinhole.rms and kb4.rms < pinhole.rms
    assert pinhole.model_warnings and "kb4" in pinhole.model_warnings[0]  # the wrong model says so
    assert not kb4.model_warnings


def _kb4_set_cv2_fisheye_cannot_start(seed=3):
    """12 synthetic views through a 175° Kannala–Brandt lens, 0.3 px noise: cv2.fisheye.calibrate
    fails on them ("Too few image points can be undistorted to estimate the initial pose")."""
    from uwcalib.synth.scene import corner_observations

    truth = Camera(KB4, np.array([330.0, 330.5, 645.0, 355.0, 0.02, -0.01, 0.003, -0.0005]), (1280, 720))
    return corner_observations(truth, 12, np.random.default_rng(seed), max_tilt_deg=60), truth


#: the seeds of the from-no-start tests: 4 of the 10 they used to run (seed 7 is the one that once
#: ended in the double sphere's higher basin); the 20-seed figures are benchmarks/bench_models.py
#: --basins' (docs/models.md), and test_ds_lands_in_the_lowest_basin_from_any_of_them checks the
#: mechanism without a seed
SEEDS = (0, 3, 7, 9)


@pytest.mark.slow
def test_kb4_from_no_start_reaches_one_optimum_where_cv2_fisheye_fails():
    obs, truth = _kb4_set_cv2_fisheye_cannot_start()
    assert fisheye_calibrate(obs)[0] is None  # OpenCV's fisheye calibration cannot start here
    results = [uwcalib.calibrate(obs, model="kb4", iterations=60, seed=seed) for seed in SEEDS]
    rms = np.array([r.rms for r in results])
    assert rms.max() - rms.min() <= 1e-6 * rms.min()  # every seed: the same optimum
    best = results[int(np.argmin(rms))]
    assert abs(best.theta[0] / truth.params[0] - 1) < 0.002 and np.hypot(*(best.theta[2:4] - truth.params[2:4])) < 1.0
    assert best.reference is None and "cv2.fisheye" in best.reference_note


def test_files_round_trip_every_model(tmp_path, synthetic_obs):
    from uwcalib.outputs import calibfile

    obs = synthetic_obs[0]
    for name in ("opencv8", "kb4", "ds"):
        res = uwcalib.calibrate(obs, model=name, iterations=20, refine=False)
        for suffix in (".yaml", ".json"):
            path = tmp_path / f"{name}{suffix}"
            res.save(path)
            record = calibfile.load(path)
            assert record["camera_model"] == name
            np.testing.assert_allclose(record["params"], res.theta, rtol=1e-12)
        if name != "ds":
            ros = tmp_path / f"{name}-ost.yaml"
            calibfile.save_ros(res, ros)
            back = calibfile.load(ros)
            assert back["camera_model"] == name
            np.testing.assert_allclose(back["params"], res.theta, rtol=1e-12)
    import cv2

    fs = cv2.FileStorage(str(tmp_path / "kb4.yaml"), cv2.FILE_STORAGE_READ)  # OpenCV reads the fisheye nodes
    assert fs.getNode("camera_model").string() == "kb4" and fs.getNode("distortion_model").string() == "equidistant"
    assert fs.getNode("fisheye_distortion_coefficients").mat().size == 4
    # no node a cv2.undistort user would read: cv2.fisheye's k1..k4 are not k1 k2 p1 p2
    assert fs.getNode("distortion_coefficients").empty()
    for name, node in (("opencv8", "rational_polynomial"), ("ds", "double_sphere")):
        fs = cv2.FileStorage(str(tmp_path / f"{name}.yaml"), cv2.FILE_STORAGE_READ)
        assert fs.getNode("distortion_model").string() == node
    assert fs.getNode("distortion_coefficients").empty()  # ds: OpenCV has no such model


def test_older_files_with_cx_cy_and_a_fisheye_distortion_coefficients_node_still_load(tmp_path, synthetic_obs):
    """Files of uwcalib before one principal-point name (cx cy for kb4 and ds) and before the
    fisheye node of its own: read as they were meant."""
    import json

    from uwcalib.outputs import calibfile

    res = uwcalib.calibrate(synthetic_obs[0], model="kb4", iterations=5, refine=False)
    path = tmp_path / "kb4.json"
    res.save(path)
    record = json.loads(path.read_text())
    record["parameters"] = {{"u0": "cx", "v0": "cy"}.get(k, k): v for k, v in record["parameters"].items()}
    record["distortion_coefficients"] = record.pop("fisheye_distortion_coefficients")
    old = tmp_path / "old.json"
    old.write_text(json.dumps(record))
    np.testing.assert_array_equal(calibfile.load(old)["params"], res.theta)
    assert not res.verdict.ok  # 5 iterations, no refinement: recorded as not trusted, so load refuses it ...
    with pytest.raises(uwcalib.InputError, match="recorded as not trusted"):
        uwcalib.load(old)
    assert uwcalib.load(old, force=True).param_names[2:4] == ("u0", "v0")  # ... unless forced


def test_model_auto_picks_by_held_out_error(synthetic_obs):
    obs = synthetic_obs[0]
    progress = []
    res = uwcalib.calibrate(obs, model="auto", iterations=20, auto_models=("opencv5", "kb4"), progress=progress.append)
    folds = int(uwcalib.CalibrationConfig().auto_validate.split(":")[1])
    assert progress == [line for i, name in enumerate(("opencv5", "kb4"), 1)  # each candidate and fold, labelled
                        for line in [f"model auto: candidate {i}/2 {name}, all {obs.n_views} views"]
                        + [f"model auto: candidate {i}/2 {name}, held-out fold {f}/{folds}" for f in range(1, folds + 1)]]
    rows = {r["model"]: r for r in res.model_selection}
    assert set(rows) == {"opencv5", "kb4"} and all(np.isfinite(r["held_out_rms"]) for r in rows.values())
    best = min(rows.values(), key=lambda r: r["held_out_rms"])["held_out_rms"]
    chosen = rows[res.model]
    assert chosen["held_out_rms"] <= best * 1.01  # the winner, or a tie won by fewer parameters
    assert "held-out rms" in res.summary()


@pytest.mark.slow
def test_undistorting_a_kb4_calibration_straightens_the_fisheye2_rows(tmp_path):
    import cv2

    from test_diagnostics import _line_residual
    from uwcalib.cli import main

    obs = _fisheye_obs("fisheye2")
    res = uwcalib.calibrate(obs, model="kb4", iterations=60)
    calib = tmp_path / "kb4.yaml"
    res.save(calib)
    folder = data_set(f"{FISHEYE}/fisheye2")
    names = list(obs.names)
    assert main(["undistort", str(calib), *[str(folder / n) for n in names], "--out", str(tmp_path / "flat"),
                 "--alpha", "1", "-q"]) == 0
    curved, straight = [], []
    for name, before in zip(names, obs.image_points):
        after = uwcalib.detection.detect_corners(cv2.imread(str(tmp_path / "flat" / name), cv2.IMREAD_GRAYSCALE),
                                                 (6, 8), "auto")[0]
        if after is not None:
            curved.append(_line_residual(before, (6, 8)))
            straight.append(_line_residual(after, (6, 8)))
    # over the views found again: the rows' deviation from straight lines drops ≥ 5× (a board seen
    # head-on near the centre is nearly straight already; its own ratio is smaller)
    ratios = np.array(curved) / np.array(straight)
    assert len(ratios) >= 3 and np.sum(curved) >= 5 * np.sum(straight) and np.median(ratios) >= 5, ratios


@pytest.mark.slow
def test_rendered_kb4_fisheye_calibrates_to_its_ground_truth(tmp_path):
    """synth --model kb4 --fov 170 (small, 10 views), then calibrate --model kb4 with its defaults."""
    from uwcalib.calib.scoring import GroundTruth
    from uwcalib.synth import SynthSpec, synthesize

    synthesize(tmp_path, SynthSpec(seed=1, views=10, holdout_views=0, water="none", model="kb4", fov=170.0,
                                   image_size=(960, 540)))
    obs = uwcalib.detect(tmp_path, (9, 6), 30.0, quiet=True)
    truth = GroundTruth.of_folder(tmp_path, (9, 6), 30.0)
    res = uwcalib.calibrate(obs, model="kb4", iterations=100, ground_truth=truth)
    assert res.ground_truth["fx_error_pct"] <= 0.1 and res.ground_truth["pp_error_px"] <= 1.0, res.ground_truth


@pytest.mark.slow
def test_ds_from_no_start_reaches_one_optimum_on_fisheye1():
    """The wide model from the image size alone, several seeds: one optimum on the real fisheye1 set.
    The double sphere has three minima there (ξ ≈ 1.97, 0.027, −0.028, within 4e-5 in rms: one
    valley of the unified model's curve, :func:`uwcalib.models.ds.other_basins`); the refinement
    tries them all, so neither the seed nor the machine's rounding chooses."""
    obs = _fisheye_obs("fisheye1")
    results = [uwcalib.calibrate(obs, model="ds", iterations=50, seed=seed) for seed in SEEDS]
    rms = np.array([r.rms for r in results])
    assert rms.max() - rms.min() <= 1e-6 * rms.min(), rms
    xi = np.array([r.camera.params[4] for r in results])
    assert xi.max() - xi.min() < 0.01, xi  # one basin, not several of nearly the same rms


def test_ds_lands_in_the_lowest_basin_from_any_of_them():
    """Machine-independent: the joint LM started in each of the double sphere's basins on fisheye1
    (no search, so no seed or rounding decides), then :func:`uwcalib.calib.refine.lowest_basin`: every
    one ends at the same, lowest minimum."""
    from uwcalib.models import DS
    from uwcalib.calib.objective import ReprojectionObjective
    from uwcalib.calib.refine import lowest_basin
    from uwcalib.calib.pose_refit import RefitObjective
    from uwcalib.calib.refine import least_squares_refine

    obs = _fisheye_obs("fisheye1")
    free = np.ones(6, bool)
    w, h = obs.image_size
    basins = [(1000.0, 1.97, 0.002), (346.0, 0.027, 0.673), (327.0, -0.028, 0.655)]  # (f, ξ, α) measured
    local, final = [], []
    for f, xi, alpha in basins:
        start = np.array([f, f, w / 2, h / 2, xi, alpha])
        rvecs, tvecs = RefitObjective(obs, None, None, metric="rms", model=DS).poses(start)
        p, r, t = least_squares_refine(obs, DS, start, rvecs, tvecs, free=free)
        local.append(ReprojectionObjective(obs, r, t, "rms", DS).metrics(p)["rms"])
        final.append(lowest_basin(obs, DS, p, r, t, free, local[-1]))
    local = np.array(local)
    assert local.max() - local.min() > 1e-6 * local.min(), local  # distinct minima to choose from
    for p, _, _, rms, note in final:
        assert abs(rms - local.min()) <= 1e-7 * local.min(), (rms, local)
        assert "basins" in note
        assert abs(p[4] - final[0][0][4]) < 0.01  # the same ξ: the same camera


def test_fixed_parameters_stay_fixed_and_bad_combinations_are_refused(synthetic_obs):
    from uwcalib import InputError

    obs = synthetic_obs[0]
    res = uwcalib.calibrate(obs, model="kb4", fix=("k3", "k4"), iterations=20)
    assert np.all(res.theta[6:] == 0.0) and not res.camera.free[6:].any()  # OpenCV's all-free fit may not replace it
    res5 = uwcalib.calibrate(obs, init="none", fix=("k3",), iterations=20)
    assert res5.theta[6] == 0.0
    with pytest.raises(InputError, match="refit"):
        uwcalib.calibrate(obs, model="kb4", objective="fixed", iterations=5)
    with pytest.raises(InputError, match="choose a model"):
        uwcalib.calibrate(obs, model="auto", fix=("k3",), iterations=5)


def test_points_beyond_a_kb4_fold_have_no_pixel():
    params = np.array([400.0, 405.0, 640.0, 480.0, 0.02, -0.01, 0.003, -0.001])  # θd stops growing near 1.85 rad
    inside, beyond = np.sin(1.5), np.sin(2.0)
    pixels = KB4.project(params, np.array([[inside, 0.0, np.cos(1.5)], [beyond, 0.0, np.cos(2.0)]]))
    assert np.isfinite(pixels[0]).all() and np.isnan(pixels[1]).all()
