"""``uwcalib board`` on paper: the page is the paper's size, a board too large for it is refused
with the square that fits, the printed board is found at its size, the scale bar is as long as it says."""

from __future__ import annotations

import re

import numpy as np
import pytest

import uwcalib
from uwcalib.cli import main
from uwcalib.core.page import MM_PER_INCH, PAPERS, PRINTER_MARGIN, Paper, board_page, largest_square
from uwcalib.core.targets import Charuco, Chessboard, load_board

DPI = 100  # small pages, fast tests


def _png(path):
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("L")), image.info["dpi"]


def _pdf_page_mm(path) -> tuple[float, float]:
    """The PDF's MediaBox, mm."""
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", path.read_bytes())
    return tuple(float(v) / 72 * MM_PER_INCH for v in box.groups())


def _runs(row: np.ndarray) -> list[int]:
    """The lengths of the dark runs along one row of pixels."""
    dark = np.concatenate([[False], row < 128, [False]])
    edges = np.flatnonzero(dark[1:] != dark[:-1])
    return list(edges[1::2] - edges[::2])


def _longest_dark_run(image: np.ndarray) -> int:
    return max(max(_runs(row), default=0) for row in image)


@pytest.mark.parametrize("paper", ["a4", "letter"])
def test_the_page_is_the_paper_at_the_dpi_png_and_pdf(tmp_path, capsys, paper):
    width, height = PAPERS[paper].height, PAPERS[paper].width  # the default board lies landscape
    assert main(["board", "--out", str(tmp_path / "b.png"), "--paper", paper, "--dpi", str(DPI)]) == 0
    line = capsys.readouterr().out
    assert f"{PAPERS[paper].name} landscape" in line and "scale bar 100 mm" in line and "20 squares" in line
    image, dpi = _png(tmp_path / "b.png")
    # the file's resolution: the 79 px of a 20 mm square at about DPI, exactly 20 mm (PNG keeps px per metre)
    assert dpi == pytest.approx((79 / 20 * MM_PER_INCH,) * 2, abs=0.01) and abs(dpi[0] - DPI) < 1
    page_mm = np.array(image.shape[::-1]) / dpi[0] * MM_PER_INCH
    pixel = MM_PER_INCH / dpi[0]
    assert np.all(page_mm <= [width, height]) and np.all(page_mm > np.array([width, height]) - pixel), page_mm
    assert main(["board", "--out", str(tmp_path / "b.pdf"), "--paper", paper, "--dpi", str(DPI)]) == 0
    pdf_mm = np.array(_pdf_page_mm(tmp_path / "b.pdf"))
    assert np.allclose(pdf_mm, page_mm, atol=1e-3), (pdf_mm, page_mm)  # resolution = dpi: the same page


@pytest.mark.parametrize("paper, name", [("a4", "A4"), ("letter", "Letter")])
def test_a_board_too_large_for_the_paper_is_refused_with_the_square_that_fits(tmp_path, capsys, paper, name):
    charuco = ["--board", "charuco", "--squares", "10x7", "--dpi", str(DPI), "--paper", paper]
    out = tmp_path / "b.png"
    assert main(["board", "--out", str(out), *charuco, "--square", "30", "--marker", "22"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "--squares 10x7 --square 30" in err and "330 x 240 mm" in err and name in err and "--paper none" in err
    fits = int(re.search(r"use --square (\d+) --marker (\d+) or smaller", err).group(1))
    assert list(tmp_path.iterdir()) == []
    # the square it names fits, one millimetre more does not
    assert main(["board", "--out", str(out), *charuco, "--square", str(fits), "--marker", "15"]) == 0
    assert main(["board", "--out", str(tmp_path / "c.png"), *charuco, "--square", str(fits + 1), "--marker",
                 "15"]) == 2
    capsys.readouterr()
    assert main(["board", "--out", str(tmp_path / "d.png"), "--pattern", "30x30", "--square", "10", "--paper", paper]) == 2
    assert "--pattern 30x30 --square 10: the board is 320 x 320 mm" in capsys.readouterr().err


def test_largest_square_is_the_room_inside_the_margins():
    # 10x7 squares and a half-square quiet zone on A4 landscape: 8 squares tall in 190 mm less the strip
    assert largest_square((10, 7), 0.5, PAPERS["a4"], 300) == 22
    assert largest_square((100, 100), 0.5, PAPERS["a4"], 300) == 1
    assert largest_square((200, 200), 0.5, PAPERS["a4"], 300) == 0
    assert largest_square((10, 7), 0.5, PAPERS["a4"], 300) >= 20  # the default board fits both papers
    assert largest_square((10, 7), 0.5, PAPERS["letter"], 300) >= 20


@pytest.mark.parametrize("board", ["chessboard", "charuco"])
def test_the_printed_board_is_detected_at_its_printed_size(tmp_path, capsys, board):
    out = tmp_path / "board.png"
    args = [] if board == "chessboard" else ["--board", "charuco", "--squares", "10x7", "--marker", "15"]
    assert main(["board", "--out", str(out), "--dpi", str(DPI), *args]) == 0
    target = load_board(tmp_path / "board.yaml")
    obs = uwcalib.detect([out], board=target, quiet=True)
    assert obs.n_views == 1 and len(obs.image_points[0]) == 54
    # the squares' pixels: the corners' spacing along a row, the square at the dpi rounded to a pixel
    corners = np.asarray(obs.image_points[0]).reshape(-1, 2)
    square_px = round(20 / MM_PER_INCH * DPI)
    assert square_px == 79
    assert np.median(np.diff(corners[:9, 0])) == pytest.approx(square_px, abs=0.1)


def _dark_row_groups(image: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) of each band of rows holding dark pixels, top to bottom."""
    dark = np.concatenate([[False], (image < 128).any(axis=1), [False]])
    edges = np.flatnonzero(dark[1:] != dark[:-1])
    return list(zip(edges[::2], edges[1::2]))


@pytest.mark.parametrize("paper", ["a4", "letter"])
def test_the_scale_bar_is_as_long_as_it_says_below_the_quiet_zone(tmp_path, capsys, paper):
    out = tmp_path / "b.png"
    assert main(["board", "--out", str(out), "--dpi", str(DPI), "--paper", paper]) == 0
    assert "scale bar 100 mm" in capsys.readouterr().out
    image, dpi = _png(out)
    bar = _longest_dark_run(image)  # no square is as long
    assert abs(bar - 100 / MM_PER_INCH * dpi[0]) <= 0.5 and bar == 395  # 100 mm at the file's resolution
    board, ticks = _dark_row_groups(image)[:2]
    quiet_zone = round(0.5 * 79)
    assert ticks[0] - board[1] >= quiet_zone  # the strip begins beyond the quiet zone
    assert _longest_dark_run(image[ticks[0]:ticks[1]]) == bar  # the bar is in that band
    margin = PRINTER_MARGIN / MM_PER_INCH * dpi[0]
    rows, cols = np.nonzero(image < 128)
    assert rows.min() >= margin and cols.min() >= margin  # everything inside the printer margins
    assert image.shape[0] - rows.max() > margin and image.shape[1] - cols.max() > margin


def test_a_shorter_scale_bar_where_the_longer_one_does_not_fit():
    narrow = Paper("narrow", 160.0, 230.0)  # 140 mm inside portrait margins: no room for 100 mm and the label
    page = board_page(Chessboard((3, 8), 10.0), narrow, DPI)
    assert page.orientation == "portrait" and page.scale_bar == 50
    assert _longest_dark_run(page.image) == round(50 / MM_PER_INCH * page.dpi)
    assert page.square_mm == pytest.approx(10.0, abs=1e-12)  # the printed square is the board's
    wide = board_page(Charuco((5, 3), 10.0, 7.0), narrow, DPI)
    assert wide.orientation == "landscape" and wide.scale_bar == 100


def test_no_paper_is_the_board_alone(tmp_path, capsys):
    out = tmp_path / "b.png"
    assert main(["board", "--out", str(out), "--dpi", str(DPI), "--paper", "none"]) == 0
    assert "the board alone, no scale bar" in capsys.readouterr().out
    image, _ = _png(out)
    assert image.shape == (7 * 79 + 2 * 40, 10 * 79 + 2 * 40)  # 10x7 squares and half a square around
