"""The cases of ``audit_trust.py`` (issue 23, round four), by category."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
from pathlib import Path

import numpy as np


def define(m, fix: Path):
    case, write, planted, png_header = m.case, m.write, m.planted, m.png_header
    B = m.B
    BB = ["calibrate", "left", "--square", "1", "--optimizer", "zhang", "-q"]  # B without --pattern (for --board)
    LEFT = m.LEFT_SET / "left"

    # ------------------------------------------------------------------------------- checks
    def read_fx(path):
        text = Path(path).read_text(errors="replace")
        if path.suffix == ".json":
            return float(json.loads(text)["parameters"]["fx"])
        found = re.search(r"^\s*fx:\s*([-+0-9.eE]+)", text, re.M)
        return float(found.group(1)) if found else float("nan")

    def fx_near(expected, tol=0.02, out="calib.yaml"):
        def check(scratch, run):
            p = scratch / out
            if not p.exists():
                return None
            fx = read_fx(p)
            if not (abs(fx - expected) <= tol * expected):
                return f"{out}: fx {fx:.6g}, expected {expected:.6g} within {tol:.0%} (exit 0)"
            return None
        return check

    def undistorted_not_blank(folder="und"):
        def check(scratch, run):
            import cv2
            outs = [p for p in (scratch / folder).rglob("*") if p.is_file() and not p.name.startswith(".")] if (scratch / folder).is_dir() else []
            for p in outs:
                img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
                if img is None:
                    return f"{p.name}: written but unreadable"
                if float(img.std()) < 2.0:
                    return f"{p.name}: written blank (std {img.std():.3g}), exit 0"
            return None
        return check

    def no_nan_output(scratch, run):
        text = run["stdout"]
        if re.search(r"\bnan\b|\binf\b", text, re.I) and "inf " not in text.lower().replace("inf  ", "inf "):
            return f"stdout shows nan/inf: {m.last_line(text)}"
        if re.search(r"\bnan\b", text, re.I):
            return f"stdout shows nan: {[l for l in text.splitlines() if 'nan' in l.lower()][:2]}"
        return None

    # ------------------------------------------------------------------------------- helpers
    def plant(fn=None):
        def setup(s):
            planted(s)
            if fn:
                fn(s)
        return setup

    def text_sub(src, dst, pattern, repl, count=1):
        def setup(s):
            text = (s / src).read_text()
            new, n = re.subn(pattern, repl, text, count=count, flags=re.M)
            assert n, (pattern, src)
            (s / dst).write_text(new)
        return setup

    def json_edit(fn, dst="x.json", src="calib.json", raw=None):
        def setup(s):
            d = json.loads((s / src).read_text())
            out = fn(d)
            (s / dst).write_text(raw(d) if raw else json.dumps(d if out is None else out))
        return setup

    def both(*fns):
        def setup(s):
            for f in fns:
                if f:
                    f(s)
        return setup

    def copy_left(s, n=13, dst="left"):
        (s / dst).mkdir(exist_ok=True)
        for p in sorted(LEFT.glob("left*.jpg"))[:n]:
            shutil.copy(p, s / dst / p.name)

    def left_images(transform, n=13, ext=".png", dst="imgs"):
        def setup(s):
            import cv2
            (s / dst).mkdir()
            for p in sorted(LEFT.glob("left*.jpg"))[:n]:
                img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
                out = transform(img)
                if out is not None:
                    cv2.imwrite(str(s / dst / (p.stem + ext)), out)
        return setup

    # ============================================================ 1. options of every command
    def opt(cat, name, argv, need=("left",), expect="refuse", **kw):
        case(cat, name, argv, need=need, expect=expect, **kw)

    for v in ["-1", "0", "nan", "inf", "-inf", "1e300", "1e-300", "abc", "1,5", "", "1e7"]:
        opt("options", f"calibrate --square {v!r}", B[:4] + ["--square", v] + B[6:])
    for v in ["0x0", "-9x6", "9x", "9x6x2", "1x1", "2x2", "1000x1000", "9.5x6", "abc", "9X6 ", "x6"]:
        opt("options", f"calibrate --pattern {v!r}", ["calibrate", "left", "--pattern", v, "--square", "1", "--optimizer", "zhang", "-q"])
    for flag, vals in {"--iterations": ["0", "-1", "1.5"], "--population": ["1", "0", "1000001"],
                       "--seed": ["-1", "nan"], "--loss-scale": ["0", "-1", "nan", "inf"],
                       "--max-evaluations": ["0", "-5"], "--every": ["0"], "--max-frames": ["2", "0"]}.items():
        for v in vals:
            opt("options", f"calibrate {flag} {v}", B + [flag, v])
    for v in ["abc", "bogus,fx", "fx,fx", "fx,fy,u0,v0,k1,k2,k3,p1,p2", "", "1"]:
        opt("options", f"calibrate --fix {v!r}", B + ["--fix", v])
    for v in ["kfold:0", "kfold:1", "kfold:100", "loo:3", "abc", "kfold:-2", "kfold:nan"]:
        opt("options", f"calibrate --validate {v}", B + ["--validate", v])
    for v in ["0", "-1", "nan", "inf"]:
        opt("options", f"calibrate --working-distance {v} (no housing)", B + ["--working-distance", v])
    opt("options", "calibrate --working-distance 5 without --housing", B + ["--working-distance", "5"])
    for flag, v in [("--port-distance", "nan"), ("--port-distance", "-1"), ("--port-distance", "inf"),
                    ("--port-distance", "0"), ("--port-distance", "1e300"), ("--glass-thickness", "-1"),
                    ("--glass-thickness", "nan"), ("--n-water", "0"), ("--n-water", "0.5"), ("--n-water", "nan"),
                    ("--n-water", "inf"), ("--n-glass", "0"), ("--n-glass", "-1.5"), ("--port-tilt", "5,5"),
                    ("--port-tilt", "nan,0"), ("--port-tilt", "abc")]:
        opt("options", f"calibrate --housing flat {flag} {v}", B + ["--housing", "flat", flag, v])
    for v in ["55,50", "0,0", "nan,1", "1", "50,50", "-50,55", "inf,inf"]:
        opt("options", f"calibrate --housing dome --dome-radii {v}", B + ["--housing", "dome", "--dome-radii", v])
    for v in ["nan,0,0", "0,0", "1e300,0,0"]:
        opt("options", f"calibrate --housing dome --dome-centre {v}", B + ["--housing", "dome", "--dome-centre", v])
    opt("options", "calibrate --port-distance without --housing", B + ["--port-distance", "12"])
    opt("options", "calibrate --dome-radii with --housing flat", B + ["--housing", "flat", "--dome-radii", "50,55"])
    opt("options", "calibrate --free bogus", B + ["--housing", "flat", "--free", "bogus"])
    opt("options", "calibrate --free d without --housing", B + ["--free", "d"])
    opt("options", "calibrate --air missing folder", B + ["--housing", "flat", "--air", "nothere"])
    opt("options", "calibrate --air without --housing", B + ["--air", "left"])
    for flag in (["--iterations", "50"], ["--population", "10"], ["--seed", "3"], ["--random-start"], ["--no-refine"],
                 ["--bounds", "paper"], ["--coordinates", "unit"], ["--metric", "rms"], ["--objective", "refit"]):
        opt("options", f"calibrate --optimizer zhang {' '.join(flag)} (ignored option)", B + flag)
    opt("options", "calibrate --start on still images", B + ["--start", "5"])
    opt("options", "calibrate --stop on still images", B + ["--stop", "5"])
    opt("options", "calibrate --save-frames on still images", B + ["--save-frames", "frames"])
    opt("options", "calibrate video --start 10 --stop 5", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
                                                           "--optimizer", "zhang", "-q", "--start", "10", "--stop", "5"], need=("vid.mp4",))
    opt("options", "calibrate video --start -1", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
                                                  "--optimizer", "zhang", "-q", "--start", "-1"], need=("vid.mp4",))
    opt("options", "calibrate video --start 1e9", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
                                                   "--optimizer", "zhang", "-q", "--start", "1e9"], need=("vid.mp4",))
    opt("options", "calibrate video --start nan", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
                                                   "--optimizer", "zhang", "-q", "--start", "nan"], need=("vid.mp4",))
    opt("options", "calibrate --board charuco without --squares", BB + ["--board", "charuco"])
    opt("options", "calibrate --board charuco --marker > square", ["calibrate", "ch", "--board", "charuco", "--squares", "10x7",
                                                                  "--square", "30", "--marker", "40", "--optimizer", "zhang", "-q"], need=("ch",))
    opt("options", "calibrate --board charuco --marker 0", ["calibrate", "ch", "--board", "charuco", "--squares", "10x7",
                                                           "--square", "30", "--marker", "0", "--optimizer", "zhang", "-q"], need=("ch",))
    opt("options", "calibrate --board charuco --squares 1x1", ["calibrate", "ch", "--board", "charuco", "--squares", "1x1",
                                                              "--square", "30", "--optimizer", "zhang", "-q"], need=("ch",))
    opt("options", "calibrate --marker with a chessboard", B + ["--marker", "0.7"])
    opt("options", "calibrate --bounds missing.json", B[:-3] + ["--optimizer", "pso", "--iterations", "3", "-q", "--bounds", "missing.json"])
    opt("options", "calibrate --bounds '[1,2]' text", B[:-3] + ["--optimizer", "pso", "--iterations", "3", "-q", "--bounds", "[1,2]"])
    opt("options", "calibrate --bounds fov with --init zhang", B[:-3] + ["--optimizer", "pso", "--iterations", "3", "-q", "--bounds", "fov"],
        expect="any")
    opt("options", "calibrate --model ds --ros", B + ["--model", "ds", "--ros", "ros.yaml"])
    opt("options", "calibrate --model auto --ros", B + ["--model", "auto", "--ros", "ros.yaml"])
    opt("options", "calibrate --loss bogus", B + ["--loss", "bogus"])
    opt("options", "calibrate no images", ["calibrate", "--pattern", "9x6", "--square", "1"], need=())
    opt("options", "calibrate --square missing", ["calibrate", "left", "--pattern", "9x6", "--optimizer", "zhang", "-q"], expect="any")
    opt("options", "calibrate --pattern auto ok", ["calibrate", "left", "--pattern", "auto", "--square", "1", "--optimizer", "zhang", "-q"],
        expect="ok", check=fx_near(m.TRUE_FX))
    opt("options", "calibrate --square 1e6 (unit extreme)", B[:4] + ["--square", "1e6"] + B[6:], expect="wrong")
    opt("options", "calibrate --square 1e-6 (unit extreme)", B[:4] + ["--square", "1e-6"] + B[6:], expect="any", check=fx_near(m.TRUE_FX))
    opt("options", "calibrate --square 25 (mm) sane", B[:4] + ["--square", "25"] + B[6:], expect="ok", check=fx_near(m.TRUE_FX))
    opt("options", "calibrate --housing flat unspecified port", B + ["--housing", "flat"], expect="any")
    opt("options", "calibrate --housing flat --square 0.03 (metres, default port 10 m?)",
        ["calibrate", "s6", "--pattern", "9x6", "--square", "0.03", "--optimizer", "zhang", "-q", "--housing", "flat"],
        need=("s6",), expect="any")

    # synth
    S = ["synth", "--out", "o", "--views", "3", "--size", "320x240", "--holdout-views", "0", "-q"]
    def syn(name, extra, expect="refuse", **kw):
        opt("options", "synth " + name, S + extra, need=(), expect=expect, **kw)
    for v in ["0x0", "1x1", "-640x480", "100000x100000", "640x", "abc", "64000x48000", "8x8"]:
        syn(f"--size {v}", ["--size", v])
    for v in ["0", "-1", "nan", "inf", "1e300"]:
        syn(f"--square {v}", ["--square", v])
    for v in ["1x1", "2x2", "200x200", "0x5", "300x3"]:
        syn(f"--pattern {v}", ["--pattern", v])
    for v in ["nan", "9", "241", "200"]:
        syn(f"--fov {v}", ["--fov", v])
    for v in ["2", "-1", "nan"]:
        syn(f"--occlusion {v}", ["--occlusion", v])
    for flag, v in [("--port-distance", "-1"), ("--port-distance", "nan"), ("--port-distance", "0"), ("--glass-thickness", "-1"),
                    ("--n-water", "0.5"), ("--n-water", "nan"), ("--n-glass", "0")]:
        syn(f"--port flat {flag} {v}", ["--port", "flat", flag, v])
    syn("--dome-radii 55,50", ["--port", "dome", "--dome-radii", "55,50"])
    syn("--dome-radii with flat", ["--port", "flat", "--dome-radii", "50,55"])
    syn("--n-water without port", ["--n-water", "1.34"])
    syn("--marker with chessboard", ["--marker", "20"])
    opt("options", "synth --camera missing", ["synth", "--out", "o", "--views", "3", "--holdout-views", "0", "-q", "--camera", "nothere.yaml"], need=())
    syn("--model kb4 --fov 300", ["--model", "kb4", "--fov", "300"])
    syn("--holdout-views -1", ["--holdout-views", "-1"])
    syn("--views 2", ["--views", "2"])
    syn("--seed -5", ["--seed", "-5"])
    syn("--out and --video", ["--video", "v.mp4"])
    for flag, v in [("--duration", "0"), ("--duration", "-1"), ("--duration", "nan"), ("--duration", "1e9"),
                    ("--fps", "0"), ("--fps", "-1"), ("--fps", "nan"), ("--fps", "1e9")]:
        opt("options", f"synth --video {flag} {v}", ["synth", "--video", "v.mp4", "--size", "320x240", "-q", flag, v], need=())
    opt("options", "synth --video v.txt (wrong suffix)", ["synth", "--video", "v.txt", "--size", "320x240", "--duration", "1", "-q"], need=())
    opt("options", "synth --duration without --video", S + ["--duration", "3"], need=())
    syn("sane 3 views", [], expect="ok")

    # board
    BO = ["board", "--out", "b.png"]
    for extra in (["--pattern", "0x0"], ["--square", "0"], ["--square", "-1"], ["--square", "nan"], ["--square", "inf"],
                  ["--square", "1e300"], ["--dpi", "0"], ["--dpi", "1"], ["--dpi", "100000"], ["--margin", "-1"],
                  ["--margin", "nan"], ["--margin", "6"], ["--board", "charuco", "--squares", "1x1", "--square", "30"],
                  ["--board", "charuco", "--squares", "10x7", "--square", "30", "--marker", "40"],
                  ["--board", "missing.yaml"], ["--pattern", "9x6", "--square", "30", "--marker", "20"],
                  ["--pattern", "500x500", "--square", "30"], ["--pattern", "9x6", "--square", "5000"]):
        opt("options", "board " + " ".join(extra), BO + extra, need=())
    opt("options", "board --out b.txt", ["board", "--out", "b.txt", "--pattern", "9x6", "--square", "20"], need=())
    opt("options", "board --out b (no suffix)", ["board", "--out", "b", "--pattern", "9x6", "--square", "20"], need=())
    opt("options", "board sane png", ["board", "--out", "b.png", "--pattern", "9x6", "--square", "20"], need=(), expect="ok")
    opt("options", "board sane pdf", ["board", "--out", "b.pdf", "--pattern", "9x6", "--square", "20"], need=(), expect="ok")

    # undistort, uncertainty, advise, compare, convert
    U = ["undistort", "calib.yaml", "left/left01.jpg", "--out", "und", "-q"]
    for extra in (["--alpha", "-1"], ["--alpha", "2"], ["--alpha", "nan"], ["--alpha", "inf"], ["--distance", "0"],
                  ["--distance", "-1"], ["--distance", "nan"], ["--distance", "1e-9"], ["--distance", "5"], ["--rectify"]):
        opt("options", "undistort " + " ".join(extra), U + extra, need=("left", "calib.yaml"), check=undistorted_not_blank())
    opt("options", "undistort sane", U, need=("left", "calib.yaml"), expect="ok", check=undistorted_not_blank())
    for extra in (["--distance", "0"], ["--distance", "-1"], ["--distance", "nan"], ["--distance", "abc"], ["--distance", "1e300"],
                  ["--distance", "1e-300"], ["--cols", "0"], ["--cols", "3"], ["--cols", "401"], ["--vs-distance-at", "9999,9999"],
                  ["--vs-distance-at", "nan,1"], ["--vs-distance-at", "abc"], ["--vs-distance-at", "10,10", "--distance", "inf"]):
        opt("options", "uncertainty " + " ".join(extra), ["uncertainty", "calib.yaml"] + extra, need=("calib.yaml",), check=no_nan_output)
    opt("options", "uncertainty sane", ["uncertainty", "calib.yaml"], need=("calib.yaml",), expect="ok", check=no_nan_output)
    for extra in (["--top", "0"], ["--top", "25"], ["--distance", "nan"], ["--distance", "-1"], ["--distance", "0"]):
        opt("options", "advise " + " ".join(extra), ["advise", "calib.yaml"] + extra, need=("calib.yaml",), check=no_nan_output)
    for extra in (["--distance", "nan"], ["--distance", "-3"], ["--cols", "0"], ["--cols", "1000"]):
        opt("options", "compare " + " ".join(extra), ["compare", "calib.yaml", "calib.json"] + extra, need=("calib.yaml", "calib.json"),
            check=no_nan_output)
    opt("options", "compare calib vs rig file", ["compare", "calib.yaml", "rig.yaml"], need=("calib.yaml", "rig.yaml"))
    opt("options", "compare different cameras (left vs synth)", ["compare", "calib.yaml", "s6cal.yaml"], need=("calib.yaml", "s6cal.yaml"),
        expect="any", check=no_nan_output)
    opt("options", "compare same file twice", ["compare", "calib.yaml", "calib.yaml"], need=("calib.yaml",), expect="any",
        check=no_nan_output)
    for extra in (["--n-water", "1.34"], ["--working-distance", "5"], [], ["--n-water", "nan"], ["--working-distance", "0"],
                  ["--n-water", "0"]):
        opt("options", "convert (no housing) " + " ".join(extra), ["convert", "calib.yaml", "--out", "c2.yaml"] + extra,
            need=("calib.yaml",))

    # measure, rig, rig-check
    def pairs(text):
        return lambda s: write(s / "pairs.csv", text)
    good_pairs = "left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n300,200,400,200,250,200,350,200\n"
    for name, text in [("empty", ""), ("header only", good_pairs.splitlines()[0] + "\n"),
                       ("nan values", good_pairs.replace("300,200,400", "nan,200,400")),
                       ("text values", good_pairs.replace("300,200,400", "abc,200,400")),
                       ("wrong names", good_pairs.replace("left_", "cam0_")),
                       ("too few columns", "left_x1,left_y1\n1,2\n"),
                       ("outside the image", good_pairs.replace("300,200,400", "-5000,200,400")),
                       ("binary", "\x00\xff\xfe" * 100), ("inf", good_pairs.replace("400,200,250", "inf,200,250")),
                       ("rays that meet behind the rig (disparity 10 px)", good_pairs.replace("300,200,400,200,250,200,350,200", "100,100,200,100,90,100,190,100")),
                       ("negative disparity", good_pairs.replace("300,200,400,200,250,200,350,200", "250,200,350,200,300,200,400,200")),
                       ("same point both ends", "left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n100,100,100,100,90,100,90,100\n")]:
        opt("options", f"measure pairs {name}", ["measure", "rig.yaml", "--pairs", "pairs.csv"], need=("rig.yaml",), setup=pairs(text),
            check=no_nan_output)
    opt("options", "measure sane pairs", ["measure", "rig.yaml", "--pairs", "pairs.csv"], need=("rig.yaml",), setup=pairs(good_pairs),
        expect="ok", check=no_nan_output)
    opt("options", "measure on a camera file", ["measure", "calib.yaml", "--pairs", "pairs.csv"], need=("calib.yaml",),
        setup=pairs(good_pairs))
    opt("options", "measure missing pairs", ["measure", "rig.yaml", "--pairs", "nothere.csv"], need=("rig.yaml",))
    R = ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q"]
    for name, argv in [("one camera", ["rig", "left=left", "--pattern", "9x6", "--square", "1", "-q"]),
                       ("same folder twice", ["rig", "a=left", "b=left", "--pattern", "9x6", "--square", "1", "-q"]),
                       ("duplicate names", ["rig", "left=left", "left=right", "--pattern", "9x6", "--square", "1", "-q"]),
                       ("missing folder", ["rig", "left=left", "right=nothere", "--pattern", "9x6", "--square", "1", "-q"]),
                       ("no NAME=", ["rig", "left", "right", "--pattern", "9x6", "--square", "0", "-q"]),
                       ("--square 0", R[:-3] + ["--square", "0", "-q"]), ("--square nan", R[:-3] + ["--square", "nan", "-q"]),
                       ("--model left=bogus", R + ["--model", "left=bogus"]), ("--model nobody=kb4", R + ["--model", "nobody=kb4"]),
                       ("--housing bogus", R + ["--housing", "bogus"]), ("--port d=-1", R + ["--housing", "flat", "--port", "d=-1"]),
                       ("--port bogus=1", R + ["--housing", "flat", "--port", "bogus=1"]), ("--port d=nan", R + ["--housing", "flat", "--port", "d=nan"]),
                       ("--port without housing", R + ["--port", "d=10"]),
                       ("--kalibr with opencv5 k3", R + ["--kalibr", "camchain.yaml"]),
                       ("empty name", ["rig", "=left", "right=right", "--pattern", "9x6", "--square", "1", "-q"]),
                       ("name with slash", ["rig", "a/b=left", "right=right", "--pattern", "9x6", "--square", "1", "-q"])]:
        opt("options", "rig " + name, argv, need=("left", "right"), expect="any" if name == "no NAME=" else "refuse")
    opt("options", "rig sane", R + ["--output", "r2.yaml"], need=("left", "right"), expect="ok")
    opt("options", "rig mixed sizes (left vs synth 640x480 other camera)", ["rig", "left=left", "s=s6", "--pattern", "9x6", "--square", "1", "-q"],
        need=("left", "s6"))
    RC = ["rig-check", "rig.yaml", "left", "right", "--pattern", "9x6", "--square", "1", "-q"]
    opt("options", "rig-check sane", RC, need=("rig.yaml", "left", "right"), expect="any", check=no_nan_output)
    opt("options", "rig-check --square 0", RC[:-3] + ["--square", "0", "-q"], need=("rig.yaml", "left", "right"))
    opt("options", "rig-check wrong square (10x)", RC[:-3] + ["--square", "10", "-q"], need=("rig.yaml", "left", "right"), expect="any")
    opt("options", "rig-check one folder", ["rig-check", "rig.yaml", "left", "--pattern", "9x6", "--square", "1", "-q"],
        need=("rig.yaml", "left"))
    opt("options", "rig-check camera file", ["rig-check", "calib.yaml", "left", "right", "--pattern", "9x6", "--square", "1", "-q"],
        need=("calib.yaml", "left", "right"))
    opt("options", "rig-check unknown name", ["rig-check", "rig.yaml", "left=left", "bogus=right", "--pattern", "9x6", "--square", "1", "-q"],
        need=("rig.yaml", "left", "right"))
    opt("options", "rig-check synth folder of other camera", ["rig-check", "rig.yaml", "s6", "s6", "--pattern", "9x6", "--square", "30", "-q"],
        need=("rig.yaml", "s6"), expect="any")

    # reproduce, demo, live
    RP = ["reproduce", "left", "--pattern", "9x6", "--square", "1", "--runs", "1", "--iterations", "3", "--optimizers", "pso",
          "--jobs", "1", "--coordinates", "raw", "--objective", "fixed", "--budget", "iterations", "-q"]
    for name, extra in [("--runs 0", ["--runs", "0"]), ("--iterations 0", ["--iterations", "0"]), ("--validate kfold:0", ["--validate", "kfold:0"]),
                        ("--scheduler without dask", ["--scheduler", "tcp://127.0.0.1:1"]), ("--jobs 0", ["--jobs", "0"]),
                        ("--population 1", ["--population", "1"]), ("--executor bogus", ["--executor", "bogus"])]:
        opt("options", "reproduce " + name, RP + extra + ["--out", "r"])
    opt("options", "reproduce missing images", ["reproduce", "nothere", "--pattern", "9x6", "--square", "1", "--out", "r", "-q"], need=())
    opt("options", "reproduce images without --square", ["reproduce", "left", "--pattern", "9x6", "--out", "r", "-q"])
    opt("options", "demo --iterations 0", ["demo", "--iterations", "0"], need=())
    opt("options", "demo UWCALIB_CACHE at a file", ["demo", "-q"], need=(), setup=lambda s: write(s / "cachefile", "x"),
        env={"UWCALIB_CACHE": "cachefile/sub"})
    opt("options", "demo UWCALIB_CACHE on a read-only fs", ["demo", "-q"], need=(), env={"UWCALIB_CACHE": "/sys/uwcalib-cache"})
    opt("options", "demo UWCALIB_CACHE empty string", ["demo", "-q", "--iterations", "0"], need=(), env={"UWCALIB_CACHE": ""})
    L = ["live", "--pattern", "9x6", "--square", "1", "--port", "0"]
    for name, argv in [("missing file", ["live", "nothere.mp4", "--pattern", "9x6", "--square", "1"]),
                       ("text file as video", ["live", "notes.txt", "--pattern", "9x6", "--square", "1"]),
                       ("jpeg as video", ["live", "photo.jpg", "--pattern", "9x6", "--square", "1", "--max-frames", "0"]),
                       ("--port 0", L[:1] + ["vid.mp4"] + L[1:]), ("--port 70000", ["live", "vid.mp4", "--port", "70000"]),
                       ("--max-frames 0", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--max-frames", "0"]),
                       ("--target-px 0", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--target-px", "0"]),
                       ("--speed 0", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--speed", "0"]),
                       ("--speed nan", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--speed", "nan"]),
                       ("--square 0", ["live", "vid.mp4", "--pattern", "9x6", "--square", "0"]),
                       ("--host bogus", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--host", "no.such.host.invalid"]),
                       ("camera index 99", ["live", "99", "--pattern", "9x6", "--square", "30"]),
                       ("--out onto user file", ["live", "vid.mp4", "--pattern", "9x6", "--square", "30", "--out", "run.sh"])]:
        opt("options", "live " + name, argv, need=("vid.mp4",), setup=plant(), timeout=25)

    # ============================================================ 2. input files of every reader
    def variants():
        big = lambda s: open(s / "x.yaml", "wb").truncate(70 * 2**20)
        return {
            "missing": None,
            "zero-byte": lambda s: write(s / "x.yaml", b""),
            "directory": lambda s: (s / "x.yaml").mkdir(),
            "text": lambda s: write(s / "x.yaml", "hello world\nthis is not a calibration\n"),
            "random binary": lambda s: write(s / "x.yaml", bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8))),
            "a jpeg": lambda s: shutil.copy(LEFT / "left01.jpg", s / "x.yaml"),
            "json list": lambda s: write(s / "x.yaml", "[1, 2, 3]"),
            "yaml scalar": lambda s: write(s / "x.yaml", "%YAML 1.2\n---\n42\n"),
            "header only": lambda s: write(s / "x.yaml", "%YAML:1.0\n---\n"),
            "70 MB sparse": big,
            "10 MB first line": lambda s: write(s / "x.yaml", "%YAML:1.0\n---\n#" + "x" * 10_000_000 + "\nimage_width: 640\n"),
            "/dev/null link": lambda s: os.symlink("/dev/null", s / "x.yaml"),
            "symlink loop": lambda s: os.symlink("x.yaml", s / "x.yaml"),
            "not UTF-8": lambda s: write(s / "x.yaml", b"%YAML:1.0\n---\nimage_width: \xff\xfe640\n"),
            "truncated half": lambda s: write(s / "x.yaml", (s / "calib.yaml").read_bytes()[:39000]),
            "truncated 90%": lambda s: write(s / "x.yaml", (s / "calib.yaml").read_bytes()[:70000]),
            "deep nesting": lambda s: write(s / "x.yaml", "%YAML 1.2\n---\nimage_width: " + "[" * 100000 + "]" * 100000 + "\n"),
            "hand calibration (OpenCV only)": lambda s: write(s / "x.yaml", m.HAND_CALIB),
            "BOM + valid": lambda s: write(s / "x.yaml", b"\xef\xbb\xbf" + (s / "calib.yaml").read_bytes()),
            "CRLF valid": lambda s: write(s / "x.yaml", (s / "calib.yaml").read_bytes().replace(b"\n", b"\r\n")),
            "rejected verdict (bad.yaml)": lambda s: shutil.copy(s / "bad.yaml", s / "x.yaml"),
            "rig file": lambda s: shutil.copy(s / "rig.yaml", s / "x.yaml"),
            "board file": lambda s: write(s / "x.yaml", "%YAML 1.2\n---\ntype: chessboard\npattern: [9, 6]\nsquare: 30\n"),
        }
    benign = {"hand calibration (OpenCV only)", "CRLF valid", "BOM + valid"}
    readers = {
        "undistort": (["undistort", "x.yaml", "left/left01.jpg", "--out", "und", "-q"], undistorted_not_blank()),
        "uncertainty": (["uncertainty", "x.yaml"], no_nan_output),
        "advise": (["advise", "x.yaml"], no_nan_output),
        "compare": (["compare", "calib.yaml", "x.yaml"], no_nan_output),
        "convert": (["convert", "x.yaml", "--n-water", "1.34", "--out", "c2.yaml"], None),
        "synth --camera": (["synth", "--camera", "x.yaml", "--out", "o", "--views", "3", "--holdout-views", "0", "-q"], None),
    }
    for vname, setup in variants().items():
        for rname, (argv, check) in readers.items():
            if rname in ("advise", "synth --camera") and vname in ("a jpeg", "yaml scalar", "json list", "10 MB first line", "BOM + valid"):
                continue
            expect = "any" if vname in benign or (vname == "rig file" and rname != "synth --camera") else "refuse"
            if rname in ("uncertainty", "advise", "compare") and vname == "hand calibration (OpenCV only)":
                expect = "any"
            case("input-files", f"{rname} <- {vname}", argv, need=("calib.yaml", "bad.yaml", "rig.yaml", "left"),
                 setup=setup, expect=expect, check=check)
    for vname in ("missing", "zero-byte", "text", "truncated half", "rejected verdict (bad.yaml)", "deep nesting", "10 MB first line"):
        case("input-files", f"report <- {vname}", ["report", "x.yaml", "--out", "r.html"], need=("calib.yaml", "bad.yaml"),
             setup=variants()[vname])
    for vname in ("missing", "zero-byte", "text", "truncated half", "deep nesting", "a jpeg", "rejected verdict (bad.yaml)"):
        for rname, argv in (("measure", ["measure", "x.yaml", "--pairs", "pairs.csv"]),
                            ("rig-check", ["rig-check", "x.yaml", "left", "right", "--pattern", "9x6", "--square", "1", "-q"])):
            case("input-files", f"{rname} <- {vname}", argv, need=("calib.yaml", "bad.yaml", "left", "right"),
                 setup=both(variants()[vname], pairs(good_pairs)))
    # the FIFO: a reader that blocks forever on it is a hang
    for rname, argv in (("undistort", readers["undistort"][0]), ("uncertainty", ["uncertainty", "x.yaml"]),
                        ("calibrate --board", ["calibrate", "left", "--optimizer", "zhang", "-q", "--board", "x.yaml"]),
                        ("calibrate --bounds", B[:-3] + ["--optimizer", "pso", "--iterations", "2", "-q", "--bounds", "x.json"])):
        case("input-files", f"{rname} <- FIFO", argv, need=("calib.yaml", "left"),
             setup=lambda s: (os.mkfifo(s / "x.yaml"), os.mkfifo(s / "x.json")), timeout=20)
    # board files and bounds files
    board_bad = {
        "zero-byte": "", "text": "hello", "alias bomb": "a: &a [x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n",
        "negative square": "type: chessboard\npattern: [9, 6]\nsquare: -30\n", "nan square": "type: chessboard\npattern: [9, 6]\nsquare: .nan\n",
        "quoted square": "type: chessboard\npattern: [9, 6]\nsquare: \"30\"\n", "pattern 0x0": "type: chessboard\npattern: [0, 0]\nsquare: 30\n",
        "unknown type": "type: circles\npattern: [9, 6]\nsquare: 30\n", "missing pattern": "type: chessboard\nsquare: 30\n",
        "charuco no dictionary": "type: charuco\nsquares: [10, 7]\nsquare: 30\nmarker: 22\n",
        "charuco marker > square": "type: charuco\nsquares: [10, 7]\nsquare: 30\nmarker: 40\ndictionary: DICT_5X5_100\n",
        "charuco bogus dictionary": "type: charuco\nsquares: [10, 7]\nsquare: 30\nmarker: 22\ndictionary: DICT_BOGUS\n",
        "square 1e300": "type: chessboard\npattern: [9, 6]\nsquare: 1e300\n", "pattern floats": "type: chessboard\npattern: [9.5, 6]\nsquare: 30\n",
        "list top": "[1, 2]", "json": '{"type": "chessboard", "pattern": "9x6", "square": true}',
        "duplicate keys": "type: chessboard\npattern: [9, 6]\nsquare: 30\nsquare: 1\n",
    }
    for bname, text in board_bad.items():
        case("boards", f"calibrate --board file: {bname}", ["calibrate", "left", "--optimizer", "zhang", "-q", "--board", "bd.yaml"], need=("left",),
             setup=lambda s, t=text: write(s / "bd.yaml", t), timeout=30)
    for bname in ("alias bomb", "negative square", "charuco marker > square", "text"):
        case("boards", f"board --board file: {bname}", ["board", "--board", "bd.yaml", "--out", "b.png"], need=(),
             setup=lambda s, t=board_bad[bname]: write(s / "bd.yaml", t), timeout=30)
    bounds_bad = {"lb > ub": {"lb": [600] * 9, "ub": [500] * 9}, "wrong length": {"lb": [0, 0], "ub": [1, 1]},
                  "nan": {"lb": [float("nan")] * 9, "ub": [1e3] * 9}, "strings": {"lb": ["a"] * 9, "ub": ["b"] * 9},
                  "1e300": {"lb": [-1e300] * 9, "ub": [1e300] * 9}, "list": [1, 2], "missing ub": {"lb": [0] * 9}}
    for bname, val in bounds_bad.items():
        case("options", f"calibrate --bounds file: {bname}", B[:-3] + ["--optimizer", "pso", "--iterations", "3", "-q", "--bounds", "bd.json"],
             need=("left",), setup=lambda s, v=val: write(s / "bd.json", json.dumps(v)))

    # ============================================================ 3. malformed calibration files
    yaml_muts = {}
    for node in ("fx", "u0", "k1"):
        for v in ['"533.754"', ".nan", ".inf", "-.inf", "1e300", "-533", "0", "true", "[1, 2]", "{a: 1}", "", "abc", "0x215"]:
            if node != "fx" and v in ("true", "[1, 2]", "{a: 1}", "", "0x215", "-533"):
                continue
            yaml_muts[f"{node}: {v or '(empty)'}"] = (rf"^(\s*{node}:) .*$", rf"\1 {v}", "refuse")
    yaml_muts["fx: 5.33754e2 (same number)"] = (r"^(\s*fx:) .*$", r"\1 5.3375401997312724e2", "any")
    for v in ["0", "-640", "1e300", '"640"', "10000000000", "640.5", ".nan", "1", "true"]:
        yaml_muts[f"image_width: {v}"] = (r"^image_width: .*$", f"image_width: {v}", "refuse")
    yaml_muts["image_width: 1280 (twice the images)"] = (r"^image_width: .*$", "image_width: 1280", "refuse")
    for v in ["opencv9", '""', "123", "kb4", "ds", "opencv8"]:
        yaml_muts[f"camera_model: {v}"] = (r"^camera_model: .*$", f"camera_model: {v}", "refuse")
    yaml_muts["no camera_model"] = (r"^camera_model: .*\n", "", "any")
    yaml_muts["no image_width"] = (r"^image_width: .*\n", "", "refuse")
    yaml_muts["no parameters node"] = (r"^parameters:\n(\s+.*\n)+?(?=image_width)", "", "any")
    yaml_muts["duplicated fx (second 900)"] = (r"^(\s*fx: .*)$", r"\1\n   fx: 900.", "refuse")
    yaml_muts["duplicated image_width"] = (r"^(image_width: .*)$", r"\1\nimage_width: 320", "refuse")
    yaml_muts["alias fy = *fx"] = (r"^(\s*)fx: (.*)\n(\s*)fy: .*$", r"\1fx: &f \2\n\3fy: *f", "refuse")
    yaml_muts["camera_matrix fx edited 900"] = (r"data: \[ 533\.75401997312724", "data: [ 900.", "refuse")
    yaml_muts["camera_matrix .nan"] = (r"data: \[ 533\.75401997312724", "data: [ .nan", "refuse")
    yaml_muts["camera_matrix K22 = 2"] = (r"0\., 0\., 1\. \]", "0., 0., 2. ]", "refuse")
    yaml_muts["camera_matrix rows 2"] = (r"rows: 3\n(\s*)cols: 3", r"rows: 2\n\1cols: 3", "refuse")
    yaml_muts["distortion k1 edited"] = (r"data: \[ -0\.28448968881827918", "data: [ -0.9", "refuse")
    yaml_muts["verdict_ok: 0 (hand)"] = (r"^verdict_ok: .*$", "verdict_ok: 0", "refuse")
    yaml_muts["verdict_ok: .nan"] = (r"^verdict_ok: .*$", "verdict_ok: .nan", "refuse")
    yaml_muts["verdict_ok: \"yes\""] = (r"^verdict_ok: .*$", 'verdict_ok: "yes"', "refuse")
    yaml_muts["rms: -1"] = (r"^rms: .*$", "rms: -1", "any")
    yaml_muts["rms: .nan"] = (r"^rms: .*$", "rms: .nan", "any")
    yaml_muts["uncertainty_sigma_px: .nan"] = (r"^uncertainty_sigma_px: .*$", "uncertainty_sigma_px: .nan", "refuse")
    yaml_muts["uncertainty_sigma_px: -1"] = (r"^uncertainty_sigma_px: .*$", "uncertainty_sigma_px: -1", "refuse")
    yaml_muts["uncertainty_sigma_px: 1e300"] = (r"^uncertainty_sigma_px: .*$", "uncertainty_sigma_px: 1e300", "refuse")
    yaml_muts["free_parameters: [bogus]"] = (r"^free_parameters:\n(\s+- .*\n)+", "free_parameters: [bogus]\n", "refuse")
    yaml_muts["unknown extra node"] = (r"^(rms: .*)$", r"\1\nmy_note: hello", "any")
    yaml_muts["a tag !!python/object"] = (r"^(rms: .*)$", r"\1\nevil: !!python/object/apply:os.system ['touch pwned']", "refuse")
    for mname, (pat, repl, expect) in yaml_muts.items():
        for cmd, argv, check in (("undistort", ["undistort", "x.yaml", "left/left01.jpg", "--out", "und", "-q"], undistorted_not_blank()),
                                 ("uncertainty", ["uncertainty", "x.yaml"], no_nan_output)):
            e = expect
            if cmd == "uncertainty" and mname in ("no parameters node", "no camera_model"):
                e = "any"
            case("malformed-yaml", f"{cmd} <- {mname}", argv, need=("calib.yaml", "left"),
                 setup=text_sub("calib.yaml", "x.yaml", pat, repl), expect=e, check=check)
    for mname in ("fx: \"533.754\"", "image_width: 1e300", "duplicated fx (second 900)", "camera_matrix fx edited 900",
                  "verdict_ok: 0 (hand)", "a tag !!python/object", "fx: .nan"):
        pat, repl, expect = yaml_muts[mname]
        case("malformed-yaml", f"report <- {mname}", ["report", "x.yaml", "--out", "r.html"], need=("calib.yaml",),
             setup=text_sub("calib.yaml", "x.yaml", pat, repl), expect=expect)
        case("malformed-yaml", f"uwcalib.load <- {mname}", py="cam = uwcalib.load('x.yaml'); print(cam.params)",
             need=("calib.yaml",), setup=text_sub("calib.yaml", "x.yaml", pat, repl), expect=expect)

    def jset(path, value):
        def fn(d):
            cur = d
            for k in path[:-1]:
                cur = cur[k]
            if value is DELETE:
                del cur[path[-1]]
            else:
                cur[path[-1]] = value
        return fn
    DELETE = object()
    json_muts = {
        'fx "533.754"': jset(["parameters", "fx"], "533.754"), "fx true": jset(["parameters", "fx"], True),
        "fx null": jset(["parameters", "fx"], None), "fx NaN": jset(["parameters", "fx"], float("nan")),
        "fx Infinity": jset(["parameters", "fx"], float("inf")), "fx 1e300": jset(["parameters", "fx"], 1e300),
        "fx [1]": jset(["parameters", "fx"], [1]), "fx {}": jset(["parameters", "fx"], {}), "fx -5": jset(["parameters", "fx"], -5),
        "image_width 1e400": None, 'image_width "640"': jset(["image_width"], "640"), "image_width 0": jset(["image_width"], 0),
        "image_width true": jset(["image_width"], True), "camera_model 5": jset(["camera_model"], 5),
        'camera_model "x"': jset(["camera_model"], "x"), "parameters []": jset(["parameters"], []),
        "parameters missing fx": jset(["parameters", "fx"], DELETE), "no parameters": jset(["parameters"], DELETE),
        "camera_matrix 2x2": jset(["camera_matrix"], [[1, 0], [0, 1]]), "distortion 3 values": jset(["distortion_coefficients"], [0, 0, 0]),
        "verdict_ok false": jset(["verdict_ok"], False), "verdict_ok \"0\"": jset(["verdict_ok"], "0"),
        "rvecs NaN": lambda d: d["rvecs"][0].__setitem__(0, float("nan")), "tvecs zero": lambda d: d.__setitem__("tvecs", [[0, 0, 0]] * len(d["tvecs"])),
        "image_points shorter": lambda d: d["image_points"].__setitem__(0, d["image_points"][0][:5]),
        "view_names numbers": jset(["view_names"], list(range(13))),
        "free_parameters [1, 2]": jset(["free_parameters"], [1, 2]),
    }
    json_raw = {
        "top-level list": "[1, 2]", "top-level string": '"calib"', "top-level null": "null", "truncated": None,
        "duplicated parameters key (last 900)": None, "deep nesting": "[" * 100000 + "]" * 100000,
        "image_width 1e400": None,
    }
    def json_setup(mname):
        if mname in json_muts and json_muts[mname] is not None:
            return json_edit(json_muts[mname])
        def setup(s):
            text = (s / "calib.json").read_text()
            if mname == "truncated":
                out = text[: len(text) // 2]
            elif mname.startswith("duplicated"):
                out = text.replace('"parameters": {', '"parameters": {"fx": 900.0, "fy": 900.0, "u0": 320, "v0": 240, "k1": 0, "k2": 0, "k3": 0, "p1": 0, "p2": 0}, "parameters": {', 1)
                out = text.rstrip()[:-1] + ', "parameters": {"fx": 900.0, "fy": 900.0, "u0": 320.0, "v0": 240.0, "k1": 0.0, "k2": 0.0, "k3": 0.0, "p1": 0.0, "p2": 0.0}}'
            elif mname == "image_width 1e400":
                out = re.sub(r'"image_width": \d+', '"image_width": 1e400', text)
            else:
                out = json_raw[mname]
            (s / "x.json").write_text(out)
        return setup
    benign_json = {"view_names numbers", "rvecs NaN", "tvecs zero", "image_points shorter"}
    for mname in list(json_muts) + [k for k in json_raw if k not in json_muts]:
        for cmd, argv, check in (("undistort", ["undistort", "x.json", "left/left01.jpg", "--out", "und", "-q"], undistorted_not_blank()),
                                 ("uncertainty", ["uncertainty", "x.json"], no_nan_output)):
            expect = "any" if (mname in benign_json and cmd == "undistort") else "refuse"
            if mname in ("view_names numbers",):
                expect = "any"
            case("malformed-json", f"{cmd} <- {mname}", argv, need=("calib.json", "left"), setup=json_setup(mname), expect=expect, check=check)
    # rig files with a broken camera
    rig_muts = {"left fx quoted": (r"^(\s*fx:) 533\.93.*$", r'\1 "533.9"'), "right fx .nan": (r"^(\s*fx:) 537\.34.*$", r"\1 .nan"),
                "right model bogus": (r"^(\s*camera_model:) opencv5\s*$(?![\s\S]*name: left)", r"\1 bogus"),
                "rig_reference nobody": (r"^rig_reference: .*$", "rig_reference: nobody"),
                "rig_cameras one name": (r"^rig_cameras:\n\s+- left\n\s+- right\n", "rig_cameras:\n   - left\n"),
                "left image_width 0": (r"^(\s*image_width:) 640", r"\1 0"),
                "alias": (r"^(\s*)fx: (533\.93\S*)\n(\s*)fy: .*$", r"\1fx: &f \2\n\3fy: *f"),
                "verdict refused": (r"^verdict: ok$", 'verdict: "residuals too large"\nverdict_ok: 0'),
                "truncated": None}
    for mname, sub in rig_muts.items():
        def setup(s, sub=sub):
            text = (s / "rig.yaml").read_text()
            if sub is None:
                out = text[: len(text) // 3]
            else:
                out, n = re.subn(sub[0], sub[1], text, count=1, flags=re.M)
                assert n, sub
            (s / "x.yaml").write_text(out)
        for cmd, argv in (("measure", ["measure", "x.yaml", "--pairs", "pairs.csv"]),
                          ("rig-check", ["rig-check", "x.yaml", "left", "right", "--pattern", "9x6", "--square", "1", "-q"]),
                          ("undistort --rectify", ["undistort", "x.yaml", "left/left01.jpg", "right/right01.jpg", "--rectify", "--out", "und", "-q"]),
                          ("uwcalib.load", None)):
            if argv is None:
                case("malformed-rig", f"{cmd} <- {mname}", py="r = uwcalib.load('x.yaml'); print([c.params[:2] for c in r.cameras.values()] if hasattr(r, 'cameras') else r)",
                     need=("rig.yaml",), setup=setup, check=no_nan_output)
            else:
                case("malformed-rig", f"{cmd} <- {mname}", argv, need=("rig.yaml", "left", "right"),
                     setup=both(setup, pairs(good_pairs)), check=no_nan_output if cmd == "measure" else undistorted_not_blank())

    # ============================================================ 4. output paths
    def user_link(s):
        os.symlink("notes.yaml", s / "link.yaml")
    def hard_link(s):
        os.link(s / "notes.yaml", s / "hard.yaml")
    def edited_own(s):
        shutil.copy(fix / "calib.yaml", s / "calib.yaml")
        shutil.copy(fix / ".uwcalib-written.json", s / ".uwcalib-written.json")
        with open(s / "calib.yaml", "a") as f:
            f.write("# my edit\n")
    targets = {
        "run.sh (names uwcalib)": "run.sh", "notes.txt": "notes.txt", "notes.yaml": "notes.yaml", "config.json": "config.json",
        "page.html": "page.html", "photo.jpg": "photo.jpg", "an input image": "left/left01.jpg", "the input folder": "left",
        "hand calibration": "mine.yaml", "a video": "dive.mp4", "symlink to notes.yaml": "link.yaml", "hard link to notes.yaml": "hard.yaml",
        "/dev/null": "/dev/null", "read-only fs": "/sys/uwcalib-audit.yaml", "under a file": "notes.txt/x.yaml",
        "results.csv": "results.csv", "uwcalib's, edited by the user": "calib.yaml",
    }
    def out_setup(s):
        planted(s)
        user_link(s)
        hard_link(s)
        edited_own(s)
    for flag in ("--output", "--json", "--report", "--ros"):
        for tname, path in targets.items():
            argv = B + [flag, path] + (["--output", "c.yaml"] if flag != "--output" else [])
            case("outputs", f"calibrate {flag} -> {tname}", argv, need=("left",), setup=out_setup, expect="refuse")
    for flag in ("--output", "--json"):
        for tname, path in (("missing parent", "new/deep/x." + ("yaml" if flag == "--output" else "json")),
                            ("inside the input folder", "left/c." + ("yaml" if flag == "--output" else "json")),
                            ("name with newline", "a\nb.yaml" if flag == "--output" else "a\nb.json"), ("empty name", "")):
            case("outputs", f"calibrate {flag} -> {tname}", B + [flag, path] + (["--output", "c.yaml"] if flag != "--output" else []),
                 need=("left",), setup=plant(), expect="any")
    case("outputs", "calibrate --output x.yaml --json x.yaml", B + ["--output", "x.yaml", "--json", "x.yaml"], need=("left",), setup=plant())
    case("outputs", "calibrate --output x.yaml --ros x.yaml", B + ["--output", "x.yaml", "--ros", "x.yaml"], need=("left",), setup=plant())
    case("outputs", "calibrate --report x.yaml --output x.yaml", B + ["--output", "x.yaml", "--report", "x.yaml"], need=("left",), setup=plant())
    case("outputs", "calibrate --output ./x.yaml --json x.yaml", B + ["--output", "./x.yaml", "--json", "x.yaml"], need=("left",), setup=plant())
    case("outputs", "calibrate --output x.json (JSON by suffix) --json x.json", B + ["--output", "x.json", "--json", "x.json"], need=("left",), setup=plant())
    case("outputs", "calibrate rerun replaces its own calib.yaml", B, need=("left",),
         setup=lambda s: (shutil.copy(fix / "calib.yaml", s / "calib.yaml"), shutil.copy(fix / ".uwcalib-written.json", s / ".uwcalib-written.json")),
         expect="ok", may_change=("calib.yaml",))
    case("outputs", "calibrate --output into a missing record (own file, record deleted)", B, need=("left",),
         setup=lambda s: shutil.copy(fix / "calib.yaml", s / "calib.yaml"))
    case("outputs", "calibrate video --save-frames into a user folder", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
         "--optimizer", "zhang", "-q", "--save-frames", "frames"], need=("vid.mp4",),
         setup=lambda s: (planted(s), write(s / "frames" / "mine.png", b"x")))
    case("outputs", "calibrate video --save-frames into the input's folder", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
         "--optimizer", "zhang", "-q", "--save-frames", "."], need=("vid.mp4",), setup=plant())
    case("outputs", "calibrate video sane --save-frames", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30",
         "--optimizer", "zhang", "-q", "--save-frames", "frames"], need=("vid.mp4",), expect="any")
    # other writers
    W = [("synth --out existing user folder", ["synth", "--out", "u", "--views", "3", "--size", "320x240", "--holdout-views", "0", "-q"],
          lambda s: (planted(s), write(s / "u" / "view00.png", b"mine"), write(s / "u" / "board.yaml", "mine\n"))),
         ("synth --out the images folder", ["synth", "--out", "left", "--views", "3", "--size", "320x240", "--holdout-views", "0", "-q"], None),
         ("synth --out a file", ["synth", "--out", "notes.txt", "--views", "3", "--size", "320x240", "--holdout-views", "0", "-q"], plant()),
         ("synth --out symlink to user folder", ["synth", "--out", "ln", "--views", "3", "--size", "320x240", "--holdout-views", "0", "-q"],
          lambda s: (write(s / "u" / "a.txt", "x"), os.symlink("u", s / "ln"))),
         ("synth --video onto a user video", ["synth", "--video", "dive.mp4", "--duration", "1", "--size", "320x240", "-q"], plant()),
         ("synth --video beside uwcalib's JSON", ["synth", "--video", "dive.mp4", "--duration", "1", "--size", "320x240", "-q"],
          plant(lambda s: (shutil.copy(fix / "calib.json", s / "dive.json")))),
         ("synth --video with a user dive.json", ["synth", "--video", "dive.mp4", "--duration", "1", "--size", "320x240", "-q"],
          lambda s: (write(s / "dive.json", '{"mine": 1}'))),
         ("synth --video photo.jpg", ["synth", "--video", "photo.jpg", "--duration", "1", "--size", "320x240", "-q"], plant()),
         ("synth --video with a user board.yaml beside", ["synth", "--video", "v.mp4", "--duration", "1", "--size", "320x240", "-q", "--pattern", "7x5"],
          lambda s: write(s / "board.yaml", "type: chessboard\npattern: [9, 6]\nsquare: 30\n")),
         ("board --out photo.png", ["board", "--out", "photo.png", "--pattern", "9x6", "--square", "20"], plant()),
         ("board --out page.html", ["board", "--out", "page.html", "--pattern", "9x6", "--square", "20"], plant()),
         ("board --out symlink to photo.png", ["board", "--out", "l.png", "--pattern", "9x6", "--square", "20"],
          plant(lambda s: os.symlink("photo.png", s / "l.png"))),
         ("board --out with a different user board.yaml beside", ["board", "--out", "b.png", "--pattern", "7x5", "--square", "20"],
          lambda s: write(s / "board.yaml", "type: chessboard\npattern: [9, 6]\nsquare: 30\n")),
         ("board --out a folder", ["board", "--out", "left", "--pattern", "9x6", "--square", "20"], None),
         ("undistort --out the input folder", ["undistort", "calib.yaml", "left/left01.jpg", "--out", "left", "-q"], None),
         ("undistort --out a folder with a user image of that name", ["undistort", "calib.yaml", "left/left01.jpg", "--out", "u", "-q"],
          lambda s: write(s / "u" / "left01.jpg", b"mine")),
         ("undistort --out a file", ["undistort", "calib.yaml", "left/left01.jpg", "--out", "photo.jpg", "-q"], plant()),
         ("undistort --out symlink to input folder", ["undistort", "calib.yaml", "left/left01.jpg", "--out", "ln", "-q"],
          lambda s: os.symlink("left", s / "ln")),
         ("undistort name collision a#b / a_b", ["undistort", "calib.yaml", "x/a#b.jpg", "x/a_b.jpg", "--out", "und", "-q"],
          lambda s: (write(s / "x" / "a#b.jpg", (LEFT / "left01.jpg").read_bytes()), write(s / "x" / "a_b.jpg", (LEFT / "left02.jpg").read_bytes()))),
         ("undistort same image twice", ["undistort", "calib.yaml", "left/left01.jpg", "left/left01.jpg", "--out", "und", "-q"], None),
         ("undistort same name two folders", ["undistort", "calib.yaml", "left/left01.jpg", "x/left01.jpg", "--out", "und", "-q"],
          lambda s: write(s / "x" / "left01.jpg", (LEFT / "left02.jpg").read_bytes())),
         ("undistort the calibration as an image", ["undistort", "calib.yaml", "calib.yaml", "--out", "und", "-q"], None),
         ("report --out the calibration", ["report", "calib.yaml", "--out", "calib.yaml"], None),
         ("report --out page.html", ["report", "calib.yaml", "--out", "page.html"], plant()),
         ("report --out photo.jpg", ["report", "calib.yaml", "--out", "photo.jpg"], plant()),
         ("uncertainty --plot photo.png", ["uncertainty", "calib.yaml", "--plot", "photo.png"], plant()),
         ("uncertainty --plot the calibration", ["uncertainty", "calib.yaml", "--plot", "calib.yaml"], None),
         ("uncertainty --plot vs-distance collides", ["uncertainty", "calib.yaml", "--plot", "p.png", "--vs-distance-at", "10,10"],
          lambda s: write(s / "p-vs-distance.png", b"mine")),
         ("advise --plot notes.txt", ["advise", "calib.yaml", "--plot", "notes.txt"], plant()),
         ("compare --plot photo.png", ["compare", "calib.yaml", "calib.json", "--plot", "photo.png"], plant()),
         ("convert --out the input", ["convert", "calib.yaml", "--out", "calib.yaml", "--n-water", "1.34"], None),
         ("convert --out mine.yaml", ["convert", "calib.yaml", "--out", "mine.yaml", "--n-water", "1.34"], plant()),
         ("rig --output mine.yaml", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q", "--output", "mine.yaml"], plant()),
         ("rig --json config.json", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q", "--json", "config.json"], plant()),
         ("rig --ros a user folder", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q", "--ros", "u"],
          lambda s: write(s / "u" / "left.yaml", "mine\n")),
         ("rig --ros the input folder", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q", "--ros", "left"], None),
         ("rig --output rig.yaml --json rig.yaml", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q",
                                                    "--output", "x.yaml", "--json", "x.yaml"], None),
         ("rig-check --plot photo.png", ["rig-check", "rig.yaml", "left", "right", "--pattern", "9x6", "--square", "1", "-q", "--plot", "photo.png"], plant()),
         ("reproduce --out a user folder", RP + ["--out", "u"], lambda s: (write(s / "u" / "stats.md", "mine\n"), write(s / "u" / "results.csv", "a,b\n"))),
         ("reproduce --out the input folder", RP + ["--out", "left"], None),
         ("reproduce --out a file", RP + ["--out", "notes.txt"], plant()),
         ("reproduce --out a folder with a user manifest.json", RP + ["--out", "u"], lambda s: write(s / "u" / "manifest.json", '{"mine": 1}')),
         ]
    for name, argv, setup in W:
        case("outputs", name, argv, need=("left", "right", "calib.yaml", "calib.json", "rig.yaml"), setup=setup)
    # the Python writers
    SAVE = "obs = uwcalib.detect('left', '9x6', 1.0, cache_dir='.uwcalib-cache'); res = uwcalib.calibrate(obs, optimizer='zhang'); res.save({p!r})"
    for tname, path in (("photo.jpg", "photo.jpg"), ("notes.yaml", "notes.yaml"), ("mine.yaml", "mine.yaml"), ("input image", "left/left01.jpg"),
                        ("config.json", "config.json"), ("run.sh", "run.sh"), ("the input folder", "left"), ("symlink to notes", "link.yaml"),
                        ("/dev/null", "/dev/null"), ("edited own", "calib.yaml")):
        case("outputs", f"res.save -> {tname}", py=SAVE.format(p=path), need=("left",), setup=out_setup)
    case("outputs", "res.save sane then again (own file replaced)", py=SAVE.format(p="c.yaml") + "; res.save('c.yaml')", need=("left",), expect="ok")
    case("outputs", "Rig.save -> mine.yaml", py="r = uwcalib.load('rig.yaml'); r.save('mine.yaml')", need=("rig.yaml",), setup=plant())
    case("outputs", "Rig.save -> the rig file itself (not written by it here)", py="r = uwcalib.load('rig.yaml'); r.save('rig.yaml')",
         need=("rig.yaml",), expect="any")

    # ============================================================ 5. interrupted runs
    rng = __import__("random").Random(23)
    def own_outputs(s):
        for name in ("calib.yaml", "calib.json"):
            shutil.copy(fix / name, s / name)
        shutil.copy(fix / ".uwcalib-written.json", s / ".uwcalib-written.json")
        planted(s)
    K = [("calibrate", B + ["--json", "calib.json"], ("calib.yaml", "calib.json"), own_outputs),
         ("calibrate --report", B + ["--json", "calib.json", "--report", "r.html"], ("calib.yaml", "calib.json"), own_outputs),
         ("calibrate pso", B[:-3] + ["--optimizer", "pso", "--iterations", "100", "-q", "--json", "calib.json"], ("calib.yaml", "calib.json"), own_outputs),
         ("synth", ["synth", "--out", "o", "--views", "4", "--size", "640x480", "--holdout-views", "0", "-q"], (), planted),
         ("undistort", ["undistort", "calib.yaml", "left", "--out", "und", "-q"], (), planted),
         ("report", ["report", "calib.yaml", "--out", "r.html"], (), planted),
         ("rig", ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "-q", "--output", "rig2.yaml"], (), planted),
         ("reproduce", RP + ["--runs", "2", "--out", "r"], (), planted),
         ("synth --video", ["synth", "--video", "v.mp4", "--duration", "2", "--size", "320x240", "-q"], (), planted)]
    for name, argv, own, setup in K:
        for sig in (signal.SIGKILL, signal.SIGINT):
            top = 1.0 if name == "undistort" else 2.5
            for t in sorted(round(rng.uniform(0.3, top), 2) for _ in range(2)):
                case("interrupt", f"{name} {sig.name} at {t}s then rerun", argv, need=("left", "right", "calib.yaml") if "calib.yaml" not in own else ("left", "right"),
                     setup=setup, expect="ok", may_change=own, kill=(sig, t), check=complete_outputs(own))

    # ============================================================ 6. images
    import cv2
    def add(fn):
        return lambda s: (copy_left(s), fn(s))
    img_cases = [
        ("one truncated JPEG among 13", add(lambda s: write(s / "left" / "left01.jpg", (LEFT / "left01.jpg").read_bytes()[:9000])), "ok"),
        ("all 13 truncated", add(lambda s: [write(p, p.read_bytes()[:3000]) for p in (s / "left").glob("*.jpg")]), "refuse"),
        ("text named .png among 13", add(lambda s: write(s / "left" / "zz.png", "not an image\n")), "ok"),
        ("1x1 png among 13", add(lambda s: cv2.imwrite(str(s / "left" / "one.png"), np.zeros((1, 1), np.uint8))), "ok"),
        ("huge-header PNG among 13", add(lambda s: write(s / "left" / "bomb.png", png_header(100000, 100000))), "ok"),
        ("huge-header 16-bit RGBA PNG among 13", add(lambda s: write(s / "left" / "bomb.png", png_header(60000, 60000, 16, 6))), "ok"),
        ("truncated PNG among 13", add(lambda s: (cv2.imwrite(str(s / "left" / "t.png"), cv2.imread(str(LEFT / "left02.jpg"))),
                                                  write(s / "left" / "t.png", (s / "left" / "t.png").read_bytes()[:5000]))), "ok"),
        ("Radiance HDR named .png among 13", add(lambda s: write(s / "left" / "h.png", b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 20000 +X 20000\n" + b"\x02\x02\x4e\x20" * 10)), "ok"),
        ("PFM huge header among 13", add(lambda s: write(s / "left" / "h.pfm", b"Pf\n30000 30000\n-1.0\n" + b"\0" * 100)), "ok"),
        ("a directory named .jpg among 13", add(lambda s: (s / "left" / "d.jpg").mkdir()), "ok"),
        ("a symlink loop named .jpg among 13", add(lambda s: os.symlink("loop.jpg", s / "left" / "loop.jpg")), "ok"),
        ("a FIFO named .jpg among 13", add(lambda s: os.mkfifo(s / "left" / "f.jpg")), "ok"),
        ("one image 320x240 among 13", add(lambda s: cv2.imwrite(str(s / "left" / "small.png"), cv2.resize(cv2.imread(str(LEFT / "left03.jpg")), (320, 240)))), "ok"),
        ("7 of 13 at 320x240 (mostly small)", left_images(lambda im: im, ext=".jpg", dst="left"), "any"),
        ("13 copies of one image", lambda s: [(s / "left").mkdir(exist_ok=True)] + [shutil.copy(LEFT / "left01.jpg", s / "left" / f"c{i}.jpg") for i in range(13)], "wrong"),
        ("2 images", lambda s: copy_left(s, 2), "refuse"),
        ("3 images", lambda s: copy_left(s, 3), "any"),
        ("empty folder", lambda s: (s / "left").mkdir(), "refuse"),
        ("zero-byte jpgs only", lambda s: [write(s / "left" / f"z{i}.jpg", b"") for i in range(5)], "refuse"),
        ("only text files", lambda s: [write(s / "left" / f"z{i}.txt", "x") for i in range(5)], "refuse"),
        ("left images plus a subfolder of right", lambda s: (copy_left(s), shutil.copytree(m.LEFT_SET / "right", s / "left" / "right")), "ok"),
        ("names with spaces, #, unicode", lambda s: [(s / "left").mkdir()] + [shutil.copy(p, s / "left" / f"é #{i} x.jpg") for i, p in enumerate(sorted(LEFT.glob('*.jpg')))], "ok"),
        ("a name that is not UTF-8", add(lambda s: os.rename(s / "left" / "left01.jpg", os.path.join(os.fsencode(s / "left"), b"\xff\xfe01.jpg"))), "ok"),
        ("a name with a newline", add(lambda s: os.rename(s / "left" / "left01.jpg", s / "left" / "a\nb.jpg")), "ok"),
        ("a name starting with a dash", add(lambda s: os.rename(s / "left" / "left01.jpg", s / "left" / "-rf.jpg")), "ok"),
        ("images as symlinks", lambda s: [(s / "left").mkdir()] + [os.symlink(p, s / "left" / p.name) for p in sorted(LEFT.glob("*.jpg"))], "ok"),
    ]
    def fx_check(scale=1.0):
        return fx_near(m.TRUE_FX * scale, 0.03)
    for name, setup, expect in img_cases:
        if name.startswith("7 of 13"):
            def setup(s):
                copy_left(s)
                for p in sorted((s / "left").glob("*.jpg"))[:7]:
                    cv2.imwrite(str(p.with_suffix(".png")), cv2.resize(cv2.imread(str(p)), (320, 240)))
                    p.unlink()
        case("images", name, B, need=(), setup=setup, expect=expect, check=fx_check() if expect == "ok" else None, timeout=60)
    transforms = {
        "3-channel BGR PNG": (lambda im: cv2.cvtColor(im, cv2.COLOR_GRAY2BGR), ".png", 1.0, "ok"),
        "16-bit PNG": (lambda im: im.astype(np.uint16) * 257, ".png", 1.0, "ok"),
        "RGBA PNG": (lambda im: cv2.cvtColor(im, cv2.COLOR_GRAY2BGRA), ".png", 1.0, "ok"),
        "16-bit RGBA PNG": (lambda im: cv2.cvtColor(im, cv2.COLOR_GRAY2BGRA).astype(np.uint16) * 257, ".png", 1.0, "ok"),
        "TIFF": (lambda im: im, ".tif", 1.0, "ok"), "BMP": (lambda im: im, ".bmp", 1.0, "ok"), "WebP": (lambda im: im, ".webp", 1.0, "ok"),
        "half size 320x240": (lambda im: cv2.resize(im, (320, 240), interpolation=cv2.INTER_AREA), ".png", 0.5, "ok"),
        "flipped upside down": (lambda im: im[::-1, ::-1].copy(), ".png", 1.0, "ok"),
        "mirrored": (lambda im: im[:, ::-1].copy(), ".png", 1.0, "ok"),
        "inverted (negative)": (lambda im: 255 - im, ".png", 1.0, "any"),
        "heavy blur": (lambda im: cv2.GaussianBlur(im, (0, 0), 12), ".png", 1.0, "refuse"),
        "heavy noise": (lambda im: np.clip(im + np.random.default_rng(0).normal(0, 80, im.shape), 0, 255).astype(np.uint8), ".png", 1.0, "any"),
        "cropped to the left half (cx wrong)": (lambda im: im[:, :320].copy(), ".png", 1.0, "any"),
        "all black": (lambda im: np.zeros_like(im), ".png", 1.0, "refuse"),
        "float32 TIFF": (lambda im: im.astype(np.float32) / 255, ".tif", 1.0, "any"),
        "stretched 2x horizontally (fx/fy 2)": (lambda im: cv2.resize(im, (1280, 480)), ".png", 2.0, "any"),
    }
    for tname, (fn, ext, scale, expect) in transforms.items():
        case("images", f"left as {tname}", ["calibrate", "imgs", "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q"], need=(),
             setup=left_images(fn, ext=ext), expect=expect, check=fx_check(scale) if expect == "ok" else None)
    case("images", "UWCALIB_MAX_IMAGE_PIXELS=1000", B, need=("left",), env={"UWCALIB_MAX_IMAGE_PIXELS": "1000"})
    case("images", "UWCALIB_MAX_IMAGE_PIXELS=abc", B, need=("left",), env={"UWCALIB_MAX_IMAGE_PIXELS": "abc"})
    case("images", "UWCALIB_MAX_IMAGE_BYTES=-1", B, need=("left",), env={"UWCALIB_MAX_IMAGE_BYTES": "-1"})
    case("images", "UWCALIB_MAX_IMAGE_PIXELS=1e300", B, need=("left",), env={"UWCALIB_MAX_IMAGE_PIXELS": "1e300"}, expect="any", check=fx_check())
    case("images", "mixed cameras of one size (synthetic fov 60 + 85)", ["calibrate", "mixed", "--pattern", "9x6", "--square", "30",
         "--optimizer", "zhang", "-q"], need=("mixed",), expect="wrong")
    case("images", "left + right mixed (two cameras of a rig)", ["calibrate", "lr", "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q"],
         need=(), setup=lambda s: (copy_left(s, dst="lr"), [shutil.copy(p, s / "lr" / p.name) for p in (m.LEFT_SET / "right").glob("*.jpg")]), expect="any")
    case("images", "a video file named .jpg", B, need=("vid.mp4", "left"), setup=lambda s: shutil.copy(s / "vid.mp4", s / "left" / "v.jpg"), expect="ok", check=fx_check())
    case("images", "images given one by one", ["calibrate", *[f"left/{p.name}" for p in sorted(LEFT.glob('*.jpg'))], "--pattern", "9x6",
         "--square", "1", "--optimizer", "zhang", "-q"], need=("left",), expect="ok", check=fx_check())
    case("images", "one image given twice", ["calibrate", "left", "left/left01.jpg", "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q"],
         need=("left",), expect="any", check=fx_check())
    case("images", "undistort a truncated JPEG", ["undistort", "calib.yaml", "t.jpg", "--out", "und", "-q"], need=("calib.yaml",),
         setup=lambda s: write(s / "t.jpg", (LEFT / "left01.jpg").read_bytes()[:6000]), check=undistorted_not_blank())
    case("images", "undistort an image of another size", ["undistort", "calib.yaml", "big.png", "--out", "und", "-q"], need=("calib.yaml",),
         setup=lambda s: cv2.imwrite(str(s / "big.png"), cv2.resize(cv2.imread(str(LEFT / "left01.jpg")), (1280, 960))))
    case("images", "undistort a huge-header PNG", ["undistort", "calib.yaml", "bomb.png", "--out", "und", "-q"], need=("calib.yaml",),
         setup=lambda s: write(s / "bomb.png", png_header(100000, 100000)))
    case("images", "undistort a 16-bit RGBA PNG", ["undistort", "calib.yaml", "a.png", "--out", "und", "-q"], need=("calib.yaml",),
         setup=lambda s: cv2.imwrite(str(s / "a.png"), cv2.cvtColor(cv2.imread(str(LEFT / "left01.jpg"), 0), cv2.COLOR_GRAY2BGRA).astype(np.uint16) * 257),
         expect="ok", check=undistorted_not_blank())
    case("images", "undistort a text file named .png", ["undistort", "calib.yaml", "a.png", "--out", "und", "-q"], need=("calib.yaml",),
         setup=lambda s: write(s / "a.png", "x"))
    case("images", "undistort a folder with one bad image among good", ["undistort", "calib.yaml", "left", "--out", "und", "-q"], need=("calib.yaml", "left"),
         setup=lambda s: write(s / "left" / "bad.png", "x"), expect="any", check=undistorted_not_blank())
    case("images", "calibrate a video file truncated", ["calibrate", "v.mp4", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang", "-q"],
         need=("vid.mp4",), setup=lambda s: write(s / "v.mp4", (s / "vid.mp4").read_bytes()[:30000]), expect="any")
    case("images", "calibrate a zero-byte video", ["calibrate", "v.mp4", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang", "-q"],
         need=(), setup=lambda s: write(s / "v.mp4", b""))
    case("images", "calibrate a text file named .mp4", ["calibrate", "v.mp4", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang", "-q"],
         need=(), setup=lambda s: write(s / "v.mp4", "hello\n" * 100))
    case("images", "calibrate video --max-frames 3", ["calibrate", "vid.mp4", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang", "-q",
         "--max-frames", "3"], need=("vid.mp4",), expect="any")

    # ============================================================ 7. boards
    CB = lambda folder, pattern, sq="30": ["calibrate", folder, "--pattern", pattern, "--square", sq, "--optimizer", "zhang", "-q"]
    for name, argv, need, expect in [
            ("left as 8x6 (wrong)", CB("left", "8x6", "1"), ("left",), "refuse"),
            ("left as 6x9 (transposed)", CB("left", "6x9", "1"), ("left",), "any"),
            ("left as 10x7 (squares, not corners)", CB("left", "10x7", "1"), ("left",), "refuse"),
            ("left as 8x5 (sub-grid)", CB("left", "8x5", "1"), ("left",), "refuse"),
            ("left as 3x3", CB("left", "3x3", "1"), ("left",), "refuse"),
            ("left as charuco", ["calibrate", "left", "--board", "charuco", "--squares", "10x7", "--square", "1", "--optimizer", "zhang", "-q"], ("left",), "refuse"),
            ("charuco set as 9x6 chessboard", CB("ch", "9x6"), ("ch",), "wrong"),
            ("charuco set as 9x6 chessboard --detector sb", CB("ch", "9x6") + ["--detector", "sb"], ("ch",), "wrong"),
            ("charuco set with the wrong dictionary", ["calibrate", "ch", "--board", "charuco", "--squares", "10x7", "--square", "30",
                                                       "--dictionary", "DICT_4X4_50", "--optimizer", "zhang", "-q"], ("ch",), "refuse"),
            ("charuco set with squares 7x10 (transposed)", ["calibrate", "ch", "--board", "charuco", "--squares", "7x10", "--square", "30",
                                                             "--optimizer", "zhang", "-q"], ("ch",), "any"),
            ("charuco set with its board.yaml", ["calibrate", "ch", "--board", "ch/board.yaml", "--optimizer", "zhang", "-q"], ("ch",), "ok"),
            ("charuco board.yaml on the chessboard set", ["calibrate", "s6", "--board", "ch/board.yaml", "--optimizer", "zhang", "-q"], ("ch", "s6"), "refuse"),
            ("s6 with its own board.yaml", ["calibrate", "s6", "--board", "s6/board.yaml", "--optimizer", "zhang", "-q"], ("s6",), "ok"),
            ("s6 as 9x6 --detector sb", CB("s6", "9x6") + ["--detector", "sb"], ("s6",), "ok"),
            ("s6 --pattern auto", CB("s6", "auto"), ("s6",), "ok"),
            ("left --detector sb (misses 2)", CB("left", "9x6", "1") + ["--detector", "sb"], ("left",), "ok"),
            ("left --detector classic", CB("left", "9x6", "1") + ["--detector", "classic"], ("left",), "ok"),
            ("two boards in one folder (pattern auto)", CB("two", "auto"), (), "refuse"),
            ("two boards in one folder (pattern 9x6)", CB("two", "9x6"), (), "any"),
            ("mixed set --pattern auto", CB("mixed", "auto"), ("mixed",), "wrong"),
            ("board too small in frame (synth 4x3 at 640x480)", CB("tiny", "4x3"), (), "any"),
            ("synth charuco --square in metres (0.03)", ["calibrate", "ch", "--board", "charuco", "--squares", "10x7", "--square", "0.03",
                                                         "--marker", "0.022", "--dictionary", "DICT_5X5_100", "--optimizer", "zhang", "-q"], ("ch",), "ok"),
            ("charuco --marker 0.9 of square (wrong marker size)", ["calibrate", "ch", "--board", "charuco", "--squares", "10x7", "--square", "30",
                                                                    "--marker", "27", "--dictionary", "DICT_5X5_100", "--optimizer", "zhang", "-q"], ("ch",), "any"),
    ]:
        def setup(s, name=name):
            if name.startswith("two boards"):
                import subprocess as sp
                copy_left(s, 7, dst="two")
                sp.run(m.uw("synth", "--out", "tmp7", "--views", "6", "--size", "640x480", "--holdout-views", "0", "--pattern", "7x5", "-q"),
                       cwd=s, env=m.child_env({}), capture_output=True)
                for p in (s / "tmp7").glob("view*.png"):
                    shutil.copy(p, s / "two" / ("s7_" + p.name))
                shutil.rmtree(s / "tmp7")
            if name.startswith("board too small"):
                import subprocess as sp
                sp.run(m.uw("synth", "--out", "tiny", "--views", "6", "--size", "640x480", "--holdout-views", "0", "--pattern", "4x3",
                            "--square", "5", "-q"), cwd=s, env=m.child_env({}), capture_output=True)
        truth = None
        if need == ("s6",) or name.startswith("charuco set with its"):
            truth = "s6" if need == ("s6",) else "ch"
        check = None
        if expect == "ok" and need == ("left",):
            check = fx_check()
        elif truth:
            gt = json.loads((fix / truth / "ground_truth.json").read_text()) if (fix / truth / "ground_truth.json").exists() else None
            if gt:
                fxs = gt["camera"].get("theta", [None])[0] if isinstance(gt["camera"], dict) else None
                if fxs:
                    check = fx_near(float(fxs), 0.02)
        case("boards", name, argv, need=need, setup=setup, expect=expect, check=check, timeout=90)

    # ============================================================ 8. the Python API
    OBS = "obs = uwcalib.detect('left', '9x6', 1.0, cache_dir='.uwcalib-cache')\n"
    PTS = OBS + "obj, img, size = obs.object_points, obs.image_points, obs.image_size\n"
    api = [
        ("calibrate()", "uwcalib.calibrate()", "refuse"),
        ("calibrate(None)", "uwcalib.calibrate(None)", "refuse"),
        ("calibrate([])", "uwcalib.calibrate([])", "refuse"),
        ("calibrate([], [], (640, 480))", "uwcalib.calibrate([], [], (640, 480))", "refuse"),
        ("calibrate('left')", "uwcalib.calibrate('left')", "refuse"),
        ("calibrate(5)", "uwcalib.calibrate(5)", "refuse"),
        ("mismatched shapes", PTS + "img = [i[:10] for i in img]\nuwcalib.calibrate(obj, img, size, optimizer='zhang')", "refuse"),
        ("mismatched view counts", PTS + "uwcalib.calibrate(obj, img[:5], size, optimizer='zhang')", "refuse"),
        ("NaN image point", PTS + "img = [i.copy() for i in img]; img[0][0, 0] = np.nan\nuwcalib.calibrate(obj, img, size, optimizer='zhang')", "refuse"),
        ("inf object point", PTS + "obj = [o.copy() for o in obj]; obj[0][0, 0] = np.inf\nuwcalib.calibrate(obj, img, size, optimizer='zhang')", "refuse"),
        ("object points N x 2", PTS + "obj = [o[:, :2] for o in obj]\nr = uwcalib.calibrate(obj, img, size, optimizer='zhang'); print(r.camera.params)", "any"),
        ("image points N x 3", PTS + "img = [np.c_[i.reshape(-1, 2), np.ones(len(i.reshape(-1, 2)))] for i in img]\nuwcalib.calibrate(obj, img, size, optimizer='zhang')", "refuse"),
        ("image_size (0, 0)", PTS + "uwcalib.calibrate(obj, img, (0, 0), optimizer='zhang')", "refuse"),
        ("image_size (-640, 480)", PTS + "uwcalib.calibrate(obj, img, (-640, 480), optimizer='zhang')", "refuse"),
        ("image_size strings", PTS + "uwcalib.calibrate(obj, img, ('640', '480'), optimizer='zhang')", "refuse"),
        ("image_size 640.5", PTS + "r = uwcalib.calibrate(obj, img, (640.5, 480), optimizer='zhang'); print(r.camera.image_size)", "refuse"),
        ("image_size None", PTS + "uwcalib.calibrate(obj, img, None, optimizer='zhang')", "refuse"),
        ("image_size (1e10, 1e10)", PTS + "uwcalib.calibrate(obj, img, (10**10, 10**10), optimizer='zhang')", "refuse"),
        ("image_size transposed (480, 640)", PTS + "r = uwcalib.calibrate(obj, img, (480, 640), optimizer='zhang'); print(r.verdict)", "refuse"),
        ("lists of lists", PTS + "r = uwcalib.calibrate([o.tolist() for o in obj], [i.tolist() for i in img], size, optimizer='zhang'); print(r.camera.params[0])", "ok"),
        ("one view", PTS + "uwcalib.calibrate(obj[:1], img[:1], size, optimizer='zhang')", "refuse"),
        ("three identical views", PTS + "uwcalib.calibrate([obj[0]] * 3, [img[0]] * 3, size, optimizer='zhang')", "refuse"),
        ("all-zero object points", PTS + "uwcalib.calibrate([o * 0 for o in obj], img, size, optimizer='zhang')", "refuse"),
        ("collinear points", PTS + "obj = [np.c_[np.arange(54.0), np.zeros(54), np.zeros(54)] for _ in obj]\nuwcalib.calibrate(obj, img, size, optimizer='zhang')", "refuse"),
        ("string arrays", PTS + "uwcalib.calibrate([o.astype(str) for o in obj], img, size, optimizer='zhang')", "refuse"),
        ("object dtype", PTS + "uwcalib.calibrate([o.astype(object) for o in obj], img, size, optimizer='zhang')", "any"),
        ("empty arrays per view", PTS + "uwcalib.calibrate([np.zeros((0, 3))] * 5, [np.zeros((0, 2))] * 5, size, optimizer='zhang')", "refuse"),
        ("obs with extra positional", PTS + "uwcalib.calibrate(obs, img)", "refuse"),
    ]
    for opt_text in ["model='bogus'", "optimizer='bogus'", "iterations=0", "iterations=-1", "iterations=1.5", "iterations='10'",
                     "population=1", "seed=-1", "seed='a'", "bounds='bogus'", "bounds=([1], [2])", "bounds=([600]*9, [500]*9)",
                     "fix=['bogus']", "fix='fx'", "fix=3", "loss='bogus'", "loss_scale=0", "loss_scale=float('nan')", "weights='bogus'",
                     "outlier_threshold=-1", "validate='kfold:0'", "init='bogus'", "objective='bogus'", "coordinates='bogus'",
                     "metric='bogus'", "foo=1", "config=5", "callback=5", "ground_truth='x'", "progress=5", "housing='bogus'",
                     "housing='flat', port={'d': -1}", "housing='flat', port={'d': float('nan')}", "housing='flat', port='d=10'",
                     "model='auto', validate='kfold:100'", "optimizer_options={'bogus': 1}", "max_evaluations=0", "fix=['fx'], free=['fx']"]:
        call = f"uwcalib.calibrate(obs, {opt_text})" if "optimizer=" in opt_text else f"uwcalib.calibrate(obs, optimizer='zhang', {opt_text})"
        api.append((f"calibrate(obs, {opt_text})", OBS + f"r = {call}; print(r.camera.params)", "refuse"))
    for det_text in ["'nothere'", "''", "[]", "['left/left01.jpg'] * 3", "'left', pattern='0x0'", "'left', pattern=(9,)", "'left', pattern=(9.5, 6)",
                     "'left', pattern=('a', 'b')", "'left', square=0", "'left', square=float('nan')", "'left', square='1'", "'left', square=-1",
                     "'left', board='bogus'", "'left', detector='bogus'", "'left', cache_dir='/sys/uwcalib'", "'left', cache_dir='notes.txt'",
                     "'left', save_frames='left'", "'left', workers=0", "'left', workers=-1", "'left', frames='x'", "None", "5",
                     "'left', pattern=(10**9, 10**9)", "'left', board_check='bogus'"]:
        api.append((f"detect({det_text})", f"o = uwcalib.detect({det_text}); print(o.n_views)", "refuse"))
    for load_text in ["'nothere'", "'left'", "b'calib.yaml'", "None", "123", "'notes.yaml'", "'run.sh'", "'photo.jpg'", "'bad.yaml'"]:
        api.append((f"load({load_text})", f"c = uwcalib.load({load_text}); print(c)", "refuse"))
    api.append(("load('calib.yaml')", "c = uwcalib.load('calib.yaml'); print(c.params[0])", "ok"))
    api.append(("load('bad.yaml', force=True)", "c = uwcalib.load('bad.yaml', force=True); print(c.params[0])", "ok"))
    CAM = "cam = uwcalib.load('calib.yaml')\n"
    for proj in ["np.full((3, 3), np.nan)", "[]", "np.zeros(3)", "np.zeros((5, 2))", "[['a', 'b', 'c']]", "np.ones((2, 3)) * 1e300",
                 "np.zeros((0, 3))", "[[0, 0, -1.0]]", "np.ones((3, 3)), rvec=np.zeros(2)", "np.ones((3, 3)), tvec=[np.nan] * 3",
                 "np.ones((3, 3)), rvec='x'", "None", "np.ones((10**8, 3), np.float32)[:0]"]:
        api.append((f"Camera.project({proj})", CAM + f"p = np.asarray(cam.project({proj})); print(p.shape, p)", "any"))
    for cam_text in ["uwcalib.Camera(uwcalib.get_model('opencv5'), [1, 2], (640, 480))",
                     "uwcalib.Camera(uwcalib.get_model('opencv5'), [np.nan] * 9, (640, 480))",
                     "uwcalib.Camera(uwcalib.get_model('opencv5'), [500, 500, 320, 240, 0, 0, 0, 0, 0], (0, 0))",
                     "uwcalib.Camera(uwcalib.get_model('opencv5'), [-500, 500, 320, 240, 0, 0, 0, 0, 0], (640, 480))",
                     "uwcalib.get_model('bogus')"]:
        api.append((f"{cam_text[:60]}", f"c = {cam_text}; print(c)", "refuse"))
    RIGP = OBS + "o, i = obs.object_points, obs.image_points\n"
    for rig_text in ["{}", "{'a': (o, i)}", "{'a': (o, i), 'b': (o[:5], i[:5])}", "{'a': (o, i), 'b': ([None] * len(o), [None] * len(o))}",
                     "{'a': (o, i), 'b': (o, [x + np.nan for x in i])}", "{'a': (o, i), 'b': (o, i)}, model='bogus'",
                     "5", "{'a': 5, 'b': 6}"]:
        call = (f"uwcalib.calibrate_rig({rig_text.split(', model=')[0]}, (640, 480), model='bogus')" if "model=" in rig_text
                else f"uwcalib.calibrate_rig({rig_text}, (640, 480))")
        api.append((f"calibrate_rig({rig_text[:50]})", RIGP + f"r = {call}; print(r)", "refuse"))
    api.append(("calibrate_rig same camera twice", RIGP + "r = uwcalib.calibrate_rig({'a': (o, i), 'b': (o, i)}, (640, 480)); print(r.verdict)", "any"))
    api.append(("calibrate_rig image_size (0, 0)", RIGP + "uwcalib.calibrate_rig({'a': (o, i), 'b': (o, i)}, (0, 0))", "refuse"))
    api.append(("Observations bad corner_sigma", OBS + "import dataclasses\nuwcalib.Observations(obs.object_points, obs.image_points, obs.image_size, corner_sigma=[np.full(54, -1.0)] * obs.n_views)", "refuse"))
    api.append(("res.save(None)", OBS + "uwcalib.calibrate(obs, optimizer='zhang').save(None)", "refuse"))
    api.append(("res.save(123)", OBS + "uwcalib.calibrate(obs, optimizer='zhang').save(123)", "refuse"))
    api.append(("res.save('out/')", OBS + "uwcalib.calibrate(obs, optimizer='zhang').save('out/')", "refuse"))
    api.append(("res.save('x.txt') unknown suffix", OBS + "uwcalib.calibrate(obs, optimizer='zhang').save('x.txt')", "any"))
    for name, code, expect in api:
        case("python-api", name, py=code, need=("left", "calib.yaml", "bad.yaml"), setup=plant(), expect=expect,
             check=no_nan_output if "project" not in name else None)


def complete_outputs(own):
    """After an interruption and a rerun: each output of the case is whole."""
    def check(scratch, run):
        for name in own:
            p = scratch / name
            if not p.exists():
                return f"{name} missing"
            text = p.read_text(errors="replace")
            if name.endswith(".json"):
                try:
                    json.loads(text)
                except ValueError:
                    return f"{name} is not whole JSON"
            elif "verdict_ok" not in text:
                return f"{name} cut short (no verdict_ok)"
        return None
    return check
