"""Calibration files: OpenCV FileStorage YAML (read back by ``cv2.FileStorage``) and JSON.

Nodes (both formats): ``camera_model`` (``opencv5``, ``opencv8``, ``kb4``, ``ds``) and
``parameters`` (the model's named parameters, a map), ``image_width``, ``image_height``,
``camera_matrix`` (3×3), ``distortion_coefficients`` where the model is OpenCV's (1×5, OpenCV order
k1, k2, p1, p2, k3 for opencv5; 1×8 for opencv8; ``cv2.fisheye``'s 1×4 for kb4), ``rms`` (OpenCV's
metric), the
provenance ``optimizer``, ``metric`` (the fitness the optimiser minimised), ``iterations``,
``seed``, ``uwcalib_version``, and more: ``theta`` (paper order), the error under every metric
(``error_sum``, ``error_mean``, ``error_rms``, ``error_tutorial``), Zhang's, the evaluations used,
the search box and coordinates, per-view RMS with the view names, and the detection report; for the
projection uncertainty (``uwcalib uncertainty``): ``uncertainty_covariance`` ((D+6)² — the lens
parameters with the poses marginalised, then the 6 frame-shift terms; :mod:`uwcalib.uncertainty`),
``uncertainty_names``, ``uncertainty_sigma_px`` (the corner noise σ in it) and ``uncertainty_method``.

Files are written whole or not at all: to a temporary file in the same folder, then renamed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from .nodes import image_side_node, number_node, shown
from ..calib.objective import METRICS
from ..core.files import _umask, atomic_write, check_output_path, ensure_folder  # moved; still importable from here
from ..core.files import NotInFormat, plain_json, plain_yaml, refuse_duplicated_filestorage_key


def _version() -> str:
    from ..core.version import __version__

    return __version__


def result_record(result, working_distance: float | None = None) -> dict:
    """Plain-Python description of a :class:`~uwcalib.pipeline.CalibrationResult`.

    A housing's exact model is ``camera_model`` + ``parameters``; its ``camera_matrix`` and
    ``distortion_coefficients`` are OpenCV's pinhole fitted to it at ``working_distance`` (default:
    the boards' median depth), for tools that read only those (``opencv_approximation`` says so)."""
    record = {
        "camera_model": result.model,
        "parameters": {name: float(v) for name, v in zip(result.param_names, result.theta)},
        "image_width": int(result.image_size[0]),
        "image_height": int(result.image_size[1]),
        "camera_matrix": result.camera_matrix.tolist(),
    }
    if result.housing is None:
        record.update(distortion_nodes(result.camera))
    else:
        from ..calib.housings import working_distance as median_distance

        record.update(approximation_nodes(result.camera, float(working_distance) if working_distance
                                          else median_distance(result)))
        record["housing"] = result.housing["kind"]
        record["pinhole_rms_same_views"] = float(result.housing["pinhole_rms"])
        record["air_views"] = int(result.housing["air_views"])
        if "air_rms" in result.housing:
            record["air_rms"] = float(result.housing["air_rms"])
        if result.housing.get("std_jackknife") is not None:
            record["std_jackknife"] = np.asarray(result.housing["std_jackknife"]).tolist()
        record["not_identifiable"] = list(result.housing["not_identifiable"])
    record.update({
        "rms": float(result.rms),
        "optimizer": result.optimizer,
        "metric": result.metric,
        "iterations": -1 if result.iterations is None else int(result.iterations),
        "seed": -1 if result.seed is None else int(result.seed),
        "uwcalib_version": _version(),
        "theta_names": list(result.param_names),
        "theta": result.theta.tolist(),
        "free_parameters": [n for n, f in zip(result.param_names, result.camera.free) if f],
    })
    for m in METRICS:
        record[f"error_{m}"] = float(result.metrics[m])
    if result.zhang is not None:
        for m in METRICS:
            record[f"zhang_error_{m}"] = float(result.zhang_metrics[m])
        record["zhang_theta"] = result.zhang.theta.tolist()
        record["zhang_method"] = result.zhang.method
    if result.model_warnings:
        record["model_warnings"] = list(result.model_warnings)
    if result.model_selection:
        record["model_selection"] = [f"{r['model']}: held-out rms {r['held_out_rms']:.6g} px, rms {r['rms']:.6g} px"
                                     for r in result.model_selection]
    record.update(
        nfev=int(result.nfev),
        nit=int(result.nit),
        max_evaluations=-1 if result.max_evaluations is None else int(result.max_evaluations),
        population=-1 if result.population is None else int(result.population),
        coordinates=result.coordinates or "",
        bounds=result.bounds_name or "",
        stop_reason=result.stop_reason,
        objective=result.objective,
        init=result.init,
        refined=int(result.refined),
        robust_sigma=float(result.robust_sigma),
        n_outliers=len(result.outliers),
        n_rejected=len(result.rejected),
    )
    if result.bounds is not None:
        record["lower_bounds"] = np.asarray(result.bounds[0]).tolist()
        record["upper_bounds"] = np.asarray(result.bounds[1]).tolist()
    if result.ground_truth is not None:
        for key, value in result.ground_truth.items():
            record[f"ground_truth_{key}"] = float("nan") if value is None else float(value)
    if result.std_theta is not None:
        record["std_theta"] = np.asarray(result.std_theta).tolist()
    covariance = result.covariance
    if covariance is not None:  # the projection uncertainty's inputs (uwcalib.uncertainty)
        record["uncertainty_covariance"] = np.asarray(covariance["covariance"], float).tolist()
        record["uncertainty_names"] = list(covariance["names"])
        record["uncertainty_sigma_px"] = float(covariance["sigma_px"])
        record["uncertainty_method"] = covariance["method"]
    record["view_flags"] = [" / ".join(v["flags"]) for v in result.views]
    record["view_sharpness_px"] = [float(v["sharpness_px"]) for v in result.views]
    record["view_corner_sigma_px"] = [float(v.get("corner_sigma_px", float("nan"))) for v in result.views]
    record["coverage_empty_cells"] = len(result.coverage.get("empty_cells", []))
    record["coverage_fraction"] = float(result.coverage.get("covered_fraction", float("nan")))
    if result.validation is not None:
        record["validation_folds"] = int(result.validation["folds"])
        record["validation_held_out_rms"] = float(result.validation["held_out_rms"])
    if result.dropped_views:
        record["dropped_views"] = [v["name"] for v in result.dropped_views]
        record["rms_before_drop"] = float(result.before_drop["rms"])
    record["refine_note"] = result.refine_note
    if result.weighting is not None:
        record["corner_weights"] = result.weighting["weights"]
        record["corner_weights_floor_px"] = float(result.weighting["floor_px"])
    record["view_names"] = list(result.view_names)
    record["per_view_rms"] = np.asarray(result.per_view_rms).tolist()
    record["detection"] = [r.as_dict() for r in result.detection]
    # enough to redraw the report later (uwcalib report): the history, poses and corners
    record["history"] = np.asarray(result.history, dtype=float).tolist()
    record["rvecs"] = np.asarray(result.rvecs, dtype=float).tolist()
    record["tvecs"] = np.asarray(result.tvecs, dtype=float).tolist()
    if result.object_points is not None:
        record["object_points"] = [np.asarray(p, float).tolist() for p in result.object_points]
        record["image_points"] = [np.asarray(p, float).tolist() for p in result.image_points]
        if result.corner_sigma:
            record["corner_sigma"] = [np.asarray(s, float).tolist() for s in result.corner_sigma]
    # the verdict, so that the commands reading the file refuse one it rejects, whoever saved it
    from ..calib.verdict import verdict_of

    verdict = verdict_of(result)
    record["verdict"] = str(verdict)
    record["verdict_ok"] = int(verdict.ok)
    return record


def to_yaml(record: dict) -> str:
    """OpenCV FileStorage YAML text of a :func:`result_record`."""
    import cv2

    fs = cv2.FileStorage("calib.yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML)
    for key, value in record.items():
        if key == "camera_matrix":
            fs.write(key, np.asarray(value, dtype=np.float64).reshape(3, 3))
        elif key == "parameters":
            fs.startWriteStruct(key, cv2.FileNode_MAP)
            for name, v in value.items():
                fs.write(name, float(v))
            fs.endWriteStruct()
        elif key in ("distortion_coefficients", FISHEYE_NODE):
            fs.write(key, np.asarray(value, dtype=np.float64).reshape(1, -1))
        elif key in ("theta", "zhang_theta", "lower_bounds", "upper_bounds", "per_view_rms", "std_theta",
                     "view_sharpness_px", "view_corner_sigma_px"):
            fs.write(key, np.asarray(value, dtype=np.float64).reshape(1, -1))
        elif key == "uncertainty_covariance":
            fs.write(key, np.asarray(value, dtype=np.float64))
        elif key in ("rvecs", "tvecs"):
            fs.write(key, np.asarray(value, dtype=np.float64).reshape(-1, 3))
        elif key == "history":
            fs.write(key, np.asarray(value, dtype=np.float64).reshape(1, -1) if len(value) else np.zeros((1, 0)))
        elif key in ("object_points", "image_points", "corner_sigma"):
            fs.startWriteStruct(key, cv2.FileNode_SEQ)
            for points in value:
                fs.write("", np.asarray(points, dtype=np.float64).reshape(len(points), -1))
            fs.endWriteStruct()
        elif key in ("theta_names", "view_names", "view_flags", "dropped_views", "free_parameters", "model_warnings",
                     "model_selection", "uncertainty_names"):
            fs.startWriteStruct(key, cv2.FileNode_SEQ)
            for name in value:
                fs.write("", _utf8(name))
            fs.endWriteStruct()
        elif key == "detection":
            fs.startWriteStruct(key, cv2.FileNode_SEQ)
            for entry in value:
                fs.startWriteStruct("", cv2.FileNode_MAP)
                for k, v in entry.items():
                    fs.write(k, _utf8(v))
                fs.endWriteStruct()
            fs.endWriteStruct()
        elif isinstance(value, (bool, np.bool_)):
            fs.write(key, int(value))
        elif isinstance(value, (int, np.integer)):
            fs.write(key, _int_node(value))
        elif isinstance(value, float):
            fs.write(key, float(value))
        else:
            fs.write(key, _utf8(value))
    return fs.releaseAndGetString()


def _int_node(value):
    """An integer as FileStorage can hold it: the int where it fits FileStorage's 32 bits, else a
    double where that is exact (a bigger int would be written as `true`), else its digits."""
    value = int(value)
    if -2**31 <= value < 2**31:
        return value
    return float(value) if abs(value) <= 2**53 else str(value)


def _utf8(value) -> str:
    """``str(value)`` as valid UTF-8: a file name that is not (its bytes decoded with
    surrogateescape) gets its undecodable bytes as ``\\xff`` (FileStorage crashed on them)."""
    return str(value).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


#: ``distortion_model`` of a file: ROS's names where ROS has one
DISTORTION_MODELS = {"opencv5": "plumb_bob", "opencv8": "rational_polynomial", "kb4": "equidistant",
                     "ds": "double_sphere"}
#: the node holding cv2.fisheye's D (k1 k2 k3 k4) of a kb4 file: not ``distortion_coefficients``,
#: which cv2.undistort's users read and would take for k1 k2 p1 p2
FISHEYE_NODE = "fisheye_distortion_coefficients"


def distortion_nodes(camera) -> dict:
    """A bare lens's distortion nodes: ``distortion_model`` and its coefficients under the node the
    matching OpenCV functions read — ``distortion_coefficients`` for the pinhole models
    (``cv2.undistort``, ``calibrateCamera``), :data:`FISHEYE_NODE` for kb4 (``cv2.fisheye``), none
    for the double sphere (OpenCV has no such model)."""
    nodes = {"distortion_model": DISTORTION_MODELS[camera.model.name]}
    if camera.model.opencv == "pinhole":
        nodes["distortion_coefficients"] = np.asarray(camera.to_opencv()[1], float).tolist()
    elif camera.model.opencv == "fisheye":
        nodes[FISHEYE_NODE] = np.asarray(camera.to_opencv()[1], float).tolist()
    return nodes


def opencv_distortion(record: dict, model) -> tuple[str, object]:
    """(the node, the OpenCV distortion vector or None) a file holds for ``model``: kb4's under
    :data:`FISHEYE_NODE` (or, in older files, ``distortion_coefficients``)."""
    node = FISHEYE_NODE if model.opencv == "fisheye" and record.get(FISHEYE_NODE) is not None \
        else "distortion_coefficients"
    return node, record.get(node)


def approximation_nodes(camera, distance: float) -> dict:
    """The nodes a housing's file carries for OpenCV-only readers: ``camera_matrix`` and
    ``distortion_coefficients`` of the opencv5 pinhole fitted to ``camera`` at depth ``distance``."""
    from ..calib.housings import pinhole_approximation

    approx, approx_rms = pinhole_approximation(camera, distance)
    K, dist = approx.to_opencv()
    return {"camera_matrix": K.tolist(), "distortion_model": "plumb_bob", "distortion_coefficients": dist.tolist(),
            "working_distance": float(distance),
            "opencv_approximation": (
                f"camera_matrix and distortion_coefficients are an opencv5 pinhole fitted to this {camera.model.name} "
                f"camera at depth {distance:.6g} (rms {approx_rms:.3g} px over the image); exact only there. The exact "
                "model: camera_model and parameters")}


def save(result, path) -> None:
    """Write ``result`` to ``path``: JSON if it ends in ``.json``, else OpenCV YAML."""
    path = check_output_path(path)
    record = result_record(result)
    if path.suffix.lower() == ".json":
        atomic_write(path, json.dumps(record, indent=2) + "\n")
    else:
        atomic_write(path, to_yaml(record))


def load_full(path) -> dict:
    """Every node of a uwcalib calibration file (YAML or JSON) as Python values / arrays."""
    path = _check_calibration_file(path)
    if path.suffix.lower() == ".json":
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a JSON calibration file") from None
        data = plain_json(text, str(path), "a JSON calibration file")
        if not isinstance(data, dict):
            raise InputError(f"{path}: a JSON calibration file is an object, got {type(data).__name__}")
        return data
    try:
        return _read_filestorage(path)
    except InputError:
        raise
    except Exception:  # cv2 raises cv2.error, SystemError or worse on truncated / garbage files
        raise InputError(f"{path}: a corrupt or truncated OpenCV FileStorage file") from None


#: calibration files larger than this are refused unread (a uwcalib file with every corner of
#: 100 views is ~2 MB)
MAX_CALIBRATION_BYTES = 64 * 1024 * 1024


def record_observations(record: dict, image_size, names=(), report=()):
    """The :class:`~uwcalib.observations.Observations` a calibration record keeps (its
    ``object_points``, ``image_points`` and, where written, the detector's ``corner_sigma``)."""
    from ..core.observations import Observations

    sigma = record.get("corner_sigma") or []
    return Observations([np.asarray(p, float).reshape(-1, 3) for p in record["object_points"]],
                        [np.asarray(p, float).reshape(-1, 2) for p in record["image_points"]], tuple(image_size),
                        list(names), list(report), corner_sigma=[np.asarray(v, float).reshape(-1) for v in sigma])


def record_weighting(record: dict, where="calibration") -> dict | None:
    """A record's corner weighting (``{"weights", "floor_px"}``, as ``CalibrationResult.weighting``), or None."""
    if not record.get("corner_weights"):
        return None
    return {"weights": str(record["corner_weights"]),
            "floor_px": number_node(record, "corner_weights_floor_px", where, 0.0)}


def _check_calibration_file(path) -> Path:
    from ..core.safety import path_text

    path = Path(path_text(path))
    if not path.is_file():
        raise InputError(f"{path}: no such calibration file" if not path.exists() else
                         f"{path}: not a regular file")
    size = path.stat().st_size
    if size == 0:
        raise InputError(f"{path}: an empty file, not a calibration")
    if size > MAX_CALIBRATION_BYTES:
        raise InputError(f"{path}: {size} bytes, above the {MAX_CALIBRATION_BYTES} byte limit of a calibration file")
    return path


def _read_filestorage(path: Path) -> dict:
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise InputError(f"{path}: not an OpenCV FileStorage file")
    out = {}
    root = fs.root()
    refuse_duplicated_filestorage_key(root, str(path))
    for key in root.keys():
        node = fs.getNode(key)
        if key == "parameters" and node.isMap():  # the model's named parameters: numbers, nothing else
            out[key] = {}
            for name in node.keys():
                item = node.getNode(name)
                if not (item.isReal() or item.isInt()):  # .real() of a quoted "533.7" is 1.8e308
                    raise InputError(f"{path}: parameters/{name} is not a number ({item.string()!r})")
                out[key][name] = item.real()
            continue
        if node.isMap():  # an !!opencv-matrix is a map
            mat = node.mat()
            if mat is not None:
                out[key] = mat
            continue
        if node.isSeq():
            items = [node.at(i) for i in range(node.size())]
            if key == "detection":
                out[key] = [{k: item.getNode(k).string() for k in item.keys()} for item in items]
            elif items and items[0].isString():
                out[key] = [item.string() for item in items]
            elif items and all(item.isInt() or item.isReal() for item in items):  # numbers: each node names its check
                out[key] = [item.real() for item in items]
            else:
                out[key] = [item.mat() for item in items]
        elif node.isString():
            out[key] = node.string()
        elif node.isInt() or node.isReal():
            out[key] = node.real()
        else:
            mat = node.mat()
            out[key] = None if mat is None else mat
    fs.release()
    return out


def recorded_verdict(path) -> tuple[bool, str] | None:
    """(ok, text) of the verdict ``uwcalib calibrate`` recorded in a calibration file (its
    ``verdict_ok`` and ``verdict`` nodes), None for a file without one (ROS, other tools)."""
    path = Path(path)
    if not path.is_file():  # a FIFO or a device would block the read: the command's own reader refuses it
        return None
    try:
        if path.suffix.lower() != ".json" and not path.read_bytes()[:5] == b"%YAML":
            return None
        record = load_full(path)
    except (InputError, OSError):
        return None  # the command's own reader names what is wrong with the file
    return verdict_in(record)


def verdict_in(record: dict) -> tuple[bool, str] | None:
    """(ok, text) of the verdict recorded in a calibration record (``verdict_ok`` exactly 1, and
    ``verdict``), None when it holds none."""
    ok = record.get("verdict_ok")
    if ok is None:
        return None
    text = record.get("verdict")
    return bool(isinstance(ok, (int, float)) and not isinstance(ok, bool) and ok == 1), str(text if text else "not ok")


def ros_camera_info(result, camera_name: str = "camera") -> str:
    """ROS ``camera_info`` YAML (the ``ost.yaml`` layout of camera_calibration) of a calibration:
    :func:`camera_info_text` of its camera, a monocular one."""
    return camera_info_text(result.camera, camera_name)


def camera_info_text(camera, camera_name: str = "camera", rectification=None, projection=None) -> str:
    """ROS ``camera_info`` YAML of ``camera``: the model's ``distortion_model`` (opencv5
    ``plumb_bob``, opencv8 ``rational_polynomial``, kb4 ``equidistant``); ``rectification`` (3, 3)
    and ``projection`` (3, 4) of one camera of a rectified stereo pair, or identity and [K | 0]
    (a monocular camera)."""
    model = camera.model
    if model.ros is None:
        raise InputError(f"ros: ROS camera_info has no {model.name} distortion model "
                         "(use opencv5, opencv8 or kb4)", param="ros")
    K, dist = camera.to_opencv()
    R = np.eye(3) if rectification is None else np.asarray(rectification, float)
    P = np.hstack([K, np.zeros((3, 1))]) if projection is None else np.asarray(projection, float)

    def matrix(name, rows, cols, values):
        data = ", ".join(repr(float(v)) for v in np.asarray(values, float).ravel())
        return f"{name}:\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n"

    dist = np.asarray(dist, float).ravel()
    return (f"# ROS camera_info, written by uwcalib {_version()}\n"
            f"image_width: {int(camera.image_size[0])}\nimage_height: {int(camera.image_size[1])}\n"
            f"camera_name: {camera_name}\n" + matrix("camera_matrix", 3, 3, K)
            + f"distortion_model: {model.ros}\n"
            + matrix("distortion_coefficients", 1, len(dist), dist)
            + matrix("rectification_matrix", 3, 3, R) + matrix("projection_matrix", 3, 4, P))


def save_ros(result, path, camera_name: str = "camera") -> None:
    atomic_write(check_output_path(path), ros_camera_info(result, camera_name))


def _load_ros(text: str, path: Path) -> dict | None:
    """A ROS camera_info YAML → the :func:`load` record, or None when it is not one."""
    try:  # aliases (an alias bomb of a few hundred bytes expands to gigabytes) and duplicated keys refused
        data = plain_yaml(text, str(path), "a calibration file")
    except NotInFormat:
        return None
    if not isinstance(data, dict) or "camera_matrix" not in data or not isinstance(data["camera_matrix"], dict):
        return None
    try:
        K = np.asarray(data["camera_matrix"]["data"], float).reshape(3, 3)
        dist = np.asarray(data["distortion_coefficients"]["data"], float).ravel()
    except (KeyError, TypeError, ValueError, OverflowError):
        raise InputError(f"{path}: a camera_info file without a valid camera_matrix / distortion_coefficients") from None
    ros_model = data.get("distortion_model", "plumb_bob")
    if ros_model not in ("plumb_bob", "rational_polynomial", "equidistant"):
        raise InputError(f"{path}: distortion_model {ros_model!r}: uwcalib reads plumb_bob, rational_polynomial "
                         "and equidistant")
    return {"camera_matrix": K, "distortion_coefficients": dist, "image_width": data.get("image_width"),
            "image_height": data.get("image_height"), "rms": None, "camera_name": data.get("camera_name"),
            "format": "ros", "camera_model": "kb4" if ros_model == "equidistant" else None}


def load(path) -> dict:
    """Read a calibration file (OpenCV YAML, JSON or ROS camera_info) → dict with at least
    ``camera_model``, ``params`` (the model's vector), ``camera_matrix`` (3, 3),
    ``distortion_coefficients`` (OpenCV's, or None for a model OpenCV lacks), ``image_width``,
    ``image_height``, ``rms``. Files without a ``camera_model`` node (uwcalib before the
    model-generic core, other tools) are opencv5 (opencv8 with 8 non-zero coefficients)."""
    path = _check_calibration_file(path)
    record = None
    if path.suffix.lower() != ".json":
        text = path.read_text(errors="replace")
        if not text.lstrip().startswith("%YAML"):
            record = _load_ros(text, path)
    if record is None:
        record = load_full(path)
    from ..models import get_model

    for key in ("image_width", "image_height", "rms"):
        record.setdefault(key, None)
    name = record.get("camera_model")
    if name is None:
        dist = record.get("distortion_coefficients")
        try:
            flat = np.asarray(dist, float).ravel() if dist is not None else np.zeros(0)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{path}: distortion_coefficients must be a list of numbers") from None
        name = "opencv8" if flat.size > 5 and np.any(flat[5:] != 0) else "opencv5"
    try:
        model = get_model(name)
    except InputError as exc:
        raise InputError.within(f"{path}: ", exc) from None
    except (KeyError, TypeError, ValueError, AttributeError):
        raise InputError(f"{path}: camera_model {name!r} is not a model uwcalib knows") from None
    parameters = record.get("parameters")
    if isinstance(parameters, dict) and parameters:
        params = parameter_vector(parameters, model, path)
        _check_copies(record, model, params, path)
    else:
        _, dist = opencv_distortion(record, model)
        if record.get("camera_matrix") is None or dist is None:
            raise InputError(f"{path}: missing camera_matrix or distortion_coefficients")
        try:
            K = np.asarray(record["camera_matrix"], float).reshape(3, 3)
            dist = np.asarray(dist, float).ravel()
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{path}: camera_matrix must be 3x3 numbers") from None
        K = _camera_matrix(K, path)
        try:
            params = model.from_opencv(K, dist)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{path}: distortion_coefficients do not fit the {model.name} model") from None
    record["camera_model"] = model.name
    record["params"] = params
    record["camera_matrix"] = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    record["distortion_coefficients"] = model.to_opencv(params)[1] if model.opencv else None
    _check_loaded(record, path)
    return record


#: a focal length or principal point beyond this (px) is refused (1e300 gave black images)
MAX_PIXEL_PARAMETER = 1e7


#: parameter names of older files → today's
OLD_PARAMETER_NAMES = {"cx": "u0", "cy": "v0"}


def parameter_vector(parameters: dict, model, where) -> np.ndarray:
    """The model's parameter vector (D,) of a file's ``parameters`` map, read strictly: every
    parameter present and a number (a quoted ``"533.7"``, which FileStorage reads as text, or a
    JSON ``true`` is refused), fx, fy, cx, cy within :data:`MAX_PIXEL_PARAMETER` px. ``where``
    begins every error (the file). ``cx``/``cy`` are read as ``u0``/``v0`` (files of uwcalib
    before one principal-point name for every model)."""
    parameters = dict(parameters)
    for old, new in OLD_PARAMETER_NAMES.items():
        if old in parameters and new not in parameters and new in model.param_names:
            parameters[new] = parameters.pop(old)
    for n in model.param_names:
        value = parameters.get(n)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            if n not in parameters:
                raise InputError(f"{where}: parameters of {model.name} must be {', '.join(model.param_names)}")
            raise InputError(f"{where}: parameters/{n} is not a number ({value!r})")
        if isinstance(value, (int, np.integer)) and not -2**1023 < value < 2**1023:  # no float holds 10**400
            raise InputError(f"{where}: parameters/{n} = {shown(value)} is beyond a float's range")
    params = np.array([float(parameters[n]) for n in model.param_names])
    for n, value in zip(model.param_names[:4], params[:4]):  # fx, fy, cx, cy: pixels
        if np.isfinite(value) and abs(value) > MAX_PIXEL_PARAMETER:
            raise InputError(f"{where}: parameters/{n} = {value:.4g} px is not a plausible value (at most "
                             f"{MAX_PIXEL_PARAMETER:g})")
    return params


def _camera_matrix(value, path) -> np.ndarray:
    """A file's 3x3 camera_matrix, refused unless it is [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]:
    a K[2,2] of 2 or -1 is not a normalised matrix, and would be read as if it were."""
    K = np.asarray(value, float).reshape(3, 3)
    expected_zero = [K[0, 1], K[1, 0], K[2, 0], K[2, 1]]
    if K[2, 2] != 1.0 or any(v != 0.0 for v in expected_zero):
        raise InputError(f"{path}: camera_matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (got "
                         f"K[2,2]={K[2, 2]:g}, skew/bottom row {[float(v) for v in expected_zero]})")
    return K


def _check_copies(record: dict, model, params, path) -> None:
    """A file holding the parameters twice (``parameters`` and the OpenCV nodes, which OpenCV
    reads): the two copies must agree — an edit of one is never silently ignored. A housing's
    OpenCV nodes are an approximation (``opencv_approximation``) and are not compared."""
    if record.get("opencv_approximation") or record.get("camera_matrix") is None:
        return
    try:
        K = _camera_matrix(record["camera_matrix"], path)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{path}: camera_matrix must be 3x3 numbers") from None
    mine = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    copies = [("camera_matrix", K, mine)]
    node, dist = opencv_distortion(record, model)
    if model.opencv and dist is not None:
        try:
            copies.append((node, np.asarray(dist, float).ravel(),
                           np.asarray(model.to_opencv(params)[1], float).ravel()))
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{path}: distortion_coefficients must be a list of numbers") from None
    for name, theirs, ours in copies:
        if theirs.shape != ours.shape or not np.allclose(theirs, ours, rtol=1e-9, atol=1e-12, equal_nan=False):
            raise InputError(f"{path}: {name} disagrees with the parameters node (two copies of the calibration, "
                             "one edited?); make them agree or delete one")


def _check_loaded(record: dict, path) -> None:
    """A calibration that can be used: finite parameters, positive focal lengths, a sane size."""
    params = np.asarray(record.get("params", []), dtype=float)
    if not np.isfinite(params).all() or not np.isfinite(record["camera_matrix"]).all():
        raise InputError(f"{path}: the calibration holds NaN or infinite parameters")
    if record["camera_matrix"][0, 0] <= 0 or record["camera_matrix"][1, 1] <= 0:
        raise InputError(f"{path}: focal lengths must be positive")
    K = record["camera_matrix"]
    for name, value in (("fx", K[0, 0]), ("fy", K[1, 1]), ("cx", K[0, 2]), ("cy", K[1, 2])):
        if abs(value) > MAX_PIXEL_PARAMETER:
            raise InputError(f"{path}: {name} = {value:.4g} px is not a plausible value (at most "
                             f"{MAX_PIXEL_PARAMETER:g})")
    for key in ("image_width", "image_height"):
        if record.get(key) is not None:
            record[key] = image_side_node(record, key, path)


def camera_from_record(record: dict, path=None):
    """The :class:`~uwcalib.models.Camera` of a :func:`load` record (its image size required)."""
    from ..models import Camera, get_model

    if not (record.get("image_width") and record.get("image_height")):
        raise InputError(f"{path or 'calibration'}: no image_width / image_height")
    model = get_model(record["camera_model"])
    return Camera(model, record["params"], (int(record["image_width"]), int(record["image_height"])),
                  free_mask(record, model, path or "calibration"))


def free_mask(record: dict, model, where="calibration"):
    """(D,) bool: the parameters the calibration estimated (its ``free_parameters`` node: names of
    the model's parameters), or None (all) for a file without it."""
    names = record.get("free_parameters")
    if names is None or (isinstance(names, list) and not names):
        return None
    known = set(model.param_names) | {old for old, new in OLD_PARAMETER_NAMES.items() if new in model.param_names}
    if not isinstance(names, list) or not all(isinstance(n, str) and n in known for n in names):
        raise InputError(f"{where}: free_parameters {shown(names)} must name parameters of {model.name} "
                         f"({', '.join(model.param_names)})")
    names = [OLD_PARAMETER_NAMES.get(n, n) for n in names]
    return [name in names for name in model.param_names]


def _install_writer() -> None:
    from ..calib import result

    result._FILE_WRITER["save"] = save  # CalibrationResult.save writes through it


_install_writer()
