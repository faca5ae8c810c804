"""The fourth audit (docs/trust.md, "Audit, round four"), items 7-10: uwcalib's file readers are
strict. A key given twice is refused in every YAML and JSON uwcalib reads (readers disagreed on
which copy wins), a quoted number is text wherever it stands, a corner noise σ is finite and
positive, and a rig file's camera list agrees with the cameras it holds. Each case edits a copy of
a file uwcalib wrote, in the test's own folder; the unedited file still reads (so every test can
fail both ways)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import uwcalib
from uwcalib import InputError
from conftest import one_line_exit_2, run


@pytest.fixture(scope="module")
def calibration(left_dir, tmp_path_factory):
    """(calib.yaml, calib.json, an image they were made from): OpenCV's left images, zhang."""
    from uwcalib.cli import main

    folder = tmp_path_factory.mktemp("calibration")
    assert main(["calibrate", str(left_dir), "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                 "--output", str(folder / "calib.yaml"), "--json", str(folder / "calib.json"), "-q"]) == 0
    return folder / "calib.yaml", folder / "calib.json", left_dir / "left01.jpg"


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    """A rig calibrated from simulated corners, saved as rig.yaml and rig.json."""
    from uwcalib.synth.rig import simulate_rig

    sim = simulate_rig(np.random.default_rng(11), n_captures=12, both_fraction=0.5)
    rig = uwcalib.calibrate_rig(sim.captures, image_size=(1280, 960), model="opencv5")
    folder = tmp_path_factory.mktemp("rig")
    rig.save(folder / "rig.yaml")
    rig.save(folder / "rig.json")
    return folder / "rig.yaml", folder / "rig.json", rig


PAIRS = ("label,left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n"
         "bar,600,400,700,400,580,400,680,400\n")


def _edit(source, target, pattern, replacement):
    """``target``: ``source``'s text with the first match of ``pattern`` (a line regex) replaced."""
    text, n = re.subn(pattern, replacement, source.read_text(), count=1, flags=re.M)
    assert n == 1, pattern
    target.write_text(text)
    return target


def _camchain(rig) -> str:
    """Kalibr's camchain of ``rig`` with k3 set to 0 (Kalibr's radtan has none)."""
    from dataclasses import replace

    from uwcalib.models import Camera
    from uwcalib.rig.exports import kalibr_camchain

    cameras = {n: Camera(c.model, np.r_[c.params[:6], 0.0, c.params[7:]], c.image_size) for n, c in rig.cameras.items()}
    return kalibr_camchain(replace(rig, cameras=cameras), 0.001)


def _refused_by_commands(path, image, node, tmp_path, capsys, commands=("undistort", "uncertainty")):
    """Every command in ``commands`` exits 2 with one line naming ``path`` and ``node``; so does
    ``uwcalib.load``."""
    argv = {"undistort": ["undistort", path, image, "--out", tmp_path / "undistorted"],
            "uncertainty": ["uncertainty", path]}
    for command in commands:
        code, _, err = run(argv[command], capsys)
        one_line_exit_2(code, err)
        assert str(path) in err and node in err, (command, err)
    with pytest.raises(InputError, match=re.escape(node)):
        uwcalib.load(path)
    assert not (tmp_path / "undistorted").exists()


def test_the_unedited_files_read(calibration, rig_file, capsys):
    """The other side of every refusal below: what uwcalib wrote reads back."""
    yaml_path, json_path, _ = calibration
    for path in (yaml_path, json_path):
        code, out, err = run(["uncertainty", path], capsys)
        assert code == 0, err
        sigma = float(re.search(r"corner noise sigma ([0-9.e+-]+) px", out).group(1))
        assert 0 < sigma < 1
        assert uwcalib.load(path).params[0] == pytest.approx(533.75, abs=0.5)
    for path in rig_file[:2]:
        assert uwcalib.load(path).names == ["left", "right"]


# --- item 7: a key given twice ------------------------------------------------------------------

@pytest.mark.parametrize("case, pattern, replacement, node", [
    ("second fx 900", r"^(\s*)fx: (.*)$", r"\1fx: \2\n\1fx: 900.", "parameters/fx"),
    ("second image_width 320", r"^(image_width: .*)$", r"\1\nimage_width: 320", "image_width"),
], ids=["fx", "image_width"])
def test_7_a_duplicated_key_in_a_yaml_calibration_is_refused(calibration, tmp_path, capsys, case, pattern,
                                                             replacement, node):
    """FileStorage kept the first copy (fx 533.75 used, the 900 ignored), PyYAML keeps the last."""
    yaml_path, _, image = calibration
    path = _edit(yaml_path, tmp_path / "edited.yaml", pattern, replacement)
    _refused_by_commands(path, image, f"{node} is given twice", tmp_path, capsys)


@pytest.mark.parametrize("where, node", [("top", "parameters"), ("inner", "parameters/fx")])
def test_7_a_duplicated_key_in_a_json_calibration_is_refused(calibration, tmp_path, capsys, where, node):
    """json.loads keeps the last copy: a second ``parameters`` (or fx) replaced the first silently."""
    _, json_path, image = calibration
    text = json_path.read_text()
    if where == "top":
        text = text.rstrip()[:-1] + ', "parameters": {"fx": 900.0}}'
    else:
        text = text.replace('"parameters": {', '"parameters": {"fx": 900.0, ', 1)
    path = tmp_path / "edited.json"
    path.write_text(text)
    _refused_by_commands(path, image, f"{node} is given twice", tmp_path, capsys)


@pytest.mark.parametrize("suffix, text", [
    (".yaml", "type: chessboard\npattern: [9, 6]\nsquare: 30\nsquare: 1\n"),
    (".json", '{"type": "chessboard", "pattern": [9, 6], "square": 30, "square": 1}'),
], ids=["yaml", "json"])
def test_7_a_duplicated_key_in_a_board_file_is_refused(left_dir, tmp_path, capsys, suffix, text):
    """``square: 30`` then ``square: 1`` calibrated with square 1, verdict ok."""
    from uwcalib.core.targets import load_board

    path = tmp_path / f"bd{suffix}"
    path.write_text(text)
    code, _, err = run(["calibrate", left_dir, "--board", path, "--optimizer", "zhang", "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert str(path) in err and "square is given twice" in err, err
    assert not (tmp_path / "c.yaml").exists()
    path.write_text(text.replace("square: 1\n", "").replace(', "square": 1', ""))
    assert load_board(path).square == 30.0


def test_7_a_duplicated_key_in_a_rig_file_is_refused(rig_file, tmp_path, capsys):
    from uwcalib.rig import load_rig

    yaml_path, json_path, _ = rig_file
    path = _edit(yaml_path, tmp_path / "dup.yaml", r"^(\s*)fx: (.*)$", r"\1fx: \2\n\1fx: 900.")
    with pytest.raises(InputError, match=r"dup\.yaml: cameras/0/parameters/fx is given twice"):
        load_rig(path)
    (tmp_path / "pairs.csv").write_text(PAIRS)
    code, _, err = run(["measure", path, "--pairs", tmp_path / "pairs.csv"], capsys)
    one_line_exit_2(code, err)
    assert "cameras/0/parameters/fx is given twice" in err, err
    path = tmp_path / "dup.json"
    path.write_text(json_path.read_text().replace('"rig_reference": "left"',
                                                  '"rig_reference": "left", "rig_reference": "right"', 1))
    with pytest.raises(InputError, match=r"dup\.json: rig_reference is given twice"):
        uwcalib.load(path)


def test_7_a_duplicated_key_in_ros_and_kalibr_files_is_refused(calibration, rig_file, tmp_path):
    from uwcalib.outputs.calibfile import camera_info_text, load
    from uwcalib.rig.exports import read_kalibr

    ros = camera_info_text(uwcalib.load(calibration[0]))
    (tmp_path / "ost.yaml").write_text(ros)
    assert load(tmp_path / "ost.yaml")["image_width"] == 640
    (tmp_path / "dup.yaml").write_text(ros.replace("image_width: 640\n", "image_width: 640\nimage_width: 320\n"))
    with pytest.raises(InputError, match=r"dup\.yaml: image_width is given twice"):
        load(tmp_path / "dup.yaml")
    chain = _camchain(rig_file[2])
    (tmp_path / "camchain.yaml").write_text(chain)
    assert read_kalibr(tmp_path / "camchain.yaml").names == ["left", "right"]
    (tmp_path / "dup_chain.yaml").write_text(chain.replace("  camera_name: right\n",
                                                           "  camera_name: right\n  camera_name: other\n"))
    with pytest.raises(InputError, match=r"dup_chain\.yaml: cam1/camera_name is given twice"):
        read_kalibr(tmp_path / "dup_chain.yaml")


def test_7_a_duplicated_key_in_ground_truth_files_is_refused(tmp_path):
    """synth's ground_truth.json and rig_ground_truth.json; a user's own JSON of that name, not
    synth's, is still ignored (the folder calibrated as any other)."""
    from uwcalib.calib.scoring import load_ground_truth
    from uwcalib.rig.truth import load_rig_truth

    ours = '{"uwcalib_version": "1", "camera": {"fx": 800}, "views": []}'
    (tmp_path / "ground_truth.json").write_text(ours)
    assert load_ground_truth(tmp_path)["camera"] == {"fx": 800}
    (tmp_path / "ground_truth.json").write_text(ours.replace('"views": []', '"camera": {"fx": 900}'))
    with pytest.raises(InputError, match=r"ground_truth\.json: camera is given twice"):
        load_ground_truth(tmp_path)
    (tmp_path / "ground_truth.json").write_text('{"note": 1, "note": 2}')
    assert load_ground_truth(tmp_path) is None
    truth = {"names": ["left"], "cameras": {"left": {"R": np.eye(3).tolist(), "t": [0, 0, 0]}}, "square": 40}
    path = tmp_path / "rig_ground_truth.json"
    path.write_text(json.dumps(truth))
    assert load_rig_truth(path)["square"] == 40.0
    path.write_text(json.dumps(truth)[:-1] + ', "square": 1}')
    with pytest.raises(InputError, match=r"rig_ground_truth\.json: square is given twice"):
        load_rig_truth(path)


def test_7_the_readers_name_where_the_key_is():
    from uwcalib.core.files import NotInFormat, plain_json, plain_yaml

    assert plain_yaml("a: {b: 1}\nc: [ {d: 1} ]\n", "f") == {"a": {"b": 1}, "c": [{"d": 1}]}
    with pytest.raises(InputError, match=r"^f: c/0/d is given twice"):
        plain_yaml("a: {b: 1}\nc: [ {d: 1, d: 2} ]\n", "f")
    with pytest.raises(InputError, match=r"^f: a/b is given twice"):
        plain_json('{"a": {"b": 1, "b": 1}}', "f")
    assert plain_json('{"a": [{"b": 1}, {"b": 2}]}', "f") == {"a": [{"b": 1}, {"b": 2}]}
    with pytest.raises(NotInFormat, match="^f: not a JSON file"):
        plain_json("{", "f")


# --- item 8: a quoted number is text ------------------------------------------------------------

def test_8_a_quoted_image_width_is_refused(calibration, tmp_path, capsys):
    yaml_path, json_path, image = calibration
    path = _edit(yaml_path, tmp_path / "quoted.yaml", r"^image_width: .*$", 'image_width: "640"')
    _refused_by_commands(path, image, "image_width '640' is text", tmp_path, capsys)
    record = json.loads(json_path.read_text())
    record["image_height"] = "480"
    path = tmp_path / "quoted.json"
    path.write_text(json.dumps(record))
    _refused_by_commands(path, image, "image_height '480' is text", tmp_path, capsys)


@pytest.mark.parametrize("text, node", [
    ('type: chessboard\npattern: [9, 6]\nsquare: "30"\n', "square '30' is text"),
    ('type: charuco\nsquares: [10, 7]\nsquare: 30\nmarker: "22"\n', "marker '22' is text"),
], ids=["square", "marker"])
def test_8_a_quoted_length_in_a_board_file_is_refused(left_dir, tmp_path, capsys, text, node):
    from uwcalib.core.targets import load_board

    path = tmp_path / "bd.yaml"
    path.write_text(text)
    code, _, err = run(["calibrate", left_dir, "--board", path, "--optimizer", "zhang", "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert str(path) in err and node in err, err
    path.write_text(text.replace('"', ""))
    assert load_board(path).square == 30.0


def test_8_quoted_numbers_in_rig_and_kalibr_files_are_refused(rig_file, tmp_path):
    from uwcalib.rig.exports import read_kalibr

    yaml_path, _, rig = rig_file
    path = _edit(yaml_path, tmp_path / "quoted.yaml", r"^(\s*image_width:) (\d+)", r'\1 "\2"')
    with pytest.raises(InputError, match=r"quoted\.yaml: camera left: image_width '1280' is text"):
        uwcalib.load(path)
    chain = _camchain(rig)
    for old, new, node in (("- 1280\n", "- '1280'\n", "resolution '1280' is text"),
                           ("intrinsics:\n  - ", "intrinsics:\n  - !!str ", "parameters/fx is not a number")):
        assert old in chain
        (tmp_path / "camchain.yaml").write_text(chain.replace(old, new, 1))
        with pytest.raises(InputError, match=re.escape(node)):
            read_kalibr(tmp_path / "camchain.yaml")


# --- item 9: a corner noise σ -------------------------------------------------------------------

@pytest.mark.parametrize("value", [".nan", "-1", "0", "1e300", ".inf"])
def test_9_an_impossible_uncertainty_sigma_is_refused(calibration, tmp_path, capsys, value):
    """``uncertainty`` printed "corner noise sigma nan px" (its covariance was scaled by it)."""
    yaml_path, _, _ = calibration
    path = _edit(yaml_path, tmp_path / "sigma.yaml", r"^uncertainty_sigma_px: .*$", f"uncertainty_sigma_px: {value}")
    code, out, err = run(["uncertainty", path], capsys)
    one_line_exit_2(code, err)
    assert str(path) in err and "uncertainty_sigma_px" in err and "at most 1000" in err, err
    assert "sigma" not in out
    path = _edit(yaml_path, tmp_path / "sigma.yaml", r"^uncertainty_sigma_px: .*$", "uncertainty_sigma_px: 999.")
    assert run(["uncertainty", path], capsys)[0] == 0


def test_9_a_covariance_without_its_sigma_is_refused(calibration, tmp_path, capsys):
    yaml_path, _, _ = calibration
    path = _edit(yaml_path, tmp_path / "sigma.yaml", r"^uncertainty_sigma_px: .*\n", "")
    code, _, err = run(["uncertainty", path], capsys)
    one_line_exit_2(code, err)
    assert "no uncertainty_sigma_px" in err, err


def test_9_an_impossible_rig_sigma_is_refused(rig_file, tmp_path):
    from uwcalib.rig import load_rig

    path = _edit(rig_file[0], tmp_path / "sigma.yaml", r"^rig_sigma_px: .*$", "rig_sigma_px: .nan")
    with pytest.raises(InputError, match=r"sigma\.yaml: rig_sigma_px nan: a corner noise σ"):
        load_rig(path)


# --- item 10: a rig file's cameras --------------------------------------------------------------

@pytest.mark.parametrize("case, pattern, replacement, message", [
    ("reference nobody", r"^rig_reference: .*$", "rig_reference: nobody",
     "rig_reference 'nobody' is not the first of rig_cameras"),
    ("reference the second", r"^rig_reference: .*$", "rig_reference: right",
     "rig_reference 'right' is not the first of rig_cameras"),
    ("one name listed", r"^rig_cameras:\n\s+- left\n\s+- right\n", "rig_cameras:\n   - left\n",
     "rig_cameras ['left'] disagrees with the cameras the file holds"),
    ("a name not held", r"^rig_cameras:\n\s+- left\n\s+- right\n", "rig_cameras:\n   - left\n   - other\n",
     "rig_cameras ['left', 'other'] disagrees"),
    ("image_width 0", r"^(\s*image_width:) \d+", r"\1 0", "camera left: image_width 0 must be a positive"),
], ids=["reference_nobody", "reference_second", "one_listed", "not_held", "width_0"])
def test_10_a_rig_file_whose_cameras_disagree_is_refused(rig_file, tmp_path, capsys, case, pattern, replacement,
                                                          message):
    """Each was accepted by measure, rig-check, undistort --rectify or uwcalib.load (one listed
    camera: a one-camera rig, silently)."""
    path = _edit(rig_file[0], tmp_path / "edited.yaml", pattern, replacement)
    with pytest.raises(InputError, match=re.escape(message)):
        uwcalib.load(path)
    (tmp_path / "pairs.csv").write_text(PAIRS)
    code, _, err = run(["measure", path, "--pairs", tmp_path / "pairs.csv"], capsys)
    one_line_exit_2(code, err)
    assert str(path) in err and message in err, err
    assert run(["measure", rig_file[0], "--pairs", tmp_path / "pairs.csv"], capsys)[0] == 0


def test_10_a_rig_of_one_camera_is_refused(rig_file, tmp_path):
    record = json.loads(rig_file[1].read_text())
    record["rig_cameras"] = ["left"]
    record["cameras"] = record["cameras"][:1]
    for key in [k for k in record if k.startswith("rig_covariance") or k in ("M1", "M2", "D1", "D2")]:
        del record[key]
    path = tmp_path / "one.json"
    path.write_text(json.dumps(record))
    with pytest.raises(InputError, match=r"one\.json: rig_cameras \['left'\]: a rig has at least two cameras"):
        uwcalib.load(path)
