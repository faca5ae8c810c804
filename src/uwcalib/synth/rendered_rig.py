"""``synth --rig``: a rendered stereo or multi-camera rig with ground truth.

One folder per camera (``left``, ``right``, ``cam2`` …), each as ``synth --out`` writes one
(``view00.png …``, ground_truth.json, board.yaml; no held-out views), the same capture number in
every folder (``uwcalib rig left=RIG/left right=RIG/right`` pairs them), rendered by the single
camera's renderer (:func:`.dataset.write_views`) from board poses drawn as :mod:`.rig` draws
them: a share of the captures in front of the rig, whole in every camera's image, the rest in
front of one camera and not whole in all (a chessboard there is found by that camera alone; a
ChArUco board's visible part is found by the others too). An occluder (``occlusion``) lies on
the board, so it hides the same corners from every camera. ``rig_ground_truth.json`` holds the
true rig: per camera ``R``, ``t`` with x_camera = R x_first + t, in mm.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core.geometry import rotation_angle_deg
from ..core.errors import InputError
from ..core.files import atomic_write, ensure_folder
from ..core.targets import save_board
from ..core.version import __version__
from ..detection.images import board_points
from ..models import Camera, MODEL_NAMES
from ..rig.truth import RIG_GROUND_TRUTH
from .dataset import (BOARD_FILE, HIDDEN_RANGE, SUPERSAMPLE, SynthSpec, _camera, _first_missing, board_occluder,
                      check_fov, check_render_size, roll_back, write_views)
from .rays import housed
from .rig import board_captures, row_of_cameras
from .scene import board_outline, effective_focal
from .water import WATER

#: the most cameras ``synth --rig`` renders
MAX_CAMERAS = 8
#: the board's largest tilt, degrees, and how far inside the image its outer edge stays, px
MAX_TILT_DEG = 40.0
BORDER_PX = 4.0
#: the board's width in the first camera's image at the nearest and farthest default distance
#: (fractions of the image width)
NEAR_SPAN, FAR_SPAN = 0.6, 0.3
#: a capture meant for one camera: some corner this far beyond another camera's image border
#: (a fraction of the image width), so that it is plainly not whole there
HIDDEN_BEYOND = 0.05


def camera_names(n: int) -> list[str]:
    """``left``, ``right``, then ``cam2``, ``cam3`` …"""
    return ["left", "right", *(f"cam{k}" for k in range(2, n))][:n]


@dataclass(frozen=True)
class RigSpec:
    """The rig to render: ``cameras`` in a row along x, ``baseline`` mm apart, neighbours'
    axes converging by ``converge`` degrees (:func:`.rig.row_of_cameras`); each camera's lens
    ``model`` (one for all, or {name: model}; the others opencv5), the default camera of that
    model, the cameras after the first a little different (focal ±1 %, principal point ±1 % of
    the image); ``both``: the share of the captures whole in every camera; ``distance``: the
    board centre's depth range, mm (default: the board spanning 60 % to 30 % of the first
    camera's image width)."""

    cameras: int = 2
    baseline: float = 300.0
    converge: float = 4.6
    model: str | dict = "opencv5"
    both: float = 0.5
    distance: tuple[float, float] | None = None

    def camera_names(self) -> list[str]:
        return camera_names(self.cameras)

    def model_of(self, name: str) -> str:
        return self.model.get(name, "opencv5") if isinstance(self.model, dict) else self.model


def check_rig_spec(rig: RigSpec) -> None:
    """:class:`InputError` naming the option unless the rig can be rendered."""
    if not 2 <= rig.cameras <= MAX_CAMERAS:
        raise InputError(f"cameras {rig.cameras}: a rig of 2 to {MAX_CAMERAS} cameras", param="cameras")
    if not (math.isfinite(rig.baseline) and rig.baseline > 0):
        raise InputError(f"baseline {rig.baseline:g}: a positive distance between neighbouring cameras, mm",
                         param="baseline")
    if not (math.isfinite(rig.converge) and abs(rig.converge) * (rig.cameras - 1) < 90):
        raise InputError(f"converge {rig.converge:g}: the angle between neighbours' axes, degrees, with the last "
                         "camera turned less than 90 degrees", param="converge")
    names = rig.camera_names()
    for name in (rig.model if isinstance(rig.model, dict) else {}):
        if name not in names:
            raise InputError(f"model {name}=...: no camera called {name!r} (cameras: {', '.join(names)})",
                             param="model")
    for name in names:
        if rig.model_of(name) not in MODEL_NAMES or rig.model_of(name) == "auto":
            choices = ", ".join(m for m in MODEL_NAMES if m != "auto")
            raise InputError(f"model {rig.model_of(name)!r} (camera {name}): choose one of {choices}", param="model")
    if not 0.0 <= rig.both <= 1.0:
        raise InputError(f"both {rig.both:g}: a share of the captures, 0 to 1")


def synthesize_rig(out, spec: SynthSpec = SynthSpec(), rig: RigSpec = RigSpec(), quiet: bool = True) -> dict:
    """Render the rig into folder ``out`` (created; one subfolder per camera); ``spec.views`` is
    the number of captures (``spec.holdout_views`` is not used); returns the rig ground truth.
    On failure nothing is left behind (as :func:`.dataset.synthesize`)."""
    if spec.water not in WATER:
        raise InputError(f"water {spec.water!r}: choose one of {', '.join(WATER)}", param="water")
    if spec.views < 3:
        raise InputError(f"views {spec.views}: a rig needs at least 3 captures", param="views")
    if spec.params is not None or spec.camera_matrix is not None:
        raise InputError("camera: not used with --rig (each camera is its model's default)", param="camera")
    check_render_size(spec, SUPERSAMPLE)
    check_fov(spec.fov)
    check_rig_spec(rig)
    if not 0.0 <= spec.occlusion <= 1.0:
        raise InputError(f"occlusion {spec.occlusion:g}: a fraction of the captures, 0 to 1", param="occlusion")
    target = spec.target
    out = Path(out)
    created = _first_missing(out)
    made: list[Path] = []
    written: list[Path] = []
    out = ensure_folder(out)
    try:
        return _synthesize_rig_into(out, spec, rig, target, quiet, written, made)
    except BaseException:  # nothing left behind: the folders it made, the files it wrote
        roll_back(created, written, made)
        raise


def _lens(spec: SynthSpec, model: str, k: int, rng: np.random.Generator) -> Camera:
    """Camera k's lens: its model's default camera (:func:`.dataset._camera`), after the first a
    little different (focal ±1 %, principal point ±1 % of the image, 1σ)."""
    camera = _camera(replace(spec, model=model))
    if k == 0:
        return camera
    params = camera.params.copy()
    params[:2] *= 1.0 + 0.01 * rng.standard_normal()
    params[2:4] += 0.01 * np.asarray(spec.image_size, float) * rng.standard_normal(2)
    return Camera(camera.model, params, spec.image_size)


def default_distances(camera, spec: SynthSpec) -> tuple[float, float]:
    """The board centre's depth range (mm): the board (margin included) spanning
    :data:`NEAR_SPAN` to :data:`FAR_SPAN` of ``camera``'s image width."""
    width = (spec.pattern[0] + 1) * spec.square + 2 * spec.board_margin
    f = effective_focal(camera, spec.port)
    return f * width / (NEAR_SPAN * spec.image_size[0]), f * width / (FAR_SPAN * spec.image_size[0])


def rig_occluders(n: int, spec: SynthSpec, rng: np.random.Generator) -> list:
    """Per capture an occluder on the board (as :func:`.dataset.partial_views` draws one) or
    None: ``spec.occlusion`` of the captures, 20–50 % of the corners hidden."""
    occluders: list = [None] * n
    board = board_points(spec.pattern, spec.square)
    for i in sorted(rng.choice(n, size=int(round(spec.occlusion * n)), replace=False)):
        hidden = rng.uniform(*HIDDEN_RANGE)
        angle = rng.uniform(0.0, 2 * np.pi)
        occluders[i] = board_occluder(board, spec.square, hidden, np.array([np.cos(angle), np.sin(angle)]))
    return occluders


def _synthesize_rig_into(out: Path, spec: SynthSpec, rig: RigSpec, target, quiet: bool, written: list,
                         made: list) -> dict:
    names = rig.camera_names()
    pose_seq, view_seq, partial_seq, lens_seq = np.random.SeedSequence(int(spec.seed)).spawn(4)
    lens_rng = np.random.default_rng(lens_seq)
    lenses = {name: _lens(spec, rig.model_of(name), k, lens_rng) for k, name in enumerate(names)}
    extrinsics = row_of_cameras(names, rig.baseline, rig.converge)
    n_both = int(round(rig.both * spec.views))
    wanted = [tuple(names)] * n_both + [(names[k % len(names)],) for k in range(spec.views - n_both)]
    outline = board_outline(spec.pattern, spec.square, spec.board_margin)
    board = board_points(spec.pattern, spec.square)
    distance = rig.distance or default_distances(lenses[names[0]], spec)
    seen_through = {name: housed(lens, spec.port) for name, lens in lenses.items()}
    captures = list(board_captures(np.random.default_rng(pose_seq), seen_through, extrinsics, wanted, outline,
                                   board.mean(axis=0), distance, MAX_TILT_DEG, BORDER_PX, corners=board,
                                   corners_margin_px=-HIDDEN_BEYOND * spec.image_size[0]))
    occluders = rig_occluders(len(captures), spec, np.random.default_rng(partial_seq))
    images = [f"view{i:02d}.png" for i in range(len(captures))]
    visible = {}
    for name, seq in zip(names, view_seq.spawn(len(names))):
        folder = out / name
        if not folder.exists():
            made.append(folder)
        R, t = extrinsics[name]
        poses = [(R @ Rb, R @ tb + t) for Rb, tb, _ in captures]
        truth = write_views(ensure_folder(folder), spec, target, lenses[name], poses, occluders, images, seq, quiet,
                            written, holdout_views=0, label=f"{name}/")
        visible[name] = [len(view["visible"]) for view in truth["views"]]
    save_board(out / BOARD_FILE, target)
    written.append(out / BOARD_FILE)
    record = rig_truth_record(spec, rig, names, lenses, extrinsics, captures, images, visible, target)
    atomic_write(out / RIG_GROUND_TRUTH, json.dumps(record, indent=1) + "\n")
    return record


def rig_truth_record(spec, rig, names, lenses, extrinsics, captures, images, visible, target) -> dict:
    """rig_ground_truth.json: the cameras (folder, model, R, t, baseline, rotation) and per capture
    its image, the cameras it was placed for (whole in their images), the corners each camera
    sees, the board pose in the first camera's frame."""
    import cv2

    cameras = {name: camera_truth(name, lenses[name], *extrinsics[name]) for name in names}
    rows = [{"image": image, "seen_by": [n for n in names if seen[n] is not None],
             "visible_corners": {n: visible[n][i] for n in names},
             "rvec": cv2.Rodrigues(Rb)[0].ravel().tolist(), "tvec": tb.tolist()}
            for i, (image, (Rb, tb, seen)) in enumerate(zip(images, captures))]
    return {**truth_record(spec, rig, names, cameras, target), "captures": rows}


def camera_truth(folder: str, lens: Camera, R: np.ndarray, t: np.ndarray) -> dict:
    """One camera's entry of rig_ground_truth.json: its folder (or video), model, pose, baseline
    and rotation from the first camera."""
    return {"folder": folder, "model": lens.model.name, "R": R.tolist(), "t": t.tolist(),
            "baseline": float(np.linalg.norm(t)), "rotation_deg": rotation_angle_deg(R)}


#: what rig_ground_truth.json's poses mean
TRUTH_CONVENTION = "x_camera = R @ x_first + t; the first camera is the reference (I, 0); lengths in mm"


def truth_record(spec, rig, names, cameras: dict, target, convention: str = TRUTH_CONVENTION) -> dict:
    """The fields of rig_ground_truth.json every rendered rig writes (``cameras``: each camera's
    :func:`camera_truth`)."""
    return {"uwcalib_version": __version__, "seed": int(spec.seed), "unit": "mm", "square": spec.square,
            "convention": convention, "names": names, "cameras": cameras,
            "baseline_between_neighbours": rig.baseline, "converge_deg": rig.converge, "board": target.as_dict(),
            "water": spec.water, "port": None if spec.port is None else spec.port.as_dict()}

