"""Where the board is: poses sampled like a careful person taking calibration pictures, and the
exact forward projection (through a flat port when there is one) that ground truth records."""

from __future__ import annotations

import numpy as np

from ..core.geometry import rectangle_border
from .rays import FlatPort, housed


def board_outline(pattern, square: float, margin: float, per_edge: int = 12) -> np.ndarray:
    """Points (4·per_edge, 3) along the board's outer edge (margin included), board frame."""
    cols, rows = pattern
    x0, x1 = -square - margin, cols * square + margin
    y0, y1 = -square - margin, rows * square + margin
    pts = rectangle_border(x0, y0, x1, y1, per_edge)
    return np.column_stack([pts, np.zeros(len(pts))])


def project_points(points_cam: np.ndarray, camera, port=None) -> np.ndarray:
    """Pixels (M, 2) of camera-frame points (M, 3): the lens model of ``camera`` (a
    :class:`uwcalib.models.Camera`), through the port if any (the housing model's exact forward
    map, :mod:`uwcalib.models.housing`)."""
    return housed(camera, port).project(np.asarray(points_cam, dtype=float))


def effective_focal(camera, port: FlatPort | None) -> float:
    """Roughly how many pixels one unit of lateral offset at unit depth spans near the axis
    (n_water × f with a flat port, the paraxial magnification), for choosing distances."""
    f = float(np.mean(camera.model.central_focal(camera.params)))
    return f * (port.n_water if port is not None and port.kind == "flat" else 1.0)


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    import cv2

    axis = np.asarray(axis, dtype=float)
    return cv2.Rodrigues((axis / np.linalg.norm(axis) * angle).reshape(3, 1))[0]


#: px: the board's outer edge at least this far inside the image
BORDER_PX = 4.0
#: poses drawn before :func:`sample_poses` gives up (the camera, port and distances leave no room)
MAX_ATTEMPTS = 20000


def sample_poses(n_views: int, camera, image_size, pattern, square: float, margin: float,
                 rng: np.random.Generator, port=None, max_tilt_deg: float = 45.0,
                 distance: tuple[float, float] | None = None,
                 cells: tuple[int, ...] = tuple(range(9))) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n_views`` poses (R (3, 3), t (3,)) board → camera with the whole board in the image.

    The board centre aims at a cell of a 3×3 grid over the image (cycling, jittered), so views
    cover the whole frame; the board spans 35–75 % of the image width; it is tilted up to
    ``max_tilt_deg`` about a random in-plane axis and turned up to ±25° in its plane. A pose is
    rejected unless every point of the board's outer edge projects at least :data:`BORDER_PX` inside.
    distance: (near, far) — the board centre's depth drawn uniformly from it instead (board units).
    cells: the grid cells (0–8, row by row) aimed at, in turn.
    """
    width, height = image_size
    cols, rows = pattern
    outline = board_outline(pattern, square, margin)
    centre = np.array([(cols - 1) / 2 * square, (rows - 1) / 2 * square, 0.0])
    board_width = (cols + 1) * square + 2 * margin
    f_eff = effective_focal(camera, port)
    poses = []
    attempts = 0
    while len(poses) < n_views:
        attempts += 1
        if attempts > MAX_ATTEMPTS:
            raise RuntimeError("could not place the board: the camera's field of view is too small for it")
        cell = cells[len(poses) % len(cells)]
        gx, gy = cell % 3, cell // 3
        u = (0.2 + 0.3 * gx + rng.uniform(-0.12, 0.12)) * width
        v = (0.2 + 0.3 * gy + rng.uniform(-0.12, 0.12)) * height
        z = (f_eff * board_width / (rng.uniform(0.35, 0.75) * width) if distance is None
             else rng.uniform(*distance))
        tilt_axis_angle = rng.uniform(0.0, 2 * np.pi)
        tilt = np.deg2rad(rng.uniform(0.0, max_tilt_deg))
        spin = np.deg2rad(rng.uniform(-25.0, 25.0))
        R = rotation_matrix([np.cos(tilt_axis_angle), np.sin(tilt_axis_angle), 0.0], tilt) @ rotation_matrix([0, 0, 1], spin)
        # aim the board centre at pixel (u, v): paraxially, undistorted, for a pinhole lens; along
        # the pixel's ray for a fisheye one
        fx, fy, cx, cy = camera.params[:4]
        if camera.model.opencv == "pinhole":
            direction = np.array([(u - cx) / f_eff * (f_eff / fx), (v - cy) / f_eff * (f_eff / fy), 1.0])
        else:
            _, ray = camera.unproject([[u, v]])
            if not np.isfinite(ray).all() or ray[0, 2] <= 0.2:
                continue
            direction = ray[0] / ray[0, 2]
        if port is not None:  # along the pixel's ray out of the port
            origin, ray = housed(camera, port).unproject([[u, v]])
            if not np.isfinite(ray).all() or ray[0, 2] <= 0.2:
                continue
            direction = (origin[0] + (z - origin[0, 2]) / ray[0, 2] * ray[0]) / z
        t = z * direction - R @ centre
        points = outline @ R.T + t
        if np.any(points[:, 2] <= 1e-6):
            continue
        pixels = project_points(points, camera, port)  # NaN where a point is not beyond the port
        if not np.isfinite(pixels).all():
            continue
        inside = ((pixels[:, 0] >= BORDER_PX) & (pixels[:, 0] <= width - 1 - BORDER_PX)
                  & (pixels[:, 1] >= BORDER_PX) & (pixels[:, 1] <= height - 1 - BORDER_PX))
        if not np.all(inside):
            continue
        # the lens model must be single-valued over the board (no fold of strong distortion)
        poses.append((R, t))
    return poses


def corner_views(camera, n_views: int, rng: np.random.Generator, *, pattern=(9, 6), square: float = 30.0,
                 noise_px: float = 0.3, max_tilt_deg: float = 45.0, port=None, distance=None):
    """Corners without images: ``n_views`` poses of :func:`sample_poses` (``port``, ``distance``
    as there), each board corner projected exactly through ``camera`` (and the port) plus Gaussian
    noise of ``noise_px`` per axis → (:class:`uwcalib.Observations`, the true poses [(R, t)])."""
    from ..detection.images import board_points
    from ..core.observations import Observations

    board = board_points(pattern, square)
    poses = sample_poses(n_views, camera, camera.image_size, pattern, square, square, rng, port=port,
                         max_tilt_deg=max_tilt_deg, distance=distance)
    image_points = [project_points(board @ R.T + t, camera, port) + rng.normal(0, noise_px, (len(board), 2))
                    for R, t in poses]
    return Observations([board] * len(poses), image_points, camera.image_size), poses


def corner_observations(camera, n_views: int, rng: np.random.Generator, **options):
    """The observations of :func:`corner_views` (the quick synthetic sets of the tests and benchmarks)."""
    return corner_views(camera, n_views, rng, **options)[0]
