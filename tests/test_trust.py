"""Issue 12: no silent garbage, no overwritten files, one exit-code contract (small inputs, fast)."""

import json
import re
import os
import shutil
import struct
import zlib
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.outputs import calibfile
from uwcalib.core.safety import RECORD
from conftest import data_set, one_line_exit_2, run
from uwcalib.detection.images import board_points, read_image
from uwcalib.detection.observe import detect
from uwcalib.core.errors import InputError
from uwcalib.calib.verdict import Verdict, assess




@pytest.fixture
def few_left(left_dir, tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for p in sorted(left_dir.glob("*.jpg"))[:6]:
        shutil.copy(p, folder / p.name)
    return folder


# --- the verdict -------------------------------------------------------------------------------

K = np.array([[800.0, 0, 640], [0, 800, 360], [0, 0, 1]])


def synthetic_views(n, tilt, rng, identical=False, spread=(100, 50)):
    """``spread``: the boards' centres within ±(x, y) mm; a wide one covers the image (views with
    corners outside it drawn again), as the verdict's coverage and uncertainty checks ask."""
    board = board_points((9, 6), 30.0)
    board = board - board.mean(axis=0)
    obj, img = [], []
    while len(img) < n:
        i = len(img)
        rvec = rng.normal(0, tilt, 3) if not (identical and i) else rvec
        tvec = np.array([rng.uniform(-spread[0], spread[0]), rng.uniform(-spread[1], spread[1]),
                         rng.uniform(600, 900)]) if not (identical and i) else tvec
        pix, _ = cv2.projectPoints(board, rvec, tvec, K, np.zeros(5))
        if spread != (100, 50) and not ((pix >= 5).all() and (pix[..., 0] < 1275).all() and (pix[..., 1] < 715).all()):
            continue
        obj.append(board)
        img.append(pix.reshape(-1, 2) + (rng.normal(0, 0.1, (len(board), 2)) if not identical else 0))
    return uwcalib.Observations(obj, img, (1280, 720))


def test_tilted_views_are_ok_fronto_parallel_and_identical_are_not():
    rng = np.random.default_rng(0)
    good = uwcalib.calibrate(synthetic_views(12, 0.4, rng, spread=(420, 230)), optimizer="zhang")
    assert assess(good).ok, assess(good)
    fronto = uwcalib.calibrate(synthetic_views(12, 0.01, rng), optimizer="zhang")
    verdict = assess(fronto)
    assert not verdict.ok and "tilt" in str(verdict) and "add tilted views" in str(verdict)
    same = uwcalib.calibrate(synthetic_views(13, 0.4, rng, identical=True), optimizer="zhang")
    verdict = assess(same)
    assert not verdict.ok and "1 distinct view" in str(verdict)


def fake_result(**changes):
    rng = np.random.default_rng(1)
    theta = np.array([800.0, 800, 640, 360, -0.1, 0.01, 0, 0, 0])
    rvecs = rng.normal(0, 0.4, (8, 3))
    points = [rng.uniform((10, 10), (1270, 710), (54, 2)) for _ in range(8)]
    base = dict(theta=theta, param_names=list(uwcalib.PARAM_NAMES), std_theta=theta * 1e-3, bounds=None,
                camera_matrix=np.array([[800.0, 0, 640], [0, 800, 360], [0, 0, 1]]), rms=0.3,
                per_view_rms=np.full(8, 0.3), rvecs=rvecs, image_size=(1280, 720), image_points=points)
    base.update(changes)
    return SimpleNamespace(**base)


def test_verdict_checks_each_name_the_fix():
    assert assess(fake_result()).ok and str(assess(fake_result())) == "ok"
    cases = [
        (dict(rms=float("nan")), "non-finite"),
        (dict(rms=7.8), "residuals far above"),
        (dict(camera_matrix=np.array([[20000.0, 0, 640], [0, 20000, 360], [0, 0, 1]])), "field of view"),
        (dict(camera_matrix=np.array([[-2.85, 0, 640], [0, 800, 360], [0, 0, 1]])), "non-physical focal"),
        (dict(std_theta=np.r_[200.0, 0.8, np.zeros(7)]), "ill-conditioned"),
        (dict(bounds=(np.r_[810.0, np.full(8, -1e3)], np.full(9, 1e3))), "widen --bounds"),
        (dict(image_size=(720, 1280)), "swapped"),
        (dict(detection=[SimpleNamespace(name="a.png", detail="larger board: 9x6 found")]), "--pattern 9x6?"),
    ]
    for change, words in cases:
        if "bounds" in change:
            change["theta"] = np.r_[810.0, 800, 640, 360, -0.1, 0.01, 0, 0, 0]
        verdict = assess(fake_result(**change))
        assert not verdict.ok and words in str(verdict), (change, str(verdict))
        assert verdict.as_dict() == {"ok": False, "reasons": verdict.reasons}


def test_a_model_that_does_not_fit_is_told_which_model_to_try():
    from uwcalib.calib.verdict import model_fix
    from uwcalib.models import Camera, get_model

    def misfit(**extra):  # residuals 7.8 px: "far above the detector's noise"
        return str(assess(fake_result(rms=7.8, **extra)))

    assert "the lens does not fit the model: try --model kb4 or --model ds, or --model auto" in misfit()
    pinhole = Camera(get_model("opencv5"), [800.0, 800, 640, 360, 0, 0, 0, 0, 0], (1280, 720))
    assert "try --model kb4 (or opencv8), or --model auto" in misfit(camera=pinhole)
    fisheye = Camera(get_model("kb4"), [400.0, 400, 640, 360, 0, 0, 0, 0], (1280, 720))
    assert model_fix(SimpleNamespace(camera=fisheye)) == "try --model ds, or --model auto"
    chosen = SimpleNamespace(camera=fisheye, model_selection=[{"model": "opencv5"}, {"model": "kb4"}])
    assert model_fix(chosen) == "--model auto compared opencv5, kb4"  # auto was the option given


def test_a_refused_calibration_prints_its_summary_and_the_model_to_try(tmp_path, capsys):
    """opencv5 on a fisheye (the urban-ocamcalib fisheye2 set): the verdict refuses it (residuals
    112x the detector's noise); what was refused is printed first, as for an accepted one."""
    folder = data_set("urban-ocamcalib-fisheye-6x8/fisheye2")
    command = ["calibrate", folder, "--pattern", "6x8", "--square", "117", "--model", "opencv5", "--optimizer",
               "zhang", "--no-cache", "--output", tmp_path / "c.yaml", "--json", tmp_path / "c.json", "--report",
               tmp_path / "r.html"]
    code, out, err = run([*command, "-q"], capsys)  # quiet: the refusal alone, one line
    one_line_exit_2(code, err)
    assert out == "" and "calibration not trusted, nothing written" in err and "detector's own corner noise" in err
    assert "a model that does not fit: try --model kb4 (or opencv8), or --model auto" in err
    code, out, err = run(command, capsys)
    assert code == 2 and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("uwcalib: error: calibration not trusted, nothing written")
    lines = out.splitlines()
    assert lines[0] == "15/15 images used, 720 corners" and lines[1].startswith("model opencv5, optimizer zhang")
    assert any(line.startswith("  fx=") and " k1=" in line for line in lines)
    assert any(line.startswith("  error px: sum=") and " rms=1.81" in line for line in lines)
    assert any(line.startswith("  flagged view Fisheye2_13.jpg: ") for line in lines)
    assert "model check: " in out and "verdict: " not in out and "wrote" not in out
    assert list(tmp_path.iterdir()) == []


def test_verdict_tolerates_missing_attributes():
    assert assess(SimpleNamespace()).ok
    assert isinstance(assess(SimpleNamespace(theta=None, rms=None, bounds=None)), Verdict)


# --- the board larger than --pattern ---------------------------------------------------------------

@pytest.mark.parametrize("pattern", ["8x6", "5x4"])
def test_pattern_smaller_than_the_board_names_it(left_dir, tmp_path, capsys, pattern):
    code, _, err = run(["calibrate", left_dir, "--pattern", pattern, "--square", "1", "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "--pattern 9x6?" in err
    assert not (tmp_path / "c.yaml").exists()


def test_right_pattern_is_not_flagged(left_dir):
    detect(left_dir, (9, 6), 1.0, quiet=True)  # raises if the check misfires
    detect(left_dir, (6, 9), 1.0, quiet=True)


# --- outputs never destroy inputs ----------------------------------------------------------------

def test_output_onto_an_input_image_is_refused(few_left, capsys):
    target = few_left / "left01.jpg"
    before = target.read_bytes()
    code, _, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                        "--output", target], capsys)
    one_line_exit_2(code, err)
    assert "input" in err and target.read_bytes() == before


def test_same_output_twice_is_refused(few_left, tmp_path, capsys):
    code, _, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                        "--output", tmp_path / "c.yaml", "--report", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "--report" in err and not (tmp_path / "c.yaml").exists()


def test_output_onto_a_fifo_or_device_is_refused(few_left, tmp_path, capsys):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    for target in (fifo, "/dev/null"):
        code, _, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                            "--output", target], capsys)
        one_line_exit_2(code, err)
        assert "not a regular file" in err
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_fails_before_computing(few_left, tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        code, _, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q",
                            "--output", folder / "c.yaml", "--no-cache"], capsys)
    finally:
        folder.chmod(0o700)
    one_line_exit_2(code, err)
    assert "cannot write" in err


def test_atomic_write_refuses_a_device_and_maps_a_full_disk(tmp_path, monkeypatch):
    with pytest.raises(InputError, match="not a regular file"):
        calibfile.atomic_write("/dev/null", "x")

    def full(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(InputError, match="No space left"):
        calibfile.atomic_write(tmp_path / "a.yaml", "x")
    assert list(tmp_path.iterdir()) == []


def test_undistort_never_overwrites_inputs_and_names_collisions_apart(left_dir, tmp_path, capsys):
    zhang = tmp_path / "c.yaml"
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                        "--output", zhang], capsys)
    assert code == 0, err
    imgs = tmp_path / "imgs"
    (imgs / "a").mkdir(parents=True)
    (imgs / "b").mkdir()
    shutil.copy(left_dir / "left01.jpg", imgs / "a" / "left01.jpg")
    shutil.copy(left_dir / "left02.jpg", imgs / "b" / "left01.jpg")
    before = (imgs / "a" / "left01.jpg").read_bytes()
    code, _, err = run(["undistort", zhang, imgs / "a", "--out", imgs / "a", "-q"], capsys)
    one_line_exit_2(code, err)
    code, _, err = run(["undistort", zhang, imgs / "a" / "left01.jpg", "--out", imgs / "a", "-q"], capsys)
    one_line_exit_2(code, err)
    assert (imgs / "a" / "left01.jpg").read_bytes() == before
    out = tmp_path / "out"
    code, out_text, err = run(["undistort", zhang, imgs / "a" / "left01.jpg", imgs / "b" / "left01.jpg",
                               "--out", out, "-q"], capsys)
    assert code == 0, err
    assert "wrote 2" in out_text and len([p for p in out.iterdir() if p.name != RECORD]) == 2


def test_undistort_refuses_a_nan_calibration(left_dir, tmp_path, capsys):
    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps({"camera_matrix": [[float("nan"), 0, 320], [0, 500, 240], [0, 0, 1]],
                               "distortion_coefficients": [0, 0, 0, 0, 0], "image_width": 640, "image_height": 480}))
    code, _, err = run(["undistort", bad, left_dir / "left01.jpg", "--out", tmp_path / "out", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "NaN" in err and not any((tmp_path / "out").glob("*"))


def test_report_onto_its_calibration_is_refused(few_left, tmp_path, capsys):
    cal = tmp_path / "c.yaml"
    code, _, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                        "--output", cal], capsys)
    assert code == 0, err
    before = cal.read_bytes()
    code, _, err = run(["report", cal, "--out", tmp_path / "r.html"], capsys)
    assert code == 0, err  # a real calibration reports fine ...
    code, _, err = run(["report", cal, "--out", cal], capsys)
    one_line_exit_2(code, err)  # ... but never onto itself
    assert "input" in err and cal.read_bytes() == before


# --- provenance -----------------------------------------------------------------------------------

def test_big_ints_are_not_written_as_true(tmp_path):
    text = calibfile.to_yaml({"seed": 2147483648, "iterations": 10**12, "small": 7, "huge": 10**30})
    path = tmp_path / "p.yaml"
    path.write_text(text)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("seed").real() == 2147483648 and fs.getNode("iterations").real() == 10**12
    assert fs.getNode("small").isInt() and fs.getNode("small").real() == 7
    assert fs.getNode("huge").string() == str(10**30)
    assert "true" not in text


# --- readers: exit 2 with one line ---------------------------------------------------------------

ROS = """image_width: 640
image_height: 480
camera_name: camera
camera_matrix:
  rows: 3
  cols: 3
  data: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
"""

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, "
    f"*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n" for i in range(8)) \
    + "camera_matrix: {data: *i}\n"


@pytest.mark.parametrize("name, content", [
    ("empty.yaml", ""),
    ("truncated.yaml", "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols"),
    ("garbage.yaml", "\x00\x01\x02 not yaml {{{ ]]]"),
    ("list.json", "[1, 2, 3]"),
    ("typed.json", json.dumps({"camera_matrix": "abc", "distortion_coefficients": {"a": 1}})),
    ("size.json", json.dumps({"camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                              "distortion_coefficients": [0] * 5, "image_width": "wide", "image_height": 480})),
    ("bomb.yaml", BOMB),
])
def test_bad_calibration_files_exit_2(tmp_path, capsys, name, content):
    cal = tmp_path / name
    cal.write_text(content)
    for args in (["undistort", cal, tmp_path, "--out", tmp_path / "out", "-q"],
                 ["report", cal, "--out", tmp_path / "r.html"]):
        code, _, err = run(args, capsys)
        one_line_exit_2(code, err)
        assert name in err
    assert not (tmp_path / "r.html").exists()


def test_report_on_a_ros_file_exit_2(tmp_path, capsys):
    cal = tmp_path / "ost.yaml"
    cal.write_text(ROS)
    code, _, err = run(["report", cal, "--out", tmp_path / "r.html"], capsys)
    one_line_exit_2(code, err)
    assert "ROS" in err
    assert calibfile.load(cal)["camera_matrix"][0, 0] == 500.0  # still readable where it is usable


@pytest.fixture(scope="module")
def saved_calibration(tmp_path_factory):
    """A complete uwcalib calibration (corners, poses, covariance) as YAML and JSON, from views that
    cover the image (a calibration its verdict accepts: the downstream commands refuse the others)."""
    folder = tmp_path_factory.mktemp("saved")
    res = uwcalib.calibrate(synthetic_views(12, 0.4, np.random.default_rng(4), spread=(420, 230)), optimizer="zhang")
    assert res.verdict.ok, str(res.verdict)
    res.save(folder / "c.yaml")
    res.save(folder / "c.json")
    return folder


@pytest.mark.parametrize("name, change", [
    ("nan.yaml", None),  # parameters: fx: .nan, the theta node intact
    ("neg.json", {"fx": -500.0}),
    ("wide.json", {"image_width": 1e12}),
    ("zero.json", {"image_width": 0}),
    ("bogus.json", {"camera_model": "bogus"}),
])
def test_report_checks_a_calibration_as_strictly_as_uncertainty(saved_calibration, tmp_path, capsys, name, change):
    cal = tmp_path / name
    if change is None:
        text = (saved_calibration / "c.yaml").read_text()
        cal.write_text("\n".join(("   fx: .nan" if line.startswith("   fx: ") else line) for line in text.splitlines()))
    else:
        record = json.loads((saved_calibration / "c.json").read_text())
        for key, value in change.items():
            (record["parameters"] if key in record["parameters"] else record)[key] = value
        cal.write_text(json.dumps(record))
    for args in (["report", cal, "--out", tmp_path / "r.html"], ["uncertainty", cal]):
        code, _, err = run(args, capsys)
        one_line_exit_2(code, err)
        assert err.startswith(f"uwcalib: error: {cal}: "), err
    assert not (tmp_path / "r.html").exists()


def test_report_on_an_opencv_file_without_corners_does_not_call_it_ros(saved_calibration, tmp_path, capsys):
    stereo = tmp_path / "stereo.xml"
    stereo.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<M1 type_id="opencv-matrix"><rows>3</rows><cols>3</cols>'
                      "<dt>d</dt><data>500 0 320 0 500 240 0 0 1</data></M1>\n</opencv_storage>\n")
    plain = tmp_path / "plain.json"
    record = json.loads((saved_calibration / "c.json").read_text())
    plain.write_text(json.dumps({k: record[k] for k in ("camera_matrix", "distortion_coefficients", "image_width",
                                                        "image_height")}))
    for cal, says in ((stereo, "missing camera_matrix"), (plain, "holds no corners")):
        code, _, err = run(["report", cal, "--out", tmp_path / "r.html"], capsys)
        one_line_exit_2(code, err)
        assert str(cal) in err and says in err and "ROS" not in err, err
    # the valid files still make a report, with the parameters the file's checked node holds
    for source in ("c.yaml", "c.json"):
        code, out, err = run(["report", saved_calibration / source, "--out", tmp_path / f"{source}.html"], capsys)
        assert code == 0 and not err, err


def test_bad_options_exit_2(few_left, tmp_path, capsys):
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps({"lb": [-1e300] * 9, "ub": [1e300] * 9}))
    negative = tmp_path / "neg.json"
    negative.write_text(json.dumps({"lb": [-1e6] * 9, "ub": [1e6] * 9}))
    for extra in (["--square", "1e300"], ["--pattern", "2x2"], ["--pattern", "100000x100000"],
                  ["--bounds", huge], ["--bounds", negative]):
        args = ["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--output", tmp_path / "c.yaml"]
        code, _, err = run(args + [str(e) for e in extra], capsys)
        one_line_exit_2(code, err)
        assert str(extra[0]) in err
    assert not (tmp_path / "c.yaml").exists()


def test_fifo_as_images_exit_2(tmp_path, capsys):
    fifo = tmp_path / "imgs"
    os.mkfifo(fifo)
    code, _, err = run(["calibrate", fifo, "--pattern", "9x6", "--square", "1", "--output", tmp_path / "c.yaml"],
                       capsys)
    one_line_exit_2(code, err)
    assert "not a regular file or folder" in err


def test_optimiser_constructor_errors_are_input_errors():
    from uwcalib.optim.orsma import ORSMA
    from uwcalib.optim.pso import PSO
    from uwcalib.optim.sma import SMA

    for make in (lambda: ORSMA(jumping_rate=2), lambda: PSO(initial_velocity="x"), lambda: SMA(update="x")):
        with pytest.raises(InputError):
            make()


def test_broken_ground_truth_exit_2(few_left, tmp_path, capsys):
    """A user's own ground_truth.json (not synth's: no uwcalib_version and camera nodes) is no
    ground truth: the folder calibrates; a damaged synth one is refused, naming it."""
    base = ["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang"]
    for text in (json.dumps({"nothing": 1}), "my notes, not JSON"):
        (few_left / "ground_truth.json").write_text(text)
        code, out, err = run([*base, "--output", tmp_path / "c.yaml"], capsys)
        assert code == 0 and "ground truth" not in out, err
    (few_left / "ground_truth.json").write_text(json.dumps({"uwcalib_version": "0.1.0", "camera": {"model": 3}}))
    code, _, err = run([*base, "--output", tmp_path / "d.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "ground_truth.json" in err


# --- bounded resources ---------------------------------------------------------------------------

def png_header_only(width, height) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk


def test_huge_declared_image_is_skipped_not_fatal(few_left, tmp_path, capsys):
    (few_left / "zz_huge.png").write_bytes(png_header_only(60000, 60000))
    image, _, why = read_image(few_left / "zz_huge.png")
    assert image is None and "60000x60000" in why
    code, out, err = run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                          "--output", tmp_path / "c.yaml"], capsys)
    assert code == 0, err
    assert "zz_huge.png" in err and "limit" in err and "6/7 images used" in out


def test_pixel_limit_is_applied_before_decoding(left_dir, monkeypatch):
    monkeypatch.setenv("UWCALIB_MAX_IMAGE_PIXELS", "1000")
    image, _, why = read_image(left_dir / "left01.jpg")
    assert image is None and "640x480" in why


def test_majority_size_wins_and_duplicate_names_are_unique(left_dir, tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    cv2.imwrite(str(folder / "a_small.png"), cv2.resize(cv2.imread(str(left_dir / "left01.jpg")), (320, 240)))
    for p in sorted(left_dir.glob("*.jpg"))[:4]:
        shutil.copy(p, folder / p.name)
    obs = detect(folder, (9, 6), 1.0, quiet=True)
    assert obs.image_size == (640, 480) and obs.n_views == 4
    assert [r.status for r in obs.report if r.name == "a_small.png"] == ["wrong size"]
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    shutil.copy(left_dir / "left01.jpg", tmp_path / "x" / "left01.jpg")
    shutil.copy(left_dir / "left03.jpg", tmp_path / "y" / "left01.jpg")
    shutil.copy(left_dir / "left04.jpg", tmp_path / "y" / "left04.jpg")
    obs = detect([tmp_path / "x" / "left01.jpg", tmp_path / "y" / "left01.jpg", tmp_path / "y" / "left04.jpg"],
                 (9, 6), 1.0, quiet=True)
    assert len(set(obs.names)) == 3 and "x/left01.jpg" in obs.names and "left04.jpg" in obs.names


def test_mathtext_in_a_name_does_not_break_the_report(tmp_path):
    from uwcalib.outputs.plotting import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots()
    ax.set_xticks([0], ["$\\frac{unbalanced$"])
    fig.savefig(tmp_path / "f.png")  # would raise ValueError with mathtext on
    plt.close(fig)


# --- the audit of this session: a re-run replaces only what uwcalib wrote, in its own format ------


def test_a_list_of_image_files_calibrates(few_left, tmp_path, capsys):
    files = sorted(few_left.glob("*.jpg"))
    code, out, err = run(["calibrate", *files, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                          "--output", tmp_path / "c.yaml"], capsys)
    assert code == 0, err
    assert f"{len(files)}/{len(files)} images used" in out


def test_a_rerun_replaces_its_own_outputs_and_nothing_else(few_left, tmp_path, capsys):
    base = ["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang"]
    cal, js, html = tmp_path / "c.yaml", tmp_path / "c.json", tmp_path / "r.html"
    assert run([*base, "--output", cal, "--json", js, "--report", html], capsys)[0] == 0
    code, out, _ = run([*base, "--output", cal, "--json", js, "--report", html], capsys)  # a re-run
    assert code == 0
    # ... says what it replaced, when and by what it had been written (-q: on its one line)
    for path in (cal, js, html):
        assert re.search(rf"; replaced {re.escape(str(path))}, written \d+ s ago by uwcalib calibrate ", out), out
    assert js.read_text().startswith("{") and html.read_text().lstrip().lower().startswith("<!doctype html")
    # a file of another format, or one uwcalib did not write, is never replaced
    photo = tmp_path / "photo.png"
    shutil.copy(sorted(few_left.glob("*.jpg"))[0], photo)
    mine = tmp_path / "notes.yaml"
    mine.write_text("my: notes\n")
    for option, victim in (("--report", js), ("--json", html), ("--output", photo), ("--output", mine)):
        before = victim.read_bytes()
        code, _, err = run([*base, "--output", tmp_path / "other.yaml", option, victim] if option != "--output"
                           else [*base, "--output", victim], capsys)
        one_line_exit_2(code, err)
        assert "exists" in err and str(victim) in err and victim.read_bytes() == before
    # --json writes JSON whatever the suffix
    assert run([*base, "--output", tmp_path / "d.yaml", "--json", tmp_path / "calib.dat"], capsys)[0] == 0
    assert json.loads((tmp_path / "calib.dat").read_text())["camera_model"] == "opencv5"


def test_a_plot_replaces_only_a_plot(few_left, tmp_path, capsys):
    cal = tmp_path / "c.yaml"
    assert run(["calibrate", few_left, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                "--output", cal], capsys)[0] == 0
    plot = tmp_path / "u.png"
    assert run(["uncertainty", cal, "--plot", plot], capsys)[0] == 0
    assert run(["uncertainty", cal, "--plot", plot], capsys)[0] == 0
    keep = tmp_path / "keep.yaml"
    shutil.copy(cal, keep)
    code, _, err = run(["uncertainty", cal, "--plot", keep], capsys)
    one_line_exit_2(code, err)
    assert keep.read_bytes() == cal.read_bytes()


def test_synth_and_save_frames_refuse_a_folder_with_files(few_left, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "view00.png").write_bytes(b"old")
    code, _, err = run(["synth", "--out", out, "--views", "3", "--holdout-views", "0", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "not empty" in err and (out / "view00.png").read_bytes() == b"old"
    video = tmp_path / "dive.mp4"  # a readable video, so that the refusal is the folder's
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 5, (640, 480))
    for path in sorted(few_left.glob("*.jpg")):
        writer.write(cv2.imread(str(path)))
    writer.release()
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "frames.csv").write_text("mine\n")
    code, _, err = run(["calibrate", video, "--pattern", "9x6", "--square", "1", "--save-frames", frames,
                        "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "--save-frames" in err and "not empty" in err and (frames / "frames.csv").read_text() == "mine\n"


def test_board_files_beside_outputs_are_not_swapped(tmp_path, capsys):
    png = tmp_path / "b.png"
    assert run(["board", "--out", png], capsys)[0] == 0
    assert run(["board", "--out", png], capsys)[0] == 0  # the same board again: fine
    side = (tmp_path / "b.yaml").read_text()
    code, _, err = run(["board", "--out", tmp_path / "b.pdf", "--board", "charuco", "--squares", "10x7", "--square",
                        "30", "--marker", "22"], capsys)
    one_line_exit_2(code, err)
    assert "another board" in err and (tmp_path / "b.yaml").read_text() == side
    pdf = tmp_path / "c.pdf"
    assert run(["board", "--out", pdf, "--board", "charuco", "--squares", "10x7", "--square", "20", "--marker",
                "15"], capsys)[0] == 0
    assert run(["board", "--out", pdf, "--board", "charuco", "--squares", "10x7", "--square", "20", "--marker",
                "15"], capsys)[0] == 0  # uwcalib's own PDF is recognised (its Creator is UTF-16)
    for args in (["--margin", "nan"], ["--pattern", "200x200", "--square", "1000", "--dpi", "1200"],
                 ["--board", "charuco", "--squares", "10x7", "--marker", "22", "--pattern", "9x6"]):
        code, _, err = run(["board", "--out", tmp_path / "x.png", *args], capsys)
        one_line_exit_2(code, err)
    assert not (tmp_path / "x.png").exists()


def test_undistort_replaces_nothing_and_leaves_no_folder(left_dir, tmp_path, capsys):
    cal = tmp_path / "c.yaml"
    image = sorted(left_dir.glob("*.jpg"))[0]
    assert run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "-q", "--optimizer", "zhang",
                "--output", cal], capsys)[0] == 0
    out = tmp_path / "u"
    assert run(["undistort", cal, image, "--out", out, "-q"], capsys)[0] == 0
    before = (out / image.name).read_bytes()
    code, _, err = run(["undistort", cal, image, "--out", out, "-q"], capsys)
    one_line_exit_2(code, err)
    assert image.name in err and (out / image.name).read_bytes() == before
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    code, _, err = run(["undistort", cal, junk, "--out", tmp_path / "u2", "-q"], capsys)
    assert code == 2 and not (tmp_path / "u2").exists()
    for distance in ("nan", "500"):  # not a number; a depth for a central camera, which has none
        code, _, err = run(["undistort", cal, image, "--out", tmp_path / "u3", "--distance", distance], capsys)
        one_line_exit_2(code, err)
        assert "--distance" in err


def test_housing_options_out_of_range_or_of_the_other_port(few_left, tmp_path, capsys):
    args = ["calibrate", few_left, "--pattern", "9x6", "--square", "30", "-q", "--output", tmp_path / "h.yaml"]
    for extra, word in ((["--housing", "dome", "--free", "d"], "dome port"),
                        (["--housing", "flat", "--free", "offset"], "flat port"),
                        (["--housing", "flat", "--n-water", "1e9"], "refractive index"),
                        (["--housing", "flat", "--working-distance", "nan"], "--working-distance")):
        code, _, err = run([*args, *extra], capsys)
        one_line_exit_2(code, err)
        assert word in err, err


def test_api_misuse_is_an_input_error(synthetic_obs):
    from uwcalib import optim
    from uwcalib.models import Camera, get_model

    synthetic_obs = synthetic_obs[0]
    with pytest.raises(InputError, match="bogus"):
        optim.make("orsma", bogus=1)
    with pytest.raises(InputError, match="refine"):
        uwcalib.calibrate(synthetic_obs, refine="no")
    with pytest.raises(InputError, match="port"):
        uwcalib.calibrate(synthetic_obs, housing="flat", port="abc")
    with pytest.raises(InputError, match="population"):
        uwcalib.calibrate(synthetic_obs, population=10**11)
    with pytest.raises(InputError, match="image_size"):
        uwcalib.Observations(synthetic_obs.object_points, synthetic_obs.image_points, (640, 480, 3))
    with pytest.raises(InputError, match="images"):
        uwcalib.detect(5, (9, 6), 30.0)
    camera = Camera(get_model("opencv5"), [500.0, 500, 320, 240, 0, 0, 0, 0, 0], (640, 480))
    with pytest.raises(InputError, match="shape"):
        camera.unproject(np.zeros((5, 3)))


def test_a_video_that_is_not_one_is_one_line_naming_it(few_left, tmp_path, capfd):
    fake = tmp_path / "fake.mp4"
    fake.write_text("not a video")
    still = tmp_path / "still.mp4"  # FFmpeg reads a picture as a video of one frame
    shutil.copy(sorted(few_left.glob("*.jpg"))[0], still)
    for video in (fake, still):  # capfd: FFmpeg and OpenCV write to the process's stderr, not Python's
        code, _, err = run(["calibrate", video, "--pattern", "9x6", "--square", "1", "-q", "--output",
                            tmp_path / "c.yaml"], capfd)
        one_line_exit_2(code, err)
        assert str(video) in err and "WARN" not in err
    code, _, err = run(["calibrate", fake, *sorted(few_left.glob("*.jpg"))[:3], "--pattern", "9x6", "--square",
                        "1", "-q", "--output", tmp_path / "c.yaml"], capfd)
    one_line_exit_2(code, err)
    assert "video" in err


def test_the_larger_board_is_a_typed_field_the_verdict_reads():
    from uwcalib.core.observations import ImageRecord

    record = ImageRecord("a.png", "found", "classic", "larger board: 9x6 found", 1.5, larger_board=(9, 6))
    assert ImageRecord.from_dict(record.as_dict()) == record
    assert "--pattern 9x6?" in str(assess(fake_result(detection=[record])))
    # a typed record: the field decides, not the words; a file written before the field: its words
    assert assess(fake_result(detection=[ImageRecord("a.png", "found", detail="larger board: 9x6 found")])).ok
    old_file_entry = {"name": "a.png", "status": "found", "detail": "larger board: 9x6 found"}
    assert "--pattern 9x6?" in str(assess(fake_result(detection=[old_file_entry])))
