"""``gwmap simulate``, ``run``, ``map`` and ``demo``: a scenario's acquisition and its map.

Each command checks its --out folder, then hands the work to
:mod:`gwmap.simulate.acquire` or :mod:`gwmap.pipeline` and prints what they return.
"""

from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import time
from typing import Annotated, Optional

import typer

from ..errors import GwmapError, ScanFileError
from ._common import (
    ClusterOpt,
    ThreadsOpt,
    WorkersOpt,
    _err,
    _executor,
    _interruptible,
    _out,
    _prepare_out,
    _print_files,
    _print_metrics,
    _Progress,
    app,
)

#: built-in scenario that ``gwmap demo`` runs, and where it writes by default
DEMO_SCENARIO = "paper"
DEMO_OUT = "gwmap-demo"

_RESUME_HINT = "interrupted; rerun with --resume to continue"

ScenarioArg = Annotated[str, typer.Argument(help="Scenario: a .yaml file or a built-in name (see `gwmap scenarios`).")]
OutOpt = Annotated[str, typer.Option("--out", help="Output folder (created if needed).")]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue an interrupted DIR/scans.h5, skipping finished scans.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace an existing DIR/scans.h5.")]


@app.command()
def simulate(
    scenario: ScenarioArg,
    out: OutOpt,
    workers: WorkersOpt = None,
    threads: ThreadsOpt = None,
    cluster: ClusterOpt = None,
    resume: ResumeOpt = False,
    overwrite: OverwriteOpt = False,
):
    """Simulate a scenario's A-scans into DIR/scans.h5 (and copy the scenario to DIR/scenario.yaml)."""
    from ..scenario import resolve_scenario
    from ..simulate.acquire import acquire

    sc = resolve_scenario(scenario)
    d = _prepare_out(out, resume=resume, overwrite=overwrite)
    scans_path = d / "scans.h5"
    with _simulating(sc, workers, cluster, threads) as (ex, bar):
        # acquire copies the scenario only once the scan file accepted it
        acq = acquire(sc, scans_path, executor=ex, resume=resume, overwrite=overwrite, progress=bar,
                      scenario_copy=d / "scenario.yaml")  # fmt: skip
    rate = acq.n_done / acq.wall_time if acq.wall_time > 0 and acq.n_done else None
    _out(
        f"{acq.n_frames} scans in {acq.path} ({acq.n_done} simulated, {acq.n_skipped} already there; "
        f"{acq.model} model, {acq.executor} executor, {acq.wall_time:.1f} s"
        + (f", {rate:.2f} scans/s overall)" if rate else ")")
    )
    _out(f"scenario: {d / 'scenario.yaml'}")


@contextmanager
def _simulating(sc, workers, cluster, threads):
    """(executor, progress bar) of a scenario's acquisition; the executor is closed after."""
    ex = _executor(workers, cluster, threads, sc.simulation.model)
    try:
        with _interruptible(_RESUME_HINT), _Progress(f"simulate {sc.name}") as bar:
            yield ex, bar
    finally:
        ex.close()


def _run_and_print(sc, d, workers, cluster, resume, overwrite, figures, title, threads=None):
    from .. import pipeline

    since = time.time()
    with _simulating(sc, workers, cluster, threads) as (ex, bar):
        metrics, _acq = pipeline.run(sc, d, executor=ex, resume=resume, overwrite=overwrite, progress=bar, figures=figures)
    _print_metrics(metrics, title)
    _print_files(d, since)


@app.command()
def run(
    scenario: ScenarioArg,
    out: OutOpt,
    workers: WorkersOpt = None,
    threads: ThreadsOpt = None,
    cluster: ClusterOpt = None,
    resume: ResumeOpt = False,
    overwrite: OverwriteOpt = False,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the PNG figures and report.md.")] = False,
):
    """Simulate, map and evaluate a scenario: scans, map files, metrics.json, report and figures in DIR."""
    from ..scenario import resolve_scenario

    sc = resolve_scenario(scenario)
    d = _prepare_out(out, resume=resume, overwrite=overwrite)
    _run_and_print(sc, d, workers, cluster, resume, overwrite, not no_figures, f"{sc.name}: metrics", threads)


@app.command("map")
def map_(
    directory: Annotated[str, typer.Argument(help="Folder holding scans.h5 (simulated or measured).", metavar="DIR")],
    scenario: Annotated[
        Optional[str],
        typer.Option("--scenario", help="Scenario (file or built-in name) for mapping settings and true geometry; "
                     "default: the one stored in scans.h5, if any."),  # fmt: skip
    ] = None,
    config: Annotated[
        Optional[str],
        typer.Option("--config", help="Mapping settings (a YAML file with a mapping: section, or a scenario/probe "
                     "file); they override the stored or --scenario ones."),  # fmt: skip
    ] = None,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the PNG figures and report.md.")] = False,
):
    """Map DIR/scans.h5 and write the map files (and metrics when the geometry is known) into DIR."""
    from .. import pipeline
    from ..scenario import resolve_scenario

    from ..settings import load_mapping_settings

    sc = resolve_scenario(scenario) if scenario is not None else None
    mp = load_mapping_settings(config) if config is not None else None
    d = Path(directory)
    if d.is_dir() and not os.access(d, os.W_OK | os.X_OK):
        raise GwmapError(f"{d}: the directory is not writable; gwmap map writes its map files there")
    since = time.time()
    with _interruptible("interrupted"):
        metrics = pipeline.map_directory(d, sc, figures=not no_figures, config=mp)
    _print_metrics(metrics, f"{d}: metrics")
    _print_files(d, since)


@app.command()
def demo(
    out: Annotated[str, typer.Option("--out", help="Output folder.")] = DEMO_OUT,
    workers: WorkersOpt = None,
    threads: ThreadsOpt = None,
):
    """Run the built-in `paper` scenario end to end (simulate, map, evaluate, report).

    Re-running reuses DIR/scans.h5 (it resumes), so a second demo is fast and nothing is lost.
    """
    from ..scenario import resolve_scenario

    sc = resolve_scenario(DEMO_SCENARIO)
    d = _prepare_out(out, resume=True)
    resume = (d / "scans.h5").exists()
    if resume:
        _err(f"reusing {d / 'scans.h5'} (resuming; only missing scans are simulated)")
    try:
        _run_and_print(sc, d, workers, None, resume, False, True, f"gwmap demo ({sc.name}): metrics", threads)
    except ScanFileError as exc:
        if not resume:
            raise
        # demo resumes on its own, so "drop --resume" is no advice here
        msg = str(exc).replace("start a new --out or drop --resume", f"delete {d / 'scans.h5'} or pass another --out")
        raise GwmapError(msg) from None
