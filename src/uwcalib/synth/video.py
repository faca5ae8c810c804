"""``synth --video out.mp4``: a board moved as a hand-held one is, filmed underwater, with the
exact pose and corners of every frame.

The board is *held* at a pose (a little hand tremor: ±0.4° and ±1 mm, a few Hz), then *moved* to
the next pose in 0.6–1.5 s along a smooth-step path (slow–fast–slow), so frames in the middle of a
move are motion-blurred: each frame averages :data:`SHUTTER_SAMPLES` renders spread over the
exposure (:data:`EXPOSURE_FRACTION` of the frame period). As a diver or an ROV pilot does, the
board is mostly shown near the middle of the picture, nearly facing the camera, and held there
(:data:`CENTRAL_SHARE` of the holds: aimed at the central cell, tilted up to 15°, held 2–6 s); the
other holds are short sweeps to the rest of the frame (aimed over the 3 × 3 grid, tilted up to
45°, held 0.5–1.5 s). All poses are drawn by :func:`.scene.sample_poses` (the whole board in view).
Every frame then gets the water model of the still images (:func:`.water.finish`).

Writes the video (``mp4v``; whole or not at all), ``<video>.json`` — the camera, and per frame the
time, the pose at mid-exposure, the exact corner projections and the motion of the corners during
the exposure, px, the ``visible`` corner ids and the ``occluder`` (with ``--occlusion``: that share of
the holds partial, as in the still images) — and ``board.yaml`` beside it.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from ..core.version import __version__
from ..core.errors import InputError
from ..core.targets import save_board
from .dataset import (SynthSpec, _camera, board_points, board_texture, check_fov, check_render_size, partial_views,
                      visible_corners)
from .rays import camera_rays
from .render import render_radiance
from .scene import project_points, sample_poses
from .water import WATER, finish, illumination_field

#: renders averaged per frame over the exposure (motion blur), and the exposure / frame period
SHUTTER_SAMPLES = 2
EXPOSURE_FRACTION = 0.5
#: the sub-pixel grid of each render (the video's anti-aliasing, with the shutter samples)
VIDEO_SUPERSAMPLE = 2
#: the share of central holds, and how long central and sweeping holds and the moves last, s
CENTRAL_SHARE = 0.6
CENTRAL_HOLD_SECONDS, SWEEP_HOLD_SECONDS, MOVE_SECONDS = (2.0, 6.0), (0.5, 1.5), (0.6, 1.5)
MEAN_CYCLE_SECONDS = (CENTRAL_SHARE * np.mean(CENTRAL_HOLD_SECONDS) + (1 - CENTRAL_SHARE) * np.mean(SWEEP_HOLD_SECONDS)
                      + np.mean(MOVE_SECONDS))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def trajectory(n_holds: int, camera, spec: SynthSpec, rng: np.random.Generator,
               partial_rng: np.random.Generator | None = None, pace: float = 1.0):
    """A function time (s) → (R (3, 3), t (3,)) board → camera, the total duration (s), and a
    function time → the occluder (nx, ny, c) of the hold then (or None). With ``spec.occlusion``,
    that share of the holds is partial as the still images' views are
    (:func:`.dataset.partial_views`, drawn from ``partial_rng``): an occluder on the board during
    the hold and the move after it, or the held pose pushed partly out of the frame. ``pace``: the
    holds' durations scaled by it (below 1: a board kept moving, as waved before a rig)."""
    from scipy.spatial.transform import Rotation, Slerp

    central = rng.random(n_holds) < CENTRAL_SHARE
    args = (camera, spec.image_size, spec.pattern, spec.square, spec.board_margin, rng)
    near = iter(sample_poses(int(central.sum()), *args, max_tilt_deg=15.0, cells=(4,)))
    sweep = iter(sample_poses(int((~central).sum()), *args))
    poses = [next(near) if c else next(sweep) for c in central]
    occluders = [None] * n_holds
    if spec.occlusion > 0 and partial_rng is not None:
        poses, occluders = partial_views(poses, camera, spec, partial_rng)
    holds = pace * np.where(central, rng.uniform(*CENTRAL_HOLD_SECONDS, n_holds),
                            rng.uniform(*SWEEP_HOLD_SECONDS, n_holds))
    moves = rng.uniform(*MOVE_SECONDS, n_holds)
    starts = np.concatenate([[0.0], np.cumsum(holds + moves)[:-1]])  # each hold's start
    rotations = Rotation.from_matrix(np.array([R for R, _ in poses]))
    translations = np.array([t for _, t in poses])
    tremor_f = rng.uniform(2.0, 5.0, 6)  # Hz, per rotation / translation axis
    tremor_phase = rng.uniform(0, 2 * np.pi, 6)

    def hold_of(time: float) -> int:
        return int(np.clip(np.searchsorted(starts, time, side="right") - 1, 0, n_holds - 1))

    def pose(time: float):
        k = hold_of(time)
        into = time - starts[k]
        if into <= holds[k] or k == n_holds - 1:
            rot, t = rotations[k], translations[k].copy()
        else:
            s = float(_smoothstep((into - holds[k]) / moves[k]))
            rot = Slerp([0.0, 1.0], rotations[[k, k + 1]])([s])[0]
            t = (1 - s) * translations[k] + s * translations[k + 1]
        wobble = np.sin(2 * np.pi * tremor_f * time + tremor_phase)
        rot = Rotation.from_rotvec(np.deg2rad(0.4) * wobble[:3]) * rot
        return rot.as_matrix(), t + 1.0 * wobble[3:]

    return pose, float(starts[-1] + holds[-1]), lambda time: occluders[hold_of(time)]


#: the fewest frames a video is rendered with (one: a readable video; calibrate says whether its
#: frames are enough views)
MIN_FRAMES = 1


def check_video_timing(duration, fps) -> int:
    """The number of frames of ``duration`` s at ``fps``, or :class:`InputError` naming the option:
    ``--duration`` more than 0 and at most 3600 s, ``--fps`` 1 to 240 (NaN and inf refused), and
    together at least :data:`MIN_FRAMES` frame."""
    for name, value, low, high, what in (("--duration", duration, 0.0, 3600.0, "seconds, more than 0 and at most 3600"),
                                         ("--fps", fps, 1.0, 240.0, "frames per second, 1 to 240")):
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{name} {value!r}: {what}") from None
        if not (low <= number <= high) or (name == "--duration" and number == 0):  # NaN fails both
            raise InputError(f"{name} {value:g}: {what}" if isinstance(value, (int, float)) else f"{name} {value!r}: {what}")
    n_frames = int(round(float(duration) * float(fps)))
    if n_frames < MIN_FRAMES:
        raise InputError(f"duration {duration:g} x --fps {fps:g} gives no frame (at least {MIN_FRAMES}): "
                         "a longer --duration or a higher --fps", param="duration")
    return n_frames


def synthesize_video(path, spec: SynthSpec, duration: float = 60.0, fps: float = 25.0, quiet: bool = True) -> dict:
    """Render the video ``path`` (``.mp4``/``.avi``) of ``duration`` s; returns the ground truth."""
    import cv2

    from ..core.files import atomic_write

    path = Path(path)
    if path.suffix.lower() not in (".mp4", ".avi", ".mov", ".mkv"):
        raise InputError(f"video {path}: give a .mp4, .avi, .mov or .mkv file", param="video")
    n_frames = check_video_timing(duration, fps)
    check_render_size(spec, VIDEO_SUPERSAMPLE)
    check_fov(spec.fov)
    if spec.water not in WATER:
        raise InputError(f"water {spec.water!r}: choose one of {', '.join(WATER)}", param="water")
    target = spec.target
    water = WATER[spec.water]
    camera = _camera(spec)
    root = np.random.SeedSequence(int(spec.seed))
    path_seq, frame_seq, partial_seq = root.spawn(3)  # (the first two as before --occlusion existed)
    rng = np.random.default_rng(path_seq)
    n_holds = max(2, int(np.ceil(duration / MEAN_CYCLE_SECONDS)) + 1)
    if not 0.0 <= spec.occlusion <= 1.0:
        raise InputError(f"occlusion {spec.occlusion:g}: a fraction of the holds, 0 to 1", param="occlusion")
    pose_at, _, occluder_at = trajectory(n_holds, camera, spec, rng, np.random.default_rng(partial_seq))
    frames = write_video(path, spec, camera, pose_at, occluder_at, [i / fps for i in range(n_frames)],
                         frame_seq.spawn(n_frames), fps, quiet)
    exposure = EXPOSURE_FRACTION / fps
    truth = {"uwcalib_version": __version__, "seed": int(spec.seed), "fps": fps, "duration": duration,
             "camera": camera_record(camera, spec.image_size),
             "board": {"target": target.as_dict(), "corner_order": "row by row (= the ChArUco corner ids)"},
             "water": water.as_dict(), "exposure_s": exposure, "shutter_samples": SHUTTER_SAMPLES,
             "frames": frames}
    save_board(path.parent / "board.yaml", target)
    atomic_write(path.with_suffix(".json"), json.dumps(truth) + "\n")
    return truth


def camera_record(camera, image_size) -> dict:
    """A video's camera in its ground truth: model, parameters by name, image size."""
    return {"model": camera.model.name, "theta_names": list(camera.param_names), "theta": camera.params.tolist(),
            "image_width": image_size[0], "image_height": image_size[1]}


def write_video(path: Path, spec: SynthSpec, camera, pose_at, occluder_at, times, frame_seqs, fps: float,
                quiet: bool = True) -> list[dict]:
    """Render ``camera``'s frames at ``times`` (s on the board's clock, one per frame; the board
    → camera pose from ``pose_at``, the occluder from ``occluder_at``; each frame's noise from its
    seed sequence in ``frame_seqs``) into the video ``path`` (placed whole or not at all); returns
    the frames' ground truth (``"time"``: the frame's time in the video, ``i / fps``)."""
    import cv2

    water = WATER[spec.water]
    rays = camera_rays(camera, spec.image_size, VIDEO_SUPERSAMPLE, spec.port)
    texture = board_texture(spec.target)
    board = board_points(spec.pattern, spec.square)
    exposure = EXPOSURE_FRACTION / fps
    width, height = spec.image_size
    n_frames = len(times)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise InputError(f"video {path}: OpenCV cannot write this container", param="video")
    frames = []
    try:
        for i in range(n_frames):
            frame_rng = np.random.default_rng(frame_seqs[i])
            time = times[i]
            illumination = illumination_field(spec.image_size, water, frame_rng)
            offsets = (np.arange(SHUTTER_SAMPLES) + 0.5) / SHUTTER_SAMPLES - 0.5
            radiance = np.zeros((height, width, 3))
            corner_paths = []
            occluder = occluder_at(time)
            for dt in offsets * exposure:
                R, t = pose_at(time + dt)
                radiance += render_radiance(rays, spec.image_size, VIDEO_SUPERSAMPLE, (R, t),
                                            (spec.pattern, spec.square, spec.board_margin), illumination,
                                            (water.beta, water.veil, 1e-3), texture=texture, occluder=occluder)
                corner_paths.append(project_points(board @ R.T + t, camera, spec.port))
            R, t = pose_at(time)
            centre = R @ board.mean(axis=0) + t
            image = finish(radiance / SHUTTER_SAMPLES, water, float(np.linalg.norm(centre)) * 1e-3, frame_rng,
                           poisson=False)
            writer.write(np.ascontiguousarray(image[:, :, ::-1]))
            corners = project_points(board @ R.T + t, camera, spec.port)
            motion = float(np.max(np.linalg.norm(corner_paths[-1] - corner_paths[0], axis=1)))
            visible = np.flatnonzero(visible_corners(corners, board, occluder, spec))
            frames.append({"frame": i, "time": i / fps, "rvec": cv2.Rodrigues(R)[0].ravel().tolist(), "tvec": t.tolist(),
                           "corners": corners.tolist(), "motion_px": motion, "visible": visible.tolist(),
                           "occluder": None if occluder is None else list(occluder)})
            if not quiet and (i % 25 == 0 or i == n_frames - 1):
                sys.stderr.write(f"\r  rendered frame {i + 1}/{n_frames}  ")
                sys.stderr.flush()
        writer.release()
        if not quiet:
            sys.stderr.write("\n")
        from ..core.safety import place_file

        place_file(tmp, path)  # replaces only a video uwcalib wrote, checked at the move
    except BaseException:
        writer.release()
        tmp.unlink(missing_ok=True)
        raise
    return frames
