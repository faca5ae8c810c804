"""Corner refinement (uwcalib.corners): accuracy against known corners, uncertainty, plumbing."""

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.detection import corners as C
from uwcalib.core.errors import InputError

PATTERN = (7, 5)


def _board_image(noise: float, rng: np.random.Generator, blur: float = 1.0):
    """A 7x5-inner-corner board under a known affine map, 4× supersampled, blurred, with
    Gaussian noise; returns (uint8 image, true corners (35, 2) in OpenCV pixel convention)."""
    ss, (w, h) = 4, (480, 360)
    A = np.array([[36.0, 8.0, 95.0], [-5.0, 34.0, 80.0]])  # board square units -> pixels
    Ainv = np.linalg.inv(np.vstack([A, [0, 0, 1]]))
    ys, xs = np.mgrid[0:h * ss, 0:w * ss]
    px = (xs + 0.5) / ss - 0.5
    py = (ys + 0.5) / ss - 0.5
    u = Ainv[0, 0] * px + Ainv[0, 1] * py + Ainv[0, 2]
    v = Ainv[1, 0] * px + Ainv[1, 1] * py + Ainv[1, 2]
    inside = (u > -1) & (u < PATTERN[0]) & (v > -1) & (v < PATTERN[1])
    light = ((np.floor(u) + np.floor(v)) % 2 == 0) | ~inside
    big = np.where(light, 200.0, 40.0)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    grid = np.mgrid[0:PATTERN[0], 0:PATTERN[1]].T.reshape(-1, 2).astype(float)
    truth = grid @ A[:, :2].T + A[:, 2]
    return img, truth


def _coarse(truth, rng):
    return truth + rng.normal(0, 1.0, truth.shape)  # a coarse detector's ~1 px error


def test_clean_board_corners_are_within_a_few_hundredths_of_a_pixel():
    rng = np.random.default_rng(0)
    img, truth = _board_image(0.0, rng)
    xy, sigma = C.refine_corners(img, _coarse(truth, rng), PATTERN)
    err = np.linalg.norm(xy - truth, axis=1)
    assert np.median(err) < 0.03, np.median(err)
    assert np.all(np.isfinite(sigma)) and np.all(sigma > 0)


def test_noisy_board_beats_cornersubpix_and_sigma_matches_the_error():
    rng = np.random.default_rng(1)
    errs_model, errs_subpix, sigmas = [], [], []
    for _ in range(4):
        img, truth = _board_image(20.0, rng, blur=1.5)
        start = _coarse(truth, rng)
        xy, sigma = C.refine_corners(img, start, PATTERN)
        sp = C.subpix(img, start, np.full(len(start), 5))
        errs_model.append(xy - truth)
        errs_subpix.append(sp - truth)
        sigmas.append(sigma)
    em, es, sg = np.concatenate(errs_model), np.concatenate(errs_subpix), np.concatenate(sigmas)
    rms_model = np.sqrt((em ** 2).mean())  # per-axis RMS, px
    rms_subpix = np.sqrt((es ** 2).mean())
    assert rms_model < 0.7 * rms_subpix, (rms_model, rms_subpix)
    ratio = rms_model / np.sqrt((sg ** 2).mean())
    assert 0.5 < ratio < 2.0, ratio  # the 1-sigma per axis predicts the per-axis error


def test_grid_spacing_and_prediction_on_a_regular_grid():
    grid = np.mgrid[0:PATTERN[0], 0:PATTERN[1]].T.reshape(-1, 2).astype(float) * 20.0 + 7.0
    np.testing.assert_allclose(C.grid_spacing(grid, PATTERN), 20.0)
    np.testing.assert_allclose(C.grid_prediction(grid, PATTERN), grid, atol=1e-6)


def test_observations_keep_corner_sigma_through_subset():
    pts = [np.zeros((4, 2)) + i for i in range(3)]
    obj = [np.zeros((4, 3))] * 3
    obs = uwcalib.Observations(obj, pts, (10, 10), corner_sigma=[np.full(4, 0.1 * (i + 1)) for i in range(3)])
    sub = obs.subset([2, 0])
    np.testing.assert_allclose(sub.corner_sigma[0], 0.3)
    np.testing.assert_allclose(sub.corner_sigma[1], 0.1)
    assert uwcalib.Observations(obj, pts, (10, 10)).subset([1]).corner_sigma == []
    with pytest.raises(InputError, match="corner sigmas"):
        uwcalib.Observations(obj, pts, (10, 10), corner_sigma=[np.ones(3)] * 3)


def test_detect_reports_a_sigma_per_corner(left_dir, tmp_path):
    obs = uwcalib.detect(left_dir, (9, 6), 1.0, cache_dir=tmp_path, quiet=True)
    assert len(obs.corner_sigma) == obs.n_views
    for sig, img in zip(obs.corner_sigma, obs.image_points):
        assert sig.shape == (len(img),) and np.all(np.isfinite(sig)) and np.all(sig > 0)
    again = uwcalib.detect(left_dir, (9, 6), 1.0, cache_dir=tmp_path, quiet=True)  # from the cache
    for a, b in zip(obs.corner_sigma, again.corner_sigma):
        np.testing.assert_array_equal(a, b)


def test_detection_is_the_same_on_one_thread_and_on_two(left_dir):
    one = uwcalib.detect(left_dir, (9, 6), 1.0, quiet=True, workers=1)
    two = uwcalib.detect(left_dir, (9, 6), 1.0, quiet=True, workers=2)
    assert one.names == two.names
    for a, b, sa, sb in zip(one.image_points, two.image_points, one.corner_sigma, two.corner_sigma):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(sa, sb)
    with pytest.raises(InputError, match="workers"):
        uwcalib.detect(left_dir, (9, 6), 1.0, quiet=True, workers=0)


def test_corner_weights_recover_the_noise_floor():
    from uwcalib.calib.refine import corner_weights

    rng = np.random.default_rng(3)
    detector = rng.uniform(0.02, 0.5, 4000)
    for floor in (0.0, 0.1, 0.3):
        residuals = rng.normal(size=(4000, 2)) * np.sqrt(detector ** 2 + floor ** 2)[:, None]
        sqrt_weight, estimate = corner_weights(detector, residuals, n_unknowns=0)
        assert abs(estimate - floor) < 0.02, (floor, estimate)
        assert np.median(sqrt_weight) == pytest.approx(1.0)
        # the weights order the corners as their total noise does
        assert np.all(np.diff(sqrt_weight[np.argsort(detector)]) <= 1e-12)


def _heteroscedastic(seed):
    """Synthetic corners of a known camera where half the views are 10× noisier than the others,
    each corner's true σ given as its detector σ; → (observations, true params)."""
    from uwcalib.models import Camera, get_model
    from uwcalib.synth.scene import corner_views

    camera = Camera(get_model("opencv5"), [800.0, 800.0, 640.0, 360.0, -0.1, 0.02, 0.0, 0.0, 0.0], (1280, 720))
    obs, _ = corner_views(camera, 12, np.random.default_rng(seed), noise_px=0.0)
    rng = np.random.default_rng(seed + 100)
    sigma = [np.full(len(p), 0.05 if v % 2 else 0.8) for v, p in enumerate(obs.image_points)]
    noisy = [p + rng.normal(size=p.shape) * s[:, None] for p, s in zip(obs.image_points, sigma)]
    return uwcalib.Observations(obs.object_points, noisy, obs.image_size, corner_sigma=sigma), camera.params


def test_weighting_by_the_detector_sigma_brings_the_calibration_closer_to_the_truth():
    errors = {"none": [], "detector": []}
    for seed in range(4):
        obs, truth = _heteroscedastic(seed)
        for weights in errors:
            result = uwcalib.calibrate(obs, optimizer="zhang", weights=weights)
            errors[weights].append(np.abs(result.theta[:4] - truth[:4]).max())
        assert result.weighting["floor_px"] < 0.05  # the given σ explain the residuals
        plain = uwcalib.calibrate(obs, optimizer="zhang")
        assert result.std_theta[0] < plain.std_theta[0]
        assert plain.weighting["weights"] == "none" and plain.weighting["floor_px"] < 0.05
        assert "--weights detector would weight the corners" in plain.summary()
    assert np.median(errors["detector"]) < 0.6 * np.median(errors["none"]), errors


def test_weights_need_the_detector_sigma_and_a_lens_model(left_obs):
    bare = uwcalib.Observations(left_obs.object_points, left_obs.image_points, left_obs.image_size)
    with pytest.raises(InputError, match="per-corner σ"):
        uwcalib.calibrate(bare, optimizer="zhang", weights="detector")
    with pytest.raises(InputError, match="weights"):
        uwcalib.calibrate(left_obs, housing="flat", weights="detector")
    with pytest.raises(InputError, match="weights"):
        uwcalib.calibrate(left_obs, weights="median")


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_a_weighted_calibration_file_keeps_the_corner_sigma_for_its_report(left_obs, tmp_path, suffix):
    from uwcalib.outputs.calibfile import load_full, save
    from uwcalib.outputs.html_report import report_from_file

    result = uwcalib.calibrate(left_obs, optimizer="zhang", weights="detector")
    path = tmp_path / f"calib{suffix}"
    save(result, path)
    record = load_full(path)
    assert record["corner_weights"] == "detector"
    assert record["corner_weights_floor_px"] == pytest.approx(result.weighting["floor_px"])
    for stored, sigma in zip(record["corner_sigma"], left_obs.corner_sigma):
        np.testing.assert_allclose(np.asarray(stored, float).ravel(), sigma)
    report_from_file(path, tmp_path / "report.html")
    page = (tmp_path / "report.html").read_text()
    assert "Corner uncertainty from the detector" in page
    assert f"The calibration weighted each corner by 1 / (σ² + σ_floor²), σ_floor {result.weighting['floor_px']:.3g} px" in page
    assert f"<td>fx</td><td>{result.theta[0]:.8g}</td><td>{result.std_theta[0]:.3g}</td>" in page  # the weighted σ


def test_a_degenerate_grid_block_loses_only_its_own_predictions():
    lattice = np.mgrid[0:9, 0:6].T.reshape(-1, 2).astype(float) * 30.0 + 40.0
    grid = lattice + np.random.default_rng(0).normal(0, 0.1, lattice.shape)  # detected corners, 0.1 px off
    grid[[0, 1, 2, 9, 10, 11, 18, 19, 20]] = grid[0]  # the top-left 3x3 block collapsed onto one point
    predicted = C.grid_prediction(grid, (9, 6))
    itself = np.all(predicted == grid, axis=1)  # no prediction: the corner itself
    assert 0 < itself.sum() <= 16  # at most the corners whose 3x3 blocks reach the collapse, not all 54
    far = np.arange(54).reshape(6, 9)[4:].ravel()
    assert np.all(np.linalg.norm(predicted[far] - lattice[far], axis=1) < 0.5)  # the others predicted


def _few_corners(k=4):
    """3 synthetic views of 4 corners each, with a detector σ: fewer residuals than unknowns."""
    from uwcalib.models import Camera, get_model
    from uwcalib.synth.scene import corner_views

    camera = Camera(get_model("opencv5"), [800.0, 800.0, 640.0, 360.0, -0.1, 0.02, 0.0, 0.0, 0.0], (1280, 720))
    obs, _ = corner_views(camera, 3, np.random.default_rng(0), noise_px=0.1)
    pick = np.random.default_rng(1).choice(len(obs.object_points[0]), k, replace=False)
    return uwcalib.Observations([p[pick] for p in obs.object_points], [p[pick] for p in obs.image_points],
                                obs.image_size, corner_sigma=[np.full(k, 0.05)] * 3)


def test_too_few_corners_for_the_noise_floor_is_a_clear_error_not_a_crash():
    obs = _few_corners()
    result = uwcalib.calibrate(obs, init="none", objective="refit", iterations=3, refine=False)
    assert result.weighting is None  # no degrees of freedom: no hint, and no traceback
    with pytest.raises(InputError, match="degrees of freedom"):
        uwcalib.calibrate(obs, init="none", objective="refit", iterations=3, weights="detector")


def test_weighted_uncertainty_and_advice_agree(left_obs):
    from uwcalib.outputs.advise import advise
    from uwcalib.calib.refine import weights_of
    from uwcalib.calib.uncertainty import uncertainty_map

    result = uwcalib.calibrate(left_obs, optimizer="zhang", weights="detector", loss="huber")
    assert "robust least squares (huber" in result.refine_note  # the loss is not dropped on this path
    camera = result.camera
    worst = np.nanmax(uncertainty_map(camera, result.covariance["covariance"], np.inf, 48)["sigma"])
    advice = advise(left_obs, camera, result.rvecs, result.tvecs, sqrt_weight=weights_of(result.weighting, left_obs))
    assert advice["worst_px"] == pytest.approx(worst, rel=1e-6)
    unweighted = advise(left_obs, camera, result.rvecs, result.tvecs)
    assert unweighted["worst_px"] != pytest.approx(worst, rel=1e-3)  # the weights do change it


def test_in_order_runs_on_the_threads_asked_and_keeps_the_order():
    import threading
    import time

    from uwcalib.detection.images import in_order

    def work(i):
        time.sleep(0.01 * (i % 3))  # later items can finish first
        return i, threading.get_ident()

    results = list(in_order(work, range(12), workers=2))
    assert [i for i, _ in results] == list(range(12))
    assert len({t for _, t in results}) == 2
    assert len({t for _, t in in_order(work, range(4), workers=1)}) == 1
