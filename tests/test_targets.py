"""Targets (ChArUco, board files), partial views, --pattern auto, video frame selection."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import uwcalib
from uwcalib.cli import main
from uwcalib.synth.flat import blurred_charuco_view
from uwcalib.core.errors import InputError
from uwcalib.core.targets import Charuco, Chessboard, board_image, load_board, save_board


@pytest.fixture(scope="module")
def charuco_partial(tmp_path_factory):
    """A small clean-water ChArUco set, every view partial (occluded or partly out of frame)."""
    from uwcalib.synth import SynthSpec, synthesize

    folder = tmp_path_factory.mktemp("charuco")
    synthesize(folder, SynthSpec(seed=3, views=8, holdout_views=0, image_size=(960, 540), board="charuco",
                                 water="clear", occlusion=1.0))
    return folder, json.loads((folder / "ground_truth.json").read_text())


@pytest.fixture(scope="module")
def charuco_partial_obs(charuco_partial):
    """The charuco_partial set detected once (its board file), for the tests that read the same
    detection (each detected it anew: 8 ChArUco views, the slowest part of both tests)."""
    folder, _ = charuco_partial
    return uwcalib.detect(folder, board=folder / "board.yaml", quiet=True)


def test_board_file_round_trip(tmp_path):
    for target in (Charuco((10, 7), 30.0, 22.0, "DICT_5X5_100"), Chessboard((9, 6), 25.0)):
        save_board(tmp_path / "b.yaml", target)
        assert load_board(tmp_path / "b.yaml") == target


@pytest.mark.parametrize("text, culprit", [("type: charuco\nsquares: [10, 7]\nsquare: 30\n", "marker"),
                                           ("type: hexagons\n", "hexagons"), ("[1, 2", "not a YAML"),
                                           ("type: charuco\nsquares: [12, 10]\nsquare: 30\nmarker: 22\n"
                                            "dictionary: DICT_4X4_50\n", "DICT_4X4_50")])
def test_bad_board_files_name_the_culprit(tmp_path, text, culprit):
    path = tmp_path / "board.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=culprit):
        load_board(path)


@pytest.mark.parametrize("text, culprit", [
    ("type: chessboard\npattern: [9, 6]\n", "needs 'square'"),  # no silent square of 1.0
    ("type: chessboard\npattern: [9, 6.5]\nsquare: 30\n", "pattern [9, 6.5]"),  # not truncated to 6
    ("type: chessboard\npattern: [9, 6, 2]\nsquare: 30\n", "pattern [9, 6, 2]"),
    ("type: chessboard\npattern: [9, 6]\nsquare: 30\nbogus: 1\n", "unknown key(s) 'bogus'"),
    ("type: chessboard\npattern: [9, 6]\nsquare: 30\nmarker: 22\n", "unknown key(s) 'marker'"),
    ("type: chessboard\npattern: [9, 6]\nsquare: 30\nunit: parsecs\n", "unit 'parsecs'"),
    ("type: chessboard\npattern: [9, 6]\nsquare: true\n", "square True"),
    ("type: charuco\nsquares: [10, 7.5]\nsquare: 30\nmarker: 22\n", "squares [10, 7.5]"),
    ("pattern: [9, 6]\nsquare: 30\n", "needs 'type'"),
])
def test_board_file_nonsense_is_refused_naming_the_key(tmp_path, text, culprit):
    path = tmp_path / "board.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_board(path)
    assert culprit in str(info.value) and str(info.value).startswith(f"--board {path}: ")


def test_board_file_errors_name_the_file_once(tmp_path, capsys):
    path = tmp_path / "neg.yaml"
    path.write_text("type: chessboard\npattern: [9, 6]\nsquare: -30\n")
    assert main(["calibrate", str(tmp_path), "--board", str(path), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count(f"--board {path}") == 1 and "square -30" in err and len(err.strip().splitlines()) == 1


def test_every_board_file_uwcalib_writes_reads_back(tmp_path, capsys):
    from uwcalib.core.targets import board_file_text

    for target in (Charuco((10, 7), 30.0, 22.0, "DICT_5X5_100"), Chessboard((9, 6), 25.0), Chessboard((7, 5), 0.5)):
        for unit in ("mm", "m", "in"):
            (tmp_path / "t.yaml").write_text(board_file_text(target, unit))
            assert load_board(tmp_path / "t.yaml") == target
    (tmp_path / "w.yaml").write_text("type: chessboard\npattern: [9.0, 6]\nsquare: 30\nunit: Millimetres\n")
    assert load_board(tmp_path / "w.yaml") == Chessboard((9, 6), 30.0)  # valid input is still taken
    assert main(["board", "--out", str(tmp_path / "c.png"), "--pattern", "9x6", "--square", "20", "--dpi", "72"]) == 0
    assert load_board(tmp_path / "c.yaml") == Chessboard((9, 6), 20.0)


def test_charuco_corners_are_found_by_id_in_partial_views(charuco_partial, charuco_partial_obs):
    folder, truth = charuco_partial
    obs = charuco_partial_obs
    assert obs.n_views == len(truth["views"])
    views = {v["name"]: v for v in truth["views"]}
    counts = {len(ids) for ids in obs.corner_ids}
    assert max(counts) < 54 and len(counts) > 1  # partial, and of different sizes
    for name, ids, pixels, board in zip(obs.names, obs.corner_ids, obs.image_points, obs.object_points):
        view = views[name]
        np.testing.assert_allclose(board, Charuco((10, 7), 30.0, 22.0).object_points()[ids])
        error = np.linalg.norm(pixels - np.asarray(view["corners"])[ids], axis=1)
        assert np.sqrt(np.mean(error**2)) < 0.15, name  # rms against the exact projections, px
        if view["occluder"] is not None:  # nothing reported under the occluder
            nx, ny, c = view["occluder"]
            assert np.all(board[:, 0] * nx + board[:, 1] * ny < c), name


def test_partial_views_calibrate_to_the_ground_truth(charuco_partial, charuco_partial_obs):
    folder, truth = charuco_partial
    obs = charuco_partial_obs
    res = uwcalib.calibrate(obs, iterations=50, seed=0)
    theta = np.asarray(truth["camera"]["theta"])
    assert abs(res.theta[0] - theta[0]) / theta[0] < 0.005
    assert np.hypot(*(res.theta[2:4] - theta[2:4])) < 2.0
    from uwcalib.outputs.html_report import calibration_report_html

    assert f"{obs.n_points} corners" in calibration_report_html(res, obs)


def test_cli_calibrates_from_the_board_file_synth_wrote(charuco_partial, tmp_path, capsys):
    folder, _ = charuco_partial
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", str(folder), "--board", str(folder / "board.yaml"), "--iterations", "20",
                 "--output", str(out)]) == 0
    assert "fx error" in capsys.readouterr().out and out.is_file()


@pytest.mark.parametrize("args, culprit", [
    (["--board", "charuco", "--squares", "10x7", "--square", "30"], "--marker"),
    (["--board", "charuco", "--squares", "10x7", "--square", "30", "--marker", "22", "--dictionary", "DICT_X"],
     "--dictionary"),
    (["--board", "charuco", "--squares", "10y7", "--square", "30", "--marker", "22"], "--squares"),
    (["--pattern", "9x6"], "--square"),
])
def test_cli_bad_target_options_exit_2(tmp_path, capsys, args, culprit):
    assert main(["calibrate", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert culprit in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_board_command_writes_a_printable_board(tmp_path, capsys):
    import cv2

    out = tmp_path / "board.png"
    assert main(["board", "--out", str(out), "--board", "charuco", "--squares", "10x7", "--square", "30",
                 "--marker", "22", "--dpi", "150", "--paper", "none"]) == 0  # the page is the board
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    target = load_board(tmp_path / "board.yaml")
    # the printed board is found by OpenCV's own detector, every corner
    _, ids, _, _ = cv2.aruco.CharucoDetector(target.opencv_board()).detectBoard(image)
    assert len(ids) == 54
    assert main(["board", "--out", str(tmp_path / "b.txt")]) == 2
    assert "--out" in capsys.readouterr().err


def test_board_image_of_a_chessboard_is_found_by_opencv():
    import cv2

    image = board_image(Chessboard((9, 6), 30.0), 40)
    assert cv2.findChessboardCorners(image, (9, 6))[0]


def test_pattern_auto_on_a_real_set(left_dir):
    # (the four shared sets: benchmarks/bench_targets.py, part c)
    obs = uwcalib.detect(left_dir, "auto", 1.0, quiet=True, detector="classic")
    assert all(len(p) == 54 for p in obs.image_points)


def test_a_wrong_pattern_is_named_with_the_one_the_images_show(left_dir):
    with pytest.raises(InputError, match="9x6"):
        uwcalib.detect(left_dir, (10, 7), 1.0, quiet=True, detector="classic")


def test_video_frame_selection_skips_duplicates_and_saves_frames(charuco_partial, tmp_path):
    import cv2

    from uwcalib.detection.frames import FrameOptions

    folder, truth = charuco_partial
    video = tmp_path / "dive.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (960, 540))
    names = [v["name"] for v in truth["views"]]
    for name in names:
        image = cv2.imread(str(folder / name))
        for _ in range(3):  # a board held still: three near-identical frames
            writer.write(image)
    writer.release()
    saved = tmp_path / "frames"
    obs = uwcalib.detect(video, board=folder / "board.yaml", frames=FrameOptions(max_frames=20), save_frames=saved,
                         quiet=True)
    assert len(obs.report) == 3 * len(names)
    assert 3 <= obs.n_views <= len(names)  # at most one frame per distinct pose
    assert any("near-duplicate" in r.detail for r in obs.report)
    assert sorted(p.name for p in saved.glob("*.png")) == sorted(f"{n}.png" for n in obs.names)
    again = uwcalib.detect(saved, board=saved / "board.yaml", quiet=True)
    assert again.n_views == obs.n_views
    plain = uwcalib.detect(video, board=folder / "board.yaml", frames=FrameOptions(max_frames=4, every=3), quiet=True)
    assert plain.n_views <= 4


def test_a_corrupt_video_is_an_input_error(tmp_path, capsys):
    bad = tmp_path / "dive.mp4"
    bad.write_bytes(b"not a video at all" * 100)
    assert main(["calibrate", str(bad), "--pattern", "9x6", "--square", "30"]) == 2
    err = capsys.readouterr().err
    assert "dive.mp4" in err and "Traceback" not in err


def test_every_partial_view_hides_at_least_a_fifth_of_the_board(charuco_partial):
    _, truth = charuco_partial
    hidden = [1 - len(v["visible"]) / len(v["corners"]) for v in truth["views"]]
    assert min(hidden) >= 0.2, hidden


@pytest.mark.parametrize("args, culprit", [
    (["--fps", "1", "--duration", "0.5"], "gives no frame"),  # was a 0-frame unreadable video, rc 0
    (["--duration", "0"], "--duration 0"), (["--duration", "-2"], "--duration -2"),
    (["--duration", "nan"], "--duration nan"), (["--duration", "inf"], "--duration inf"),
    (["--fps", "0"], "--fps 0"), (["--fps", "-5"], "--fps -5"), (["--fps", "nan"], "--fps nan"),
    (["--fps", "inf"], "--fps inf"), (["--size", "100000x100000"], "--size"), (["--fov", "nan"], "--fov nan"),
])
def test_synth_video_refuses_timing_that_gives_no_video(tmp_path, capsys, args, culprit):
    video = tmp_path / "z.mp4"
    assert main(["synth", "--video", str(video), "--size", "320x180", *args, "-q"]) == 2
    err = capsys.readouterr().err
    assert culprit in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_synth_video_timing_counts_frames():
    from uwcalib.synth.video import check_video_timing

    assert check_video_timing(0.4, 10) == 4 and check_video_timing(1, 1) == 1 and check_video_timing(3600, 240) > 0
    with pytest.raises(InputError, match="gives no frame"):
        check_video_timing(0.4, 1)


@pytest.mark.parametrize("args, culprit", [
    (["--pattern", "200x200", "--square", "1000", "--dpi", "1200", "--paper", "none"], "--dpi"),  # was 656 TiB
    (["--margin", "nan"], "--margin nan"),  # was a ValueError
])
def test_board_command_refuses_what_it_cannot_draw(tmp_path, capsys, args, culprit):
    out = tmp_path / "b.png"
    assert main(["board", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert culprit in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_board_image_is_the_checker_at_any_margin():
    image = board_image(Chessboard((4, 3), 10.0), 8, 0.5)
    assert image.shape == (4 * 8 + 8, 5 * 8 + 8) and image[2, 2] == 255 and image[4, 4] == 0 and image[11, 11] == 0
    assert image[4, 12] == 255 and image[12, 4] == 255 and image[12, 12] == 0 and image[-3, -3] == 255


def test_synth_video_renders_a_moving_board_with_truth_per_frame(tmp_path, capsys):
    import cv2

    video = tmp_path / "dive.mp4"
    assert main(["synth", "--video", str(video), "--duration", "0.4", "--fps", "10", "--size", "320x180", "-q"]) == 0
    truth = json.loads(video.with_suffix(".json").read_text())
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(truth["frames"]) == 4
    assert (tmp_path / "board.yaml").is_file() and not list(tmp_path.glob(".*tmp*"))
    assert main(["synth", "--video", str(tmp_path / "x.gif"), "-q"]) == 2
    assert "--video" in capsys.readouterr().err


def test_choose_skips_blurred_and_duplicate_frames_and_prefers_new_coverage():
    from uwcalib.detection.frames import Screened, choose

    def frame(index, x, y, width=1.5, tilt=(0.0, 0.0)):
        corners = np.array([[x + 20 * i, y + 20 * j] for j in range(3) for i in range(3)], float)
        outline = corners[[0, 2, 8, 6]]
        return Screened(index, corners, outline, width, np.array(tilt))

    frames = [frame(0, 50, 50), frame(1, 51, 50),  # a duplicate of frame 0
              frame(2, 500, 300, width=4.0),  # blurred
              frame(3, 300, 200, tilt=(30.0, 0.0)), frame(4, 52, 51, tilt=(1.0, 0.0)), Screened(5)]
    chosen, why = choose(frames, (640, 360), max_frames=10)
    assert chosen == [0, 3] or chosen == [1, 3]
    assert why[2].startswith("blurred") and why[5] == "no board"
    assert "near-duplicate" in why[4] and "near-duplicate" in why[1 if chosen[0] == 0 else 0]
    assert choose(frames, (640, 360), max_frames=1)[0] in ([0], [1], [3])


def test_choose_skips_frames_where_the_board_moves():
    from uwcalib.detection.frames import Screened, choose

    def frame(index, x):
        corners = np.array([[x + 20 * i, 100 + 20 * j] for j in range(3) for i in range(3)], float)
        return Screened(index, corners, corners[[0, 2, 8, 6]], 1.5, np.zeros(2))

    held = [frame(i, 50 + 0.2 * (i % 2)) for i in range(10)]  # held still (tremor)
    moving = [frame(10 + i, 60 + 15 * i) for i in range(10)]  # swept across: 15 px per frame
    chosen, why = choose(held + moving + [frame(30 + i, 400 + 0.2 * (i % 2)) for i in range(10)], (640, 360), 10)
    assert all(why[f.index].startswith("moving") for f in moving[1:-1])
    assert len(chosen) == 2 and chosen[0] < 10 <= 30 <= chosen[1]


def test_turbid_charuco_markers_are_decoded_on_the_board_lattice():
    from uwcalib.detection.charuco import detector_for, find_charuco

    target = Charuco((10, 7), 30.0, 22.0)
    gray, truth = blurred_charuco_view(target, 36, seed=0)
    assert detector_for(target).detectBoard(gray)[1] is None  # OpenCV decodes no marker here
    corners, ids, detail, sigma = find_charuco(gray, target)
    assert "board decoding" in detail and len(ids) >= 20
    # every corner at its own id's place (a wrong id would be a square, 36 px, or more away)
    assert np.linalg.norm(corners - truth[ids], axis=1).max() < 2.0


@pytest.mark.parametrize("px", [36, 48])
def test_another_board_of_the_same_dictionary_is_not_taken_for_ours(px):
    from uwcalib.detection.charuco import find_charuco

    target = Charuco((10, 7), 30.0, 22.0)
    gray, _ = blurred_charuco_view(target, px, seed=0, ids=np.arange(35, 70))  # markers 35–69: valid codes, not ours
    corners, ids, detail, _ = find_charuco(gray, target)
    assert corners is None and "no sure placement" in detail
    if px == 48:  # its squares are found as a chessboard, and their markers read there fit no placement either
        assert "chessboard under blur" in detail.split("on the squares")[1]
        assert "no sure placement" in detail.split("on the squares")[1]


def test_a_far_turbid_board_is_decoded_on_the_lattice_of_its_squares(tmp_path):
    """Far boards in turbid water (25–29 px squares): not even the markers' outlines are found, so
    decoding on their lattice fails; the board's squares, found as a chessboard under blur, carry
    the lattice instead, and every corner lands at its own id's place."""
    import cv2

    from uwcalib.detection.charuco import decode_markers, find_charuco
    from uwcalib.synth import SynthSpec, synthesize

    synthesize(tmp_path, SynthSpec(seed=1, views=4, holdout_views=0, image_size=(960, 540), board="charuco",
                                   water="turbid"))
    truth = {v["name"]: np.asarray(v["corners"]) for v in json.loads((tmp_path / "ground_truth.json").read_text())["views"]}
    target = Charuco((10, 7), 30.0, 22.0)
    for name in ("view00.png", "view02.png"):
        gray = cv2.imread(str(tmp_path / name), cv2.IMREAD_GRAYSCALE)
        square = np.median(np.linalg.norm(np.diff(truth[name].reshape(6, 9, 2), axis=1), axis=2))
        assert square < 30
        assert decode_markers(gray, target)[0] is None  # the markers' own lattice: nothing sure
        corners, ids, detail, sigma = find_charuco(gray, target)
        assert corners is not None, detail
        assert "board decoding on the squares" in detail and len(ids) >= 30
        # every corner at its own id's place: a wrong id would be a square (≥ 24 px) away; and
        # close to it (the board-model fit: 0.85 px rms on view02 with the X-junction fits alone)
        error = np.linalg.norm(corners - truth[name][ids], axis=1)
        assert error.max() < square / 4 and np.sqrt(np.mean(error**2)) < 0.45


def test_the_board_model_fit_finds_far_blurred_corners():
    """board_model_fit: on a far (24 px squares), blurred, noisy board, corners started 0.6 px rms
    off come within 0.3 px rms of the truth, and their 1-σ is of the size of their error."""
    from uwcalib.detection.charuco import board_model_fit

    target = Charuco((10, 7), 30.0, 22.0)
    gray, truth = blurred_charuco_view(target, 24, seed=0)
    ids = np.arange(54)
    start = truth + np.random.default_rng(1).normal(0, 0.5, truth.shape)
    fitted, sigma = board_model_fit(gray, start, np.c_[ids % 9, ids // 9], target)
    error = np.linalg.norm(fitted - truth, axis=1)
    assert np.isfinite(sigma).all()
    rms = np.sqrt(np.mean(error**2))
    assert rms < 0.3 < np.sqrt(np.mean(np.linalg.norm(start - truth, axis=1) ** 2))
    assert 0.3 < np.median(sigma) / (rms / np.sqrt(2)) < 3


def test_decoded_turbid_renders_have_no_wrong_ids(tmp_path):
    from uwcalib.synth import SynthSpec, synthesize

    synthesize(tmp_path, SynthSpec(seed=0, views=4, holdout_views=0, board="charuco", water="turbid", occlusion=0.3))
    truth = {v["name"]: np.asarray(v["corners"]) for v in json.loads((tmp_path / "ground_truth.json").read_text())["views"]}
    obs = uwcalib.detect(tmp_path, board=tmp_path / "board.yaml", quiet=True)
    assert any("board decoding" in r.detail for r in obs.report if r.status == "found")
    for name, ids, pixels in zip(obs.names, obs.corner_ids, obs.image_points):
        assert np.linalg.norm(pixels - truth[name][ids], axis=1).max() < 2.0, name  # px, against the exact projection


def test_information_selection_chooses_more_information_than_coverage():
    """Kalibr-style selection (frames.information_order): from frames of a known camera — a row of
    fronto-parallel boards and a few tilted ones — the chosen frames' information about the
    intrinsics (log det, at the true camera) exceeds that of the coverage rule's choice."""
    import cv2

    from uwcalib.detection.frames import Screened, choose, frame_information

    obj = Chessboard((9, 6), 20.0).object_points()
    K, dist = np.array([[500.0, 0, 320], [0, 500, 180], [0, 0, 1]]), np.array([-0.2, 0.05, 0, 0, 0])

    def frame(index, degrees, shift):
        rvec = np.deg2rad(np.asarray(degrees, float))
        tvec = np.array([shift[0], shift[1], 450.0]) - cv2.Rodrigues(rvec)[0] @ obj.mean(axis=0)
        px = cv2.projectPoints(obj, rvec, tvec, K, dist)[0].reshape(-1, 2)
        return Screened(index, px, px[[0, 8, 53, 45]], 1.5, np.asarray(degrees[:2], float))

    frontal = [frame(10 * i, (0, 0, 0), (-100 + 20 * i, 0)) for i in range(11)]
    tilted = [frame(200 + 10 * i, r, s) for i, (r, s) in enumerate(
        [((35, 0, 0), (-60, -40)), ((-35, 0, 0), (60, 40)), ((0, 35, 0), (60, -40)), ((0, -35, 0), (-60, 40)),
         ((25, 25, 0), (0, 0))])]
    frames = frontal + tilted
    logdet = {}
    for selection in ("information", "coverage"):
        chosen, why = choose(frames, (640, 360), 5, obj, selection)
        assert len(chosen) == 5 and all(f.index in chosen or f.index in why for f in frames)
        info = frame_information([f for f in frames if f.index in chosen], obj, K, dist).sum(axis=0)
        logdet[selection] = np.linalg.slogdet(info)[1]
    assert logdet["information"] > logdet["coverage"]
    assert choose(frames, (640, 360), 5, None, "information")[0] == choose(frames, (640, 360), 5, obj, "coverage")[0]


def test_calibrating_a_synthetic_video_prints_its_ground_truth_errors(charuco_partial, tmp_path, capsys):
    import cv2

    folder, truth = charuco_partial
    video = tmp_path / "dive.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (960, 540))
    for view in truth["views"]:
        writer.write(cv2.imread(str(folder / view["name"])))
    writer.release()
    # the camera record as synth --video writes it beside the video (here: the stills' camera)
    (tmp_path / "dive.json").write_text(json.dumps({"camera": truth["camera"], "frames": []}))
    outputs = ["--output", str(tmp_path / "calib.yaml")]  # not the default calib.yaml in the working folder
    assert main(["calibrate", str(video), "--board", str(folder / "board.yaml"), "--iterations", "20", *outputs]) == 0
    out = capsys.readouterr().out
    assert "ground truth: fx error %=" in out and "projection diff px=" in out
    assert re.match(r"\d+ of \d+ video frames used", out)  # frames, not images (and what became of the others)
    (tmp_path / "dive.json").write_text("{not json")
    assert main(["calibrate", str(video), "--board", str(folder / "board.yaml"), "--iterations", "20", "-q", *outputs]) == 2
    err = capsys.readouterr().err
    assert "dive.json" in err and "Traceback" not in err


def test_synth_video_with_occlusion_hides_part_of_the_board(tmp_path):
    video = tmp_path / "dive.mp4"
    assert main(["synth", "--video", str(video), "--duration", "0.3", "--fps", "10", "--size", "320x180",
                 "--occlusion", "1", "-q"]) == 0
    frames = json.loads(video.with_suffix(".json").read_text())["frames"]
    # the first hold (≥ 0.5 s) is covered by an occluder: 20–50 % of the corners hidden, none under it
    for frame in frames:
        assert frame["occluder"] is not None and 0.5 <= len(frame["visible"]) / len(frame["corners"]) <= 0.8
        nx, ny, c = frame["occluder"]
        board = Chessboard((9, 6), 30.0).object_points()[frame["visible"]]
        assert np.all(board[:, 0] * nx + board[:, 1] * ny < c)


def test_pattern_auto_on_a_charuco_board_says_to_give_the_board():
    from uwcalib.detection.board_size import find_pattern

    charuco = board_image(Charuco((10, 7), 30.0, 22.0, "DICT_5X5_100"), 60)
    with pytest.raises(InputError, match="ChArUco.*--board") as caught:
        find_pattern([charuco, charuco])
    assert "DICT_5X5" in str(caught.value)
    chessboard = board_image(Chessboard((9, 6), 30.0), 60)
    assert find_pattern([chessboard, chessboard])[0] == (9, 6)  # a chessboard shows no markers


def test_a_videos_report_counts_what_became_of_its_frames():
    from uwcalib.core.observations import ImageRecord
    from uwcalib.detection.frames import frame_counts, is_video_report, label

    report = [ImageRecord(label(0), "found"), ImageRecord(label(5), "skipped", detail="near-duplicate (of frame 0)"),
              ImageRecord(label(9), "skipped", detail="moving (9.1 px/frame > 4.0)"),
              ImageRecord(label(12), "skipped", detail="near-duplicate (of frame 0)")]
    assert is_video_report(report) and not is_video_report([ImageRecord("frame000001.png", "found")])
    assert frame_counts(report) == {"found": 1, "near-duplicate": 2, "moving": 1}
