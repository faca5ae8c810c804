"""Corner refinement (uwcalib.corners): accuracy against known corners, uncertainty, plumbing."""

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib import corners as C
from uwcalib.errors import InputError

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
