import cv2
import numpy as np
import pytest

from uwcalib.models.paper import PARAM_NAMES, project, theta_from_opencv, theta_to_opencv, to_camera_frame


def random_camera(rng):
    return np.array([
        rng.uniform(300, 2000), rng.uniform(300, 2000), rng.uniform(200, 1000), rng.uniform(150, 800),
        rng.uniform(-0.5, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2),
        rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01),
    ])


def random_points(rng, n=60):
    return np.column_stack([rng.uniform(-300, 300, n), rng.uniform(-200, 200, n), rng.uniform(400, 1500, n)])


def test_conversion_round_trip_and_order():
    theta = np.arange(1.0, 10.0)
    K, dist = theta_to_opencv(theta)
    assert K[0, 0] == 1 and K[1, 1] == 2 and K[0, 2] == 3 and K[1, 2] == 4 and K[2, 2] == 1
    # OpenCV order (k1, k2, p1, p2, k3) from paper order (k1, k2, k3, p1, p2) = (5, 6, 7, 8, 9)
    np.testing.assert_array_equal(dist, [5, 6, 8, 9, 7])
    np.testing.assert_array_equal(theta_from_opencv(K, dist), theta)
    assert PARAM_NAMES[6] == "k3" and PARAM_NAMES[7] == "p1"


def test_single_projection_matches_opencv():
    rng = np.random.default_rng(0)
    for _ in range(20):
        theta = random_camera(rng)
        points = random_points(rng)
        K, dist = theta_to_opencv(theta)
        expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)
        np.testing.assert_allclose(project(theta, points), expected.reshape(-1, 2), rtol=0, atol=1e-9)


def test_batched_projection_matches_opencv_per_candidate():
    rng = np.random.default_rng(1)
    thetas = np.stack([random_camera(rng) for _ in range(12)])
    points = random_points(rng, 80)
    pixels = project(thetas, points)
    assert pixels.shape == (12, 80, 2)
    for theta, got in zip(thetas, pixels):
        K, dist = theta_to_opencv(theta)
        expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)
        np.testing.assert_allclose(got, expected.reshape(-1, 2), rtol=0, atol=1e-9)


def test_posed_projection_matches_opencv():
    rng = np.random.default_rng(2)
    theta = random_camera(rng)
    board = np.column_stack([rng.uniform(0, 200, 40), rng.uniform(0, 150, 40), np.zeros(40)])
    rvec, tvec = rng.uniform(-0.5, 0.5, 3), np.array([-100.0, -70.0, 800.0])
    K, dist = theta_to_opencv(theta)
    expected, _ = cv2.projectPoints(board, rvec, tvec, K, dist)
    got = project(theta, to_camera_frame(board, rvec, tvec))
    np.testing.assert_allclose(got, expected.reshape(-1, 2), rtol=0, atol=1e-9)


def test_rejects_bad_shapes():
    with pytest.raises(ValueError):
        theta_to_opencv(np.zeros(8))
    with pytest.raises(ValueError):
        project(np.zeros(9), np.zeros((4, 2)))
