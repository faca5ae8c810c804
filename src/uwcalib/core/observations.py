"""What a calibration is fitted to: board points and their detected pixels, per view."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class ImageRecord:
    """One input image and what detection made of it.

    status: ``"found"``, ``"not found"``, ``"unreadable"`` or ``"wrong size"``.
    method: how the corners were found (``"classic"``, ``"classic+clahe"``, ``"sb"``, …), or ``""``.
    """

    name: str
    status: str
    method: str = ""
    detail: str = ""
    #: cv2.estimateChessboardSharpness: the average edge width in px (lower is sharper; OpenCV
    #: suggests < 3 px for calibration); NaN where the board was not found
    sharpness: float = float("nan")
    #: (cols, rows): the board in this image has more inner corners than the pattern (detection's
    #: check; the verdict reads it), else None. ``detail`` says it in words for the report.
    larger_board: tuple[int, int] | None = None

    def as_dict(self) -> dict:
        record = {"name": self.name, "status": self.status, "method": self.method, "detail": self.detail,
                  "sharpness": self.sharpness}
        if self.larger_board is not None:
            record["larger_board"] = f"{self.larger_board[0]}x{self.larger_board[1]}"
        return record

    @classmethod
    def from_dict(cls, record: dict) -> "ImageRecord":
        """The record of :meth:`as_dict` (a calibration file's ``detection`` entry). A file
        written before ``larger_board`` existed says it only in ``detail``: read from there."""
        larger = record.get("larger_board")
        detail = str(record.get("detail", "") or "")
        if larger is None and LARGER_BOARD_MARKER in detail:
            larger = detail.split(LARGER_BOARD_MARKER, 1)[1].split()[0].rstrip(";,")
        size = None
        if larger is not None:
            try:
                size = tuple(int(v) for v in str(larger).lower().split("x"))
            except ValueError:
                size = None
            size = size if size is not None and len(size) == 2 else None
        try:
            sharpness = float(record.get("sharpness"))
        except (TypeError, ValueError):
            sharpness = float("nan")
        return cls(str(record.get("name", "")), str(record.get("status", "")), str(record.get("method", "") or ""),
                   detail, sharpness, size)


def image_size_of(value, name: str = "image_size") -> tuple[int, int]:
    """``(width, height)`` in whole pixels, each 1 to 10**6, or :class:`InputError` naming ``name``
    (a string, a fraction of a pixel or a boolean is refused, not converted)."""
    try:
        width, height = value
    except (TypeError, ValueError):
        raise InputError(f"{name} {value!r}: give (width, height) in pixels") from None
    for v in (width, height):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer, float, np.floating)) or \
                not np.isfinite(v) or v != int(v) or not 1 <= v <= 10**6:
            raise InputError(f"{name} {value!r}: give (width, height) in whole pixels, 1 to 10**6 each")
    return int(width), int(height)


@dataclass
class Observations:
    """Board corners seen in several views.

    object_points: list of (N_v, 3) arrays — corner positions in the board frame (Z = 0), in the
                   unit of the square size.
    image_points:  list of (N_v, 2) arrays — the same corners detected in the image, pixels
                   (OpenCV convention: origin at the centre of the top-left pixel).
    image_size:    (width, height) in pixels.
    names:         one label per view (the image file name when detected from files).
    report:        one :class:`ImageRecord` per input image, including those not used.
    corner_sigma:  optional, list of (N_v,) arrays — each detected corner's 1-σ position
                   uncertainty in px, per axis (x and y alike), from the detector's model fit
                   (:func:`uwcalib.corners.refine_corners`): the standard error of the fitted
                   corner given the image noise, blur, contrast and support around it. Use
                   ``1 / sigma²`` as a least-squares weight. Empty when unknown.
    corner_ids:    optional, list of (N_v,) int arrays — each corner's id on the target (its row
                   in the target's ``object_points()``; a view of a ChArUco board or an occluded
                   board has only some). Empty when unknown.
    """

    object_points: list[np.ndarray]
    image_points: list[np.ndarray]
    image_size: tuple[int, int]
    names: list[str] = field(default_factory=list)
    report: list[ImageRecord] = field(default_factory=list)
    corner_sigma: list[np.ndarray] = field(default_factory=list)
    corner_ids: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name, columns in (("object_points", 3), ("image_points", 2)):
            try:
                setattr(self, name, [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, columns)
                                     for p in getattr(self, name)])
            except (TypeError, ValueError) as exc:
                raise InputError(f"{name}: expected a list of (N, {columns}) arrays, one per view ({exc})") from None
        if len(self.object_points) != len(self.image_points):
            raise InputError(
                f"object_points has {len(self.object_points)} views but image_points has {len(self.image_points)}"
            )
        for i, (obj, img) in enumerate(zip(self.object_points, self.image_points)):
            if not (np.isfinite(obj).all() and np.isfinite(img).all()):
                raise InputError(f"view {i}: board or image points that are not finite numbers (NaN or inf)")
            if obj.shape[0] != img.shape[0]:
                raise InputError(f"view {i}: {obj.shape[0]} object points but {img.shape[0]} image points")
        self.image_size = image_size_of(self.image_size)
        if self.corner_sigma and any(s is None for s in self.corner_sigma):
            self.corner_sigma = []  # unknown for some view (e.g. an old cache entry): unknown for all
        self.corner_sigma = [np.ascontiguousarray(s, dtype=np.float64).reshape(-1) for s in self.corner_sigma]
        if self.corner_sigma:
            if len(self.corner_sigma) != len(self.image_points):
                raise InputError(f"corner_sigma has {len(self.corner_sigma)} views but image_points has "
                                 f"{len(self.image_points)}")
            for i, (sig, img) in enumerate(zip(self.corner_sigma, self.image_points)):
                if sig.shape[0] != img.shape[0]:
                    raise InputError(f"view {i}: {sig.shape[0]} corner sigmas but {img.shape[0]} image points")
        self.corner_ids = [np.asarray(i, dtype=np.int64).reshape(-1) for i in self.corner_ids]
        if self.corner_ids and [len(i) for i in self.corner_ids] != [len(p) for p in self.image_points]:
            raise InputError("corner_ids: one id per image point, per view")
        if not self.names:
            self.names = [f"view{i:03d}" for i in range(len(self.object_points))]
        if len(self.names) != len(self.object_points):
            raise InputError(f"{len(self.names)} names for {len(self.object_points)} views")
        self.check_corner_sigma()

    def check_corner_sigma(self) -> None:
        """Every corner's σ a finite number ≥ 0 px (a NaN one made the weighted fit's residuals NaN)."""
        for name, sigma in zip(self.names, self.corner_sigma):
            bad = np.flatnonzero(~(np.isfinite(sigma) & (np.asarray(sigma) >= 0)))
            if bad.size:
                raise InputError(f"corner_sigma of view {name}: corner {bad[0]} is {float(sigma[bad[0]])}, not a finite "
                                 "number of px ≥ 0")

    def __repr__(self) -> str:  # the default would print every corner (60 KB for 13 views)
        sigma = ", with each corner's sigma" if self.corner_sigma else ""
        return (f"Observations({self.n_views} views, {self.n_points} corners, image {self.image_size[0]}x"
                f"{self.image_size[1]}{sigma})")

    @property
    def n_views(self) -> int:
        return len(self.object_points)

    @property
    def n_points(self) -> int:
        return int(sum(p.shape[0] for p in self.image_points))

    def subset(self, views) -> "Observations":
        """The observations of the given view indices only (report kept as is)."""
        views = list(views)
        return Observations(
            [self.object_points[i] for i in views],
            [self.image_points[i] for i in views],
            self.image_size,
            [self.names[i] for i in views],
            list(self.report),
            [self.corner_sigma[i] for i in views] if self.corner_sigma else [],
            [self.corner_ids[i] for i in views] if self.corner_ids else [],
        )

    def require_views(self, minimum: int = 3) -> None:
        if self.n_views < minimum:
            raise InputError(
                f"only {self.n_views} usable view(s); calibration needs at least {minimum}"
            )


#: ImageRecord.detail marker written by detection when a larger board was found
LARGER_BOARD_MARKER = "larger board: "
