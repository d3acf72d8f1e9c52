"""Ranging + estimation + mapping time of a scan file, against a reference tree in the same run.

    python benchmarks/bench_mapping.py SCANS.h5 [--reference SRC] [--repeat N] [--scenario NAME]

Times ``gwmap.pipeline.map_scans`` on SCANS.h5 (after one warm-up call that compiles
the kernels) with this checkout, and, with ``--reference SRC`` (the ``src`` folder of
another checkout, e.g. ``git worktree add /tmp/old REV``), with that tree in a
subprocess, alternating. Prints JSON: min and median seconds of each, and the ratio
of the medians (reference / this). Never part of the test run.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

CHILD = """
import sys, time, json
from gwmap.pipeline import map_scans
from gwmap.scans import read_scans
from gwmap.scenario import resolve_scenario
scans = read_scans(sys.argv[1]); sc = resolve_scenario(sys.argv[2]) if sys.argv[2] != "-" else None
map_scans(scans, sc)
t = time.perf_counter(); map_scans(scans, sc); print(json.dumps(time.perf_counter() - t))
"""


def _once(src, scans, scenario):
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, "-c", CHILD, scans, scenario], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scans")
    ap.add_argument("--reference")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="paper", help="built-in scenario name for the mapping settings, or -")
    a = ap.parse_args(argv)
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    times = {"this": [], "reference": []}
    for _ in range(a.repeat):
        times["this"].append(_once(here, a.scans, a.scenario))
        if a.reference:
            times["reference"].append(_once(a.reference, a.scans, a.scenario))
    out = {k: {"min_s": min(v), "median_s": statistics.median(v), "runs": len(v)} for k, v in times.items() if v}
    if a.reference:
        out["ratio_reference_over_this"] = out["reference"]["median_s"] / out["this"]["median_s"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
