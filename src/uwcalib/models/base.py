"""Camera models as data: a model is a name, its parameter names and a handful of functions; a
:class:`Camera` is a model, a parameter vector, an image size and which parameters are free.

Every stage (the objectives, the search box, the joint refinement, the uncertainty, the files,
undistortion, the renderer) asks the model, never a hard-wired pinhole.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.errors import InputError
from ..core.observations import image_size_of
from . import kernels


@dataclass(frozen=True)
class CameraModel:
    """A lens model (central: every ray passes through the centre of projection).

    name:           ``opencv5``, ``opencv8``, ``kb4``, ``ds``.
    code:           its index in the compiled kernels (:mod:`.kernels`).
    param_names:    the parameter vector's entries, in order (the first four are fx, fy and the
                    principal point).
    opencv:         ``"pinhole"`` (``cv2.calibrateCamera`` / ``projectPoints`` with ``n_dist``
                    coefficients), ``"fisheye"`` (``cv2.fisheye``) or ``None``.
    ros:            the ROS camera_info ``distortion_model`` name, or ``None``.
    max_fov_deg:    the widest field of view the model can describe (full angle).
    description:    one line for tables and ``--help``; reference: the source.
    """

    name: str
    code: int
    param_names: tuple[str, ...]
    opencv: str | None
    n_dist: int
    ros: str | None
    max_fov_deg: float
    description: str
    reference: str
    central: bool = True
    #: a housing's: the lens it wraps (``lens``) and the port (``"flat"``, ``"dome"``)
    lens_model: "CameraModel | None" = None
    housing: str | None = None
    #: the model's own data, from its module (a lens's; a housing asks its lens):
    #: the tight box's half-widths of the parameters after fx fy cx cy
    tight_distortion: tuple[float, ...] = ()
    #: the box from the image size alone: ``fov_box_rule(model, image_size) -> (lb, ub, start)``
    fov_box_rule: Callable | None = None
    #: the start from no calibration, adjusted: ``nominal_rule(params (D,), f) -> params``
    nominal_rule: Callable | None = None
    #: (fx, fy) of the pinhole it matches on its axis: ``central_focal_rule(params) -> (2,)`` (default fx, fy)
    central_focal_rule: Callable | None = None
    #: the model to suggest when this one does not fit a lens
    wider: str | None = None
    #: fx and another parameter trade off: their individual spreads say nothing (the verdict skips them)
    focal_coupled: bool = False
    #: ``other_basins(params (D,), max_angle) -> [(D,) starts]``: where the model's parameters are
    #: known to trade off into several local minima (:func:`.ds.other_basins`), the starts in the
    #: other basins the joint refinement also tries; None where the model has no such family
    other_basins: "Callable | None" = None

    @property
    def lens(self) -> "CameraModel":
        """The lens: the model itself, or the one a housing wraps."""
        return self if self.lens_model is None else self.lens_model

    @property
    def n_lens(self) -> int:
        return self.lens.n_params

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    # --- the maps ---------------------------------------------------------------------------
    def project(self, params: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
        """Pixels of camera-frame points (M, 3): (M, 2) for params (D,), (P, M, 2) for (P, D).
        NaN where a point is outside the model's domain (behind a pinhole camera, …)."""
        params = np.asarray(params, dtype=float)
        single = params.ndim == 1
        points_cam = _points(points_cam)
        batch = self.check_params(np.atleast_2d(params))
        pixels, _ = kernels.project(self.code, batch, points_cam)
        return pixels[0] if single else pixels

    def jacobians(self, params: np.ndarray, points_cam: np.ndarray):
        """pixels (M, 2), d pixel/d point (M, 2, 3), d pixel/d params (M, 2, D), ok (M,)."""
        params = self.check_params(np.asarray(params, dtype=float))
        pixels, J, ok = kernels.jacobians(self.code, params, _points(points_cam))
        return pixels, J[:, :, :3], J[:, :, 3:], ok

    def unproject(self, params: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit ray directions (M, 3) of pixels (M, 2) in the camera frame, and ok (M,)."""
        params = self.check_params(np.asarray(params, dtype=float))
        directions, ok = kernels.unproject(self.code, params, pixels)
        directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        return directions, ok

    def check_params(self, params: np.ndarray) -> np.ndarray:
        if params.shape[-1] != self.n_params:
            raise InputError(f"model {self.name}: expected {self.n_params} parameters "
                             f"({', '.join(self.param_names)}), got shape {params.shape}")
        return params

    # --- starts and boxes ---------------------------------------------------------------------
    def basin_starts(self, params, max_angle: float) -> list[np.ndarray]:
        """Starts in the other local minima of the lens's known parameter trade-offs
        (``lens.other_basins``) for ``params`` whose data reach ``max_angle`` (rad) off the axis;
        a housing's port parameters kept. [] for a model without any."""
        params = np.asarray(params, dtype=float)
        lens = self.lens
        if lens.other_basins is None:
            return []
        starts = lens.other_basins(params[:lens.n_params], max_angle)
        return [np.concatenate([start, params[lens.n_params:]]) for start in starts]

    def focal_for_fov(self, image_size, fov_deg: float) -> float:
        """The focal length (px) with which the image width spans ``fov_deg`` horizontally,
        without distortion (pinhole: tan; fisheye models: the equidistant θ)."""
        half = np.deg2rad(fov_deg) / 2.0
        width = image_size[0]
        if self.opencv == "pinhole":
            return width / (2.0 * np.tan(min(half, np.deg2rad(89.0))))
        return width / (2.0 * half)

    def nominal(self, image_size, fov_deg: float | None = None) -> np.ndarray:
        """An undistorted camera of this model centred on the image: the origin of the search
        from no calibration. Default field of view: 90° (pinhole) or 180° (fisheye models)."""
        width, height = image_size
        fov = fov_deg if fov_deg is not None else (90.0 if self.opencv == "pinhole" else 180.0)
        f = self.focal_for_fov(image_size, fov)
        if self.housing is not None:
            return np.concatenate([self.lens.nominal(image_size, fov_deg), _port_defaults(self.housing)])
        params = np.zeros(self.n_params)
        params[:4] = f, f, width / 2.0, height / 2.0
        if self.nominal_rule is not None:  # ds: ξ = 0, α = ½ is a pinhole; a wide start sits mid-way
            params = self.nominal_rule(params, f)
        return params

    def central_focal(self, params) -> np.ndarray:
        """(fx, fy) of the pinhole camera this lens matches on its axis: fx, fy for every model but
        the double sphere, whose image near the axis is a pinhole's of fx / (1 + ξ)."""
        params = np.asarray(params, dtype=float)
        if self.housing is not None:
            return self.lens.central_focal(params[:self.n_lens])
        if self.central_focal_rule is not None:  # ds: fx / (1 + ξ)
            return self.central_focal_rule(params)
        return params[:2].copy()

    def fov_box(self, image_size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lb, ub, start)`` that needs no calibration to set, from the image size alone (a
        housing: its lens's, the port's parameters within :func:`port_box` of their defaults)."""
        if self.housing is not None:
            lb, ub, start = self.lens.fov_box(image_size)
            port = _port_defaults(self.housing)
            plb, pub = port_box(self.housing, port)
            return np.concatenate([lb, plb]), np.concatenate([ub, pub]), np.concatenate([start, port])
        return self.fov_box_rule(self, image_size)

    def tight_box(self, start: np.ndarray, image_size) -> tuple[np.ndarray, np.ndarray]:
        """A box around a converged start: focal ± 10 %, principal point ± 5 % of the image, the
        distortion terms by the model's own half-widths."""
        start = np.asarray(start, dtype=float)
        if self.housing is not None:
            lb, ub = self.lens.tight_box(start[:self.n_lens], image_size)
            plb, pub = port_box(self.housing, start[self.n_lens:])
            return np.concatenate([lb, plb]), np.concatenate([ub, pub])
        width, height = image_size
        half = np.empty(self.n_params)
        half[:4] = 0.1 * abs(start[0]), 0.1 * abs(start[1]), 0.05 * width, 0.05 * height
        half[4:] = self.tight_distortion
        return start - half, start + half

    # --- OpenCV's form ------------------------------------------------------------------------
    def to_opencv(self, params) -> tuple[np.ndarray, np.ndarray]:
        """``K`` (3, 3) and the distortion vector in OpenCV's order (``cv2.fisheye``'s for kb4)."""
        from . import kb4, opencv

        if self.opencv == "pinhole":
            return opencv.to_opencv(params, self.n_dist)
        if self.opencv == "fisheye":
            return kb4.to_opencv(params)
        raise InputError(f"model {self.name} has no OpenCV form")

    def from_opencv(self, camera_matrix, dist_coeffs) -> np.ndarray:
        from . import kb4, opencv

        if self.opencv == "pinhole":
            return opencv.from_opencv(camera_matrix, dist_coeffs, self.n_dist)
        if self.opencv == "fisheye":
            return kb4.from_opencv(camera_matrix, dist_coeffs)
        raise InputError(f"model {self.name} has no OpenCV form")

    def normalise(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (M, 3) scaled to a representative of their ray (central models
        see rays): ``(X/Z, Y/Z, 1)`` for the pinhole models (bit-for-bit the normalised
        coordinates OpenCV uses), unit vectors otherwise; a housing's unchanged (not central:
        the point, not its ray, decides its pixel)."""
        points_cam = _points(points_cam)
        if not self.central:
            return points_cam
        if self.opencv == "pinhole":
            return np.column_stack([points_cam[:, :2] / points_cam[:, 2:3], np.ones(len(points_cam))])
        return points_cam / np.linalg.norm(points_cam, axis=1, keepdims=True)


def _port_defaults(kind: str) -> np.ndarray:
    from .housing import port_vector

    return port_vector(kind)


def port_box(kind: str, port: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The search box of a port's parameters about ``port``: lengths from 0 to 3 × their value
    (the flat port's distance, the radii ± 10 %), the dome's centre within ± half its inner radius,
    tilts ± 0.1 (≈ 6°), indices ± 0.02 (fresh ↔ sea water ± a margin)."""
    from .housing import NAMES

    port = np.asarray(port, dtype=float)
    lb, ub = port.copy(), port.copy()
    for i, name in enumerate(NAMES[kind]):
        value = port[i]
        if name in ("port_distance", "glass_thickness"):
            lb[i], ub[i] = 0.0, 3.0 * max(value, 1e-9)
        elif name.startswith("port_tilt"):
            lb[i], ub[i] = value - 0.1, value + 0.1
        elif name.startswith("dome_"):
            r_inner = port[NAMES[kind].index("r_inner")]
            lb[i], ub[i] = value - 0.5 * r_inner, value + 0.5 * r_inner
        elif name.startswith("r_"):
            lb[i], ub[i] = 0.9 * value, 1.1 * value
        else:  # refractive indices
            lb[i], ub[i] = value - 0.02, value + 0.02
    return lb, ub


def _points(points_cam) -> np.ndarray:
    try:
        points_cam = np.ascontiguousarray(points_cam, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("points must be numbers, shape (M, 3)") from None
    if points_cam.ndim != 2 or points_cam.shape[1] != 3:
        raise InputError(f"points must have shape (M, 3), got {points_cam.shape}")
    return points_cam


@dataclass(frozen=True)
class Camera:
    """A calibrated (or candidate) camera: a model, its parameters, the image size, the free mask.

    params: (D,) in ``model.param_names`` order. free: (D,) bool, the parameters a calibration
    may change (all by default).
    """

    model: CameraModel
    params: np.ndarray
    image_size: tuple[int, int]
    free: np.ndarray | None = field(default=None)

    def __post_init__(self):
        try:
            params = np.asarray(self.params, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError(f"params {self.params!r}: numbers in the order {', '.join(self.model.param_names)}") from None
        self.model.check_params(params)
        if not np.all(np.isfinite(params)):
            bad = ", ".join(n for n, v in zip(self.model.param_names, params) if not np.isfinite(v))
            raise InputError(f"params: {bad} not finite")
        if self.model.param_names[:2] == ("fx", "fy") and not (params[0] > 0 and params[1] > 0):
            raise InputError(f"params: fx {params[0]:g}, fy {params[1]:g}; the focal lengths are positive")
        object.__setattr__(self, "params", params)
        free = np.ones(self.model.n_params, bool) if self.free is None else np.asarray(self.free, bool).ravel()
        object.__setattr__(self, "free", free)
        object.__setattr__(self, "image_size", image_size_of(self.image_size))

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.model.param_names

    def project(self, points, rvec=None, tvec=None) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3) (NaN outside the model's domain): camera-frame points, or
        with ``rvec`` and ``tvec`` (a Rodrigues vector and a translation, as
        ``cv2.projectPoints`` takes them) points in the frame they map to the camera, x_cam = R x + t."""
        if (rvec is None) != (tvec is None):
            raise InputError("project: give both rvec and tvec (the pose), or neither (camera-frame points)")
        if rvec is not None:
            from ..core.geometry import to_camera_frame

            rvec, tvec = np.asarray(rvec, float), np.asarray(tvec, float)
            if rvec.size != 3 or tvec.size != 3:
                raise InputError(f"project: rvec and tvec must hold 3 numbers each, got {rvec.size} and {tvec.size}")
            points = to_camera_frame(_points(points), rvec, tvec)
        return self.model.project(self.params, points)

    def unproject(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """``(origins (N, 3), directions (N, 3))`` of the rays of pixels (N, 2) where they meet the
        scene: a central camera's origins are all 0, a housing's on the port's outer surface;
        directions are unit vectors (both NaN where the pixel has no ray)."""
        pixels = np.asarray(pixels, dtype=float)
        if pixels.shape[-1:] != (2,) or pixels.ndim > 2:
            raise InputError(f"pixels must have shape (N, 2), got {pixels.shape}")
        pixels = pixels.reshape(-1, 2)
        if self.model.central:
            directions, ok = self.model.unproject(self.params, pixels)
            origins = np.zeros_like(directions)
        else:
            origins, directions, ok = kernels.unproject_rays(self.model.code, self.params, pixels)
        directions[~ok] = np.nan
        origins[~ok] = np.nan
        return origins, directions

    @property
    def camera_matrix(self) -> np.ndarray:
        fx, fy, cx, cy = self.params[:4]
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def to_opencv(self):
        return self.model.to_opencv(self.params)
