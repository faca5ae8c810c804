"""Rig files: OpenCV FileStorage YAML (``cv2.FileStorage`` reads it) or JSON, and reading them back.

Nodes: ``rig_cameras`` (the names, the first the reference), ``rig_reference``, ``rms`` (OpenCV's
definition over every corner of every camera), ``rig_sigma_px``, ``uwcalib_version``, ``verdict``;
``cameras``: one map per camera with the single-camera file's nodes (``name``, ``camera_model``,
``parameters``, ``image_width``, ``image_height``, ``camera_matrix``, ``distortion_model`` and
``distortion_coefficients`` (kb4: ``fisheye_distortion_coefficients``) where the model is
OpenCV's, ``rms``, ``free_parameters``, ``std_parameters``) and the rig's:
``R`` (3×3), ``T`` (3×1) with x_camera = R x_first + T (lengths in the board's unit),
``baseline``, ``sigma_baseline``, ``sigma_rotation_deg``; ``rig_covariance`` (P×P) with
``rig_covariance_names`` (the lens parameters and rig transforms, board poses marginalised: what
:meth:`Rig.triangulate` propagates).

For two cameras of OpenCV models of one family (both pinhole, or both kb4; no housing), OpenCV's stereo nodes as ``stereo_calib.cpp``
writes them (``intrinsics.yml``, ``extrinsics.yml``): ``M1 D1 M2 D2 R T E F``, E = [T]× R,
F = M2⁻ᵀ E M1⁻¹ (Hartley & Zisserman 2004, Eq. 9.18); for two pinhole cameras of one image size
also ``R1 R2 P1 P2 Q`` from ``cv2.stereoRectify`` (``alpha`` −1, ``CALIB_ZERO_DISPARITY``).
A kb4 pair's ``D1``/``D2`` are ``cv2.fisheye``'s 4 coefficients, and the file says so
(``stereo_distortion_model: equidistant``).

Files are written whole or not at all, several of one command all or none
(:func:`uwcalib.core.safety.write_files`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.files import plain_json, refuse_duplicated_filestorage_key
from ..outputs.calibfile import DISTORTION_MODELS, distortion_nodes

#: a rig file larger than this is refused unread
MAX_RIG_BYTES = 64 * 1024 * 1024


def skew(t) -> np.ndarray:
    """[t]×, (3, 3): skew(t) @ v = t × v."""
    x, y, z = np.asarray(t, float).ravel()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def stereo_nodes(rig) -> dict:
    """OpenCV's stereo nodes of a two-camera rig of OpenCV models of one family (pinhole, or
    ``cv2.fisheye``'s kb4), else {}."""
    if len(rig.names) != 2:
        return {}
    first, second = (rig.cameras[n] for n in rig.names)
    if any(c.model.opencv is None or c.model.housing is not None for c in (first, second)):
        return {}
    if first.model.opencv != second.model.opencv:  # a pinhole and a cv2.fisheye camera: no OpenCV reader takes both
        return {}
    M1, D1 = first.to_opencv()
    M2, D2 = second.to_opencv()
    R, T = rig.extrinsics[rig.names[1]]
    E = skew(T) @ R
    F = np.linalg.inv(M2).T @ E @ np.linalg.inv(M1)
    nodes = {"stereo_distortion_model": DISTORTION_MODELS[first.model.name] if first.model.opencv == "fisheye"
             else "plumb_bob" if max(len(D1), len(D2)) <= 5 else "rational_polynomial",
             "M1": M1, "D1": np.asarray(D1, float).reshape(1, -1), "M2": M2, "D2": np.asarray(D2, float).reshape(1, -1),
             "R": R, "T": np.asarray(T, float).reshape(3, 1), "E": E, "F": F / F[2, 2] if abs(F[2, 2]) > 1e-300 else F}
    if first.model.opencv == "pinhole" and second.model.opencv == "pinhole" and first.image_size == second.image_size:
        from .rectify import rectification

        nodes.update(rectification(rig))
    return nodes


def rig_record(rig) -> dict:
    """Plain-Python/NumPy description of a :class:`~uwcalib.rig.Rig` (the nodes above)."""
    from ..core.version import __version__

    cameras = []
    for name in rig.names:
        cam = rig.cameras[name]
        R, t = rig.extrinsics[name]
        entry = {"name": name, "camera_model": cam.model.name,
                 "parameters": {n: float(v) for n, v in zip(cam.param_names, cam.params)},
                 "image_width": int(cam.image_size[0]), "image_height": int(cam.image_size[1]),
                 "camera_matrix": cam.camera_matrix}
        if cam.model.housing is None:
            entry.update({k: np.asarray(v, float).reshape(1, -1) if isinstance(v, list) else v
                          for k, v in distortion_nodes(cam).items()})  # coefficients as 1×n matrices
        entry.update(rms=float(rig.per_camera_rms.get(name, float("nan"))),
                     free_parameters=[n for n, f in zip(cam.param_names, cam.free) if f],
                     std_parameters=np.asarray(rig.std_params.get(name, np.full(cam.model.n_params, np.nan)),
                                               float).reshape(1, -1),
                     R=np.asarray(R, float), T=np.asarray(t, float).reshape(3, 1), baseline=float(np.linalg.norm(t)),
                     sigma_baseline=float(rig.sigma_baseline.get(name, 0.0 if name == rig.reference else np.nan)),
                     sigma_rotation_deg=float(rig.sigma_rotation_deg.get(name, 0.0 if name == rig.reference else np.nan)),
                     views=int(rig.views.get(name, 0)), shared_captures=int(rig.shared_captures.get(name, 0)))
        cameras.append(entry)
    record = {"rig_cameras": list(rig.names), "rig_reference": rig.reference, "rms": float(rig.rms),
              "uwcalib_version": __version__, "verdict": str(rig.verdict) if rig.verdict is not None else "",
              "cameras": cameras}
    if rig.covariance is not None:
        record["rig_sigma_px"] = float(rig.covariance["sigma_px"])
        record["rig_covariance"] = np.asarray(rig.covariance["matrix"], float)
        record["rig_covariance_names"] = list(rig.covariance["names"])
    record.update(stereo_nodes(rig))
    return record


def _write_node(fs, key, value) -> None:
    """One node of a :func:`rig_record`, as :func:`uwcalib.calibfile.to_yaml` writes its kinds:
    integers within FileStorage's 32 bits, text as valid UTF-8."""
    import cv2

    from ..outputs.calibfile import _int_node, _utf8

    if isinstance(value, dict):
        fs.startWriteStruct(key, cv2.FileNode_MAP)
        for k, v in value.items():
            _write_node(fs, k, v)
        fs.endWriteStruct()
    elif isinstance(value, list):
        fs.startWriteStruct(key, cv2.FileNode_SEQ)
        for item in value:
            _write_node(fs, "", item)
        fs.endWriteStruct()
    elif isinstance(value, np.ndarray):
        fs.write(key, np.asarray(value, np.float64))
    elif isinstance(value, (bool, np.bool_)):
        fs.write(key, int(value))
    elif isinstance(value, (int, np.integer)):
        fs.write(key, _int_node(value))
    elif isinstance(value, (float, np.floating)):
        fs.write(key, float(value))
    else:
        fs.write(key, _utf8(value))


def to_yaml(record: dict) -> str:
    import cv2

    fs = cv2.FileStorage("rig.yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML)
    for key, value in record.items():
        _write_node(fs, key, value)
    return fs.releaseAndGetString()


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def render(record: dict, path) -> str:
    """The text of a :func:`rig_record` for ``path``: JSON if it ends in ``.json``, else OpenCV
    FileStorage YAML."""
    if Path(path).suffix.lower() == ".json":
        return json.dumps(_jsonable(record), indent=2) + "\n"
    return to_yaml(record)


def save_rig(rig, path) -> None:
    """Write ``rig`` to ``path``: JSON if it ends in ``.json``, else OpenCV FileStorage YAML."""
    save_rig_files(rig, [path])


def save_rig_files(rig, paths, extra=()) -> list[str]:
    """Write ``rig`` to every one of ``paths`` (each as :func:`save_rig`), and the ``(path, text)``
    of ``extra`` (its other formats), all or none: every text rendered first, then one
    :func:`uwcalib.core.safety.write_files` (a file that cannot be written leaves none of the
    others). Returns the notes of the earlier outputs replaced."""
    from ..core.safety import write_files

    record = rig_record(rig)
    return write_files([(path, render(record, path)) for path in paths] + list(extra))


# --- reading ------------------------------------------------------------------------------------

def _read_node(node):
    if node.isMap():
        keys = node.keys()
        if set(keys) >= {"rows", "cols", "dt", "data"}:
            return node.mat()
        return {k: _read_node(node.getNode(k)) for k in keys}
    if node.isSeq():
        return [_read_node(node.at(i)) for i in range(node.size())]
    if node.isString():
        return node.string()
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return node.real()
    return None


def read_record(path) -> dict:
    """Every node of a rig file (YAML or JSON) as Python values / arrays."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such rig file" if not path.exists() else f"{path}: not a regular file")
    size = path.stat().st_size
    if size == 0 or size > MAX_RIG_BYTES:
        raise InputError(f"{path}: {size} bytes, not a rig file")
    if path.suffix.lower() == ".json":
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a JSON rig file") from None
        record = plain_json(text, str(path), "a JSON rig file")
    else:
        import cv2

        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            if not fs.isOpened():
                raise InputError(f"{path}: not an OpenCV FileStorage file")
            root = fs.root()
            refuse_duplicated_filestorage_key(root, str(path))
            record = {k: _read_node(root.getNode(k)) for k in root.keys()}
            fs.release()
        except InputError:
            raise
        except Exception:  # cv2.error on truncated or garbage files
            raise InputError(f"{path}: a corrupt or truncated OpenCV FileStorage file") from None
    if not isinstance(record, dict) or "rig_cameras" not in record or "cameras" not in record:
        raise InputError(f"{path}: not a rig file (no rig_cameras / cameras nodes; a single camera's file?)")
    return record
