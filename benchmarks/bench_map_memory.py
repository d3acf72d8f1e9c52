"""Peak memory and time per scan of ``build_map`` against the map's size (issue #15, item 3).

    python benchmarks/bench_map_memory.py [--frames-step-mm 10] [--rows 10] [--tile 256]
                                          [--sizes 4 10] [--untiled 4] [--max-range 0.6] [--repeat 3]

A synthetic survey fed to ``build_map`` directly (no simulation, no ranging): a
lawnmower of ``--rows`` rows over a 2 m x 2 m plate, a scan every ``--frames-step-mm``,
the wave axis turned 0 / 60 / 120 deg from scan to scan. Each side sees the plate's
edge where it lies within ``--max-range``, a reflector at a random range short of it
and that reflector's double-bounce multiple (three echoes per side mapped:
``max_echoes`` 3; no delays, so ``delay`` maps as ``tangent``; default settings
otherwise: 2 mm cells, 24 orientation bins, one occlusion pass).

The same frames are mapped on square grids of ``--sizes`` metres a side (the plate in
one corner): 10 m at 2 mm is 25 M cells. Each case runs in a fresh subprocess: a
warm-up on a small grid (compiling or loading the kernels), ``--repeat`` timed calls
(the best is kept), then one
call under ``tracemalloc`` (numpy's allocations; the few small arrays numba allocates
inside the kernels are not traced) and the process's peak resident size over its
size before the calls. ``--untiled`` sizes are also mapped with ``tile=None`` (the
whole-grid path the tiles replace; 24 bins x 2 x 8 B per cell and more, so only small
sizes fit).

Prints JSON: {frames, cells_per_size, cases: [{size_m, cells, tile, map_s, s_per_scan,
tracemalloc_peak_bytes, bytes_per_cell, rss_peak_delta_bytes}], time_ratio (per scan,
largest over smallest tiled size), peak_ratio}. Never part of the test run.
"""

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np

PLATE = 2.0  # m, the square plate the survey covers
OFFSET = 0.5  # m, the plate's corner from the grid's origin


def survey(step, rows, max_range, seed=0):
    """(echoes, positions (n, 2) [m], poses (n, 3), angles (n,) [rad]) of the lawnmower."""
    from gwmap.ranging import Echoes

    xs = np.arange(0.2, PLATE - 0.2 + 1e-9, step)
    pos, heading = [], []
    for r, y in enumerate(np.linspace(0.2, PLATE - 0.2, rows)):
        row = xs if r % 2 == 0 else xs[::-1]
        pos += [(x, y) for x in row]
        heading += [0.0 if r % 2 == 0 else math.pi] * len(row)
    pos = np.asarray(pos) + OFFSET
    n = len(pos)
    angles = np.radians([0.0, 60.0, 120.0])[np.arange(n) % 3]
    poses = np.column_stack([pos, heading])
    rnd = np.random.default_rng(seed)
    frame, side, rng = [], [], []
    for f in range(n):
        for sd in range(2):
            phi = angles[f] + (math.pi if sd == 0 else 0.0)
            edge = _edge_range(pos[f] - OFFSET, phi)
            near = rnd.uniform(0.08, 0.9) * min(edge, max_range)
            for r in sorted({near, 2 * near, edge}):
                if r < max_range:
                    frame.append(f)
                    side.append(sd)
                    rng.append(r)
    k = len(frame)
    order = np.zeros(k, np.int64)
    for i in range(1, k):
        order[i] = order[i - 1] + 1 if (frame[i], side[i]) == (frame[i - 1], side[i - 1]) else 0
    echoes = Echoes(frame=np.asarray(frame), side=np.asarray(side, np.int8), range=np.asarray(rng),
                    amplitude=np.full(k, 0.3), order=order, n_frames=n)  # fmt: skip
    return echoes, pos, poses, angles


def _edge_range(p, phi):
    """Distance [m] from p inside the plate to its edge along direction phi."""
    c, s = math.cos(phi), math.sin(phi)
    ts = [t for t in ((PLATE - p[0]) / c if c > 1e-12 else math.inf, -p[0] / c if c < -1e-12 else math.inf,
                      (PLATE - p[1]) / s if s > 1e-12 else math.inf, -p[1] / s if s < -1e-12 else math.inf)]  # fmt: skip
    return min(ts)


def _setup(a):
    from gwmap.estimation import estimates_from_echoes
    from gwmap.physics import PPMEmat, wavenumber
    from gwmap.settings import MappingConfig

    k = wavenumber("SH1", 227e3, 0.01, 3200.0)
    emat = PPMEmat(6, 2 * math.pi / k, 0.02, 0.04)

    def directivity(x):
        return emat.directivity(x, k)

    cfg = MappingConfig(max_echoes=3)
    echoes, pos, poses, angles = survey(a.frames_step_mm * 1e-3, a.rows, a.max_range)
    track = SimpleNamespace(poses=poses, probe_positions=pos, probe_angles=angles,
                            header=SimpleNamespace(receiver_offset=emat.receiver_offset))  # fmt: skip
    est = estimates_from_echoes(echoes, np.full(len(echoes), np.nan), track, directivity, cfg)
    return est, pos, angles, directivity, cfg


def _rss():
    """Resident size [B] now."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def run_case(a):
    """One case in this process: {size_m, cells, tile, map_s, s_per_scan, tracemalloc_peak_bytes, ...}."""
    from gwmap.geometry import GridSpec
    from gwmap.mapping.sensor_model import build_map

    est, pos, angles, directivity, cfg = _setup(a)
    tile = a.tile or None
    small = GridSpec((0.0, 0.0), cfg.resolution, (300, 300))
    build_map(est, pos, angles, directivity, cfg, a.max_range, grid=small, tile=tile)  # compile / load the kernels
    n = int(round(a.case / cfg.resolution))
    grid = GridSpec((0.0, 0.0), cfg.resolution, (n, n))
    before = _rss()
    dt = math.inf
    for _ in range(a.repeat):  # best of: the machine's other load moves single runs
        t = time.perf_counter()
        occ = build_map(est, pos, angles, directivity, cfg, a.max_range, grid=grid, tile=tile)
        dt = min(dt, time.perf_counter() - t)
        del occ
    tracemalloc.start()
    occ = build_map(est, pos, angles, directivity, cfg, a.max_range, grid=grid, tile=tile)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss_peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    cells = n * n
    return {"size_m": a.case, "cells": cells, "tile": tile, "frames": len(pos), "map_s": dt, "s_per_scan": dt / len(pos),
            "tracemalloc_peak_bytes": peak, "bytes_per_cell": peak / cells, "rss_peak_delta_bytes": rss_peak - before,
            "occupied_cells": int(np.count_nonzero(occ.log_odds > 0))}  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames-step-mm", type=float, default=10.0)
    ap.add_argument("--rows", type=int, default=10)
    ap.add_argument("--max-range", type=float, default=0.6)
    ap.add_argument("--tile", type=int, default=256, help="cells a side (0: the untiled path)")
    ap.add_argument("--sizes", type=float, nargs="+", default=[4.0, 10.0], help="map side [m]")
    ap.add_argument("--untiled", type=float, nargs="*", default=[4.0], help="sizes also mapped untiled")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls per case (best of)")
    ap.add_argument("--case", type=float, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.case is not None:
        print(json.dumps(run_case(a)))
        return 0
    common = ["--frames-step-mm", str(a.frames_step_mm), "--rows", str(a.rows), "--max-range", str(a.max_range),
              "--repeat", str(a.repeat)]
    jobs = [(s, a.tile) for s in a.sizes] + [(s, 0) for s in a.untiled]
    cases = []
    for size, tile in jobs:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--case", str(size), "--tile", str(tile)] + common
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode:
            cases.append({"size_m": size, "tile": tile or None, "error": out.stderr.strip().splitlines()[-1:]})
            continue
        cases.append(json.loads(out.stdout))
    tiled = [c for c in cases if c.get("tile") and "error" not in c]
    res = {"cases": cases}
    if len(tiled) >= 2:
        lo, hi = min(tiled, key=lambda c: c["cells"]), max(tiled, key=lambda c: c["cells"])
        res["time_ratio"] = hi["s_per_scan"] / lo["s_per_scan"]
        res["peak_bytes_per_cell_largest"] = hi["bytes_per_cell"]
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
