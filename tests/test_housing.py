"""Refractive housings: the flat and dome port models against an independent ray tracer, their
Jacobians, invalid geometry, the renderer sharing them, and calibrations through them."""

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.cli import main
from uwcalib.models import Camera, get_model, housing_model
from uwcalib.models.housing import port_vector
from uwcalib.calib.objective import ReprojectionObjective
from uwcalib.calib.refine import JointProblem
from uwcalib.calib.housings import pinhole_approximation, with_water
from uwcalib.calib.scoring import holdout_rms, pnp_poses
from uwcalib.synth import DomePort, FlatPort, housed
from uwcalib.synth.rays import camera_rays
from uwcalib.synth.scene import corner_views

LENSES = {
    "opencv5": [900.0, 905.0, 642.0, 478.0, -0.08, 0.02, 0.0, 0.001, -0.0008],
    "kb4": [420.0, 421.0, 641.0, 481.0, 0.02, -0.01, 0.003, -0.0005],
}
PORTS = {
    "flat": {"port_distance": 25.0, "port_tilt_x": 0.03, "port_tilt_y": -0.02, "glass_thickness": 8.0,
             "n_glass": 1.49, "n_water": 1.333},
    "dome": {"dome_x": 1.5, "dome_y": -2.0, "dome_z": 6.0, "r_inner": 43.552, "r_outer": 47.302, "n_glass": 1.495,
             "n_water": 1.333},
}
SIZE = (1280, 960)


def _camera(lens, kind):
    model = housing_model(lens, kind)
    return Camera(model, np.concatenate([LENSES[lens], port_vector(kind, PORTS[kind])]), SIZE)


def _snell(d, n, n1, n2):
    """Vector Snell's law, written independently of uwcalib's (Hecht, Optics, §4.4)."""
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    cos_i = np.sum(d * n, axis=1, keepdims=True)
    eta = n1 / n2
    k = 1 - eta**2 * (1 - cos_i**2)
    return eta * d + (np.sqrt(k) - eta * cos_i) * n  # n along the travel: cos_i > 0


def _trace(kind, port, air):
    """The numpy ray tracer: unit air rays (M, 3) from the centre out of the port → (points on
    the outer surface, directions in water)."""
    p = port
    if kind == "flat":
        tx, ty = p["port_tilt_x"], p["port_tilt_y"]
        n = np.array([tx, ty, np.sqrt(1 - tx * tx - ty * ty)])
        hit1 = air * (p["port_distance"] / (air @ n))[:, None]
        glass = _snell(air, n, 1.0, p["n_glass"])
        hit2 = hit1 + glass * (p["glass_thickness"] / (glass @ n))[:, None]
        return hit2, _snell(glass, n, p["n_glass"], p["n_water"])
    c = np.array([p["dome_x"], p["dome_y"], p["dome_z"]])

    def sphere(o, d, r):
        b = np.sum(d * (o - c), axis=1)
        return o + d * (-b + np.sqrt(b * b - np.sum((o - c) ** 2, axis=1) + r * r))[:, None]

    hit1 = sphere(np.zeros_like(air), air, p["r_inner"])
    glass = _snell(air, (hit1 - c) / p["r_inner"], 1.0, p["n_glass"])
    hit2 = sphere(hit1, glass, p["r_outer"])
    return hit2, _snell(glass, (hit2 - c) / p["r_outer"], p["n_glass"], p["n_water"])


def _scene_points(rng, n=400):
    return np.column_stack([rng.uniform(-600, 600, n), rng.uniform(-450, 450, n), rng.uniform(400, 3000, n)])


@pytest.mark.parametrize("kind", ["flat", "dome"])
@pytest.mark.parametrize("lens", ["opencv5", "kb4"])
def test_forward_projection_agrees_with_an_independent_ray_tracer(lens, kind):
    camera = _camera(lens, kind)
    points = _scene_points(np.random.default_rng(1))
    pixels = camera.project(points)
    inside = np.all(np.isfinite(pixels), axis=1) & (pixels[:, 0] > 0) & (pixels[:, 0] < SIZE[0]) \
        & (pixels[:, 1] > 0) & (pixels[:, 1] < SIZE[1])
    assert inside.sum() > 150
    # the lens's own ray of the pixel (the lens inverse is tested against OpenCV elsewhere), traced
    air, ok = get_model(lens).unproject(camera.params[:len(LENSES[lens])], pixels[inside])
    assert ok.all()
    origins, directions = _trace(kind, PORTS[kind], air)
    to_point = points[inside] - origins
    miss = np.linalg.norm(np.cross(to_point, directions), axis=1)  # the point's distance from the traced ray
    assert miss.max() < 1e-7  # mm, at up to 3 m
    assert np.all(np.sum(to_point * directions, axis=1) > 0)
    # and uwcalib's own inverse is the same ray
    o2, d2 = camera.unproject(pixels[inside])
    assert np.allclose(o2, origins, atol=1e-9) and np.allclose(d2, directions / np.linalg.norm(directions, axis=1,
                                                                                                keepdims=True), atol=1e-12)


@pytest.mark.parametrize("name", ["opencv5", "opencv8", "kb4", "ds", "opencv5+flat", "kb4+flat", "opencv5+dome",
                                  "kb4+dome"])
def test_project_unproject_round_trip_below_1e_9_px(name):
    model = get_model(name)
    if model.housing is not None:
        camera = _camera(model.lens.name, model.housing)
    else:
        params = {"opencv5": LENSES["opencv5"], "opencv8": LENSES["opencv5"] + [0.01, 0.0, 0.0],
                  "kb4": LENSES["kb4"], "ds": [400.0, 401.0, 640.0, 480.0, 0.5, 0.6]}[name]
        camera = Camera(model, params, SIZE)
    rng = np.random.default_rng(2)
    pixels = np.column_stack([rng.uniform(40, SIZE[0] - 40, 300), rng.uniform(40, SIZE[1] - 40, 300)])
    origins, directions = camera.unproject(pixels)
    ok = np.isfinite(directions).all(axis=1)  # a fisheye's rays beyond ~85° miss a flat port: NaN
    assert ok.mean() > (0.8 if name == "kb4+flat" else 0.999)
    for distance in (300.0, 3000.0):
        back = camera.project(origins[ok] + distance * directions[ok])
        assert np.abs(back - pixels[ok]).max() < 1e-9


@pytest.mark.parametrize("kind", ["flat", "dome"])
def test_housing_jacobians_match_finite_differences(kind):
    camera = _camera("opencv5", kind)
    points = _scene_points(np.random.default_rng(3), 60)
    _, J_point, J_params, ok = camera.model.jacobians(camera.params, points)
    assert ok.all()
    for j in range(camera.model.n_params):
        h = 1e-6 * max(1.0, abs(camera.params[j]))
        up, down = camera.params.copy(), camera.params.copy()
        up[j] += h
        down[j] -= h
        numeric = (camera.model.project(up, points) - camera.model.project(down, points)) / (2 * h)
        assert np.allclose(J_params[:, :, j], numeric, rtol=1e-4, atol=1e-4 * (1 + np.abs(numeric).max())), \
            camera.param_names[j]
    for i in range(3):
        h = 1e-4
        up, down = points.copy(), points.copy()
        up[:, i] += h
        down[:, i] -= h
        numeric = (camera.project(up) - camera.project(down)) / (2 * h)
        assert np.allclose(J_point[:, :, i], numeric, rtol=1e-4, atol=1e-6)


def test_invalid_geometry_is_a_large_residual_never_nan():
    camera = _camera("opencv5", "dome")
    outside = camera.params.copy()
    outside[9] = 60.0  # the dome centre 60 mm off: the camera is outside a 43.6 mm inner sphere
    points = _scene_points(np.random.default_rng(4), 50)
    assert np.isnan(camera.model.project(outside, points)).all()
    obs, poses = corner_views(Camera(get_model("opencv5"), LENSES["opencv5"], SIZE), 4, np.random.default_rng(0),
                              port=DomePort(centre=(1.5, -2.0, 6.0)))
    rvecs = np.array([cv2.Rodrigues(R)[0].ravel() for R, _ in poses])
    tvecs = np.array([t for _, t in poses])
    score = ReprojectionObjective(obs, rvecs, tvecs, "rms", camera.model)(np.stack([camera.params, outside]))
    assert np.isfinite(score[0]) and score[1] == np.inf
    problem = JointProblem(obs, camera.model, outside)
    residuals = problem.residuals(problem.pack(outside, rvecs, tvecs))
    assert np.isfinite(residuals).all() and residuals.max() >= 1e3
    flat = _camera("opencv5", "flat")
    behind = flat.project(np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 500.0]]))  # inside the housing / beyond the port
    assert np.isnan(behind[0]).all() and np.isfinite(behind[1]).all()


def test_the_renderer_uses_the_housing_model():
    lens = Camera(get_model("opencv5"), LENSES["opencv5"], (320, 240))
    port = FlatPort(distance=20.0, thickness=8.0, n_water=1.333, tilt=(0.02, 0.0))
    camera = housed(lens, port)
    assert camera.model.name == "opencv5+flat"
    origins, directions, valid = camera_rays(lens, (320, 240), 1, port)
    u, v = np.meshgrid(np.arange(320.0), np.arange(240.0))
    o, d = camera.unproject(np.column_stack([u.ravel(), v.ravel()]))
    assert valid.all()
    assert np.allclose(origins, o, atol=1e-4) and np.allclose(directions, d, atol=1e-6)  # float32 storage


def _flat_set(seed, views=12, distance=(500, 1500)):
    lens = Camera(get_model("opencv5"), [1000.0, 1000.0, 640.0, 480.0, -0.05, 0.01, 0.0, 0.0, 0.0], SIZE)
    port = FlatPort(distance=30.0, thickness=8.0, n_glass=1.49, n_water=1.333)
    obs, _ = corner_views(lens, views, np.random.default_rng(seed), square=40.0, port=port, distance=distance)
    return lens, port, obs


GEOMETRY = {"port_distance": 30.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}


def test_flat_port_calibration_with_the_known_geometry_recovers_the_lens():
    lens, port, obs = _flat_set(0)
    res = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY)
    assert res.model == "opencv5+flat" and res.optimizer == "none"
    assert res.verdict.ok, res.verdict
    assert res.theta[0] == pytest.approx(1000.0, rel=0.01) and abs(res.theta[2] - 640.0) < 10
    assert res.rms < 0.45  # the noise is 0.3 px per axis: rms ≈ 0.42
    # far away (views at 2-4 m, each posed by PnP through the camera) it does as well as the truth
    far, _ = corner_views(lens, 6, np.random.default_rng(9), square=120.0, port=port, distance=(2000, 4000))
    assert holdout_rms(res.camera, far) < holdout_rms(housed(lens, port), far) + 0.01
    assert res.housing["pinhole_rms"] > 0 and res.housing["not_identifiable"] == []


def test_a_port_parameter_the_views_do_not_determine_is_reported_not_returned_as_physics():
    _, _, obs = _flat_set(1)
    res = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY, free=("d",))
    assert [line.split(" = ")[0] for line in res.housing["not_identifiable"]] == ["port_distance"]
    assert not res.verdict.ok and "port_distance" in str(res.verdict)
    assert any("port_distance" in w for w in res.model_warnings)


def test_joint_air_and_water_dome_fit_recovers_the_offset():
    lens = Camera(get_model("opencv5"), [1400.0, 1400.0, 640.0, 480.0, -0.1, 0.05, 0.0, 0.0, 0.0], SIZE)
    port = DomePort(43.552, 47.302, 1.495, centre=(1.0, -1.5, 6.0))  # the sixer51 dome, as calibrated below
    rng = np.random.default_rng(3)
    water, _ = corner_views(lens, 12, rng, port=port, noise_px=0.1)
    air, _ = corner_views(lens, 8, rng, noise_px=0.1)
    res = uwcalib.calibrate(water, housing="dome", air=air, port={"r_inner": 43.552, "r_outer": 47.302,
                                                                  "n_glass": 1.495})
    offset = res.theta[9:12]
    sigma = res.std_theta[9:12]
    assert np.all(sigma > 0) and np.all(np.abs(offset - (1.0, -1.5, 6.0)) < 4 * sigma + 0.05), (offset, sigma)
    assert res.housing["air_views"] == 8 and res.housing["air_rms"] < 0.2


def test_other_water_and_the_opencv_approximation(tmp_path):
    camera = _camera("opencv5", "flat")
    sea = with_water(camera, 1.345)
    points = _scene_points(np.random.default_rng(6), 100)
    shift = np.linalg.norm(sea.project(points) - camera.project(points), axis=1)
    assert np.nanmax(shift) > 1.0  # a flat port's image grows with n_water
    approx, rms = pinhole_approximation(camera, 1500.0)
    assert approx.model.name == "opencv5" and rms < 1.0
    with pytest.raises(uwcalib.InputError, match="n_water"):
        with_water(Camera(get_model("opencv5"), LENSES["opencv5"], SIZE), 1.345)


def test_housing_file_round_trip(tmp_path):
    _, _, obs = _flat_set(2, views=8)
    res = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY)
    res.save(tmp_path / "calib.yaml")
    fs = cv2.FileStorage(str(tmp_path / "calib.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("camera_model").string() == "opencv5+flat"
    K = fs.getNode("camera_matrix").mat()  # the pinhole approximation, for OpenCV-only readers
    assert K[0, 0] == pytest.approx(res.theta[0] * 1.333, rel=0.05)
    from uwcalib.outputs.calibfile import camera_from_record, load

    back = camera_from_record(load(tmp_path / "calib.yaml"))
    assert back.model.name == "opencv5+flat" and np.allclose(back.params, res.theta)


@pytest.mark.parametrize("args, culprit", [
    (["--free", "d"], "--housing"),
    (["--housing", "dome", "--port-distance", "10"], "--port-distance"),
    (["--housing", "dome", "--dome-radii", "50,40"], "--dome-radii"),
    (["--housing", "flat", "--port-tilt", "0.1"], "--port-tilt"),
    (["--housing", "flat", "--free", "wobble"], "wobble"),
    (["--n-water", "1.34"], "--n-water"),
    (["--housing", "dome", "--n-water", "0.5"], "n_water"),
    (["--housing", "dome", "--dome-centre", "60,0,0"], "dome centre"),
    (["--housing", "flat", "--port-tilt", "0.8,0.8"], "tilt"),
    (["--housing", "flat", "--model", "ds"], "ds"),
    (["--housing", "flat", "--no-refine"], "refine"),
    (["--housing", "flat", "--ros", "r.yaml"], "--ros"),
    (["--every", "3"], "--every"),
])
def test_housing_options_bad_input_exit_2(tmp_path, capsys, args, culprit):
    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.zeros((32, 32), np.uint8))
    code = main(["calibrate", str(folder), "--pattern", "9x6", "--square", "25", "--output",
                 str(tmp_path / "c.yaml"), *args])
    err = capsys.readouterr().err
    assert code == 2 and culprit in err and "Traceback" not in err
    assert not (tmp_path / "c.yaml").exists()


def test_real_dome_joint_air_and_water(underwater_dir):
    water = uwcalib.detect(underwater_dir, pattern=(8, 6), square=30.0, quiet=True)
    air = uwcalib.detect(underwater_dir.parent / "air", pattern=(8, 6), square=30.0, quiet=True)
    res = uwcalib.calibrate(water, housing="dome", air=air,
                            port={"r_inner": 43.552, "r_outer": 47.302, "n_glass": 1.495, "n_water": 1.333})
    assert res.verdict.ok, res.verdict
    offset, sigma = res.theta[9:12], res.std_theta[9:12]
    assert np.linalg.norm(offset) < 15 and np.all(sigma < 1.0)  # a decentred dome, determined to < 1 mm
    assert abs(res.rms - res.housing["pinhole_rms"]) < 0.02  # a narrow lens: the pinhole absorbs the dome


def test_convert_and_undistort_a_housing_calibration(tmp_path, capsys):
    from uwcalib.outputs.calibfile import camera_from_record, load

    _, _, obs = _flat_set(4, views=8)
    res = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY)
    res.save(tmp_path / "calib.yaml")
    assert main(["convert", str(tmp_path / "calib.yaml"), "--n-water", "1.345", "--out", str(tmp_path / "sea.json")]) == 0
    sea = camera_from_record(load(tmp_path / "sea.json"))
    assert sea.params[-1] == 1.345 and np.allclose(sea.params[:-1], res.theta[:-1])
    assert main(["convert", str(tmp_path / "calib.yaml"), "--out", str(tmp_path / "calib.yaml")]) == 2
    image = np.full((SIZE[1], SIZE[0]), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), image)
    assert main(["undistort", str(tmp_path / "calib.yaml"), str(tmp_path / "a.png"), "--out", str(tmp_path / "u")]) == 0
    assert (tmp_path / "u" / "a.png").exists()  # at the file's working distance
    capsys.readouterr()
    from uwcalib.outputs.undistort import undistortion_maps

    with pytest.raises(uwcalib.InputError, match="--distance"):
        undistortion_maps(None, None, SIZE, camera=res.camera)


def test_the_report_of_a_housing_calibration():
    from uwcalib.outputs.html_report import calibration_report_html

    _, _, obs = _flat_set(5, views=6)
    res = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY)
    html = calibration_report_html(res, obs)
    assert "opencv5+flat" in html and "port_distance" in html and html.count("data:image/png") >= 4


def test_a_metaheuristic_can_search_a_housing_model():
    _, _, obs = _flat_set(6, views=6)
    lm = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY)
    searched = uwcalib.calibrate(obs, housing="flat", port=GEOMETRY, optimizer="orsma", iterations=4, population=6,
                                 seed=1)
    assert searched.optimizer == "orsma" and searched.history.size == 4 and searched.nfev > 0
    assert searched.rms <= lm.rms * (1 + 1e-6)  # the search's best, then the same LM


def test_the_normal_equation_lm_reaches_minpacks_optimum():
    from uwcalib.calib.refine import least_squares_refine

    lens, port, obs = _flat_set(7, views=6)
    truth = housed(lens, port)
    start = truth.params.copy()
    start[[0, 1, 4]] *= (1.02, 0.98, 0.5)
    pnp = pnp_poses(Camera(truth.model, start, SIZE), obs)
    free = np.r_[np.ones(9, bool), True, np.zeros(5, bool)]
    costs = []
    for method in ("minpack", "normal"):
        p, r, t = least_squares_refine(obs, truth.model, start, *pnp, free=free, method=method)
        problem = JointProblem(obs, truth.model, p, free)
        residuals = problem.residuals(problem.pack(p, r, t))
        costs.append(float(residuals @ residuals))
    assert costs[1] == pytest.approx(costs[0], rel=1e-8) and costs[1] < 0.3**2 * 2 * obs.n_points * 1.2
