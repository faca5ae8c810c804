"""``uwcalib live``: calibrate while the board is still in front of the camera.

A :class:`~uwcalib.live.session.LiveSession` reads a camera, a video file (played at its own
rate) or a stream URL on worker threads, screens every frame it can keep up with (the others are
skipped and counted), keeps frames by the video frame-selection rules of
:mod:`uwcalib.detection.frames` (:mod:`.selection`), recalibrates quickly after each kept frame and
says where the next view should go (:mod:`.guidance`); ``calibrate_now`` writes the full
calibration. :mod:`.server` serves a local page over a session (Starlette, uvicorn).

Layer: above ``outputs`` (and ``calib``), beside ``rig``; only the command line imports it.
"""


def __getattr__(name: str):
    """``from uwcalib.live import LiveSession`` (and ``make_app``), imported on first use."""
    if name == "LiveSession":
        from .session import LiveSession

        return LiveSession
    if name == "make_app":
        from .server import make_app

        return make_app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
