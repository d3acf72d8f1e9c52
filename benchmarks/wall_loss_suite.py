"""The suite's wall-loss mode (issue 12): map the generated wall-loss plates of a split
in three variants and print the issue's target figures.

For each seed of the split whose ``deep`` variant holds at least ``--min-regions``
regions (:mod:`gwmap.suite.wall_loss`; a choice made on the geometry alone, before
anything runs), the ``deep``, ``shallow`` and ``none`` variants (one layout of
regions: half of them below SH1's cutoff thickness, all above it, none) run through
:func:`gwmap.pipeline.run` with both excitations, in a temporary folder. One row per
case; the summary holds the targets:

* ``wall_loss_detection_rate``: detected deep regions over all, pooled over the
  ``deep`` plates (target >= 0.9, every region detected);
* ``wall_loss_false_regions``: summed over the ``shallow`` and ``none`` plates (0),
  and over the ``deep`` plates, reported apart;
* ``wall_loss_iou``: median over the ``deep`` plates (>= 0.5);
* ``edge_f1`` of a plate with wall loss minus the same plate without it (``none``),
  the worst over the ``deep`` and ``shallow`` plates (within 0.05);
* remaining thickness: the largest error where estimated (+-1 mm).

Writes ``wall_loss_suite.json`` (rows) and ``wall_loss_summary.json`` into ``--out``
and prints the summary as JSON.

    python benchmarks/wall_loss_suite.py --split test --n 6 --out /tmp/wl-suite --workers 2
    python benchmarks/wall_loss_suite.py --split test --n 6 --model fdtd --variants deep --out /tmp/wl-fw

Figures a variant left out needs (the false regions of ``shallow`` and ``none``, the
edge comparison against ``none``) come out empty.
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

VARIANTS = ("deep", "shallow", "none")
KEYS = ("wall_loss_regions", "wall_loss_detection_rate", "wall_loss_false_regions", "wall_loss_iou",
        "wall_loss_thickness_error_mm", "edge_f1", "edge_precision", "edge_recall")  # fmt: skip


def seeds_with_regions(split, n, min_regions, step_mm=10.0, limit=200):
    """The first ``n`` seeds of ``split`` whose ``deep`` plate holds ``min_regions`` regions."""
    from gwmap.suite import split_seeds, suite_case

    out = []
    for s in split_seeds(split, limit):
        if len(suite_case(s, step_mm, wall_loss="deep").scenario.plate.wall_loss) >= min_regions:
            out.append(int(s))
        if len(out) == n:
            break
    return out


def run_case(seed, variant, step_mm=10.0, model="ray"):
    """One row: the wall-loss and edge metrics of one seed and variant."""
    from gwmap.errors import GwmapError
    from gwmap.pipeline import run
    from gwmap.suite import suite_case

    t0 = time.perf_counter()
    row = {"seed": int(seed), "variant": variant}
    try:
        case = suite_case(seed, step_mm, model=model, wall_loss=variant)
        row.update(plate_kind=case.plate_kind, n_regions=len(case.scenario.plate.wall_loss))
        with tempfile.TemporaryDirectory() as d:
            m, _ = run(case.scenario, Path(d), overwrite=True, figures=False)
    except GwmapError as exc:
        row["error"] = str(exc)
        return row
    row.update({k: m.get(k) for k in KEYS})
    row["table"] = [{k: r.get(k) for k in ("thickness_mm", "area_mm2", "detected", "estimated_mm", "shallow")}
                    for r in m.get("wall_loss_table") or []]  # fmt: skip
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def summarize(rows):
    """The target figures over the rows without error."""
    ok = [r for r in rows if "error" not in r]
    by = {(r["seed"], r["variant"]): r for r in ok}
    deep = [r for r in ok if r["variant"] == "deep"]
    deep_regions = [t for r in deep for t in r["table"] if not t.get("shallow")]
    found = sum(bool(t["detected"]) for t in deep_regions)
    iou = [r["wall_loss_iou"] for r in deep if r.get("wall_loss_iou") is not None]
    err = [r["wall_loss_thickness_error_mm"] for r in deep if r.get("wall_loss_thickness_error_mm") is not None]
    delta = {v: [by[(s, v)]["edge_f1"] - by[(s, "none")]["edge_f1"] for (s, vv) in by if vv == v and (s, "none") in by]
             for v in ("deep", "shallow")}  # fmt: skip
    ran = {r["variant"] for r in ok}
    false = {v: int(sum(r.get("wall_loss_false_regions") or 0 for r in ok if r["variant"] == v)) if v in ran else None
             for v in VARIANTS}  # fmt: skip
    return {
        "n_cases": len(ok), "n_errors": len(rows) - len(ok),
        "detection_rate_pooled": {"value": found / len(deep_regions) if deep_regions else None, "found": found,
                                  "regions": len(deep_regions), "target": ">= 0.9, every region", "reached": bool(deep_regions) and found == len(deep_regions)},
        "false_regions": {"shallow": false["shallow"], "none": false["none"], "deep": false["deep"], "target": "0 on shallow and none",
                          "reached": false["shallow"] == 0 and false["none"] == 0},  # None (not run) is not reached
        "iou_median": {"value": float(np.median(iou)) if iou else None, "per_plate": iou, "target": ">= 0.5",
                       "reached": bool(iou) and float(np.median(iou)) >= 0.5},
        "edge_f1_minus_none": {v: {"median": float(np.median(d)) if d else None, "worst": float(np.min(d)) if d else None}
                               for v, d in delta.items()} | {"target": "within 0.05",
                               "reached": all(d and min(d) >= -0.05 for d in delta.values())},
        "thickness_error_max_mm": {"value": float(np.max(err)) if err else None, "target": "<= 1", "reached": bool(err) and max(err) <= 1.0},
    }  # fmt: skip


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", choices=("tune", "test"), default="test")
    p.add_argument("--n", type=int, default=6, help="plates (the split's first n seeds that hold --min-regions)")
    p.add_argument("--min-regions", type=int, default=2)
    p.add_argument("--step", type=float, default=10.0, help="robot.step_mm")
    p.add_argument("--model", default="ray", help="forward model (ray or fdtd)")
    p.add_argument("--workers", type=int, default=1, help="cases at once (processes)")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS),
                   help="variants to run (the full wave takes minutes a case: e.g. deep only)")
    p.add_argument("--out", type=Path, required=True)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    from gwmap.io import atomic_write_text

    seeds = seeds_with_regions(args.split, args.n, args.min_regions, args.step)
    cases = [(s, v) for s in seeds for v in args.variants]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    if args.workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
            futs = [pool.submit(run_case, s, v, args.step, args.model) for s, v in cases]
            for f in futs:
                rows.append(f.result())
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    else:
        for s, v in cases:
            rows.append(run_case(s, v, args.step, args.model))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    summary = {"split": args.split, "model": args.model, "seeds": seeds, **summarize(rows)}
    atomic_write_text(args.out / "wall_loss_suite.json", json.dumps(rows, indent=1, default=float) + "\n")
    atomic_write_text(args.out / "wall_loss_summary.json", json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
