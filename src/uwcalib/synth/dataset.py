"""``synth``: a folder of rendered calibration images with exact ground truth.

Writes ``view00.png …`` (the calibration views), ``holdout/holdout00.png …`` (extra views of the
same camera, for held-out scoring) and ``ground_truth.json``: the camera (``theta`` in paper order,
K, dist in OpenCV order, image size), the board, the water and port, every view's pose and the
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

from .. import __version__
from ..calibfile import atomic_write, ensure_folder
from ..camera import PARAM_NAMES, theta_from_opencv, theta_to_opencv
from ..detection import board_points
from ..errors import InputError
from .rays import FlatPort, camera_rays
from .render import render_radiance
from .scene import project_points, sample_poses
from .water import WATER, Water, finish, illumination_field

GROUND_TRUTH = "ground_truth.json"
HOLDOUT_DIR = "holdout"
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

    @property
    def board_margin(self) -> float:
        """The white margin around the squares: ``margin``, or one square."""
        return self.square if self.margin is None else self.margin


def _camera(spec: SynthSpec):
    if spec.camera_matrix is not None:
        return np.asarray(spec.camera_matrix, float), np.asarray(spec.dist_coeffs, float).ravel()[:5]
    K, dist = theta_to_opencv(DEFAULT_THETA)
    sx, sy = spec.image_size[0] / DEFAULT_SIZE[0], spec.image_size[1] / DEFAULT_SIZE[1]
    K = K.copy()
    K[0] *= sx
    K[1] *= sy
    return K, dist


def _encode_png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok
    return data.tobytes()


def render_views(poses, rays, spec: SynthSpec, water: Water, rngs) -> list[np.ndarray]:
    """uint8 RGB images, one per pose; rngs: one generator per view (lighting, noise)."""
    images = []
    margin = spec.board_margin
    for (R, t), rng in zip(poses, rngs):
        illumination = illumination_field(spec.image_size, water, rng)
        radiance = render_radiance(rays, spec.image_size, SUPERSAMPLE, R, t, spec.pattern, spec.square, margin,
                                   illumination, water.beta, water.veil, metres_per_unit=1e-3)
        centre = R @ np.array([(spec.pattern[0] - 1) / 2 * spec.square, (spec.pattern[1] - 1) / 2 * spec.square, 0]) + t
        images.append(finish(radiance, water, float(np.linalg.norm(centre)) * 1e-3, rng))
    return images


def synthesize(out, spec: SynthSpec = SynthSpec(), quiet: bool = True) -> dict:
    """Render the data set into folder ``out`` (created); returns the ground-truth record."""
    import cv2

    if spec.water not in WATER:
        raise InputError(f"--water {spec.water!r}: choose one of {', '.join(WATER)}")
    if spec.views < 3:
        raise InputError(f"--views {spec.views}: calibration needs at least 3")
    if spec.holdout_views < 0:
        raise InputError(f"--holdout-views {spec.holdout_views}: must be ≥ 0")
    if min(spec.image_size) < 64:
        raise InputError(f"--size {spec.image_size[0]}x{spec.image_size[1]}: at least 64x64")
    out = ensure_folder(out)
    ensure_folder(out / HOLDOUT_DIR)
    water = WATER[spec.water]
    K, dist = _camera(spec)
    margin = spec.board_margin
    root = np.random.SeedSequence(int(spec.seed))
    pose_seq, view_seq = root.spawn(2)
    poses = sample_poses(spec.views + spec.holdout_views, K, dist, spec.image_size, spec.pattern, spec.square,
                         margin, np.random.default_rng(pose_seq), port=spec.port)
    rngs = [np.random.default_rng(s) for s in view_seq.spawn(len(poses))]
    rays = camera_rays(K, dist, spec.image_size, SUPERSAMPLE, spec.port)
    images = render_views(poses, rays, spec, water, rngs)

    board = board_points(spec.pattern, spec.square)
    records = []
    for i, ((R, t), image) in enumerate(zip(poses, images)):
        holdout = i >= spec.views
        name = f"holdout{i - spec.views:02d}.png" if holdout else f"view{i:02d}.png"
        relative = f"{HOLDOUT_DIR}/{name}" if holdout else name
        atomic_write(out / relative, _encode_png(image))
        rvec = cv2.Rodrigues(R)[0].ravel()
        corners = project_points(board @ R.T + t, K, dist, spec.port)
        records.append({"name": relative, "holdout": holdout, "rvec": rvec.tolist(), "tvec": t.tolist(),
                        "corners": corners.tolist()})
        if not quiet:
            print(f"  rendered {relative}", file=sys.stderr, flush=True)
    theta = theta_from_opencv(K, dist)
    truth = {
        "uwcalib_version": __version__,
        "seed": int(spec.seed),
        "camera": {"theta_names": list(PARAM_NAMES), "theta": theta.tolist(), "camera_matrix": K.tolist(),
                   "dist_coeffs": dist.tolist(), "image_width": spec.image_size[0], "image_height": spec.image_size[1]},
        "pinhole_model_exact": spec.port is None,
        "note": ("the camera above is exact for these images" if spec.port is None else
                 "the images are seen through a flat port: the camera above is the lens behind the port, "
                 "and no pinhole-plus-distortion model reproduces these images exactly, so 'true' "
                 "pinhole parameters for them do not exist"),
        "board": {"pattern": list(spec.pattern), "square": spec.square, "margin": margin, "unit": "mm",
                  "corner_order": "row by row, as uwcalib.detection.board_points"},
        "water": water.as_dict(),
        "port": None if spec.port is None else spec.port.as_dict(),
        "supersample": SUPERSAMPLE,
        "views": records,
    }
    atomic_write(out / GROUND_TRUTH, json.dumps(truth, indent=1) + "\n")
    return truth


def load_ground_truth(folder) -> dict | None:
    """The ground truth of a folder made by ``synth`` (or ``None``)."""
    path = Path(folder) / GROUND_TRUTH
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"{path}: not a valid ground-truth file") from None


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
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".default-synth.", dir=folder.parent))
    try:
        if not quiet:
            print(f"uwcalib: rendering the default synthetic data set into {folder} (once)", file=sys.stderr, flush=True)
        synthesize(tmp, DEFAULT_SPEC)
        try:
            os.replace(tmp, folder)
        except OSError:  # another process made it first
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
