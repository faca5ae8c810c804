"""The pose-refit objective, joint refinement and starting without Zhang."""

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.core.errors import InputError
from uwcalib.calib.pose_refit import RefitObjective, point_residual_jacobian
from uwcalib.calib.zhang import zhang_calibrate


def test_refit_at_zhang_equals_zhang_rms(left_obs):
    zhang = zhang_calibrate(left_obs)
    f = RefitObjective(left_obs, zhang.rvecs, zhang.tvecs, "rms")
    assert f(zhang.theta) == pytest.approx(zhang.rms, rel=1e-12)
    # from the views' homographies instead of Zhang's poses: the same optimum
    g = RefitObjective(left_obs, None, None, "rms")
    assert g(zhang.theta) == pytest.approx(zhang.rms, rel=1e-9)
    rvecs, tvecs = f.poses(zhang.theta)
    np.testing.assert_allclose(tvecs, zhang.tvecs, rtol=1e-6, atol=1e-6)


def test_refit_never_worse_than_fixed_poses(left_obs):
    """Re-solving the poses can only lower the squared error of any candidate."""
    zhang = zhang_calibrate(left_obs)
    thetas = zhang.theta * (1 + np.random.default_rng(0).normal(0, 2e-3, (20, 9)))
    refit = RefitObjective(left_obs, zhang.rvecs, zhang.tvecs, "rms")(thetas)
    fixed = uwcalib.ReprojectionObjective(left_obs, zhang.rvecs, zhang.tvecs, "rms")(thetas)
    assert np.all(refit <= fixed * (1 + 1e-12))


def test_pose_jacobian_matches_finite_differences(left_obs):
    zhang = zhang_calibrate(left_obs)
    rng = np.random.default_rng(1)
    for view in (0, 5, 12):
        R = cv2.Rodrigues(zhang.rvecs[view])[0]
        t = zhang.tvecs[view]
        for j in rng.choice(54, 3, replace=False):
            X, observed = left_obs.object_points[view][j], left_obs.image_points[view][j]
            _, J, ok = point_residual_jacobian(zhang.theta, X, R, t, observed)
            assert ok
            numeric = np.zeros((2, 6))
            for i in range(6):
                step = np.zeros(6)
                step[i] = 1e-6
                plus, _, _ = point_residual_jacobian(zhang.theta, X, cv2.Rodrigues(step[:3])[0] @ R, t + step[3:], observed)
                minus, _, _ = point_residual_jacobian(zhang.theta, X, cv2.Rodrigues(-step[:3])[0] @ R, t - step[3:], observed)
                numeric[:, i] = (plus - minus) / 2e-6
            np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-5 * np.abs(J).max())


def test_refinement_never_worse_than_opencv(left_obs, synthetic_obs):
    for obs in (left_obs, synthetic_obs[0]):
        reference = zhang_calibrate(obs).rms
        for kwargs in (dict(objective="fixed"), dict(objective="refit"), dict(objective="refit", coordinates="raw",
                                                                             bounds="paper", include_start=False)):
            res = uwcalib.calibrate(obs, optimizer="orsma", iterations=60, seed=0, refine=True, **kwargs)
            assert res.refined and res.rms <= reference * (1 + 1e-9), kwargs
            assert res.metrics["rms"] == pytest.approx(res.rms, rel=1e-9)


def test_init_none_recovers_the_synthetic_truth(synthetic_obs):
    obs, truth = synthetic_obs
    res = uwcalib.calibrate(obs, optimizer="orsma", iterations=80, seed=0, objective="refit", init="none",
                            refine=True, never_worse=False, include_start=False)
    assert res.bounds_name == "fov" and res.init == "none"
    assert res.rms == pytest.approx(zhang_calibrate(obs).rms, rel=1e-6)
    assert abs(res.theta[0] / truth[0] - 1) < 0.01 and np.all(np.abs(res.theta[2:4] - truth[2:4]) < 5)


def test_init_none_implies_refit(left_obs):
    res = uwcalib.calibrate(left_obs, optimizer="sma", iterations=5, init="none", refine=False)
    assert res.objective == "refit" and res.bounds_name == "fov"
    with pytest.raises(InputError, match="refit"):  # fixed poses need a start to hold them at
        uwcalib.calibrate(left_obs, optimizer="sma", iterations=5, init="none", objective="fixed")


def planted_outliers(obs, fraction=0.05, seed=0):
    """A copy of ``obs`` with ``fraction`` of its corners moved 4–15 px in a random direction."""
    rng = np.random.default_rng(seed)
    image_points, truth = [], []
    for img in obs.image_points:
        moved = img.copy()
        mask = rng.random(len(img)) < fraction
        angle = rng.uniform(0, 2 * np.pi, mask.sum())
        moved[mask] += rng.uniform(4, 15, mask.sum())[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
        image_points.append(moved)
        truth.append(mask)
    return uwcalib.Observations(obs.object_points, image_points, obs.image_size), np.concatenate(truth)


def test_outlier_flagging_finds_planted_outliers(synthetic_obs):
    """5 % of the corners moved 4–15 px: flagged after a robust fit with ≥ 90 % recall and ≤ 1 %
    false flags; reject_outliers removes exactly the flagged corners and refits."""
    obs, planted = planted_outliers(synthetic_obs[0])
    starts = np.concatenate([[0], np.cumsum([len(p) for p in obs.image_points])])
    robust = uwcalib.calibrate(obs, optimizer="orsma", iterations=20, refine=True, loss="soft_l1")
    flagged = np.zeros(len(planted), dtype=bool)
    for view, index, _ in robust.outliers:
        flagged[starts[obs.names.index(view)] + index] = True
    recall = (flagged & planted).sum() / planted.sum()
    false_rate = (flagged & ~planted).sum() / (~planted).sum()
    assert recall >= 0.9 and false_rate <= 0.01, (recall, false_rate)
    rejected = uwcalib.calibrate(obs, optimizer="orsma", iterations=20, refine=True, loss="soft_l1", reject_outliers=True)
    assert len(rejected.rejected) == flagged.sum()
    assert rejected.rms < 0.6  # what is left carries 0.3 px noise per axis


def test_robust_loss_resists_outliers(synthetic_obs):
    obs, truth = synthetic_obs[0], synthetic_obs[1]
    dirty, _ = planted_outliers(obs, seed=3)
    plain = uwcalib.calibrate(dirty, optimizer="zhang")
    robust = uwcalib.calibrate(dirty, optimizer="orsma", iterations=20, refine=True, loss="soft_l1")
    plain_error = abs(plain.theta[0] - truth[0]) + np.hypot(*(plain.theta[2:4] - truth[2:4]))
    robust_error = abs(robust.theta[0] - truth[0]) + np.hypot(*(robust.theta[2:4] - truth[2:4]))
    assert robust_error < plain_error
