"""``gwmap explore``: the crawler chooses where to look next (closed loop).

The command checks its options and --out folder, then hands the work to
:func:`gwmap.explore.outputs.run_explore` and prints what it returns.
"""

from __future__ import annotations

import math
import time
from typing import Annotated, Optional

import typer

from ..errors import GwmapError
from ._common import ClusterOpt, ThreadsOpt, WorkersOpt, _err, _executor, _interruptible, _prepare_out, _print_files, _print_metrics, _print_table, app

ScenarioArg = Annotated[str, typer.Argument(help="Scenario: a .yaml file or a built-in name (see `gwmap scenarios`); "
                                            "the robot starts at the first point of robot.path_mm.")]  # fmt: skip


def _explore_executor(workers, cluster, threads, model):
    """Frames of a round run in this process unless asked otherwise: a round holds a
    few dozen ray frames (milliseconds each), fewer than a process pool's start-up is
    worth; the full-wave model's default layout (threads) is kept."""
    if workers is None and threads is None and cluster is None and model == "ray":
        from ..simulate.executors import SerialExecutor

        return SerialExecutor()
    return _executor(workers, cluster, threads, model)


@app.command()
def explore(
    scenario: ScenarioArg,
    out: Annotated[str, typer.Option("--out", help="Output folder (created if needed).")],
    budget_mm: Annotated[float, typer.Option("--budget-mm", help="Path length to drive at most [mm].")],
    model: Annotated[Optional[str], typer.Option("--model", help="Forward model: ray or fdtd (default: the scenario's).")] = None,
    workers: WorkersOpt = None,
    threads: ThreadsOpt = None,
    cluster: ClusterOpt = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing DIR/scans.h5.")] = False,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the PNG figures, the GIF and report.md.")] = False,
):
    """Explore a scenario's plate from its start pose: plan, scan, map, until --budget-mm is driven.

    Writes what `gwmap run` writes, plus path.csv, explore.json, explore.png (edge F1 and map
    entropy against path length, with the scenario's fixed path as baseline) and explore.gif.
    """
    from ..explore.outputs import run_explore
    from ..names import MODELS
    from ..scenario import resolve_scenario

    if not (math.isfinite(budget_mm) and budget_mm > 0):
        raise GwmapError(f"--budget-mm={budget_mm:g} must be a positive length in mm; give the path length to drive")
    if model is not None and model not in MODELS:
        raise GwmapError(f"--model={model!r} is not one of {sorted(MODELS)}")
    sc = resolve_scenario(scenario)
    d = _prepare_out(out, overwrite=overwrite)
    since = time.time()
    name = model or sc.simulation.model
    ex = _explore_executor(workers, cluster, threads, name)
    try:
        with _interruptible("interrupted"):
            metrics = run_explore(sc, d, budget_mm * 1e-3, model=name, executor=ex, figures=not no_figures, progress=_err)
    finally:
        ex.close()
    _print_metrics(metrics, f"{sc.name}: metrics")
    _print_table(f"{sc.name}: explore against the fixed path", ("measure", "value"), _explore_rows(metrics))
    _print_files(d, since)


def _fmt(v, spec="{:.3f}"):
    return "n/a" if v is None else spec.format(v)


def _explore_rows(m):
    eq, fx = m["edge_f1_at_equal_length"], m["fixed_path"]
    return [
        ("Path length driven [mm]", _fmt(m["path_length_mm"], "{:.0f}")),
        ("Stopped because", str(m["stop_reason"])),
        ("Collisions (true footprint off the plate or in a hole)", str(m["collisions"])),
        ("Fixed path: length [mm]", _fmt(fx["path_length_mm"], "{:.0f}")),
        ("Fixed path: edge F1 / observable F1", f"{_fmt(fx['edge_f1'])} / {_fmt(fx['edge_f1_observable'])}"),
        (f"Edge F1 at equal length {_fmt(eq['length_mm'], '{:.0f}')} mm: explore / fixed",
         f"{_fmt(eq['explore'])} / {_fmt(eq['fixed_path'])}"),
        ("Length to reach the fixed path's final F1 [mm]", _fmt(m["length_to_fixed_f1_mm"], "{:.0f}")),
        ("Observable fraction at the fixed path's length", _fmt(m["observable_fraction_at_fixed_length"])),
    ]  # fmt: skip
