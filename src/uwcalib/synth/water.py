"""Underwater appearance: presets of physical parameters, and the image-space steps.

Each preset sets, per colour channel (R, G, B):

- ``beta`` — the attenuation coefficient, 1/m (Beer–Lambert: red fades first in ocean water,
  blue-green less; coastal and turbid water attenuate everything more);
- ``veil`` — the veiling light scattered back into a ray (the colour of the water itself);

and, applied to the rendered radiance in this order:

- forward scattering — a Gaussian blur of σ = ``blur_px`` + ``blur_px_per_m`` × the view's median
  path length (m);
- uneven lighting — a smooth spot (a lamp beside the camera): E = 1 − ``light_falloff`` ·
  (1 − exp(−r²/2σ²)), centre and width drawn per view (applied inside the renderer);
- sensor noise — Poisson shot noise at ``photons`` photo-electrons for full scale plus Gaussian
  read noise of ``read_noise`` (fraction of full scale); then 8-bit quantisation.

``none`` is a clean render (no water, even light, no noise) for geometry checks. Every random draw
comes from the generator passed in (seeded).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Water:
    name: str
    beta: tuple[float, float, float]
    veil: tuple[float, float, float]
    blur_px: float
    blur_px_per_m: float
    light_falloff: float
    photons: float
    read_noise: float
    gain: float = 1.0

    def as_dict(self) -> dict:
        return asdict(self)


WATER = {
    "none": Water("none", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0),
    "clear": Water("clear", (0.45, 0.08, 0.05), (0.02, 0.10, 0.14), 0.3, 0.3, 0.25, 4000.0, 0.004, 1.05),
    "coastal": Water("coastal", (0.9, 0.45, 0.55), (0.06, 0.24, 0.22), 0.6, 0.8, 0.45, 1500.0, 0.008, 1.1),
    "turbid": Water("turbid", (2.6, 2.0, 2.2), (0.12, 0.33, 0.29), 1.2, 1.6, 0.6, 300.0, 0.02, 1.15),
}


def illumination_field(image_size: tuple[int, int], water: Water, rng: np.random.Generator) -> np.ndarray:
    """(H, W) relative irradiance in [1 − falloff, 1]: a lamp spot, centre and width drawn."""
    width, height = image_size
    if water.light_falloff == 0.0:
        return np.ones((height, width))
    cx = rng.uniform(0.25, 0.75) * width
    cy = rng.uniform(0.25, 0.75) * height
    sigma = rng.uniform(0.35, 0.6) * width
    v, u = np.mgrid[0:height, 0:width]
    r2 = (u - cx) ** 2 + (v - cy) ** 2
    return 1.0 - water.light_falloff * (1.0 - np.exp(-r2 / (2.0 * sigma**2)))


def finish(radiance: np.ndarray, water: Water, path_m: float, rng: np.random.Generator,
           poisson: bool = True) -> np.ndarray:
    """Forward-scatter blur, exposure, sensor noise, 8-bit quantisation: (H, W, 3) RGB float →
    uint8 RGB. poisson=False draws the shot noise from its normal approximation (variance =
    mean; faster, for video frames; the two differ below a few photo-electrons)."""
    import cv2

    image = radiance * water.gain
    sigma = water.blur_px + water.blur_px_per_m * path_m
    if sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
    image = np.clip(image, 0.0, 1.0)
    if water.photons > 0 and poisson:
        image = rng.poisson(image * water.photons) / water.photons
    elif water.photons > 0:
        image = image + np.sqrt(image / water.photons) * rng.standard_normal(image.shape, dtype=np.float32)
    if water.read_noise > 0:
        image = image + rng.normal(0.0, water.read_noise, image.shape)
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)
