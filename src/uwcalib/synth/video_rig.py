"""``synth --rig --video OUT``: one hand-held board filmed by a rig of cameras, one video per
camera, their clocks offset by known amounts.

The board moves along the path of ``synth --video`` (:func:`.video.trajectory`, drawn for the
first camera: the whole board in its image; the others see it as the rig places them, so some of
their frames miss part of it) and every camera's video is rendered by the single video's renderer
(:func:`.video.write_video`). The cameras stand in a row (:func:`.rig.row_of_cameras`), each lens
its model's default, after the first a little different (as ``synth --rig``).

Clocks: camera ``c``'s frame ``i`` is taken at ``i / fps + offset[c]`` on the first camera's
clock — ``t_first = t_cam + offset``, the convention of ``uwcalib rig --offset`` — so a camera
whose offset is +0.3 s started recording 0.3 s after the first. Writes ``OUT/NAME.mp4`` per
camera, ``OUT/NAME.json`` (its frames' truth, as ``synth --video``), ``board.yaml`` and
``rig_ground_truth.json`` (the rig as ``synth --rig`` writes it, each camera's ``folder`` its
video's file name, and ``offsets_s``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.files import atomic_write, ensure_folder
from ..core.targets import save_board
from ..core.version import __version__
from ..rig.truth import RIG_GROUND_TRUTH
from .dataset import SynthSpec, _first_missing, check_fov, check_render_size, roll_back
from .rendered_rig import TRUTH_CONVENTION, RigSpec, _lens, camera_truth, check_rig_spec, truth_record
from .rig import row_of_cameras
from .video import MEAN_CYCLE_SECONDS, VIDEO_SUPERSAMPLE, camera_record, check_video_timing, trajectory, write_video
from .water import WATER

#: the largest clock offset, s, ``synth --rig --video`` renders (a fraction of a typical take)
MAX_OFFSET_S = 60.0
#: the holds of ``synth --video`` scaled by this: a board kept moving before the rig, its motion
#: telling the clocks apart
RIG_PACE = 0.3


def check_offsets(offsets, names: list[str]) -> dict[str, float]:
    """{camera: offset s} of ``offsets`` ({name: s} or ``["right=0.2"]``) for every camera (the first 0; the others 0 unless given), checked as
    ``uwcalib rig`` checks them (:func:`uwcalib.rig.video_sync.parse_offsets`), and within the
    :data:`MAX_OFFSET_S` a render covers; else an :class:`InputError` naming the culprit."""
    from ..rig.video_sync import parse_offsets

    given = parse_offsets(offsets, names)
    for name, value in given.items():
        if abs(value) > MAX_OFFSET_S:
            raise InputError(f"offset {name}={value:g}: a rendered rig's clocks are at most {MAX_OFFSET_S:g} s apart",
                             param="offset")
    return {name: given.get(name, 0.0) for name in names}


def synthesize_video_rig(out, spec: SynthSpec = SynthSpec(), rig: RigSpec = RigSpec(), duration: float = 8.0,
                         fps: float = 8.0, offsets=None, quiet: bool = True) -> dict:
    """Render the rig's videos into folder ``out`` (module doc); returns the rig ground truth.
    On failure nothing is left behind."""
    if spec.water not in WATER:
        raise InputError(f"water {spec.water!r}: choose one of {', '.join(WATER)}", param="water")
    n_frames = check_video_timing(duration, fps)
    check_render_size(spec, VIDEO_SUPERSAMPLE)
    check_fov(spec.fov)
    check_rig_spec(rig)
    if not 0.0 <= spec.occlusion <= 1.0:
        raise InputError(f"occlusion {spec.occlusion:g}: a fraction of the holds, 0 to 1", param="occlusion")
    names = rig.camera_names()
    clock = check_offsets(offsets or {}, names)
    out = Path(out)
    created = _first_missing(out)
    written: list[Path] = []
    out = ensure_folder(out)
    try:
        return _render_into(out, spec, rig, (duration, fps, n_frames), clock, quiet, written)
    except BaseException:  # nothing left behind
        roll_back(created, written)
        raise


def _render_into(out: Path, spec: SynthSpec, rig: RigSpec, timing, clock: dict, quiet: bool, written: list) -> dict:
    duration, fps, n_frames = timing
    names = rig.camera_names()
    path_seq, frames_seq, partial_seq, lens_seq = np.random.SeedSequence(int(spec.seed)).spawn(4)
    lens_rng = np.random.default_rng(lens_seq)
    lenses = {name: _lens(spec, rig.model_of(name), k, lens_rng) for k, name in enumerate(names)}
    extrinsics = row_of_cameras(names, rig.baseline, rig.converge)
    span = duration + max(0.0, *clock.values()) - min(0.0, *clock.values())
    n_holds = max(2, int(np.ceil(span / (MEAN_CYCLE_SECONDS * RIG_PACE))) + 1)
    board_at, _, occluder_at = trajectory(n_holds, lenses[names[0]], spec, np.random.default_rng(path_seq),
                                          np.random.default_rng(partial_seq), pace=RIG_PACE)
    start = min(0.0, *clock.values())  # the path begins when the first of the cameras starts
    cameras = {}
    for name, seq in zip(names, frames_seq.spawn(len(names))):
        R_cam, t_cam = extrinsics[name]

        def pose_at(time, R_cam=R_cam, t_cam=t_cam):  # board → this camera at first-camera time
            R, t = board_at(time - start)
            return R_cam @ R, R_cam @ t + t_cam

        times = [i / fps + clock[name] for i in range(n_frames)]
        path = out / f"{name}.mp4"
        written.append(path)
        frames = write_video(path, spec, lenses[name], pose_at, lambda time: occluder_at(time - start), times,
                             seq.spawn(n_frames), fps, quiet)
        camera = lenses[name]
        record = {"uwcalib_version": __version__, "seed": int(spec.seed), "fps": fps, "duration": duration,
                  "offset_s": clock[name], "convention": "t_first = t_cam + offset_s",
                  "camera": camera_record(camera, spec.image_size), "frames": frames}
        written.append(out / f"{name}.json")
        atomic_write(out / f"{name}.json", json.dumps(record) + "\n")
        cameras[name] = camera
    written.append(out / "board.yaml")
    save_board(out / "board.yaml", spec.target)
    truth = _truth_record(spec, rig, names, cameras, extrinsics, clock)
    written.append(out / RIG_GROUND_TRUTH)
    atomic_write(out / RIG_GROUND_TRUTH, json.dumps(truth, indent=1) + "\n")
    return truth


def _truth_record(spec, rig, names, lenses, extrinsics, clock) -> dict:
    """rig_ground_truth.json: the cameras (``folder``: the video's file name), the offsets."""
    cameras = {name: {**camera_truth(f"{name}.mp4", lenses[name], *extrinsics[name]),
                      "theta": lenses[name].params.tolist()} for name in names}
    return {**truth_record(spec, rig, names, cameras, spec.target,
                           TRUTH_CONVENTION + "; clocks t_first = t_cam + offsets_s[cam]"), "offsets_s": clock}
