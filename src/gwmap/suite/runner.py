"""Run the suite: every seed x step x direction set (x sweep value) through the
pipeline, one metrics row per case, and a summary of the edge measures.

A case runs ``pipeline.run(parse_scenario(text), tmpdir, figures=False)`` in a
temporary folder that is removed afterwards; only its metrics are kept. A case
whose scenario is refused, or that raises any :class:`~gwmap.errors.GwmapError`,
becomes a row with an ``error`` field: one bad plate does not stop a study.
Cases run in worker processes (``concurrent.futures.ProcessPoolExecutor`` with
the ``spawn`` start method, so the same code runs on Linux, macOS and Windows;
:func:`gwmap.simulate.executors.quiet_pool`: a Ctrl-C stops them at once and
prints nothing from them) and come back in case order, whatever the order they
finish in.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import tempfile
import time

import numpy as np

from ..errors import GwmapError
from ..io import atomic_write_text
from ..simulate.executors import quiet_pool
from .generate import case_clearance_mm, suite_case
from .plates import generate_plate

__all__ = [
    "DIRECTIONS_3",
    "DIRECTIONS_12",
    "SUMMARY_METRICS",
    "directions_for",
    "suite_cases",
    "run_case",
    "run_suite",
    "summarize",
    "write_suite",
]

#: the README's three wave-axis directions [deg]
DIRECTIONS_3 = (0.0, 45.0, 90.0)
#: twelve directions 15 deg apart over half a turn [deg]: the EMAT is
#: bidirectional, so 180 deg covers every axis
DIRECTIONS_12 = tuple(15.0 * i for i in range(12))
#: measures the summary reports (those absent from every row are left out)
SUMMARY_METRICS = ("edge_f1", "edge_precision", "edge_recall", "edge_f1_observable")
#: fields of a row that name its case (never summarised as a measure)
CASE_KEYS = ("seed", "plate_kind", "n_holes", "hole_kinds", "path_kind", "clearance_mm", "step_mm", "n_directions",
             "directions_deg", "model", "overrides", "sweep_key", "sweep_value")  # fmt: skip


def directions_for(n) -> tuple:
    """Wave-axis directions [deg] of a count: 3 gives the README's (0, 45, 90),
    any other n the n axes evenly spread over 180 deg (the EMAT is bidirectional)."""
    n = int(n)
    if n < 1:
        raise GwmapError(f"directions: {n} must be at least 1")
    return DIRECTIONS_3 if n == 3 else tuple(round(180.0 * i / n, 6) for i in range(n))


def _sweep_clearance(seed, sweep, overrides):
    """Largest EMAT clearance over a sweep's values [mm], so every value of the
    sweep runs the same path on the plate (or None without a sweep)."""
    if not sweep:
        return None
    key, values = sweep
    return max(case_clearance_mm(seed, {**(overrides or {}), key: v}) for v in values)


def suite_cases(seeds, steps=(5, 10, 20), directions=(DIRECTIONS_3, DIRECTIONS_12), model="ray", overrides=None, sweep=None) -> list:
    """The cases of a suite run, in the order their rows are returned.

    Parameters
    ----------
    seeds : iterable of int
    steps : sequence of float  scan steps [mm]
    directions : sequence of sequences of float  direction sets [deg]
    model : str or sequence of str  ``"ray"``, ``"fdtd"`` or both
    overrides : dict or None  dotted scenario keys -> values for every case
    sweep : (key, values) or None  one more dotted key, each value a case of its own

    Returns
    -------
    list of dict  picklable case descriptions for :func:`run_case`
    """
    models = [model] if isinstance(model, str) else list(model)
    values = list(sweep[1]) if sweep else [None]
    cases = []
    for seed in seeds:
        clearance = _sweep_clearance(seed, sweep, overrides)
        for value in values:
            over = dict(overrides or {})
            if sweep:
                over[sweep[0]] = value
            for m in models:
                for step in steps:
                    for dirs in directions:
                        cases.append({"seed": int(seed), "step_mm": float(step), "directions_deg": [float(d) for d in dirs],
                                      "model": m, "overrides": over, "clearance_mm": clearance,
                                      "sweep_key": sweep[0] if sweep else None, "sweep_value": value})  # fmt: skip
    return cases


def run_case(case) -> dict:
    """Generate, simulate, map and evaluate one case (top level: runs in a worker).

    Parameters
    ----------
    case : dict  one element of :func:`suite_cases`

    Returns
    -------
    dict  the case's fields and every key of the run's metrics.json, or an
        ``error`` field (one line) where the scenario was refused or the run failed
    """
    from ..pipeline import run

    t0 = time.perf_counter()
    row = {"seed": case["seed"], "step_mm": case["step_mm"], "n_directions": len(case["directions_deg"]),
           "directions_deg": case["directions_deg"], "model": case["model"], "overrides": case["overrides"],
           "sweep_key": case["sweep_key"], "sweep_value": case["sweep_value"]}  # fmt: skip
    try:
        plate = generate_plate(case["seed"])
        row.update(plate_kind=plate["kind"], n_holes=len(plate["holes_mm"]), hole_kinds=list(plate["hole_kinds"]))
        sc = suite_case(case["seed"], case["step_mm"], case["directions_deg"], case["model"], case["overrides"], case["clearance_mm"])
        row.update(path_kind=sc.path_kind, clearance_mm=sc.clearance_mm)
        with tempfile.TemporaryDirectory(prefix="gwmap-suite-") as tmp:
            metrics, _ = run(sc.scenario, Path(tmp) / "run", figures=False)
        # metrics first, the case's own fields over them: new metrics appear as they are added
        row = {**_jsonable(metrics), **row}
    except GwmapError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["case_time_s"] = time.perf_counter() - t0
    return row


def _jsonable(value):
    """Plain JSON values: NumPy scalars to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run_suite(seeds, steps=(5, 10, 20), directions=(DIRECTIONS_3, DIRECTIONS_12), model="ray", overrides=None, out=None,
              workers=1, sweep=None, progress=None) -> list:  # fmt: skip
    """Run every case of the suite and return its rows.

    Parameters
    ----------
    seeds : iterable of int  plates (:func:`gwmap.suite.split_seeds`)
    steps : sequence of float  scan steps along the path [mm]
    directions : sequence of sequences of float  direction sets [deg]
    model : str or sequence of str  forward model(s)
    overrides : dict or None  dotted scenario keys -> values for every case
    out : path or None  folder for ``suite.json`` (rows) and ``summary.json``
    workers : int  worker processes; 1 runs in this process
    sweep : (key, values) or None  a dotted key and the values to compare; every
        value runs the same path on a plate (the clearance of the largest EMAT)
    progress : callable(done, total) or None

    Returns
    -------
    list of dict  one row per case, in case order (:func:`run_case`)
    """
    cases = suite_cases(seeds, steps, directions, model, overrides, sweep)
    rows = []
    if int(workers) <= 1:
        for case in cases:
            rows.append(run_case(case))
            if progress:
                progress(len(rows), len(cases))
    else:
        with quiet_pool(workers) as ex:  # Ctrl-C: the workers stop at once, without tracebacks
            for row in ex.map(run_case, cases):
                rows.append(row)
                if progress:
                    progress(len(rows), len(cases))
    if out is not None:
        write_suite(out, rows)
    return rows


def _stats(values):
    v = np.asarray([x for x in values if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)], dtype=float)
    if not len(v):
        return {"median": None, "p10": None, "n": 0}
    return {"median": float(np.median(v)), "p10": float(np.percentile(v, 10)), "n": int(len(v))}


def summarize(rows, metrics=SUMMARY_METRICS) -> dict:
    """Medians and 10th percentiles of the edge measures per group.

    Groups are (sweep value, model, step, number of directions); a measure
    absent from every row (e.g. ``edge_f1_observable`` before it exists) is
    left out.

    Parameters
    ----------
    rows : list of dict  from :func:`run_suite`
    metrics : sequence of str  measures to summarise

    Returns
    -------
    dict  ``n_cases``, ``n_errors``, ``metrics`` (those present), ``groups`` (list
        of dicts: the group's keys, ``n``, ``n_errors``, and per measure
        ``{"median", "p10", "n"}``), ``errors`` (seed and message of each failed case)
    """
    present = [m for m in metrics if any(m in r for r in rows)]
    groups = {}
    for r in rows:
        key = (json.dumps(r.get("sweep_value")), r.get("model"), r.get("step_mm"), r.get("n_directions"))
        groups.setdefault(key, []).append(r)
    out = []
    # in the order first seen: the cases' order (sweep value, model, step, directions)
    for (sv, model, step, ndir), members in groups.items():
        g = {"sweep_key": members[0].get("sweep_key"), "sweep_value": json.loads(sv), "model": model, "step_mm": step,
             "n_directions": ndir, "n": len(members), "n_errors": sum("error" in r for r in members)}  # fmt: skip
        ok = [r for r in members if "error" not in r]
        g.update({m: _stats(r.get(m) for r in ok) for m in present})
        out.append(g)
    errors = [{"seed": r["seed"], "error": r["error"]} for r in rows if "error" in r]
    return {"n_cases": len(rows), "n_errors": len(errors), "metrics": present, "groups": out, "errors": errors}


def write_suite(out, rows) -> dict:
    """Write ``suite.json`` (all rows) and ``summary.json`` into ``out`` (atomically).

    Returns
    -------
    dict  the summary (:func:`summarize`)
    """
    d = Path(out)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GwmapError(f"--out {d}: cannot create the directory ({exc.strerror})") from None
    summary = summarize(rows)
    atomic_write_text(d / "suite.json", json.dumps(_jsonable(rows), indent=1, sort_keys=True) + "\n")
    atomic_write_text(d / "summary.json", json.dumps(_jsonable(summary), indent=2, sort_keys=True) + "\n")
    return summary
