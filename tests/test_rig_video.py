"""``uwcalib rig NAME=VIDEO ...``: a rig's videos paired by time, the clock offset given
(``--offset NAME=SECONDS``, t_first = t_cam + offset) or estimated from the board's rotation
rate, on a rendered pair (``synth --rig --video``: 240x180, 8 fps, 7 s, the right camera's clock
0.35 s = 2.8 frames behind the left's, 100 mm apart); the estimator itself on signals of a known
shift; bad offsets and a video mixed with a folder refused."""

from __future__ import annotations

import re
import json

import numpy as np
import pytest

from uwcalib.cli import main
from uwcalib.core.errors import InputError
from uwcalib.rig.video_sync import RateSignal, estimate_offset, parse_offsets

TRUE_OFFSET, FPS, BASELINE = 0.35, 8.0, 100.0
RENDER = ["--size", "240x180", "--fps", "8", "--duration", "7", "--pattern", "7x5", "--square", "30",
          "--baseline", "100", "--offset", f"right={TRUE_OFFSET}", "--seed", "1", "-q"]


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig-video") / "videos"
    assert main(["synth", "--rig", "--video", str(folder), *RENDER]) == 0
    return folder


def _rig(videos, tmp_path, capsys, *options):
    out = tmp_path / "rig.yaml"
    code = main(["rig", f"left={videos / 'left.mp4'}", f"right={videos / 'right.mp4'}", "--pattern", "7x5",
                 "--square", "30", "--output", str(out), "-q", *options])
    return code, capsys.readouterr(), out


def test_the_render_holds_its_clocks(videos):
    """The rendered right camera's frame i is the board at the left's time i/fps + offset."""
    truth = json.loads((videos / "rig_ground_truth.json").read_text())
    assert truth["offsets_s"] == {"left": 0.0, "right": TRUE_OFFSET}
    assert truth["cameras"]["right"]["folder"] == "right.mp4"
    right = json.loads((videos / "right.json").read_text())
    assert right["offset_s"] == TRUE_OFFSET and len(right["frames"]) == 56


def test_a_given_offset_pairs_the_frames_and_the_rig_finds_its_baseline(videos, tmp_path, capsys):
    """Given the true offset, frames are paired 0.2 frame apart and the baseline is within 3 % of
    the truth. Measured here +1.6 mm of 100; over 8 seeds at this offset rms 2.0 mm, at most 4.7
    (docs/rigs.md "Videos"): 5-13 captures of a 7x5 board in 240x180 frames, paired frames up to
    half a frame apart while the board moves. 3 % is above this render's error and the seeds'
    worst; a wrong pairing (a frame off: 25 ms → 100 ms) moves it by 20 % (seed 7's 20 mm, at
    another offset)."""
    code, out, path = _rig(videos, tmp_path, capsys, "--offset", f"right={TRUE_OFFSET}")
    assert code == 0, out.err
    assert f"right offset +{TRUE_OFFSET:.4f} s (given)" in out.out
    assert "paired with a frame of every camera within half a frame period" in out.out
    line = next(s for s in out.out.splitlines() if "baseline error" in s)
    error = float(line.split("baseline error ")[1].split()[0])
    assert abs(error) < 0.03 * BASELINE, line
    kept = re.search(r"(\d+) captures chosen, (\d+) with the board in every camera", out.out)
    assert kept and 0 < int(kept[2]) <= int(kept[1]), out.out
    assert ("in some cameras only" in out.out) == (int(kept[2]) < int(kept[1]))
    assert path.is_file()


def test_the_offset_is_estimated_from_the_board_motion_with_its_sigma(videos, tmp_path, capsys):
    """Without --offset the offset is estimated within half a frame of the truth, its 1-σ said in
    seconds and frames."""
    code, out, _ = _rig(videos, tmp_path, capsys)
    assert code == 0, out.err
    said = next(s for s in out.out.splitlines() if s.startswith("videos paired by time"))
    estimate = float(said.split("right offset ")[1].split()[0])
    sigma = float(said.split(" ± ")[1].split()[0])
    assert abs(estimate - TRUE_OFFSET) * FPS < 0.5, said
    assert 0 < sigma * FPS < 0.5 and "frames at 8 fps" in said
    assert "clock offset error" in out.out  # scored against rig_ground_truth.json


@pytest.mark.parametrize("offset, said", [("cam9=0.1", "no camera called 'cam9'"), ("right=soon", "not a number"),
                                          ("right=nan", "a finite number"), ("left=0.2", "reference clock"),
                                          ("right", "expected NAME=VALUE")])
def test_a_bad_offset_is_one_line_and_exit_2(videos, tmp_path, capsys, offset, said):
    code, out, path = _rig(videos, tmp_path, capsys, "--offset", offset)
    assert code == 2 and out.err.count("\n") == 1 and said in out.err and "--offset" in out.err, out.err
    assert not path.exists()


def test_a_video_with_an_image_folder_is_refused(videos, tmp_path, capsys):
    """Mixed inputs are not supported: the cameras are paired by time or by name, not both."""
    folder = tmp_path / "images"
    folder.mkdir()
    code = main(["rig", f"left={videos / 'left.mp4'}", f"right={folder}", "--square", "30", "-q",
                 "--output", str(tmp_path / "rig.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "left is a video and right is not" in err
    code = main(["rig", f"left={folder}", f"right={folder}", "--square", "30", "--offset", "right=1", "-q",
                 "--output", str(tmp_path / "rig.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and "only when every camera is a video" in err


def _signal(rates, fps=FPS, start=0.0):
    times = start + (np.arange(len(rates)) + 0.5) / fps
    return RateSignal(times, np.asarray(rates, float), fps, len(rates) / fps)


def _motion(times):
    """A board's rotation rate, °/s: bursts of turning between holds, a tremor on top."""
    bursts = sum(80 * np.exp(-0.5 * ((times - c) / 0.25) ** 2) for c in (1.3, 3.1, 4.0, 6.2, 8.4))
    return bursts + 6 + 3 * np.sin(2 * np.pi * 0.7 * times)


@pytest.mark.parametrize("shift", [0.0, 0.3, -1.37])
def test_the_estimator_finds_a_sub_frame_shift(shift):
    """The camera's clock ``shift`` s behind the reference's (its frame i at reference time i/fps +
    shift): found within 0.1 frame, with noise on the rates, σ below a quarter frame."""
    rng = np.random.default_rng(3)
    t = (np.arange(80) + 0.5) / FPS
    reference = _signal(_motion(t) + rng.normal(0, 2, len(t)))
    camera = _signal(_motion(t + shift) + rng.normal(0, 2, len(t)))
    found = estimate_offset(reference, camera, "right")
    assert abs(found.seconds - shift) * FPS < 0.1 and 0 < found.sigma * FPS < 0.25, found


def test_a_still_board_or_no_overlap_does_not_give_an_offset():
    t = (np.arange(60) + 0.5) / FPS
    still = _signal(np.full(len(t), 1.0) + np.random.default_rng(0).normal(0, 0.3, len(t)))
    with pytest.raises(InputError, match="hardly turns"):
        estimate_offset(_signal(_motion(t)), still, "right")
    with pytest.raises(InputError, match="too few neighbouring frames"):
        estimate_offset(_signal(_motion(t)), _signal(_motion(t[:5])), "right")
    periodic = 40 + 40 * np.sin(2 * np.pi * t / 1.0)  # a board swung at 1 Hz: every second matches alike
    with pytest.raises(InputError, match="match alike"):
        estimate_offset(_signal(periodic), _signal(periodic), "right")


def test_offsets_parsed_from_the_api():
    assert parse_offsets({"right": 0.5}, ["left", "right"]) == {"right": 0.5}
    with pytest.raises(InputError, match="not a number"):
        parse_offsets({"right": True}, ["left", "right"])


def test_an_estimate_near_half_a_frame_is_said_to_risk_the_pairing():
    from uwcalib.rig.video_pairing import _near_half
    from uwcalib.rig.video_sync import Offset

    assert "a frame off" in _near_half(Offset(4.55 / FPS, 0.1 / FPS, FPS, given=False), FPS)
    assert _near_half(Offset(4.2 / FPS, 0.1 / FPS, FPS, given=False), FPS) == ""
    assert _near_half(Offset(4.5 / FPS, fps=FPS), FPS) == ""  # given: the user's


def test_each_frame_is_interpolated_towards_its_neighbour_on_the_first_cameras_clock():
    """The right camera 0.35 s = 2.8 frames behind at 8 fps: the left's frame i is paired with the
    right's frame i - 3, 0.2 frame before the left's time, so the right's corners move 0.2 of the
    way to its frame i - 2; corners found in one frame only are dropped, and a neighbour that lost
    too many of them, or whose corners jumped by a large part of the board, leaves the paired frame
    whole."""
    from types import SimpleNamespace

    from uwcalib.detection.views import ViewDetection
    from uwcalib.rig.video_pairing import interpolate_corners, neighbour_frames
    from uwcalib.rig.video_sync import Offset

    tracks = {name: SimpleNamespace(video=SimpleNamespace(fps=FPS)) for name in ("left", "right")}
    offsets = {"left": Offset(0.0, fps=FPS), "right": Offset(TRUE_OFFSET, fps=FPS)}
    between = neighbour_frames(tracks, offsets, [{"left": 10, "right": 7}, {"right": 30}, {"left": 12, "right": 10}])
    assert set(between) == {("right", 0), ("right", 2)}  # a capture without the left's frame has no time to meet
    assert between[("right", 0)][0] == 8 and between[("right", 0)][1] == pytest.approx(0.2)
    assert between[("right", 2)][0] == 9 and between[("right", 2)][1] == pytest.approx(0.8)  # the time is at 9.2

    ids = np.arange(10)
    here = ViewDetection(np.column_stack([ids * 10.0, ids * 0.0]), ids, "classic", "", 1.0, np.full(10, 0.1))
    there = ViewDetection(here.corners[2:] + [5.0, 2.0], ids[2:], "classic", "", 1.0, np.full(8, 0.3))
    mixed = interpolate_corners(here, there, 0.2)
    np.testing.assert_array_equal(mixed.ids, ids[2:])
    np.testing.assert_allclose(mixed.corners, here.corners[2:] + [1.0, 0.4])
    np.testing.assert_allclose(mixed.sigma, np.hypot(0.8 * 0.1, 0.2 * 0.3))
    few = ViewDetection(here.corners[:3], ids[:3], "classic", "", 1.0, None)
    assert interpolate_corners(here, few, 0.2) is here and interpolate_corners(here, None, 0.2) is here
    # the neighbour found the board numbered from its other end (a rendered pair, seed 6, had one:
    # interpolated through it, its baseline came out 240 mm for 100)
    flipped = ViewDetection(here.corners[::-1].copy(), ids, "classic", "", 1.0, None)
    assert interpolate_corners(here, flipped, 0.2) is here


def test_interpolation_is_asked_for_and_said(videos, tmp_path, capsys):
    code, out, _ = _rig(videos, tmp_path, capsys, "--offset", f"right={TRUE_OFFSET}", "--interpolate")
    assert code == 0 and "corners interpolated to the first camera's frame times" in out.out, out.err
    code, out, _ = _rig(videos, tmp_path, capsys, "--offset", f"right={TRUE_OFFSET}")
    assert code == 0 and "corners interpolated" not in out.out, out.err
