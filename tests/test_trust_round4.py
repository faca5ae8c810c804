"""Issue 23, the fourth audit (docs/trust.md, "Audit, round four"; ``benchmarks/audit_trust.py``):
each defect it found outside the file readers, reproduced as a test. The readers' own are in
``test_trust_round4_readers.py``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import uwcalib
from uwcalib import InputError
from conftest import one_line_exit_2, run


@pytest.fixture(scope="module")
def calibrated(left_dir, left_obs, tmp_path_factory):
    """The 13 left images calibrated once (zhang): (the images' folder, calib.yaml, the result)."""
    folder = tmp_path_factory.mktemp("r4")
    result = uwcalib.calibrate(left_obs, optimizer="zhang")
    result.save(folder / "calib.yaml")
    return left_dir, folder / "calib.yaml", result


@pytest.mark.parametrize("square", ["1e300", "1e7", "1e4", "0.01"])
def test_1_synth_refuses_a_square_it_cannot_render(tmp_path, capsys, square):
    code, _, err = run(["synth", "--out", tmp_path / "o", "--views", "3", "--size", "320x240", "--holdout-views", "0",
                        "-q", "--square", square], capsys)
    one_line_exit_2(code, err)
    assert "--square" in err and "0.1 to 1000 mm" in err and not (tmp_path / "o").exists()


#: runs ``uwcalib.cli.main`` on each command line of ``sys.argv[1]`` (JSON), printing one JSON line
#: (exit status, stderr) per command — one interpreter for all of them
_EACH_COMMAND = """
import contextlib, io, json, sys
from uwcalib.cli import main
for args in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(args)
    print(json.dumps([code, err.getvalue()]), flush=True)
"""


def test_2_a_fifo_as_the_calibration_file_is_refused_not_waited_on(tmp_path, calibrated):
    """The commands in a subprocess with a time limit: before the fix every one of them blocked
    for ever on the FIFO's read (the limit would end the subprocess, and the commands not
    answered are named)."""
    import json

    fifo = tmp_path / "x.yaml"
    os.mkfifo(fifo)
    pairs = tmp_path / "p.csv"
    pairs.write_text("left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n1,2,3,4,5,6,7,8\n")
    commands = [["uncertainty", fifo], ["advise", fifo], ["compare", calibrated[1], fifo],
                ["report", fifo, "--out", tmp_path / "r.html"], ["measure", fifo, "--pairs", pairs],
                ["undistort", fifo, calibrated[0], "--out", tmp_path / "u"]]
    commands = [[str(a) for a in args] for args in commands]
    try:
        done = subprocess.run([sys.executable, "-c", _EACH_COMMAND, json.dumps(commands)], capture_output=True,
                              text=True, timeout=90)
        answers = done.stdout.splitlines()
    except subprocess.TimeoutExpired as stopped:
        answers = (stopped.stdout or b"").decode().splitlines()
    assert len(answers) == len(commands), f"blocked at {commands[len(answers)]}"
    for args, answer in zip(commands, answers):
        code, err = json.loads(answer)
        one_line_exit_2(code, err)
        assert "not a regular file" in err, (args, err)


def test_3_17_the_api_refuses_wrong_types_with_an_input_error(left_obs, calibrated, tmp_path):
    _, cal, res = calibrated
    model = res.camera.model
    cases = {
        "config": lambda: uwcalib.calibrate(left_obs, config=5),
        "ground_truth": lambda: uwcalib.calibrate(left_obs, ground_truth="x"),
        "path": lambda: uwcalib.load(None),
        "path ": lambda: uwcalib.load(b"calib.yaml"),
        "path  ": lambda: res.save(123),
        "folder": lambda: res.save(str(tmp_path / "out") + "/"),
        "points": lambda: res.camera.project([["a", "b", "c"]]),
        "pattern": lambda: uwcalib.detect(calibrated[0], (9.5, 6), 1.0),
        "square": lambda: uwcalib.detect(calibrated[0], (9, 6), "1"),
        "not both": lambda: uwcalib.calibrate(left_obs, left_obs.image_points),
        "image_size": lambda: uwcalib.Observations(left_obs.object_points, left_obs.image_points, ("640", "480")),
        "image_size ": lambda: uwcalib.Observations(left_obs.object_points, left_obs.image_points, (640.5, 480)),
        "callback": lambda: uwcalib.calibrate(left_obs, optimizer="zhang", callback=5),
        "progress": lambda: uwcalib.calibrate(left_obs, optimizer="zhang", progress=5),
        "finite": lambda: uwcalib.Camera(model, [np.nan] * 9, (640, 480)),
        "focal": lambda: uwcalib.Camera(model, [-500, 500, 320, 240, 0, 0, 0, 0, 0], (640, 480)),
        "image_size  ": lambda: uwcalib.Camera(model, [500, 500, 320, 240, 0, 0, 0, 0, 0], (0, 0)),
    }
    anchored = {"finite": "^params: .* not finite", "focal": "^params: fx -500.*focal lengths are positive",
                "not both": "not both", "folder": "is a folder"}
    for name, call in cases.items():
        with pytest.raises(InputError, match=anchored.get(name.strip(), "^" + name.strip())):
            call()
    assert not (tmp_path / "out").exists()
    # the well-formed calls still work
    assert uwcalib.load(str(cal)).image_size == (640, 480)
    camera = uwcalib.Camera(model, [500, 500, 320, 240, 0, 0, 0, 0, 0], (640.0, 480))  # a whole float is a size
    assert camera.image_size == (640, 480) and np.isfinite(camera.project([[0.0, 0.0, 1.0]])).all()


@pytest.fixture(scope="module")
def refused_rig(left_dir, tmp_path_factory):
    """The same images as both cameras (baseline 0): a rig whose verdict refuses it."""
    folder = tmp_path_factory.mktemp("rig4")
    return folder, ["rig", f"a={left_dir}", f"b={left_dir}", "--pattern", "9x6", "--square", "1", "-q",
                    "--output", folder / "rig.yaml"]


def test_4_rig_refuses_to_write_an_untrusted_rig_without_force(refused_rig, capsys):
    folder, args = refused_rig
    code, out, err = run(args, capsys)
    one_line_exit_2(code, err)
    assert "rig not trusted, nothing written" in err and "baseline" in err and "verdict:" in out
    assert not (folder / "rig.yaml").exists()
    code, out, err = run(args + ["--force"], capsys)
    assert code == 0 and (folder / "rig.yaml").exists() and "not trusted" in err


def test_5_measure_names_a_pair_it_cannot_triangulate(left_dir, tmp_path, capsys):
    right = left_dir.parent / "right"
    rig = tmp_path / "rig.yaml"
    code, _, err = run(["rig", f"left={left_dir}", f"right={right}", "--pattern", "9x6", "--square", "1", "-q",
                        "--output", rig], capsys)
    assert code == 0, err
    head = "left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n"
    pairs = tmp_path / "pairs.csv"
    pairs.write_text(head + "300,200,400,200,250,200,350,200\n")
    code, out, _ = run(["measure", rig, "--pairs", pairs], capsys)
    assert code == 0 and "nan" not in out
    for row, why in (("-5000,200,400,200,250,200,350,200", "outside camera left's 640x480 image"),
                     ("250,200,350,200,300,200,400,200", "do not meet in front of the cameras")):
        pairs.write_text(head + row + "\n")
        code, out, err = run(["measure", rig, "--pairs", pairs], capsys)
        one_line_exit_2(code, err)
        assert "pair 'pair1' not measured" in err and why in err and "nan" not in out


def test_11_synth_refuses_a_camera_recorded_as_not_trusted(calibrated, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(calibrated[1].read_text().replace("verdict_ok: 1", "verdict_ok: 0"))
    code, _, err = run(["synth", "--out", tmp_path / "s", "--camera", bad, "--views", "3", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "not trusted" in err and not (tmp_path / "s").exists()


@pytest.mark.parametrize("option", [["--metric", "rms"], ["--objective", "refit"]])
def test_12_zhang_refuses_the_search_options_it_ignores(left_dir, tmp_path, capsys, option):
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q",
                        "--output", tmp_path / "c.yaml", *option], capsys)
    one_line_exit_2(code, err)
    assert option[0] in err and "not used by --optimizer zhang" in err


def test_13_live_refuses_a_speed_that_is_not_a_number(left_dir):
    from uwcalib.core.targets import Chessboard
    from uwcalib.live import LiveSession

    for speed in (float("nan"), float("inf"), 0.0):
        with pytest.raises(InputError, match="speed"):
            LiveSession(str(left_dir / "missing.mp4"), Chessboard((9, 6), 30.0), speed=speed)


def test_14_a_limit_in_the_environment_that_is_not_a_number_is_refused(left_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("UWCALIB_MAX_IMAGE_PIXELS", "abc")
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q",
                        "--no-cache", "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "UWCALIB_MAX_IMAGE_PIXELS='abc'" in err


def test_15_a_distance_below_any_board_is_refused_without_a_warning(calibrated, capsys):
    code, _, err = run(["uncertainty", calibrated[1], "--distance", "1e-300"], capsys)
    one_line_exit_2(code, err)
    assert "--distance" in err and "RuntimeWarning" not in err


def test_16_reproduce_checks_validate_before_detecting(left_dir, tmp_path, capsys):
    code, _, err = run(["reproduce", left_dir, "--pattern", "9x6", "--square", "1", "--runs", "1", "--iterations", "3",
                        "--optimizers", "pso", "--validate", "kfold:0", "--out", tmp_path / "r", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "--validate 'kfold:0'" in err and not (tmp_path / "r").exists()


def test_7_a_bounds_file_with_a_key_given_twice_is_refused(left_dir, tmp_path, capsys):
    bounds = tmp_path / "box.json"
    lb, ub = [400, 400, 300, 200, -1, -1, -1, -1, -1], [700, 700, 400, 300, 1, 1, 1, 1, 1]
    bounds.write_text('{"lb": %s, "lb": %s, "ub": %s}' % (lb, [500] * 9, ub))
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--bounds", bounds, "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "lb is given twice" in err and not (tmp_path / "c.yaml").exists()
    bounds.write_text('{"lb": %s, "ub": %s}' % (lb, ub))  # the same box once: calibrates
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--bounds", bounds, "-q",
                        "--iterations", "5", "--output", tmp_path / "c.yaml"], capsys)
    assert code == 0, err


def test_6_a_charuco_board_calibrated_as_a_chessboard_is_named(tmp_path, capsys):
    """The audit's case: a ChArUco board's images given --pattern 9x6 (its inner corners) calibrated
    to a principal point 2.9 px off with verdict ok; now refused naming the ChArUco board."""
    from uwcalib.synth import SynthSpec, synthesize

    synthesize(tmp_path / "ch", SynthSpec(seed=1, views=3, holdout_views=0, board="charuco", image_size=(640, 480)))
    code, _, err = run(["calibrate", tmp_path / "ch", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang",
                        "-q", "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "ChArUco board of 10x7 squares" in err and "--board charuco --squares 10x7" in err
    assert not (tmp_path / "c.yaml").exists()


def test_ctrl_c_inside_a_compiler_callback_stops_the_command(tmp_path):
    """The fourth audit's one crash: a SIGINT that landed in numba's C callback (caching a kernel)
    printed a KeyboardInterrupt traceback and the command ran on to exit 0. A ctypes callback
    raising KeyboardInterrupt stands in for it here."""
    script = tmp_path / "boom.py"
    script.write_text(
        "import ctypes, sys, time\n"
        "import click\n"
        "from uwcalib import cli\n"
        "@cli.cli.command('boom')\n"
        "def boom():\n"
        "    def raiser():\n"
        "        raise KeyboardInterrupt\n"
        "    ctypes.CFUNCTYPE(None)(raiser)()\n"
        "    for _ in range(400):  # 20 s for the interrupt to land in (a busy machine delays its timer)\n"
        "        time.sleep(0.05)\n"
        "    click.echo('ran on')\n"
        "sys.exit(cli.main(['boom']))\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 130, (done.stdout, done.stderr)
    assert "ran on" not in done.stdout and "Traceback" not in done.stderr and "interrupted" in done.stderr
