"""The library as an OpenCV user scripts it: quiet, short to print, OpenCV's conventions."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import sys
import cv2, numpy as np, uwcalib

images, out = sys.argv[1], sys.argv[2]
obs = uwcalib.detect(images, pattern=(9, 6), square=25.0)
res = uwcalib.calibrate(obs)
px = res.camera.project(obs.object_points[0], res.rvecs[0], res.tvecs[0])   # as cv2.projectPoints
ref, _ = cv2.projectPoints(obs.object_points[0], res.rvecs[0], res.tvecs[0], res.camera_matrix, res.dist_coeffs)
undistorted = cv2.undistort(cv2.imread(images + "/left01.jpg"), res.camera_matrix, res.dist_coeffs)
res.save(out)
camera = uwcalib.load(out)
print(np.abs(px - ref.reshape(-1, 2)).max(), np.abs(camera.params - res.theta).max(), undistorted.shape)
print(repr(obs))
print(repr(res))
"""


def test_an_opencv_style_script_runs_without_a_word_on_stderr(left_dir, tmp_path):
    """detect → calibrate → project (rvec, tvec) → cv2.undistort → save → load: nothing on stderr,
    projections equal to cv2.projectPoints', the loaded camera the saved one, short reprs."""
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(left_dir), str(tmp_path / "calib.yaml")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    numbers, observations, result = done.stdout.splitlines()
    projection_gap, parameter_gap, shape = numbers.split(" ", 2)
    assert float(projection_gap) < 1e-6 and float(parameter_gap) == 0.0 and shape == "(480, 640, 3)"
    assert observations == "Observations(13 views, 702 corners, image 640x480, with each corner's sigma)"
    assert result.startswith("CalibrationResult(model opencv5, optimizer orsma, rms 0.15") and "verdict ok" in result
    assert sorted(p.name for p in tmp_path.iterdir()) == [".uwcalib-written.json", "calib.yaml"]


def test_project_takes_a_pose_or_camera_frame_points():
    import numpy as np
    import pytest

    import uwcalib
    from uwcalib.models import OPENCV5, Camera

    camera = Camera(OPENCV5, np.array([500.0, 500.0, 320.0, 240.0, 0.1, 0.0, 0.0, 0.0, 0.0]), (640, 480))
    board = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [0.0, 30.0, 0.0]])
    rvec, tvec = np.array([0.1, -0.2, 0.05]), np.array([-20.0, 10.0, 400.0])
    import cv2

    R = cv2.Rodrigues(rvec)[0]
    np.testing.assert_allclose(camera.project(board, rvec, tvec), camera.project(board @ R.T + tvec), rtol=1e-12)
    with pytest.raises(uwcalib.InputError, match="both rvec and tvec"):
        camera.project(board, rvec)
    with pytest.raises(uwcalib.InputError, match="3 numbers"):
        camera.project(board, rvec[:2], tvec)
