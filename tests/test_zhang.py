import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.calib.zhang import zhang_calibrate


def test_zhang_equals_cv2_calibrate_camera(left_obs):
    zhang = zhang_calibrate(left_obs)
    rms, K, dist, _, _ = cv2.calibrateCamera(
        [p.astype(np.float64) for p in left_obs.object_points],  # float64: sub-pixel corners as detected
        [p.astype(np.float64).reshape(-1, 1, 2) for p in left_obs.image_points],
        left_obs.image_size, None, None,
    )
    assert zhang.rms == pytest.approx(rms, rel=1e-12)
    np.testing.assert_allclose(zhang.camera_matrix, K, rtol=1e-12)
    np.testing.assert_allclose(zhang.dist_coeffs, dist.ravel()[:5], rtol=1e-12)
    assert zhang.per_view_rms.shape == (13,) and zhang.rvecs.shape == (13, 3)


def test_optimizer_zhang_result(left_obs):
    res = uwcalib.calibrate(left_obs, optimizer="zhang")
    zhang = zhang_calibrate(left_obs)
    np.testing.assert_array_equal(res.camera_matrix, zhang.camera_matrix)
    assert res.rms == zhang.rms and res.nfev == 0 and res.history.size == 0
    assert res.metrics["rms"] == pytest.approx(zhang.rms, rel=1e-9)


def test_fewer_than_three_views_is_input_error(left_obs):
    with pytest.raises(uwcalib.InputError, match="at least 3"):
        uwcalib.calibrate(left_obs.subset([0, 1]), optimizer="zhang")


def test_calibrate_accepts_raw_arrays(left_obs):
    res = uwcalib.calibrate(
        object_points=left_obs.object_points, image_points=left_obs.image_points,
        image_size=left_obs.image_size, optimizer="zhang",
    )
    assert res.camera_matrix.shape == (3, 3) and res.dist_coeffs.shape == (5,) and res.theta.shape == (9,)
