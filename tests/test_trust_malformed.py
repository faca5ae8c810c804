"""Issue 23, items 18 and 20: malformed inputs give exit 2 naming the file and the node (or the
option), or the correct result — never an internal error, never an unbounded allocation.

One real calibration file (``--optimizer zhang`` on OpenCV's left images) is written once; each
case edits a copy of its JSON.
"""

from __future__ import annotations

import copy
import json
import os

import numpy as np
import pytest

from uwcalib import InputError
from conftest import one_line_exit_2, run


@pytest.fixture(scope="module")
def calibration(left_dir, tmp_path_factory):
    """(the calibration's record, one of the images it was made from)."""
    from uwcalib.cli import main

    folder = tmp_path_factory.mktemp("calibration")

    code = main(["calibrate", str(left_dir), "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                 "--output", str(folder / "c.json"), "-q"])
    assert code == 0
    return json.loads((folder / "c.json").read_text()), left_dir / "left01.jpg"


def _edited(record, tmp_path, **nodes):
    """A copy of ``record`` with ``nodes`` replaced (a callable edits the copy in place)."""
    edited = copy.deepcopy(record)
    for key, value in nodes.items():
        if callable(value):
            value(edited)
        else:
            edited[key] = value
    path = tmp_path / "edited.json"  # a name (and a folder: tmp_path is the test's) naming no node
    path.write_text(json.dumps(edited))  # NaN written as JSON's NaN, as Python's json reads it
    return path


def _command(command, path, image, tmp_path):
    return {"report": ["report", path, "--out", tmp_path / "r.html"],
            "uncertainty": ["uncertainty", path],
            "advise": ["advise", path],
            "compare": ["compare", path, path],
            "undistort": ["undistort", path, image, "--out", tmp_path / "undistorted"]}[command]


def _nan_rvec(record):
    record["rvecs"][2][1] = float("nan")


def _zero_tvecs(record):
    record["tvecs"] = [[0.0, 0.0, 0.0] for _ in record["tvecs"]]


ALL = ("report", "uncertainty", "advise", "compare", "undistort")
WITH_POSES = ("report", "uncertainty", "advise", "compare")
#: (case, the edit, the node the refusal names, the commands that must refuse it; the others must
#: give their result, exit 0)
MALFORMED = [
    ("width_10_400", {"image_width": 10**400}, "image_width", ALL),
    ("width_true", {"image_width": True}, "image_width", ALL),
    ("free_parameters_numbers", {"free_parameters": [1, 2]}, "free_parameters", ALL),
    ("free_parameters_unknown", {"free_parameters": ["f", "c"]}, "free_parameters", ALL),
    ("fx_10_400", {"parameters": lambda r: r["parameters"].update(fx=10**400)}, "parameters/fx", ALL),
    ("camera_matrix_10_400", {"camera_matrix": lambda r: r["camera_matrix"][0].__setitem__(0, 10**400)},
     "camera_matrix", ALL),
    ("sigma_text", {"uncertainty_sigma_px": "0.1"}, "uncertainty_sigma_px", WITH_POSES),
    ("floor_text", {"corner_weights_floor_px": [1, 2]}, "corner_weights_floor_px", WITH_POSES),
    ("nan_rvec", {"rvecs": _nan_rvec}, "rvecs", WITH_POSES),
    ("zero_tvecs", {"tvecs": _zero_tvecs}, "tvecs", WITH_POSES),
    ("rms_10_400", {"rms": 10**400}, "rms", ("report",)),
    ("history_10_400", {"history": [1.0, 10**400]}, "history", ("report",)),
    ("optimizer_int", {"optimizer": 3}, "optimizer", ("report",)),
    ("refine_note_int", {"refine_note": 3}, "refine_note", ("report",)),
    ("view_names_int", {"view_names": 3}, "view_names", ("report",)),
    ("view_names_numbers", {"view_names": list(range(13))}, "view_names", ("report",)),
]


@pytest.mark.parametrize("case, nodes, node, refusing", MALFORMED, ids=[c[0] for c in MALFORMED])
def test_18_a_malformed_node_is_named_by_every_reader(calibration, tmp_path, capsys, case, nodes, node, refusing):
    assert node not in str(tmp_path / "edited.json")
    record, image = calibration
    path = _edited(record, tmp_path, **nodes)
    for command in refusing:
        code, _, err = run(_command(command, path, image, tmp_path), capsys)
        one_line_exit_2(code, err)
        assert str(path) in err and node in err, (command, err)
    # a command that does not read the node gives its result (the cheapest one, not the report)
    others = [c for c in ("undistort", "uncertainty") if c not in refusing]
    if others:
        code, _, err = run(_command(others[0], path, image, tmp_path), capsys)
        assert code == 0, (others[0], err)


def test_18_corners_outside_the_declared_image_are_refused(calibration, tmp_path, capsys):
    """image_width 3 for corners up to x = 600: the report drew them for 48 s, uncertainty answered."""
    record, image = calibration
    path = _edited(record, tmp_path, image_width=3)
    for command in ("report", "uncertainty"):
        code, _, err = run(_command(command, path, image, tmp_path), capsys)
        one_line_exit_2(code, err)
        assert str(path) in err and "image_points" in err and "outside the 3x480 image" in err, err


def test_18_the_same_nodes_in_a_yaml_file(calibration, tmp_path, capsys):
    """FileStorage reads a sequence of numbers (it was "a corrupt or truncated file") and a number."""
    import re

    from uwcalib.outputs.calibfile import to_yaml

    record, image = calibration
    text = to_yaml(record)
    cases = {"free_parameters": re.sub(r"free_parameters:\n(   - \w+\n)+", "free_parameters:\n   - 1\n   - 2\n", text),
             "image_width": text.replace("image_width: 640", "image_width: 1e400"),
             "optimizer": text.replace("optimizer: zhang", "optimizer: 3")}
    for node, edited in cases.items():
        assert edited != text
        path = tmp_path / "edited.yaml"
        path.write_text(edited)
        code, _, err = run(_command("report", path, image, tmp_path), capsys)
        one_line_exit_2(code, err)
        assert str(path) in err and node in err, err


def test_18_a_3000_view_file_is_refused_before_allocating(calibration, tmp_path, capsys):
    """3003 views of 54 corners: the report's Jacobian would take 43.6 GiB (it tried to allocate it)."""
    record, image = calibration
    times = 231

    def many(edited):
        for key in ("rvecs", "tvecs", "object_points", "image_points", "corner_sigma"):
            edited[key] = json.loads(json.dumps(edited[key]), parse_float=lambda v: round(float(v), 3)) * times

    path = _edited(record, tmp_path, many=many)
    for command in ("report", "uncertainty"):  # advise, compare: the same reader
        code, _, err = run(_command(command, path, image, tmp_path), capsys)
        one_line_exit_2(code, err)
        assert str(path) in err and "image_points" in err and "3003 views" in err, err
    assert not (tmp_path / "r.html").exists()
    # the bound is the one calibrate's own standard deviations keep (it too allocated them)
    from uwcalib.calib.diagnostics import MAX_JACOBIAN_BYTES, check_problem_size

    check_problem_size(13, 702, 9)
    with pytest.raises(InputError, match="3003 views"):
        check_problem_size(3003, 162162, 9)
    assert 8 * 2 * 54 * 600 * (9 + 6 * 600) < MAX_JACOBIAN_BYTES  # ~600 views of a 9x6 board still computed


def test_18_reproduce_resumes_a_results_csv_cut_inside_a_quoted_field(tmp_path):
    """A line cut short inside a quoted field swallowed every row appended after it: the resumed
    experiment then failed with KeyError (exit 1) when it put the rows in order."""
    from uwcalib.experiment.store import ResultStore, columns

    store = ResultStore(tmp_path / "results.csv", tmp_path / "histories.jsonl")

    def row(i):
        values = {c: 0.5 for c in columns()}
        values.update(key=f"run{i}", optimizer="pso", arm="iterations", coordinates="raw",
                      stop_reason="iterations, stalled", budget=3, run=i, seed=i, nit=3, nfev=12)
        return values

    for i in range(2):
        store.append(row(i), {"key": f"run{i}", "best": [1.0]})
    with open(store.results_csv, "a") as fh:  # an interrupted append, cut inside "iterations, stalled"
        fh.write('run2,pso,iterations,3,2,raw,2,3,12,"iterati')
    for i in range(2, 4):
        store.append(row(i), {"key": f"run{i}", "best": [1.0]})
    assert sorted(store.rows()) == ["run0", "run1", "run2", "run3"]
    store.finalise([f"run{i}" for i in range(4)])
    assert [r["run"] for r in store.rows().values()] == [0, 1, 2, 3]
    # a header cut short (the first write interrupted) loses no row; another table's header is not ours
    text = store.results_csv.read_text()
    store.results_csv.write_text("key,optimizer,ar\n" + text.split("\n", 1)[1])
    assert len(store.rows()) == 4
    store.results_csv.write_text(",".join(columns(("xi", "alpha"))) + "\n" + text.split("\n", 1)[1])
    assert store.rows() == {}
    store.results_csv.write_text(text)
    # a run whose history line was lost is not counted done: it is run again
    store.histories_jsonl.write_text(store.histories_jsonl.read_text().replace('{"key": "run3"', '{"ke'))
    assert sorted(store.rows()) == ["run0", "run1", "run2"]


def test_18_demo_with_a_cache_that_is_a_file_or_cannot_be_written(tmp_path, capsys, monkeypatch):
    cache_file = tmp_path / "cache"
    cache_file.write_text("mine\n")
    unwritable = "/proc/self"  # a folder no one, root included, creates a file in
    if not os.path.isdir(unwritable):
        pytest.skip("no /proc")
    for cache in (cache_file, cache_file / "sub", unwritable):
        monkeypatch.setenv("UWCALIB_CACHE", str(cache))
        code, _, err = run(["demo", "--iterations", "2", "-q"], capsys)
        one_line_exit_2(code, err)
        assert "UWCALIB_CACHE" in err and str(cache) in err, err
    assert cache_file.read_text() == "mine\n"


@pytest.fixture(scope="module")
def observations(calibration):
    """The calibration's corners, with the detector's σ of each."""
    from uwcalib.outputs.calibfile import record_observations

    record, _ = calibration
    return record_observations(record, (record["image_width"], record["image_height"]), record["view_names"])


@pytest.mark.parametrize("option, value", [("fix", 3), ("fix", 3.5), ("free", 7), ("loss_scale", "1"),
                                           ("loss_scale", True), ("outlier_threshold", "3"),
                                           ("optimizer_options", [1, 2]), ("optimizer_options", "pop=3")])
def test_18_calibrate_options_of_the_wrong_type_are_named(observations, option, value):
    import uwcalib

    with pytest.raises(InputError, match=option):
        uwcalib.calibrate(observations, optimizer="zhang" if option != "optimizer_options" else "pso", **{option: value})


def test_18_a_nan_corner_sigma_is_named(observations):
    import uwcalib
    from uwcalib.core.observations import Observations

    sigma = [s.copy() for s in observations.corner_sigma]
    sigma[2][5] = np.nan
    with pytest.raises(InputError, match="corner_sigma.*left03.jpg"):
        Observations(observations.object_points, observations.image_points, observations.image_size,
                     observations.names, corner_sigma=sigma)
    edited = copy.copy(observations)  # edited after it was made: refused where the weights read it
    edited.corner_sigma = sigma
    with pytest.raises(InputError, match="corner_sigma.*left03.jpg"):
        uwcalib.calibrate(edited, optimizer="zhang", weights="detector")


# --- 20. the pixel limit before decoding, for every format OpenCV reads -------------------------------


def _encoded(ext, width=40, height=30):
    import cv2

    image = np.full((height, width, 3), 0.5, np.float32)
    ok, data = cv2.imencode(ext, image if ext in (".hdr", ".pfm") else (image * 255).astype(np.uint8))
    assert ok
    return data.tobytes()


def _radiance_header_only(width, height) -> bytes:
    """The header of a Radiance HDR image (no pixels): what a 25 MB run-length file declares."""
    return f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n".encode()


def test_20_every_format_opencv_reads_has_its_size_read_from_the_header():
    """Pillow's formats and the three it does not read (HDR, PFM, PAM: None before)."""
    from uwcalib.detection.images import image_header_size

    for ext in (".hdr", ".pfm", ".pam", ".png", ".jpg", ".tiff", ".bmp", ".webp", ".ppm", ".jp2", ".sr", ".avif"):
        assert image_header_size(_encoded(ext, 400, 300)) == (400, 300), ext  # JPEG 2000: not smaller


def test_20_an_image_above_the_limit_is_not_decoded_whatever_its_format(tmp_path, monkeypatch):
    import cv2

    from uwcalib.detection.images import read_image

    decoded = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda *a, **k: decoded.append(a) or real(*a, **k))
    (tmp_path / "dive.png").write_bytes(_radiance_header_only(20000, 20000))  # 4.8 GB decoded
    image, _, why = read_image(tmp_path / "dive.png")
    assert image is None and "20000x20000" in why and "limit" in why
    (tmp_path / "noise.png").write_bytes(bytes(range(256)) * 4)  # no header any reader knows
    image, _, why = read_image(tmp_path / "noise.png")
    assert image is None and "header" in why
    assert decoded == []
    monkeypatch.setenv("UWCALIB_MAX_IMAGE_PIXELS", "1000")
    (tmp_path / "small.pfm").write_bytes(_encoded(".pfm"))
    image, _, why = read_image(tmp_path / "small.pfm")
    assert image is None and "40x30" in why and decoded == []
    monkeypatch.delenv("UWCALIB_MAX_IMAGE_PIXELS")
    image, _, why = read_image(tmp_path / "small.pfm")  # under the limit: read
    assert image is not None and image.shape[:2] == (30, 40) and why == ""
