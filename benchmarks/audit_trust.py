"""A hostile audit of uwcalib (issue 23, round four): >= 500 cases, each in its own scratch folder.

Run: ``PYTHONPATH=src nice -n 10 .venv/bin/python benchmarks/audit_trust.py [--only SUBSTR] [--keep]``
(writes ``audit_results.jsonl`` and a summary into ``--report-dir``, default a temporary folder;
the fixtures — the 13 OpenCV left images, calibrations made from them, small synthetic sets — are
built once into ``--fixtures``, default ``$TMPDIR/uwcalib-audit-fixtures``).

Each case runs the CLI (``python -m uwcalib.cli ...``) or a Python snippet in a subprocess, with
the worktree's ``src`` first on PYTHONPATH, in a fresh scratch folder holding copies of the
fixtures it needs and the user files it plants. It records the command, the exit status, whether
stderr holds a traceback, which pre-existing files changed or vanished (sha256 before and after),
which new files a refusal left, the peak memory and the wall time, and classifies:

- DATA LOSS: a file the case planted (or one uwcalib may not replace) changed or vanished;
- SILENT GARBAGE: exit 0 with "verdict: ok" on a case built to give a wrong answer, or an output
  the case's check finds wrong (black undistorted images, NaN figures, a wrong focal length);
- HALF-WRITTEN: a refusal (exit != 0) that left a new output behind;
- CRASH: a traceback, exit 1 or a signal, more than the time limit, more than the memory limit;
- MESSAGE: exit 2 with a message of several error lines or none; a sound input refused;
- ACCEPTED: a case meant to be refused that exit 0 without a wrong output found (reviewed by hand).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

SRC = Path(__file__).resolve().parents[1] / "src"
PY = os.environ.get("UWCALIB_AUDIT_PYTHON", "/work/main/.venv/bin/python")
DATA = Path(os.environ.get("UWCALIB_DATA", "/work/shared/data"))
LEFT_SET = DATA / "opencv-samples-chessboard-9x6"
TIME_LIMIT = 60.0
MEMORY_LIMIT = 6 * 2**30
BOOKKEEPING = (".uwcalib-written.json", ".uwcalib-cache")
B = ["calibrate", "left", "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q"]
TRUE_FX = 533.754  # left at any sane unit (docs/trust.md)


# ----------------------------------------------------------------------------------------- cases

@dataclass
class Case:
    cat: str
    name: str
    argv: list | None = None        # after "uwcalib"
    py: str | None = None           # a Python snippet (an InputError -> exit 2)
    need: tuple = ()                # fixtures copied into the scratch folder
    setup: Callable | None = None   # setup(scratch): plants files
    expect: str = "refuse"          # refuse | ok | any | wrong (must not say verdict ok)
    may_change: tuple = ()          # pre-existing files uwcalib may replace (its own)
    check: Callable | None = None   # check(scratch, run) -> defect text or None
    kill: tuple | None = None       # (signal, seconds): interrupt, then rerun argv
    env: dict = field(default_factory=dict)
    timeout: float = TIME_LIMIT


CASES: list[Case] = []


def case(*args, **kw):
    CASES.append(Case(*args, **kw))


# ----------------------------------------------------------------------------------------- files

def write(path, data):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())


def png_header(w, h, bit_depth=8, colour=0):
    """A PNG whose IHDR claims w x h, one tiny IDAT: a decompression bomb's header."""
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


def cv2_write(path, array):
    import cv2
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), array), path


def planted(scratch):
    """User files no uwcalib wrote: a script that names uwcalib, notes, a JSON config, a photo,
    a video, a hand-made calibration."""
    write(scratch / "run.sh", "#!/bin/sh\nuwcalib calibrate left --pattern 9x6 --square 1\n")
    write(scratch / "notes.txt", "dive 3: uwcalib calibrate notes\n")
    write(scratch / "notes.yaml", "%YAML 1.2\n---\nsite: reef\nuwcalib: yes\n")
    write(scratch / "config.json", json.dumps({"uwcalib": {"pattern": "9x6"}, "camera_model": "opencv5"}))
    write(scratch / "page.html", "<html><body>uwcalib notebook</body></html>\n")
    shutil.copy(LEFT_SET / "left" / "left01.jpg", scratch / "photo.jpg")
    write(scratch / "photo.png", png_header(4, 4))
    write(scratch / "dive.mp4", b"\0\0\0\x18ftypmp42" + os.urandom(2000))
    write(scratch / "mine.yaml", HAND_CALIB)
    write(scratch / "results.csv", "run,rms\n1,0.2\n")
    write(scratch / "stats.md", "# my stats\n")


HAND_CALIB = """%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 534., 0., 342., 0., 534., 234., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.28, 0.05, 0.001, 0.0001, 0.11 ]
"""


def sha(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def snapshot(root):
    files = {}
    for dirpath, dirnames, filenames in os.walk(root):
        rel_dir = Path(dirpath).relative_to(root)
        if rel_dir.parts and rel_dir.parts[0] in BOOKKEEPING:
            continue
        for name in filenames + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            p = Path(dirpath) / name
            rel = str(rel_dir / name)
            if rel.split("/")[0] in BOOKKEEPING or name.startswith(".uwcalib-written"):
                continue
            try:
                files[rel] = ("link:" + os.readlink(p)) if p.is_symlink() else (sha(p) if p.is_file() else "special")
            except OSError as e:
                files[rel] = f"unreadable {e.errno}"
    return files


# ------------------------------------------------------------------------------------- fixtures

def uw(*argv):
    return [PY, "-m", "uwcalib.cli", *map(str, argv)]


def build_fixtures(fix: Path):
    if (fix / "DONE").exists():
        return
    fix.mkdir(parents=True, exist_ok=True)
    env = child_env({})
    for side in ("left", "right"):
        if not (fix / side).exists():
            shutil.copytree(LEFT_SET / side, fix / side)
            for p in (fix / side).iterdir():
                p.chmod(0o644)
            (fix / side).chmod(0o755)
    steps = [
        ["calibrate", "left", "--pattern", "9x6", "--square", "1", "--optimizer", "zhang", "-q", "--json", "calib.json"],
        ["calibrate", "left", "--pattern", "9x6", "--square", "1e6", "--optimizer", "zhang", "-q", "--force",
         "--output", "bad.yaml"],
        ["synth", "--out", "s6", "--views", "6", "--size", "640x480", "--holdout-views", "0", "-q"],
        ["synth", "--out", "ch", "--board", "charuco", "--views", "6", "--size", "640x480", "--holdout-views", "0", "-q"],
        ["synth", "--out", "fa", "--views", "6", "--size", "640x480", "--holdout-views", "0", "--fov", "60", "--seed", "1", "-q"],
        ["synth", "--out", "fb", "--views", "6", "--size", "640x480", "--holdout-views", "0", "--fov", "85", "--seed", "2", "-q"],
        ["rig", "left=left", "right=right", "--pattern", "9x6", "--square", "1", "--output", "rig.yaml", "--json", "rig.json", "-q"],
        ["synth", "--video", "vid.mp4", "--duration", "3", "--size", "320x240", "-q"],
        ["calibrate", "s6", "--pattern", "9x6", "--square", "30", "--optimizer", "zhang", "-q", "--output", "s6cal.yaml"],
        ["calibrate", "ch", "--board", "ch/board.yaml", "--optimizer", "zhang", "-q", "--output", "chcal.yaml"],
    ]
    for argv in steps:
        out = argv[argv.index("--out") + 1] if "--out" in argv else argv[argv.index("--output") + 1] if "--output" in argv else "calib.yaml"
        if argv[0] == "synth" and "--video" in argv:
            out = "vid.mp4"
        if (fix / out).exists():
            continue
        r = subprocess.run(uw(*argv), cwd=fix, env=env, capture_output=True, text=True)
        print("fixture:", " ".join(argv), "->", r.returncode, r.stdout.strip()[-200:], r.stderr.strip()[-300:], flush=True)
    # the mixed-camera folder: two synthetic cameras of one image size
    mixed = fix / "mixed"
    if not mixed.exists():
        mixed.mkdir()
        for src in ("fa", "fb"):
            for p in sorted((fix / src).glob("view*.png")):
                shutil.copy(p, mixed / f"{src}_{p.name}")
    (fix / "DONE").write_text("ok\n")


def child_env(extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("UWCALIB_DEBUG", None)
    env.update(extra)
    return env


# ----------------------------------------------------------------------------------------- run

PY_PRELUDE = """
import sys, math, json
import numpy as np
import uwcalib
from uwcalib import InputError
try:
{body}
except InputError as e:
    print("uwcalib: error:", e, file=sys.stderr)
    sys.exit(2)
"""


def group_rss(pgid):
    total = 0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid:
                total += int(fields[21]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, IndexError, ValueError):
            pass
    return total


def run_once(argv, cwd, env, timeout, kill=None):
    start = time.monotonic()
    with open(cwd.parent / (cwd.name + ".out"), "w+b") as out, open(cwd.parent / (cwd.name + ".err"), "w+b") as err:
        # a harness started in the background inherits SIGINT ignored; the child must see a real ^C
        p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=out, stderr=err, start_new_session=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        peak, status = 0, None
        killed_at = None
        while True:
            rc = p.poll()
            if rc is not None:
                status = rc
                break
            elapsed = time.monotonic() - start
            if kill and killed_at is None and elapsed >= kill[1]:
                killed_at = elapsed
                try:
                    os.killpg(p.pid, kill[0]) if kill[0] == signal.SIGKILL else p.send_signal(kill[0])
                except ProcessLookupError:
                    pass
            peak = max(peak, group_rss(p.pid))
            if elapsed > timeout or peak > MEMORY_LIMIT:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                status = "timeout" if elapsed > timeout else "memory"
                break
            time.sleep(0.05)
        try:
            os.killpg(p.pid, signal.SIGKILL)  # no orphan workers
        except ProcessLookupError:
            pass
        out.seek(0), err.seek(0)
        return dict(rc=status, stdout=out.read().decode(errors="replace"), stderr=err.read().decode(errors="replace"),
                    seconds=round(time.monotonic() - start, 2), peak_rss_mb=round(peak / 2**20), killed_at=killed_at)


def command_of(c: Case, scratch: Path):
    if c.py is not None:
        body = "\n".join("    " + line for line in c.py.strip().splitlines())
        return [PY, "-c", PY_PRELUDE.format(body=body)]
    return uw(*c.argv)


def prepare(c: Case, scratch: Path, fix: Path):
    scratch.mkdir(parents=True)
    for name in c.need:
        src = fix / name
        if src.is_dir():
            shutil.copytree(src, scratch / name)
        else:
            shutil.copy(src, scratch / name)
    if any(n in ("left", "s6", "ch", "mixed", "fa", "fb", "right") for n in c.need) and (fix / ".uwcalib-cache").exists():
        shutil.copytree(fix / ".uwcalib-cache", scratch / ".uwcalib-cache")
    if c.setup:
        c.setup(scratch)


def classify(c: Case, scratch: Path, before: dict, after: dict, r: dict, rerun: dict | None):
    found = []
    changed = [k for k, v in before.items() if after.get(k) != v and k not in c.may_change]
    if changed:
        found.append(("DATA LOSS", f"pre-existing files changed or removed: {changed[:6]}"))
    new = sorted(set(after) - set(before))
    final = rerun or r
    rc = r["rc"]
    if c.kill is None and rc not in (0,) and new:
        found.append(("HALF-WRITTEN", f"exit {rc} left new files: {new[:6]}"))
    for run, label in ((r, "run"), (rerun, "rerun")):
        if run is None:
            continue
        if run["rc"] == "timeout" and c.name.startswith("live "):
            found.append(("ACCEPTED", f"{label}: the live server was still serving after {run['seconds']} s (killed)"))
        elif run["rc"] in ("timeout", "memory"):
            found.append(("CRASH", f"{label}: {run['rc']} ({run['seconds']} s, {run['peak_rss_mb']} MB)"))
        elif "Traceback" in run["stderr"]:
            found.append(("CRASH", f"{label}: traceback: {last_line(run['stderr'])}"))
        elif run["rc"] == 1 or (isinstance(run["rc"], int) and run["rc"] < 0 and not (label == "run" and c.kill)):
            found.append(("CRASH", f"{label}: exit {run['rc']}: {last_line(run['stderr'])}"))
        elif run["rc"] not in (0, 2, 130) and not (label == "run" and c.kill):
            found.append(("CRASH", f"{label}: exit {run['rc']}: {last_line(run['stderr'])}"))
    text = final["stdout"] + final["stderr"]
    if c.expect == "wrong" and final["rc"] == 0 and "verdict: ok" in text:
        found.append(("SILENT GARBAGE", f"exit 0 and verdict ok on a case built to be wrong: {last_line(final['stdout'])}"))
    if c.check and final["rc"] == 0:
        msg = c.check(scratch, final)
        if msg:
            found.append(("SILENT GARBAGE", msg))
    if final["rc"] == 2:
        errors = [l for l in final["stderr"].splitlines() if "error" in l.lower()]
        if len(errors) != 1:
            found.append(("MESSAGE", f"exit 2 with {len(errors)} error lines: {final['stderr'].strip()[-300:]!r}"))
        # a rerun after a run the signal did not interrupt (it had finished) may refuse a full folder
        if c.expect == "ok" and not (c.kill and r["rc"] == 0):
            found.append(("MESSAGE", f"sound input refused: {last_line(final['stderr'])}"))
    if c.expect == "ok" and final["rc"] == 0 and c.kill is None and "verdict:" in text and "verdict: ok" not in text:
        found.append(("MESSAGE", f"sound input given a refusing verdict: {last_line(final['stdout'] + final['stderr'])}"))
    if c.expect == "refuse" and final["rc"] == 0 and not any(k == "SILENT GARBAGE" for k, _ in found):
        found.append(("ACCEPTED", f"exit 0: {last_line(final['stdout'] + final['stderr'])}"))
    return found


def last_line(text):
    lines = [l for l in text.strip().splitlines() if l.strip()]
    return lines[-1][:300] if lines else ""


def run_case(i, c: Case, root: Path, fix: Path):
    scratch = root / f"case{i:04d}"
    prepare(c, scratch, fix)
    before = snapshot(scratch)
    env = child_env(c.env)
    argv = command_of(c, scratch)
    r = run_once(argv, scratch, env, c.timeout, c.kill)
    rerun = None
    if c.kill:
        mid = snapshot(scratch)
        broken = [k for k, v in before.items() if mid.get(k) != v and k not in c.may_change]
        r["after_kill_changed"] = broken
        r["after_kill_check"] = c.check(scratch, r) if c.check else None
        rerun = run_once(argv, scratch, env, c.timeout)
    after = snapshot(scratch)
    found = classify(c, scratch, before, after, r, rerun)
    if c.kill and r.get("after_kill_changed"):
        found.append(("DATA LOSS", f"after the interruption: changed {r['after_kill_changed'][:6]}"))
    if c.kill and r.get("after_kill_check"):
        found.append(("DATA LOSS", f"after the interruption (before the rerun): {r['after_kill_check']}"))
    return dict(i=i, cat=c.cat, name=c.name, expect=c.expect,
                command=(" ".join(["uwcalib", *map(str, c.argv)]) if c.argv is not None else "python: " + c.py.strip()),
                rc=r["rc"], seconds=r["seconds"], peak_rss_mb=r["peak_rss_mb"], traceback="Traceback" in r["stderr"],
                stderr_tail=r["stderr"].strip()[-400:], stdout_tail=r["stdout"].strip()[-300:],
                rerun_rc=rerun["rc"] if rerun else None, killed_at=r.get("killed_at"),
                changed=[k for k, v in before.items() if after.get(k) != v],
                new=sorted(set(after) - set(before))[:20], defects=found)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fixtures", default=str(Path(tempfile.gettempdir()) / "uwcalib-audit-fixtures"))
    ap.add_argument("--report-dir", default=None)
    ap.add_argument("--only", default=None, help="run the cases whose category or name holds this text")
    ap.add_argument("--names", default=None, help="a file of case names, one per line: run only those (a rerun of the "
                    "flagged cases: the names of a results file's cases with defects)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch folders")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    fix = Path(args.fixtures)
    from audit_cases import define  # noqa: the case list, beside this file
    define(sys.modules[__name__], fix)
    cases = [c for c in CASES if not args.only or args.only in c.cat or args.only in c.name]
    if args.names:
        wanted = set(Path(args.names).read_text().splitlines())
        cases = [c for c in cases if c.name in wanted]
    if args.list:
        for i, c in enumerate(cases):
            print(i, c.cat, c.name, c.argv or c.py)
        print(len(cases), "cases")
        return
    build_fixtures(fix)
    report = Path(args.report_dir or tempfile.mkdtemp(prefix="uwcalib-audit-report."))
    report.mkdir(parents=True, exist_ok=True)
    root = Path(tempfile.mkdtemp(prefix="uwcalib-audit."))
    results = []
    with open(report / "audit_results.jsonl", "w") as log:
        for i, c in enumerate(cases):
            res = run_case(i, c, root, fix)
            results.append(res)
            log.write(json.dumps(res) + "\n")
            log.flush()
            flag = "; ".join(f"{k}: {v}" for k, v in res["defects"]) or "pass"
            print(f"[{i:3d}/{len(cases)}] {c.cat:<12} {c.name:<48} rc={res['rc']!s:<4} {res['seconds']:6.1f}s {flag[:240]}", flush=True)
            if not args.keep:
                shutil.rmtree(root / f"case{i:04d}", ignore_errors=True)
    summarise(results, report)
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    print("results:", report / "audit_results.jsonl")


def summarise(results, report):
    cats = {}
    for r in results:
        s = cats.setdefault(r["cat"], [0, 0])
        s[0] += 1
        s[1] += not r["defects"]
    lines = [f"{len(results)} cases, {sum(not r['defects'] for r in results)} passed", "", "| category | cases | passed |", "|---|---|---|"]
    lines += [f"| {k} | {v[0]} | {v[1]} |" for k, v in cats.items()]
    lines += ["", "Defects:"]
    for r in results:
        for kind, text in r["defects"]:
            lines.append(f"- {kind} [{r['cat']}/{r['name']}] `{r['command']}`: {text}")
    (report / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:len(cats) + 5]))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
