"""Projection uncertainty, two calibrations compared, capture guidance (issue 14)."""

import json

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.outputs import calibfile
from uwcalib.calib import uncertainty as U
from uwcalib.outputs.loading import load_calibration
from uwcalib.outputs.advise import advise, place_board, worst_uncertainty
from uwcalib.cli import main
from uwcalib.detection.images import board_points
from uwcalib.calib.diagnostics import intrinsic_uncertainty, jacobian
from uwcalib.outputs.difference import projection_difference
from uwcalib.core.geometry import rotations, rvecs_from_rotations
from uwcalib.models import Camera, get_model
from uwcalib.calib.refine import least_squares_refine
from uwcalib.synth.scene import project_points, sample_poses

THETA = {"opencv5": [1000.0, 1005.0, 645.0, 355.0, -0.28, 0.09, -0.01, 0.0012, -0.0008],
         "opencv8": [1000.0, 1005.0, 645.0, 355.0, -0.28, 0.09, -0.01, 0.0012, -0.0008, 0.01, 0.0, 0.0],
         "kb4": [600.0, 600.0, 640.0, 360.0, 0.02, -0.01, 0.002, -0.0005],
         "ds": [350.0, 350.0, 640.0, 360.0, 0.3, 0.6]}
BOARD = board_points((9, 6), 30.0)


def _scene(model="opencv5", views=10, seed=3, left_only=False):
    """A known camera and ``views`` exact poses (R (V,3,3), t (V,3)) with all corners inside."""
    camera = Camera(get_model(model), THETA[model], (1280, 720))
    rng = np.random.default_rng(seed)
    poses = sample_poses(views if not left_only else 3 * views, camera, (1280, 720), (9, 6), 30.0, 30.0, rng)
    if left_only:  # only boards whose corners all lie in the left 60 % of the image
        poses = [p for p in poses if project_points(BOARD @ p[0].T + p[1], camera)[:, 0].max() < 0.6 * 1280][:views]
    R = np.stack([p[0] for p in poses])
    t = np.stack([p[1] for p in poses])
    return camera, R, t


def _noisy(camera, R, t, rng, noise=0.3):
    pixels = [project_points(BOARD @ Ri.T + ti, camera) + rng.normal(0, noise, (len(BOARD), 2)) for Ri, ti in zip(R, t)]
    return uwcalib.Observations([BOARD] * len(R), pixels, camera.image_size)


def _solve(obs, camera, R, t):
    params, r, tt = least_squares_refine(obs, camera.model, camera.params, rvecs_from_rotations(R), t)
    return Camera(camera.model, params, camera.image_size), r, tt


@pytest.mark.parametrize("model", ["opencv5", "opencv8", "kb4", "ds"])
def test_schur_covariance_equals_the_dense_inverse(model):
    camera, R, t = _scene(model, views=8)
    obs = _noisy(camera, R, t, np.random.default_rng(1))
    solved, r, tt = _solve(obs, camera, R, t)
    cov = U.calibration_covariance(obs, solved, r, tt)
    D, V = solved.model.n_params, obs.n_views
    # the reference: the whole σ² (JᵀJ)⁻¹ from the SVD of the column-scaled J (no normal equations)
    res, J = jacobian(obs, solved.params, r, tt, solved.model)
    scale = np.linalg.norm(J, axis=0)
    _, sv, Vt = np.linalg.svd(J / scale, full_matrices=False)
    full = (Vt.T / sv**2) @ Vt / np.outer(scale, scale) * (res @ res) / (res.size - J.shape[1])
    # the frame-shift map, by finite differences of the exact mean-frames shift (not the code's own L)
    T = np.zeros((D + 6, D + 6 * V))
    T[:D, :D] = np.eye(D)
    p = np.array([10.0, -20.0, 700.0])
    R0, eps = rotations(r), 1e-6
    for k in range(6 * V):
        dr, dt = np.zeros((V, 3)), np.zeros((V, 3))
        (dr if k < 3 * V else dt).reshape(-1)[k % (3 * V)] = eps
        relative = np.einsum("vij,vkj->vik", rotations(r + dr), R0)
        shift = (tt + dt - np.einsum("vij,vj->vi", relative, tt)).mean(axis=0)
        mean = relative.mean(axis=0)
        omega = np.array([mean[2, 1] - mean[1, 2], mean[0, 2] - mean[2, 0], mean[1, 0] - mean[0, 1]]) / (2 * eps)
        T[D:D + 3, D + k] = omega
        T[D + 3:, D + k] = (p @ mean.T + shift - p) / eps - np.cross(omega, p)  # τ = δp − ω × p
    reference = T @ full @ T.T
    if model != "opencv8":  # well conditioned (cond(J) ~ 1e3): every entry
        np.testing.assert_allclose(cov["covariance"], reference, rtol=1e-4, atol=1e-6 * np.abs(reference).max())
    # every model, the rational one ill conditioned here (cond(J) ~ 1e7): the projections
    u, v = np.meshgrid(*U.image_grid(camera.image_size, 10))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    for distance in (700.0, np.inf):
        ours = U.worst_direction_stdev(U.projection_covariance(solved, cov["covariance"], pixels, distance))
        dense = U.worst_direction_stdev(U.projection_covariance(solved, reference, pixels, distance))
        np.testing.assert_allclose(ours, dense, rtol=0.02)
    if model == "opencv5":  # the lens block is OpenCV's formula, as diagnostics computes it
        opencv = intrinsic_uncertainty(obs, solved.params, r, tt, solved.model)
        np.testing.assert_allclose(np.sqrt(np.diag(cov["intrinsic"])), opencv["theta"], rtol=1e-5)
        assert cov["sigma_px"] == pytest.approx(opencv["sigma_px"])


def test_predicted_uncertainty_matches_the_spread_of_re_solved_calibrations():
    camera, R, t = _scene(views=10)
    rng = np.random.default_rng(0)
    r0 = rvecs_from_rotations(R)
    u, v = U.image_grid(camera.image_size, 8)
    uu, vv = np.meshgrid(u, v)
    pixels = np.column_stack([uu.ravel(), vv.ravel()])
    solutions = [least_squares_refine(_noisy(camera, R, t, rng), camera.model, camera.params, r0, t) for _ in range(40)]
    cov = U.calibration_covariance(_noisy(camera, R, t, rng, 0.0), camera, r0, t, sigma_px=0.3)["covariance"]
    for distance in (800.0, np.inf):
        q = np.stack([U.shifted_projection(camera, p, r0, t, r, tt, pixels, distance) for p, r, tt in solutions])
        d = q - q.mean(axis=0)
        empirical = U.worst_direction_stdev(np.einsum("kni,knj->nij", d, d) / (len(q) - 1))
        predicted = U.worst_direction_stdev(U.projection_covariance(camera, cov, pixels, distance))
        ratio = predicted / empirical
        assert 0.8 < np.median(ratio) < 1.25, (distance, np.median(ratio))
        assert ratio.min() > 0.6 and ratio.max() < 1.6, (distance, ratio.min(), ratio.max())
    # without the frame shift the prediction is far off at the boards' distance (mrcal's point)
    no_shift = U.worst_direction_stdev(U.projection_covariance(camera, cov, pixels, 800.0, frame_shift=False))
    with_shift = U.worst_direction_stdev(U.projection_covariance(camera, cov, pixels, 800.0))
    assert np.median(no_shift / with_shift) > 1.5


def test_uncertainty_vs_distance_is_lowest_near_the_boards_and_maps_are_finite():
    camera, R, t = _scene(views=8)
    obs = _noisy(camera, R, t, np.random.default_rng(2))
    solved, r, tt = _solve(obs, camera, R, t)
    cov = U.calibration_covariance(obs, solved, r, tt)["covariance"]
    board = U.typical_distance(obs, r, tt)
    distances = np.geomspace(0.05 * board, 200 * board, 50)
    curve = U.uncertainty_vs_distance(solved, cov, (640, 360), distances)
    best = distances[np.argmin(curve)]
    assert 0.3 * board < best < 3 * board and curve[0] > 3 * curve.min()
    grid = U.uncertainty_map(solved, cov, np.inf, 12)
    assert np.isfinite(grid["sigma"]).all() and (grid["sigma"] > 0).all()
    # the image corners, extrapolated, are less certain than the centre
    assert grid["sigma"][0, 0] > grid["sigma"][grid["sigma"].shape[0] // 2, 6]


def test_jackknife_agrees_with_the_prediction_on_noise_alone():
    camera, R, t = _scene(views=12, seed=5)
    obs = _noisy(camera, R, t, np.random.default_rng(4))
    solved, r, tt = _solve(obs, camera, R, t)
    cov = U.calibration_covariance(obs, solved, r, tt)["covariance"]
    pixels = np.array([[640.0, 360.0], [300.0, 200.0], [1000.0, 550.0]])
    jack = U.worst_direction_stdev(U.jackknife_projection(obs, solved, r, tt, pixels, np.inf))
    predicted = U.worst_direction_stdev(U.projection_covariance(solved, cov, pixels, np.inf))
    assert np.all((jack / predicted > 0.5) & (jack / predicted < 2.0)), jack / predicted


def test_difference_removes_a_rotation_and_sees_a_lens_change():
    camera = Camera(get_model("opencv5"), THETA["opencv5"], (1280, 720))
    same = projection_difference(camera, camera, [500.0, np.inf], cols=12)
    assert max(row["max_px"] for row in same["rows"]) < 1e-6
    # a principal point 2 px to the right is, near the centre, the same lens turned by 2/f rad: the implied
    # rotation takes it out (what is left is the difference of a shift and a rotation towards the edges)
    pinhole = Camera(camera.model, [1000.0, 1000.0, 640.0, 360.0, 0, 0, 0, 0, 0], camera.image_size)
    moved = Camera(camera.model, [1000.0, 1000.0, 642.0, 360.0, 0, 0, 0, 0, 0], camera.image_size)
    result = projection_difference(pinhole, moved, [np.inf], cols=16)
    assert result["rotation_deg"] == pytest.approx(np.degrees(2 / 1000), rel=0.3)
    assert result["rows"][0]["median_px"] < 0.4
    changed = Camera(camera.model, np.array(THETA["opencv5"]) + np.r_[0, 0, 0, 0, 0.01, 0, 0, 0, 0], camera.image_size)
    diff = projection_difference(camera, changed, [np.inf], cols=12)
    assert diff["rows"][0]["max_px"] > 1.0 and diff["rows"][0]["median_px"] > 0.1


def test_difference_of_two_noisy_calibrations_is_within_their_uncertainty():
    camera, R, t = _scene(views=10)
    rng = np.random.default_rng(8)
    sides = []
    for _ in range(2):
        obs = _noisy(camera, R, t, rng)
        solved, r, tt = _solve(obs, camera, R, t)
        sides.append((solved, U.calibration_covariance(obs, solved, r, tt)["covariance"]))
    (a, ca), (b, cb) = sides
    result = projection_difference(a, b, [800.0, np.inf], ca, cb, cols=16)
    assert all(row["median_k"] < 2 and not row["exceeds"] for row in result["rows"])
    worse = Camera(b.model, b.params + np.r_[0, 0, 0, 0, 0.05, 0, 0, 0, 0], b.image_size)  # k1 + 0.05
    assert projection_difference(a, worse, [800.0], ca, cb, cols=16)["rows"][0]["exceeds"]


def test_advise_points_at_the_empty_side_and_its_prediction_holds():
    camera, R, t = _scene(views=8, seed=11, left_only=True)
    rng = np.random.default_rng(12)
    obs = _noisy(camera, R, t, rng)
    solved, r, tt = _solve(obs, camera, R, t)
    advice = advise(obs, solved, r, tt, top=2)
    first = advice["suggestions"][0]
    assert first["cell"][0] >= 3  # the right half, where no corner is
    assert first["gain_px"] > 0 and first["worst_px"] < advice["worst_px"]
    # take that picture (noisy corners through the true camera), re-solve, measure
    pixels = project_points(BOARD @ first["R"].T + first["t"], camera) + rng.normal(0, 0.3, (len(BOARD), 2))
    grown = uwcalib.Observations([*obs.object_points, BOARD], [*obs.image_points, pixels], obs.image_size)
    params, r2, t2 = least_squares_refine(grown, solved.model, solved.params, np.vstack([r, rvecs_from_rotations(
        first["R"][None])]), np.vstack([tt, first["t"]]))
    after = Camera(solved.model, params, solved.image_size)
    measured = worst_uncertainty(grown, after, r2, t2, advice["distance"], None)
    actual_gain = advice["worst_px"] - measured
    assert abs(actual_gain - first["gain_px"]) < 0.25 * first["gain_px"], (actual_gain, first["gain_px"])


def test_place_board_keeps_the_board_inside_or_says_none():
    camera = Camera(get_model("opencv5"), THETA["opencv5"], (1280, 720))
    placed = place_board(camera, BOARD, (5, 5), 600.0, np.eye(3))
    assert placed is not None and placed[2].min() >= 10 and placed[2][:, 0].max() <= 1269
    assert place_board(camera, BOARD, (640, 360), 50.0, np.eye(3)) is None  # too close to fit anywhere


# --- files and the command line ----------------------------------------------------------------

@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    camera, R, t = _scene(views=9, seed=21)
    obs = _noisy(camera, R, t, np.random.default_rng(22))
    res = uwcalib.calibrate(obs, optimizer="zhang")
    folder = tmp_path_factory.mktemp("unc")
    res.save(folder / "c.yaml")
    res.save(folder / "c.json")
    return res, obs, folder


def test_files_carry_the_covariance_readable_by_opencv(calibrated):
    res, obs, folder = calibrated
    fs = cv2.FileStorage(str(folder / "c.yaml"), cv2.FILE_STORAGE_READ)
    stored = fs.getNode("uncertainty_covariance").mat()
    assert fs.getNode("camera_matrix").mat().shape == (3, 3)  # the existing nodes are kept
    fs.release()
    np.testing.assert_allclose(stored, res.covariance["covariance"], rtol=1e-12)
    for name in ("c.yaml", "c.json"):
        loaded = load_calibration(folder / name)
        assert loaded.source == "the file's uncertainty_covariance"
        np.testing.assert_allclose(loaded.covariance, res.covariance["covariance"], rtol=1e-9)
    # a file from before this issue (no node) gets it recomputed from its corners, the same
    record = json.loads((folder / "c.json").read_text())
    for key in ("uncertainty_covariance", "uncertainty_names", "uncertainty_sigma_px", "uncertainty_method"):
        record.pop(key)
    (folder / "old.json").write_text(json.dumps(record))
    old = load_calibration(folder / "old.json")
    assert old.source == "recomputed from the file's corners"
    np.testing.assert_allclose(old.covariance, res.covariance["covariance"], rtol=1e-6, atol=1e-12)


def test_cli_uncertainty_compare_advise(calibrated, capsys):
    res, obs, folder = calibrated
    plot = folder / "u.png"
    assert main(["uncertainty", str(folder / "c.yaml"), "--distance", "700", "inf", "--vs-distance-at", "640,360",
                 "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    expected = U.uncertainty_map(res.camera, res.covariance["covariance"], 700.0)
    assert f"max {np.nanmax(expected['sigma']):.3g} at pixel" in out and "at infinity" in out
    assert plot.stat().st_size > 1000 and (folder / "u-vs-distance.png").stat().st_size > 1000
    assert main(["compare", str(folder / "c.yaml"), str(folder / "c.json"), "--distance", "500", "inf"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.split() and line.split()[0] in ("500", "inf")]
    assert len(rows) == 2 and all(line.rstrip().endswith("within the uncertainty") for line in rows), out
    assert main(["advise", str(folder / "c.yaml"), "--top", "2", "--plot", str(folder / "a.png")]) == 0
    out = capsys.readouterr().out
    assert out.count("board centred towards cell") == 2 and (folder / "a.png").stat().st_size > 1000


@pytest.mark.parametrize("args, culprit", [
    (["uncertainty", "{f}/absent.yaml"], "absent.yaml"),
    (["uncertainty", "{f}/c.yaml", "--distance", "-1"], "--distance"),
    (["uncertainty", "{f}/c.yaml", "--distance", "far"], "--distance"),
    (["uncertainty", "{f}/c.yaml", "--vs-distance-at", "99999,5"], "--vs-distance-at"),
    (["uncertainty", "{f}/c.yaml", "--plot", "{f}/c.yaml"], "--plot"),
    (["compare", "{f}/c.yaml", "{f}/other-size.yaml"], "image sizes"),
    (["advise", "{f}/ros.yaml"], "ros.yaml"),
])
def test_cli_bad_input_is_one_line_exit_2(calibrated, capsys, args, culprit):
    res, obs, folder = calibrated
    before = (folder / "c.yaml").read_bytes()
    record = calibfile.load(folder / "c.yaml")
    other = calibfile.result_record(res)
    other["image_width"] = 2000  # wider: its corners still inside the image (narrower is refused for that)
    (folder / "other-size.yaml").write_text(calibfile.to_yaml(other))
    calibfile.save_ros(res, folder / "ros.yaml")
    assert record["camera_model"] == "opencv5"
    code = main([a.format(f=folder) for a in args])
    err = capsys.readouterr().err
    assert code == 2 and culprit in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert (folder / "c.yaml").read_bytes() == before


def test_split_half_on_the_opencv_left_set(left_obs, capsys):
    halves = [left_obs.subset(list(range(0, left_obs.n_views, 2))), left_obs.subset(list(range(1, left_obs.n_views, 2)))]
    results = [uwcalib.calibrate(h, optimizer="zhang") for h in halves]
    diff = projection_difference(results[0].camera, results[1].camera, [np.inf],
                                 results[0].covariance["covariance"], results[1].covariance["covariance"], cols=24)
    row = diff["rows"][0]
    assert 0 < row["median_px"] < 1 and row["median_k"] is not None and np.isfinite(row["median_k"])


def test_a_fixed_parameter_has_no_variance_also_when_recomputed_from_a_file(calibrated, tmp_path):
    res, obs, _ = calibrated
    fixed = uwcalib.calibrate(obs, optimizer="zhang", fix="k3")
    k3 = list(fixed.param_names).index("k3")
    assert not np.any(fixed.covariance["covariance"][k3]) and np.all(np.diag(fixed.covariance["covariance"])[:k3] > 0)
    fixed.save(tmp_path / "f.json")
    record = json.loads((tmp_path / "f.json").read_text())
    record.pop("uncertainty_covariance")
    (tmp_path / "old.json").write_text(json.dumps(record))
    np.testing.assert_allclose(load_calibration(tmp_path / "old.json").covariance, fixed.covariance["covariance"],
                               rtol=1e-6, atol=1e-12)


def test_double_sphere_at_xi_zero_leaves_its_undetermined_combination_out(calibrated, capsys, tmp_path):
    """At ξ = 0 (fx, fy, ξ, α) move together without changing a projection: the covariance must
    stay positive semi-definite (no NaN from negative round-off variances) and say which
    parameters it leaves out; a file carrying such a broken covariance is recomputed or refused."""
    camera = Camera(get_model("ds"), [500.0, 500.0, 640.0, 360.0, 0.0, 0.58], (1280, 720))
    rng = np.random.default_rng(5)
    poses = sample_poses(8, camera, (1280, 720), (9, 6), 30.0, 30.0, rng)
    R, t = np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses])
    obs = _noisy(camera, R, t, rng, 0.02)
    r0 = rvecs_from_rotations(R)
    cov = U.calibration_covariance(obs, camera, r0, t)
    assert U.is_covariance(cov["covariance"]) and {"fx", "xi"} <= set(cov["undetermined"])
    for distance in (700.0, np.inf):
        sigma = U.uncertainty_map(camera, cov["covariance"], distance, 12)["sigma"]
        assert np.isfinite(sigma).all() and (sigma < 1).all()
    assert U.undetermined_parameters(obs, camera, r0, t) == cov["undetermined"]
    assert "fx" in U.undetermined_note(cov["undetermined"]) and U.undetermined_note([]) == ""
    # a covariance that is not positive semi-definite (what an older uwcalib stored for this case)
    res, _, folder = calibrated
    import dataclasses

    assert "do not determine" not in res.summary()
    flagged = dataclasses.replace(res, covariance={**res.covariance, "undetermined": ["fx", "xi"]})
    assert "warning: the corners do not determine fx, xi" in flagged.summary()  # calibrate says it too
    record = json.loads((folder / "c.json").read_text())
    broken = np.array(record["uncertainty_covariance"])
    broken[-1, -1] = -abs(broken[-1, -1])
    record["uncertainty_covariance"] = broken.tolist()
    (tmp_path / "broken.json").write_text(json.dumps(record))
    loaded = load_calibration(tmp_path / "broken.json")
    assert "recomputed" in loaded.source and U.is_covariance(loaded.covariance)
    assert main(["uncertainty", str(tmp_path / "broken.json"), "--cols", "8"]) == 0
    assert "nan" not in capsys.readouterr().out
    for key in ("image_points", "rvecs", "tvecs"):  # no corners to recompute it from: refused
        record.pop(key, None)
    (tmp_path / "bare.json").write_text(json.dumps(record))
    assert main(["uncertainty", str(tmp_path / "bare.json")]) == 2
    err = capsys.readouterr().err
    assert "bare.json: uncertainty_covariance: not a covariance" in err and len(err.strip().splitlines()) == 1


def test_format_map_never_prints_nan():
    grid = {"u": np.linspace(0, 99, 4), "v": np.linspace(0, 49, 2), "distance": np.inf,
            "sigma": np.array([[0.1, np.nan, 0.2, np.nan], [np.nan, np.nan, 0.3, 0.4]])}
    text = U.format_map(grid)
    assert "nan" not in text and " - " in text.replace("-*", "- ")
    grid["sigma"] = np.full((2, 4), np.nan)
    assert "nan" not in U.format_map(grid) and "no pixel" in U.format_map(grid)
    assert U.worst_direction_stdev(np.array([[-1e-18, 0.0], [0.0, -1e-18]])) == 0.0


def _crossings(polygon):
    """The pairs of non-adjacent edges of a closed polygon (K, 2) that cross each other."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    i, j = np.triu_indices(len(a), 2)
    keep = (j - i) != len(a) - 1  # the last edge and the first share a point
    i, j = i[keep], j[keep]

    def side(p, q, r):
        return np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

    cross = (side(a[i], b[i], a[j]) * side(a[i], b[i], b[j]) < 0) & (side(a[j], b[j], a[i]) * side(a[j], b[j], b[i]) < 0)
    return list(zip(i[cross], j[cross]))


def _drawn_outlines(fig):
    """The suggestions' outlines as drawn (their legend labels start with their number), in order."""
    ax = fig.axes[0]
    drawn = [(a.get_label(), a.get_xydata() if hasattr(a, "get_xydata") else a.get_xy())
             for a in [*ax.lines, *ax.patches] if a.get_label()[:1].isdigit()]
    return [np.asarray(xy, float) for _, xy in sorted(drawn, key=lambda d: int(d[0].split(":")[0]))]


def test_suggested_boards_are_drawn_as_their_curved_border_never_crossing():
    # a fisheye as strong as the urban-ocamcalib fisheye1 set's (kb4, f 337 px over 1032 px)
    from uwcalib.outputs.quality_figures import _pyplot, advice_figure

    camera = Camera(get_model("kb4"), [337.0, 336.5, 543.7, 377.8, 0.0018, -0.008, 0.0022, -0.0009], (1032, 778))
    rng = np.random.default_rng(5)
    poses = sample_poses(8, camera, camera.image_size, (9, 6), 30.0, 30.0, rng)
    R, t = np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses])
    obs = _noisy(camera, R, t, rng)
    solved, r, tt = _solve(obs, camera, R, t)
    advice = advise(obs, solved, r, tt, top=6)
    fig = advice_figure(advice, solved.image_size)
    drawn = _drawn_outlines(fig)
    _pyplot().close(fig)
    assert len(drawn) == len(advice["suggestions"]) == 6
    (x0, y0), (x1, y1) = BOARD[:, :2].min(axis=0), BOARD[:, :2].max(axis=0)
    s = np.linspace(0, 1, 4000)
    border = np.vstack([np.c_[x0 + (x1 - x0) * s, 0 * s + y0], np.c_[0 * s + x1, y0 + (y1 - y0) * s],
                        np.c_[x0 + (x1 - x0) * s, 0 * s + y1], np.c_[0 * s + x0, y0 + (y1 - y0) * s]])
    border = np.c_[border, np.zeros(len(border))]
    corners = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    for suggestion, line in zip(advice["suggestions"], drawn):
        polygon = line[:-1] if np.allclose(line[0], line[-1]) else line
        assert np.isfinite(polygon).all() and len(polygon) >= 40 and _crossings(polygon) == []
        # every point drawn (vertices and the middles of the straight pieces between them) lies
        # on the border's projection through the calibrated camera, and the four corners are drawn
        on_image = solved.project(border @ suggestion["R"].T + suggestion["t"])
        closed = np.vstack([polygon, polygon[:1]])
        drawn_points = np.vstack([polygon, (closed[1:] + closed[:-1]) / 2])
        off = np.linalg.norm(drawn_points[:, None] - on_image[None], axis=2).min(axis=1)
        assert off.max() < 0.5, off.max()
        seen = solved.project(corners @ suggestion["R"].T + suggestion["t"])
        assert np.linalg.norm(seen[:, None] - polygon[None], axis=2).min(axis=1).max() < 1e-6


def test_a_board_outline_leaves_out_what_is_behind_the_camera_folded_back_or_off_the_image():
    from uwcalib.outputs.advise import board_border, board_outline_pixels

    camera = Camera(get_model("opencv5"), THETA["opencv5"], (1280, 720))

    def in_image(pixels):
        return np.isfinite(pixels).all(axis=1) & (pixels >= 0).all(axis=1) & (pixels < [1280, 720]).all(axis=1)

    # a board across the camera's plane (its border from z = -60 to 165 mm): what is behind is left out
    R, t = rotations(np.array([[0.0, np.radians(-70), 0.0]]))[0], np.array([-60.0, -75.0, -60.0])
    outline, points = board_outline_pixels(camera, BOARD, R, t), board_border(BOARD) @ R.T + t
    shown = np.isfinite(outline).all(axis=1)
    assert (points[:, 2] <= 0).sum() > 50 and not shown[points[:, 2] <= 0].any()
    assert shown.sum() > 20 and in_image(outline[shown]).all()
    assert (shown == in_image(camera.project(points))).all()
    # a board 55–75° off the axis: k1..k3's polynomial folds some of it back into the image, it is
    # not on those pixels' rays, and none of it is drawn
    folded = camera.project(board_border(BOARD) + [145.0, -75.0, 100.0])
    assert in_image(folded).sum() > 5
    assert np.isnan(board_outline_pixels(camera, BOARD, np.eye(3), np.array([145.0, -75.0, 100.0]))).all()
