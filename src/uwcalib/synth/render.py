"""Rendering a planar checkerboard by inverse mapping, with underwater light transport.

For every sub-pixel sample, its ray (:mod:`.rays`) is intersected with the board plane and the
board's reflectance looked up: black and white squares, inside a white margin (the quiet zone a
printed board has), on a background beyond the board. The radiance reaching the camera along a
ray of length z in water is, per colour channel c (a single-scattering Beer–Lambert model)::

    L_c = rho · E(u, v) · exp(−beta_c z) + B_c · (1 − exp(−beta_c z))

— the board's reflectance rho lit by E (uneven lighting, a smooth field), attenuated, plus the
veiling light B_c scattered back into the ray. A ray that misses the board sees B_c (water to
infinity). Samples are averaged per pixel (anti-aliasing). The compiled kernel runs over rows in
parallel; each pixel is computed independently, so the image does not depend on the thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(parallel=True, cache=True, fastmath=False)
def _render(rays, shape, rotation, translation, board, reflectance, illumination, water, texture, use_texture,
            occluder):  # pragma: no cover
    """→ (height, width, 3) radiance. rays: (origins, has_origins, directions (H·s·W·s, 3) row-major
    samples, valid); shape: (height, width, s); board: (square, margin, cols, rows); reflectance:
    (black, white, background, occluder); water: (β (3,) per metre, veil (3,), metres per board
    unit) as one (7,) array; texture (Ht, Wt) in [0, 1] over the squares' area when use_texture;
    occluder (nx, ny, c): the board points with nx·x + ny·y > c are covered."""
    origins, has_origins, directions, valid = rays
    height, width, s = shape
    square, margin, cols, rows = board[0], board[1], int(board[2]), int(board[3])
    rho_black, rho_white, rho_background, rho_occluder = reflectance[0], reflectance[1], reflectance[2], reflectance[3]
    beta, veil, metres_per_unit = water[0:3], water[3:6], water[6]
    out = np.zeros((height, width, 3))
    normal0, normal1, normal2 = rotation[0, 2], rotation[1, 2], rotation[2, 2]
    n_dot_t = normal0 * translation[0] + normal1 * translation[1] + normal2 * translation[2]
    x_lo, x_hi = -square, cols * square          # the checker area, board frame
    y_lo, y_hi = -square, rows * square
    inv = 1.0 / (s * s)
    row_stride = width * s
    for v in numba.prange(height):
        for u in range(width):
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            for a in range(s):
                base = (v * s + a) * row_stride + u * s
                for b in range(s):
                    i = base + b
                    hit = False
                    rho = 0.0
                    path = 0.0
                    if valid[i]:
                        dx, dy, dz = directions[i, 0], directions[i, 1], directions[i, 2]
                        ox = oy = oz = 0.0
                        if has_origins:
                            ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
                        denom = normal0 * dx + normal1 * dy + normal2 * dz
                        if denom != 0.0:
                            lam = (n_dot_t - (normal0 * ox + normal1 * oy + normal2 * oz)) / denom
                            if lam > 0.0:
                                px = ox + lam * dx - translation[0]
                                py = oy + lam * dy - translation[1]
                                pz = oz + lam * dz - translation[2]
                                bx = rotation[0, 0] * px + rotation[1, 0] * py + rotation[2, 0] * pz
                                by = rotation[0, 1] * px + rotation[1, 1] * py + rotation[2, 1] * pz
                                if x_lo - margin <= bx <= x_hi + margin and y_lo - margin <= by <= y_hi + margin:
                                    hit = True
                                    path = lam * math.sqrt(dx * dx + dy * dy + dz * dz)
                                    if occluder[0] * bx + occluder[1] * by > occluder[2]:
                                        rho = rho_occluder
                                    elif x_lo <= bx < x_hi and y_lo <= by < y_hi:
                                        if use_texture:
                                            tx = int((bx - x_lo) / (x_hi - x_lo) * texture.shape[1])
                                            ty = int((by - y_lo) / (y_hi - y_lo) * texture.shape[0])
                                            tx = min(max(tx, 0), texture.shape[1] - 1)
                                            ty = min(max(ty, 0), texture.shape[0] - 1)
                                            rho = rho_black + (rho_white - rho_black) * texture[ty, tx]
                                        else:
                                            parity = (int(math.floor(bx / square)) + int(math.floor(by / square))) & 1
                                            rho = rho_black if parity == 0 else rho_white
                                    else:
                                        rho = rho_white
                    light = illumination[v, u]
                    for c in range(3):
                        if hit and beta[c] == 0.0:  # no water: exp(0) = 1, the same value without the exp
                            value = rho * light
                        elif hit:
                            transmit = math.exp(-beta[c] * path * metres_per_unit)
                            value = rho * light * transmit + veil[c] * (1.0 - transmit)
                        elif beta[c] > 0.0:
                            value = veil[c]
                        else:
                            value = rho_background * light
                        if c == 0:
                            acc0 += value
                        elif c == 1:
                            acc1 += value
                        else:
                            acc2 += value
            out[v, u, 0] = acc0 * inv
            out[v, u, 1] = acc1 * inv
            out[v, u, 2] = acc2 * inv
    return out


@dataclass(frozen=True)
class Reflectance:
    """Reflectances of the scene (0–1, the same in every channel): the board's black and white
    squares (its margin is white), the background beyond the board, and an occluder."""

    black: float = 0.04
    white: float = 0.85
    background: float = 0.25
    occluder: float = 0.3


def render_radiance(rays, image_size, supersample, pose, board, illumination, water,
                    reflectance: Reflectance = Reflectance(), texture=None, occluder=None) -> np.ndarray:
    """Radiance image (H, W, 3), RGB, for one board pose.

    rays: (origins or None, directions, valid) from :func:`.rays.camera_rays`; pose: (rotation
    (3, 3), translation (3,)), board → camera; board: (pattern (cols, rows) inner corners, square,
    margin), lengths in board units; illumination (H, W); water: (beta (3,) attenuation per metre,
    veil (3,) veiling light, metres per board unit). texture: (Ht, Wt) in [0, 1] (0 black, 1 white)
    over the squares' area (a ChArUco board's image), instead of the checker; occluder: (nx, ny,
    c), board points with nx·x + ny·y > c are covered by something of reflectance
    ``reflectance.occluder`` (a hand, a rope: a partial view).
    """
    origins, directions, valid = rays
    rotation, translation = pose
    pattern, square, margin = board
    beta, veil, metres_per_unit = water
    width, height = image_size
    has_origins = origins is not None
    rays_in = (origins if has_origins else np.zeros((1, 3), np.float32), has_origins, directions, valid)
    water_in = np.concatenate([np.asarray(beta, dtype=np.float64).ravel(), np.asarray(veil, dtype=np.float64).ravel(),
                               [float(metres_per_unit)]])
    return _render(rays_in, (height, width, supersample), np.ascontiguousarray(rotation, dtype=np.float64),
                   np.ascontiguousarray(translation, dtype=np.float64).ravel(),
                   np.array([float(square), float(margin), int(pattern[0]), int(pattern[1])], dtype=np.float64),
                   np.array([reflectance.black, reflectance.white, reflectance.background, reflectance.occluder],
                            dtype=np.float64),
                   np.ascontiguousarray(illumination, dtype=np.float64), water_in,
                   np.zeros((1, 1)) if texture is None else np.ascontiguousarray(texture, dtype=np.float64),
                   texture is not None,
                   np.array([0.0, 0.0, 1.0]) if occluder is None else np.asarray(occluder, dtype=np.float64))
