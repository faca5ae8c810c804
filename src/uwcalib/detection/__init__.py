"""From pictures to observations: images and video input (:mod:`.images`, :mod:`.frames`), the
chessboard and ChArUco detectors (:mod:`.images`, :mod:`.charuco`), corner refinement
(:mod:`.corners`), ``--pattern auto`` (:mod:`.board_size`). Imports core and models only.

Old import path: ``uwcalib.detection`` was one module, now :mod:`.images`; its names are still
reachable here (``from uwcalib.detection import detect``), looked up on first use so that importing
one module of this package does not import them all."""


def __getattr__(name: str):
    # the old module uwcalib.detection's names (kept for users and scripts; see the docstring)
    if name.startswith("__"):
        raise AttributeError(name)
    from . import images

    try:
        return getattr(images, name)
    except AttributeError:
        raise AttributeError(f"module 'uwcalib.detection' has no attribute {name!r}") from None
