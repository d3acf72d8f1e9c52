"""Cost per full-wave scan against the plate's size: per-frame windows vs the whole plate (issue 15).

The same frames (the same EMAT at the same points, the same fixed window, a hole
beside the path and no other boundary within reach) on a 2 m and a 4 m square
plate, each with the frames on their windows (``FdtdModel(window=None)``: the
default) and on the whole plate (``window=False``). One frame at a time, one thread.

* Time per scan of the windows (the window's cut and coefficients included): both
  plates' models in one process, their frames interleaved for ``--rounds`` rounds,
  the fastest of each frame kept and the median over frames reported, so a
  neighbour on the machine disturbs the ratio less. The two plates' traces are the
  same frames (``max_trace_difference``, relative to the peak: same lattice, same
  time step, so round-off only).
* Peak memory, each configuration in a fresh process: growth of the peak RSS (Linux
  VmHWM, reset through /proc/self/clear_refs before each phase; ru_maxrss elsewhere,
  set-up and frames then not separated) above the RSS after imports and a warm-up
  shot, for the model's set-up and for its frames; and tracemalloc's peak of the
  Python/NumPy allocations in each phase. The whole-plate processes also give the
  whole plate's time per scan (one pass).

Prints one JSON object whose ``ratios`` hold the issue's targets: time per scan
4 m / 2 m <= 1.2 and peak memory 4 m / 2 m <= 1.2 (windowed). About 4 minutes on
2 cores (the whole 4 m plate is most of it).

    python benchmarks/bench_window.py [--frames 2] [--rounds 2] [--duration-us 300]
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np


#: cell [mm]: the default (lambda / 13 = 1.5287 mm) rounded to 2 m / 1309, so that the 2 m and
#: the 4 m plates get the same lattice (a whole number of cells across both, grids centred
#: on the plates: cell faces at the same points) and their windows the same cells
CELL_MM = 2000.0 / 1309


def scenario(size_m, duration_us):
    """A square plate of ``size_m`` with a 100 mm hole beside a short path at (1.0, 1.0) m."""
    from gwmap.scenario import parse_scenario

    mm = size_m * 1e3
    data = {
        "name": f"window-bench-{size_m:g}m",
        "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [mm, 0], [mm, mm], [0, mm]],
                  "holes_mm": [[[1150, 950], [1250, 950], [1250, 1050], [1150, 1050]]]},
        "transducer": {"frequency_khz": 227, "directions_deg": [0, 90]},
        "robot": {"path_mm": [[1000, 1000], [1000, 1100]], "step_mm": 50, "heading": 0},
        "simulation": {"model": "fdtd", "duration_us": duration_us, "cell_mm": CELL_MM},
    }  # fmt: skip
    return parse_scenario(json.dumps(data))


def _status_kb(key):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak() -> bool:
    """Reset the peak RSS (VmHWM) to the current RSS (Linux >= 4.0)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _peak_kb():
    hwm = _status_kb("VmHWM")
    return hwm if hwm is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _warm_up():
    """One tiny shot, so the kernel's compilation (or cache load) is not in any phase."""
    from gwmap.geometry import Plate
    from gwmap.physics import MILD_STEEL, PPMEmat
    from gwmap.simulate.fdtd import build_grid, simulate_emat

    sq = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    g = build_grid(Plate(sq, 0.01), MILD_STEEL, 1, 0.002)
    simulate_emat(g, PPMEmat(6, 0.02, 0.02, 0.04), (0.0, 0.0), 0.0, np.zeros(20))


def child(size_m, window, n_frames, duration_us):
    """One configuration in this process; returns its measurements."""
    from gwmap.simulate.fdtd_model import FdtdModel

    sc = scenario(size_m, duration_us)
    _warm_up()
    base_kb = _status_kb("VmRSS") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    split = _reset_peak()
    tracemalloc.start()
    t = time.perf_counter()
    model = FdtdModel(sc, window=None if window else False)
    t_setup = time.perf_counter() - t
    setup_traced = tracemalloc.get_traced_memory()[1]
    setup_kb = _peak_kb()
    split = _reset_peak() and split
    tracemalloc.reset_peak()
    times, cells = [], []
    for k in range(min(n_frames, model.n_frames)):
        t = time.perf_counter()
        model.frame(k)
        times.append(time.perf_counter() - t)
        cells.append(int(np.prod(model.frame_grid(k).grid.shape)))
    frames_traced = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    frames_kb = _peak_kb()
    return {
        "plate_m": size_m, "windowed": model.windows is not None, "frames": len(times),
        "time_per_scan_s": float(np.median(times)), "times_s": times, "setup_s": t_setup,
        "cells_per_scan": int(np.median(cells)), "lattice_cells": int(np.prod(model.lattice.shape)),
        "steps": int(len(model._source)), "dt_s": model.dt,
        "rss_growth_setup_mb": (setup_kb - base_kb) / 1024, "rss_growth_frames_mb": (frames_kb - base_kb) / 1024,
        "rss_phases_split": bool(split), "traced_peak_setup_mb": setup_traced / 2**20,
        "traced_peak_frames_mb": frames_traced / 2**20,
    }  # fmt: skip


def timing(n_frames, rounds, duration_us):
    """Windowed time per scan of both plates, interleaved in this process."""
    from gwmap.simulate.fdtd_model import FdtdModel

    _warm_up()
    models = {size: FdtdModel(scenario(size, duration_us)) for size in (2.0, 4.0)}
    best = {size: [float("inf")] * n_frames for size in models}
    traces = {}
    for _ in range(rounds):
        for k in range(n_frames):
            for size, model in models.items():
                t = time.perf_counter()
                traces[size, k] = model.frame(k)
                best[size][k] = min(best[size][k], time.perf_counter() - t)
    diff = max(float(np.max(np.abs(traces[2.0, k] - traces[4.0, k])) / np.max(np.abs(traces[2.0, k])))
               for k in range(n_frames))  # fmt: skip
    return {
        "time_per_scan_s": {f"{size:g}m": float(np.median(b)) for size, b in best.items()},
        "fastest_per_frame_s": {f"{size:g}m": b for size, b in best.items()},
        "max_trace_difference": diff,
        "same_time_step": models[2.0].dt == models[4.0].dt,
    }


def run_child(task):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, __file__, "--child", json.dumps(task)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2, help="frames per configuration (the same ones for all)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds of the windowed timing")
    ap.add_argument("--duration-us", type=float, default=300.0)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        task = json.loads(args.child)
        print(json.dumps(timing(*task[1:]) if task[0] == "timing" else child(*task[1:])))
        return
    speed = run_child(["timing", args.frames, args.rounds, args.duration_us])
    runs = {f"{'window' if w else 'whole'}_{size:g}m": run_child(["memory", size, w, args.frames, args.duration_us])
            for w in (True, False) for size in (2.0, 4.0)}  # fmt: skip
    w2, w4, p2, p4 = (runs[k] for k in ("window_2m", "window_4m", "whole_2m", "whole_4m"))
    t2, t4 = speed["time_per_scan_s"]["2m"], speed["time_per_scan_s"]["4m"]

    def peak(r):
        return max(r["rss_growth_setup_mb"], r["rss_growth_frames_mb"])

    def traced(r):
        return max(r["traced_peak_setup_mb"], r["traced_peak_frames_mb"])

    print(json.dumps({
        "duration_us": args.duration_us, "frames": args.frames, "rounds": args.rounds, "cores": os.cpu_count(),
        "window_timing": speed, "runs": runs,
        "ratios": {
            "window_time_per_scan_4m_over_2m": t4 / t2,
            "window_peak_rss_growth_4m_over_2m": peak(w4) / peak(w2),
            "window_traced_peak_4m_over_2m": traced(w4) / traced(w2),
            "window_setup_time_4m_over_2m": w4["setup_s"] / w2["setup_s"],
            "whole_time_per_scan_4m_over_2m": p4["time_per_scan_s"] / p2["time_per_scan_s"],
            "whole_peak_rss_growth_4m_over_2m": peak(p4) / peak(p2),
            "whole_over_window_time_per_scan_2m": p2["time_per_scan_s"] / t2,
            "whole_over_window_time_per_scan_4m": p4["time_per_scan_s"] / t4,
        },
        "targets": {"window_time_per_scan_4m_over_2m": 1.2, "window_peak_rss_growth_4m_over_2m": 1.2},
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
