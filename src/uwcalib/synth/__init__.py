"""Synthetic calibration images with exact ground truth (``uwcalib synth``).

:mod:`.rays` — exact inverse lens model, flat-port refraction; :mod:`.render` — the board by
inverse mapping with underwater light transport; :mod:`.water` — presets and image-space effects;
:mod:`.scene` — poses and forward projection; :mod:`.dataset` — the folder and ground_truth.json.
"""

from .dataset import GROUND_TRUTH, SynthSpec, default_dataset, load_ground_truth, synthesize
from .rays import DomePort, FlatPort, housed

__all__ = ["GROUND_TRUTH", "DomePort", "FlatPort", "housed", "SynthSpec", "default_dataset", "load_ground_truth", "synthesize"]
