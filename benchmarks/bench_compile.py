"""What a first run compiles, and for how long: everyday commands run with an empty numba cache,
each kernel's compilation timed (numba's compile events), beside the command's wall time.

    .venv/bin/python benchmarks/bench_compile.py            # the Quickstart, kb4 and ds on fisheye1
    .venv/bin/python benchmarks/bench_compile.py --all      # ... and a flat port, a dome port

Each command runs in its own interpreter with a new, empty ``NUMBA_CACHE_DIR``, then once more on
that cache (warm: nothing compiled). The machine's load is printed with the figures (it is shared:
read them as upper bounds). This is what a new user waits for on the first run of each command
(issue 21); the per-kernel lines show where that wait goes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from _common import DATA, LEFT, REPO

FISHEYE1 = DATA / "urban-ocamcalib-fisheye-6x8" / "fisheye1"
DOME = DATA / "sixer51-underwater-dome-8x6"

#: runs ``uwcalib.cli.main(argv)`` under a listener of numba's top-level compilations
_PROBE = r"""
import json, sys, time
from numba.core import event
stack, log = [], []
class Listener(event.Listener):
    def on_start(self, ev):
        stack.append((time.perf_counter(), ev.data["dispatcher"].py_func.__qualname__))
    def on_end(self, ev):
        t0, name = stack.pop()
        if not stack:
            log.append((name, time.perf_counter() - t0))
event.register("numba:compile", Listener())
from uwcalib.cli import main
t0 = time.perf_counter()
code = main(json.loads(sys.argv[1]))
print("BENCH " + json.dumps({"code": code, "seconds": time.perf_counter() - t0, "compiles": log}), file=sys.stderr)
"""


def run(argv: list[str], cache: str, cwd: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    proc = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv)], env=env, cwd=cwd,
                          capture_output=True, text=True)
    line = next((l for l in proc.stderr.splitlines() if l.startswith("BENCH ")), None)
    if line is None:
        raise SystemExit(f"{' '.join(argv)} failed:\n{proc.stderr[-2000:]}")
    return json.loads(line[6:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="also the flat and dome ports")
    args = parser.parse_args()
    commands = [
        ("Quickstart (opencv5, left)", ["calibrate", str(LEFT), "--pattern", "9x6", "--square", "1", "-q", "--no-cache"]),
        ("kb4, fisheye1", ["calibrate", str(FISHEYE1), "--pattern", "6x8", "--square", "32.5", "--model", "kb4", "-q",
                           "--no-cache"]),
        ("ds, fisheye1", ["calibrate", str(FISHEYE1), "--pattern", "6x8", "--square", "32.5", "--model", "ds", "-q",
                          "--no-cache"]),
    ]
    if args.all:
        commands += [
            ("dome port, sixer51 air+water", ["calibrate", str(DOME / "underwater"), "--air", str(DOME / "air"),
                                              "--pattern", "8x6", "--square", "30", "--housing", "dome",
                                              "--dome-radii", "43.552,47.302", "-q", "--no-cache", "--force"]),
        ]
    print(f"# load average {os.getloadavg()[0]:.1f} (2 cores); uwcalib at {REPO}")
    for label, argv in commands:
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as cwd:
            argv = [*argv, "--output", os.path.join(cwd, "c.yaml")]
            fresh = run(argv, cache, cwd)
            warm = run([*argv[:-1], os.path.join(cwd, "c2.yaml")], cache, cwd)
        compiled = sum(s for _, s in fresh["compiles"])
        print(f"{label}: fresh {fresh['seconds']:.1f} s ({len(fresh['compiles'])} kernels compiled in {compiled:.1f} s), "
              f"warm {warm['seconds']:.1f} s ({len(warm['compiles'])} compiled); exit {fresh['code']}")
        for name, seconds in sorted(fresh["compiles"], key=lambda c: -c[1]):
            print(f"    {seconds:6.1f} s  {name}")


if __name__ == "__main__":
    main()
