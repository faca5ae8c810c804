"""Adding a camera model touches ``models/`` only: a model registered from this file, with its
own name, boxes, start and suggestion, calibrates a small synthetic set through the whole
pipeline (start, search, refinement, uncertainty, verdict) with no other module told about it.

The toy is the equidistant fisheye ``r = f θ`` (Kannala & Brandt 2006, Eq. 2 with no
distortion terms): kb4's compiled map with its four coefficients held at 0. A model with a map of
its own also needs its compiled point and inverse in its module and one line each in the
dispatch of ``models/lenses.py`` — still inside ``models/``, but not something a test file can
add (docs/architecture.md, "Adding a camera model")."""

from __future__ import annotations

import numpy as np
import pytest

import uwcalib
from uwcalib import models
from uwcalib.core.errors import InputError
from uwcalib.core.observations import Observations
from uwcalib.core.targets import board_points
from uwcalib.models import Camera, CameraModel, kb4, kernels
from uwcalib.synth.scene import project_points, sample_poses

NAME = "equidistant-toy"
SIZE = (800, 600)


def _equidistant_box(model, image_size):
    """fx, fy: an equidistant field of view of 100–200°; the centre ± 5 %; the coefficients
    within ± 0.01 of 0 (held there by ``fix``)."""
    width, height = image_size
    f_lo, f_hi = model.focal_for_fov(image_size, 200.0), model.focal_for_fov(image_size, 100.0)
    lb = np.array([f_lo, f_lo, 0.45 * width, 0.45 * height, -0.01, -0.01, -0.01, -0.01])
    ub = np.array([f_hi, f_hi, 0.55 * width, 0.55 * height, 0.01, 0.01, 0.01, 0.01])
    return lb, ub, np.clip(model.nominal(image_size), lb, ub)


def _toy() -> CameraModel:
    return CameraModel(
        NAME, kernels.KB4, kb4.NAMES, opencv=None, n_dist=0, ros=None, max_fov_deg=359.0,
        description="equidistant fisheye r = f theta (a test's toy)", reference="Kannala & Brandt 2006, Eq. 2",
        tight_distortion=(0.01, 0.01, 0.01, 0.01), fov_box_rule=_equidistant_box, wider="kb4")


@pytest.fixture
def registered(monkeypatch):
    monkeypatch.setattr(models, "MODELS", dict(models.MODELS))  # the registry as it was, after the test
    monkeypatch.setattr(models, "MODEL_NAMES", models.MODEL_NAMES)
    return models.register(_toy())


def _synthetic(model, rng):
    truth = Camera(model, np.array([260.0, 262.0, 405.0, 296.0, 0.0, 0.0, 0.0, 0.0]), SIZE)
    board = board_points((9, 6), 30.0)
    poses = sample_poses(16, truth, SIZE, (9, 6), 30.0, 0.05, rng, distance=(150.0, 300.0))  # boards over the image: the verdict asks for its coverage
    pixels = [project_points(board @ R.T + t, truth) + rng.normal(0.0, 0.2, (len(board), 2)) for R, t in poses]
    return Observations([board] * len(pixels), pixels, SIZE), truth


def test_a_model_registered_from_a_test_calibrates(registered):
    assert models.get_model(NAME) is registered and NAME in models.MODEL_NAMES
    obs, truth = _synthetic(registered, np.random.default_rng(3))
    res = uwcalib.calibrate(obs, model=NAME, fix=("k1", "k2", "k3", "k4"), iterations=30, population=12, seed=0)
    assert res.camera.model is registered
    np.testing.assert_allclose(res.camera.params[:4], truth.params[:4], rtol=5e-3)
    assert np.all(res.camera.params[4:] == 0.0)  # held
    assert res.rms < 0.3  # the corners' noise: 0.2 px per coordinate, rms over both ≈ 0.28
    assert res.verdict.ok, res.verdict


def test_register_refuses_a_model_without_its_data_or_map(monkeypatch):
    monkeypatch.setattr(models, "MODELS", dict(models.MODELS))
    monkeypatch.setattr(models, "MODEL_NAMES", models.MODEL_NAMES)
    from dataclasses import replace

    with pytest.raises(InputError, match="taken"):
        models.register(replace(_toy(), name="kb4"))
    with pytest.raises(InputError, match="compiled lens map"):
        models.register(replace(_toy(), code=kernels.DS))  # ds's map has 6 parameters, not 8
    with pytest.raises(InputError, match="fov_box_rule"):
        models.register(replace(_toy(), fov_box_rule=None))
