""""Calibrate now": the full calibration of a live session's kept frames and its files, written
with uwcalib's safe writers (a new or empty folder; each file whole or not at all; nothing
uwcalib did not write replaced)."""

from __future__ import annotations

from pathlib import Path

from ..calib.pipeline import calibrate
from ..calib.verdict import verdict_of
from ..core.errors import InputError
from ..core.safety import check_new_folder, ensure_folder, write_files
from ..detection.frames import write_frames
from ..outputs.calibfile import result_record, to_yaml
from ..outputs.html_report import calibration_report_html

#: the files of one "calibrate now", inside its folder
CALIBRATION_FILE = "calibration.yaml"
REPORT_FILE = "report.html"
FRAMES_FOLDER = "frames"


def next_folder(parent, stem: str = "calibration") -> Path:
    """``parent/stem-001``, ``-002`` …: the first that does not exist yet."""
    parent = Path(parent)
    for n in range(1, 10000):
        folder = parent / f"{stem}-{n:03d}"
        if not folder.exists():
            return folder
    raise InputError(f"{parent}: {stem}-001 to {stem}-9999 all exist; choose another folder")


def calibrate_and_write(obs, frames: dict, report, target, options: dict, folder: Path, force: bool = False,
                        html: bool = True) -> dict:
    """Calibrate ``obs`` with ``options`` and write the folder (:meth:`LiveSession.calibrate_now`;
    html: with the HTML report, some seconds on two cores)."""
    folder = check_new_folder(folder, "calibrate now: folder")
    result = calibrate(obs, **options)
    verdict = verdict_of(result)
    summary = {"folder": str(folder), "files": [], "model": result.model, "views": len(result.per_view_rms),
               "rms_px": float(result.rms), "verdict": str(verdict), "ok": bool(verdict.ok),
               "parameters": dict(zip(result.param_names, map(float, result.camera.params)))}
    if not verdict.ok and not force:
        return {**summary, "note": "calibration not trusted, nothing written"}
    contents = [(folder / CALIBRATION_FILE, to_yaml(result_record(result)))]
    if html:
        contents.append((folder / REPORT_FILE, calibration_report_html(result, obs)))
    ensure_folder(folder, "calibrate now: folder")
    write_files(contents)
    write_frames(folder / FRAMES_FOLDER, frames, report, target)
    return {**summary, "files": [str(path) for path, _ in contents] + [str(folder / FRAMES_FOLDER)]}
