"""Rendered rigs (``synth --rig``) and ``uwcalib rig`` on them: ground truth, ChArUco boards with
partial views (``--board``), the score against rig_ground_truth.json, the HTML report. Renders
are small (480x360, 10 captures; 160x120 where nothing is calibrated)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from uwcalib.cli import main
from uwcalib.rig import load_rig
from uwcalib.synth.rig import row_of_cameras

#: the ChArUco rig every test here calibrates: 6x5 squares of 40 mm (5x4 inner corners, 20 of
#: them), markers 22/30 of a square; 10 captures, 5 whole in both cameras; an occluder on the
#: board in 3 of them; the other 5 placed for one camera, partly outside the other's image
CHARUCO_RIG = ["--board", "charuco", "--pattern", "5x4", "--square", "40", "--size", "480x360", "--views", "10",
               "--occlusion", "0.3", "--seed", "1"]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig") / "rendered"
    assert main(["synth", "--rig", "--out", str(folder), *CHARUCO_RIG, "-q"]) == 0
    return folder


@pytest.fixture(scope="module")
def calibrated(rendered, tmp_path_factory):
    """``uwcalib rig left=... right=... --board RIG/board.yaml --report`` → (its stdout, the
    folder of its outputs)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("rig-out")
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["rig", f"left={rendered / 'left'}", f"right={rendered / 'right'}", "--board",
                     str(rendered / "board.yaml"), "--output", str(out / "rig.yaml"), "--report", str(out / "rig.html"),
                     "-q"])
    assert code == 0, text.getvalue()
    return text.getvalue(), out


def test_synth_rig_writes_each_camera_and_the_true_rig(rendered):
    truth = json.loads((rendered / "rig_ground_truth.json").read_text())
    assert truth["names"] == ["left", "right"] and truth["unit"] == "mm" and truth["square"] == 40.0
    expected = row_of_cameras(["left", "right"], 300.0, 4.6)
    for name in ("left", "right"):
        assert np.allclose(truth["cameras"][name]["R"], expected[name][0], atol=1e-12)
        assert np.allclose(truth["cameras"][name]["t"], expected[name][1], atol=1e-9)
    assert truth["cameras"]["right"]["baseline"] == pytest.approx(300.0)
    assert truth["cameras"]["right"]["rotation_deg"] == pytest.approx(4.6)
    assert (rendered / "board.yaml").read_text() == (rendered / "left" / "board.yaml").read_text()
    captures = truth["captures"]
    assert len(captures) == 10 and sum(c["seen_by"] == ["left", "right"] for c in captures) == 5
    for c in captures:
        if len(c["seen_by"]) == 1:  # placed for one camera: not whole in the other's image
            other = "right" if c["seen_by"] == ["left"] else "left"
            assert c["visible_corners"][other] < 20, c
    # each camera's ground truth is a single-camera synth's: the same captures, the board pose in
    # that camera's frame = the rig's transform of the pose in the first camera's
    R, t = (np.asarray(truth["cameras"]["right"][k]) for k in ("R", "t"))
    for name in ("left", "right"):
        views = json.loads((rendered / name / "ground_truth.json").read_text())["views"]
        assert [v["name"] for v in views] == [f"view{i:02d}.png" for i in range(10)]
        assert sorted(p.name for p in (rendered / name).glob("*.png")) == [v["name"] for v in views]
        assert not any(v["holdout"] for v in views)
        for v, c in zip(views, captures):
            assert len(v["visible"]) == c["visible_corners"][name]
            R_board = cv2.Rodrigues(np.asarray(c["rvec"]))[0]
            R_cam = cv2.Rodrigues(np.asarray(v["rvec"]))[0]
            if name == "left":
                assert np.allclose(R_cam, R_board, atol=1e-9) and np.allclose(v["tvec"], c["tvec"], atol=1e-9)
            else:
                assert np.allclose(R_cam, R @ R_board, atol=1e-9)
                assert np.allclose(v["tvec"], R @ np.asarray(c["tvec"]) + t, atol=1e-9)
    # a second synth into the same folder is refused, nothing changed
    before = (rendered / "rig_ground_truth.json").read_bytes()
    assert main(["synth", "--rig", "--out", str(rendered), *CHARUCO_RIG, "-q"]) == 2
    assert (rendered / "rig_ground_truth.json").read_bytes() == before


def test_three_cameras_each_its_model(tmp_path, capsys):
    out = tmp_path / "three"
    code = main(["synth", "--rig", "--out", str(out), "--cameras", "3", "--model", "cam2=kb4", "--fov", "100",
                 "--size", "160x120", "--views", "3", "--baseline", "200", "--converge", "3", "-q"])
    assert code == 0, capsys.readouterr().err
    truth = json.loads((out / "rig_ground_truth.json").read_text())
    assert truth["names"] == ["left", "right", "cam2"]
    assert [truth["cameras"][n]["model"] for n in truth["names"]] == ["opencv5", "opencv5", "kb4"]
    assert truth["cameras"]["cam2"]["baseline"] == pytest.approx(400.0)  # two neighbours away
    assert truth["cameras"]["cam2"]["rotation_deg"] == pytest.approx(6.0)
    for name in truth["names"]:
        camera = json.loads((out / name / "ground_truth.json").read_text())["camera"]
        assert camera["model"] == truth["cameras"][name]["model"] and camera["image_width"] == 160
    assert len(list((out / "cam2").glob("view*.png"))) == 3


@pytest.mark.parametrize("args, message", [
    (["--holdout-views", "2"], "--holdout-views: not used with --rig"),
    (["--model", "top=kb4"], "--model top=...: no camera called 'top' (cameras: left, right)"),
    (["--baseline", "-5"], "--baseline -5: a positive distance"),
    (["--cameras", "3", "--converge", "50"], "--converge 50"),
    (["--baseline", "5000"], "no board pose found that left and right see"),
])
def test_synth_rig_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "rig"
    assert main(["synth", "--rig", "--out", str(out), "--size", "160x120", "--views", "3", *args, "-q"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()
    assert main(["synth", "--out", str(out), "--cameras", "3"]) == 2  # a rig's option without --rig
    assert "--cameras: not used with a single camera" in capsys.readouterr().err


def test_charuco_rig_recovers_the_true_baseline_and_rotation(calibrated, rendered):
    """The rendered ChArUco rig, partial views included, calibrated from the command line: the
    baseline and the relative rotation within 4 of the rig's own 1-σ of the truth. 4σ: the σ is
    the covariance's (the residuals' spread, ~0.02 px here), and rendered corners carry a small
    systematic error the spread does not see; the error found is 1.2σ (baseline, 0.09 mm) and
    1.1σ (rotation, 0.05°) on this rig. The σ themselves are small (below 0.1 % and 0.2°), so
    the test is tight."""
    text, out = calibrated
    rig = load_rig(out / "rig.yaml")
    truth = json.loads((rendered / "rig_ground_truth.json").read_text())
    R_true, t_true = (np.asarray(truth["cameras"]["right"][k]) for k in ("R", "t"))
    sigma_b, sigma_r = rig.sigma_baseline["right"], rig.sigma_rotation_deg["right"]
    assert 0 < sigma_b < 0.001 * 300.0 and 0 < sigma_r < 0.2
    assert abs(rig.baseline("right") - 300.0) < 4 * sigma_b
    R = rig.extrinsics["right"][0]
    angle = np.degrees(np.arccos(np.clip((np.trace(R @ R_true.T) - 1) / 2, -1, 1)))
    assert angle < 4 * sigma_r
    assert np.linalg.norm(rig.extrinsics["right"][1] - t_true) < 4 * np.hypot(sigma_b, 300 * np.radians(sigma_r))
    # the score printed, each figure with its metric and unit
    assert f"against the ground truth {rendered / 'rig_ground_truth.json'}:" in text
    line = next(l for l in text.splitlines() if l.startswith("  right: baseline error"))
    assert f"baseline error {rig.baseline('right') - 300.0:+.4g} mm (estimated − true ‖t‖" in line
    assert f"rotation error {angle:.3g}° (the angle of R·R_trueᵀ" in line


def test_charuco_rig_uses_partial_views_in_both_cameras(calibrated, rendered):
    """ChArUco views with part of the board hidden (an occluder, or outside one camera's image)
    feed the rig: some captures seen by both cameras hold fewer than the board's 20 corners."""
    from uwcalib.core.targets import load_board
    from uwcalib.rig.pairing import captures_from_folders

    text, out = calibrated
    captures, _, labels, _ = captures_from_folders({n: rendered / n for n in ("left", "right")},
                                                   board=load_board(rendered / "board.yaml"),
                                                   cache_dir=out / ".uwcalib-cache")  # what the command detected
    counts = {n: [None if p is None else len(p) for p in captures[n][1]] for n in ("left", "right")}
    partial_shared = [i for i in range(len(labels)) if counts["left"][i] and counts["right"][i]
                      and min(counts["left"][i], counts["right"][i]) < 20]
    assert partial_shared, counts
    rig = load_rig(out / "rig.yaml")
    assert rig.verdict.ok, str(rig.verdict)
    assert "10 captures, 10 with an image from every camera" in text


def test_rig_report_shows_the_verdict_first_and_every_capture(calibrated, rendered):
    text, out = calibrated
    page = (out / "rig.html").read_text()
    rig = load_rig(out / "rig.yaml")
    assert page.index("Verdict: ok") < page.index("<h2>Cameras</h2>") < page.index("<h2>Captures</h2>")
    assert f"<td>{rig.per_camera_rms['left']:.6g}</td>" in page
    assert f"<td>{rig.baseline('right'):.6g}</td><td>{rig.sigma_baseline['right']:.3g}</td>" in page
    assert "Against the ground truth" in page and "(lengths in mm)" in page
    rows = page.split("<h2>Captures</h2>")[1]
    assert rows.count("<tr><td>view") == 10  # one row per capture, named once when the names agree
    seen = [row.split("</td>")[-2].rsplit(">", 1)[-1] for row in rows.split("<tr>")[2:]]
    assert "left, right" in seen and any(s in ("left", "right") for s in seen), seen
    assert page.count("data:image/png;base64,") == 1


def test_rig_report_never_replaces_a_users_file(rendered, tmp_path, capsys):
    mine = tmp_path / "rig.html"
    mine.write_text("my notes\n")
    code = main(["rig", f"left={rendered / 'left'}", f"right={rendered / 'right'}", "--board",
                 str(rendered / "board.yaml"), "--output", str(tmp_path / "rig.yaml"), "--report", str(mine), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "rig.html" in err and err.count("\n") == 1, err
    assert mine.read_text() == "my notes\n" and not (tmp_path / "rig.yaml").exists()


def test_rig_board_and_truth_bad_input(rendered, tmp_path, capsys):
    left, right = f"left={rendered / 'left'}", f"right={rendered / 'right'}"
    out = ["--output", str(tmp_path / "rig.yaml"), "-q"]
    assert main(["rig", left, right, "--board", str(rendered / "board.yaml"), "--pattern", "9x6", *out]) == 2
    assert "--pattern: not used with --board" in capsys.readouterr().err
    assert main(["rig", left, right, *out]) == 2
    assert "--square is needed" in capsys.readouterr().err
    # a ground truth beside the folders that does not name a camera's folder, or broken: said before detecting
    (rendered / "extra").mkdir(exist_ok=True)
    assert main(["rig", left, f"top={rendered / 'extra'}", "--square", "40", *out]) == 2
    err = capsys.readouterr().err
    assert "camera top: its folder 'extra' is not in" in err and "rig_ground_truth.json" in err
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
    (tmp_path / "rig_ground_truth.json").write_text("{")
    assert main(["rig", f"a={tmp_path / 'a'}", f"b={tmp_path / 'b'}", "--square", "40", *out]) == 2
    assert "rig_ground_truth.json: not a valid rig ground truth file" in capsys.readouterr().err
    assert not (tmp_path / "rig.yaml").exists()


def test_rig_ros_writes_a_new_folder_of_camera_info_files(rendered, tmp_path, capsys):
    """``--ros FOLDER``: the folder made at the write (not before the calibration), one rectified
    camera_info file per camera, read back as the pair it is."""
    from uwcalib.rig.exports import read_ros_pair

    ros = tmp_path / "ros"
    code = main(["rig", f"left={rendered / 'left'}", f"right={rendered / 'right'}", "--board",
                 str(rendered / "board.yaml"), "--output", str(tmp_path / "rig.yaml"), "--ros", str(ros), "-q"])
    assert code == 0, capsys.readouterr()
    assert sorted(p.name for p in ros.iterdir() if not p.name.startswith(".")) == ["left.yaml", "right.yaml"]
    pair = read_ros_pair(ros / "left.yaml", ros / "right.yaml")
    rig = load_rig(tmp_path / "rig.yaml")
    assert abs(np.linalg.norm(pair.extrinsics["right"][1]) / np.linalg.norm(rig.extrinsics["right"][1]) - 1) < 1e-6


def test_rig_check_measures_a_charuco_rig_on_the_corners_both_cameras_saw(calibrated, rendered, tmp_path, capsys):
    """``rig-check --board``: the ChArUco board's lengths re-measured in every capture whose
    corners two cameras saw — partial views included, matched by corner id — within a few times
    the predicted 1σ (these are the training captures, so this checks the mechanics, not the rig)."""
    _, out = calibrated
    truth = json.loads((rendered / "rig_ground_truth.json").read_text())
    code = main(["rig-check", str(out / "rig.yaml"), f"left={rendered / 'left'}", f"right={rendered / 'right'}",
                 "--board", str(rendered / "board.yaml"), "--plot", str(tmp_path / "check.png"), "-q"])
    text = capsys.readouterr().out
    assert code == 0, text
    lines = text.splitlines()
    table = lines[[k for k, line in enumerate(lines) if line.startswith("capture ")][0] + 1:]
    rows = [line.split() for line in table if len(line.split()) == 6 and not line.startswith("all ")]
    both = sum(c["seen_by"] == ["left", "right"] for c in truth["captures"])
    assert len(rows) > both  # the captures both cameras saw whole, and partial ones whose corners both saw
    error, predicted = np.array([[float(r[3]), float(r[5])] for r in rows]).T
    assert np.all(error < 5 * predicted + 0.05)  # %, rms per capture
    assert (tmp_path / "check.png").stat().st_size > 0
    code = main(["rig-check", str(out / "rig.yaml"), str(rendered / "left"), str(rendered / "right"), "--board",
                 str(rendered / "board.yaml"), "--square", "40"])
    err = capsys.readouterr().err
    assert code == 2 and "--square: not used with --board" in err and err.count("\n") == 1
