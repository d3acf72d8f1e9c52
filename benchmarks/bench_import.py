"""Import plus map of a large measured-style survey, against the ray model's time to simulate it.

    python benchmarks/bench_import.py [--directions 24] [--step-mm 2.3] [--format npz|csv|mfmc] [--work DIR]
                                      [--sim-default-layout]

The simulation runs in one process (``acquire``'s default); ``--sim-default-layout``
gives it ``gwmap run``'s default for the ray model instead, a process per core, as
import and map use every core (their thread pools).

Simulates the built-in ``paper`` plate with the ray model, ``--directions`` EMAT
directions every 360/N deg and a scan every ``--step-mm`` (defaults: 10,032 frames),
writes the frames as a measured survey would arrive (the A-scan file of ``--format``
plus a pose CSV at a different rate from the frames, with a mount offset), then times
``gwmap import`` (``import_scans``) and ``gwmap map`` (``map_directory`` without
figures) in the same process. Prints one JSON object: frames, seconds per stage, and
``(import + map) / simulate``, the issue-14 ratio (target < 0.10), with the CPUs and
the share of them that other processes took while the simulation, and while the
import and the map, ran (Linux; on a shared machine a share above a few per cent
makes those timings, and the ratio, moot; with ``--sim-default-layout`` the
simulation's own worker processes count as others), and ``OPENBLAS_NUM_THREADS``
(the ranging's thread pool runs with one BLAS thread whatever it says) and
``NUMPY_MADVISE_HUGEPAGE`` (0 unless the caller set it, as the ``gwmap`` command does). Never part
of the test run.
"""

import argparse
import json
import os
from pathlib import Path
import tempfile
import time

# as the `gwmap` command does (gwmap.cli.main): no transparent huge pages for NumPy's
# large arrays, set before NumPy loads; a setting of the caller's own wins
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

import numpy as np
import yaml

MOUNT_MM = (25.0, 10.0)


def _scenario(directions, step_mm):
    from gwmap.scenario import builtin_scenarios, parse_scenario

    d = yaml.safe_load(builtin_scenarios()["paper"].read_text())
    d["transducer"]["directions_deg"] = [i * 360.0 / directions for i in range(directions)]
    d["robot"]["step_mm"] = step_mm
    d["simulation"]["model"] = "ray"
    return parse_scenario(yaml.safe_dump(d))


def _write_measured(scans, sc, work: Path, fmt: str):
    """The survey as an acquisition card and an odometry log give it; returns (source, poses csv)."""
    n = scans.n_frames
    n_dir = len(sc.transducer.directions)
    time_s = np.repeat(np.arange(n // n_dir + 1) * 0.2, n_dir)[:n]  # all directions of a stop share its time
    direction = np.degrees(np.angle(np.exp(1j * (scans.probe_angles - scans.poses[:, 2]))))
    # the robot pose whose mount puts the EMAT where the simulation had it
    m = np.array(MOUNT_MM) * 1e-3
    h = scans.poses[:, 2]
    robot = scans.probe_positions - np.column_stack([np.cos(h) * m[0] - np.sin(h) * m[1], np.sin(h) * m[0] + np.cos(h) * m[1]])
    stops = np.arange(0, n, n_dir)
    log_t = np.concatenate([time_s[stops], time_s[stops[:-1]] + 0.1])  # the log at twice the stop rate
    mid = 0.5 * (robot[stops[:-1]] + robot[stops[1:]])
    hh = np.unwrap(h[stops])
    log_xy = np.concatenate([robot[stops], mid])
    log_h = np.concatenate([hh, 0.5 * (hh[:-1] + hh[1:])])
    order = np.argsort(log_t, kind="stable")
    poses = work / "poses.csv"
    rows = np.column_stack([log_t[order], log_xy[order] * 1e3, np.degrees(log_h[order])])
    np.savetxt(poses, rows, delimiter=",", header="time_s,x_mm,y_mm,heading_deg", comments="", fmt="%.17g")
    used = np.unique(scans.reference_index, return_index=True)[1]
    fields = dict(ascans=scans.samples, time_s=time_s, direction_deg=direction, dt_s=scans.header.dt,
                  t0_s=scans.header.t0, excitation=scans.header.excitation,
                  references=scans.header.references[scans.reference_index[used]], reference_direction_deg=direction[used])  # fmt: skip
    if fmt == "npz":
        src = work / "scan.npz"
        np.savez(src, **fields)
    elif fmt == "csv":
        from gwmap.importers.csvdir import write_csvdir

        src = write_csvdir(work / "scan", **fields)
    else:
        from gwmap.importers.mfmc import write_mfmc

        src = work / "scan.mfmc"
        write_mfmc(scans, src)
        poses = None
    return src, poses


def _mark():
    """(machine busy CPU s from Linux ``/proc/stat`` or None, this process's CPU s, wall s)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
        busy = (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        busy = None
    return busy, time.process_time(), time.perf_counter()


def _others_share(start):
    """Share of the machine's CPU time that other processes took since ``start`` (a :func:`_mark`)."""
    end = _mark()
    if start[0] is None or end[0] is None:
        return None
    others = (end[0] - start[0]) - (end[1] - start[1])
    return round(max(0.0, others) / ((end[2] - start[2]) * (os.cpu_count() or 1)), 3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--directions", type=int, default=24)
    ap.add_argument("--step-mm", type=float, default=2.3)
    ap.add_argument("--format", choices=("npz", "csv", "mfmc"), default="npz")
    ap.add_argument("--work")
    ap.add_argument("--sim-default-layout", action="store_true",
                    help="simulate with `gwmap run`'s default layout for the ray model (a process per core) "
                         "instead of one process")  # fmt: skip
    a = ap.parse_args(argv)
    from gwmap.importers.assemble import import_scans
    from gwmap.pipeline import map_directory
    from gwmap.scans import read_scans
    from gwmap.simulate.acquire import acquire

    work = Path(a.work or tempfile.mkdtemp(prefix="gwmap-bench-import-"))
    work.mkdir(parents=True, exist_ok=True)
    sc = _scenario(a.directions, a.step_mm)
    t = time.perf_counter()
    sim_mark = _mark()
    executor = None
    if a.sim_default_layout:  # what `gwmap run` uses for the ray model: a process per core
        from gwmap.simulate.executors import make_executor

        executor = make_executor(model="ray")
    acquire(sc, work / "sim.h5", overwrite=True, executor=executor)
    t_sim = time.perf_counter() - t
    others = {"simulate": _others_share(sim_mark)}
    scans = read_scans(work / "sim.h5")
    src, poses = _write_measured(scans, sc, work, a.format)
    tr = sc.transducer
    probe = work / "probe.yaml"
    probe.write_text(yaml.safe_dump({"plate": {"thickness_mm": sc.plate.thickness * 1e3},
                                     "transducer": {"frequency_khz": tr.frequency / 1e3, "mount_mm": list(MOUNT_MM)}}))  # fmt: skip
    small = scans.frames(slice(0, 64))  # compile (or load) the kernels outside the timing
    from gwmap.pipeline import map_scans
    from gwmap.scans.checks import check_frames

    map_scans(small)
    check_frames(small.samples)
    t = time.perf_counter()
    run_mark = _mark()
    res = import_scans(src, probe, work / "out", poses=poses, overwrite=True)
    t_imp = time.perf_counter() - t
    t = time.perf_counter()
    metrics = map_directory(work / "out", figures=False)
    t_map = time.perf_counter() - t
    others["import_map"] = _others_share(run_mark)
    print(json.dumps({"frames": int(res.n_frames), "format": a.format, "simulate_ray_s": round(t_sim, 3),
                      "import_s": round(t_imp, 3), "map_s": round(t_map, 3),
                      "ratio_import_map_to_simulate": round((t_imp + t_map) / t_sim, 4),
                      "cpus": os.cpu_count(), "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                      "numpy_madvise_hugepage": os.environ.get("NUMPY_MADVISE_HUGEPAGE"),
                      "others_cpu_share": others,
                      "frames_skipped": metrics["frames_skipped"], "work": str(work)}))  # fmt: skip


if __name__ == "__main__":
    main()
