"""Reading a rig file back: :func:`load_rig` (YAML or JSON, as :meth:`Rig.save` writes them)."""

from __future__ import annotations

import numpy as np

from ..calib.verdict import Verdict
from ..core.errors import InputError
from ..models import Camera, get_model
from ..outputs.calibfile import parameter_vector
from .files import read_record
from .result import Rig


def load_rig(path):
    """The :class:`~uwcalib.rig.Rig` of a rig file written by :meth:`Rig.save` (YAML or JSON):
    its cameras, extrinsics, rms and covariance (so :meth:`Rig.triangulate` gives covariances)."""
    record = read_record(path)
    try:
        names = [str(n) for n in record["rig_cameras"]]
        entries = {str(e["name"]): e for e in record["cameras"]}
        cameras, extrinsics, std = {}, {}, {}
        per_rms, sigma_b, sigma_r, views, shared = {}, {}, {}, {}, {}
        for name in names:
            e = entries[name]
            model = get_model(e["camera_model"])
            if not isinstance(e.get("parameters"), dict):
                raise InputError(f"camera {name}: no parameters map")
            params = parameter_vector(e["parameters"], model, f"camera {name}")  # strictly, as a calibration file
            free_names = e.get("free_parameters") or list(model.param_names)
            free = np.array([n in free_names for n in model.param_names])
            size = (int(e["image_width"]), int(e["image_height"]))
            cameras[name] = Camera(model, params, size, free)
            extrinsics[name] = (np.asarray(e["R"], float).reshape(3, 3), np.asarray(e["T"], float).reshape(3))
            std[name] = np.asarray(e.get("std_parameters", np.full(model.n_params, np.nan)), float).reshape(-1)
            per_rms[name] = float(e.get("rms", np.nan))
            views[name] = int(e.get("views", 0))
            shared[name] = int(e.get("shared_captures", 0))
            if name != names[0]:
                sigma_b[name] = float(e.get("sigma_baseline", np.nan))
                sigma_r[name] = float(e.get("sigma_rotation_deg", np.nan))
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: a rig file with a missing or malformed node ({type(exc).__name__}: {exc})") from None
    for name, cam in cameras.items():
        R, t = extrinsics[name]
        if not (np.isfinite(cam.params).all() and np.isfinite(R).all() and np.isfinite(t).all()):
            raise InputError(f"{path}: camera {name}: NaN or infinite parameters")
    covariance = None
    if record.get("rig_covariance") is not None:
        matrix = np.asarray(record["rig_covariance"], float)
        cov_names = [str(n) for n in record.get("rig_covariance_names", [])]
        if matrix.shape != (len(cov_names), len(cov_names)):
            raise InputError(f"{path}: rig_covariance is {matrix.shape}, for {len(cov_names)} names")
        covariance = {"matrix": matrix, "names": cov_names, "sigma_px": float(record.get("rig_sigma_px", np.nan))}
    text = str(record.get("verdict", ""))
    verdict = Verdict(text == "ok", [] if text == "ok" else [r for r in text.split("; ") if r])
    return Rig(names=names, cameras=cameras, extrinsics=extrinsics, rms=float(record.get("rms", np.nan)),
               per_camera_rms=per_rms, covariance=covariance, sigma_baseline=sigma_b, sigma_rotation_deg=sigma_r,
               std_params=std, verdict=verdict, views=views, shared_captures=shared)
