"""Issue 23, "Trust, third round": every reproduction of the audit, as a test.

The data-loss cases run in a scratch folder with files that are not uwcalib's (a user's
``run.sh``, ``notes.txt``, a JSON config, an HTML notebook, an image, a video): each must be
refused with exit 2 and a one-line reason, the file left byte for byte as it was. They use
``--optimizer zhang`` on a few of OpenCV's left images, or the library's writers directly.
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from uwcalib import InputError
from uwcalib.core.files import atomic_write
from conftest import one_line_exit_2, run
from uwcalib.core import safety




@pytest.fixture(scope="module")
def calibrated(left_dir, tmp_path_factory):
    """The 13 left images calibrated once (zhang): (folder with the images, calib.yaml, the result)."""
    import uwcalib

    folder = tmp_path_factory.mktemp("left")
    for p in sorted(left_dir.glob("*.jpg")):
        shutil.copy(p, folder / p.name)
    obs = uwcalib.detect(folder, (9, 6), 1.0, detector="classic", quiet=True)
    result = uwcalib.calibrate(obs, optimizer="zhang")
    cal = folder.parent / "calib.yaml"
    if not cal.exists():
        result.save(cal)
    return folder, cal, result


def _users_files(folder):
    """Files a user has, none written by uwcalib — each naming uwcalib, as the audit's did."""
    files = {
        "run.sh": b"#!/bin/sh\nuwcalib calibrate left --pattern 9x6 --square 1 --output run.sh\n",
        "notes.txt": b"notes on uwcalib runs\n",
        "config.json": b'{"tool": "uwcalib", "square": 30}\n',
        "notebook.html": b"<!doctype html><html><title>uwcalib notebook</title></html>\n",
        "notes.yaml": b"# uwcalib\nmy: notes\n",
    }
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return {folder / name: data for name, data in files.items()}


# --- 1. ownership by record, not by finding the text "uwcalib" -----------------------------


def test_1_a_users_file_naming_uwcalib_is_never_replaced(calibrated, tmp_path, capsys):
    folder, _, _ = calibrated
    files = _users_files(tmp_path)
    base = ["calibrate", folder, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q"]
    for victim, before in files.items():
        option = "--json" if victim.suffix == ".json" else "--report" if victim.suffix == ".html" else "--output"
        args = [*base, "--output", tmp_path / "c.yaml", option, victim] if option != "--output" else \
            [*base, "--output", victim]
        code, _, err = run(args, capsys)
        one_line_exit_2(code, err)
        assert str(victim) in err and victim.read_bytes() == before
    # uwcalib's own outputs: replaced by a re-run, and only while unchanged since
    assert run([*base, "--output", tmp_path / "c.yaml"], capsys)[0] == 0
    assert run([*base, "--output", tmp_path / "c.yaml"], capsys)[0] == 0
    edited = (tmp_path / "c.yaml").read_bytes() + b"# my edit\n"
    (tmp_path / "c.yaml").write_bytes(edited)
    code, _, err = run([*base, "--output", tmp_path / "c.yaml"], capsys)
    one_line_exit_2(code, err)
    assert (tmp_path / "c.yaml").read_bytes() == edited


def test_1_the_record_names_the_hash_of_what_was_written(tmp_path):
    path = tmp_path / "out.yaml"
    atomic_write(path, "a: 1\n")
    record = json.loads((tmp_path / safety.RECORD).read_text())
    assert record["files"]["out.yaml"]["size"] == 5 and safety.owned(path)
    path.write_text("a: 2\n")  # the same size, other bytes: a user's edit
    assert not safety.owned(path)
    with pytest.raises(InputError, match="not a file uwcalib wrote"):
        atomic_write(path, "a: 3\n")
    assert path.read_text() == "a: 2\n"



def test_1_a_run_killed_while_it_updates_the_record_keeps_what_it_owned(tmp_path):
    """The record is replaced whole: a process killed (SIGKILL) at any moment while it adds
    entries leaves a record that reads, holding every entry it had finished — a killed
    ``reproduce`` once could not resume, its record cut short."""
    import signal
    import subprocess
    import sys
    import time

    writer = ("import sys\nfrom pathlib import Path\nfrom uwcalib.core import safety\n"
              "for i in range(10 ** 6):\n"
              "    safety._record_written(Path(sys.argv[1]), {f'file{i}': ('0' * 64, i, True)})\n")
    for attempt in range(8):
        folder = tmp_path / f"run{attempt}"
        folder.mkdir()
        proc = subprocess.Popen([sys.executable, "-c", writer, str(folder)])
        deadline = time.time() + 30
        while time.time() < deadline and len(safety._read_record(folder)) < 5 + 7 * attempt:
            time.sleep(0.002)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        record = json.loads((folder / safety.RECORD).read_text())  # whole, never cut short
        names = set(record["files"])
        assert len(names) >= 5 + 7 * attempt and names == {f"file{i}" for i in range(len(names))}
    safety._record_written(folder, {"next": ("0" * 64, 1)})  # the next write clears what a kill left
    assert sorted(p.name for p in folder.iterdir()) == [safety.RECORD]


# --- 2. reproduce --out ----------------------------------------------------------------------


def test_2_reproduce_refuses_a_users_folder_and_the_input_folder(calibrated, tmp_path, capsys):
    folder, _, _ = calibrated
    out = tmp_path / "r"
    out.mkdir()
    (out / "stats.md").write_text("my stats\n")
    (out / "results.csv").write_text("a,b\n1,2\n")
    common = ["--pattern", "9x6", "--square", "1", "--optimizers", "pso", "--iterations", "2", "--runs", "1",
              "--population", "4", "--jobs", "1", "-q"]
    code, _, err = run(["reproduce", folder, *common, "--out", out], capsys)
    one_line_exit_2(code, err)
    assert "manifest" in err
    assert (out / "stats.md").read_text() == "my stats\n" and (out / "results.csv").read_text() == "a,b\n1,2\n"
    names = sorted(p.name for p in folder.iterdir())
    code, _, err = run(["reproduce", folder, *common, "--out", folder], capsys)
    one_line_exit_2(code, err)
    assert "input folder" in err and sorted(p.name for p in folder.iterdir()) == names


# --- 3. synth --video beside a uwcalib JSON ----------------------------------------------------


def test_3_synth_video_does_not_replace_a_video_beside_a_uwcalib_json(calibrated, tmp_path, capsys):
    _, cal, _ = calibrated
    vid = tmp_path / "vid"
    vid.mkdir()
    video = vid / "dive.mp4"
    video.write_bytes(b"\x00\x00\x00\x18ftypmp42 a real dive")
    atomic_write(vid / "dive.json", json.dumps({"uwcalib_version": "x"}))  # a uwcalib JSON beside it
    code, _, err = run(["synth", "--video", video, "-q"], capsys)
    one_line_exit_2(code, err)
    assert "uwcalib wrote" in err and str(video) in err
    assert video.read_bytes() == b"\x00\x00\x00\x18ftypmp42 a real dive"


# --- 4. res.save -------------------------------------------------------------------------------


def test_4_save_never_replaces_the_image_it_calibrated_from(calibrated, tmp_path):
    folder, _, result = calibrated
    image = tmp_path / "left01.jpg"
    shutil.copy(folder / "left01.jpg", image)
    before = image.read_bytes()
    for target in (image, tmp_path / "notes.yaml"):
        if target.suffix == ".yaml":
            target.write_text("uwcalib_version: 1\n")
        keep = target.read_bytes()
        with pytest.raises(InputError, match="not a file uwcalib wrote"):
            result.save(target)
        assert target.read_bytes() == keep
    assert image.read_bytes() == before
    result.save(tmp_path / "mine.yaml")
    result.save(tmp_path / "mine.yaml")  # its own file: replaced


# --- 5. the final check is at the replace ------------------------------------------------------


def test_5_a_file_created_during_the_run_is_not_replaced(tmp_path, monkeypatch):
    target = tmp_path / "calib.yaml"
    real_stage = safety._stage

    def stage_then_user_writes(path, data):
        staged = real_stage(path, data)
        path.write_text("the user's file, created while uwcalib computed\n")
        return staged

    monkeypatch.setattr(safety, "_stage", stage_then_user_writes)
    with pytest.raises(InputError, match=str(target)):
        atomic_write(target, "calibration\n")
    assert target.read_text() == "the user's file, created while uwcalib computed\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_5_several_outputs_all_or_none(tmp_path, monkeypatch):
    first, second = tmp_path / "a.yaml", tmp_path / "b.json"
    safety.write_files([(first, "a: old\n"), (second, '{"old": 1}\n')])
    real_swap = safety._swap_in

    def swap_fails_second(tmp, path):
        if path == second:
            path.unlink()
            path.write_text("user's\n")  # appears between the two replaces
        return real_swap(tmp, path)

    monkeypatch.setattr(safety, "_swap_in", swap_fails_second)
    with pytest.raises(InputError):
        safety.write_files([(first, "a: new\n"), (second, '{"new": 1}\n')])
    assert first.read_text() == "a: old\n" and second.read_text() == "user's\n"
    assert not [p for p in tmp_path.iterdir() if p.suffix in (".tmp", ".old")]


# --- 21. a full disk between --output and --json -----------------------------------------------


def test_21_disk_full_on_the_second_output_writes_nothing(calibrated, tmp_path, capsys, monkeypatch):
    folder, _, _ = calibrated
    real_fsync = os.fsync

    def full_on_the_json(fd):  # the disk fills up while the JSON is written, after the YAML
        if ".c.json." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(28, "No space left on device")
        return real_fsync(fd)

    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc/self/fd")
    monkeypatch.setattr(os, "fsync", full_on_the_json)
    code, _, err = run(["calibrate", folder, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q",
                        "--output", tmp_path / "c.yaml", "--json", tmp_path / "c.json", "--no-cache"], capsys)
    one_line_exit_2(code, err)
    assert "nothing written" in err
    assert not (tmp_path / "c.yaml").exists() and not (tmp_path / "c.json").exists()


# --- 12. undistort name collisions -------------------------------------------------------------


def test_12_undistort_names_apart_a_hash_and_an_underscore(calibrated, tmp_path, capsys):
    folder, cal, _ = calibrated
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(folder / "left01.jpg", src / "a#b.jpg")
    shutil.copy(folder / "left02.jpg", src / "a_b.jpg")
    code, out_text, err = run(["undistort", cal, src, "--out", tmp_path / "u", "-q"], capsys)
    assert code == 0, err
    written = sorted(p.name for p in (tmp_path / "u").iterdir() if p.name != safety.RECORD)
    assert "wrote 2" in out_text and written == ["a#b.jpg", "a_b.jpg"]


# --- 6-9. the verdict: unit-free, against the detector's noise, coverage and uncertainty inside --------


def synthetic_views(cameras, n_views=16, seed=3, region=(0.0, 1.0, 0.0, 1.0), noise_px=0.03, square=1.0):
    """Observations of a 9x6 board (``square`` units) through each (fx, k1) camera of ``cameras``
    in turn (640x480, principal point at the centre), its centre kept inside ``region`` (fractions
    of the image: x0, x1, y0, y1), corners with ``noise_px`` Gaussian noise and that detector σ."""
    import cv2

    import uwcalib
    from uwcalib.core.targets import board_points

    rng = np.random.default_rng(seed)
    board = board_points((9, 6), square)
    centre = board.mean(axis=0)
    obj, img, sigma = [], [], []
    x0, x1, y0, y1 = region
    while len(img) < n_views:
        fx, k1 = cameras[len(img) % len(cameras)]
        K = np.array([[fx, 0, 320.0], [0, fx, 240.0], [0, 0, 1]])
        dist = np.array([k1, 0, 0, 0, 0.0])
        rvec = rng.uniform(-0.5, 0.5, 3)
        depth = rng.uniform(9, 16) * square if region == (0.0, 1.0, 0.0, 1.0) else rng.uniform(14, 18) * square
        at = np.array([rng.uniform(x0, x1) * 640, rng.uniform(y0, y1) * 480])
        tvec = np.array([(at[0] - 320) / fx * depth, (at[1] - 240) / fx * depth, depth])
        R, _ = cv2.Rodrigues(rvec)
        pix, _ = cv2.projectPoints(board, rvec, tvec - R @ centre, K, dist)
        pix = pix.reshape(-1, 2)
        if pix.min() < 5 or pix[:, 0].max() > 635 or pix[:, 1].max() > 475:
            continue
        if region != (0.0, 1.0, 0.0, 1.0) and (pix[:, 0].max() > x1 * 640 or pix[:, 1].max() > y1 * 480):
            continue
        obj.append(board)
        img.append(pix + rng.normal(0, noise_px, pix.shape))
        sigma.append(np.full(len(pix), noise_px))
    names = [f"view{i:02d}.png" for i in range(n_views)]
    return uwcalib.Observations(obj, img, (640, 480), names, corner_sigma=sigma)


def mixed_cameras():
    """Item 8: half the views through fx 533.8, half through fx 667 (same image size)."""
    return synthetic_views([(533.8, -0.28), (667.0, -0.05)])


def one_quadrant(noise_px=0.03):
    """Item 9: the board only ever in the image's upper-left quadrant."""
    return synthetic_views([(533.8, -0.28)], region=(0.0, 0.5, 0.0, 0.5), noise_px=noise_px)


def test_8_two_cameras_mixed_are_refused_against_the_detectors_noise():
    import uwcalib
    from uwcalib.calib.verdict import assess

    verdict = assess(uwcalib.calibrate(mixed_cameras(), optimizer="zhang"))
    assert not verdict.ok and "detector's own corner noise" in str(verdict)
    good = assess(uwcalib.calibrate(synthetic_views([(533.8, -0.28)]), optimizer="zhang"))
    assert good.ok, str(good)


def test_9_a_board_in_one_quadrant_is_refused():
    import uwcalib
    from uwcalib.calib.verdict import assess

    verdict = assess(uwcalib.calibrate(one_quadrant(), optimizer="zhang"))
    assert not verdict.ok and "6 of 24 image cells" in str(verdict), str(verdict)
    # noisier corners: the lens extrapolated over the image is also uncertain by more than a pixel
    verdict = assess(uwcalib.calibrate(one_quadrant(1.5), optimizer="zhang"))
    assert "projection uncertainty" in str(verdict), str(verdict)


def test_6_conditioning_does_not_depend_on_the_unit_of_the_square():
    import uwcalib

    rel = []
    for square in (30.0, 3e4, 3e5):
        res = uwcalib.calibrate(synthetic_views([(800.0, 0.0)], n_views=6, square=square), optimizer="zhang")
        rel.append(res.std_theta[0] / res.theta[0])
    assert np.allclose(rel, rel[0], rtol=0.02), rel


def test_6_left_at_square_1e6_is_not_accepted(calibrated, tmp_path, capsys):
    folder, _, _ = calibrated
    code, out, err = run(["calibrate", folder, "--pattern", "9x6", "--square", "1e6", "--optimizer", "zhang", "-q",
                          "--output", tmp_path / "c.yaml"], capsys)
    # at this unit OpenCV's solver ends at fx 570 with rms 1.07 px (0.157 at any sane unit): refused,
    # on the residuals against the detector's own noise (docs/trust.md)
    one_line_exit_2(code, err)
    assert "detector's own corner noise" in err and not (tmp_path / "c.yaml").exists(), err


# --- 10. a recorded verdict is read downstream; the report shows it first ---------------------------


def test_10_a_calibration_recorded_as_not_trusted_is_refused_downstream(calibrated, tmp_path, capsys):
    folder, _, result = calibrated
    good = tmp_path / "good.json"
    result.save(good)
    record = json.loads(good.read_text())
    record.update(verdict="ill-conditioned: std(fx)/fx = 9.0%", verdict_ok=0)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(record))
    image = folder / "left01.jpg"
    commands = [["undistort", bad, image, "--out", tmp_path / "u"], ["uncertainty", bad], ["advise", bad],
                ["compare", good, bad], ["report", bad, "--out", tmp_path / "r.html"]]
    for args in commands:
        code, _, err = run(args, capsys)
        one_line_exit_2(code, err)
        assert "not trusted" in err and "--force" in err, args
    assert not (tmp_path / "u").exists() and not (tmp_path / "r.html").exists()
    for args in (commands[0], commands[-1]):  # (the others' work is costly; their check is the same call)
        code, _, err = run([*args, "--force"], capsys)
        assert code == 0 and "WARNING" in err and "not trusted" in err, (args, err)
    page = (tmp_path / "r.html").read_text()
    assert page.index("Verdict: NOT TRUSTED") < page.index("Model ") and "std(fx)/fx = 9.0%" in page
    assert run(["report", good, "--out", tmp_path / "g.html"], capsys)[0] == 0
    assert "Verdict: ok" in (tmp_path / "g.html").read_text()


# --- 7, 13. strict readers ---------------------------------------------------------------------


def test_10_a_calibration_saved_from_python_carries_its_verdict(calibrated, tmp_path, capsys):
    """``res.save()`` records the verdict as ``uwcalib calibrate`` does, so a calibration the verdict
    rejects is refused downstream whoever saved it (it was recorded by the CLI alone)."""
    import uwcalib

    folder, _, good = calibrated
    bad = uwcalib.calibrate(one_quadrant(), optimizer="zhang")
    assert not bad.verdict.ok
    for name, result in (("bad.json", bad), ("bad.yaml", bad), ("good.yaml", good)):
        result.save(tmp_path / name)
    assert json.loads((tmp_path / "bad.json").read_text())["verdict_ok"] == 0
    code, _, err = run(["uncertainty", tmp_path / "bad.yaml"], capsys)
    one_line_exit_2(code, err)
    assert "not trusted" in err and str(bad.verdict).split(";")[0] in err
    assert run(["uncertainty", tmp_path / "good.yaml"], capsys)[0] == 0


def _edited_files(result, folder):
    """A uwcalib YAML and JSON of ``result`` edited by hand, each a way the audit broke a file."""
    import re

    yaml_file, json_file = folder / "c.yaml", folder / "c.json"
    result.save(yaml_file)
    result.save(json_file)
    text, record = yaml_file.read_text(), json.loads(json_file.read_text())
    cases = {}

    def yaml_case(name, edited):
        assert edited != text
        (folder / name).write_text(edited)
        cases[name] = folder / name

    def json_case(name, change):
        data = json.loads(json.dumps(record))
        change(data)
        (folder / name).write_text(json.dumps(data))
        cases[name] = folder / name

    yaml_case("quoted.yaml", re.sub(r"(\n   fx: )([-0-9.e+]+)", r'\1"\2"', text, count=1))
    yaml_case("huge.yaml", re.sub(r"(\n   fx: )([-0-9.e+]+)", r"\g<1>1e300", text, count=1))
    json_case("bool.json", lambda d: d["parameters"].update(fx=True))
    json_case("string.json", lambda d: d["parameters"].update(fx="533.754"))
    json_case("matrix900.json", lambda d: d["camera_matrix"][0].__setitem__(0, 900.0))
    json_case("matrixnan.json", lambda d: d["camera_matrix"][0].__setitem__(0, float("nan")))
    json_case("dist.json", lambda d: d["distortion_coefficients"].__setitem__(0, 0.5))
    opencv_only = {"camera_matrix": record["camera_matrix"], "distortion_coefficients": record["distortion_coefficients"],
                   "image_width": 640, "image_height": 480}
    for k22 in (2.0, -1.0):
        data = json.loads(json.dumps(opencv_only))
        data["camera_matrix"][2][2] = k22
        (folder / f"k22_{k22:g}.json").write_text(json.dumps(data))
        cases[f"k22_{k22:g}.json"] = folder / f"k22_{k22:g}.json"
    return yaml_file, json_file, cases


def test_7_13_a_number_is_a_number_and_one_copy_of_the_parameters(calibrated, tmp_path, capsys):
    from uwcalib.outputs.calibfile import load

    folder, _, result = calibrated
    yaml_file, json_file, cases = _edited_files(result, tmp_path)
    assert load(yaml_file)["camera_matrix"][0, 0] == pytest.approx(result.theta[0], rel=1e-12)
    assert load(json_file)["camera_matrix"][0, 0] == pytest.approx(result.theta[0], rel=1e-12)
    words = {"quoted.yaml": "parameters/fx", "huge.yaml": "fx", "bool.json": "parameters/fx",
             "string.json": "parameters/fx", "matrix900.json": "camera_matrix", "matrixnan.json": "camera_matrix",
             "dist.json": "distortion_coefficients", "k22_2.json": "K[2,2]", "k22_-1.json": "K[2,2]"}
    for name, path in cases.items():
        with pytest.raises(InputError) as caught:
            load(path)
        assert str(path) in str(caught.value) and words[name] in str(caught.value), (name, caught.value)
    code, _, err = run(["undistort", cases["quoted.yaml"], folder / "left01.jpg", "--out", tmp_path / "u"], capsys)
    one_line_exit_2(code, err)
    assert "parameters/fx" in err and not (tmp_path / "u").exists()


# --- 17, 19. a damaged corner cache; aliases in a board file ---------------------------------------


def test_17_a_damaged_cache_entry_is_recomputed(left_dir, tmp_path):
    import uwcalib

    files = sorted(left_dir.glob("*.jpg"))[:2]
    cache = tmp_path / "cache"
    first = uwcalib.detect(files, (9, 6), 1.0, detector="classic", cache_dir=cache, quiet=True)
    entries = sorted(cache.glob("*.npz"))
    assert len(entries) == 2
    entries[0].write_bytes(b"")  # zero bytes
    entries[1].write_bytes(entries[1].read_bytes()[:100])  # cut short
    again = uwcalib.detect(files, (9, 6), 1.0, detector="classic", cache_dir=cache, quiet=True)
    np.testing.assert_array_equal(np.concatenate(again.image_points), np.concatenate(first.image_points))
    assert all(p.stat().st_size > 100 for p in cache.glob("*.npz"))  # rewritten whole


def test_19_aliases_in_a_board_file_are_refused(tmp_path):
    from uwcalib.core.targets import load_board

    bomb = tmp_path / "board.yaml"
    bomb.write_text('type: chessboard\npattern: [9, 6]\nsquare: 30\na: &a ["x","x","x","x","x","x","x","x","x"]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n'
                    'c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n'
                    'e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\nf: [*e,*e,*e,*e,*e,*e,*e,*e,*e]\n')
    with pytest.raises(InputError, match="aliases"):
        load_board(bomb)


# --- 16. a file name that is not UTF-8 ------------------------------------------------------------


def test_16_a_name_that_is_not_utf8_is_written(tmp_path):
    import subprocess
    import sys

    code = ("from uwcalib.outputs.calibfile import to_yaml; import os; "
            "name = os.fsdecode(b'left\\xff01.jpg'); "
            "text = to_yaml({'view_names': [name], 'detection': [{'name': name}], 'refine_note': name}); "
            "assert 'xff01.jpg' in text, text; print('ok')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr[-500:])


# --- 11. a flat-port file undistorted for a depth at the port ---------------------------------------


def test_11_undistort_refuses_a_depth_no_pixel_sees(left_dir, tmp_path, capsys):
    params = {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "k1": 0.0, "k2": 0.0, "k3": 0.0, "p1": 0.0,
              "p2": 0.0, "port_distance": 10.0, "port_tilt_x": 0.0, "port_tilt_y": 0.0, "glass_thickness": 10.0,
              "n_glass": 1.49, "n_water": 1.333}
    cal = tmp_path / "flat.json"
    cal.write_text(json.dumps({"camera_model": "opencv5+flat", "parameters": params, "image_width": 640,
                               "image_height": 480, "working_distance": 1000.0}))
    image = sorted(left_dir.glob("*.jpg"))[0]
    for distance in ("5", "1e-9"):
        code, _, err = run(["undistort", cal, image, "--out", tmp_path / f"u{distance}", "--distance", distance],
                           capsys)
        one_line_exit_2(code, err)
        assert "--distance" in err and not (tmp_path / f"u{distance}").exists()
    code, _, err = run(["undistort", cal, image, "--out", tmp_path / "ok", "--distance", "1000", "-q"], capsys)
    assert code == 0, err
    import cv2

    assert cv2.imread(str(tmp_path / "ok" / image.name)).mean() > 20  # not black


# --- the messages and ignored options ------------------------------------------------------------


def test_messages_zhang_refuses_the_options_it_would_ignore(calibrated, tmp_path, capsys):
    folder, _, _ = calibrated
    base = ["calibrate", folder, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q",
            "--output", tmp_path / "c.yaml"]
    for extra in (["--iterations", "10"], ["--population", "8"], ["--seed", "3"], ["--bounds", "paper"],
                  ["--random-start"], ["--no-refine"]):
        code, _, err = run([*base, *extra], capsys)
        one_line_exit_2(code, err)
        assert extra[0] in err and "zhang" in err, err
    assert not (tmp_path / "c.yaml").exists()


def test_messages_zhang_in_python_refuses_the_search_options_too():
    """The same rule in the library (a script calling ``uwcalib.calibrate``), not only on the CLI."""
    import uwcalib

    obs = synthetic_views([(533.8, -0.28)], n_views=6)
    for option in ({"iterations": 10}, {"population": 8}, {"bounds": "paper"}, {"include_start": False},
                   {"coordinates": "raw"}):
        with pytest.raises(InputError, match=f"{next(iter(option))}: not used by optimizer='zhang'"):
            uwcalib.calibrate(obs, optimizer="zhang", **option)


# --- 14. one default per physical constant -------------------------------------------------------


def test_14_synth_renders_the_port_calibrate_assumes():
    from uwcalib.cli import synth
    from uwcalib.models.housing import DEFAULTS
    from uwcalib.synth.rays import DomePort, FlatPort

    flat, dome = FlatPort().values(), DomePort().values()
    for name, value in DEFAULTS["flat"].items():
        assert flat[name] == value, name
    for name, value in DEFAULTS["dome"].items():
        assert dome[name] == value, name
    options = {p.name: p.default for p in synth.params}
    assert options["n_water"] == DEFAULTS["flat"]["n_water"] == DEFAULTS["dome"]["n_water"]
    assert options["n_glass"] == DEFAULTS["flat"]["n_glass"] == DEFAULTS["dome"]["n_glass"]
    assert [float(v) for v in options["dome_radii"].split(",")] == [DEFAULTS["dome"]["r_inner"],
                                                                     DEFAULTS["dome"]["r_outer"]]
    assert options["port_distance"] == DEFAULTS["flat"]["port_distance"]
    assert options["glass_thickness"] == DEFAULTS["flat"]["glass_thickness"]


# --- 15. no silent port geometry ------------------------------------------------------------------


def test_15_a_ports_lengths_are_required_with_their_unit(calibrated, tmp_path, capsys):
    folder, _, _ = calibrated
    base = ["calibrate", folder, "--pattern", "9x6", "--square", "0.03", "-q", "--output", tmp_path / "c.yaml"]
    for extra, missing in ((["--housing", "flat"], "--port-distance and --glass-thickness"),
                           (["--housing", "flat", "--port-distance", "0.01"], "--glass-thickness"),
                           (["--housing", "dome"], "--dome-radii")):
        code, _, err = run([*base, *extra], capsys)
        one_line_exit_2(code, err)
        assert missing in err and "unit of --square" in err and "0.03" in err, err
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.parametrize("args, culprit", [
    (["synth", "--out", "{tmp}/a", "--marker", "5"], "--marker: not used with a chessboard"),
    (["synth", "--out", "{tmp}/a", "--port", "flat", "--dome-radii", "40,45"], "--dome-radii: not used with --port flat"),
    (["synth", "--out", "{tmp}/a", "--port", "dome", "--glass-thickness", "5"], "--glass-thickness: not used with --port dome"),
    (["synth", "--out", "{tmp}/a", "--n-water", "1.34"], "--n-water: not used with --port none"),
    (["synth", "--out", "{tmp}/a", "--duration", "5"], "--duration: not used with --out"),
    (["reproduce", "--scheduler", "tcp://127.0.0.1:1", "--out", "{tmp}/a"], "--scheduler tcp://127.0.0.1:1: only with --executor dask"),
    (["calibrate", "{left}", "--pattern", "9x6", "--square", "1", "--model", "auto", "--ros", "{tmp}/r.yaml",
      "--output", "{tmp}/a.yaml"], "--ros: --model auto may choose ds"),
])
def test_messages_an_option_the_command_would_ignore_is_refused_before_any_work(args, culprit, left_dir, tmp_path, capsys):
    code, _, err = run([a.format(tmp=tmp_path, left=left_dir) for a in args], capsys)
    one_line_exit_2(code, err)
    assert culprit in err and list(tmp_path.iterdir()) == []


def test_messages_model_auto_on_too_few_views_names_what_it_needs(left_dir, tmp_path, capsys):
    """Three views: --model auto's held-out rule cannot run; the message says so (it named a
    --validate kfold:4 the user never gave)."""
    for name in ("left01.jpg", "left02.jpg", "left03.jpg"):
        shutil.copy(left_dir / name, tmp_path / name)
    code, _, err = run(["calibrate", tmp_path, "--pattern", "9x6", "--square", "1", "--model", "auto", "--output",
                        tmp_path / "c.yaml", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "needs at least 4 views; 3 here: give --model" in err and "--validate" not in err
    assert not (tmp_path / "c.yaml").exists()


def test_messages_pattern_auto_on_two_boards_names_both(left_dir, tmp_path, capsys):
    """Seven views of OpenCV's 9x6 board and four of a flat 7x5 one: --pattern auto refused, both
    boards named (it took the larger and calibrated a mixed set)."""
    import cv2

    from uwcalib.core.targets import Chessboard, board_image

    for name in sorted(p.name for p in left_dir.glob("left0*.jpg"))[:7]:
        shutil.copy(left_dir / name, tmp_path / name)
    for k, px in enumerate((36, 40, 44, 48)):
        board = board_image(Chessboard((7, 5), 20.0), px, 1.0)
        page = np.full((480, 640), 255, np.uint8)
        top, left = (480 - board.shape[0]) // 2, (640 - board.shape[1]) // 2
        page[top:top + board.shape[0], left:left + board.shape[1]] = board
        cv2.imwrite(str(tmp_path / f"small{k}.png"), page)
    code, _, err = run(["calibrate", tmp_path, "--pattern", "auto", "--square", "1", "--output", tmp_path / "c.yaml",
                        "-q"], capsys)
    one_line_exit_2(code, err)
    assert "two boards, 9x6 in" in err and "7x5 in" in err and not (tmp_path / "c.yaml").exists()


def test_messages_sb_on_the_underwater_set_names_the_detector_not_the_pattern_given(underwater_dir, tmp_path, capsys):
    """SB finds the board in 2 of the 25 turbid views: said so, with the detector to try (it
    suggested the --pattern 8x6 already given, from a transposed sub-grid taken for a larger board)."""
    code, _, err = run(["calibrate", underwater_dir, "--pattern", "8x6", "--square", "30", "--detector", "sb",
                        "--output", tmp_path / "c.yaml", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "the sb detector found the board in 2 of 25" in err and "--detector auto" in err and "--pattern" not in err


def test_messages_degenerate_input_is_named_not_sent_to_init_none(left_dir, tmp_path, capsys):
    """A square of 1e-300 and a board of collinear points: named as what they are (both were
    advised 'use --init none', which cannot help)."""
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1e-300", "--output",
                        tmp_path / "c.yaml", "-q"], capsys)
    one_line_exit_2(code, err)
    assert "--square 1e-300: at least" in err and "--init" not in err
    line = [np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])] * 3
    pixels = [np.column_stack([100 + 20 * np.arange(10.0), 200 + (1 + i) * np.arange(10.0)]) for i in range(3)]
    import uwcalib

    with pytest.raises(InputError, match="collinear") as caught:
        uwcalib.calibrate(line, pixels, (640, 480))
    assert "--init" not in str(caught.value) and "init=" not in str(caught.value)
