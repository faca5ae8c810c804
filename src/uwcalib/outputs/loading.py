"""A calibration file loaded with what the projection uncertainty needs (``uwcalib uncertainty``,
``compare``, ``advise``, the report)."""

from __future__ import annotations

import numpy as np

from ..calib.uncertainty import (calibration_covariance, check_covariance, is_covariance_shaped,
                                 undetermined_parameters)
from ..core.errors import InputError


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
    from types import SimpleNamespace

    from .calibfile import camera_from_record, load, record_observations, record_weighting

    try:
        record = load(path)
        camera = camera_from_record(record, path)
    except InputError as exc:  # every message names the file (a model's own check does not)
        raise InputError(str(exc) if str(exc).startswith(str(path)) else f"{path}: {exc}") from None
    full = None if record.get("format") == "ros" else record  # load() keeps every node of a uwcalib file
    obs = rvecs = tvecs = None
    try:
        if full is not None and full.get("image_points") and full.get("rvecs") is not None:
            obs = record_observations(full, camera.image_size)
            rvecs = np.asarray(full["rvecs"], float).reshape(-1, 3)
            tvecs = np.asarray(full["tvecs"], float).reshape(-1, 3)
            if len(rvecs) != obs.n_views or len(tvecs) != obs.n_views:
                raise InputError(f"{path}: {len(rvecs)} poses for {obs.n_views} views")
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{path}: its corners or poses are malformed") from None
    from ..calib.refine import weights_of

    sqrt_weight = None if obs is None else weights_of(record_weighting(full), obs)
    covariance, sigma, source = None, None, "none"
    stored = None if full is None else full.get("uncertainty_covariance")
    undetermined = []
    if stored is not None:
        try:
            covariance = check_covariance(stored, camera, f"{path}: uncertainty_covariance")
            sigma = float(full.get("uncertainty_sigma_px", float("nan")))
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
