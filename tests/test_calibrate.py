import numpy as np
import pytest

import uwcalib
from uwcalib.calib.search_space import COORDINATES


@pytest.mark.parametrize("coordinates", COORDINATES)
def test_no_optimizer_beats_zhang_rms_with_fixed_poses(left_obs, coordinates):
    """With the poses fixed at Zhang's, Zhang's intrinsics are a least-squares stationary point
    of the rms objective: ending clearly below it would mean the objective is wrong."""
    for name in uwcalib.OPTIMIZERS[1:]:
        res = uwcalib.calibrate(left_obs, optimizer=name, iterations=150, metric="rms",
                                coordinates=coordinates, include_start=False, seed=5)
        zhang = res.zhang_metrics["rms"]
        assert res.metrics["rms"] >= zhang * (1 - 1e-6), (name, coordinates)
        assert res.coordinates == coordinates


def test_orsma_centred_reaches_the_least_squares_optimum(left_obs):
    res = uwcalib.calibrate(left_obs, optimizer="orsma", iterations=1000, metric="rms",
                            coordinates="centred", include_start=False, seed=0)
    assert res.metrics["rms"] == pytest.approx(res.zhang_metrics["rms"], rel=1e-4)
    assert 1000 * 60 <= res.nfev <= 1000 * 61  # 2N per iteration, + 1 when ONP perturbs (p = 0.5)


def test_same_seed_same_calibration_and_seed_matters(left_obs):
    a = uwcalib.calibrate(left_obs, optimizer="orsma", iterations=80, seed=11)
    b = uwcalib.calibrate(left_obs, optimizer="orsma", iterations=80, seed=11)
    c = uwcalib.calibrate(left_obs, optimizer="orsma", iterations=80, seed=12)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.history, c.history)


def test_include_start_means_never_worse_than_zhang_under_the_fitness(left_obs):
    for name in ("soa", "pso", "sma"):
        res = uwcalib.calibrate(left_obs, optimizer=name, iterations=30, metric="mean", coordinates="raw", seed=0,
                                refine=False)
        assert res.metrics["mean"] <= res.zhang_metrics["mean"]
        # the history is the compiled kernel's figure (fast-math sums: equal to the reference to 1e-12)
        assert res.history[0] <= res.zhang_metrics["mean"] * (1 + 1e-12)


def test_result_fields(left_obs):
    res = uwcalib.calibrate(left_obs, optimizer="pso", iterations=40, population=20, seed=0, max_evaluations=500)
    assert res.nfev == 500 and res.nit == 25 and res.stop_reason == "max_evaluations"
    assert res.history.shape == (25,)
    assert res.per_view_rms.shape == (13,)
    np.testing.assert_allclose(res.camera_matrix[[0, 1, 0, 1], [0, 1, 2, 2]], res.theta[:4])
    assert res.rms == pytest.approx(res.metrics["rms"])
    assert "mean=" in res.summary() and "evaluations 500" in res.summary()


def test_custom_bounds_and_their_errors(left_obs):
    zhang = uwcalib.calibrate(left_obs, optimizer="zhang").theta
    lb, ub = zhang - np.abs(zhang) * 0.01 - 1e-4, zhang + np.abs(zhang) * 0.01 + 1e-4
    res = uwcalib.calibrate(left_obs, optimizer="sma", iterations=20, bounds=(lb, ub))
    assert res.bounds_name == "custom" and np.all(res.theta >= lb) and np.all(res.theta <= ub)
    with pytest.raises(uwcalib.InputError, match="lb >= ub"):
        uwcalib.calibrate(left_obs, optimizer="sma", iterations=5, bounds=(ub, lb))
    with pytest.raises(uwcalib.InputError, match="9 values"):
        uwcalib.calibrate(left_obs, optimizer="sma", iterations=5, bounds=(lb[:5], ub[:5]))
    with pytest.raises(uwcalib.InputError, match="optimizer"):
        uwcalib.calibrate(left_obs, optimizer="gwo")
    with pytest.raises(uwcalib.InputError, match="coordinates"):
        uwcalib.calibrate(left_obs, optimizer="sma", coordinates="polar")


def test_synthetic_views_recover_the_true_camera(synthetic_obs):
    obs, truth = synthetic_obs
    res = uwcalib.calibrate(obs, optimizer="orsma", iterations=200, metric="rms", seed=0)
    assert abs(res.theta[0] - truth[0]) / truth[0] < 0.01
    assert res.rms == pytest.approx(0.3 * np.sqrt(2), rel=0.15)  # 0.3 px noise per axis
