"""Diagnostics: uncertainties, flagged views, sharpness, cross-validation, ROS files, undistortion."""

import shutil
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.outputs import calibfile
from uwcalib.cli import main
from uwcalib.calib.diagnostics import intrinsic_uncertainty
from uwcalib.calib.zhang import zhang_calibrate

from conftest import data_set


def test_uncertainties_agree_with_opencv(left_obs, synthetic_obs):
    for obs in (left_obs, synthetic_obs[0]):
        zhang = zhang_calibrate(obs)
        ours = intrinsic_uncertainty(obs, zhang.theta, zhang.rvecs, zhang.tvecs)["theta"]
        np.testing.assert_allclose(ours, zhang.std_intrinsics, rtol=0.01)
        assert uwcalib.calibrate(obs, optimizer="zhang").std_theta == pytest.approx(ours)


def test_a_planted_bad_view_is_flagged_by_name_and_a_clean_set_has_none(synthetic_obs):
    obs, _ = synthetic_obs
    clean = uwcalib.calibrate(obs, optimizer="zhang")
    assert not any(v["flags"] for v in clean.views)
    shifted = [p.copy() for p in obs.image_points]
    shifted[4][: len(shifted[4]) // 2] += 3.0  # half of view004's corners shifted 3 px
    bad = uwcalib.Observations(obs.object_points, shifted, obs.image_size, list(obs.names))
    res = uwcalib.calibrate(bad, optimizer="zhang")
    flagged = [v["name"] for v in res.views if v["flags"]]
    assert flagged == [obs.names[4]]
    assert obs.names[4] in res.summary()
    dropped = uwcalib.calibrate(bad, optimizer="zhang", drop_flagged=True)
    assert [v["name"] for v in dropped.dropped_views] == [obs.names[4]]
    assert dropped.rms < dropped.before_drop["rms"]


def test_a_blurred_image_has_the_worst_sharpness(left_dir, tmp_path):
    files = sorted(left_dir.glob("*.jpg"))[:5]
    for p in files:
        shutil.copy(p, tmp_path / p.name)
    target = tmp_path / files[2].name
    cv2.imwrite(str(target), cv2.GaussianBlur(cv2.imread(str(target)), (0, 0), 2.5))
    obs = uwcalib.detect(tmp_path, (9, 6), 1.0, quiet=True)
    sharpness = {r.name: r.sharpness for r in obs.report}
    assert max(sharpness, key=sharpness.get) == files[2].name


def test_kfold_held_out_error_is_near_the_noise_level(synthetic_obs):
    obs, _ = synthetic_obs  # 0.3 px noise per axis: rms of a 2-D residual ≈ 0.42 px
    res = uwcalib.calibrate(obs, optimizer="zhang", validate="kfold:7")
    assert res.validation["folds"] == 7
    assert 0.35 < res.validation["held_out_rms"] < 0.5
    assert res.validation["held_out_rms"] >= res.rms * 0.95  # held out is not better than training
    with pytest.raises(uwcalib.InputError, match="^validate"):
        uwcalib.calibrate(obs, optimizer="zhang", validate="kfold:1")


def test_ros_camera_info_round_trip_and_references(left_obs, tmp_path):
    res = uwcalib.calibrate(left_obs, optimizer="zhang")
    path = tmp_path / "ost.yaml"
    calibfile.save_ros(res, path, camera_name="left")
    back = calibfile.load(path)
    np.testing.assert_allclose(back["camera_matrix"], res.camera_matrix, rtol=1e-9)
    np.testing.assert_allclose(back["distortion_coefficients"], res.dist_coeffs, rtol=1e-8, atol=1e-15)
    assert back["image_width"] == 640 and back["camera_name"] == "left"
    reference = calibfile.load(data_set("bluerov-playground-wideangle-7x5") / "ost.yaml")
    assert reference["format"] == "ros" and reference["image_width"] == 1024
    assert reference["camera_matrix"][0, 0] == pytest.approx(514.327639)
    np.testing.assert_allclose(reference["distortion_coefficients"], [-0.287221, 0.068394, -0.001606, -0.000110, 0.0])


def _line_residual(corners, pattern):
    """RMS distance of each board row's corners from their best-fit line, px."""
    cols, rows = pattern
    out = []
    for row in corners.reshape(rows, cols, 2):
        centred = row - row.mean(axis=0)
        _, s, _ = np.linalg.svd(centred, full_matrices=False)
        out.append(s[-1] ** 2 / cols)
    return float(np.sqrt(np.mean(out)))


def test_undistort_straightens_lines(tmp_path, capsys):
    from uwcalib.synth import SynthSpec, synthesize

    # wide angle, 960x540 (the lines' curvature is the distortion's, in normalised coordinates:
    # 0.56 of the pixels of 1280x720 renders the same test)
    theta = np.array([420.0, 420.75, 480.75, 271.5, -0.42, 0.22, -0.06, 0.0008, -0.0005])
    K, dist = uwcalib.theta_to_opencv(theta)
    truth = synthesize(tmp_path / "wide", SynthSpec(seed=3, views=3, holdout_views=0, water="none", image_size=(960, 540),
                                                   camera_matrix=K, dist_coeffs=dist))
    calib = tmp_path / "true.yaml"  # the true camera, as a ROS camera_info file
    from uwcalib.models import OPENCV5, Camera

    calib.write_text(calibfile.camera_info_text(Camera(OPENCV5, theta, (960, 540))))
    code = main(["undistort", str(calib), str(tmp_path / "wide"), "--out", str(tmp_path / "flat"), "--alpha", "1", "-q"])
    assert code == 0
    checked = 0
    for view in truth["views"]:
        after = cv2.imread(str(tmp_path / "flat" / view["name"]), cv2.IMREAD_GRAYSCALE)
        c0 = np.array(view["corners"])  # exact projections: the curved rows
        c1 = uwcalib.detection.detect_corners(after, (9, 6), "auto")[0]
        if c1 is None:
            continue
        assert _line_residual(c1, (9, 6)) * 10 <= _line_residual(c0, (9, 6)), view["name"]
        checked += 1
    assert checked >= 2


def test_undistort_bad_inputs(tmp_path, capsys):
    code = main(["undistort", str(tmp_path / "missing.yaml"), str(tmp_path), "--out", str(tmp_path / "o")])
    assert code == 2 and "missing.yaml" in capsys.readouterr().err


def test_html_report_renders_in_headless_chromium(left_dir, tmp_path, capsys):
    import os
    import subprocess

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    report = tmp_path / "report.html"
    code = main(["calibrate", str(left_dir), "--pattern", "9x6", "--square", "1", "--optimizer", "orsma",
                 "--iterations", "30", "--validate", "kfold:3", "--output", str(tmp_path / "c.yaml"),
                 "--report", str(report), "-q"])
    assert code == 0
    text = report.read_text()
    assert text.count("data:image/png;base64,") == 10 and "<script" not in text
    assert "How good is it: projection uncertainty" in text and "Next views" in text
    assert "Corner uncertainty from the detector" in text  # the detector's σ map and per-view table
    assert all(name in text for name in _flagged_views(tmp_path / "c.yaml"))  # the flagged views, by name
    assert oct(report.stat().st_mode & 0o777) != oct(0o600)  # written with the usual permissions
    if chromium is None:
        pytest.skip("Chromium not installed (.ci/run installs Debian's chromium); the page was checked as text")
    screenshot = tmp_path / "report.png"
    proc = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={screenshot}",
                           "--window-size=1000,2400", "--enable-logging=stderr", "--v=0", report.as_uri()],
                          capture_output=True, text=True, timeout=120)
    console = [line for line in proc.stderr.splitlines() if ":CONSOLE(" in line]
    assert proc.returncode == 0 and not console, console
    image = cv2.imread(str(screenshot))
    assert image is not None and image.shape[0] > 1000 and image.std() > 10  # rendered, not blank
    keep = os.environ.get("UWCALIB_TEST_OUTPUT")
    if keep:  # the screenshot as part of the test output
        shutil.copy(screenshot, keep)
    print(f"screenshot: {screenshot}")


def _flagged_views(calibration) -> list[str]:
    record = calibfile.load_full(calibration)
    return [name for name, flags in zip(record["view_names"], record["view_flags"]) if flags]


def test_report_from_a_saved_calibration(left_dir, tmp_path, capsys):
    yaml_path, json_path = tmp_path / "c.yaml", tmp_path / "c.json"
    assert main(["calibrate", str(left_dir), "--pattern", "9x6", "--square", "1", "--optimizer", "sma",
                 "--iterations", "20", "--output", str(yaml_path), "--json", str(json_path), "-q"]) == 0
    pages = []
    for source in (yaml_path, json_path):
        out = tmp_path / f"{source.suffix[1:]}.html"
        assert main(["report", str(source), "--out", str(out)]) == 0
        pages.append(out.read_text())
        assert pages[-1].count("data:image/png;base64,") == 10  # with the detector σ map (the file keeps corner_sigma)
        assert all(name in pages[-1] for name in _flagged_views(yaml_path))
    assert pages[0] == pages[1]  # the YAML and the JSON hold the same calibration
    assert main(["report", str(tmp_path / "absent.yaml"), "--out", str(tmp_path / "x.html")]) == 2


def test_pose_uncertainties_agree_with_opencv(left_obs):
    import cv2 as _cv2

    res = uwcalib.calibrate(left_obs, optimizer="zhang")
    *_, std_ext, _ = _cv2.calibrateCameraExtended(left_obs.object_points, left_obs.image_points,
                                                  left_obs.image_size, None, None)
    opencv = np.asarray(std_ext).reshape(-1, 6)  # per view: rvec (3), tvec (3)
    np.testing.assert_allclose(res.std_rvecs, opencv[:, :3], rtol=0.01)
    np.testing.assert_allclose(res.std_tvecs, opencv[:, 3:], rtol=0.01)


def test_the_robust_spread_is_scipys_to_the_last_bit():
    """uwcalib.core.robust (numpy alone: scipy.stats costs a second of every command's start)."""
    import warnings

    from scipy.stats import median_abs_deviation as scipy_mad

    from uwcalib.core.robust import median_abs_deviation

    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 100, 1001):
        x = rng.normal(size=n) ** 3
        assert median_abs_deviation(x, normal=True) == scipy_mad(x, scale="normal")
        x[::3] = np.nan
        with warnings.catch_warnings():  # scipy warns of the sample of one NaN it omits to nothing
            warnings.simplefilter("ignore")
            theirs = scipy_mad(x, nan_policy="omit")
        assert np.array_equal(median_abs_deviation(x), theirs, equal_nan=True)
