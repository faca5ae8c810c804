"""``uwcalib live``: a video of the OpenCV left images (each held 4 frames) played through a
:class:`LiveSession`; the Starlette app in-process; bad sources refused before the server starts."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")  # starlette's TestClient

from uwcalib.cli import main  # noqa: E402
from uwcalib.core.targets import Chessboard  # noqa: E402

HOLD, FPS = 4, 20.0
OPTIONS = {"optimizer": "zhang"}


@pytest.fixture(scope="module")
def video(left_dir, tmp_path_factory):
    """The 13 left images, each held HOLD frames, as an mp4 (52 frames at FPS)."""
    path = tmp_path_factory.mktemp("live") / "left.mp4"
    files = sorted(left_dir.glob("*.jpg"))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (640, 480))
    for file in files:
        image = cv2.imread(str(file))
        for _ in range(HOLD):
            writer.write(image)
    writer.release()
    return path, len(files) * HOLD


@pytest.fixture(scope="module")
def played(video):
    """A session over the whole video, every frame handled (speed None), run to its end."""
    from uwcalib.live.session import LiveSession

    session = LiveSession(video[0], Chessboard((9, 6), 1.0), options=OPTIONS, speed=None).start()
    assert session.wait(120), "the session did not finish the video"
    yield session
    session.stop()


def test_the_session_keeps_frames_and_the_uncertainty_falls(played, video):
    state = played.state()
    frames = state["frames"]
    assert state["errors"] == [] and state["notes"] == [] and state["finished"] and not state["running"]
    assert frames["read"] == video[1] and frames["skipped"] == 0  # speed None: every frame handled
    assert frames["handled"] == frames["kept"] + frames["dropped"] == frames["read"]
    assert sum(state["dropped_reasons"].values()) == frames["dropped"]
    # held frames are near-duplicates of the kept one; the first frame of a hold jumped from the last
    assert state["dropped_reasons"].get("near-duplicate", 0) >= video[1] // 2
    assert state["dropped_reasons"].get("moving", 0) >= 5
    assert 8 <= frames["kept"] <= 13 and all(k["reason"].startswith("kept: sharp") for k in state["kept"])
    history = state["history"]
    assert history[0]["kept"] >= 3 and history[-1]["kept"] == frames["kept"]
    assert history[-1]["median_px"] < 0.7 * history[0]["median_px"]
    assert history[-1]["worst_cell_px"] < history[0]["worst_cell_px"]
    uncertainty = state["uncertainty"]
    assert uncertainty["worst_cell_px"] == history[-1]["worst_cell_px"]
    assert uncertainty["worst_cell_px"] == max(max(v for v in row if v is not None) for row in uncertainty["cells_px"])
    assert state["progress"] == pytest.approx(min(1.0, state["target_px"] / uncertainty["worst_cell_px"]))
    assert state["calibration"]["views"] == frames["kept"] and state["calibration"]["rms_px"] < 0.5
    empty = {tuple(c) for c in state["coverage"]["empty_cells"]}
    assert state["suggestion"]["region"] in state["cue"]
    assert ("is empty" in state["cue"]) == (tuple(state["suggestion"]["cell"]) in empty)


def test_a_fast_playback_skips_frames_rather_than_stall(video):
    from uwcalib.live.session import LiveSession

    session = LiveSession(video[0], Chessboard((9, 6), 1.0), options=OPTIONS, speed=50.0).start()
    try:
        with session._lock:  # the reader at 1000 frames/s: done long before the detector could handle them all
            assert session._lock.wait_for(lambda: session._flags["detect_done"], 60)
        frames = session.state()["frames"]
    finally:
        session.stop()
    assert frames["read"] == video[1] and frames["skipped"] > 0
    assert frames["handled"] + frames["skipped"] == frames["read"]


def test_the_page_state_frame_and_calibrate_now(played, tmp_path, left_dir):
    from starlette.testclient import TestClient

    import uwcalib
    from uwcalib.live.server import make_app

    client = TestClient(make_app(played, tmp_path))
    page = client.get("/")
    assert page.status_code == 200 and "calibrate now" in page.text and "state.json" in page.text
    state = client.get("/state.json").json()
    assert state["frames"] == played.state()["frames"]
    frame = client.get("/frame.jpg")
    assert frame.headers["content-type"] == "image/jpeg"
    picture = cv2.imdecode(np.frombuffer(frame.content, np.uint8), cv2.IMREAD_COLOR)
    assert picture.shape == (480, 640, 3)
    first = state["kept"][0]
    assert client.get(first["thumb"]).content[:2] == b"\xff\xd8" and client.get("/thumb/99999.jpg").status_code == 404

    written = client.post("/calibrate")
    assert written.status_code == 200, written.text
    answer = written.json()
    folder = tmp_path / "calibration-001"
    assert answer["folder"] == str(folder) and answer["ok"] and answer["verdict"] == "ok"
    assert {p.name for p in folder.iterdir()} >= {"calibration.yaml", "report.html", "frames"}
    pngs = sorted(p.stem for p in (folder / "frames").glob("*.png"))
    assert pngs == sorted(k["name"] for k in state["kept"])
    csv_lines = (folder / "frames" / "frames.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + state["frames"]["handled"]
    # the written calibration is the offline one of the same frames with the same options
    offline = uwcalib.calibrate(uwcalib.detect(folder / "frames", (9, 6), 1.0, quiet=True), **OPTIONS)
    loaded = uwcalib.load(folder / "calibration.yaml")
    np.testing.assert_allclose(loaded.params, offline.camera.params, rtol=1e-9)
    assert answer["parameters"] == dict(zip(offline.param_names, map(float, offline.camera.params)))
    # a second click: the next folder, the first untouched
    before = (folder / "calibration.yaml").read_bytes()
    again = client.post("/calibrate", json={"report": False}).json()
    assert again["folder"] == str(tmp_path / "calibration-002") and not (tmp_path / "calibration-002" / "report.html").exists()
    assert (folder / "calibration.yaml").read_bytes() == before


def test_a_failed_quick_step_is_a_note_until_it_works_again(played):
    from uwcalib.core.errors import InputError

    def fails():
        raise InputError("3 views all parallel")

    assert played._attempt("quick calibration", fails) is None
    assert played.state()["notes"] == ["quick calibration failed: 3 views all parallel"]
    assert played._attempt("quick calibration", lambda: 1) == 1 and played.state()["notes"] == []


def test_calibrate_now_refuses_a_folder_with_files(played, tmp_path):
    from uwcalib.core.errors import InputError

    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        played.calibrate_now(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


@pytest.mark.parametrize("source, expected", [
    ("missing.mp4", "missing.mp4: no such file"),
    ("notes.txt", "notes.txt: not a readable video"),
    ("9", "camera 9: cannot be opened"),
    ("rtsp://127.0.0.1:9/none", "rtsp://127.0.0.1:9/none: OpenCV's FFmpeg backend cannot open the stream"),
])
def test_a_bad_source_is_one_line_and_exit_2(source, expected, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("not a video\n")
    code = main(["live", source, "--pattern", "9x6", "--square", "25"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [f"uwcalib: error: {expected}" + err.strip().split(expected, 1)[1]]


def test_an_address_in_use_is_one_line_and_exit_2(video, capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["live", str(video[0]), "--pattern", "9x6", "--square", "25", "--port", str(port)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.startswith(f"uwcalib: error: --port {port}: cannot listen on 127.0.0.1:{port}") and err.count("\n") == 1


@pytest.fixture
def served(played, tmp_path):
    """The app of the played session served by uvicorn on a free port of 127.0.0.1, in a thread."""
    import socket
    import threading
    import time

    import uvicorn

    from uwcalib.live.server import make_app

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(make_app(played, tmp_path, report=False), host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started
    yield f"http://127.0.0.1:{port}/", tmp_path
    server.should_exit = True
    thread.join(10)


def _browser():
    """Headless Chromium driven by Selenium (Debian's chromium and chromium-driver), or a skip
    saying what is missing."""
    import shutil

    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the test extra has it)")
    chromium, driver = shutil.which("chromium") or shutil.which("chromium-browser"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.skip("no chromium and chromedriver on PATH (Debian: apt-get install chromium chromium-driver)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(argument)
    return webdriver.Chrome(options=options, service=Service(driver))


def test_the_page_in_a_real_browser(served, played):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    url, out = served
    browser = _browser()
    try:
        browser.get(url)
        wait = WebDriverWait(browser, 20)
        state = played.state()
        # the stream shown (a decoded JPEG), the kept frames' thumbnails, the numbers and the cue
        wait.until(lambda b: b.execute_script("const i = document.getElementById('live'); "
                                              "return i.complete && i.naturalWidth") == 640)
        wait.until(lambda b: len(b.find_elements(By.CSS_SELECTOR, "#kept img")) == state["frames"]["kept"])
        assert browser.find_element(By.ID, "kept-count").text == str(state["frames"]["kept"])
        cells = browser.execute_script("return [...document.querySelectorAll('#cells td')].map(t => t.textContent)")
        assert len(cells) == 24 and sum(text.endswith("*") for text in cells) == len(state["coverage"]["empty_cells"])
        assert browser.find_element(By.ID, "cue").text == state["cue"]
        worst = float(browser.find_element(By.ID, "worst").text.split(" ")[0])
        assert worst == pytest.approx(state["uncertainty"]["worst_cell_px"], rel=1e-2)
        browser.find_element(By.ID, "calibrate").click()
        wait.until(lambda b: "verdict" in b.find_element(By.ID, "result").text)
        assert "wrote" in browser.find_element(By.ID, "result").text
    finally:
        browser.quit()
    assert (out / "calibration-001" / "calibration.yaml").is_file()


def test_the_cue_says_where_how_far_and_which_tilt():
    from uwcalib.live.guidance import cue

    def advice(cell, region, distance, tilt, empty):
        return {"suggestions": [{"cell": cell, "region": region, "distance": distance, "tilt": tilt}],
                "empty_cells": empty, "typical": 100.0}

    assert cue(advice((0, 3), "bottom-left", 70.0, "+35° about y", [(0, 3)]), 5, None) == \
        "the bottom-left of the image is empty: move the board there, closer, tilt the board about the vertical axis (+35°)"
    assert cue(advice((5, 0), "top-right", 150.0, "facing the camera", []), 5, None) == \
        "move the board towards the top-right, farther"
    assert cue(advice((2, 1), "centre", 100.0, "-35° about x", []), 5, None) == \
        "move the board towards the centre, tilt the board about the horizontal axis (-35°)"
    assert cue(None, 1, "moving (5.0 px/frame > 2.0)") == "hold the board still (2 more frame(s) before the first calibration)"
    assert cue(None, 0, None).startswith("show the whole board")


def test_without_starlette_the_command_says_what_to_install(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "uvicorn" else real(name, *a))
    code = main(["live", "0", "--pattern", "9x6", "--square", "25"])
    assert code == 2
    assert capsys.readouterr().err == "uwcalib: error: uwcalib live needs uvicorn: pip install 'uwcalib[live]'\n"
