"""Calibration targets: what the board is, as data.

Two kinds, both planar, both described by their inner corners in the board frame (Z = 0, the unit
of the square size, the first inner corner at the origin, x along a row, y down the columns):

- :class:`Chessboard` — ``pattern`` (cols, rows) inner corners; every corner must be seen
  (OpenCV's chessboard detectors find the whole grid or nothing);
- :class:`Charuco` — a chessboard of ``squares`` (cols, rows) squares whose white squares carry
  ArUco markers (``dictionary``, side ``marker``): every inner corner has an id (row-major, as
  OpenCV numbers them), so a view may show any part of the board.

A board file (``board.yaml``, written by ``synth`` and :func:`save_board`) describes either::

    type: charuco            # or chessboard
    squares: [10, 7]         # chessboard: pattern: [9, 6] (inner corners)
    square: 30.0
    marker: 22.0
    dictionary: DICT_5X5_100
    unit: mm

:func:`board_image` draws a target for printing (``uwcalib board --out board.png|pdf``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence
from pathlib import Path

import numpy as np

from .errors import InputError

#: OpenCV's predefined ArUco dictionaries accepted by ``--dictionary``
DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000", "DICT_5X5_50", "DICT_5X5_100",
                "DICT_5X5_250", "DICT_5X5_1000", "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
                "DICT_7X7_50", "DICT_7X7_100", "DICT_7X7_250", "DICT_7X7_1000", "DICT_ARUCO_ORIGINAL",
                "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11")
#: inner corners per side: OpenCV's detectors need more than 2; more than 200 is no real board
MIN_PATTERN_SIDE, MAX_PATTERN_SIDE = 3, 200


#: a board file larger than this is not a board file
MAX_BOARD_FILE_BYTES = 64 * 1024


def _positive(value, name: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name} {value!r} is not a number")
    return check_square(value, name)


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """Inner-corner positions in the board frame, (cols*rows, 3), row by row as OpenCV orders them."""
    cols, rows = pattern
    grid = np.zeros((rows * cols, 3))
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return grid


@dataclass(frozen=True)
class Chessboard:
    """A chessboard of ``pattern`` = (cols, rows) inner corners, squares of side ``square``."""

    pattern: tuple[int, int]
    square: float = 1.0
    kind = "chessboard"

    @property
    def inner_corners(self) -> tuple[int, int]:
        """(cols, rows) of inner corners."""
        return self.pattern

    @property
    def squares(self) -> tuple[int, int]:
        return self.pattern[0] + 1, self.pattern[1] + 1

    def object_points(self) -> np.ndarray:
        """Every inner corner in the board frame, (cols·rows, 3), row by row (OpenCV's order)."""
        return board_points(self.pattern, self.square)

    def describe(self) -> str:
        return f"{self.pattern[0]}x{self.pattern[1]} chessboard, {self.square:g} squares"

    def as_dict(self) -> dict:
        return {"type": "chessboard", "pattern": list(self.pattern), "square": self.square}


@dataclass(frozen=True)
class Charuco:
    """A ChArUco board: ``squares`` = (cols, rows) squares of side ``square``, ArUco markers of side
    ``marker`` from ``dictionary`` in its white squares (OpenCV's layout, ``cv2.aruco.CharucoBoard``)."""

    squares: tuple[int, int]
    square: float
    marker: float
    dictionary: str = "DICT_5X5_100"
    kind = "charuco"

    def __post_init__(self) -> None:
        cols, rows = self.squares
        if cols < 3 or rows < 3 or cols > 100 or rows > 100:
            raise InputError(f"squares {cols}x{rows}: a ChArUco board needs 3 to 100 squares per side", param="squares")
        if self.dictionary not in DICTIONARIES:
            raise InputError(f"dictionary {self.dictionary!r}: choose one of {', '.join(DICTIONARIES)}",
                             param="dictionary")
        if not self.marker < self.square:
            raise InputError(f"marker {self.marker:g}: must be smaller than the square ({self.square:g})",
                             param="marker")
        capacity = int(self.aruco_dictionary().bytesList.shape[0])
        if self.n_markers > capacity:
            raise InputError(f"dictionary {self.dictionary}: {capacity} markers, the {cols}x{rows} board needs "
                             f"{self.n_markers}", param="dictionary")

    def aruco_dictionary(self):
        import cv2

        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    @property
    def inner_corners(self) -> tuple[int, int]:
        return self.squares[0] - 1, self.squares[1] - 1

    @property
    def n_markers(self) -> int:
        return (self.squares[0] * self.squares[1]) // 2

    def object_points(self) -> np.ndarray:
        """Every inner corner in the board frame, (cols·rows, 3), indexed by ChArUco corner id."""
        return board_points(self.inner_corners, self.square)

    def opencv_board(self):
        """The ``cv2.aruco.CharucoBoard`` (its own frame: the board's outer corner at the origin)."""
        import cv2

        return cv2.aruco.CharucoBoard(tuple(int(v) for v in self.squares), float(self.square), float(self.marker),
                                      self.aruco_dictionary())

    def describe(self) -> str:
        return (f"{self.squares[0]}x{self.squares[1]} ChArUco, {self.square:g} squares, {self.marker:g} markers, "
                f"{self.dictionary}")

    def as_dict(self) -> dict:
        return {"type": "charuco", "squares": list(self.squares), "square": self.square, "marker": self.marker,
                "dictionary": self.dictionary}


Target = Chessboard | Charuco


def parse_size(text, option: str) -> tuple[int, int]:
    """``"10x7"`` → (10, 7); ``option`` names the culprit in the error."""
    try:
        cols, rows = (int(p) for p in str(text).lower().split("x"))
    except ValueError:
        raise InputError(f"{option} {text!r}: expected COLSxROWS, e.g. 10x7") from None
    return cols, rows


#: the keys a board file may hold, by type (``unit`` is recorded, not used: lengths are in it)
BOARD_KEYS = {"chessboard": ("type", "pattern", "square", "unit"),
              "charuco": ("type", "squares", "square", "marker", "dictionary", "unit")}
#: the length units a board file may name
UNITS = ("mm", "cm", "m", "um", "µm", "in", "inch", "inches", "ft", "millimetre", "millimetres", "millimeter",
         "millimeters", "centimetre", "centimetres", "centimeter", "centimeters", "metre", "metres", "meter", "meters")


def _whole_pair(value, key: str) -> tuple[int, int]:
    """``[cols, rows]`` of whole numbers (an integral float such as 6.0 allowed, 6.5 not)."""
    ok = isinstance(value, (list, tuple)) and len(value) == 2
    if ok:
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not float(v).is_integer():
                ok = False
    if not ok:
        raise InputError(f"{key} {value!r}: expected [cols, rows], two whole numbers")
    return int(value[0]), int(value[1])


def target_from_dict(data: dict, where: str = "board") -> Target:
    """A target from its description (a board file's content): every key checked, none missing,
    none unknown; the errors name ``where`` and the key."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a mapping with a 'type' (chessboard or charuco)")
    kind = data.get("type")
    if "type" not in data:
        raise InputError(f"{where}: needs 'type' (chessboard or charuco)")
    if not isinstance(kind, str) or kind not in BOARD_KEYS:
        raise InputError(f"{where}: type {kind!r}: choose chessboard or charuco")
    allowed = BOARD_KEYS[kind]
    unknown = [str(k) for k in data if k not in allowed]
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(repr(k) for k in unknown)} for a {kind} board "
                         f"(the keys: {', '.join(allowed)})")
    missing = [k for k in allowed if k not in ("unit", "dictionary") and k not in data]
    if missing:
        raise InputError(f"{where}: a {kind} board needs {', '.join(repr(k) for k in missing)}")
    if "unit" in data and (not isinstance(data["unit"], str) or data["unit"].strip().lower() not in UNITS):
        raise InputError(f"{where}: unit {data['unit']!r}: a length unit such as mm, cm, m or in")
    quoted = [k for k in ("square", "marker") if isinstance(data.get(k), str)]
    if quoted:  # a quoted "30": a length is a number
        raise InputError(f"{where}: {quoted[0]} {data[quoted[0]]!r} is text, not a number")
    try:
        if kind == "chessboard":
            return Chessboard(check_pattern(_whole_pair(data["pattern"], "pattern")), _positive(data["square"], "square"))
        dictionary = data.get("dictionary", "DICT_5X5_100")
        if not isinstance(dictionary, str):
            raise InputError(f"dictionary {dictionary!r}: choose one of {', '.join(DICTIONARIES)}")
        return Charuco(_whole_pair(data["squares"], "squares"), _positive(data["square"], "square"),
                       _positive(data["marker"], "marker"), dictionary)
    except InputError as exc:
        raise InputError.within(f"{where}: ", exc) from None
    except (TypeError, ValueError):
        raise InputError(f"{where}: malformed {kind} board description") from None


def load_board(path) -> Target:
    """The target described by a board file (YAML or JSON)."""
    from .files import plain_yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"board {path}: no such file" if not path.exists() else f"board {path}: not a regular file",
                         param="board")
    if path.stat().st_size > MAX_BOARD_FILE_BYTES:
        raise InputError(f"board {path}: larger than {MAX_BOARD_FILE_BYTES} bytes, not a board file", param="board")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"board {path}: not a YAML board file", param="board") from None
    return target_from_dict(plain_yaml(text, f"--board {path}", "a YAML board file"), f"--board {path}")


def board_file_text(target: Target, unit: str = "mm") -> str:
    import yaml

    return "# uwcalib board file (uwcalib calibrate ... --board THIS_FILE)\n" + yaml.safe_dump(
        {**target.as_dict(), "unit": unit}, sort_keys=False)


def save_board(path, target: Target, unit: str = "mm") -> None:
    """Write the board file of ``target`` (whole or not at all)."""
    from .files import atomic_write

    atomic_write(Path(path), board_file_text(target, unit))


def make_target(board: str | None, *, pattern=None, square=None, squares=None, marker=None,
                dictionary: str | None = None) -> Target:
    """The target of the command-line options: ``board`` ``None``/``"chessboard"`` (``pattern``,
    ``square``), ``"charuco"`` (``squares``, ``square``, ``marker``, ``dictionary``) or a board file."""
    if board in (None, "chessboard"):
        if pattern is None:
            raise InputError("pattern is needed for a chessboard (e.g. --pattern 9x6, or --pattern auto)",
                             param="pattern")
        return Chessboard(parse_pattern(pattern) if isinstance(pattern, str) else tuple(pattern),
                          _positive(1.0 if square is None else square, "--square"))
    if board == "charuco":
        missing = [name for name, value in (("--squares", squares), ("--square", square), ("--marker", marker))
                   if value is None]
        if missing:
            raise InputError(f"board charuco needs {', '.join(missing)} (e.g. --squares 10x7 --square 30 --marker 22)",
                             param="board")
        return Charuco(parse_size(squares, "--squares") if isinstance(squares, str) else tuple(squares),
                       _positive(square, "--square"), _positive(marker, "--marker"), dictionary or "DICT_5X5_100")
    return load_board(board)


#: the largest board image drawn (a 400 Mpx gray image is 400 MB), each side at most (OpenCV's
#: images and PNG's encoders are limited to 2^31 bytes a row, PIL's PDF likewise)
MAX_BOARD_PIXELS = 400_000_000
MAX_BOARD_SIDE = 100_000
#: the widest quiet zone, squares
MAX_MARGIN_SQUARES = 5.0


def check_margin(margin_squares) -> float:
    """The quiet zone, in squares: a number from 0 to :data:`MAX_MARGIN_SQUARES`."""
    try:
        margin = float(margin_squares)
    except (TypeError, ValueError):
        raise InputError(f"margin {margin_squares!r}: a number of squares", param="margin") from None
    if not 0.0 <= margin <= MAX_MARGIN_SQUARES:  # NaN too
        raise InputError(f"margin {margin_squares}: 0 to {MAX_MARGIN_SQUARES:g} squares", param="margin")
    return margin


def board_image_size(squares: tuple[int, int], px_per_square: int, margin_squares: float) -> tuple[int, int]:
    """(width, height) in pixels of :func:`board_image`'s drawing: the squares and the quiet zone."""
    pad = int(round(margin_squares * px_per_square))
    return squares[0] * px_per_square + 2 * pad, squares[1] * px_per_square + 2 * pad


def board_image(target: Target, px_per_square: int = 100, margin_squares: float = 0.5) -> np.ndarray:
    """The target drawn for printing, uint8 gray (H, W): ``px_per_square`` pixels per square, a
    white quiet zone of ``margin_squares`` squares around it."""
    import cv2

    px = int(px_per_square)
    if px < 1:
        raise InputError(f"dpi: {px_per_square} px per square, at least 1", param="dpi")
    margin = check_margin(margin_squares)
    cols, rows = target.squares
    pad = int(round(margin * px))
    width, height = board_image_size(target.squares, px, margin)
    if width * height > MAX_BOARD_PIXELS or max(width, height) > MAX_BOARD_SIDE:
        raise InputError(f"dpi: the {target.describe()} board is {width}x{height} px at {px} px per square, above "
                         f"{MAX_BOARD_PIXELS / 1e6:.0f} Mpx (or {MAX_BOARD_SIDE} px a side); lower --dpi or --square",
                         param="dpi")
    if isinstance(target, Charuco):
        inner = target.opencv_board().generateImage((cols * px, rows * px), marginSize=0, borderBits=1)
    else:  # the checker of the squares, enlarged: no pixel-sized index arrays
        cells = np.where((np.add.outer(np.arange(rows), np.arange(cols)) % 2) == 0, 0, 255).astype(np.uint8)
        inner = np.repeat(np.repeat(cells, px, axis=0), px, axis=1)
    return cv2.copyMakeBorder(inner, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def parse_pattern(text: str) -> tuple[int, int]:
    """``"9x6"`` → ``(9, 6)`` inner corners (cols, rows); both at least 2 and not both 2."""
    parts = str(text).lower().split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise InputError(f"pattern {text!r}: expected COLSxROWS inner corners, e.g. 9x6", param="pattern") from None
    if cols < MIN_PATTERN_SIDE or rows < MIN_PATTERN_SIDE:
        raise InputError(f"pattern {text!r}: OpenCV needs at least {MIN_PATTERN_SIDE}x{MIN_PATTERN_SIDE} inner corners",
                         param="pattern")
    if cols > MAX_PATTERN_SIDE or rows > MAX_PATTERN_SIDE:
        raise InputError(f"pattern {text!r}: at most {MAX_PATTERN_SIDE} inner corners per side", param="pattern")
    return cols, rows


def check_pattern(pattern: Sequence[int]) -> tuple[int, int]:
    try:
        cols, rows = pattern
        if any(isinstance(v, (bool, np.bool_, str)) or v != int(v) for v in (cols, rows)):
            raise ValueError  # 9.5 or "9": not a count of corners (int() would truncate or parse it)
        cols, rows = int(cols), int(rows)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"pattern {pattern!r}: expected (cols, rows) whole numbers of inner corners") from None
    if not (MIN_PATTERN_SIDE <= cols <= MAX_PATTERN_SIDE and MIN_PATTERN_SIDE <= rows <= MAX_PATTERN_SIDE):
        raise InputError(f"pattern {cols}x{rows}: between {MIN_PATTERN_SIDE} and {MAX_PATTERN_SIDE} inner corners per side")
    return cols, rows


def check_square(square: float, name: str = "square size") -> float:
    try:
        if isinstance(square, (str, bytes, bool, np.bool_)):
            raise TypeError  # a number, not its text (the command line parses its own)
        value = float(square)
    except (TypeError, ValueError):
        raise InputError(f"{name} {square!r} is not a number") from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} {square:g}: must be a positive number")
    if value < MIN_SQUARE:  # 1e-300: OpenCV's homographies underflow and its calibration fails
        raise InputError(f"{name} {square:g}: at least {MIN_SQUARE:g} (the unit of translations: use mm or m)")
    return value


#: the smallest square side accepted (in any unit: 1e-6 m is a micrometre)
MIN_SQUARE = 1e-6
