"""The built-in `deck` (4 m x 3 m, four cut-outs, 6,138 scans) at the scale of issue 15.

    python benchmarks/bench_deck.py [--fdtd-frames 2] [--dask-frames 4] [--no-dask] [--no-ray]

Measures, in one run on this machine:

* the ray model: the whole survey's simulation (scans/s) and its mapping (time and the
  peak of traced memory, numpy's allocations included);
* the full-wave model: set-up, time per scan and memory of ``--fdtd-frames`` frames
  (windowed), and the whole survey's time extrapolated from them per core;
* Dask: ``--dask-frames`` full-wave frames on a ``LocalCluster`` of 1 and of 2 worker
  processes (one thread each), scans/s and their ratio, and the model for N workers
  t(N) = t_setup + n t_scan / N (the set-up runs once, where the model is built).

Prints one JSON object. Never part of the test run.
"""

import argparse
import json
import tempfile
import time
import tracemalloc


def _ray(sc, work):
    from gwmap.pipeline import map_scans
    from gwmap.scans import read_scans
    from gwmap.simulate.acquire import acquire

    ray = sc.with_model("ray")
    t = time.perf_counter()
    acquire(ray, f"{work}/ray.h5")
    t_sim = time.perf_counter() - t
    scans = read_scans(f"{work}/ray.h5")
    map_scans(scans.frames(slice(0, 30)), ray)  # compile outside the timing
    tracemalloc.start()
    t = time.perf_counter()
    res = map_scans(scans, ray)
    t_map = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    cells = int(res.occupancy.log_odds.size)
    return {"frames": scans.n_frames, "simulate_s": round(t_sim, 2), "scans_per_s": round(scans.n_frames / t_sim, 1),
            "map_s": round(t_map, 2), "map_peak_traced_mb": round(peak / 2**20, 1), "map_cells": cells,
            "map_bytes_per_cell": round(peak / cells, 1)}  # fmt: skip


def _fdtd(sc, n_frames):
    from gwmap.simulate.acquire import build_model

    tracemalloc.start()
    t = time.perf_counter()
    model = build_model(sc, threads=2)
    t_setup = time.perf_counter() - t
    step = max(1, model.n_frames // max(1, n_frames))
    ks = list(range(0, model.n_frames, step))[:n_frames]
    model.frame(ks[0])  # compile
    t = time.perf_counter()
    for k in ks:
        model.frame(k)
    t_scan = (time.perf_counter() - t) / len(ks)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return model, {"setup_s": round(t_setup, 1), "time_per_scan_s": round(t_scan, 2), "frames_timed": len(ks),
                   "peak_traced_mb": round(peak / 2**20, 1), "windowed": model.windows is not None,
                   "survey_frames": model.n_frames,
                   "survey_hours_one_core": round(model.n_frames * t_scan / 3600, 1)}  # fmt: skip


def _dask(model, n_frames):
    from distributed import LocalCluster

    from gwmap.simulate.executors import DaskExecutor

    ks = list(range(0, model.n_frames, max(1, model.n_frames // n_frames)))[:n_frames]
    out = {}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
            ex = DaskExecutor(cl.scheduler_address)
            try:
                list(ex.map_frames(model, ks[:workers]))  # ship the model, compile on every worker
                t = time.perf_counter()
                list(ex.map_frames(model, ks))
                out[workers] = len(ks) / (time.perf_counter() - t)
            finally:
                ex.close()
    return {"frames": len(ks), "scans_per_s_1_worker": round(out[1], 3), "scans_per_s_2_workers": round(out[2], 3),
            "ratio_2_over_1": round(out[2] / out[1], 2)}  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fdtd-frames", type=int, default=2)
    ap.add_argument("--dask-frames", type=int, default=4)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--no-ray", action="store_true")
    a = ap.parse_args(argv)
    from gwmap.scenario import resolve_scenario

    sc = resolve_scenario("deck")
    out = {"scenario": "deck", "frames": len(sc.frames())}
    with tempfile.TemporaryDirectory() as work:
        if not a.no_ray:
            out["ray"] = _ray(sc, work)
        model, out["fdtd"] = _fdtd(sc, a.fdtd_frames)
        if not a.no_dask:
            out["dask_fdtd"] = _dask(model, a.dask_frames)
            t1 = out["fdtd"]["time_per_scan_s"]
            out["dask_model"] = (f"t(N) = {out['fdtd']['setup_s']} s + {out['frames']} x {t1} s / N: "
                                 f"N=2 {(out['fdtd']['setup_s'] + out['frames'] * t1 / 2) / 3600:.1f} h, "
                                 f"N=16 {(out['fdtd']['setup_s'] + out['frames'] * t1 / 16) / 3600:.1f} h")  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
