"""The verdict's evidence on the real sets and on the audit's bad cases (issue 23): prints, per
case, the rms, the detector's median per-corner sigma, their ratio, the image cells covered, the
relative std of fx and the projection uncertainty (median / max over the image at the boards'
median distance), and the verdict. Figures quoted in docs/trust.md.

    .venv/bin/python benchmarks/verdict_real_sets.py [--quick]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

import uwcalib
from uwcalib.calib.verdict import assess, evidence

DATA = Path(os.environ.get("UWCALIB_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")

REAL = [  # (label, folder, pattern, square, model, detector)
    ("left", "opencv-samples-chessboard-9x6/left", (9, 6), 1.0, "opencv5", "classic"),
    ("left --square 1e6", "opencv-samples-chessboard-9x6/left", (9, 6), 1e6, "opencv5", "classic"),
    ("sixer51 underwater", "sixer51-underwater-dome-8x6/underwater", (8, 6), 30.0, "opencv5", "classic"),
    ("sixer51 air", "sixer51-underwater-dome-8x6/air", (8, 6), 30.0, "opencv5", "classic"),
    ("bluerov", "bluerov-playground-wideangle-7x5", (7, 5), 1.0, "opencv5", "auto"),
    ("fisheye1 kb4", "urban-ocamcalib-fisheye-6x8/fisheye1", (6, 8), 32.5, "kb4", "auto"),
    ("fisheye2 kb4", "urban-ocamcalib-fisheye-6x8/fisheye2", (6, 8), 117.0, "kb4", "auto"),
]


def line(label, result):
    e = evidence(result)
    verdict = assess(result)
    print(f"{label:28s} rms {result.rms:7.3f} px  sigma_det {e['sigma_px']:.3g} px  rms/sigma {e['rms_per_sigma']:6.2f}  "
          f"cells {e['covered_cells']}/{e['cells']}  std(fx)/fx {e['rel_std_fx']:.2%}  "
          f"proj. 1-sigma median {e['projection_median_px']:.3g} max {e['projection_max_px']:.3g} px  "
          f"verdict {'ok' if verdict.ok else 'REFUSED: ' + str(verdict)}", flush=True)


def main(quick: bool) -> None:
    for label, folder, pattern, square, model, detector in REAL[:2] if quick else REAL:
        obs = uwcalib.detect(DATA / folder, pattern, square, detector=detector, quiet=True)
        line(label, uwcalib.calibrate(obs, optimizer="zhang", model=model))
    # the audit's bad cases: two cameras mixed; a board seen in one quadrant only
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_trust_round3 import mixed_cameras, one_quadrant  # noqa: E402

    line("two cameras mixed (synthetic)", uwcalib.calibrate(mixed_cameras(), optimizer="zhang"))
    line("one quadrant (synthetic)", uwcalib.calibrate(one_quadrant(), optimizer="zhang"))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main("--quick" in sys.argv)
