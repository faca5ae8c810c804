"""What ``uwcalib rig`` does, as a library call: camera folders → detection, pairing, the rig's
calibration, its files (the CLI only parses the options)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..core.errors import InputError
from .pairing import parse_assignments  # moved; still importable from here


def parse_per_camera(values, cameras, option: str = "--model", default=None):
    """``--model kb4`` (every camera) or ``--model left=kb4`` (repeatable; the others ``default``)."""
    values = list(values or ())
    if not values:
        return default
    if len(values) == 1 and "=" not in values[0]:
        return values[0]
    per = parse_assignments(values, option, f"left={default or 'VALUE'}")
    unknown = sorted(set(per) - set(cameras))
    if unknown:
        raise InputError(f"{option} {unknown[0]}=...: no camera called {unknown[0]!r} (cameras: {', '.join(cameras)})")
    return per


def parse_port(values) -> dict:
    """``--port port_distance=20 --port glass_thickness=8`` → {name: value} (names checked by the housing)."""
    port = {}
    for name, text in parse_assignments(values or (), "--port", "port_distance=20").items():
        try:
            port[name] = float(text)
        except ValueError:
            raise InputError(f"port {name}={text}: not a number", param="port") from None
    return port


class RigNotTrusted(InputError):
    """The rig's verdict is not ok: nothing was written (``force`` writes it, recorded as not
    trusted). ``rig``, ``how`` (the pairing) and ``scored`` (against the ground truth) for the summary."""

    def __init__(self, rig, how: str, scored: str = ""):
        super().__init__(f"rig not trusted, nothing written: {rig.verdict} (--force writes it anyway)")
        self.rig, self.how, self.scored = rig, how, scored


#: the unit of ``--square`` in metres, for the Kalibr camchain
UNITS = {"mm": 0.001, "cm": 0.01, "m": 1.0}


@dataclass(frozen=True)
class RigOutputs:
    """The files ``uwcalib rig`` writes (each optional): the rig as OpenCV YAML (``output``) and
    JSON, a ROS stereo pair into ``ros_dir`` (NAME.yaml each), a Kalibr camchain (lengths in metres
    from ``unit``, the unit of the square) and the HTML report; ``force``: written even when the
    rig is not trusted."""

    output: Path | None = None
    json_path: Path | None = None
    ros_dir: Path | None = None
    kalibr_path: Path | None = None
    report_path: Path | None = None
    unit: str = "mm"
    #: write them even when the rig's verdict is not ok (recorded as not trusted)
    force: bool = False


def rig_from_folders(folder_args, pattern, square: float, models=(), detector: str = "auto",
                     outputs: RigOutputs = RigOutputs(), quiet: bool = True, cache_dir=None, housings=(), port=(),
                     board=None, videos=None):
    """``uwcalib rig``: → (the rig, the pairing's line, the notes of earlier outputs replaced, the
    lines scoring it against the ground truth or ""). ``board``: a target (ChArUco or a board
    file's: partial views kept) instead of the chessboard of ``pattern`` and ``square``. Every
    camera an image folder, or every camera a video (their clocks, frames and captures by
    ``videos``, a :class:`.video_pairing.VideoSync`: offsets given or estimated). Writes
    the ``outputs`` given, all or none, and only when the rig's verdict is ok (else
    :class:`RigNotTrusted`, nothing written) unless ``outputs.force``. A ``rig_ground_truth.json`` in the folder
    holding the camera folders or videos (``synth --rig``) scores the rig (:mod:`.truth`)."""
    force = outputs.force
    output, json_path, ros_dir = outputs.output, outputs.json_path, outputs.ros_dir
    kalibr_path, report_path, unit = outputs.kalibr_path, outputs.report_path, outputs.unit
    from ..core.targets import parse_pattern
    from ..core.safety import check_outputs
    from .calibrate import calibrate_rig
    from .inputs import housings_and_ports
    from .files import save_rig_files
    from .pairing import captures_from_folders

    folders = parse_assignments(folder_args, "camera")
    if len(folders) < 2:
        raise InputError("uwcalib rig: give at least two cameras, NAME=FOLDER each (e.g. left=LEFT_DIR right=RIGHT_DIR)")
    sync = _video_sync(folders, videos)
    inputs = [Path(f) for f in folders.values()]
    if unit not in UNITS:
        raise InputError(f"square_unit {unit!r}: choose {', '.join(UNITS)}", param="square_unit")
    ros_paths = [Path(ros_dir) / f"{name}.yaml" for name in folders] if ros_dir is not None else []
    if ros_dir is not None and (len(folders) != 2 or (Path(ros_dir).exists() and not Path(ros_dir).is_dir())):
        raise InputError(f"ros {ros_dir}: a folder for a stereo pair's camera_info files (two cameras)", param="ros")
    check_outputs([("--output", output, "yaml"), ("--json", json_path, "json"), ("--kalibr", kalibr_path, "yaml"),
                   ("--report", report_path, "html"),
                   *[("--ros", p, "yaml") for p in ros_paths if Path(ros_dir).is_dir()]], inputs)
    model = parse_per_camera(models, list(folders), "--model", "opencv5")
    housing = parse_per_camera(housings, list(folders), "--housing")
    port_values = parse_port(port)
    if port_values and housing is None:
        raise InputError("port: only with --housing flat or dome", param="port")
    housings_and_ports(list(folders), housing, port_values or None)  # a missing port length: before the detection
    truth = _ground_truth(folders)  # a broken one said before the detection
    if board is None:
        pattern = parse_pattern(pattern) if isinstance(pattern, str) else pattern
    if sync is not None:
        from ..core.targets import Chessboard
        from .video_pairing import captures_from_videos

        target = board if board is not None else Chessboard(tuple(pattern), float(square))
        captures, sizes, labels, pairing, offsets = captures_from_videos(
            {n: Path(f) for n, f in folders.items()}, target, detector=detector, sync=sync)
    else:
        captures, sizes, labels, pairing = captures_from_folders(
            {n: Path(f) for n, f in folders.items()}, pattern, square, detector=detector, quiet=quiet,
            cache_dir=cache_dir, board=board)
        offsets = None
    rig = calibrate_rig(captures, sizes, model=model, housing=housing, port=port_values or None, capture_names=labels)
    scores, scored, unit_of_scores = _scores(rig, folders, truth, square if board is None else board.square)
    if offsets is not None and truth is not None:
        from .truth import format_offset_scores

        scored += format_offset_scores(offsets, folders, truth[1])
    if not rig.verdict.ok and not force:
        raise RigNotTrusted(rig, pairing.how, scored)
    extra = []
    if ros_paths:
        from .exports import ros_pair

        extra += [(path, text) for path, text in zip(ros_paths, ros_pair(rig).values())]
    if kalibr_path is not None:
        from .exports import kalibr_camchain

        extra.append((kalibr_path, kalibr_camchain(rig, UNITS[unit])))
    if report_path is not None:
        from .report import rig_report_html

        extra.append((report_path, rig_report_html(rig, pairing.how, scores, scored.partition("\n")[0],
                                                          unit_of_scores)))
    made = ros_paths and not Path(ros_dir).exists()  # the folder made here is removed again if the writes fail
    if made:
        Path(ros_dir).mkdir()
    try:
        replaced = save_rig_files(rig, [path for path in (output, json_path) if path is not None], extra)  # all or none
    except BaseException:
        if made and not any(Path(ros_dir).iterdir()):
            Path(ros_dir).rmdir()
        raise
    return rig, pairing.how, replaced, scored


def _video_sync(folders: dict, videos):
    """The :class:`.video_pairing.VideoSync` when every camera is a video (``videos``, or the
    default), None when every camera is a folder; a mixture, or ``videos`` for folders, refused."""
    from ..detection.images import is_video
    from .video_pairing import VideoSync
    from .video_sync import parse_offsets

    kinds = {name: is_video(value) for name, value in folders.items()}
    if any(kinds.values()) and not all(kinds.values()):
        video, folder = (next(n for n, k in kinds.items() if k is want) for want in (True, False))
        raise InputError(f"cameras {video} and {folder}: {video} is a video and {folder} is not; give every camera a "
                         "video or every camera an image folder")
    if not any(kinds.values()):
        if videos is not None:
            raise InputError("video options (offsets, max_frames, interpolate): only when every camera is a video")
        for name, folder in folders.items():
            if not Path(folder).is_dir():
                raise InputError(f"camera {name}: {folder} is not a folder")
        return None
    for name, video in folders.items():
        if not Path(video).is_file():
            raise InputError(f"camera {name}: {video}: " + ("no such file" if not Path(video).exists()
                                                          else "not a regular file"))
    videos = videos or VideoSync()
    from dataclasses import replace

    from ..detection.frames import FrameOptions

    FrameOptions(max_frames=videos.max_frames, selection=videos.selection)  # checked before the detection
    return replace(videos, offsets=parse_offsets(videos.offsets, list(folders)))


def _ground_truth(folders: dict):
    """(path, the truth) of the rig ground truth beside the camera folders, checked to name every
    camera's folder; None when there is none."""
    from .truth import find_rig_truth, load_rig_truth

    path = find_rig_truth(folders.values())
    if path is None:
        return None
    truth = load_rig_truth(path)
    for name, folder in folders.items():
        if Path(folder).resolve().name not in truth["poses"]:
            raise InputError(f"camera {name}: its folder {Path(folder).resolve().name!r} is not in {path} "
                             f"(cameras {', '.join(truth['poses'])}); move the folders or the file")
    return path, truth


def _scores(rig, folders: dict, truth, square: float):
    """(scores, their lines, their unit) of ``rig`` against ``truth`` ((path, record) or None: no scores)."""
    from .truth import format_scores, score_rig, unit_of

    if truth is None:
        return [], "", ""
    path, record = truth
    scores, unit = score_rig(rig, folders, record, square), unit_of(record, square)
    return scores, format_scores(scores, path, unit), unit
