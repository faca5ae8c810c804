"""Synthetic data: geometry of the renders, ground truth, determinism, water, flat port."""

import json

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.detection import images as detection
from uwcalib.cli import main
from uwcalib.detection.images import board_points
from uwcalib.synth import FlatPort, SynthSpec, default_dataset, load_ground_truth, synthesize
from uwcalib.synth.rays import camera_rays, undistort_exact
from uwcalib.synth.scene import project_points


def corner_errors(folder, truth):
    """Per view: distances (54,) between classic detections and the true projections."""
    errors, missing = [], 0
    for view in truth["views"]:
        gray = cv2.imread(str(folder / view["name"]), cv2.IMREAD_GRAYSCALE)
        corners, _, _ = detection.detect_corners(gray, tuple(truth["board"]["pattern"]), "classic")
        if corners is None:
            missing += 1
            continue
        true = np.array(view["corners"])
        direct, flipped = np.linalg.norm(corners - true, axis=1), np.linalg.norm(corners[::-1] - true, axis=1)
        errors.append(direct if direct.mean() < flipped.mean() else flipped)
    return errors, missing


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clean")
    return folder, synthesize(folder, SynthSpec(seed=0, water="none", holdout_views=0))


def test_rendered_corners_sit_where_the_model_puts_them(clean):
    folder, truth = clean
    errors, missing = corner_errors(folder, truth)
    assert missing == 0 and len(errors) == 14
    everything = np.concatenate(errors)
    assert np.median(everything) < 0.05
    assert everything.max() < 0.2


def test_ground_truth_round_trips(clean):
    folder, truth = clean
    loaded = load_ground_truth(folder)
    assert loaded == json.loads(json.dumps(truth))
    K, dist = uwcalib.theta_to_opencv(np.array(loaded["camera"]["theta"]))
    np.testing.assert_allclose(K, loaded["camera"]["camera_matrix"])
    np.testing.assert_allclose(dist, loaded["camera"]["dist_coeffs"])
    board = board_points(tuple(loaded["board"]["pattern"]), loaded["board"]["square"])
    for view in loaded["views"]:
        R = cv2.Rodrigues(np.array(view["rvec"]))[0]
        projected, _ = cv2.projectPoints(board, np.array(view["rvec"]), np.array(view["tvec"]), K, dist)
        np.testing.assert_allclose(projected.reshape(-1, 2), view["corners"], atol=1e-9)
        assert np.all((board @ R.T + np.array(view["tvec"]))[:, 2] > 0)  # every corner in front of the camera
    assert loaded["pinhole_model_exact"] is True


def test_same_seed_byte_identical_pngs(tmp_path):
    spec = SynthSpec(seed=5, views=3, holdout_views=1, image_size=(320, 240), water="coastal")
    synthesize(tmp_path / "a", spec)
    synthesize(tmp_path / "b", spec)
    synthesize(tmp_path / "c", SynthSpec(**{**spec.__dict__, "seed": 6}))
    for name in ("view00.png", "view01.png", "view02.png", "holdout/holdout00.png", "ground_truth.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "view00.png").read_bytes() != (tmp_path / "c" / "view00.png").read_bytes()


@pytest.mark.parametrize("size", [(640, 480), (320, 240), (1000, 1000), (480, 640), (1280, 720), (640, 360)])
def test_synth_pixels_are_square_at_any_aspect_ratio(size):
    """The default camera scaled to any --size keeps its pixel aspect (fy/fx = 1.002, as at
    1280x720) and its horizontal field of view; the principal point keeps its place in the image."""
    from uwcalib.synth.dataset import DEFAULT_SIZE, DEFAULT_THETA, _camera

    K = _camera(SynthSpec(image_size=size)).camera_matrix
    width, height = size
    assert K[1, 1] / K[0, 0] == pytest.approx(DEFAULT_THETA[1] / DEFAULT_THETA[0], rel=1e-12)
    assert K[0, 0] == pytest.approx(DEFAULT_THETA[0] * width / DEFAULT_SIZE[0], rel=1e-12)
    assert K[0, 2] / width == pytest.approx(DEFAULT_THETA[2] / DEFAULT_SIZE[0])
    assert K[1, 2] / height == pytest.approx(DEFAULT_THETA[3] / DEFAULT_SIZE[1])


def test_exact_inverse_of_the_lens_model():
    theta = np.array([1000.0, 1002.0, 646.5, 356.0, -0.28, 0.09, -0.01, 0.0012, -0.0008])
    K, dist = uwcalib.theta_to_opencv(theta)
    undistorted = np.random.default_rng(0).uniform(-0.6, 0.6, (500, 2))
    distorted = uwcalib.project(theta, np.column_stack([undistorted, np.ones(500)]))
    normalised = np.column_stack([(distorted[:, 0] - K[0, 2]) / K[0, 0], (distorted[:, 1] - K[1, 2]) / K[1, 1]])
    back, ok = undistort_exact(normalised, dist)
    assert ok.all()
    np.testing.assert_allclose(back, undistorted, atol=1e-13)


def test_zhang_on_the_default_set_recovers_the_camera():
    folder = default_dataset()
    truth = load_ground_truth(folder)
    obs = uwcalib.detect(folder, (9, 6), 30.0, quiet=True)
    assert obs.n_views == 14
    res = uwcalib.calibrate(obs, optimizer="zhang")
    true_theta = np.array(truth["camera"]["theta"])
    assert abs(res.theta[0] / true_theta[0] - 1) < 0.002 and abs(res.theta[1] / true_theta[1] - 1) < 0.002
    assert np.all(np.abs(res.theta[2:4] - true_theta[2:4]) < 1.0)
    assert len(list((folder / "holdout").glob("*.png"))) == 6


def test_turbid_water_needs_contrast_preprocessing(tmp_path):
    # the first 3 views of the default 14 (the same poses and pixels: every draw is per view, from
    # the seed); plain detection fails on view00 (and, in the 14, on view10: found by no detector)
    synthesize(tmp_path, SynthSpec(seed=0, views=3, water="turbid", holdout_views=0))
    classic = uwcalib.detect(tmp_path, (9, 6), 30.0, detector="classic", quiet=True)
    auto = uwcalib.detect(tmp_path, (9, 6), 30.0, detector="auto", quiet=True)
    assert classic.n_views < 3  # hard enough that plain detection fails on some images
    assert auto.n_views > classic.n_views


def test_flat_port_keeps_the_axis_and_magnifies_by_n_water(tmp_path):
    port = FlatPort()
    camera = uwcalib.Camera(uwcalib.get_model("opencv5"),
                            np.array([500.0, 501.0, 323.0, 178.0, -0.28, 0.09, -0.01, 0.0012, -0.0008]), (640, 360))
    K = camera.camera_matrix
    on_axis = project_points(np.array([[0.0, 0.0, 700.0]]), camera, port)
    np.testing.assert_allclose(on_axis, [[K[0, 2], K[1, 2]]], atol=1e-12)
    origins, directions, valid = camera_rays(camera, (640, 360), 1, port)
    centre_ray = directions[178 * 640 + 323]
    np.testing.assert_allclose(centre_ray[:2] / centre_ray[2], 0.0, atol=1e-6)  # the ray at (u0, v0) stays on axis

    truth = synthesize(tmp_path, SynthSpec(seed=1, water="none", holdout_views=0, image_size=(640, 360), port=port))
    assert truth["pinhole_model_exact"] is False and "do not exist" in truth["note"]
    obs = uwcalib.detect(tmp_path, (9, 6), 30.0, quiet=True)
    res = uwcalib.calibrate(obs, optimizer="zhang")
    in_air = np.array(truth["camera"]["camera_matrix"])[0, 0]
    assert res.theta[0] / in_air == pytest.approx(port.n_water, rel=0.02)


def test_synth_cli_and_its_bad_inputs(tmp_path, capsys):
    code = main(["synth", "--out", str(tmp_path / "s"), "--views", "3", "--holdout-views", "0",
                 "--size", "320x240", "--water", "clear", "-q"])
    assert code == 0 and len(list((tmp_path / "s").glob("view*.png"))) == 3
    for args, culprit in ((["--size", "big"], "--size"), (["--water", "muddy"], "--water"),
                          (["--views", "2"], "--views"), (["--pattern", "1x9"], "--pattern"),
                          (["--port", "flat", "--n-water", "0.5"], "--n-water")):
        code = main(["synth", "--out", str(tmp_path / "bad"), *args])
        err = capsys.readouterr().err
        assert code == 2 and culprit in err and len(err.strip().splitlines()) == 1, args


def test_calibrate_reports_ground_truth_errors(tmp_path, capsys):
    folder = default_dataset()
    code = main(["calibrate", str(folder), "--pattern", "9x6", "--square", "30", "--optimizer", "zhang",
                 "--output", str(tmp_path / "c.yaml")])
    out = capsys.readouterr().out
    assert code == 0 and "ground truth:" in out and "held-out rms px=" in out
    fs = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("ground_truth_fx_error_pct").real() < 0.2
    fs.release()


@pytest.mark.parametrize("args, culprit", [
    (["--size", "100000x100000"], "--size 100000x100000"),  # was a MemoryError
    (["--size", "20000x100"], "--size 20000x100"),
    (["--fov", "nan"], "--fov nan"),  # was "could not place the board"
])
def test_synth_refuses_what_it_cannot_render_and_leaves_no_folder(tmp_path, capsys, args, culprit):
    out = tmp_path / "new" / "s"
    code = main(["synth", "--out", str(out), "--views", "3", "--holdout-views", "1", *args, "-q"])
    err = capsys.readouterr().err
    assert code == 2 and culprit in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "new").exists()


def test_a_synth_that_fails_midway_removes_what_it_made(tmp_path, monkeypatch):
    from uwcalib.synth import dataset

    def broken(*args, **kwargs):
        raise RuntimeError("could not place the board")

    monkeypatch.setattr(dataset, "sample_poses", broken)
    with pytest.raises(RuntimeError):
        synthesize(tmp_path / "a" / "b", SynthSpec(views=3, holdout_views=1, image_size=(320, 180)))
    assert not (tmp_path / "a").exists()  # the folders it created, parents included
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "mine.txt").write_text("x")
    with pytest.raises(RuntimeError):
        synthesize(kept, SynthSpec(views=3, holdout_views=1, image_size=(320, 180)))
    assert sorted(p.name for p in kept.iterdir()) == ["mine.txt"]  # an existing folder keeps what it had


def test_synth_size_limits_take_valid_sizes():
    from uwcalib.synth.dataset import SUPERSAMPLE, check_render_size

    for size in ((64, 64), (1920, 1080), (3840, 2160)):
        check_render_size(SynthSpec(image_size=size), SUPERSAMPLE)
    with pytest.raises(uwcalib.InputError, match="^size 63x480"):
        check_render_size(SynthSpec(image_size=(63, 480)), SUPERSAMPLE)


def test_demo_compares_every_optimiser_against_ground_truth(capsys):
    """``make demo``'s command on a small budget: a row per optimiser, OpenCV's (zhang) included,
    each with its errors against the ground truth (a library check once refused zhang's row)."""
    from uwcalib.experiment.demo import OPTIMIZERS as DEFAULT_OPTIMIZERS

    assert main(["demo", "--iterations", "3", "-q"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("optimizer"))
    rows = [line.split()[0] for line in lines[header + 1:header + 1 + len(DEFAULT_OPTIMIZERS)]]
    assert rows == list(DEFAULT_OPTIMIZERS) and "zhang" in rows
    assert "rms px" in lines[header] and "nan" not in " ".join(lines[header + 1:])
