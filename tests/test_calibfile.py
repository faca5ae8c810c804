import json

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.outputs import calibfile
from uwcalib.core.errors import InputError


@pytest.fixture(scope="module")
def result(left_obs):
    return uwcalib.calibrate(left_obs, optimizer="sma", iterations=20, seed=3)


def test_yaml_reads_back_with_filestorage(result, tmp_path):
    path = tmp_path / "calib.yaml"
    result.save(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), result.camera_matrix)
    np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(), result.dist_coeffs)
    assert fs.getNode("distortion_coefficients").mat().shape == (1, 5)
    assert fs.getNode("image_width").real() == 640 and fs.getNode("image_height").real() == 480
    assert fs.getNode("rms").real() == result.rms
    assert fs.getNode("optimizer").string() == "sma"
    assert fs.getNode("metric").string() == "mean"
    assert fs.getNode("iterations").real() == 20 and fs.getNode("seed").real() == 3
    assert fs.getNode("uwcalib_version").string() == uwcalib.__version__
    assert fs.getNode("nfev").real() == result.nfev
    fs.release()
    loaded = calibfile.load(path)
    np.testing.assert_array_equal(loaded["camera_matrix"], result.camera_matrix)


def test_json_has_the_same_content(result, tmp_path):
    path = tmp_path / "calib.json"
    result.save(path)
    record = json.loads(path.read_text())
    assert record["camera_matrix"] == result.camera_matrix.tolist()
    assert record["error_rms"] == result.metrics["rms"] and record["optimizer"] == "sma"
    assert len(record["detection"]) == 13


def test_missing_folder_is_input_error_and_writes_nothing(result, tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        result.save(tmp_path / "absent" / "calib.yaml")
    assert not (tmp_path / "absent").exists()


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "out.yaml"
    calibfile.atomic_write(target, "previous")  # uwcalib's: replaceable

    def exploding_write(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr("os.fsync", exploding_write)  # a full disk: fails while staging
    with pytest.raises(RuntimeError):
        calibfile.atomic_write(target, "new content")
    assert target.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".uwcalib-")] == ["out.yaml"]
