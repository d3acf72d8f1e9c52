"""The suite's exploration mode (issue 13): explore every plate of a split under the
ray model with the fixed path's length as budget, and print the issue's target figures.

For each seed of the split (``gwmap.suite``: plate, fixed path, transducer) it runs
:func:`gwmap.explore.outputs.run_explore` (explored path plus the fixed path through
the same forward model) in a temporary folder and keeps one row: edge F1 of both at
equal length, the length the explorer needs to reach the fixed path's final edge F1,
its observable fraction at the fixed path's length, collisions. Writes
``explore_suite.json`` (rows) and ``explore_summary.json`` (medians against the
targets) into ``--out`` and prints the summary as JSON.

    python benchmarks/explore_suite.py --split test --n 10 --out /tmp/explore-suite
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

#: the issue's targets: (row key, comparison, threshold, what it means)
TARGETS = {
    "f1_gain_at_equal_length": (">=", 0.10, "edge F1 at equal length, explore minus fixed path (median)"),
    "length_ratio_to_fixed_f1": ("<=", 0.60, "length to reach the fixed path's final edge F1 / fixed length (median)"),
    "observable_fraction_at_fixed_length": (">=", 0.85, "observable fraction of the explorer at the fixed length (median)"),
    "collisions": ("==", 0, "collisions on every plate (max)"),
}


def run_seed(seed, step_mm=10.0, budget_factor=1.0):
    """One row of the exploration mode for a suite seed (errors become a row field)."""
    from gwmap.errors import GwmapError
    from gwmap.explore.outputs import run_explore
    from gwmap.suite import suite_case

    t0 = time.perf_counter()
    row = {"seed": int(seed)}
    try:
        case = suite_case(seed, step_mm=step_mm, model="ray")
        sc = case.scenario
        row.update(plate_kind=case.plate_kind, path_kind=case.path_kind, n_holes=len(sc.plate.holes))
        fixed_len = float(np.hypot(*np.diff(np.asarray(sc.robot.path), axis=0).T).sum())
        with tempfile.TemporaryDirectory() as d:
            m = run_explore(sc, Path(d), budget_factor * fixed_len, model="ray", figures=False)
    except GwmapError as exc:
        row["error"] = str(exc)
        return row
    eq, fx = m["edge_f1_at_equal_length"], m["fixed_path"]
    reach = m["length_to_fixed_f1_mm"]
    row.update(
        path_length_mm=m["path_length_mm"], fixed_length_mm=fx["path_length_mm"], stop_reason=m["stop_reason"],
        collisions=m["collisions"], edge_f1=m["edge_f1"], fixed_edge_f1=fx["edge_f1"],
        edge_f1_observable=m["edge_f1_observable"], fixed_edge_f1_observable=fx["edge_f1_observable"],
        equal_length_mm=eq["length_mm"], explore_f1_at_equal_length=eq["explore"], fixed_f1_at_equal_length=eq["fixed_path"],
        f1_gain_at_equal_length=None if eq["explore"] is None or eq["fixed_path"] is None else eq["explore"] - eq["fixed_path"],
        length_to_fixed_f1_mm=reach,
        # never reaching it counts as more than the whole budget (ratio > 1)
        length_ratio_to_fixed_f1=(reach / fx["path_length_mm"]) if reach is not None else float("inf"),
        observable_fraction=m["observable_fraction"], fixed_observable_fraction=fx.get("observable_fraction"),
        observable_fraction_at_fixed_length=m["observable_fraction_at_fixed_length"], wall_time_s=time.perf_counter() - t0,
    )  # fmt: skip
    return row


def summarize(rows):
    """Medians of the target measures over the rows without error, and whether each
    target is reached."""
    ok = [r for r in rows if "error" not in r]
    out = {"n_plates": len(ok), "n_errors": len(rows) - len(ok)}
    for key, (op, thr, label) in TARGETS.items():
        vals = [r[key] for r in ok if r.get(key) is not None]
        if not vals:
            out[key] = {"label": label, "value": None, "target": f"{op} {thr}", "reached": False}
            continue
        v = float(np.max(vals)) if key == "collisions" else float(np.median(vals))
        reached = {">=": v >= thr, "<=": v <= thr, "==": v == thr}[op]
        out[key] = {"label": label, "value": v, "target": f"{op} {thr}", "reached": bool(reached)}
    for key in ("explore_f1_at_equal_length", "fixed_f1_at_equal_length", "edge_f1_observable", "fixed_edge_f1_observable",
                "observable_fraction", "fixed_observable_fraction"):  # fmt: skip
        vals = [r[key] for r in ok if r.get(key) is not None]
        out[f"median_{key}"] = float(np.median(vals)) if vals else None
    return out


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", choices=("tune", "test"), default="test")
    p.add_argument("--n", type=int, default=10, help="plates (the split's first n seeds)")
    p.add_argument("--step", type=float, default=10.0, help="robot.step_mm of the suite's scenarios")
    p.add_argument("--budget-factor", type=float, default=1.0, help="budget = factor x the fixed path's length")
    p.add_argument("--workers", type=int, default=1, help="plates at once (processes)")
    p.add_argument("--out", type=Path, required=True)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    from gwmap.io import atomic_write_text
    from gwmap.suite import split_seeds

    seeds = split_seeds(args.split, args.n)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    if args.workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
            futs = [pool.submit(run_seed, s, args.step, args.budget_factor) for s in seeds]
            for f in futs:  # in seed order; each row is shown as soon as it and those before it are done
                rows.append(f.result())
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    else:
        for s in seeds:
            rows.append(run_seed(s, args.step, args.budget_factor))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    summary = {"split": args.split, "model": "ray", "step_mm": args.step, **summarize(rows)}
    atomic_write_text(args.out / "explore_suite.json", json.dumps(rows, indent=1, default=float) + "\n")
    atomic_write_text(args.out / "explore_summary.json", json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
