"""Throughput of the full-wave acquisition for workers x threads (issue 6).

Prints one JSON object with scans/s of the built-in ``paper`` scenario (a subset
of its frames) for 1 worker x 1 thread (the reference, same process), 1 worker
x 2 numba threads, and 2 worker processes x 1 thread, and each ratio to the
reference. The full-wave time loop is single-threaded by design (see
gwmap.simulate.fdtd_kernel), so extra numba threads only reach NumPy/FFT work.

    python benchmarks/bench_executors.py [--frames 24]
"""

import argparse
import json
import os
import time

import numba

from gwmap.scenario import resolve_scenario
from gwmap.simulate.acquire import build_model
from gwmap.simulate.executors import ProcessExecutor, SerialExecutor


def rate(executor, model, frames):
    t = time.perf_counter()
    n = sum(1 for _ in executor.map_frames(model, frames))
    return n / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    args = ap.parse_args()
    model = build_model(resolve_scenario("paper"))
    frames = list(range(args.frames))
    model.frame(0)  # compile outside the timing
    numba.set_num_threads(1)
    base = rate(SerialExecutor(), model, frames)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    threads2 = rate(SerialExecutor(), model, frames)
    numba.set_num_threads(1)
    procs2 = rate(ProcessExecutor(2), model, frames)
    print(json.dumps({
        "frames": args.frames,
        "cores": os.cpu_count(),
        "scans_per_s_1x1": base,
        "scans_per_s_1x2_threads": threads2,
        "scans_per_s_2x1_processes": procs2,
        "ratio_1x2_over_1x1": threads2 / base,
        "ratio_2x1_over_1x1": procs2 / base,
        "default": "processes (one per core)",
        "paper_576_scans_estimate_s": 576 / max(threads2, procs2),
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
