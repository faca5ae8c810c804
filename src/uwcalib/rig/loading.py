"""Reading files back: :func:`load_rig` (YAML or JSON, as :meth:`Rig.save` writes them), and
:func:`load` (``uwcalib.load``): the camera or the rig of any file uwcalib writes or reads."""

from __future__ import annotations

import numpy as np

from ..calib.verdict import Verdict
from ..core.errors import InputError
from ..models import Camera, get_model
from ..outputs.calibfile import parameter_vector
from ..outputs.nodes import image_side_node, shown, sigma_node
from .files import read_record
from .result import Rig


def load_rig(path):
    """The :class:`~uwcalib.rig.Rig` of a rig file written by :meth:`Rig.save` (YAML or JSON):
    its cameras, extrinsics, rms and covariance (so :meth:`Rig.triangulate` gives covariances)."""
    record = read_record(path)
    try:
        names, entries = _camera_entries(record)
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
            size = tuple(_image_side(e, key, f"camera {name}") for key in ("image_width", "image_height"))
            try:
                cameras[name] = Camera(model, params, size, free)
            except InputError as exc:
                raise InputError.within(f"camera {name}: ", exc) from None
            extrinsics[name] = (np.asarray(e["R"], float).reshape(3, 3), np.asarray(e["T"], float).reshape(3))
            std[name] = np.asarray(e.get("std_parameters", np.full(model.n_params, np.nan)), float).reshape(-1)
            per_rms[name] = float(e.get("rms", np.nan))
            views[name] = int(e.get("views", 0))
            shared[name] = int(e.get("shared_captures", 0))
            if name != names[0]:
                sigma_b[name] = float(e.get("sigma_baseline", np.nan))
                sigma_r[name] = float(e.get("sigma_rotation_deg", np.nan))
    except InputError as exc:
        raise InputError.within(f"{path}: ", exc) from None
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
        covariance = {"matrix": matrix, "names": cov_names, "sigma_px": sigma_node(record, "rig_sigma_px", path)}
    text = str(record.get("verdict", ""))
    verdict = Verdict(text == "ok", [] if text == "ok" else [r for r in text.split("; ") if r])
    return Rig(names=names, cameras=cameras, extrinsics=extrinsics, rms=float(record.get("rms", np.nan)),
               per_camera_rms=per_rms, covariance=covariance, sigma_baseline=sigma_b, sigma_rotation_deg=sigma_r,
               std_params=std, verdict=verdict, views=views, shared_captures=shared)


def _camera_entries(record: dict) -> tuple[list[str], dict]:
    """(``rig_cameras``, {name: its ``cameras`` entry}) of a rig record, checked against each
    other: at least two cameras, each listed once and held once, the same names in both, and
    ``rig_reference`` (where written) the first of them."""
    listed, held = record["rig_cameras"], record["cameras"]
    if not (isinstance(listed, list) and all(isinstance(n, str) for n in listed)):
        raise InputError(f"rig_cameras {shown(listed)} must be a list of camera names")
    if not (isinstance(held, list) and all(isinstance(e, dict) and isinstance(e.get("name"), str) for e in held)):
        raise InputError("cameras must be a list of maps, each with its name")
    entries = {e["name"]: e for e in held}
    if len(set(listed)) != len(listed) or len(entries) != len(held):
        raise InputError(f"rig_cameras {listed} / cameras {[e['name'] for e in held]}: a camera named twice")
    if set(listed) != set(entries):
        raise InputError(f"rig_cameras {listed} disagrees with the cameras the file holds "
                         f"({', '.join(entries)}): make them name the same cameras")
    if len(listed) < 2:
        raise InputError(f"rig_cameras {listed}: a rig has at least two cameras")
    reference = record.get("rig_reference")
    if reference is not None and reference != listed[0]:
        raise InputError(f"rig_reference {shown(reference)} is not the first of rig_cameras ({listed[0]}), "
                         "the camera the rig's transforms start from")
    return listed, entries


def _image_side(entry: dict, key: str, where: str) -> int:
    side = image_side_node(entry, key, where)
    if side is None:
        raise InputError(f"{where}: no {key}")
    return side


def _is_rig_file(path) -> bool:
    """Whether ``path`` holds a rig (its ``rig_cameras`` node); False for anything else, whose own
    reader then says what it is."""
    import json
    from pathlib import Path

    path = Path(path)
    if not path.is_file():  # a FIFO or a device would block the read: the calibration reader refuses it
        return False
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
            return isinstance(data, dict) and "rig_cameras" in data
        if path.read_bytes()[:5] != b"%YAML":
            return False  # a ROS camera_info file, or not a calibration at all
        import cv2

        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        found = fs.isOpened() and not fs.getNode("rig_cameras").empty()
        fs.release()
        return found
    except Exception:  # unreadable, truncated, not UTF-8, cv2.error: the calibration reader names it
        return False


def load(path, *more, force: bool = False):
    """The camera of a calibration file — a :class:`~uwcalib.models.Camera` — or the
    :class:`~uwcalib.rig.Rig` of a rig file: any file uwcalib writes, and the files it reads — an
    OpenCV YAML or ROS camera_info file (a camera); a Kalibr camchain (a rig, its lengths in mm; of
    one camera, that camera); a ROS stereo pair, as two camera_info files (``load("left.yaml",
    "right.yaml")``, the first the reference) or the folder ``uwcalib rig --ros`` writes (a rig). A file whose recorded verdict
    refused the calibration (written with ``--force``) is refused, naming the reason, unless
    ``force=True`` — as every command that reads a calibration does (camchains and ROS files
    record no verdict). Every error is an :class:`InputError` naming the file."""
    from pathlib import Path

    from ..core.safety import path_text
    from ..outputs.calibfile import camera_from_record, load as load_record, verdict_in
    from .exports import read_kalibr, read_ros_pair

    path = path_text(path)
    if more:
        if len(more) != 1:
            raise InputError(f"load: {1 + len(more)} files; give one file, or the two camera_info files of a ROS "
                             "stereo pair", param="path")
        return read_ros_pair(path, path_text(more[0]))
    if Path(path).is_dir():
        return _ros_folder(Path(path))
    if _is_rig_file(path):
        rig = load_rig(path)
        if not force and rig.verdict is not None and not rig.verdict.ok and rig.verdict.reasons:
            raise InputError(f"{path}: the rig was recorded as not trusted ({rig.verdict}); --force (Python: "
                             "force=True) uses it anyway")
        return rig
    if _is_camchain(path):
        chain = read_kalibr(path)
        return chain if len(chain.names) > 1 else chain.cameras[chain.names[0]]  # one camera: that camera
    record = load_record(path)
    verdict = verdict_in(record)
    if not force and verdict is not None and not verdict[0]:
        raise InputError(f"{path}: the calibration was recorded as not trusted ({verdict[1]}); --force (Python: "
                         "force=True) uses it anyway")
    return camera_from_record(record, path)


def _is_camchain(path) -> bool:
    """Whether ``path`` looks like a Kalibr camchain: a ``.yaml`` file whose first key (comments
    aside) is ``cam0``; False for anything else, whose own reader then names what it is (and
    :func:`.exports.read_kalibr` checks the camchain's nodes)."""
    from pathlib import Path

    path = Path(path)
    try:
        if not path.is_file() or path.suffix.lower() not in (".yaml", ".yml"):
            return False
        head = path.read_bytes()[:4096].decode("utf-8", "replace")
    except OSError:
        return False
    lines = [line for line in head.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    return bool(lines) and lines[0].rstrip() == "cam0:"


def _ros_folder(folder):
    """The rig of the folder ``uwcalib rig --ros`` writes: the two camera_info files in it (``*.yaml``),
    the reference the one whose projection has no translation."""
    from .exports import _ros_matrices, read_ros_pair

    files = sorted(p for p in folder.glob("*.yaml") if p.is_file())
    if len(files) != 2:
        raise InputError(f"{folder}: a folder is read as a ROS stereo pair, two camera_info files (NAME.yaml); "
                         f"it holds {len(files)}", param="path")
    prefix = f"{folder}: read as a ROS stereo pair (the folder rig --ros writes): "
    for path in files:
        if path.read_bytes()[:5] == b"%YAML":
            raise InputError(prefix + f"{path.name} is an OpenCV FileStorage file (a calibration or a rig), not a "
                             "ROS camera_info file", param="path")
    try:
        if abs(_ros_matrices(files[0])[1][0, 3]) > abs(_ros_matrices(files[1])[1][0, 3]):
            files.reverse()  # the right camera's P carries the baseline
        return read_ros_pair(files[0], files[1])
    except InputError as exc:
        raise InputError.within(prefix, exc) from None
