"""A rig in the files other stereo tools read, and back: a ROS stereo pair of camera_info files
(``camera_calibration``'s ``left.yaml`` / ``right.yaml``, rectified) and a Kalibr camchain
(``camchain.yaml``: ``cam0``, ``cam1``, … with ``T_cn_cnm1``, metres)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..models import Camera, get_model
from .result import Rig

#: Kalibr's names for uwcalib's lens models: (camera_model, distortion_model)
KALIBR_MODELS = {"opencv5": ("pinhole", "radtan"), "kb4": ("pinhole", "equidistant"), "ds": ("ds", "none")}


# --- ROS stereo pair ----------------------------------------------------------------------------

def ros_pair(rig) -> dict[str, str]:
    """``{name: camera_info text}`` of a rectified pinhole pair: each camera's K and D with its
    rectification ``R1``/``R2`` and projection ``P1``/``P2`` (``cv2.stereoRectify``), as ROS's
    stereo_image_proc reads them."""
    from ..outputs.calibfile import camera_info_text
    from .rectify import rectification

    nodes = rectification(rig)
    return {name: camera_info_text(rig.cameras[name], name, nodes[f"R{k + 1}"], nodes[f"P{k + 1}"])
            for k, name in enumerate(rig.names)}


def read_ros_pair(left, right) -> Rig:
    """The rig of a ROS stereo pair of camera_info files (the first the reference): each camera
    from its K and D; the right camera's pose from the rectifications and the baseline in P2
    (x_right = R2ᵀ (R1 x_left + (P2[0, 3] / P2[0, 0], 0, 0)))."""
    from ..outputs.calibfile import camera_from_record, load

    if Path(left).resolve() == Path(right).resolve():
        raise InputError(f"{left}: the same camera_info file twice; give the left and the right camera's")
    records = []
    for path in (left, right):
        if _regular_file(Path(path)).read_bytes()[:5] == b"%YAML":
            raise InputError(f"{path}: an OpenCV FileStorage file (a calibration or a rig), not a ROS camera_info file")
        record = load(path)
        if record.get("format") != "ros":
            raise InputError(f"{path}: not a ROS camera_info file")
        records.append(record)
    # each camera's name, else its file's; two named alike (ROS's head_camera.yaml in two folders):
    # their files' names, else cam0 and cam1
    names = [str(r.get("camera_name") or Path(p).stem) for r, p in zip(records, (left, right))]
    if names[0] == names[1]:
        names = [Path(left).stem, Path(right).stem] if Path(left).stem != Path(right).stem else ["cam0", "cam1"]
    cameras = {n: camera_from_record(r, p) for n, r, p in zip(names, records, (left, right))}
    rectified = {n: _ros_matrices(Path(p)) for n, p in zip(names, (left, right))}
    (R1, P1), (R2, P2) = rectified.values()
    if abs(P1[0, 3]) > 1e-9 * abs(P1[0, 0]) or abs(P2[0, 0]) <= 0:
        raise InputError(f"{left}, {right}: not a rectified stereo pair (P1 has a translation, or P2 no focal length)")
    if abs(P2[0, 3]) <= 1e-9 * abs(P2[0, 0]) and abs(P2[1, 3]) <= 1e-9 * abs(P2[0, 0]):
        raise InputError(f"{right}: no baseline in its projection matrix P: two monocular camera_info files, not "
                         "a stereo pair (ROS's stereo calibration writes the right camera's P with -fx·baseline)")
    shift = np.array([P2[0, 3] / P2[0, 0], P2[1, 3] / P2[0, 0], 0.0])
    R = R2.T @ R1
    t = R2.T @ shift
    names = list(cameras)
    return Rig(names=names, cameras=cameras, extrinsics={names[0]: (np.eye(3), np.zeros(3)), names[1]: (R, t)},
               rms=float("nan"))


def _regular_file(path: Path) -> Path:
    """``path`` when it is a regular file (a FIFO would block the read), else :class:`InputError`."""
    if not path.is_file():
        raise InputError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    return path


def _ros_matrices(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from ..core.files import plain_yaml

    data = plain_yaml(_regular_file(path).read_text(), str(path))
    try:
        R = np.asarray(data["rectification_matrix"]["data"], float).reshape(3, 3)
        P = np.asarray(data["projection_matrix"]["data"], float).reshape(3, 4)
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{path}: no valid rectification_matrix / projection_matrix") from None
    if not (np.isfinite(R).all() and np.isfinite(P).all()):
        raise InputError(f"{path}: NaN or infinite rectification or projection")
    return R, P


# --- Kalibr camchain ----------------------------------------------------------------------------

def _kalibr_camera(camera, name: str) -> dict:
    model = camera.model
    if model.housing is not None or model.name not in KALIBR_MODELS:
        raise InputError(f"kalibr: camera {name} is {model.name}; Kalibr's camchain takes opencv5 (radtan), kb4 "
                         "(equidistant) or ds", param="kalibr")
    fx, fy, u0, v0 = (float(v) for v in camera.params[:4])
    camera_model, distortion_model = KALIBR_MODELS[model.name]
    if model.name == "opencv5":
        k1, k2, k3, p1, p2 = (float(v) for v in camera.params[4:9])
        if k3 != 0.0:
            raise InputError(f"kalibr: camera {name} has k3 = {k3:.3g}; Kalibr's radtan has no k3, so a camchain "
                             "would project otherwise (use the rig file, the ROS pair, or --model kb4)", param="kalibr")
        intrinsics, coefficients = [fx, fy, u0, v0], [k1, k2, p1, p2]
    elif model.name == "kb4":
        intrinsics, coefficients = [fx, fy, u0, v0], [float(v) for v in camera.params[4:8]]
    else:  # ds: Kalibr's order xi, alpha, fu, fv, pu, pv
        intrinsics, coefficients = [float(camera.params[4]), float(camera.params[5]), fx, fy, u0, v0], []
    return {"camera_model": camera_model, "intrinsics": intrinsics, "distortion_model": distortion_model,
            "distortion_coeffs": coefficients, "resolution": [int(v) for v in camera.image_size],
            "rostopic": f"/{name}/image_raw"}


def kalibr_camchain(rig, metres_per_unit: float) -> str:
    """Kalibr's ``camchain.yaml`` of the rig: ``cam0`` (the reference), ``cam1``, … with each
    camera's model and ``T_cn_cnm1`` (the previous camera's frame to this one's, 4×4, metres:
    the rig's lengths are in the board's unit, ``metres_per_unit`` metres each)."""
    import yaml

    if not (np.isfinite(metres_per_unit) and metres_per_unit > 0):
        raise InputError(f"metres_per_unit {metres_per_unit!r}: the metres of one unit of the square must be positive")
    chain, previous = {}, np.eye(4)
    for k, name in enumerate(rig.names):
        entry = _kalibr_camera(rig.cameras[name], name)
        R, t = rig.extrinsics[name]
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = R, np.asarray(t, float) * metres_per_unit  # first camera → this one
        if k:
            entry["T_cn_cnm1"] = (pose @ np.linalg.inv(previous)).tolist()
        previous = pose
        chain[f"cam{k}"] = {"camera_name": name, **entry}
    return "# Kalibr camchain, written by uwcalib\n" + yaml.safe_dump(chain, sort_keys=False)


def read_kalibr(path, metres_per_unit: float = 0.001) -> Rig:
    """The rig of a Kalibr camchain (lengths converted to the board's unit: metres /
    ``metres_per_unit``, millimetres by default)."""
    from ..core.files import plain_yaml
    from ..outputs.calibfile import parameter_vector
    from ..outputs.nodes import image_side

    path = Path(path)
    data = plain_yaml(_regular_file(path).read_text(), str(path))
    if not isinstance(data, dict) or "cam0" not in data:
        raise InputError(f"{path}: not a Kalibr camchain (no cam0)")
    names, cameras, extrinsics, pose = [], {}, {}, np.eye(4)
    try:
        for k in range(len(data)):
            entry = data.get(f"cam{k}")
            if entry is None:
                break
            model = next((m for m, kinds in KALIBR_MODELS.items()
                          if kinds == (entry["camera_model"], entry["distortion_model"])), None)
            if model is None:
                raise InputError(f"{path}: cam{k}: {entry['camera_model']} / {entry['distortion_model']} is not a "
                                 "model uwcalib reads (pinhole radtan, pinhole equidistant, ds none)")
            i, d = list(entry["intrinsics"]), list(entry["distortion_coeffs"])  # numbers: parameter_vector checks
            values = {"opencv5": lambda: [*i, d[0], d[1], 0.0, d[2], d[3]], "kb4": lambda: [*i, *d],
                      "ds": lambda: [i[2], i[3], i[4], i[5], i[0], i[1]]}[model]()
            lens = get_model(model)
            params = parameter_vector(dict(zip(lens.param_names, values)), lens, f"{path}: cam{k}")
            name = str(entry.get("camera_name") or f"cam{k}")
            if k:
                pose = np.asarray(entry["T_cn_cnm1"], float).reshape(4, 4) @ pose
            names.append(name)
            width, height = entry["resolution"]
            cameras[name] = Camera(lens, params, (image_side(width, "resolution", f"{path}: cam{k}"),
                                                  image_side(height, "resolution", f"{path}: cam{k}")))
            extrinsics[name] = (pose[:3, :3].copy(), pose[:3, 3] / metres_per_unit)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"{path}: a camchain node is missing or malformed ({type(exc).__name__}: {exc})") from None
    return Rig(names=names, cameras=cameras, extrinsics=extrinsics, rms=float("nan"))
