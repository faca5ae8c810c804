"""``uwcalib rig-check``: the board's known lengths re-measured by a calibrated rig in captures not
used to calibrate it — the fisheries validation (Harvey & Shortis 1998; Shortis 2015, §5: a
known length measured throughout the volume, error in % against distance).

In every capture that two or more cameras saw, the corners both saw are triangulated
(:meth:`Rig.triangulate`, each corner once) and every distance between two of them at least half the board's
largest is compared with the board's: per capture the rms and mean error (%), the range
(the first camera's centre to the board's centre) and the predicted 1-σ (%) of those lengths
(:func:`.triangulate.lengths_between`).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from ..core.errors import InputError

#: lengths shorter than this share of the board's largest are left out (their % error is noise)
MIN_SHARE = 0.5


def _common_corners(captures, names, i):
    """(board points (K, 3), {camera: pixels (K, 2), NaN where it missed that corner}) of the
    corners capture ``i`` shows in at least two cameras."""
    points = {}
    for name in names:
        obj, img = captures[name][0][i], captures[name][1][i]
        if obj is None:
            continue
        for X, u in zip(obj, img):
            points.setdefault(tuple(np.round(X, 9)), {})[name] = u
    keys = [k for k, seen in points.items() if len(seen) >= 2]
    board = np.array(keys, float).reshape(-1, 3)
    pixels = {n: np.array([points[k].get(n, (np.nan, np.nan)) for k in keys], float).reshape(-1, 2) for n in names}
    return board, pixels


def check_captures(rig, captures, labels) -> list[dict]:
    """Rows ``{capture, range, lengths, rms_pct, mean_pct, predicted_pct}`` for every capture with
    corners seen by two of the rig's cameras (captures: as :func:`uwcalib.calibrate_rig` takes them)."""
    from .triangulate import lengths_between

    names = [n for n in rig.names if n in captures]
    rows = []
    for i, label in enumerate(labels):
        board, pixels = _common_corners(captures, names, i)
        if len(board) < 2:
            continue
        pairs = list(combinations(range(len(board)), 2))
        known = np.array([np.linalg.norm(board[a] - board[b]) for a, b in pairs])
        keep = known >= MIN_SHARE * known.max()
        a_idx = np.array([p[0] for p, k in zip(pairs, keep) if k])
        b_idx = np.array([p[1] for p, k in zip(pairs, keep) if k])
        X = rig.triangulate(pixels)  # every corner once, for its lengths and the range
        length, sigma = lengths_between(rig, X, X, a_idx, b_idx)
        error = 100.0 * (length / known[keep] - 1.0)
        rows.append({"capture": label, "range": float(np.linalg.norm(np.nanmean(np.asarray(X), axis=0))),
                     "lengths": int(keep.sum()), "rms_pct": float(np.sqrt(np.nanmean(error ** 2))),
                     "mean_pct": float(np.nanmean(error)),
                     "predicted_pct": _rms_pct(sigma / known[keep])})
    if not rows:
        raise InputError("rig-check: no capture shows the board in two of the rig's cameras")
    return rows


def _rms_pct(relative: np.ndarray) -> float:
    """100 × the rms of the finite values, NaN when there are none (a rig read from a ROS pair or a
    camchain records no covariance, so no predicted σ)."""
    finite = relative[np.isfinite(relative)]
    return float(100.0 * np.sqrt(np.mean(finite ** 2))) if finite.size else float("nan")


def rig_check(rig, folders: dict, pattern, square: float, *, detector: str = "auto", quiet: bool = True,
              cache_dir=None, board=None):
    """Detect and pair the images of ``folders`` ({camera: folder}, the rig's names) and
    :func:`check_captures` them → (rows, the pairing's line). board: a target or board file
    instead of the chessboard of ``pattern`` and ``square`` (ChArUco views may be partial)."""
    from .pairing import captures_from_folders

    unknown = [n for n in folders if n not in rig.cameras]
    if unknown:
        raise InputError(f"rig-check: no camera called {unknown[0]!r} in the rig ({', '.join(rig.names)})")
    captures, sizes, labels, pairing = captures_from_folders(folders, pattern, square, detector=detector, quiet=quiet,
                                                             cache_dir=cache_dir, board=board)
    for name, size in sizes.items():
        if tuple(size) != tuple(rig.cameras[name].image_size):
            raise InputError(f"rig-check: camera {name}'s images are {size[0]}x{size[1]}, the rig's "
                             f"{rig.cameras[name].image_size[0]}x{rig.cameras[name].image_size[1]}")
    return check_captures(rig, captures, labels), pairing.how


def format_rows(rows) -> str:
    lines = [f"{'capture':<28s} {'range':>10s} {'lengths':>8s} {'error rms %':>12s} {'mean %':>9s} "
             f"{'predicted 1σ %':>15s}"]
    for r in sorted(rows, key=lambda r: r["range"]):
        lines.append(f"{r['capture']:<28s} {r['range']:10.1f} {r['lengths']:8d} {r['rms_pct']:12.4f} "
                     f"{r['mean_pct']:9.4f} {r['predicted_pct']:15.4f}")
    errors = np.array([r["rms_pct"] for r in rows])
    lines.append(f"all {len(rows)} captures: length error rms {np.sqrt(np.mean(errors ** 2)):.4f} %")
    if not any(np.isfinite(r["predicted_pct"]) for r in rows):
        lines.append("(no predicted 1σ: the rig's file records no covariance, as a ROS pair or a camchain)")
    return "\n".join(lines)


def plot_rows(rows, path=None, unit: str = ""):
    """Error (%) against range: each capture's rms and mean length error, and the predicted 1σ;
    written to ``path`` (PNG, whole or not at all) when given. → the matplotlib figure."""
    from ..outputs.plotting import _pyplot, _save

    plt = _pyplot()
    rows = sorted(rows, key=lambda r: r["range"])
    x = [r["range"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(x, [r["rms_pct"] for r in rows], "o", label="length error rms")
    ax.plot(x, [r["mean_pct"] for r in rows], "x", label="mean (bias)")
    ax.plot(x, [r["predicted_pct"] for r in rows], "-", color="grey", label="predicted 1σ")
    ax.axhline(0.0, color="black", linewidth=0.5)
    ax.set_xlabel(f"range{f' ({unit})' if unit else ' (board unit)'}")
    ax.set_ylabel("length error (%)")
    ax.set_title("board lengths re-measured by the rig")
    ax.legend()
    fig.tight_layout()
    if path is not None:
        from pathlib import Path

        _save(fig, Path(path))
    return fig
