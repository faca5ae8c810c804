"""Calibration: the checked configuration, the objective, the search space, the start (OpenCV's
calibrations), the search, the refinement, the housings' calibration, the evaluation, the
uncertainty maths and the verdict. Imports core, models, optim and detection only."""
