"""Rigs (issue 24): calibrate_rig on corners projected through known simulated rigs (no
rendering), triangulation, rig files, bad input. Every problem here is small (≤ 20 captures)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib import InputError
from uwcalib.models import Camera, get_model
from uwcalib.rig import Rig, calibrate_rig, load_rig
from uwcalib.synth.rig import default_cameras, simulate_rig

SIZE = (1280, 960)


@pytest.fixture(scope="module")
def sim():
    return simulate_rig(np.random.default_rng(11), n_captures=18, both_fraction=0.5)


@pytest.fixture(scope="module")
def rig(sim):
    return uwcalib.calibrate_rig(sim.captures, image_size=SIZE, model="opencv5")


def _rig_error(rig, truth_extrinsics, name):
    """(rvec of R_est R_trueᵀ, t_est − t_true): the rig transform's error, in the order of the covariance."""
    R, t = rig.extrinsics[name]
    R0, t0 = truth_extrinsics[name]
    return np.concatenate([cv2.Rodrigues(R @ R0.T)[0].ravel(), t - t0])


def test_recovers_the_truth_within_its_sigma(sim, rig):
    assert rig.names == ["left", "right"]
    assert rig.verdict.ok, str(rig.verdict)
    # rms over every corner of both cameras: OpenCV's definition, √2 · σ for 0.25 px per coordinate
    assert rig.rms == pytest.approx(np.sqrt(2) * 0.25, rel=0.1)
    residual_sq = sum(rig.per_camera_rms[n] ** 2 * sum(p is not None for p in sim.captures[n][1]) * 54
                      for n in rig.names)
    assert rig.rms == pytest.approx(np.sqrt(residual_sq / sum(rig.views[n] * 54 for n in rig.names)), rel=1e-9)
    for name in rig.names:
        z = (rig.cameras[name].params - sim.cameras[name].params) / rig.std_params[name]
        assert np.abs(z).max() < 4.0, (name, z)
    base = rig.covariance["names"].index("right.rig_rx")
    sigma = np.sqrt(np.diag(rig.covariance["matrix"])[base:base + 6])
    z = _rig_error(rig, sim.extrinsics, "right") / sigma
    assert np.abs(z).max() < 4.0, z
    true_baseline = np.linalg.norm(sim.extrinsics["right"][1])
    assert abs(rig.baseline("right") - true_baseline) < 4 * rig.sigma_baseline["right"]
    assert 0 < rig.sigma_baseline["right"] < 0.01 * true_baseline
    assert 0 < rig.sigma_rotation_deg["right"] < 0.5
    assert rig.rotation_deg("right") == pytest.approx(4.6, abs=0.5)
    assert rig.extrinsics["left"][0] is not None and np.array_equal(rig.extrinsics["left"][0], np.eye(3))


def test_captures_seen_by_one_camera_help(sim, rig):
    """The same rig from the joint captures only: larger σ of every camera's focal length and of the
    baseline (the single-camera captures carry information on the lenses, hence on the rig)."""
    joint = [i for i, seen in enumerate(sim.seen_by()) if len(seen) == 2]
    captures = {n: ([sim.captures[n][0][i] for i in joint], [sim.captures[n][1][i] for i in joint]) for n in sim.names}
    joint_only = calibrate_rig(captures, SIZE)
    assert len(joint) < len(sim.seen_by())
    for name in rig.names:
        assert rig.std_params[name][0] < joint_only.std_params[name][0]
        assert rig.views[name] > joint_only.views[name]
    assert rig.sigma_baseline["right"] < joint_only.sigma_baseline["right"]


def test_three_cameras_one_of_them_fisheye():
    rng = np.random.default_rng(3)
    pair = default_cameras(rng=rng)
    kb4 = get_model("kb4")
    top = Camera(kb4, np.array([700.0, 700.0, 640.0, 480.0, 0.03, -0.01, 0.002, 0.0]), SIZE)
    cameras = {"left": pair["left"], "right": pair["right"], "top": top}
    R = cv2.Rodrigues(np.array([0.0, np.radians(4.6), 0.0]))[0]
    extrinsics = {"left": (np.eye(3), np.zeros(3)), "right": (R, -R @ np.array([300.0, 0.0, 0.0])),
                  "top": (np.eye(3), -np.array([150.0, -200.0, 0.0]))}
    sim = simulate_rig(rng, cameras, extrinsics, n_captures=18, both_fraction=0.5, distance=(800.0, 2500.0))
    rig = calibrate_rig(sim.captures, SIZE, model={"top": "kb4"})
    assert rig.cameras["top"].model.name == "kb4" and rig.cameras["right"].model.name == "opencv5"
    for name in ("right", "top"):
        base = rig.covariance["names"].index(f"{name}.rig_rx")
        sigma = np.sqrt(np.diag(rig.covariance["matrix"])[base:base + 6])
        assert np.abs(_rig_error(rig, sim.extrinsics, name) / sigma).max() < 4.0, name
    # measure with the fisheye and one pinhole: a point 2 m away, from clean pixels
    point = np.array([[100.0, 50.0, 2000.0]])
    px = {n: sim.cameras[n].project(point @ sim.extrinsics[n][0].T + sim.extrinsics[n][1]) for n in ("left", "top")}
    X = rig.triangulate(px)
    error = X[0] - point[0]
    assert np.linalg.norm(error) < 20.0  # mm at 2 m
    assert error @ np.linalg.solve(X.covariance[0], error) < 16.0  # within 4σ


def _true_rig(sim) -> Rig:
    return Rig(names=list(sim.names), cameras=dict(sim.cameras), extrinsics=dict(sim.extrinsics), rms=0.0)


def test_triangulation_of_known_points(sim, rig):
    rng = np.random.default_rng(5)
    points = np.column_stack([rng.uniform(-800, 800, 50), rng.uniform(-500, 500, 50), rng.uniform(1000, 4000, 50)])
    clean = {n: sim.cameras[n].project(points @ sim.extrinsics[n][0].T + sim.extrinsics[n][1]) for n in sim.names}
    # the true rig gives back the points themselves (the algorithm: midpoint, then Gauss-Newton)
    exact = _true_rig(sim).triangulate(clean, sigma_px=0.25)
    assert np.abs(exact - points).max() < 1e-6
    assert exact.covariance.shape == (50, 3, 3) and np.all(exact.rms_px < 1e-6)
    # the calibrated rig: its errors within the predicted covariance (calibration and pixel noise)
    X = rig.triangulate(clean)
    error = X - points
    d2 = np.einsum("ni,nij,nj->n", error, np.linalg.inv(X.covariance), error)
    assert np.sqrt(d2).max() < 5.0, np.sqrt(d2).max()
    # without the calibration's covariance the points look more certain than they are
    assert np.all(np.linalg.det(rig.triangulate(clean, calibration=False).covariance) < np.linalg.det(X.covariance))


def test_triangulation_covariance_matches_the_pixel_noise_spread(sim):
    """Monte Carlo: one point, 400 noisy pixel pairs (σ = 0.5 px): the spread of the triangulated
    points is the predicted covariance (the calibration held exact)."""
    rng = np.random.default_rng(7)
    point = np.array([200.0, -100.0, 2500.0])
    truth = _true_rig(sim)
    px = {n: np.repeat(sim.cameras[n].project((sim.extrinsics[n][0] @ point + sim.extrinsics[n][1])[None]), 400, axis=0)
          + 0.5 * rng.standard_normal((400, 2)) for n in sim.names}
    X = truth.triangulate(px, sigma_px=0.5)
    empirical = np.cov(X.T)
    predicted = X.covariance.mean(axis=0)
    assert np.sqrt(empirical[2, 2]) == pytest.approx(np.sqrt(predicted[2, 2]), rel=0.1)
    assert np.sqrt(np.trace(empirical)) == pytest.approx(np.sqrt(np.trace(predicted)), rel=0.1)


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_rig_file_round_trip(rig, tmp_path, suffix):
    path = tmp_path / f"rig{suffix}"
    rig.save(path)
    back = load_rig(path)
    assert back.names == rig.names and back.rms == pytest.approx(rig.rms, rel=1e-12)
    for name in rig.names:
        assert back.cameras[name].model.name == rig.cameras[name].model.name
        np.testing.assert_allclose(back.cameras[name].params, rig.cameras[name].params, rtol=1e-14)
        for a, b in zip(back.extrinsics[name], rig.extrinsics[name]):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)
    assert back.covariance["names"] == rig.covariance["names"]
    np.testing.assert_allclose(back.covariance["matrix"], rig.covariance["matrix"], rtol=1e-12)
    px = {"left": np.array([[600.0, 480.0]]), "right": np.array([[540.0, 482.0]])}
    np.testing.assert_allclose(back.triangulate(px).covariance, rig.triangulate(px).covariance, rtol=1e-9)
    assert str(back.verdict) == str(rig.verdict)
    loaded = uwcalib.load(path)  # the one loader: a rig file gives the rig
    assert isinstance(loaded, Rig) and loaded.rms == back.rms
    assert repr(loaded).startswith("Rig(left opencv5, right opencv5; baseline right ") and len(repr(loaded)) < 200


def test_rig_files_as_strict_as_calibration_files(rig, tmp_path):
    """The rig's FileStorage writer and reader keep calibfile's fixes: a camera name that is not
    UTF-8 written (FileStorage crashed on it), an integer beyond 32 bits kept, and the parameters
    read strictly (a quoted number, a JSON true, an fx beyond 1e7 px refused, naming the camera)."""
    import json
    from dataclasses import replace

    odd = "left\udcff"  # a file name's undecodable byte (surrogateescape)
    renamed = replace(rig, names=[odd, "right"], cameras={odd: rig.cameras["left"], "right": rig.cameras["right"]},
                      extrinsics={odd: rig.extrinsics["left"], "right": rig.extrinsics["right"]},
                      per_camera_rms={odd: rig.per_camera_rms["left"], "right": rig.per_camera_rms["right"]},
                      views={odd: 2**40, "right": rig.views["right"]}, covariance=None)
    renamed.save(tmp_path / "odd.yaml")
    back = load_rig(tmp_path / "odd.yaml")
    assert back.names == ["left\\xff", "right"] and back.views["left\\xff"] == 2**40
    np.testing.assert_allclose(back.cameras["left\\xff"].params, rig.cameras["left"].params, rtol=1e-14)
    rig.save(tmp_path / "rig.yaml")
    text = (tmp_path / "rig.yaml").read_text()
    fx = f"fx: {text.split('fx: ', 1)[1].split()[0]}"
    (tmp_path / "quoted.yaml").write_text(text.replace(fx, 'fx: "533.754"', 1))
    with pytest.raises(InputError, match=r"quoted\.yaml: camera left: parameters/fx is not a number \('533\.754'\)"):
        load_rig(tmp_path / "quoted.yaml")
    rig.save(tmp_path / "rig.json")
    record = json.loads((tmp_path / "rig.json").read_text())
    for value, error in ((True, r"camera right: parameters/fy is not a number \(True\)"),
                         (1e8, r"camera right: parameters/fy = 1e\+08 px is not a plausible value")):
        record["cameras"][1]["parameters"]["fy"] = value
        (tmp_path / "bad.json").write_text(json.dumps(record))
        with pytest.raises(InputError, match=error):
            load_rig(tmp_path / "bad.json")


def test_rig_files_are_written_all_or_none(rig, tmp_path):
    """``uwcalib rig --output --json`` (:func:`save_rig_files`): one file that cannot be written
    (a user's file in its place, a missing folder) leaves no other; then both are written."""
    from uwcalib.rig.files import save_rig_files

    yaml_path, users = tmp_path / "rig.yaml", tmp_path / "rig.json"
    users.write_text('{"mine": 1}\n')
    with pytest.raises(InputError, match=r"rig\.json"):
        save_rig_files(rig, [yaml_path, users])
    assert not yaml_path.exists() and users.read_text() == '{"mine": 1}\n'
    with pytest.raises(InputError, match=r"does not exist"):
        save_rig_files(rig, [yaml_path, tmp_path / "missing" / "rig.json"])
    assert not yaml_path.exists()
    save_rig_files(rig, [yaml_path, tmp_path / "both.json"])
    assert load_rig(yaml_path).rms == load_rig(tmp_path / "both.json").rms == pytest.approx(rig.rms, rel=1e-12)


def test_rig_command_writes_all_or_none(sim, rig, tmp_path, monkeypatch):
    """:func:`rig_from_folders` (``uwcalib rig``): a user's file appearing at the --json path during
    the run is left alone, and the --output YAML does not appear (detection and calibration stubbed)."""
    from types import SimpleNamespace

    import uwcalib.rig.calibrate
    import uwcalib.rig.pairing
    from uwcalib.rig.command import RigOutputs, rig_from_folders

    out, js = tmp_path / "out" / "rig.yaml", tmp_path / "out" / "rig.json"
    for folder in ("left", "right", "out"):
        (tmp_path / folder).mkdir()

    def calibrated(*args, **kwargs):
        js.write_text('{"mine": 1}\n')  # the user's file, after the outputs were checked
        return rig

    monkeypatch.setattr(uwcalib.rig.pairing, "captures_from_folders",
                        lambda *a, **k: (sim.captures, {n: SIZE for n in sim.names}, None, SimpleNamespace(how="")))
    monkeypatch.setattr(uwcalib.rig.calibrate, "calibrate_rig", calibrated)
    folders = [f"left={tmp_path / 'left'}", f"right={tmp_path / 'right'}"]
    with pytest.raises(InputError, match=r"rig\.json: exists and is not a file uwcalib wrote"):
        rig_from_folders(folders, "9x6", 40.0, outputs=RigOutputs(output=out, json_path=js))
    assert not out.exists() and js.read_text() == '{"mine": 1}\n'


def test_opencv_stereo_nodes_read_by_filestorage(sim, rig, tmp_path):
    path = tmp_path / "rig.yaml"
    rig.save(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    M1, D1, M2, D2 = (fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2"))
    R, T, E, F = (fs.getNode(k).mat() for k in ("R", "T", "E", "F"))
    R1, R2, P1, P2, Q = (fs.getNode(k).mat() for k in ("R1", "R2", "P1", "P2", "Q"))
    assert fs.getNode("rig_reference").string() == "left"
    fs.release()
    K, dist = rig.cameras["left"].to_opencv()
    np.testing.assert_allclose(M1, K)
    np.testing.assert_allclose(D1.ravel(), dist)
    np.testing.assert_allclose(M2, rig.cameras["right"].camera_matrix)
    np.testing.assert_allclose(R, rig.extrinsics["right"][0])
    np.testing.assert_allclose(T.ravel(), rig.extrinsics["right"][1])
    # the epipolar constraint: x2ᵀ E x1 = 0 for a point's rays, u2ᵀ F u1 = 0 for its undistorted pixels
    p1 = np.array([150.0, -80.0, 1800.0])
    p2 = R @ p1 + T.ravel()
    assert abs((p2 / p2[2]) @ E @ (p1 / p1[2])) < 1e-12 * np.abs(E).max()
    u1, u2 = M1 @ (p1 / p1[2]), M2 @ (p2 / p2[2])
    assert abs(u2 @ F @ u1) < 1e-9 * np.linalg.norm(F) * np.linalg.norm(u1) * np.linalg.norm(u2)
    assert R1.shape == R2.shape == (3, 3) and P1.shape == P2.shape == (3, 4) and Q.shape == (4, 4)
    # rectified: both cameras' rectified rays of the point share a row
    y1 = (P1 @ np.append(R1 @ p1, 1.0))
    y2 = (P2 @ np.append(R2 @ p2, 1.0))
    assert y1[1] / y1[2] == pytest.approx(y2[1] / y2[2], abs=1e-6)


def test_too_few_shared_captures_is_in_the_verdict():
    sim = simulate_rig(np.random.default_rng(2), n_captures=12, both_fraction=3 / 12)
    rig = calibrate_rig(sim.captures, SIZE)
    assert not rig.verdict.ok
    assert any("camera right: only 3 capture(s) shared" in r for r in rig.verdict.reasons), rig.verdict.reasons


def test_a_camera_seeing_one_quadrant_is_not_ok():
    """The single-camera checks that need coverage, the projection covariance and the detector's σ
    run for every rig camera (from the joint solution): the right camera's corners only in the
    image's top-left quadrant → not ok, by coverage; the rig's own checks pass."""
    sim = simulate_rig(np.random.default_rng(11), n_captures=24, both_fraction=0.5)
    obj, img = sim.captures["right"]
    quadrant = [None if p is None else (p[:, 0] < SIZE[0] / 2) & (p[:, 1] < SIZE[1] / 2) for p in img]
    keep = [k is not None and k.sum() >= 12 for k in quadrant]
    right = ([o[k] if use else None for o, k, use in zip(obj, quadrant, keep)],
             [p[k] if use else None for p, k, use in zip(img, quadrant, keep)])
    rig = calibrate_rig({"left": sim.captures["left"], "right": right}, SIZE)
    assert not rig.verdict.ok
    assert any(r.startswith("camera right: the board covered only 5 of 24 image cells") for r in rig.verdict.reasons)
    assert any(r.startswith("camera right: projection uncertainty") for r in rig.verdict.reasons)
    assert not any(r.startswith("camera left") for r in rig.verdict.reasons), rig.verdict.reasons


def test_the_detectors_sigma_reaches_the_verdict(sim, rig):
    """captures with a third list, the detector's corner σ: the residuals judged against it (the
    simulated noise is 0.25 px; a claimed σ of 0.01 px makes them 30-odd times the detector's)."""
    assert rig.verdict.ok
    claimed = {n: (*sim.captures[n], [None if p is None else np.full(len(p), 0.01) for p in sim.captures[n][1]])
               for n in sim.names}
    noisy = calibrate_rig(claimed, SIZE)
    assert noisy.rms == rig.rms
    assert [r.split(":")[0] for r in noisy.verdict.reasons] == ["camera left", "camera right"]
    assert all("x the detector's own corner noise" in r for r in noisy.verdict.reasons), noisy.verdict.reasons
    with pytest.raises(InputError, match=r"camera right, capture \d+: corner_sigma must be one number per corner"):
        claimed["right"][2][sim.seen_by().index(("left", "right"))] = np.ones(3)
        calibrate_rig(claimed, SIZE)


def _captures(sim, **changes):
    captures = {n: (list(sim.captures[n][0]), list(sim.captures[n][1])) for n in sim.names}
    captures.update(changes)
    return captures


def test_bad_input_names_the_culprit(sim):
    obj, img = sim.captures["right"]
    with pytest.raises(InputError, match=r"camera right has 17 captures but left has 18"):
        calibrate_rig(_captures(sim, right=(obj[:-1], img[:-1])), SIZE)
    with pytest.raises(InputError, match=r"camera right sees the board in no capture"):
        calibrate_rig(_captures(sim, right=([None] * len(obj), [None] * len(img))), SIZE)
    # no capture seen by both: the right camera's place is undetermined
    left_only = [i for i, seen in enumerate(sim.seen_by()) if seen == ("left",)]
    right_only = [i for i, seen in enumerate(sim.seen_by()) if seen == ("right",)]
    keep = left_only + right_only
    apart = {n: ([sim.captures[n][0][i] for i in keep], [sim.captures[n][1][i] for i in keep]) for n in sim.names}
    with pytest.raises(InputError, match=r"camera right shares no capture with left"):
        calibrate_rig(apart, SIZE)
    with pytest.raises(InputError, match=r"camera right, capture 0: 54 object points but 53 image points"):
        bad = list(img)
        bad[0] = img[0][:-1]
        calibrate_rig(_captures(sim, right=(obj, bad)), SIZE)
    with pytest.raises(InputError, match=r"model: no camera called 'middle'"):
        calibrate_rig(sim.captures, SIZE, model={"middle": "kb4"})
    with pytest.raises(InputError, match=r"at least two cameras"):
        calibrate_rig({"left": sim.captures["left"]}, SIZE)
    # a housing without the port's lengths: refused, not the housing's millimetre defaults
    with pytest.raises(InputError, match=r"^camera left: housing flat without the port's port_distance and "
                                         r"glass_thickness: give them \(--port port_distance=\.\.\. "):
        calibrate_rig(sim.captures, SIZE, housing="flat")
    with pytest.raises(InputError, match=r"^camera right: housing dome without the port's r_outer: give it"):
        calibrate_rig(sim.captures, SIZE, housing={"right": "dome"}, port={"r_inner": 40.0})
    with pytest.raises(InputError, match=r"^camera right: housing flat without the port's port_distance"):
        calibrate_rig(sim.captures, SIZE, housing="flat",
                      port={"left": {"port_distance": 20.0, "glass_thickness": 8.0}})
    with pytest.raises(InputError, match=r"triangulate: no camera called 'centre'"):
        _true_rig(sim).triangulate({"left": [[1.0, 2.0]], "centre": [[1.0, 2.0]]})
    with pytest.raises(InputError, match=r"point 0 is seen by 1 camera"):
        _true_rig(sim).triangulate({"left": [[1.0, 2.0]], "right": [[np.nan, np.nan]]})


def test_rig_file_errors(tmp_path):
    single = tmp_path / "calib.yaml"
    single.write_text("%YAML:1.0\n---\nrms: 0.3\n")
    with pytest.raises(InputError, match=r"not a rig file"):
        load_rig(single)
    with pytest.raises(InputError, match=r"no such rig file"):
        load_rig(tmp_path / "missing.yaml")


# --- pairing and the command line ---------------------------------------------------------------

def test_pairing_by_number_and_by_order():
    from uwcalib.rig.pairing import pair_names

    pairing = pair_names({"left": ["left01.jpg", "left02.jpg", "left04.jpg"],
                          "right": ["right02.jpg", "right01.jpg", "right03.jpg"]})
    assert pairing.keys == ["1", "2", "3", "4"]
    assert pairing.table["left"] == ["left01.jpg", "left02.jpg", None, "left04.jpg"]
    assert pairing.table["right"] == ["right01.jpg", "right02.jpg", "right03.jpg", None]
    assert "by the number in the file names: 4 captures, 2 with an image from every camera" in pairing.how
    by_order = pair_names({"a": ["x.png", "y.png"], "b": ["p.png", "q.png"]})
    assert by_order.table == {"a": ["x.png", "y.png"], "b": ["p.png", "q.png"]} and "by order" in by_order.how
    with pytest.raises(InputError, match=r"counts differ \(a 2, b 1\)"):
        pair_names({"a": ["x.png", "y.png"], "b": ["p.png"]})


def test_cli_rig_on_opencv_pairs(tmp_path, capsys):
    from conftest import data_set

    from uwcalib.cli import main

    pairs = data_set("opencv-samples-chessboard-9x6")
    out, js = tmp_path / "rig.yaml", tmp_path / "rig.json"
    code = main(["rig", f"left={pairs / 'left'}", f"right={pairs / 'right'}", "--pattern", "9x6", "--square", "25",
                 "--output", str(out), "--json", str(js), "-q"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "paired by the number in the file names: 13 captures, 13 with an image from every camera" in text
    rig = load_rig(out)
    assert rig.names == ["left", "right"] and 0.1 < rig.rms < 0.3
    assert rig.baseline("right") == pytest.approx(83.2, abs=1.0)  # mm: the sample rig's baseline at 25 mm squares
    assert load_rig(js).rms == pytest.approx(rig.rms, rel=1e-12)
    # bad input: exit 2, one line naming the culprit, nothing written
    missing = tmp_path / "nowhere"
    code = main(["rig", f"left={pairs / 'left'}", f"right={missing}", "--square", "25", "--output",
                 str(tmp_path / "other.yaml"), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"camera right: {missing} is not a folder" in err
    assert not (tmp_path / "other.yaml").exists()
    code = main(["rig", f"left={pairs / 'left'}", "--square", "25", "-q"])
    assert code == 2 and "at least two cameras" in capsys.readouterr().err
    code = main(["rig", f"left={pairs / 'left'}", f"right={pairs / 'right'}", "--square", "25", "--port",
                 "port_distance=20", "--output", str(tmp_path / "other.yaml"), "-q"])
    assert code == 2 and "--port: only with --housing" in capsys.readouterr().err
    code = main(["rig", f"left={pairs / 'left'}", f"right={pairs / 'right'}", "--square", "25", "--housing",
                 "right=flat", "--port", "port_distance=20", "--output", str(tmp_path / "other.yaml"), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "camera right: housing flat without the port's glass_thickness: give it (--port glass_thickness=..." in err
    assert not (tmp_path / "other.yaml").exists()


def test_measure_lengths_from_a_file_read_back(sim, rig, tmp_path, capsys):
    from uwcalib.cli import main
    from uwcalib.rig.measure import measure_pairs

    rng = np.random.default_rng(9)
    mid = np.column_stack([rng.uniform(-300, 300, 6), rng.uniform(-200, 200, 6), rng.uniform(1500, 3000, 6)])
    ends = np.stack([mid - [250.0, 0.0, 0.0], mid + [250.0, 0.0, 0.0]], axis=1)  # 500 mm bars
    px = {n: sim.cameras[n].project(ends.reshape(-1, 3) @ sim.extrinsics[n][0].T + sim.extrinsics[n][1])
          for n in sim.names}
    header = ",".join(["label"] + [f"{n}_{e}" for n in sim.names for e in ("x1", "y1", "x2", "y2")])
    lines = [header] + [",".join([f"bar{i}"] + [f"{v:.6f}" for n in sim.names
                                                 for v in (*px[n][2 * i], *px[n][2 * i + 1])]) for i in range(6)]
    (tmp_path / "pairs.csv").write_text("\n".join(lines) + "\n")
    rig.save(tmp_path / "rig.yaml")
    rows = measure_pairs(load_rig(tmp_path / "rig.yaml"), tmp_path / "pairs.csv")
    lengths = np.array([r["length"] for r in rows])
    sigma = np.array([r["sigma"] for r in rows])
    assert np.all(np.abs(lengths - 500.0) < 4 * sigma) and np.all((sigma > 0) & (sigma < 5.0))
    assert [r["label"] for r in rows] == [f"bar{i}" for i in range(6)]
    from uwcalib.rig.measure import read_pairs  # both ends triangulated once: Rig.lengths' figures

    np.testing.assert_array_equal(np.column_stack([lengths, sigma]),
                                  np.column_stack(load_rig(tmp_path / "rig.yaml").lengths(
                                      *read_pairs(tmp_path / "pairs.csv", rig.names)[1:])))
    assert main(["measure", str(tmp_path / "rig.yaml"), "--pairs", str(tmp_path / "pairs.csv")]) == 0
    from uwcalib.rig.exports import ros_pair  # the rig as a ROS pair (rig --ros's folder): the same lengths

    (tmp_path / "ros").mkdir()
    for name, text in ros_pair(rig).items():
        (tmp_path / "ros" / f"{name}.yaml").write_text(text)
    assert main(["measure", str(tmp_path / "ros"), "--pairs", str(tmp_path / "pairs.csv")]) == 0
    from_ros = measure_pairs(uwcalib.load(tmp_path / "ros"), tmp_path / "pairs.csv")
    np.testing.assert_allclose([r["length"] for r in from_ros], lengths, rtol=1e-7)
    (tmp_path / "bad.csv").write_text("label,left_x1,left_y1,left_x2,left_y2\nb,1,2,3,4\n")
    assert main(["measure", str(tmp_path / "rig.yaml"), "--pairs", str(tmp_path / "bad.csv")]) == 2
    # a rig recorded as not trusted is refused, as a calibration is, unless --force (then said)
    import json

    rig.save(tmp_path / "rig.json")
    record = json.loads((tmp_path / "rig.json").read_text())
    record["verdict"] = "too few captures seen by both cameras"
    (tmp_path / "untrusted.json").write_text(json.dumps(record))
    measure = ["measure", str(tmp_path / "untrusted.json"), "--pairs", str(tmp_path / "pairs.csv")]
    capsys.readouterr()
    assert main(measure) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "recorded as not trusted (too few captures" in err and "force" in err
    assert main([*measure, "--force"]) == 0
    assert "WARNING" in capsys.readouterr().err


def test_robust_loss_and_outlier_flags(sim, rig):
    """Five corners of one capture moved by 8 px: flagged (camera, capture, corner), and a robust
    loss or their rejection brings the rig back near the clean fit."""
    obj, img = sim.captures["right"]
    capture = next(i for i, p in enumerate(img) if p is not None)
    bad = [p if p is None else p.copy() for p in img]
    bad[capture][:5] += 8.0
    captures = _captures(sim, right=(obj, bad))
    plain = calibrate_rig(captures, SIZE)
    flagged = {(c, name, k) for c, name, k, _ in plain.outliers}
    assert {("right", f"capture{capture:03d}", k) for k in range(5)} <= flagged
    clean = rig  # the same captures without the moved corners
    robust = calibrate_rig(captures, SIZE, loss="cauchy", loss_scale=1.0)
    rejected = calibrate_rig(captures, SIZE, reject_outliers=True)
    assert len(rejected.rejected) >= 5
    error = lambda r: np.linalg.norm(r.extrinsics["right"][1] - clean.extrinsics["right"][1])  # noqa: E731
    assert error(robust) < 0.5 * error(plain) and error(rejected) < 0.5 * error(plain)


def test_rig_check_on_captures_not_used_for_calibration(sim, rig, tmp_path):
    """Fresh captures of the same (true) rig, 0.9–2.6 m away: the board's lengths re-measured with
    the error spread the predicted 1σ announces (pixel noise and calibration), no bias beyond it;
    on a file read back."""
    from uwcalib.rig.check import check_captures, format_rows

    fresh = simulate_rig(np.random.default_rng(12), dict(sim.cameras), dict(sim.extrinsics), n_captures=6,
                         both_fraction=1.0)
    rig.save(tmp_path / "rig.json")
    rows = check_captures(load_rig(tmp_path / "rig.json"), fresh.captures, [f"c{i}" for i in range(6)])
    assert len(rows) == 6 and all(r["lengths"] > 100 for r in rows)
    for r in rows:
        assert 0.6 < r["rms_pct"] / r["predicted_pct"] < 1.5 and abs(r["mean_pct"]) < r["predicted_pct"], r
    assert "all 6 captures: length error rms" in format_rows(rows)
    # each corner triangulated once: the figures of triangulating every pair's ends apart (Rig.lengths)
    from itertools import combinations

    from uwcalib.rig.check import MIN_SHARE, _common_corners

    back = load_rig(tmp_path / "rig.json")
    board, pixels = _common_corners(fresh.captures, back.names, 0)
    pairs = np.array([p for p in combinations(range(len(board)), 2)])
    known = np.linalg.norm(board[pairs[:, 0]] - board[pairs[:, 1]], axis=1)
    pairs, known = pairs[known >= MIN_SHARE * known.max()], known[known >= MIN_SHARE * known.max()]
    length, sigma = back.lengths({n: p[pairs[:, 0]] for n, p in pixels.items()},
                                 {n: p[pairs[:, 1]] for n, p in pixels.items()})
    assert rows[0]["lengths"] == len(pairs)
    assert rows[0]["rms_pct"] == pytest.approx(np.sqrt(np.mean((100.0 * (length / known - 1.0)) ** 2)), rel=1e-12)
    assert rows[0]["predicted_pct"] == pytest.approx(100.0 * np.sqrt(np.mean((sigma / known) ** 2)), rel=1e-12)
    from uwcalib.rig.check import plot_rows

    fig = plot_rows(rows, tmp_path / "check.png", unit="mm")
    assert (tmp_path / "check.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and len(fig.axes[0].lines) >= 3


def test_a_view_numbered_from_the_other_end_is_separated(sim, rig):
    """One capture's corners in the right camera listed from the other end (a chessboard seen as
    turned by 180°): reported, adjusted as a board pose of its own, and the rig is unharmed."""
    joint = [i for i, seen in enumerate(sim.seen_by()) if len(seen) == 2]
    obj, img = sim.captures["right"]
    turned = list(img)
    turned[joint[2]] = img[joint[2]][::-1].copy()
    flipped = calibrate_rig(_captures(sim, right=(obj, turned)), SIZE)
    assert [(c, name) for c, name, _ in flipped.separated] == [("right", f"capture{joint[2]:03d}")]
    assert flipped.separated[0][2] > 20.0  # px: its rms when it shared the left camera's board pose
    assert not flipped.verdict.ok and any("numbered from the other end" in r for r in flipped.verdict.reasons)
    assert flipped.rms == pytest.approx(rig.rms, rel=0.05)
    assert np.linalg.norm(flipped.extrinsics["right"][1] - rig.extrinsics["right"][1]) < 2 * rig.sigma_baseline["right"]
    assert rig.separated == []


def test_a_renumbered_view_among_few_shared_captures_is_separated():
    """With 4 captures shared, one view's corners listed from the other end dragged the shared
    fit so that every view's rms was high (the rms test alone separated nothing: baseline 2786 ±
    650 for 300 on this rig); its board pose turned by ~180° from the other camera's says it."""
    sim = simulate_rig(np.random.default_rng(6), n_captures=8, both_fraction=0.5)
    joint = [i for i, seen in enumerate(sim.seen_by()) if len(seen) == 2]
    obj, img = sim.captures["left"]
    turned = list(img)
    turned[joint[1]] = img[joint[1]][::-1].copy()
    rig = calibrate_rig(_captures(sim, left=(obj, turned)), SIZE)
    assert [name for _, name, _ in rig.separated] == [f"capture{joint[1]:03d}"]
    assert rig.rms == pytest.approx(np.sqrt(2) * 0.25, rel=0.15)
    assert abs(rig.baseline("right") - 300.0) < 4 * rig.sigma_baseline["right"] < 0.01 * 300.0


def test_flat_ports_in_water(tmp_path):
    """Both cameras behind flat ports of known geometry (8 mm acrylic at 20 mm), only the right one
    housed in the model of a second fit: the housed rig recovers the truth within its σ and its file
    reads back; no OpenCV stereo nodes for housings."""
    port = {"port_distance": 20.0, "glass_thickness": 8.0, "n_glass": 1.49, "n_water": 1.333}
    rng = np.random.default_rng(4)
    sim = simulate_rig(rng, default_cameras(housing="flat", port=port, rng=rng), n_captures=14)
    rig = calibrate_rig(sim.captures, SIZE, housing="flat", port=port)
    assert rig.cameras["right"].model.name == "opencv5+flat"
    base = rig.covariance["names"].index("right.rig_rx")
    sigma = np.sqrt(np.diag(rig.covariance["matrix"])[base:base + 6])
    assert np.abs(_rig_error(rig, sim.extrinsics, "right") / sigma).max() < 4.0
    np.testing.assert_allclose(rig.cameras["left"].params[9:], sim.cameras["left"].params[9:])  # the port held
    rig.save(tmp_path / "rig.yaml")
    back = load_rig(tmp_path / "rig.yaml")
    np.testing.assert_allclose(back.cameras["right"].params, rig.cameras["right"].params, rtol=1e-14)
    fs = cv2.FileStorage(str(tmp_path / "rig.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("M1").empty() and not fs.getNode("rig_cameras").empty()
    fs.release()
    one = calibrate_rig(sim.captures, SIZE, housing={"right": "flat"}, port=port)
    assert one.cameras["left"].model.name == "opencv5" and one.cameras["right"].model.name == "opencv5+flat"
    np.testing.assert_allclose(one.cameras["right"].params[9:], sim.cameras["right"].params[9:])


def _row_gaps(left_image, right_image):
    """|y_left − y_right| of the 54 corners of a 9x6 board seen in both images (px)."""
    import cv2

    corners = []
    for image in (left_image, right_image):
        gray = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        found, points = cv2.findChessboardCorners(gray, (9, 6))
        assert found, image
        corners.append(cv2.cornerSubPix(gray, points, (5, 5), (-1, -1), (3, 30, 0.01)).reshape(-1, 2))
    return np.abs(corners[0][:, 1] - corners[1][:, 1])


def test_undistort_rectify_puts_a_points_two_images_on_one_row(tmp_path, capsys):
    """OpenCV's sample pairs: the rig calibrated, three pairs rectified; the board's corners then
    lie on the same rows in both images (Bouguet's rectification), where the originals differ by
    pixels; a single camera's file or a kb4 rig is refused in one line."""
    import shutil

    from conftest import data_set

    from uwcalib.cli import main

    pairs = data_set("opencv-samples-chessboard-9x6")
    rig_file = tmp_path / "rig.yaml"
    assert main(["rig", f"left={pairs / 'left'}", f"right={pairs / 'right'}", "--pattern", "9x6", "--square", "25",
                 "--output", str(rig_file), "-q"]) == 0
    folders = {name: tmp_path / name for name in ("left", "right")}
    for name, folder in folders.items():
        folder.mkdir()
        for i in ("01", "03", "08"):
            shutil.copy(pairs / name / f"{name}{i}.jpg", folder)
    out = tmp_path / "rectified"
    assert main(["undistort", str(rig_file), str(folders["left"]), str(folders["right"]), "--rectify", "--out",
                 str(out)]) == 0
    assert "wrote 3 rectified left image(s), 3 rectified right image(s)" in capsys.readouterr().out
    for i in ("01", "03", "08"):
        before = _row_gaps(folders["left"] / f"left{i}.jpg", folders["right"] / f"right{i}.jpg")
        after = _row_gaps(out / "left" / f"left{i}.jpg", out / "right" / f"right{i}.jpg")
        assert after.mean() < 0.3 and after.max() < 1.0 and before.mean() > 5 * after.mean(), (before.mean(), after)
    single = tmp_path / "single.yaml"
    assert main(["calibrate", str(folders["left"]), "--pattern", "9x6", "--square", "25", "--optimizer", "zhang",
                 "--output", str(single), "-q", "--force"]) == 0
    capsys.readouterr()
    code = main(["undistort", str(single), str(folders["left"]), str(folders["right"]), "--rectify", "--out",
                 str(tmp_path / "r2")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "a single camera's calibration" in err
    assert not (tmp_path / "r2").exists()
    code = main(["undistort", str(rig_file), str(folders["left"]), str(folders["right"]), "--rectify", "--out",
                 str(tmp_path / "nowhere" / "r3")])  # a folder whose parent is missing: named (it was exit 1)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "does not exist" in err


def test_ros_stereo_pair_and_kalibr_camchain_read_back_to_the_same_rig(rig, tmp_path):
    """The rig as a ROS stereo pair (rectified camera_info files) and, for three cameras of
    Kalibr's models, as a camchain (T_cn_cnm1 chained, metres): read back, the same cameras and
    poses; an opencv5 camera with k3 (Kalibr's radtan has none) is refused."""
    from uwcalib.core.geometry import rotations
    from uwcalib.models import DS, KB4, Camera
    from uwcalib.rig.exports import kalibr_camchain, read_kalibr, read_ros_pair, ros_pair

    files = []
    (tmp_path / "ros").mkdir()
    for name, text in ros_pair(rig).items():
        files.append(tmp_path / "ros" / f"{name}.yaml")
        files[-1].write_text(text)
    back = read_ros_pair(*files)
    assert back.names == rig.names
    for loaded in (uwcalib.load(*files), uwcalib.load(tmp_path / "ros")):  # the files, or rig --ros's folder
        assert loaded.names == rig.names and np.array_equal(loaded.extrinsics["right"][1], back.extrinsics["right"][1])
    with pytest.raises(uwcalib.InputError, match="not a rectified stereo pair"):
        uwcalib.load(files[1], files[0])  # the reference is the first
    with pytest.raises(uwcalib.InputError, match="the same camera_info file twice"):
        uwcalib.load(files[0], files[0])
    for folder in ("a", "b"):  # ROS's habit: head_camera.yaml, camera_name head_camera, in two folders
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "head_camera.yaml").write_text(
            re.sub(r"camera_name: \S+", "camera_name: head_camera", files[folder == "b"].read_text()))
    alike = uwcalib.load(tmp_path / "a" / "head_camera.yaml", tmp_path / "b" / "head_camera.yaml")
    assert alike.names == ["cam0", "cam1"] and np.array_equal(alike.extrinsics["cam1"][1], back.extrinsics["right"][1])
    mono = tmp_path / "mono.yaml"  # the right camera's P without its baseline: a monocular camera_info
    mono.write_text(re.sub(r"(projection_matrix:\s*\n(?:.*\n)*?\s*data: \[[^,]+, [^,]+, [^,]+, )[^,]+,",
                           r"\g<1>0.0,", files[1].read_text()))
    with pytest.raises(uwcalib.InputError, match="no baseline in its projection matrix"):
        uwcalib.load(files[0], mono)
    rig.save(tmp_path / "rig.yaml")
    with pytest.raises(uwcalib.InputError, match="an OpenCV FileStorage file .*not a ROS camera_info file"):
        uwcalib.load(tmp_path / "rig.yaml", files[1])
    (tmp_path / "empty").mkdir()
    with pytest.raises(uwcalib.InputError, match="it holds 0"):
        uwcalib.load(tmp_path / "empty")
    (tmp_path / "rigs").mkdir()
    for name in ("a", "b"):
        rig.save(tmp_path / "rigs" / f"{name}.yaml")
    with pytest.raises(uwcalib.InputError, match=r"ROS stereo pair .*a.yaml is an OpenCV FileStorage file"):
        uwcalib.load(tmp_path / "rigs")
    for name in rig.names:
        np.testing.assert_allclose(back.cameras[name].params, rig.cameras[name].params, rtol=1e-12)
    R, t = rig.extrinsics["right"]
    np.testing.assert_allclose(back.extrinsics["right"][0], R, atol=1e-9)
    np.testing.assert_allclose(back.extrinsics["right"][1], t, rtol=1e-9, atol=1e-9)

    cameras = {"left": Camera(KB4, [400.0, 401.0, 640.0, 480.0, 0.02, -0.01, 0.003, -0.001], (1280, 960)),
               "right": Camera(KB4, [402.0, 400.0, 630.0, 470.0, 0.01, -0.02, 0.004, -0.002], (1280, 960)),
               "top": Camera(DS, [350.0, 351.0, 640.0, 480.0, -0.1, 0.6], (1280, 960))}
    extrinsics = {"left": (np.eye(3), np.zeros(3)), "right": (rotations([0.01, -0.08, 0.02])[0], np.array([-300.0, 2.0, 5.0])),
                  "top": (rotations([0.3, 0.02, -0.01])[0], np.array([-150.0, 200.0, -20.0]))}
    three = Rig(names=list(cameras), cameras=cameras, extrinsics=extrinsics, rms=0.2)
    chain = tmp_path / "camchain.yaml"
    chain.write_text(kalibr_camchain(three, 0.001))
    import yaml

    data = yaml.safe_load(chain.read_text())
    assert data["cam2"]["camera_model"] == "ds" and data["cam1"]["distortion_model"] == "equidistant"
    assert abs(np.asarray(data["cam1"]["T_cn_cnm1"])[0, 3] + 0.3) < 1e-12  # metres
    again = read_kalibr(chain, 0.001)
    assert again.names == three.names
    loaded = uwcalib.load(chain)  # lengths in mm, as read_kalibr's default
    assert loaded.names == three.names and np.array_equal(loaded.extrinsics["top"][1], again.extrinsics["top"][1])
    one = tmp_path / "one-camera.yaml"  # Kalibr calibrates single cameras too: that camera
    one.write_text(kalibr_camchain(Rig(names=["left", "right"], cameras={n: cameras[n] for n in ("left", "right")},
                                       extrinsics={n: extrinsics[n] for n in ("left", "right")}, rms=0.2), 0.001)
                   .split("cam1:")[0])
    single = uwcalib.load(one)
    assert isinstance(single, Camera) and np.array_equal(single.params, cameras["left"].params)
    for name in three.names:
        np.testing.assert_allclose(again.cameras[name].params, cameras[name].params, rtol=1e-12)
        np.testing.assert_allclose(again.extrinsics[name][0], extrinsics[name][0], atol=1e-12)
        np.testing.assert_allclose(again.extrinsics[name][1], extrinsics[name][1], atol=1e-9)
    with pytest.raises(uwcalib.InputError, match="radtan has no k3"):
        kalibr_camchain(rig, 0.001)  # the simulated opencv5 cameras have k3
