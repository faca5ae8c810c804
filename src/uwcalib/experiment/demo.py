"""Every optimiser on one data set, side by side (``uwcalib demo``, ``uwcalib compare``)."""

from __future__ import annotations

import time

from ..calib.pipeline import OPTIMIZERS, calibrate
from ..calib.scoring import GROUND_TRUTH_FIELDS, GROUND_TRUTH_LABELS


#: iterations of the untimed warm-up run of each optimiser
WARM_UP_ITERATIONS = 2


def compare(obs, optimizers=OPTIMIZERS, *, iterations: int = 500, seed: int = 0, ground_truth=None,
            progress=None, **options) -> list[dict]:
    """Calibrate ``obs`` with each optimiser (its own answer, without the joint refinement unless
    ``refine=True``); one row per optimiser: errors under every metric, ground-truth errors (when
    ``ground_truth`` is given), evaluations and seconds.

    ``seconds`` is measured warm: each optimiser first runs :data:`WARM_UP_ITERATIONS` iterations
    untimed (a first run compiles or loads numba's kernels: 15-30 s once, which made OpenCV's own
    calibration look slower than ORSMA); that run's time is ``warmup_seconds``. ``progress(line)``
    is told as each optimiser finishes."""
    options.setdefault("refine", False)  # each optimiser's own answer: the paper's comparison
    rows = []
    for name in optimizers:
        budget = (lambda n: {}) if name == "zhang" else (lambda n: {"iterations": n})  # zhang: OpenCV's alone
        t0 = time.perf_counter()
        calibrate(obs, optimizer=name, **budget(min(iterations, WARM_UP_ITERATIONS)), seed=seed,
                  ground_truth=ground_truth, **options)
        t1 = time.perf_counter()
        res = calibrate(obs, optimizer=name, **budget(iterations), seed=seed, ground_truth=ground_truth, **options)
        row = {"optimizer": name, **{f"error_{m}": v for m, v in res.metrics.items()},
               "nfev": res.nfev, "seconds": time.perf_counter() - t1, "warmup_seconds": t1 - t0}
        if progress is not None:
            progress(f"  {name}: {row['seconds']:.2f} s (warm-up {row['warmup_seconds']:.2f} s)")
        if res.ground_truth is not None:
            row.update(res.ground_truth)
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """A fixed-width text table of :func:`compare` rows (errors in px, metric named)."""
    columns = [("optimizer", "optimizer", "{:<9s}"), ("error_rms", "rms px", "{:>9.5f}"),
               ("error_mean", "mean px", "{:>9.5f}")]
    if rows and "projection_diff_px" in rows[0]:
        columns += [(k, GROUND_TRUTH_LABELS[k], "{:>%d.4g}" % max(9, len(GROUND_TRUTH_LABELS[k])))
                    for k in GROUND_TRUTH_FIELDS]
    columns += [("nfev", "nfev", "{:>7d}"), ("seconds", "s", "{:>6.2f}")]
    widths = [max(len(label), len(fmt.format(rows[0][key])) if rows and rows[0].get(key) is not None else 3)
              for key, label, fmt in columns]
    lines = ["  ".join(label.rjust(w) if i else label.ljust(w) for i, ((_, label, _), w) in enumerate(zip(columns, widths)))]
    for row in rows:
        cells = []
        for i, ((key, _, fmt), w) in enumerate(zip(columns, widths)):
            value = row.get(key)
            text = "n/a" if value is None else fmt.format(value)
            cells.append(text.ljust(w) if i == 0 else text.rjust(w))
        lines.append("  ".join(cells))
    return "\n".join(lines + _legend(rows))


def _legend(rows: list[dict]) -> list[str]:
    """What the columns mean, and the table's conclusion (computed from the rows)."""
    if not rows:
        return []
    legend = ["", "rms px, mean px: reprojection error over every corner (rms: OpenCV's definition); nfev: candidates "
              "scored; s: wall time of the run, measured warm (after an untimed "
              f"{WARM_UP_ITERATIONS}-iteration run of each optimiser: "
              f"{sum(r.get('warmup_seconds', 0.0) for r in rows):.1f} s in all, compiling included)."]
    key = "projection_diff_px" if rows[0].get("projection_diff_px") is not None else "error_rms"
    if key == "projection_diff_px":
        legend.append("fx/fy error %, pp error px: against the true camera; projection diff px: mean distance "
                      "between the true and the calibrated projections over the image; held-out rms px: on views "
                      "not used to calibrate.")
    best = min(rows, key=lambda r: r[key])
    zhang = next((r for r in rows if r["optimizer"] == "zhang"), None)
    what = GROUND_TRUTH_LABELS.get(key, "rms px")
    if zhang is None or best is zhang:
        legend.append(f"Conclusion: the lowest {what} is {best['optimizer']}'s ({best[key]:.4g}).")
    else:
        legend.append(f"Conclusion: {best['optimizer']} has the lowest {what} ({best[key]:.4g} against OpenCV's "
                      f"{zhang[key]:.4g}, zhang), at {best['seconds']:.2f} s against {zhang['seconds']:.2f} s.")
    return legend
