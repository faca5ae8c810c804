"""Every optimiser on one data set, side by side (``uwcalib demo``, ``uwcalib compare``)."""

from __future__ import annotations

import time

from ..calib.pipeline import OPTIMIZERS, calibrate
from ..calib.scoring import GROUND_TRUTH_FIELDS, GROUND_TRUTH_LABELS


def compare(obs, optimizers=OPTIMIZERS, *, iterations: int = 500, seed: int = 0, ground_truth=None,
            **options) -> list[dict]:
    """Calibrate ``obs`` with each optimiser (its own answer, without the joint refinement unless
    ``refine=True``); one row per optimiser: errors under every metric, ground-truth errors (when
    ``ground_truth`` is given), evaluations and seconds."""
    options.setdefault("refine", False)  # each optimiser's own answer: the paper's comparison
    rows = []
    for name in optimizers:
        t0 = time.perf_counter()
        res = calibrate(obs, optimizer=name, iterations=iterations, seed=seed, ground_truth=ground_truth, **options)
        row = {"optimizer": name, **{f"error_{m}": v for m, v in res.metrics.items()},
               "nfev": res.nfev, "seconds": time.perf_counter() - t0}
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
    return "\n".join(lines)
