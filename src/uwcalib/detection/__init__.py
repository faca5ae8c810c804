"""From pictures to observations, bottom up: images read and chessboards found (:mod:`.images`,
corner refinement in :mod:`.corners`), ChArUco boards (:mod:`.charuco`), ``--pattern auto``
(:mod:`.board_size`), one view's detection and the views put together (:mod:`.views`), video
frames (:mod:`.frames`), and :func:`~.observe.detect` over a folder, a list or a video
(:mod:`.observe`). Imports core and models only.

Old import path: ``uwcalib.detection`` was one module; its names are still reachable here
(``from uwcalib.detection import detect``), looked up on first use so that importing one module
of this package does not import them all."""

_OLD_MODULE_NOW_IN = ("observe", "views", "images")


def __getattr__(name: str):
    # the old module uwcalib.detection's names (kept for users and scripts; see the docstring)
    if name.startswith("__"):
        raise AttributeError(name)
    import importlib

    for module in _OLD_MODULE_NOW_IN:
        found = getattr(importlib.import_module(f"{__name__}.{module}"), name, _OLD_MODULE_NOW_IN)
        if found is not _OLD_MODULE_NOW_IN:
            return found
    raise AttributeError(f"module 'uwcalib.detection' has no attribute {name!r}")
