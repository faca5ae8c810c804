"""Simulated rigs for tests and benchmarks: board corners projected through known cameras (no
rendering), with Gaussian corner noise, captures seen by one camera or several.

The default rig is the one of issue 24: two 1280×960 cameras 300 mm apart, converging by 4.6°
(each turned 2.3° towards the other), a 9×6 board of 40 mm squares at 0.8–3 m, tilted up to
40°, 0.25 px noise per coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..core.geometry import rotations
from ..core.targets import board_points
from ..models import Camera, get_model


@dataclass
class SimulatedRig:
    """names; cameras[name] (the truth); extrinsics[name] (R, t), x_name = R x_first + t;
    captures: the ``calibrate_rig`` input (noisy pixels); clean: the same without noise;
    board_poses: (R (3, 3), t (3,)) per capture, board → first camera."""

    names: list[str]
    cameras: dict
    extrinsics: dict
    captures: dict
    clean: dict
    board_poses: list = field(default_factory=list)

    def seen_by(self) -> list[tuple[str, ...]]:
        """Per capture, the cameras that saw the board."""
        n = len(self.board_poses)
        return [tuple(name for name in self.names if self.captures[name][1][i] is not None) for i in range(n)]


def default_cameras(model="opencv5", housing=None, port=None, image_size=(1280, 960), rng=None):
    """Two cameras of the default rig (left, right): the model's parameters with a 60°-ish
    horizontal field of view and mild distortion, a little different per camera (from ``rng``)."""
    rng = np.random.default_rng(0) if rng is None else rng
    model = get_model(model if housing is None else f"{model}+{housing}")
    w, h = image_size
    out = {}
    for name in ("left", "right"):
        f = 1100.0 * (1 + 0.02 * rng.standard_normal())
        lens = model.lens
        p = np.zeros(lens.n_params)
        p[:4] = f, f * (1 + 0.002 * rng.standard_normal()), w / 2 + 8 * rng.standard_normal(), h / 2 + 8 * rng.standard_normal()
        if lens.name in ("opencv5", "opencv8"):
            p[4:9] = -0.12 + 0.02 * rng.standard_normal(), 0.08, 0.0, 2e-4 * rng.standard_normal(), 2e-4 * rng.standard_normal()
        elif lens.name == "kb4":
            p[4:8] = 0.02, -0.01, 0.0, 0.0
        elif lens.name == "ds":
            p[4:6] = 0.1, 0.55
        if housing is not None:
            from ..models.housing import port_vector

            p = np.concatenate([p, port_vector(housing, port or {})])
        out[name] = Camera(model, p, image_size)
    return out


#: the simulated rig's default: two cameras 300 mm apart, their axes converging by 4.6° (issue 24's rigs)
BASELINE, CONVERGE_DEG = 300.0, 4.6


def simulate_rig(rng: np.random.Generator, cameras: dict | None = None, extrinsics: dict | None = None,
                 n_captures: int = 26, both_fraction: float = 0.5, noise_px: float = 0.25, pattern=(9, 6),
                 square: float = 40.0, distance=(800.0, 3000.0), max_tilt_deg: float = 40.0,
                 margin_px: float = 10.0) -> SimulatedRig:
    """A rig and ``n_captures`` captures of the board, ``both_fraction`` of them seen by every
    camera and the rest by one camera (drawn in turn) and not by all (two cameras: by that one only), each with the whole board inside the
    image by ``margin_px``. cameras / extrinsics: the truth (default: :func:`default_cameras` and
    a two-camera rig :data:`BASELINE` apart along x converging by :data:`CONVERGE_DEG`:
    :func:`row_of_cameras`)."""
    if cameras is None:
        cameras = default_cameras(rng=rng)
    names = list(cameras)
    if extrinsics is None:
        extrinsics = row_of_cameras(names, BASELINE, CONVERGE_DEG)
    X = board_points(pattern, square)
    n_both = int(round(both_fraction * n_captures))
    wanted = [tuple(names)] * n_both + [(names[(k % len(names))],) for k in range(n_captures - n_both)]
    captures = {n: ([], []) for n in names}
    clean = {n: ([], []) for n in names}
    poses = []
    for R_board, t_board, seen in board_captures(rng, cameras, extrinsics, wanted, X, X.mean(axis=0), distance,
                                                 max_tilt_deg, margin_px):
        poses.append((R_board, t_board))
        for n in names:
            uv = seen[n]
            captures[n][0].append(None if uv is None else X.copy())
            clean[n][0].append(None if uv is None else X.copy())
            clean[n][1].append(uv)
            captures[n][1].append(None if uv is None else uv + noise_px * rng.standard_normal(uv.shape))
    return SimulatedRig(names, dict(cameras), dict(extrinsics), captures, clean, poses)


def row_of_cameras(names, baseline: float, converge_deg: float) -> dict:
    """Extrinsics (R, t), x_name = R x_first + t, of cameras in a row along x, ``baseline`` apart,
    camera k turned by k · ``converge_deg`` about y towards the first (Rᵀ e_z = (−sin, 0, cos)):
    the axes of neighbours converge by ``converge_deg``."""
    out = {}
    for k, name in enumerate(names):
        R = rotations([0.0, np.radians(k * converge_deg), 0.0])[0]
        centre = np.array([k * baseline, 0.0, 0.0])  # the camera's centre in the first's frame
        out[name] = (R, -R @ centre)
    return out


def board_captures(rng: np.random.Generator, cameras: dict, extrinsics: dict, wanted, points, board_centre,
                   distance, max_tilt_deg: float, margin_px: float, corners=None, corners_margin_px: float = 0.0):
    """Per capture of ``wanted`` (the cameras meant to see it: all, or one), a board pose drawn
    until those cameras have every one of ``points`` (board frame) in the image by ``margin_px``
    and (one camera meant) not every camera has all of ``corners`` (default ``points``) inside
    (by ``corners_margin_px``; negative: a corner counts as out only that far beyond the border):
    yields (R_board (3, 3), t_board (3,)) board → first camera and seen[name], the pixels of
    ``points`` or None. All cameras: in front of the rig, between the cameras; one: in front of
    it, off to its outer side. :class:`InputError` when no pose is found (a rig whose cameras
    share no view of the board)."""
    names = list(cameras)
    axes = {n: extrinsics[n][0].T @ np.array([0.0, 0.0, 1.0]) for n in names}  # where each looks, first's frame
    centres = {n: -extrinsics[n][0].T @ extrinsics[n][1] for n in names}
    for target in wanted:
        for _ in range(10_000):
            depth = rng.uniform(*distance)
            if len(target) == len(names):  # in front of the rig, between the cameras
                origin = np.mean([centres[n] for n in names], axis=0)
                axis = np.mean([axes[n] for n in names], axis=0)
                spread = 0.35
            else:  # in front of one camera, off to its outer side
                origin, axis = centres[target[0]], axes[target[0]]
                spread = 0.5
            axis = axis / np.linalg.norm(axis)
            lateral = rng.uniform(-spread, spread, 2) * depth * np.array([1.0, 0.75])
            centre = origin + depth * axis + np.array([lateral[0], lateral[1], 0.0])
            tilt = np.radians(max_tilt_deg) * rng.uniform(-1, 1, 2)
            R_board = rotations([tilt[0], tilt[1], rng.uniform(-0.3, 0.3)])[0]
            t_board = centre - R_board @ board_centre
            seen = {n: _pixels_inside(cameras[n], extrinsics[n], points @ R_board.T + t_board, margin_px)
                    for n in names}
            seen_by = tuple(n for n in names if seen[n] is not None)
            if len(target) == len(names) and seen_by == target:
                break
            if len(target) == 1 and target[0] in seen_by and len(_whole_in(
                    cameras, extrinsics, corners, R_board, t_board, corners_margin_px, seen_by)) < len(names):
                break
        else:
            raise InputError(f"no board pose found that {' and '.join(target)} see{'s' if len(target) == 1 else ''}"
                             + ("" if len(target) > 1 else " and the others do not") + " in 10000 draws: the rig's "
                             "baseline, convergence or distances leave no room for it")
        yield R_board, t_board, seen


def _whole_in(cameras, extrinsics, corners, R_board, t_board, margin_px: float, seen_by) -> tuple:
    """The cameras with every one of ``corners`` (board frame; None: those ``seen_by`` saw) inside the image."""
    if corners is None:
        return seen_by
    return tuple(n for n in cameras if _pixels_inside(cameras[n], extrinsics[n], corners @ R_board.T + t_board,
                                                      margin_px) is not None)


def _pixels_inside(camera, extrinsic, points_first, margin_px: float):
    """The pixels of points (first camera's frame) in ``camera`` (pose ``extrinsic``), or None
    unless every one is in front and inside the image by ``margin_px``."""
    R, t = extrinsic
    p = points_first @ R.T + t
    uv = camera.project(p)
    w, h = camera.image_size
    inside = (np.isfinite(uv).all() and (p[:, 2] > 0).all() and uv[:, 0].min() > margin_px
              and uv[:, 1].min() > margin_px and uv[:, 0].max() < w - 1 - margin_px
              and uv[:, 1].max() < h - 1 - margin_px)
    return uv if inside else None


def scale_bars(rng: np.random.Generator, n: int = 40, length: float = 1000.0, distance=(1000.0, 4000.0),
               cameras_centre=None, spread: float = 0.25):
    """``n`` bars of ``length`` (ends (n, 2, 3) in the first camera's frame) at depths drawn in
    ``distance``, randomly oriented, within ``spread`` × depth of the axis through ``cameras_centre``."""
    centre0 = np.zeros(3) if cameras_centre is None else np.asarray(cameras_centre, float)
    depth = rng.uniform(*distance, n)
    mid = centre0 + np.column_stack([rng.uniform(-spread, spread, (n, 2)) * depth[:, None], depth])
    direction = rng.standard_normal((n, 3))
    direction[:, 2] *= 0.3  # mostly across the view, as a fish or a bar held up
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return np.stack([mid - 0.5 * length * direction, mid + 0.5 * length * direction], axis=1)
