"""Throughput of the full-wave acquisition for workers x threads (issue 6).

Prints one JSON object with scans/s of the built-in ``paper`` scenario (a subset
of its frames) for 1 worker x 1 thread (the reference, same process), 1 worker
x 2 threads, and 2 worker processes x 1 thread, and each ratio to the
reference. With 2 threads one process runs two frames at once, one thread each
(the full-wave time loop releases the GIL); with 2 processes each runs one.
Processes include their start-up (spawn, import, model transfer) in the timing.
Run it on an otherwise idle machine.

    python benchmarks/bench_executors.py [--frames 24]
    python benchmarks/bench_executors.py --full   # the whole `gwmap simulate paper`, each layout

``--full`` times the complete acquisition of all 576 scans (model set-up with its
reference shots, workers' start-up, writing scans.h5) into a temporary folder for
each layout: about 10 minutes on 2 cores.
"""

import argparse
import json
import os
from pathlib import Path
import tempfile
import time

from gwmap.scenario import resolve_scenario
from gwmap.simulate.acquire import acquire, build_model
from gwmap.simulate.executors import ProcessExecutor, SerialExecutor, make_executor


def rate(executor, model, frames):
    t = time.perf_counter()
    n = sum(1 for _ in executor.map_frames(model, frames))
    return n / (time.perf_counter() - t)


def _layout(ex):
    return f"{ex.workers} worker(s) x {ex.threads} thread(s)"


def full_rate(executor, scenario):
    """scans/s of the whole acquisition (as `gwmap simulate`), set-up included."""
    with tempfile.TemporaryDirectory() as d:
        acq = acquire(scenario, Path(d) / "scans.h5", executor=executor)
    return acq.n_done / acq.wall_time


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--full", action="store_true", help="time the whole paper acquisition per layout")
    args = ap.parse_args()
    if args.full:
        sc = resolve_scenario("paper")
        rates = {name: full_rate(ex, sc) for name, ex in
                 (("1x1", SerialExecutor(1)), ("1x2_threads", SerialExecutor(2)), ("2x1_processes", ProcessExecutor(2, 1)))}  # fmt: skip
        print(json.dumps({
            "scans": 576,
            "cores": os.cpu_count(),
            **{f"scans_per_s_{k}": v for k, v in rates.items()},
            **{f"wall_s_{k}": 576 / v for k, v in rates.items()},
            "ratio_1x2_over_1x1": rates["1x2_threads"] / rates["1x1"],
            "ratio_2x1_over_1x1": rates["2x1_processes"] / rates["1x1"],
            "default": _layout(make_executor(model="fdtd")),
        }, indent=1))  # fmt: skip
        return
    model = build_model(resolve_scenario("paper"))
    frames = list(range(args.frames))
    model.frame(0)  # compile outside the timing
    base = rate(SerialExecutor(1), model, frames)
    threads2 = rate(SerialExecutor(2), model, frames)
    procs2 = rate(ProcessExecutor(2, 1), model, frames)
    print(json.dumps({
        "frames": args.frames,
        "cores": os.cpu_count(),
        "scans_per_s_1x1": base,
        "scans_per_s_1x2_threads": threads2,
        "scans_per_s_2x1_processes": procs2,
        "ratio_1x2_over_1x1": threads2 / base,
        "ratio_2x1_over_1x1": procs2 / base,
        "default": _layout(make_executor(model="fdtd")),
        "paper_576_scans_estimate_s": 576 / max(threads2, procs2),
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
