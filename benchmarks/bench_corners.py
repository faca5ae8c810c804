"""Corner refinement benchmark (issue 15). Run: .venv/bin/python benchmarks/bench_corners.py

Renders the synthetic sets (uwcalib synth --water clear|coastal|turbid --seed 0) into
$TMPDIR/uwcalib-bench-corners once and caches the coarse detections there; needs $UWCALIB_DATA.
Metrics: "held-out rms px" = views dealt round-robin into 4 folds, calibrate on 3 (OpenCV's
calibrateCamera pinhole LM; Kannala-Brandt on the fisheye sets: cv2.fisheye.calibrate with
RECOMPUTE_EXTRINSIC|FIX_SKEW and a scipy least_squares KB fit, the lower of the two), pose of each
held-out view by PnP with those intrinsics, RMS over all held-out corners (OpenCV's definition).
"median px" = median distance to the true corners. Every refinement starts from the same coarse
detections (auto detector order: classic, classic+CLAHE, SB, SB+CLAHE), except "sb": OpenCV's
findChessboardCornersSB (EXHAUSTIVE | ACCURACY) run on its own, its corners as they come, on the
views where it finds the board (their number is printed).

--weights: uwcalib's calibration (the default pipeline; kb4 on the fisheye sets) with every corner
the same (weights none) and weighted by the detector's σ (weights detector,
uwcalib.refine.corner_weights): 4-fold held-out rms on the real sets (unweighted, OpenCV's
definition), and on rendered sets (clear, coastal, turbid; seeds 0-4) the errors against the ground
truth (focal %, principal point px, projection difference over the image px), median over seeds.

--timing: the time to detect each set, today's way (the auto detector's finder + one cornerSubPix
window per image, serially) against uwcalib's (the finder + refine_corners; serially, and
uwcalib.detection.in_order over the images on 2 threads), in the same process, 3 repeats, the
best of each; and the same with another process keeping one core busy (--busy).

--radial: does the refinement lose accuracy toward a fisheye's edge, where squares shrink and edges
bend? A rendered Kannala-Brandt camera (uwcalib synth --model kb4, 170 deg, clear water, seeds 0-2):
the median distance of uwcalib's corners from the true ones, and their mean offset along the radius
(+ outward), by distance from the principal point.
"""

import os, sys, subprocess, tempfile, time, pickle, json
import numpy as np, cv2
from scipy.optimize import least_squares
from pathlib import Path


class _D:
    @staticmethod
    def board_points(pattern, square):
        cols, rows = pattern
        grid = np.zeros((rows * cols, 3))
        grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
        return grid


detection = _D()
D = Path(os.environ.get("UWCALIB_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
SYNTH = Path(tempfile.gettempdir()) / "uwcalib-bench-corners"
SETS = {
    "left": (D / "opencv-samples-chessboard-9x6/left", (9, 6), "pinhole"),
    "rov": (D / "bluerov-playground-wideangle-7x5", (7, 5), "pinhole"),
    "dome": (D / "sixer51-underwater-dome-8x6/underwater", (8, 6), "pinhole"),
    "fisheye1": (D / "urban-ocamcalib-fisheye-6x8/fisheye1", (6, 8), "kb"),
    "fisheye2": (D / "urban-ocamcalib-fisheye-6x8/fisheye2", (6, 8), "kb"),
}
SYN = {w: (SYNTH / w, (9, 6), "pinhole") for w in ("clear", "coastal", "turbid")}


def raw(key):
    f = SYNTH / f"raw_{key}.pkl"
    if f.exists():
        return pickle.load(open(f, "rb"))
    p, pat, _ = {**SETS, **SYN}[key]
    from uwcalib.detection import images as detection

    out = []
    for path in detection.list_images(p):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        for m, fn, cl in [
            ("classic", detection._find_classic, False),
            ("classic+clahe", detection._find_classic, True),
            ("sb", detection._find_sb, False),
            ("sb+clahe", detection._find_sb, True),
        ]:
            img = gray
            if cl:
                img = detection._clahe(gray)
            c = fn(img, pat)
            if c is None:
                continue
            if fn is detection._find_sb and detection.validate_grid(gray, c, pat):
                continue
            out.append((path.name, gray, c.astype(np.float64), m))
            break
    pickle.dump(out, open(f, "wb"))
    return out


FAILS = []


def held_out(pts_list, key, size, folds=4):
    _, pat, model = {**SETS, **SYN}[key]
    obj = detection.board_points(pat, 1.0).astype(np.float64)
    n = len(pts_list)
    res = []
    tr = []
    for k in range(folds):
        tr_i = [i for i in range(n) if i % folds != k]
        te = [i for i in range(n) if i % folds == k]
        if model == "pinhole":
            rms, K, d, _, _ = cv2.calibrateCamera(
                [obj.astype(np.float32)] * len(tr_i),
                [pts_list[i].astype(np.float32) for i in tr_i],
                size,
                None,
                None,
            )
            tr.append(rms)
            for i in te:
                ok, r, t = cv2.solvePnP(obj, pts_list[i], K, d, flags=cv2.SOLVEPNP_ITERATIVE)
                r, t = cv2.solvePnPRefineLM(obj, pts_list[i], K, d, r, t)
                pr, _ = cv2.projectPoints(obj, r, t, K, d)
                res.append(pr.reshape(-1, 2) - pts_list[i])
        else:
            o = [obj.reshape(-1, 1, 3)] * len(tr_i)
            ip = [pts_list[i].reshape(-1, 1, 2) for i in tr_i]
            try:
                rms, K, d, _, _ = cv2.fisheye.calibrate(
                    o,
                    ip,
                    size,
                    np.eye(3),
                    np.zeros(4),
                    flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW,
                    criteria=(3, 100, 1e-10),
                )
                k = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d.ravel()]
            except cv2.error:
                rms, k = np.inf, None
            # cv2.fisheye can also return a diverged fit without raising (seen on fisheye2: a fold
            # at 16 px after a 1e-13 px change of the corners): the scipy fit wins when it is lower
            scipy_rms, scipy_k = kb_calibrate([obj] * len(tr_i), [pts_list[i] for i in tr_i], size)
            if scipy_rms < rms:
                rms, k = scipy_rms, scipy_k
                FAILS.append(key)
            tr.append(rms)
            for i in te:
                r, t = init_pose(obj, pts_list[i], k)
                r, t = pose_fit(obj, pts_list[i], k, r, t)
                res.append(kb_project(obj, r, t, k) - pts_list[i])
    r = np.concatenate(res)
    return float(np.sqrt((r**2).sum(1).mean())), float(np.mean(tr))


def held_out_by_coverage(pts_list, key, size, folds=4):
    """The fisheye sets' held-out rms (scipy Kannala-Brandt fits) split at the largest distance from
    the principal point that the fold's training corners reach: (rms within, n within, rms beyond,
    n beyond) — the corners beyond are the model's extrapolation, not the detector's error."""
    _, pat, _ = {**SETS, **SYN}[key]
    obj = detection.board_points(pat, 1.0).astype(np.float64)
    n = len(pts_list)
    inside, outside = [], []
    for k in range(folds):
        tr_i = [i for i in range(n) if i % folds != k]
        _, kk = kb_calibrate([obj] * len(tr_i), [pts_list[i] for i in tr_i], size)
        reach = max(np.linalg.norm(pts_list[i] - kk[2:4], axis=1).max() for i in tr_i)
        for i in (i for i in range(n) if i % folds == k):
            r, t = pose_fit(obj, pts_list[i], kk, *init_pose(obj, pts_list[i], kk))
            e = kb_project(obj, r, t, kk) - pts_list[i]
            beyond = np.linalg.norm(pts_list[i] - kk[2:4], axis=1) > reach
            inside.append(e[~beyond])
            outside.append(e[beyond])
    rms = lambda e: float(np.sqrt((e ** 2).sum(1).mean())) if len(e) else float("nan")  # noqa: E731
    inside, outside = np.concatenate(inside), np.concatenate(outside)
    return rms(inside), len(inside), rms(outside), len(outside)


def truth_err(key, names, pts):
    gt = json.load(open(SYN[key][0] / "ground_truth.json"))
    tc = {v["name"]: np.array(v["corners"]) for v in gt["views"]}
    e = []
    for n, p in zip(names, pts):
        t = tc[n]
        d1 = np.linalg.norm(p - t, axis=1)
        d2 = np.linalg.norm(p[::-1] - t, axis=1)
        e.append(d1 if d1.mean() < d2.mean() else d2)
    e = np.concatenate(e)
    return float(np.median(e)), float(np.sqrt((e**2).mean()))


def evaluate(key, refine):
    R = raw(key)
    size = (R[0][1].shape[1], R[0][1].shape[0])
    t = time.perf_counter()
    pts = [refine(g, c, {**SETS, **SYN}[key][1], m) for _, g, c, m in R]
    dt = time.perf_counter() - t
    names = [r[0] for r in R]
    out = dict(time=dt)
    if key in SYN:
        out["med"], out["rmse"] = truth_err(key, names, pts)
    else:
        out["ho"], out["tr"] = held_out(pts, key, size)
    return out


def kb_project(obj, rvec, tvec, k):
    fx, fy, cx, cy, k1, k2, k3, k4 = k
    R, _ = cv2.Rodrigues(np.asarray(rvec, float))
    X = obj @ R.T + tvec
    a = X[:, 0] / X[:, 2]
    b = X[:, 1] / X[:, 2]
    r = np.hypot(a, b)
    th = np.arctan(r)
    thd = th * (1 + k1 * th**2 + k2 * th**4 + k3 * th**6 + k4 * th**8)
    s = np.where(r > 1e-12, thd / np.maximum(r, 1e-12), 1.0)
    return np.stack([fx * a * s + cx, fy * b * s + cy], 1)


def init_pose(obj, img, k):
    K = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
    und = cv2.fisheye.undistortPoints(
        img.reshape(-1, 1, 2).astype(np.float64), K, np.array(k[4:], float)
    ).reshape(-1, 2)
    ok, r, t = cv2.solvePnP(obj, und, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
    return r.ravel(), t.ravel()


def pose_fit(obj, img, k, r, t):
    f = lambda p: (kb_project(obj, p[:3], p[3:], k) - img).ravel()
    s = least_squares(f, np.r_[r, t], method="lm")
    return s.x[:3], s.x[3:]


def kb_calibrate(objs, imgs, size):
    w, h = size
    k = np.array([max(w, h) / 2.5, max(w, h) / 2.5, w / 2, h / 2, 0, 0, 0, 0])
    poses = [init_pose(o, i, k) for o, i in zip(objs, imgs)]
    # first intrinsics-only alternate with poses once
    V = len(objs)

    def res(p):
        kk = p[:8]
        out = []
        for v in range(V):
            out.append(
                (
                    kb_project(objs[v], p[8 + 6 * v : 11 + 6 * v], p[11 + 6 * v : 14 + 6 * v], kk) - imgs[v]
                ).ravel()
            )
        return np.concatenate(out)

    p0 = np.r_[k, np.concatenate([np.r_[r, t] for r, t in poses])]
    s = least_squares(res, p0, method="trf", x_scale="jac", max_nfev=200)
    r = s.fun.reshape(-1, 2)
    rms = float(np.sqrt((r**2).sum(1).mean()))
    return rms, s.x[:8]


def today(gray, corners, pattern, method):
    """uwcalib before issue 15: cornerSubPix, one half-window per image, 0.4 x median gap, 3..11 px."""
    gaps = np.linalg.norm(corners[:, None] - corners[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    half = int(np.clip(round(0.4 * float(np.median(gaps.min(axis=1)))), 3, 11))
    if method.startswith("sb"):
        return corners  # SB corners were not refined
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    return (
        cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2).astype(np.float32), (half, half), (-1, -1), crit)
        .reshape(-1, 2)
        .astype(float)
    )


def subpix11(gray, corners, pattern, method):
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    return (
        cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2).astype(np.float32), (5, 5), (-1, -1), crit)
        .reshape(-1, 2)
        .astype(float)
    )


def new(gray, corners, pattern, method):
    from uwcalib.detection.corners import refine_corners

    return refine_corners(gray, corners, pattern)[0]


def sb(gray, corners, pattern, method):
    ok, c = cv2.findChessboardCornersSB(gray, pattern, cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
                                        | cv2.CALIB_CB_ACCURACY)
    return c.reshape(-1, 2).astype(float) if ok else None


def evaluate_sb(key):
    R = raw(key)
    size = (R[0][1].shape[1], R[0][1].shape[0])
    pattern = {**SETS, **SYN}[key][1]
    t = time.perf_counter()
    found = [(name, sb(g, None, pattern, "")) for name, g, _, _ in R]
    dt = time.perf_counter() - t
    names = [n for n, c in found if c is not None]
    pts = [c for _, c in found if c is not None]
    out = dict(time=dt, views=f"{len(pts)}/{len(R)}")
    if key in SYN:
        out["med"], out["rmse"] = truth_err(key, names, pts)
    else:
        out["ho"], out["tr"] = held_out(pts, key, size)
    return out


def finder(gray, pattern):
    """The auto detector's coarse corners (as raw()), or None."""
    from uwcalib.detection import images as detection

    for fn, enhance in ((detection._find_classic, False), (detection._find_classic, True),
                        (detection._find_sb, False), (detection._find_sb, True)):
        c = fn(detection._clahe(gray) if enhance else gray, pattern)
        if c is not None and not (fn is detection._find_sb and detection.validate_grid(gray, c, pattern)):
            return c.astype(np.float64)
    return None


def timing(busy=False):
    from uwcalib.detection.images import in_order

    hog = None
    if busy:
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        print(f"\n== detection time per set, s (best of 3){', one core kept busy' if busy else ''} ==")
        print(f"{'set':10s} {'views':>5s} {'today':>7s} {'new, 1 thread':>14s} {'ratio':>6s} "
              f"{'new, 2 threads':>15s} {'ratio':>6s}")
        for key in list(SETS) + list(SYN):
            folder, pattern, _ = {**SETS, **SYN}[key]
            from uwcalib.detection.images import list_images

            grays = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in list_images(folder)]

            def run(refine, gray):
                c = finder(gray, pattern)
                return None if c is None else refine(gray, c, pattern, "classic")

            best = {}
            for label, refine, workers in (("today", today, 1), ("new1", new, 1), ("new2", new, 2)):
                times = []
                for _ in range(3):
                    t = time.perf_counter()
                    list(in_order(lambda g: run(refine, g), grays, workers))
                    times.append(time.perf_counter() - t)
                best[label] = min(times)
            print(f"{key:10s} {len(grays):5d} {best['today']:7.3f} {best['new1']:14.3f} "
                  f"{best['new1'] / best['today']:6.2f} {best['new2']:15.3f} {best['new2'] / best['today']:6.2f}",
                  flush=True)
    finally:
        if hog is not None:
            hog.kill()


def weights_part(seeds=5):
    import uwcalib
    from uwcalib.detection.observe import detect
    from uwcalib.calib.diagnostics import cross_validate
    from uwcalib.calib.scoring import GroundTruth

    cache = SYNTH / "detections"
    print("\n== corner weights: 4-fold held-out rms px (unweighted figure) on the real sets ==")
    print(f"{'set':10s} {'model':7s} {'weights none':>13s} {'detector':>9s} {'floor px':>9s}")
    for key, (folder, pattern, kind) in SETS.items():
        model = "kb4" if kind == "kb" else "opencv5"
        obs = detect(folder, pattern, 1.0, quiet=True, cache_dir=cache)
        row = {}
        for weights in ("none", "detector"):
            fit = lambda o: uwcalib.calibrate(o, model=model, weights=weights)  # noqa: E731
            row[weights] = cross_validate(obs, 4, fit)["held_out_rms"]
        floor = uwcalib.calibrate(obs, model=model, weights="detector").weighting["floor_px"]
        print(f"{key:10s} {model:7s} {row['none']:13.4f} {row['detector']:9.4f} {floor:9.4f}", flush=True)
    uwcalib_cli = Path(sys.executable).with_name("uwcalib")
    print(f"\n== corner weights on rendered sets (14 views), errors against the truth, median over {seeds} seeds ==")
    print(f"{'water':8s} {'weights':9s} {'fx error %':>10s} {'pp error px':>11s} {'projection diff px':>18s} "
          f"{'held-out rms px':>15s} {'floor px':>9s}")
    for water in ("clear", "coastal", "turbid"):
        scores = {"none": [], "detector": []}
        floors = []
        for seed in range(seeds):
            folder = SYNTH / f"{water}-seed{seed}"
            if not (folder / "ground_truth.json").is_file():
                subprocess.run([str(uwcalib_cli), "synth", "--out", str(folder), "--water", water, "--seed", str(seed)],
                               check=True, capture_output=True)
            obs = detect(folder, (9, 6), 30.0, quiet=True, cache_dir=cache)
            truth = GroundTruth.of_folder(folder, (9, 6), 30.0, cache_dir=cache)
            for weights in scores:
                result = uwcalib.calibrate(obs, weights=weights, ground_truth=truth)
                scores[weights].append(result.ground_truth)
                if weights == "detector":
                    floors.append(result.weighting["floor_px"])
        for weights, rows in scores.items():
            med = {k: float(np.median([r[k] for r in rows])) for k in rows[0] if rows[0][k] is not None}
            floor = f"{np.median(floors):9.4f}" if weights == "detector" else f"{'':9s}"
            print(f"{water:8s} {weights:9s} {med['fx_error_pct']:10.4f} {med['pp_error_px']:11.3f} "
                  f"{med['projection_diff_px']:18.3f} {med['holdout_rms_px']:15.4f} {floor}", flush=True)
        wins = sum(d["projection_diff_px"] < n["projection_diff_px"] for n, d in zip(scores["none"], scores["detector"]))
        print(f"{water:8s} weighted closer to the truth (projection difference) in {wins}/{seeds} seeds", flush=True)


def radial_part(seeds=(0, 1, 2)):
    import uwcalib

    uwcalib_cli = Path(sys.executable).with_name("uwcalib")
    errors, radii, radial = [], [], []
    for seed in seeds:
        folder = SYNTH / f"kb4_clear_{seed}"
        if not (folder / "ground_truth.json").is_file():
            subprocess.run([str(uwcalib_cli), "synth", "--out", str(folder), "--model", "kb4", "--water", "clear",
                            "--seed", str(seed), "--holdout-views", "0", "-q"], check=True)
        gt = json.load(open(folder / "ground_truth.json"))
        centre = np.array(gt["camera"]["camera_matrix"])[:2, 2]
        truth = {v["name"]: np.array(v["corners"]) for v in gt["views"]}
        obs = uwcalib.detect(folder, (9, 6), 30.0, quiet=True)
        for name, found in zip(obs.names, obs.image_points):
            true = truth[Path(name).name if Path(name).name in truth else Path(name).stem]
            if np.linalg.norm(found[::-1] - true, axis=1).mean() < np.linalg.norm(found - true, axis=1).mean():
                found = found[::-1]  # the board read from its other end
            outward = (true - centre) / np.linalg.norm(true - centre, axis=1, keepdims=True)
            errors.append(np.linalg.norm(found - true, axis=1))
            radii.append(np.linalg.norm(true - centre, axis=1))
            radial.append(((found - true) * outward).sum(axis=1))
    errors, radii, radial = np.concatenate(errors), np.concatenate(radii), np.concatenate(radial)
    print(f"\n== rendered kb4 fisheye (170 deg, clear water, seeds {list(seeds)}): uwcalib's corners against the "
          f"truth, by distance from the principal point ==")
    print(f"{'radius px':>12s} {'corners':>8s} {'median px':>10s} {'mean radial px':>15s}")
    for lo, hi in ((0, 150), (150, 300), (300, 450), (450, 600), (600, 900)):
        m = (radii >= lo) & (radii < hi)
        if m.any():
            print(f"{lo:5d}-{hi:<6d} {m.sum():8d} {np.median(errors[m]):10.4f} {radial[m].mean():+15.4f}")


def main():
    SYNTH.mkdir(parents=True, exist_ok=True)
    uwcalib_cli = Path(sys.executable).with_name("uwcalib")
    for w, (folder, _, _) in SYN.items():
        if not (folder / "ground_truth.json").is_file():
            subprocess.run(
                [str(uwcalib_cli), "synth", "--out", str(folder), "--water", w, "--seed", "0"], check=True
            )
    new(*raw("left")[0][1:3], (9, 6), "classic")  # compile the numba kernel before timing
    if "--timing" in sys.argv:
        timing(busy="--busy" in sys.argv)
        return
    if "--weights" in sys.argv:
        weights_part()
        return
    if "--radial" in sys.argv:
        radial_part()
        return
    print(f"{'set':10s} {'refinement':10s} {'metric':16s} {'value':>8s} {'train rms':>9s} {'refine s':>8s}")
    for key in list(SETS) + list(SYN):
        for name, fn in (("today", today), ("subpix11", subpix11), ("new", new)):
            r = evaluate(key, fn)
            if key in SYN:
                print(f"{key:10s} {name:10s} {'median px':16s} {r['med']:8.3f} {'':>9s} {r['time']:8.3f}")
            else:
                print(
                    f"{key:10s} {name:10s} {'held-out rms px':16s} {r['ho']:8.3f} {r['tr']:9.3f} {r['time']:8.3f}"
                )
        if SETS.get(key, (None, None, ""))[2] == "kb":
            R = raw(key)
            pts = [new(g, c, SETS[key][1], m) for _, g, c, m in R]
            within, n_in, beyond, n_out = held_out_by_coverage(pts, key, (R[0][1].shape[1], R[0][1].shape[0]))
            print(f"{key:10s} {'new':10s} held-out rms px within the training corners' reach {within:.3f} ({n_in} corners), "
                  f"beyond it {beyond:.3f} ({n_out} corners; scipy KB fits)", flush=True)
        r = evaluate_sb(key)
        metric, value = ("median px", r["med"]) if key in SYN else ("held-out rms px", r["ho"])
        print(f"{key:10s} {'sb':10s} {metric:16s} {value:8.3f} {r.get('tr', float('nan')):9.3f} {r['time']:8.3f}"
              f"  ({r['views']} views: SB's own detection, not refined)", flush=True)
    print("KB fold fits where scipy's fit was lower than cv2.fisheye's (or cv2 failed):",
          {k: FAILS.count(k) for k in set(FAILS)})


if __name__ == "__main__":
    main()
