import numpy as np
import pytest

import uwcalib
from uwcalib.core.errors import InputError
from uwcalib.calib.objective import ReprojectionObjective, report_metrics
from uwcalib.calib.zhang import zhang_calibrate


def tiny_case():
    """Two views, identity pose, pinhole f=100, c=(0,0): residuals chosen by hand.

    view 0: 2 corners off by (3, 4) → 5 px and (0, 0) → 0 px
    view 1: 1 corner off by (0, 2) → 2 px
    """
    theta = np.array([100.0, 100.0, 0.0, 0.0, 0, 0, 0, 0, 0])
    obj0 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    obj1 = np.array([[0.0, 1.0, 0.0]])
    # with rvec 0, tvec (0, 0, 10): pixel = 100 * (X, Y) / 10 = 10 * (X, Y)
    img0 = np.array([[0.0 - 3, 0.0 - 4], [10.0, 0.0]])
    img1 = np.array([[0.0, 10.0 - 2]])
    obs = uwcalib.Observations([obj0, obj1], [img0, img1], (100, 100))
    rvecs = np.zeros((2, 3))
    tvecs = np.array([[0, 0, 10.0], [0, 0, 10.0]])
    return obs, rvecs, tvecs, theta


HAND = {
    "sum": 5 + 0 + 2,                                        # Σ‖e‖
    "mean": 7 / 3,                                           # Σ‖e‖ / N
    "rms": np.sqrt((25 + 0 + 4) / 3),                        # √(Σ‖e‖² / N)
    "tutorial": (np.sqrt(25 + 0) / 2 + np.sqrt(4) / 1) / 2,  # mean over views of ‖e_v‖₂ / N_v
}


@pytest.mark.parametrize("metric", list(HAND))
def test_each_metric_on_a_hand_worked_case(metric):
    obs, rvecs, tvecs, theta = tiny_case()
    f = ReprojectionObjective(obs, rvecs, tvecs, metric)
    assert f(theta[None, :])[0] == pytest.approx(HAND[metric], rel=1e-12)
    assert f.metrics(theta)[metric] == pytest.approx(HAND[metric], rel=1e-12)


def test_batch_kernel_matches_reference_definitions(left_obs):
    zhang = zhang_calibrate(left_obs)
    rng = np.random.default_rng(3)
    thetas = zhang.theta * (1 + rng.normal(0, 1e-3, (25, 9)))
    for metric in uwcalib.METRICS:
        f = ReprojectionObjective(left_obs, zhang.rvecs, zhang.tvecs, metric)
        batch = f(thetas)
        assert batch.shape == (25,)
        expected = [report_metrics(f.residuals(t), f.points_per_view)[metric] for t in thetas]
        np.testing.assert_allclose(batch, expected, rtol=1e-12)
        assert f.nfev == 25


def test_rms_at_zhang_equals_opencv_rms(left_obs):
    zhang = zhang_calibrate(left_obs)
    f = ReprojectionObjective(left_obs, zhang.rvecs, zhang.tvecs, "rms")
    assert f(zhang.theta) == pytest.approx(zhang.rms, rel=1e-9)
    np.testing.assert_allclose(f.per_view_rms(zhang.theta), zhang.per_view_rms, rtol=1e-6)


def test_non_finite_candidates_score_inf():
    obs, rvecs, tvecs, theta = tiny_case()
    f = ReprojectionObjective(obs, rvecs, tvecs, "mean")
    bad = theta.copy()
    bad[0] = np.nan
    out = f(np.stack([theta, bad]))
    assert np.isfinite(out[0]) and out[1] == np.inf


def test_unknown_metric_is_input_error():
    obs, rvecs, tvecs, _ = tiny_case()
    with pytest.raises(InputError, match="metric"):
        ReprojectionObjective(obs, rvecs, tvecs, "median")


def test_the_parallel_kernels_give_the_serial_numbers(left_obs, monkeypatch):
    """Each kernel has a parallel and a serial variant (the test workers, like reproduce's, run
    one numba thread and so the serial ones): both give the same scores, to the last bit, for the
    fixed-pose and the pose-refitting objectives (opencv5; the variants are one source compiled
    twice, with or without ``prange``)."""
    import numba

    from uwcalib.calib.pose_refit import RefitObjective
    from uwcalib.models import _common

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core: numba runs one thread and the parallel variants are never picked")
    zhang = zhang_calibrate(left_obs)
    thetas = zhang.theta * (1 + np.random.default_rng(4).normal(0, 1e-3, (31, 9)))
    objectives = [ReprojectionObjective(left_obs, zhang.rvecs, zhang.tvecs, "tutorial"),
                  RefitObjective(left_obs, zhang.rvecs, zhang.tvecs, "rms")]
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = [f(thetas) for f in objectives]
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        monkeypatch.setattr(_common, "SERIAL_BELOW", 0)  # every call parallel
        parallel = [f(thetas) for f in objectives]
    finally:
        numba.set_num_threads(before)
    for one, many in zip(serial, parallel):
        assert np.all(np.isfinite(one))
        np.testing.assert_array_equal(one, many)
