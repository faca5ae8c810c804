"""A rig scored against its ground truth (``rig_ground_truth.json``, as ``synth --rig`` writes
it beside the camera folders): per camera the baseline's error and the relative rotation's, each
with the rig's own 1-σ."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.geometry import rotation_angle_deg
from ..core.errors import InputError
from ..core.files import plain_json

#: the rig's ground truth, in the folder holding the camera folders
RIG_GROUND_TRUTH = "rig_ground_truth.json"


@dataclass
class RigScore:
    """One non-reference camera against the truth: baselines (‖t‖, the unit of the rig),
    baseline_error = estimated − true, rotation_error_deg = the angle of R R_true⁻¹,
    centre_error = ‖c − c_true‖ (the camera centre in the reference's frame); sigma_*: the rig's 1-σ."""

    name: str
    baseline: float
    true_baseline: float
    sigma_baseline: float
    rotation_error_deg: float
    sigma_rotation_deg: float
    centre_error: float

    @property
    def baseline_error(self) -> float:
        return self.baseline - self.true_baseline


def find_rig_truth(folders) -> Path | None:
    """``rig_ground_truth.json`` in the one folder holding every camera folder, or None."""
    parents = {Path(folder).resolve().parent for folder in folders}
    if len(parents) != 1:
        return None
    path = parents.pop() / RIG_GROUND_TRUTH
    return path if path.is_file() else None


def load_rig_truth(path) -> dict:
    """{folder name: (R (3, 3), t (3,))} (x_camera = R x_first + t) and the square it is in:
    → (poses by folder, square, unit); a broken file an :class:`InputError` naming it."""
    try:
        record = plain_json(Path(path).read_text(encoding="utf-8"), str(path), "a valid rig ground truth file")
        poses = {}
        for name in record["names"]:
            entry = record["cameras"][name]
            R, t = np.asarray(entry["R"], float), np.asarray(entry["t"], float)
            if R.shape != (3, 3) or t.shape != (3,) or not (np.isfinite(R).all() and np.isfinite(t).all()):
                raise ValueError(f"camera {name}: R must be 3x3 and t 3 finite numbers")
            poses[str(entry.get("folder", name))] = (R, t)
        if isinstance(record["square"], (str, bool)):
            raise ValueError(f"square {record['square']!r} is not a number")
        square = float(record["square"])
        if not square > 0:
            raise ValueError("square must be positive")
        offsets = {str(record["cameras"][name].get("folder", name)): float(record["offsets_s"][name])
                   for name in record["names"] if name in record.get("offsets_s", {})}
        return {"poses": poses, "square": square, "unit": str(record.get("unit", "mm")), "offsets": offsets}
    except InputError:  # a key given twice, named
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: not a valid rig ground truth file ({type(exc).__name__}: {exc})") from None


def score_rig(rig, folders: dict, truth: dict, square: float) -> list[RigScore]:
    """Each non-reference camera of ``rig`` (calibrated from ``folders``: name → folder, matched to
    the truth by folder name) against ``truth`` (:func:`load_rig_truth`), the truth's lengths
    scaled by ``square`` / its square (the rig's unit). The truth's poses are taken relative to
    the rig's reference camera, whichever camera that is."""
    by_name = {}
    for name, folder in folders.items():
        key = Path(folder).resolve().name
        if key not in truth["poses"]:
            raise InputError(f"camera {name}: its folder {key!r} is not in the rig ground truth "
                             f"(cameras {', '.join(truth['poses'])})")
        by_name[name] = truth["poses"][key]
    scale = square / truth["square"]
    R_ref, t_ref = by_name[rig.reference]
    scores = []
    for name in rig.names[1:]:
        R_true = by_name[name][0] @ R_ref.T
        t_true = (by_name[name][1] - R_true @ t_ref) * scale
        R, t = rig.extrinsics[name]
        scores.append(RigScore(name, rig.baseline(name), float(np.linalg.norm(t_true)),
                               rig.sigma_baseline.get(name, float("nan")), rotation_angle_deg(R @ R_true.T),
                               rig.sigma_rotation_deg.get(name, float("nan")),
                               float(np.linalg.norm(R.T @ t - R_true.T @ t_true))))
    return scores


def unit_of(truth: dict, square: float) -> str:
    """The unit the scores are in: the truth's when ``square`` is its square, else --square's."""
    return truth["unit"] if square == truth["square"] else "--square units"


def format_scores(scores: list[RigScore], path, unit: str) -> str:
    """The lines ``uwcalib rig`` prints: per camera the baseline's error and the rotation's, each
    with its metric, unit and its size in the rig's 1-σ."""
    lines = [f"against the ground truth {path}:"]
    for s in scores:
        lines.append(f"  {s.name}: baseline error {s.baseline_error:+.4g} {unit} (estimated − true ‖t‖: "
                     f"{s.baseline:.6g} against {s.true_baseline:.6g}; "
                     f"{_in_sigma(s.baseline_error, s.sigma_baseline, unit)}), rotation error "
                     f"{s.rotation_error_deg:.3g}° (the angle of R·R_trueᵀ; "
                     f"{_in_sigma(s.rotation_error_deg, s.sigma_rotation_deg, '°')}), camera centre error "
                     f"{s.centre_error:.4g} {unit} (‖c − c_true‖)")
    return "\n".join(lines)


def _in_sigma(error: float, sigma: float, unit: str) -> str:
    return f"{abs(error) / sigma:.2g}σ, the rig's 1-σ {sigma:.3g}{'' if unit == '°' else ' '}{unit}" if sigma > 0 \
        else "no σ"


def format_offset_scores(offsets: dict, folders: dict, truth: dict) -> str:
    """Lines scoring the videos' clock offsets ({camera: :class:`.video_sync.Offset`}) against the
    truth's (``offsets_s``, matched by the video's file name), "" when it has none."""
    lines = []
    for name, offset in list(offsets.items())[1:]:
        true = truth.get("offsets", {}).get(Path(folders[name]).resolve().name)
        if true is None:
            continue
        error = offset.seconds - true
        within = f"; {abs(error) / offset.sigma:.2g}σ of the estimate's 1-σ {offset.sigma:.3g} s" if offset.sigma > 0 \
            else " (given)"
        lines.append(f"\n  {name}: clock offset error {error:+.4f} s ({error * offset.fps:+.2f} frames; estimated − "
                     f"true offset: {offset.seconds:+.4f} against {true:+.4f} s{within})")
    return "".join(lines)
