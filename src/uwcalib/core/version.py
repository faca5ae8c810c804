"""uwcalib's version (one place: the package root, the calibration files and the synthetic
sets' provenance read it from here)."""

__version__ = "0.1.0"
