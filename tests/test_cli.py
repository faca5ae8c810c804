import re
import json
import shutil
import subprocess
import sys

import click
import cv2
import numpy as np
import pytest

from uwcalib.cli import main


def run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_calibrate_zhang_end_to_end(left_dir, left_obs, tmp_path, capsys):
    out_path = tmp_path / "calib.yaml"
    code, out, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                          "--output", out_path, "--json", tmp_path / "calib.json"], capsys)
    assert code == 0, err
    assert "left01.jpg: found" in err  # the per-image report
    assert "rms=" in out and "tutorial=" in out
    rms, K, dist, _, _ = cv2.calibrateCamera(
        [p.astype(np.float64) for p in left_obs.object_points],  # float64: sub-pixel corners as detected
        [p.astype(np.float64).reshape(-1, 1, 2) for p in left_obs.image_points], (640, 480), None, None)
    fs = cv2.FileStorage(str(out_path), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), K, rtol=1e-6)
    np.testing.assert_allclose(fs.getNode("distortion_coefficients").mat().ravel(), dist.ravel()[:5], rtol=1e-6)
    assert fs.getNode("rms").real() == pytest.approx(rms, rel=1e-9)
    assert fs.getNode("optimizer").string() == "zhang"
    fs.release()
    assert json.loads((tmp_path / "calib.json").read_text())["optimizer"] == "zhang"
    assert (tmp_path / ".uwcalib-cache").is_dir()  # corners cached beside the output


def test_calibrate_orsma_same_seed_same_file(left_dir, tmp_path, capsys):
    paths = []
    for i in range(2):
        (tmp_path / str(i)).mkdir()
        path = tmp_path / str(i) / "calib.yaml"
        code, out, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "orsma",
                              "--iterations", "60", "--seed", "0", "--output", path], capsys)
        assert code == 0, err
        assert "evaluations" in out and "mean=" in out and "left01.jpg: found" in err  # the detection report
        paths.append(path)
    assert paths[0].read_bytes() == paths[1].read_bytes()


BAD = [
    (["--pattern", "9by6"], "--pattern"),
    (["--pattern", "0x6"], "--pattern"),
    (["--pattern", "1x1"], "--pattern"),
    (["--square", "0"], "--square"),
    (["--square", "-2"], "--square"),
    (["--optimizer", "gwo"], "--optimizer"),
    (["--metric", "max"], "--metric"),
    (["--iterations", "0"], "--iterations"),
    (["--bounds", "wide"], "--bounds"),
]


@pytest.mark.parametrize("extra, culprit", BAD)
def test_bad_options_exit_2_with_one_line(left_dir, tmp_path, capsys, extra, culprit):
    args = ["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
            "--output", tmp_path / "c.yaml", *extra]
    code, out, err = run(args, capsys)
    assert code == 2
    assert culprit in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "c.yaml").exists()


def test_bounds_file_wrong_length_and_inverted(left_dir, tmp_path, capsys):
    for lb, ub, message in [([0] * 8, [1] * 8, "9 values"), ([1] * 9, [0] * 9, "lb >= ub")]:
        bounds = tmp_path / "bounds.json"
        bounds.write_text(json.dumps({"lb": lb, "ub": ub}))
        code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--bounds", bounds,
                            "--iterations", "5", "--output", tmp_path / "c.yaml", "-q"], capsys)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "c.yaml").exists()


def test_output_in_missing_folder(left_dir, tmp_path, capsys):
    code, _, err = run(["calibrate", left_dir, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                        "--output", tmp_path / "nope" / "c.yaml"], capsys)
    assert code == 2 and "nope" in err and len(err.strip().splitlines()) == 1


def test_folder_with_no_images(tmp_path, capsys):
    code, _, err = run(["calibrate", tmp_path, "--pattern", "9x6", "--square", "1",
                        "--output", tmp_path / "c.yaml"], capsys)
    assert code == 2 and str(tmp_path) in err and "no images" in err


def test_no_board_found(tmp_path, capsys):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"grey{i}.png"), np.full((60, 80), 128, np.uint8))
    code, _, err = run(["calibrate", tmp_path, "--pattern", "9x6", "--square", "1", "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    assert code == 2 and "no 9x6 chessboard found" in err.strip().splitlines()[-1]
    assert not (tmp_path / "c.yaml").exists()


def test_fewer_than_three_usable_views(left_dir, tmp_path, capsys):
    for p in sorted(left_dir.glob("*.jpg"))[:2]:
        shutil.copy(p, tmp_path / p.name)
    code, _, err = run(["calibrate", tmp_path, "--pattern", "9x6", "--square", "1", "-q",
                        "--output", tmp_path / "c.yaml"], capsys)
    assert code == 2 and "at least 3" in err
    assert not (tmp_path / "c.yaml").exists()


def test_corrupt_image_warns_and_uses_the_rest(left_dir, tmp_path, capsys):
    for p in sorted(left_dir.glob("*.jpg"))[:5]:
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / "zz_corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    code, out, err = run(["calibrate", tmp_path, "--pattern", "9x6", "--square", "1", "--optimizer", "zhang",
                          "--output", tmp_path / "c.yaml"], capsys)
    assert code == 0 and "zz_corrupt.png" in err and "unreadable" in err
    assert "5/6 images used" in out


def test_console_script_exit_status_without_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "uwcalib.cli", "calibrate", str(tmp_path), "--pattern", "9by6", "--square", "1"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("uwcalib: error: --pattern") and "Traceback" not in proc.stderr


_HEAVY = ("numpy", "numba", "scipy.optimize", "matplotlib")
_LOADED = "import sys; print(' '.join(m for m in {heavy!r} if m in sys.modules))"


def _heavy_modules_after(code: str) -> set[str]:
    """The modules of ``_HEAVY`` a fresh interpreter has loaded after running ``code``."""
    proc = subprocess.run([sys.executable, "-c", code + "\n" + _LOADED.format(heavy=_HEAVY)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return set(proc.stdout.split())


def test_import_uwcalib_loads_no_numba_scipy_optimize_or_matplotlib():
    """``import uwcalib`` stays light (issue 21): the package reads its heavy modules on first use of
    a public name."""
    assert _heavy_modules_after("import uwcalib") == set()
    # the same probe sees them once a public name that needs them is read (it can fail)
    assert {"numba", "scipy.optimize"} <= _heavy_modules_after("import uwcalib\nuwcalib.calibrate")


@pytest.mark.parametrize("argv", [["--help"], ["--version"], []])
def test_help_and_version_load_no_numpy_numba_scipy_or_matplotlib(argv):
    """``uwcalib --help`` / ``--version`` import no command (issue 21: --help took 1.4 s): the group
    lists the commands from its table; a command's module is imported when it runs."""
    code = ("import contextlib, io\nfrom uwcalib.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    main({!r})")
    assert _heavy_modules_after(code.format(argv)) == set()
    # the same probe sees a command's imports once that command is asked for its own help
    assert {"numpy", "numba"} <= _heavy_modules_after(code.format(["calibrate", "--help"]))


def test_the_command_list_matches_the_commands():
    """The summaries ``uwcalib --help`` shows without importing the commands are the start of
    each command's own help, and every command is listed."""
    from uwcalib.cli import _group, cli

    for name, (_, summary) in _group.COMMANDS.items():
        command = cli.get_command(None, name)
        assert command is not None, name
        assert " ".join(command.help.split()).startswith(summary), (name, summary)
    assert set(cli.commands) == set(_group.COMMANDS)


def test_calibrate_help_lists_the_basic_options_first_and_every_option_once(capsys):
    from uwcalib.cli import main
    from uwcalib.cli.calibration import calibrate

    assert main(["calibrate", "--help"]) == 0
    text = capsys.readouterr().out
    sections = [line for line in text.splitlines() if line and not line.startswith(" ") and line.endswith(":")]
    assert sections[0] == "Basic options:" and "Other options:" not in sections  # every option has its section
    basic = text[text.index("Basic options:"):text.index(sections[1])]
    assert all(f"--{name}" in basic for name in ("pattern", "square", "output", "model", "quiet"))
    declared = [line.split("  ")[1] for line in text.split("Basic options:")[1].splitlines() if re.match(r"^  -", line)]
    for option in (o for p in calibrate.params if isinstance(p, click.Option) for o in p.opts if o.startswith("--")):
        found = sum(bool(re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", line)) for line in declared)
        assert found == 1, option  # declared once, in one section


def test_every_command_takes_out_and_output_alike():
    """One rule (issue 25): the file or folder a command writes is --out or --output, everywhere."""
    from uwcalib.cli import cli
    from uwcalib.cli._group import COMMANDS

    ctx = click.Context(cli)
    writing = 0
    for name in COMMANDS:
        command = cli.get_command(ctx, name)
        opts = {o for p in command.params for o in getattr(p, "opts", [])}
        if opts & {"--out", "--output"}:
            assert {"--out", "--output"} <= opts, name
            writing += 1
    assert writing == 9  # calibrate, rig, undistort, convert, report, synth, board, reproduce, live


def test_the_library_names_its_parameters_and_the_command_line_its_options(tmp_path, capsys):
    """An InputError of the library begins with the parameter (``pattern 9by6: ...``); the CLI says
    the same with the option (``--pattern 9by6: ...``), also through a wrapping message."""
    from uwcalib.core.errors import InputError
    from uwcalib.core.targets import parse_pattern

    with pytest.raises(InputError) as caught:
        parse_pattern("9by6")
    assert str(caught.value).startswith("pattern '9by6'") and "--pattern" not in str(caught.value)
    assert caught.value.for_command_line().startswith("--pattern '9by6'")
    wrapped = InputError.within("camera left: ", caught.value)
    assert str(wrapped).startswith("camera left: pattern '9by6'")
    assert wrapped.for_command_line().startswith("camera left: --pattern '9by6'")
    import pickle

    for error in (caught.value, wrapped):  # across worker processes: the option still named
        assert pickle.loads(pickle.dumps(error)).for_command_line() == error.for_command_line()
    (tmp_path / "a.png").write_bytes(b"")
    assert main(["calibrate", str(tmp_path), "--pattern", "9by6", "--square", "1"]) == 2
    assert capsys.readouterr().err.startswith("uwcalib: error: --pattern '9by6'")
    assert main(["synth", "--out", str(tmp_path / "s"), "--occlusion", "0.5", "--views", "3",
                 "--board", "chessboard", "--size", "7x7"]) == 2
    assert "--size" in capsys.readouterr().err


def test_compile_progress_says_a_later_kernel_within_a_second():
    """While numba compiles: the first kernel said at once, a later one after about a second (not
    after the interval between reports: the work before it was silent too), the total at the end."""
    import time

    from numba.core import event

    from uwcalib.models._common import compile_progress

    said = []
    t0 = time.perf_counter()
    with compile_progress(lambda line: said.append((time.perf_counter() - t0, line)), every=2.0):
        event.start_event("numba:compile")
        event.end_event("numba:compile")
        time.sleep(0.5)
        event.start_event("numba:compile")
        time.sleep(1.6)
        event.end_event("numba:compile")
    assert said[0][1].startswith("compiling kernels, once") and said[0][0] < 0.2
    ticks = [t for t, line in said if line.startswith("  compiling kernels:")]
    # the second kernel began at 0.5 s and is said ~1 s into it (before the fix: at 2 s, after its end)
    assert len(ticks) == 1 and 1.3 <= ticks[0] <= 2.1, said
    assert said[-1][1].startswith("compiled 2 kernel(s)")
