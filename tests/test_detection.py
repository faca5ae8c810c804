import shutil

import cv2
import numpy as np
import pytest

import uwcalib
from uwcalib.detection import images as detection
from uwcalib.core.errors import InputError


def test_classic_finds_13_of_13_on_left(left_dir):
    obs = uwcalib.detect(left_dir, (9, 6), 1.0, detector="classic", quiet=True)
    assert obs.n_views == 13
    assert all(r.status == "found" for r in obs.report)
    assert obs.image_size == (640, 480) and obs.n_points == 13 * 54


def test_auto_on_underwater_set_agrees_with_classic(underwater_dir):
    auto = uwcalib.detect(underwater_dir, (8, 6), 1.0, detector="auto", quiet=True)
    classic = uwcalib.detect(underwater_dir, (8, 6), 1.0, detector="classic", quiet=True)
    assert len(auto.report) == 25
    assert auto.n_views >= 24
    both = set(auto.names) & set(classic.names)
    assert both
    for name in both:
        a = auto.image_points[auto.names.index(name)]
        c = classic.image_points[classic.names.index(name)]
        assert np.abs(a - c).max() <= 1.0, name


def test_validation_rejects_a_grid_shifted_onto_the_border(underwater_dir):
    """SB's grid on this image sits partly on the board's border (T/L junctions): rejected,
    whereas the classic detection of the same image passes."""
    gray = cv2.imread(str(sorted(underwater_dir.iterdir())[0]), cv2.IMREAD_GRAYSCALE)
    classic = detection._refine(gray, detection._find_classic(gray, (8, 6)), (8, 6))
    assert detection.validate_grid(gray, classic, (8, 6)) == ""
    shifted = classic.reshape(6, 8, 2).copy()
    spacing = shifted[:, 1:] - shifted[:, :-1]
    shifted[:, :] += 0.5 * spacing.mean(axis=(0, 1))  # half a square: edges, not X-junctions
    assert "not X-junctions" in detection.validate_grid(gray, shifted.reshape(-1, 2), (8, 6))


def test_cache_avoids_a_second_detection(left_dir, tmp_path, monkeypatch):
    first = uwcalib.detect(left_dir, (9, 6), 1.0, cache_dir=tmp_path, quiet=True)
    assert len(list(tmp_path.glob("*.npz"))) == 13

    def no_detection(*args, **kwargs):
        raise AssertionError("detected again despite the cache")

    monkeypatch.setattr(detection, "detect_corners", no_detection)
    again = uwcalib.detect(left_dir, (9, 6), 1.0, cache_dir=tmp_path, quiet=True)
    for a, b in zip(first.image_points, again.image_points):
        np.testing.assert_array_equal(a, b)


def test_corrupt_image_is_reported_and_skipped(left_dir, tmp_path, capsys):
    for p in sorted(left_dir.glob("*.jpg"))[:4]:
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    obs = uwcalib.detect(tmp_path, (9, 6), 1.0)
    assert capsys.readouterr().err == ""  # the library is quiet: the report holds it
    assert uwcalib.detect(tmp_path, (9, 6), 1.0, quiet=False).n_views == 4
    err = capsys.readouterr().err
    assert "broken.jpg" in err and "unreadable" in err  # as the command line shows it
    lines = []
    uwcalib.detect(tmp_path, (9, 6), 1.0, progress=lines.append)  # or to a callback, stderr untouched
    assert capsys.readouterr().err == "" and any("broken.jpg" in line and "unreadable" in line for line in lines)
    assert sum(line.startswith("  left") and line.endswith("found (classic)") for line in lines) == 4
    assert obs.n_views == 4
    statuses = {r.name: r.status for r in obs.report}
    assert statuses["broken.jpg"] == "unreadable" and len(statuses) == 5


def test_folder_without_images(tmp_path):
    (tmp_path / "notes.txt").write_text("no pictures here")
    with pytest.raises(InputError, match="no images"):
        uwcalib.detect(tmp_path, (9, 6), 1.0)


def test_missing_folder(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        uwcalib.detect(tmp_path / "absent", (9, 6), 1.0)


def test_pattern_found_in_no_image(tmp_path):
    noise = np.random.default_rng(0).integers(0, 255, (120, 160), dtype=np.uint8)
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"noise{i}.png"), noise)
    with pytest.raises(InputError, match="no 9x6 chessboard found"):
        uwcalib.detect(tmp_path, (9, 6), 1.0, quiet=True)


@pytest.mark.parametrize("text", ["9by6", "0x6", "1x1", "9x", "x6", "9x6x2"])
def test_malformed_pattern(text):
    with pytest.raises(InputError, match="^pattern"):
        detection.parse_pattern(text)


@pytest.mark.parametrize("square", [0, -1, float("nan"), "a"])
def test_bad_square(square):
    with pytest.raises(InputError):
        detection.check_square(square)
