"""Mapping time of a large ray survey against the time the ray model takes to simulate it (issue #14).

    python benchmarks/bench_map_scale.py [SCANS.h5] [--step-mm 2.3] [--directions 24] [--reference SRC]
                                         [--repeat N] [--no-simulate]

Without SCANS.h5 the survey is generated here into a temporary folder: the built-in
``paper`` plate with the EMAT turned every 360 / ``--directions`` deg and a scan every
``--step-mm`` along the path (24 directions and 2.3 mm give ~10,000 frames), ray
model. With SCANS.h5 its stored scenario is simulated again into a temporary folder to
time it (``--no-simulate``: not at all; ratio is then null).

``gwmap.pipeline.map_scans`` is timed in this process, as the simulation is, after one
warm-up call on the first 100 frames (which loads or compiles the kernels: ``warmup_s``),
best of ``--repeat`` calls; ``read_s`` is the time ``read_scans`` takes. The stages are
the wall time inside ``_echoes_and_delays`` (ranging, echo picking, delays, side
separation), ``estimates_from_echoes`` (bearing windows, on-axis estimate),
``build_map`` and, inside it, the free-space and arc passes (``gwmap.mapping.tiles._free`` /
``_arcs`` summed over the tiles; ``free_evidence`` / ``arc_evidence`` in a tree from before
the tiles). With ``--reference
SRC`` (the ``src`` folder of another tree, e.g. a copy taken before a change) the same
mapping is timed with that tree in a subprocess between two timings of this one, and
``speedup`` is the reference's map_s over this tree's.

Prints JSON: {frames, simulate_s, read_s, map_s, warmup_s, ratio (map over simulation),
ratio_read_and_map, stages: {...}, and the
same as process CPU time (``*_cpu_s``, ``ratio_cpu``, ``stages_cpu``), [reference:
{...}, speedup, speedup_cpu]}. Never part of the test run; the machine's other load
moves the wall times (the CPU times far less), so compare runs made back to back.
"""

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def survey_scenario(step_mm=2.3, directions=24):
    """The built-in ``paper`` scenario as a dense ray survey."""
    import yaml

    from gwmap.scenario import builtin_scenarios, parse_scenario

    d = yaml.safe_load(Path(builtin_scenarios()["paper"]).read_text())
    d["transducer"]["directions_deg"] = [i * 360.0 / directions for i in range(directions)]
    d["robot"]["step_mm"] = step_mm
    d["simulation"]["model"] = "ray"
    return parse_scenario(yaml.safe_dump(d))


def simulate(scenario, path):
    """Wall and CPU time [s] of the ray simulation of every frame into ``path``."""
    from gwmap.simulate.acquire import acquire

    t, c = time.perf_counter(), time.process_time()
    acquire(scenario, path)
    return time.perf_counter() - t, time.process_time() - c


STAGES = (("echoes", "gwmap.estimation", "_echoes_and_delays"), ("estimates", "gwmap.estimation", "estimates_from_echoes"),
          ("map", "gwmap.pipeline", "build_map"), ("free_space", "gwmap.mapping.tiles", "_free"),
          ("arcs", "gwmap.mapping.tiles", "_arcs"),
          # a tree from before the tiles (--reference): the same stages, untiled
          ("free_space", "gwmap.mapping.sensor_model", "free_evidence"),
          ("arcs", "gwmap.mapping.sensor_model", "arc_evidence"))  # fmt: skip


def _instrument(clock):
    """Wrap the stage functions so that their wall time adds up in ``clock``."""
    import importlib

    for name, module, attr in STAGES:
        try:
            mod = importlib.import_module(module)
        except ImportError:  # an older tree without that module
            continue
        fn = getattr(mod, attr, None)
        if fn is None:
            continue
        fn = getattr(fn, "__wrapped__", fn)  # timed before: wrap the original again

        def timed(*a, _fn=fn, _name=name, **k):
            t, c = time.perf_counter(), time.process_time()
            try:
                return _fn(*a, **k)
            finally:
                w, p = clock.get(_name, (0.0, 0.0))
                clock[_name] = (w + time.perf_counter() - t, p + time.process_time() - c)

        setattr(mod, attr, functools.wraps(fn)(timed))


def time_mapping(path, repeat=1):
    """{read_s, warmup_s, map_s, stages, frames} of ``map_scans`` on one scan file (this process's gwmap)."""
    from gwmap.pipeline import map_scans
    from gwmap.probe_file import parse_stored
    from gwmap.scans import read_scans

    t = time.perf_counter()
    scans = read_scans(path)
    read_s = time.perf_counter() - t
    scenario = parse_stored(scans.header.scenario_yaml)
    t = time.perf_counter()
    map_scans(scans.frames(slice(0, min(100, scans.n_frames))), scenario)
    warmup_s = time.perf_counter() - t
    clock, best = {}, None
    _instrument(clock)
    for _ in range(max(1, repeat)):
        clock.clear()
        t, c = time.perf_counter(), time.process_time()
        map_scans(scans, scenario)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        if best is None or dc < best[1]:
            best = (dt, dc, {k: v[0] for k, v in clock.items()}, {k: v[1] for k, v in clock.items()})
    return {"frames": int(scans.n_frames), "read_s": read_s, "warmup_s": warmup_s, "map_s": best[0], "map_cpu_s": best[1],
            "stages": best[2], "stages_cpu": best[3]}


def _child(src, path, repeat):
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, str(Path(__file__).resolve()), str(path), "--map-only", "--repeat", str(repeat)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scans", nargs="?")
    ap.add_argument("--step-mm", type=float, default=2.3)
    ap.add_argument("--directions", type=int, default=24)
    ap.add_argument("--reference", help="src folder of a reference tree, timed in a subprocess")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-simulate", action="store_true")
    ap.add_argument("--map-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.map_only:
        print(json.dumps(time_mapping(a.scans, a.repeat)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        sim = (None, None)
        if a.scans is None:
            path = Path(tmp) / "scans.h5"
            sim = simulate(survey_scenario(a.step_mm, a.directions), path)
        else:
            path = Path(a.scans)
            if not a.no_simulate:
                from gwmap.probe_file import parse_stored
                from gwmap.scans import read_header

                sim = simulate(parse_stored(read_header(path).scenario_yaml), Path(tmp) / "again.h5")
        this = time_mapping(path, a.repeat)  # in this process, as the simulation was
        if a.reference:
            ref = _child(a.reference, path, a.repeat)
            again = time_mapping(path, a.repeat)  # this tree again: the load drifts
            this = min(this, again, key=lambda r: r["map_cpu_s"])
    out = _summary(this, sim)
    if a.reference:
        out["reference"] = _summary(ref, sim)
        out["speedup"] = ref["map_s"] / this["map_s"]
        out["speedup_cpu"] = ref["map_cpu_s"] / this["map_cpu_s"]
    print(json.dumps(out, indent=2))
    return 0


def _summary(run, sim):
    """The printed record of one timed tree: times [s] and ratios to the simulation's."""
    wall, cpu = sim
    keys = ("frames", "read_s", "warmup_s", "map_s", "map_cpu_s")
    out = {"simulate_s": wall, "simulate_cpu_s": cpu, **{k: run[k] for k in keys}}
    out["ratio"] = run["map_s"] / wall if wall else None
    out["ratio_cpu"] = run["map_cpu_s"] / cpu if cpu else None
    out["ratio_read_and_map"] = (run["read_s"] + run["map_s"]) / wall if wall else None
    out["stages"], out["stages_cpu"] = run["stages"], run["stages_cpu"]
    return out


if __name__ == "__main__":
    sys.exit(main())
