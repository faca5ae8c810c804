"""A board on a sheet of paper: the page to print at 100 %, with a scale bar to check the print.

:func:`board_page` puts the board (:func:`uwcalib.core.targets.board_image`, its quiet zone
included) on an A4 or Letter page, portrait or landscape (the one with more room for it), inside
printer margins of :data:`PRINTER_MARGIN` mm. Below the quiet zone it draws a scale bar of a round
length (:data:`SCALE_BARS`, the longest that fits) with ticks and its length written beside it, and
the board's description in small text. The board and the strip below it are centred together on
the page. A board that does not fit raises :class:`BoardTooLarge`, which carries the largest
square that would fit. Without a paper the page is the board alone.

The page is never larger than the paper (its pixels are the paper's size at the resolution,
rounded down), so a printer has nothing to shrink; :func:`page_bytes` writes the resolution into
the PNG or PDF, so either prints at its true size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .targets import Target, board_image, board_image_size, check_margin

MM_PER_INCH = 25.4
#: the white border every printer needs, mm each side (the page's content stays inside it)
PRINTER_MARGIN = 10.0
#: the scale bar's possible lengths, mm: the longest whose row fits the page's width
SCALE_BARS = (100.0, 50.0, 20.0, 10.0)
ORIENTATIONS = ("portrait", "landscape")

# the strip below the board's quiet zone, mm
_GAP = 3.0  # from the quiet zone to the top of the bar's ticks
_TICK = 4.0  # the end and middle ticks, the bar included (the row's height)
_MINOR_TICK = 2.5
_BAR = 1.0  # the bar's thickness
_TICK_WIDTH = 0.3
_LABEL = 3.0  # the label's font size
_LABEL_GAP = 3.0  # from the bar's end to its label
_ROW_GAP = 1.5  # from the bar to the description
_NOTE = 2.5  # the description's font size
_NOTE_ROW = 1.25  # the description's row, in font sizes
#: the strip's height, mm: what a board needs below its quiet zone
STRIP = _GAP + _TICK + _ROW_GAP + _NOTE * _NOTE_ROW


@dataclass(frozen=True)
class Paper:
    """A sheet of paper, ``width`` x ``height`` mm upright."""

    name: str
    width: float
    height: float

    def oriented(self, orientation: str) -> tuple[float, float]:
        """(width, height) mm of the sheet turned to ``orientation`` (portrait or landscape)."""
        short, long = sorted((self.width, self.height))
        return (short, long) if orientation == "portrait" else (long, short)

    def describe(self) -> str:
        return f"{self.name} ({max(self.width, self.height):g} x {min(self.width, self.height):g} mm)"


PAPERS = {"a4": Paper("A4", 210.0, 297.0), "letter": Paper("Letter", 215.9, 279.4)}


def paper_named(name: str | None) -> Paper | None:
    """The paper of a name (``a4``, ``letter``); ``None`` or ``"none"``: no paper (the page is the board)."""
    if name is None or str(name).lower() == "none":
        return None
    try:
        return PAPERS[str(name).lower()]
    except KeyError:
        raise InputError(f"paper {name!r}: choose {', '.join(PAPERS)} or none") from None


def mm_to_px(mm: float, dpi: float) -> float:
    return mm / MM_PER_INCH * dpi


def square_pixels(square_mm: float, dpi: float) -> int:
    """The pixels of a square of ``square_mm`` printed at ``dpi``."""
    return int(round(mm_to_px(square_mm, dpi)))


def _px(mm: float, dpi: float) -> int:
    return max(1, int(round(mm_to_px(mm, dpi))))


def _strip_px(dpi: float) -> int:
    return sum(_px(mm, dpi) for mm in (_GAP, _TICK, _ROW_GAP, _NOTE * _NOTE_ROW))


class BoardTooLarge(InputError):
    """A board whose quiet zone and scale bar do not fit inside the paper's printer margins;
    ``largest_square`` (mm, whole, 0 when none) is the largest square of its size that fits."""

    def __init__(self, target: Target, paper: Paper, size_mm: tuple[float, float], largest_square: int):
        self.target, self.paper, self.size_mm, self.largest_square = target, paper, size_mm, largest_square
        fix = (f"a square of {largest_square} or smaller fits" if largest_square else "no square of 1 or more fits")
        super().__init__(f"the {target.describe()} board is {size_mm[0]:.0f} x {size_mm[1]:.0f} mm with its quiet zone, "
                         f"larger than {paper.describe()} less {PRINTER_MARGIN:g} mm margins and the scale bar; {fix}")


@dataclass(frozen=True)
class Page:
    """A page to print: ``image`` (uint8 gray) at ``dpi``; on a ``paper`` (``orientation``, the scale
    bar of ``scale_bar`` mm) or, without one, the board alone."""

    image: np.ndarray
    dpi: float
    square_px: int
    paper: Paper | None = None
    orientation: str | None = None
    scale_bar: float | None = None

    @property
    def size_mm(self) -> tuple[float, float]:
        height, width = self.image.shape
        return width / self.dpi * MM_PER_INCH, height / self.dpi * MM_PER_INCH

    @property
    def square_mm(self) -> float:
        """The printed square: its pixels at the resolution."""
        return self.square_px / self.dpi * MM_PER_INCH

    def describe(self) -> str:
        size = f"{self.size_mm[0]:.0f} x {self.size_mm[1]:.0f} mm"
        if self.paper is None:
            return f"{size}, the board alone, no scale bar"
        return f"{self.paper.name} {self.orientation} ({size}), scale bar {self.scale_bar:g} mm"


def _frame(paper: Paper, orientation: str, dpi: float) -> tuple[int, int, int]:
    """(width, height, margin) px of the page: never larger than the paper, the margin never smaller."""
    width, height = paper.oriented(orientation)
    return (int(math.floor(mm_to_px(width, dpi) + 1e-9)), int(math.floor(mm_to_px(height, dpi) + 1e-9)),
            int(math.ceil(mm_to_px(PRINTER_MARGIN, dpi) - 1e-9)))


def _room(squares, square_px: int, margin: float, frame, dpi: float) -> float:
    """How many times over the board and its strip fit inside the frame's margins (below 1: they do not)."""
    board_w, board_h = board_image_size(squares, square_px, margin)
    page_w, page_h, edge = frame
    return min((page_w - 2 * edge) / board_w, (page_h - 2 * edge) / (board_h + _strip_px(dpi)))


def largest_square(squares: tuple[int, int], margin: float, paper: Paper, dpi: float) -> int:
    """The largest whole-mm square of a board of ``squares`` (cols, rows) and a quiet zone of
    ``margin`` squares that fits on ``paper`` at ``dpi`` with its scale bar (0 when none does)."""
    cols, rows = squares
    room = [(w - 2 * PRINTER_MARGIN, h - 2 * PRINTER_MARGIN - STRIP) for w, h in map(paper.oriented, ORIENTATIONS)]
    square = math.floor(max(min(w / (cols + 2 * margin), h / (rows + 2 * margin)) for w, h in room))
    while square >= 1 and all(_room(squares, square_pixels(square, dpi), margin, _frame(paper, o, exact), exact) < 1
                              for exact in [exact_resolution(square, dpi)] for o in ORIENTATIONS):
        square -= 1  # the pixels' rounding took the last millimetre
    return max(square, 0)


def exact_resolution(square_mm: float, dpi: float) -> float:
    """The resolution (dots per inch) at which the whole pixels of a square of ``square_mm`` at
    ``dpi`` print exactly ``square_mm`` wide (236 px per 20 mm: 299.72 dpi, not 300, whose
    19.98 mm squares would bias every length measured with the board by 0.1 %)."""
    return square_pixels(square_mm, dpi) * MM_PER_INCH / square_mm


def board_page(target: Target, paper: Paper | None, dpi: int, margin_squares: float = 0.5) -> Page:
    """The page that prints ``target`` at its true size at ``dpi``: on ``paper`` (centred, the
    orientation with more room, a scale bar below) or, with ``paper`` ``None``, the board alone.
    A board too large for the paper raises :class:`BoardTooLarge` before anything is drawn."""
    margin = check_margin(margin_squares)
    square_px = square_pixels(target.square, dpi)
    dpi = exact_resolution(target.square, dpi)  # the file's: the printed square is the board file's
    if paper is None:
        return Page(board_image(target, square_px, margin), dpi, square_px)
    rooms = {o: _room(target.squares, square_px, margin, _frame(paper, o, dpi), dpi) for o in ORIENTATIONS}
    orientation = max(ORIENTATIONS, key=rooms.get)  # portrait on a tie
    if rooms[orientation] < 1:
        size = tuple(v / dpi * MM_PER_INCH for v in board_image_size(target.squares, square_px, margin))
        raise BoardTooLarge(target, paper, size, largest_square(target.squares, margin, paper, dpi))
    frame = _frame(paper, orientation, dpi)
    image, bar = _draw_page(board_image(target, square_px, margin), frame, dpi,
                            f"{target.describe()}; square {target.square:g} mm; {paper.name} {orientation}, "
                            f"{dpi:.2f} dpi; uwcalib board")
    return Page(image, dpi, square_px, paper, orientation, bar)


def _font(size_mm: float, dpi: float):
    from PIL import ImageFont

    return ImageFont.load_default(size=_px(size_mm, dpi))


def _scale_bar(width_px: int, dpi: float, font) -> tuple[float, str]:
    """The longest scale bar whose row (bar, gap, label) fits ``width_px``, and its label."""
    for length in SCALE_BARS:
        label = f"{length:g} mm: measure this bar to check the print is at 100 %"
        if _px(length, dpi) + _px(_LABEL_GAP, dpi) + font.getlength(label) <= width_px:
            return length, label
    raise InputError(f"the page is {width_px / dpi * MM_PER_INCH:.0f} mm wide inside its margins: too narrow for "
                     f"a {SCALE_BARS[-1]:g} mm scale bar and its label")


def _draw_page(board: np.ndarray, frame, dpi: float, note: str) -> tuple[np.ndarray, float]:
    """The page: ``board`` centred with the strip below it (the scale bar, its label, ``note``),
    and the scale bar's length."""
    page_w, page_h, edge = frame
    page = np.full((page_h, page_w), 255, np.uint8)
    board_h, board_w = board.shape
    top, left = (page_h - board_h - _strip_px(dpi)) // 2, (page_w - board_w) // 2
    page[top:top + board_h, left:left + board_w] = board
    strip_top = top + board_h + _px(_GAP, dpi)
    length = _draw_strip(page[strip_top:top + board_h + _strip_px(dpi)], page_w - 2 * edge, dpi, note)
    return page, length


def _draw_strip(strip: np.ndarray, room_px: int, dpi: float, note: str) -> float:
    """The scale bar and its label (a row centred in ``strip``), ``note`` below; the bar's length."""
    from PIL import Image, ImageDraw

    label_font, note_font = _font(_LABEL, dpi), _font(_NOTE, dpi)
    length, label = _scale_bar(room_px, dpi, label_font)
    bar_px, gap_px, row_h = _px(length, dpi), _px(_LABEL_GAP, dpi), _px(_TICK, dpi)
    x0 = (strip.shape[1] - bar_px - gap_px - int(math.ceil(label_font.getlength(label)))) // 2
    _draw_bar(strip, x0, row_h, bar_px, dpi)
    image = Image.fromarray(strip)  # the text drawn on the strip alone: no copy of the page
    draw = ImageDraw.Draw(image)
    _text(draw, (x0 + bar_px + gap_px, row_h / 2), label, label_font)
    while note_font.getlength(note) > room_px and getattr(note_font, "size", 0) > 6:  # a long board file name
        note_font = note_font.font_variant(size=note_font.size - 1)
    note_mid = row_h + _px(_ROW_GAP, dpi) + _px(_NOTE * _NOTE_ROW, dpi) / 2
    _text(draw, ((strip.shape[1] - note_font.getlength(note)) / 2, note_mid), note, note_font)
    strip[:] = np.asarray(image)
    return length


def _draw_bar(page: np.ndarray, x0: int, bottom: int, length_px: int, dpi: float) -> None:
    """The bar, ``length_px`` long from ``x0`` (its ends' outer edges), its bottom at ``bottom``, with
    ten divisions: end and middle ticks at the row's height, the others shorter."""
    thick, tick_w = _px(_BAR, dpi), _px(_TICK_WIDTH, dpi)
    page[bottom - thick:bottom, x0:x0 + length_px] = 0
    for k in range(11):
        x = min(max(x0 + int(round(k * length_px / 10)) - tick_w // 2, x0), x0 + length_px - tick_w)
        height = _px(_TICK if k in (0, 5, 10) else _MINOR_TICK, dpi)
        page[bottom - height:bottom, x:x + tick_w] = 0


def _text(draw, left_middle: tuple[float, float], text: str, font) -> None:
    """``text`` drawn black, its left end at ``left_middle``'s x, its ink centred on its y."""
    _, top, _, bottom = font.getbbox(text)
    draw.text((left_middle[0], left_middle[1] - (top + bottom) / 2), text, font=font, fill=0)


def page_bytes(page: Page, kind: str) -> bytes:
    """The page encoded as ``png`` or ``pdf``, its resolution in the file (so it prints at its size)."""
    from io import BytesIO

    from PIL import Image, PngImagePlugin

    buffer = BytesIO()
    image = Image.fromarray(page.image)
    if kind == "pdf":
        image.save(buffer, format="PDF", resolution=float(page.dpi), creator="uwcalib")
    elif kind == "png":
        info = PngImagePlugin.PngInfo()
        info.add_text("Software", "uwcalib")  # safety.replaceable: a re-run may replace it
        image.save(buffer, format="PNG", dpi=(page.dpi, page.dpi), pnginfo=info)
    else:
        raise InputError(f"page format {kind!r}: png or pdf")
    return buffer.getvalue()
