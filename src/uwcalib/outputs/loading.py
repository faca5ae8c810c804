"""A calibration file loaded with what the projection uncertainty needs (``uwcalib uncertainty``,
``compare``, ``advise``, the report)."""

from __future__ import annotations

import numpy as np

from ..calib.uncertainty import (calibration_covariance, check_covariance, is_covariance_shaped,
                                 undetermined_parameters)
from ..core.errors import InputError
from .nodes import sigma_node


def load_calibration(path):
    """A calibration file (YAML / JSON) with what the uncertainty needs: ``.camera``,
    ``.covariance`` ((D+6)² or None), ``.sigma_px``, ``.obs`` / ``.rvecs`` / ``.tvecs`` (None when
    the file holds no corners), ``.source`` (how the covariance was obtained). The covariance is
    the file's ``uncertainty_covariance`` node; a file without it (an older uwcalib) but with its
    corners and poses gets it recomputed from them; a file with neither has ``covariance=None``.
    ``.sqrt_weight``: the corner weights of a ``--weights detector`` calibration, else None.
    ``.undetermined``: the parameters the corners do not determine (when the file holds them);
    ``.record``: every node of a uwcalib file (None for a ROS camera_info file). Every
    :class:`InputError` names the file."""
    from .calibfile import camera_from_record, load

    try:
        record = load(path)
        camera = camera_from_record(record, path)
    except InputError as exc:
        raise in_file(path, exc) from None
    full = None if record.get("format") == "ros" else record  # load() keeps every node of a uwcalib file
    obs = rvecs = tvecs = None
    if full is not None and full.get("image_points") and full.get("rvecs") is not None:
        obs, rvecs, tvecs = recorded_views(full, camera, path)
    try:
        return _with_covariance(path, full, camera, obs, rvecs, tvecs)
    except np.linalg.LinAlgError:  # poses finite, yet degenerate (a board a hair from the camera)
        raise InputError(f"{path}: rvecs / tvecs: the poses make the uncertainty problem singular") from None


def in_file(path, exc: InputError) -> InputError:
    """``exc`` with its message naming the file ``path`` (a model's or an Observations' own check does not)."""
    return exc if str(exc).startswith(str(path)) else InputError.within(f"{path}: ", exc)


def recorded_views(record: dict, camera, path):
    """(Observations, rvecs (V, 3), tvecs (V, 3)) a calibration file holds, checked before use: no
    more corners than uwcalib computes with (counted before any array is built), one finite pose
    per view, every corner in front of the camera where the model projects it."""
    from ..calib.diagnostics import check_problem_size
    from .calibfile import record_observations

    try:
        points = record["image_points"]
        check_problem_size(len(points), sum(len(p) for p in points), camera.model.n_params, f"{path}: image_points")
        obs = record_observations(record, camera.image_size)
        poses = {name: np.asarray(record[name], float).reshape(-1, 3) for name in ("rvecs", "tvecs")}
    except InputError as exc:
        raise in_file(path, exc) from None
    except (KeyError, TypeError, ValueError, OverflowError):
        raise InputError(f"{path}: its corners or poses are malformed") from None
    _check_corners(obs, path)
    _check_poses(poses, obs, camera, path)
    return obs, poses["rvecs"], poses["tvecs"]


def _check_corners(obs, path) -> None:
    from ..calib.verdict import MAX_OUTSIDE_FRACTION, outside_image

    outside = outside_image(np.concatenate(obs.image_points), obs.image_size)
    if outside.mean() > MAX_OUTSIDE_FRACTION:  # as the verdict judges; a report drew them for 48 s
        raise InputError(f"{path}: image_points: {outside.sum()} of {outside.size} corners lie outside the "
                         f"{obs.image_size[0]}x{obs.image_size[1]} image of image_width / image_height")


def _check_poses(poses: dict, obs, camera, path) -> None:
    from ..calib.objective import ReprojectionObjective

    for name, values in poses.items():
        if len(values) != obs.n_views:
            raise InputError(f"{path}: {name}: {len(values)} poses for {obs.n_views} views")
        bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
        if bad.size:
            raise InputError(f"{path}: {name} of view {bad[0]} is not finite ({values[bad[0]].tolist()})")
    at_centre = np.flatnonzero(~np.any(poses["tvecs"], axis=1))
    if at_centre.size:
        raise InputError(f"{path}: tvecs of view {at_centre[0]} is (0, 0, 0): the board at the camera's centre")
    residuals = ReprojectionObjective(obs, poses["rvecs"], poses["tvecs"], model=camera.model).residuals(camera.params)
    unseen = np.flatnonzero(~np.isfinite(residuals).all(axis=1))
    if unseen.size:
        raise InputError(f"{path}: rvecs / tvecs put {unseen.size} corners where the {camera.model.name} model "
                         "projects nothing (behind the camera?)")


def _with_covariance(path, full, camera, obs, rvecs, tvecs):
    from types import SimpleNamespace

    from ..calib.refine import weights_of
    from .calibfile import record_weighting

    sqrt_weight = None if obs is None else weights_of(record_weighting(full, path), obs)
    covariance, sigma, source = None, None, "none"
    stored = None if full is None else full.get("uncertainty_covariance")
    undetermined = []
    if stored is not None:
        stored_sigma = sigma_node(full, "uncertainty_sigma_px", path)
        try:
            covariance = check_covariance(stored, camera, f"{path}: uncertainty_covariance")
            sigma = stored_sigma
            source = "the file's uncertainty_covariance"
        except InputError:
            if obs is None or not is_covariance_shaped(stored, camera):
                raise
            # an older uwcalib stored round-off of an undetermined direction (negative variances)
            source = "recomputed from the file's corners (its uncertainty_covariance is not positive semi-definite)"
    if obs is not None and (covariance is None):
        computed = calibration_covariance(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
        covariance, sigma = computed["covariance"], computed["sigma_px"]
        undetermined = computed["undetermined"]
        if source == "none":
            source = "recomputed from the file's corners"
    elif obs is not None:
        undetermined = undetermined_parameters(obs, camera, rvecs, tvecs, sqrt_weight=sqrt_weight)
    return SimpleNamespace(camera=camera, covariance=covariance, sigma_px=sigma, obs=obs, rvecs=rvecs, tvecs=tvecs,
                           source=source, path=path, sqrt_weight=sqrt_weight, undetermined=undetermined, record=full)
