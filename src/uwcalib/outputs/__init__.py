"""What a calibration becomes: calibration files (writing and loading), conversion, undistortion,
two calibrations compared, advice for the next views, the HTML report and its figures. Imports
the layers below (core, models, optim, detection, calib) only."""
