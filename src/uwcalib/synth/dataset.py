"""``synth``: a folder of rendered calibration images with exact ground truth.

Writes ``view00.png …`` (the calibration views), ``holdout/holdout00.png …`` (extra views of the
same camera, for held-out scoring) and ``ground_truth.json``: the camera (its model and ``theta`` in
the model's order — the paper's for opencv5 —, K, dist in OpenCV order, image size), the board, the water and port, every view's pose and the
exact projections of its inner corners. Everything derives from one integer seed
(``numpy.random.SeedSequence``): the same seed gives byte-identical files.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.version import __version__
from ..core.files import atomic_write, ensure_folder
from ..core.safety import check_writable_folder
from ..models.paper import theta_to_opencv
from ..models import Camera, get_model
from ..detection.images import board_points, reporter
from ..core.errors import InputError
from ..core.targets import save_board
from .rays import FlatPort, camera_rays, housed
from .render import render_radiance
from .scene import project_points, sample_poses
from .water import WATER, Water, finish, illumination_field
from ..calib.scoring import GROUND_TRUTH, HOLDOUT_DIR, load_ground_truth  # moved; still importable from here

#: the default camera: 1280x720, ~65° horizontal field of view, moderate barrel distortion
DEFAULT_THETA = np.array([1000.0, 1002.0, 646.5, 356.0, -0.28, 0.09, -0.01, 0.0012, -0.0008])
DEFAULT_SIZE = (1280, 720)
SUPERSAMPLE = 5


@dataclass(frozen=True)
class SynthSpec:
    """What to render. square and margin in mm (the water model needs metres: 1 unit = 1 mm)."""

    seed: int = 0
    views: int = 14
    holdout_views: int = 6
    image_size: tuple[int, int] = DEFAULT_SIZE
    pattern: tuple[int, int] = (9, 6)
    square: float = 30.0
    margin: float | None = None  # default: one square
    water: str = "clear"
    port: FlatPort | None = None
    camera_matrix: np.ndarray | None = None
    dist_coeffs: np.ndarray | None = None
    #: the lens model, and (fisheye models) the horizontal field of view to give it, degrees;
    #: or a whole camera (``params`` in the model's order)
    model: str = "opencv5"
    fov: float | None = None
    params: tuple | None = None
    #: the target: "chessboard" or "charuco" (``pattern`` + 1 squares per side, markers of side
    #: ``marker``, default 22/30 of the square, from ``dictionary``)
    board: str = "chessboard"
    marker: float | None = None
    dictionary: str = "DICT_5X5_100"
    #: the fraction of views in which part of the board is hidden (20–50 % of its corners):
    #: alternately covered by an occluder and pushed partly out of the frame
    occlusion: float = 0.0

    @property
    def board_margin(self) -> float:
        """The white margin around the squares: ``margin``, or one square."""
        return self.square if self.margin is None else self.margin

    @property
    def target(self):
        """The :mod:`uwcalib.targets` target rendered."""
        from ..core.targets import Charuco, Chessboard

        if self.board == "charuco":
            marker = self.square * 22.0 / 30.0 if self.marker is None else self.marker
            return Charuco((self.pattern[0] + 1, self.pattern[1] + 1), self.square, marker, self.dictionary)
        if self.board != "chessboard":
            raise InputError(f"board {self.board!r}: choose chessboard or charuco", param="board")
        return Chessboard(self.pattern, self.square)


#: the distortion of the default fisheye cameras (kb4: monotone to beyond 100° off axis; ds)
DEFAULT_KB4 = (0.02, -0.01, 0.003, -0.0005)
DEFAULT_DS = (0.6, 0.6)


#: the largest image ``synth`` renders: each side, and in all (8K UHD, 7680x4320)
MAX_SIDE = 16384
MAX_PIXELS = 7680 * 4320
#: the memory the rendering's ray buffers may take at most, bytes (a fraction of the machine's
#: memory where it is known, and never more than this)
MAX_RAY_BYTES = 8 * 1024**3


#: mm: the squares a rendered board may have (a 1 m square is a board of metres; beyond it, and
#: below 0.1 mm, the scene's distances leave the water model and the renderer's range)
MIN_SQUARE_MM, MAX_SQUARE_MM = 0.1, 1000.0


def check_render_size(spec: SynthSpec, supersample: int) -> None:
    """:class:`InputError` naming ``size`` (or ``square``) unless the image can be rendered: 64 to
    :data:`MAX_SIDE` px a side, at most :data:`MAX_PIXELS`, and its ray buffers (``supersample``²
    rays a pixel: directions, validity, origins behind a port) within memory."""
    width, height = spec.image_size
    text = f"size {width}x{height}"
    if min(width, height) < 64:
        raise InputError(f"{text}: at least 64x64", param="size")
    if max(width, height) > MAX_SIDE or width * height > MAX_PIXELS:
        raise InputError(f"{text}: at most {MAX_SIDE} px a side and {MAX_PIXELS / 1e6:.1f} Mpx in all (8K is 7680x4320)",
                         param="size")
    if not MIN_SQUARE_MM <= spec.square <= MAX_SQUARE_MM:  # also NaN
        raise InputError(f"square {spec.square:g}: a rendered board's square is {MIN_SQUARE_MM:g} to "
                         f"{MAX_SQUARE_MM:g} mm (the scene, its water and its distances are in mm)", param="square")
    per_ray = 13 + (12 if spec.port is not None else 0)
    needed = width * height * supersample * supersample * per_ray + width * height * 24 * 2
    limit = MAX_RAY_BYTES
    try:
        limit = min(limit, int(0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")))
    except (AttributeError, ValueError, OSError):
        pass
    if needed > limit:
        raise InputError(f"{text}: rendering it needs ~{needed / 1024**3:.1f} GiB, above the {limit / 1024**3:.1f} GiB "
                         "allowed here; give a smaller size", param="size")


def check_fov(fov) -> float | None:
    """``--fov`` as a number of degrees (10 to 240), or :class:`InputError`; None stays None."""
    if fov is None:
        return None
    try:
        value = float(fov)
    except (TypeError, ValueError):
        raise InputError(f"fov {fov!r}: a number of degrees", param="fov") from None
    if not 10.0 <= value <= 240.0:  # also NaN and inf
        raise InputError(f"fov {fov}: a horizontal field of view of 10 to 240 degrees", param="fov")
    return value


def _camera(spec: SynthSpec) -> Camera:
    """The camera to render: given whole, from OpenCV's K and dist, or the model's default."""
    model = get_model(spec.model)
    width, height = spec.image_size
    check_fov(spec.fov)
    if spec.params is not None:
        return Camera(model, np.asarray(spec.params, float), spec.image_size)
    if spec.camera_matrix is not None:
        return Camera(model, model.from_opencv(spec.camera_matrix, spec.dist_coeffs), spec.image_size)
    if model.opencv == "pinhole":
        K, dist = theta_to_opencv(DEFAULT_THETA)
        # square pixels and the default's horizontal field of view at any aspect ratio: both
        # focal lengths scale with the width; the principal point moves with the image's centre
        sx, sy = width / DEFAULT_SIZE[0], height / DEFAULT_SIZE[1]
        K = K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sx
        K[0, 2] *= sx
        K[1, 2] *= sy
        if spec.fov is not None:
            K[0, 0] = K[1, 1] = width / (2.0 * np.tan(np.deg2rad(min(spec.fov, 170.0)) / 2.0))
        params = model.from_opencv(K, dist)
        return Camera(model, params, spec.image_size)
    fov = 170.0 if spec.fov is None else float(spec.fov)
    centre = (width / 2.0 + 0.006 * width, height / 2.0 - 0.008 * height)
    if model.name == "kb4":
        f = width / 2.0 / np.deg2rad(fov / 2.0)  # equidistant: the image width spans the field of view
        params = np.array([f, 1.002 * f, *centre, *DEFAULT_KB4])
    else:  # ds: the focal that puts the ray at fov/2 off axis on the image's side edge
        unit = Camera(model, np.array([1.0, 1.0, 0.0, 0.0, *DEFAULT_DS]), spec.image_size)
        half = np.deg2rad(fov / 2.0)
        u = unit.project(np.array([[np.sin(half), 0.0, np.cos(half)]]))[0, 0]
        f = width / 2.0 / u
        params = np.array([f, 1.002 * f, *centre, *DEFAULT_DS])
    return Camera(model, params, spec.image_size)


def _encode_png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok
    return data.tobytes()


#: pixels per square of the texture a ChArUco board is rendered from
TEXTURE_PX_PER_SQUARE = 120


def board_texture(target) -> np.ndarray | None:
    """(Ht, Wt) reflectance in [0, 1] over the squares of a ChArUco board; None for a chessboard
    (the renderer draws its checker exactly)."""
    from ..core.targets import board_image

    if target.kind == "chessboard":
        return None
    return board_image(target, TEXTURE_PX_PER_SQUARE, margin_squares=0).astype(np.float64) / 255.0


def render_views(poses, rays, spec: SynthSpec, water: Water, rngs, occluders=None, done=None) -> list[np.ndarray]:
    """uint8 RGB images, one per pose; rngs: one generator per view (lighting, noise);
    occluders: per view (nx, ny, c) or None (see :func:`.render.render_radiance`); done(i): told
    as each view is rendered (progress)."""
    images = []
    margin = spec.board_margin
    texture = board_texture(spec.target)
    occluders = occluders or [None] * len(poses)
    for (R, t), rng, occluder in zip(poses, rngs, occluders):
        illumination = illumination_field(spec.image_size, water, rng)
        radiance = render_radiance(rays, spec.image_size, SUPERSAMPLE, (R, t), (spec.pattern, spec.square, margin),
                                   illumination, (water.beta, water.veil, 1e-3), texture=texture, occluder=occluder)
        centre = R @ np.array([(spec.pattern[0] - 1) / 2 * spec.square, (spec.pattern[1] - 1) / 2 * spec.square, 0]) + t
        images.append(finish(radiance, water, float(np.linalg.norm(centre)) * 1e-3, rng))
        if done is not None:
            done(len(images) - 1)
    return images


def synthesize(out, spec: SynthSpec = SynthSpec(), quiet: bool = True) -> dict:
    """Render the data set into folder ``out`` (created); returns the ground-truth record. On
    failure nothing is left behind (a folder it created is removed, so are the files it wrote)."""
    if spec.water not in WATER:
        raise InputError(f"water {spec.water!r}: choose one of {', '.join(WATER)}", param="water")
    if spec.views < 3:
        raise InputError(f"views {spec.views}: calibration needs at least 3", param="views")
    if spec.holdout_views < 0:
        raise InputError(f"holdout_views {spec.holdout_views}: must be ≥ 0", param="holdout_views")
    check_render_size(spec, SUPERSAMPLE)
    check_fov(spec.fov)
    if not 0.0 <= spec.occlusion <= 1.0:
        raise InputError(f"occlusion {spec.occlusion:g}: a fraction of the views, 0 to 1", param="occlusion")
    target = spec.target
    out = Path(out)
    created = _first_missing(out)
    holdout_created = not (out / HOLDOUT_DIR).exists()
    written: list[Path] = []
    out = ensure_folder(out)
    try:
        ensure_folder(out / HOLDOUT_DIR)
        return _synthesize_into(out, spec, target, quiet, written)
    except BaseException:  # a synth that fails leaves nothing behind: its folders, the files it wrote
        roll_back(created, written, [out / HOLDOUT_DIR] if holdout_created else [])
        raise


def roll_back(created: Path | None, written: list, made=()) -> None:
    """Undo a failed render: the outermost folder it created (``created``, :func:`_first_missing`),
    else each file it wrote and each folder it made."""
    if created is not None:
        shutil.rmtree(created, ignore_errors=True)
        return
    for path in written:
        path.unlink(missing_ok=True)
    for folder in made:
        shutil.rmtree(folder, ignore_errors=True)


def _first_missing(path: Path) -> Path | None:
    """The outermost folder of ``path`` (itself or a parent) that does not exist yet, or None."""
    path = Path(os.path.abspath(path))
    missing = None
    while not path.exists():
        missing, path = path, path.parent
        if path == missing:
            break
    return missing


def _synthesize_into(out: Path, spec: SynthSpec, target, quiet: bool, written: list) -> dict:
    """The body of :func:`synthesize` (folders made; every file written is appended to ``written``)."""
    camera = _camera(spec)
    root = np.random.SeedSequence(int(spec.seed))
    pose_seq, view_seq, partial_seq = root.spawn(3)
    poses = sample_poses(spec.views + spec.holdout_views, camera, spec.image_size, spec.pattern, spec.square,
                         spec.board_margin, np.random.default_rng(pose_seq), port=spec.port)
    poses, occluders = partial_views(poses, camera, spec, np.random.default_rng(partial_seq))
    names = [f"{HOLDOUT_DIR}/holdout{i - spec.views:02d}.png" if i >= spec.views else f"view{i:02d}.png"
             for i in range(len(poses))]
    return write_views(out, spec, target, camera, poses, occluders, names, view_seq, quiet, written)


def write_views(out: Path, spec: SynthSpec, target, camera, poses, occluders, names, view_seq, quiet: bool,
                written: list, holdout_views: int | None = None, label: str = "") -> dict:
    """Render ``poses`` (board → ``camera``, ``occluders`` per view) as ``out/names[i]`` with
    ``view_seq`` (a SeedSequence: one generator per view, lighting and noise), write board.yaml
    and ground_truth.json; returns the ground-truth record. The last ``holdout_views`` (default
    ``spec.holdout_views``) are the held-out views; ``label`` prefixes the names in the progress
    lines. Every file written is appended to ``written``."""
    import cv2

    water = WATER[spec.water]
    margin = spec.board_margin
    holdout_from = len(poses) - (spec.holdout_views if holdout_views is None else holdout_views)
    rngs = [np.random.default_rng(s) for s in view_seq.spawn(len(poses))]
    say = reporter(quiet) or (lambda line: None)
    rays = camera_rays(camera, spec.image_size, SUPERSAMPLE, spec.port,
                       done=lambda f: say(f"  rays of {spec.image_size[0]}x{spec.image_size[1]} pixels x "
                                          f"{SUPERSAMPLE * SUPERSAMPLE} samples (the lens's exact inverse): {f:.0%}"))
    images = render_views(poses, rays, spec, water, rngs, occluders,
                          done=lambda i: say(f"  rendered {label}{names[i]} ({i + 1}/{len(poses)})"))

    board = board_points(spec.pattern, spec.square)
    records = []
    for i, ((R, t), image, occluder) in enumerate(zip(poses, images, occluders)):
        holdout = i >= holdout_from
        relative = names[i]
        atomic_write(out / relative, _encode_png(image))
        written.append(out / relative)
        rvec = cv2.Rodrigues(R)[0].ravel()
        corners = project_points(board @ R.T + t, camera, spec.port)
        visible = visible_corners(corners, board, occluder, spec)
        records.append({"name": relative, "holdout": holdout, "rvec": rvec.tolist(), "tvec": t.tolist(),
                        "corners": corners.tolist(), "visible": np.flatnonzero(visible).tolist(),
                        "occluder": None if occluder is None else list(occluder)})
    camera_record = {"model": camera.model.name, "theta_names": list(camera.param_names),
                     "theta": camera.params.tolist(), "camera_matrix": camera.camera_matrix.tolist(),
                     "image_width": spec.image_size[0], "image_height": spec.image_size[1]}
    if camera.model.opencv is not None:
        camera_record["dist_coeffs"] = camera.to_opencv()[1].tolist()
    truth = {
        "uwcalib_version": __version__,
        "seed": int(spec.seed),
        "camera": camera_record,
        "pinhole_model_exact": spec.port is None,
        "note": ("the camera above is exact for these images" if spec.port is None else
                 "the images are seen through a flat port: the camera above is the lens behind the port, "
                 "and no pinhole-plus-distortion model reproduces these images exactly, so 'true' "
                 "pinhole parameters for them do not exist"),
        "board": {"pattern": list(spec.pattern), "square": spec.square, "margin": margin, "unit": "mm",
                  "corner_order": "row by row, as uwcalib.detection.board_points (= the ChArUco corner ids)",
                  "target": target.as_dict(), "occlusion": spec.occlusion},
        "water": water.as_dict(),
        "port": None if spec.port is None else spec.port.as_dict(),
        # the exact camera of these images: the lens behind the port, as calibrate --housing models it
        "camera_behind_port": None if spec.port is None else {
            "model": housed(camera, spec.port).model.name, "theta_names": list(housed(camera, spec.port).param_names),
            "theta": housed(camera, spec.port).params.tolist()},
        "supersample": SUPERSAMPLE,
        "views": records,
    }
    save_board(out / BOARD_FILE, target)
    written.append(out / BOARD_FILE)
    atomic_write(out / GROUND_TRUTH, json.dumps(truth, indent=1) + "\n")
    return truth


#: the board file ``synth`` writes beside ground_truth.json
BOARD_FILE = "board.yaml"
#: the fraction of a partial view's corners hidden, drawn uniformly in this range
HIDDEN_RANGE = (0.2, 0.5)


def partial_views(poses, camera, spec: SynthSpec, rng: np.random.Generator):
    """(poses, occluders): ``spec.occlusion`` of the views made partial, 20–50 % of their corners
    hidden — by turns covered by an occluder on the board (a half-plane of the board frame,
    (nx, ny, c): the points with nx·x + ny·y > c) and pushed partly out of the frame (the board
    moved sideways, parallel to the image, until that share of its corners leaves the image)."""
    n = len(poses)
    occluders: list = [None] * n
    poses = list(poses)
    k = int(round(spec.occlusion * n))
    if k == 0:
        return poses, occluders
    board = board_points(spec.pattern, spec.square)
    width, height = spec.image_size
    for turn, i in enumerate(sorted(rng.choice(n, size=k, replace=False))):
        hidden = rng.uniform(*HIDDEN_RANGE)
        angle = rng.uniform(0.0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle)])
        R, t = poses[i]
        if turn % 2 == 0:
            occluders[i] = board_occluder(board, spec.square, hidden, direction)
            continue
        pixels = project_points(board @ R.T + t, camera, spec.port)
        # how far each corner can move along `direction` before it leaves the image
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(direction[0] > 0, (width - 1 - pixels[:, 0]) / direction[0],
                            np.where(direction[0] < 0, -pixels[:, 0] / direction[0], np.inf))
            room = np.minimum(room, np.where(direction[1] > 0, (height - 1 - pixels[:, 1]) / direction[1],
                                             np.where(direction[1] < 0, -pixels[:, 1] / direction[1], np.inf)))
        shift_px = float(np.quantile(room, hidden)) + 0.5 * np.median(np.linalg.norm(np.diff(pixels, axis=0), axis=1))
        depth = float((R @ board.mean(axis=0) + t)[2])
        f = camera.model.central_focal(camera.params)
        for _ in range(20):  # perspective and distortion: push further until that share has left
            shift = np.array([shift_px * direction[0] / f[0] * depth, shift_px * direction[1] / f[1] * depth, 0.0])
            moved = project_points(board @ R.T + t + shift, camera, spec.port)
            if 1.0 - visible_corners(moved, board, None, spec).mean() >= hidden:
                break
            shift_px *= 1.1
        poses[i] = (R, t + shift)
    return poses, occluders


def board_occluder(board: np.ndarray, square: float, hidden: float, direction) -> tuple[float, float, float]:
    """(nx, ny, c): a half-plane of the board frame along ``direction`` covering the share
    ``hidden`` of the corners ``board``, its boundary half a square beyond the last hidden
    corner's neighbours."""
    along = board[:, :2] @ direction
    c = float(np.quantile(along, 1.0 - hidden)) - 0.5 * square
    return float(direction[0]), float(direction[1]), c


def visible_corners(corners: np.ndarray, board: np.ndarray, occluder, spec: SynthSpec) -> np.ndarray:
    """(N,) bool: the corners inside the image (3 px from its border) and half a square clear of the occluder."""
    width, height = spec.image_size
    inside = (corners[:, 0] >= 3) & (corners[:, 0] <= width - 4) & (corners[:, 1] >= 3) & (corners[:, 1] <= height - 4)
    if occluder is not None:
        nx, ny, c = occluder
        inside &= board[:, 0] * nx + board[:, 1] * ny < c - 0.5 * spec.square
    return inside


def cache_root() -> Path:
    """Where the embedded default data set is cached: ``$UWCALIB_CACHE`` or the user cache dir."""
    env = os.environ.get("UWCALIB_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("uwcalib"))


DEFAULT_SPEC = SynthSpec()


def _renderer_digest() -> str:
    """A short hash of this package's source: a changed renderer never reuses a stale cache."""
    import hashlib

    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def default_dataset(quiet: bool = True) -> Path:
    """The embedded default data set (14 clear-water views + 6 held-out, seed 0), rendered on
    first use into the cache (whole or not at all) and reused afterwards."""
    folder = cache_root() / f"default-synth-{__version__}-{_renderer_digest()}-seed{DEFAULT_SPEC.seed}"
    if (folder / GROUND_TRUTH).is_file():
        return folder
    where = "UWCALIB_CACHE" if os.environ.get("UWCALIB_CACHE") else "the user cache folder"
    check_writable_folder(ensure_folder(folder.parent, where), where)  # a file, or read-only: said now
    tmp = Path(tempfile.mkdtemp(prefix=".default-synth.", dir=folder.parent))
    try:
        if not quiet:
            print(f"uwcalib: rendering the default synthetic data set into {folder} (once)", file=sys.stderr, flush=True)
        synthesize(tmp, DEFAULT_SPEC, quiet=quiet)  # a line per view: rendering takes seconds
        try:
            os.replace(tmp, folder)
        except OSError:  # another process made it first
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
