"""Lens models: one module each (forward map, its Jacobians and its inverse side by side), a
registry, and the :class:`Camera` value.

=========  ==========================================  ===========================  ==========
name       model                                       parameters                   OpenCV
=========  ==========================================  ===========================  ==========
opencv5    pinhole + Brown–Conrady, 5 coefficients     fx fy u0 v0 k1 k2 k3 p1 p2   calibrateCamera
opencv8    pinhole + OpenCV's rational model           … + k4 k5 k6                 CALIB_RATIONAL_MODEL
kb4        Kannala–Brandt, 4 coefficients              fx fy cx cy k1 k2 k3 k4      cv2.fisheye
ds         double sphere (fields of view > 180°)       fx fy cx cy xi alpha         —
=========  ==========================================  ===========================  ==========

A housing (:mod:`.housing`: ``flat``, ``dome``) wraps any of them: ``get_model("kb4+dome")`` or
``housing_model("kb4", "dome")``; its parameters are the lens's, then the port's.
"""

from __future__ import annotations

from ..core.errors import InputError
from . import ds, housing, kb4, kernels, lenses, opencv
from .base import Camera, CameraModel

OPENCV5 = CameraModel(
    "opencv5", kernels.OPENCV5, opencv.OPENCV5_NAMES, opencv="pinhole", n_dist=5, ros="plumb_bob",
    max_fov_deg=179.0, description="pinhole + Brown-Conrady (OpenCV's 5 coefficients)",
    reference="Brown 1966; OpenCV calibrateCamera; Du et al. 2022 (paper order)",
    tight_distortion=opencv.TIGHT_DISTORTION5, fov_box_rule=opencv._pinhole_box, wider=opencv.WIDER5)
OPENCV8 = CameraModel(
    "opencv8", kernels.OPENCV8, opencv.OPENCV8_NAMES, opencv="pinhole", n_dist=8, ros="rational_polynomial",
    max_fov_deg=179.0, description="pinhole + OpenCV's rational model (8 coefficients)",
    reference="Claus & Fitzgibbon 2005; OpenCV CALIB_RATIONAL_MODEL",
    tight_distortion=opencv.TIGHT_DISTORTION8, fov_box_rule=opencv._pinhole_box, wider=opencv.WIDER8)
KB4 = CameraModel(
    "kb4", kernels.KB4, kb4.NAMES, opencv="fisheye", n_dist=4, ros="equidistant", max_fov_deg=359.0,
    description="Kannala-Brandt fisheye, 4 coefficients (cv2.fisheye)",
    reference="Kannala & Brandt 2006, Eq. 6; OpenCV cv2.fisheye",
    tight_distortion=kb4.TIGHT_DISTORTION, fov_box_rule=kb4._kb4_box, wider=kb4.WIDER)
DS = CameraModel(
    "ds", kernels.DS, ds.NAMES, opencv=None, n_dist=0, ros=None, max_fov_deg=359.0,
    description="double sphere (closed-form inverse, beyond 180 degrees)",
    reference="Usenko, Demmel & Cremers 2018",
    tight_distortion=ds.TIGHT_DISTORTION, fov_box_rule=ds._ds_box, nominal_rule=ds.nominal,
    central_focal_rule=ds.central_focal, wider=ds.WIDER, focal_coupled=ds.FOCAL_COUPLED,
    other_basins=ds.other_basins)

MODELS: dict[str, CameraModel] = {m.name: m for m in (OPENCV5, OPENCV8, KB4, DS)}
#: the names ``calibrate(model=...)`` accepts
MODEL_NAMES: tuple[str, ...] = (*MODELS, "auto")


HOUSINGS: tuple[str, ...] = tuple(housing.KINDS)


def register(model: CameraModel) -> CameraModel:
    """Add the lens model ``model`` to the registry: ``get_model(model.name)``,
    ``calibrate(model=model.name)`` and the housings around it know it from then on (the
    ``--model`` choices of the command line are the names registered when it is imported).
    A model's data are its fields (:class:`CameraModel`); its map is the compiled one of
    ``model.code`` in :mod:`.lenses` (docs/architecture.md: adding a camera model)."""
    global MODEL_NAMES
    if not isinstance(model, CameraModel) or model.housing is not None:
        raise InputError(f"register: {model!r} is not a lens model")
    if model.name in MODELS or model.name == "auto" or "+" in model.name:
        raise InputError(f"register: model name {model.name!r} is taken or reserved")
    if not (0 <= model.code < len(lenses.N_PARAMS)) or lenses.N_PARAMS[model.code] != model.n_params:
        raise InputError(f"register: model {model.name}: code {model.code} is not a compiled lens map "
                         f"of {model.n_params} parameters (models/lenses.py)")
    if model.fov_box_rule is None or len(model.tight_distortion) != model.n_params - 4:
        raise InputError(f"register: model {model.name}: give its fov_box_rule and its tight_distortion "
                         f"({model.n_params - 4} half-widths)")
    MODELS[model.name] = model
    MODEL_NAMES = (*MODELS, "auto")
    return model


def housing_model(lens, kind: str | None) -> CameraModel:
    """The model of ``lens`` (a name or model) behind a ``kind`` port (``"flat"``, ``"dome"``;
    ``None``: the lens itself)."""
    lens = get_model(lens)
    if kind is None:
        return lens
    if lens.housing is not None:
        raise InputError(f"model {lens.name} already has a housing")
    if kind not in housing.KINDS:
        raise InputError(f"housing {kind!r}: choose one of {', '.join(HOUSINGS)}")
    return CameraModel(
        f"{lens.name}+{kind}", lens.code + housing.STRIDE * housing.KINDS[kind], lens.param_names + housing.NAMES[kind],
        opencv=None, n_dist=0, ros=None, max_fov_deg=lens.max_fov_deg,
        description=f"{lens.description} behind a {kind} port", reference=lens.reference + "; " + _HOUSING_REFS[kind],
        central=False, lens_model=lens, housing=kind)


_HOUSING_REFS = {"flat": "Agrawal et al. 2012; Treibitz et al. 2012 (flat refractive geometry)",
                 "dome": "She, Song, Koeser & Koch 2019 (refractive geometry for underwater domes)"}


def get_model(name) -> CameraModel:
    """The model called ``name`` (or ``name`` itself when it is a :class:`CameraModel`):
    a lens (``opencv5`` …) or a lens behind a port (``opencv5+flat``, ``kb4+dome`` …)."""
    if isinstance(name, CameraModel):
        return name
    text = str(name)
    if "+" in text:
        lens, _, kind = text.partition("+")
        return housing_model(lens, kind)
    try:
        return MODELS[text]
    except KeyError:
        raise InputError(f"model {name!r}: choose one of {', '.join(MODEL_NAMES)} "
                         f"(behind a port: LENS+{'|'.join(housing.KINDS)})") from None


__all__ = ["Camera", "CameraModel", "DS", "HOUSINGS", "KB4", "MODELS", "MODEL_NAMES", "OPENCV5", "OPENCV8", "get_model",
           "housing_model", "register"]
