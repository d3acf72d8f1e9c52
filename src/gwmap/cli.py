"""The ``gwmap`` command line (typer + rich).

The CLI holds no logic: it parses options in the engineer's units, calls the
library, and prints. Data go to stdout (tables, ``--json``), progress and
diagnostics to stderr.

Exit codes
----------
0  success
1  internal error (a bug: the message asks for a report; ``GWMAP_DEBUG=1``
   shows the traceback)
2  bad input: every :class:`~gwmap.errors.GwmapError` and every usage error
   becomes one line ``error: <message>`` on stderr, never a traceback
130  interrupted (Ctrl-C); ``simulate``/``run``/``demo`` can continue with
   ``--resume``

Heavy modules (numba kernels, matplotlib) are imported inside the commands so
that ``gwmap --help`` and the physics commands start quickly.
"""

from __future__ import annotations

from contextlib import contextmanager
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Annotated, Optional

import typer

from . import __version__
from .errors import GwmapError, ScanFileError

__all__ = ["app", "main", "DEMO_SCENARIO", "DEMO_OUT"]

#: built-in scenario that ``gwmap demo`` runs, and where it writes by default
DEMO_SCENARIO = "paper"
DEMO_OUT = "gwmap-demo"

_RESUME_HINT = "interrupted; rerun with --resume to continue"

app = typer.Typer(
    name="gwmap",
    help="Map steel plates from SH guided-wave echoes measured by a robot-mounted PPM EMAT.",
    pretty_exceptions_enable=False,
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
)


class _Interrupted(Exception):
    """Ctrl-C inside a command, carrying the line to print."""


def _click_exceptions():
    """The click exception module typer uses (typer >= 0.2x vendors its own click)."""
    try:
        from typer._click import exceptions
    except ImportError:  # older typer on top of click
        from click import exceptions
    return exceptions


_CLICK = _click_exceptions()
_NO_ARGS_IS_HELP = getattr(_CLICK, "NoArgsIsHelpError", ())  # click >= 8.2
_ABORT = tuple({getattr(_CLICK, "Abort", typer.Abort), typer.Abort})


# -- small helpers (parsing and printing only) ---------------------------------------------


def _one_line(text) -> str:
    """``text`` folded onto one line."""
    return " ".join(str(text).split())


def _err(text) -> None:
    """Plain line on stderr (no rich: no wrapping, no markup)."""
    sys.stderr.write(_one_line(text) + "\n")
    sys.stderr.flush()


def _json_result(doc, figure=None) -> None:
    """One JSON object on stdout (machine-readable); the figure's path, if any, on stderr."""
    _out(json.dumps(doc))
    if figure is not None:
        _err(f"figure: {figure}")


def _out(text="") -> None:
    sys.stdout.write(str(text) + "\n")


def _console(stderr=False):
    """A rich console; away from a terminal (logs, pipes) it is wide enough not to wrap tables."""
    from rich.console import Console

    con = Console(stderr=stderr, highlight=False, soft_wrap=False)
    if not con.is_terminal:
        con.width = max(con.width, 160)
    return con


def _check_number(option, value, low=0.0, high=math.inf):
    """``value`` of ``option`` must be finite and in (low, high]; raises GwmapError."""
    if value is None:
        return None
    if not math.isfinite(value) or not (low < value <= high):
        bound = f"above {low:g}" + ("" if math.isinf(high) else f" and at most {high:g}")
        raise GwmapError(f"{option}={value!r} must be a finite number {bound}")
    return value


def _print_table(title, columns, rows, right=("value",)):
    """Print ``title`` and a rich table of plain-text cells (no markup interpretation) on stdout."""
    from rich.table import Table
    from rich.text import Text

    t = Table()
    for c in columns:
        t.add_column(c, justify="right" if c in right else "left", overflow="fold")
    for r in rows:
        t.add_row(*(Text(str(v)) for v in r))
    _out(title)
    sys.stdout.flush()
    _console().print(t)


def _save_plot(fig, path) -> Path:
    from .plot import save_figure

    try:
        return save_figure(fig, path)
    except OSError as exc:
        raise GwmapError(f"--plot {path}: cannot write the figure ({exc.strerror or exc})") from None


def _prepare_out(out, resume=False, overwrite=False) -> Path:
    """Check an --out folder (create it) and the existing-output rule; returns its Path."""
    if resume and overwrite:
        raise GwmapError("--resume and --overwrite exclude each other; give one of them")
    d = Path(out)
    if str(out).strip() == "":
        raise GwmapError("--out is empty; give a folder for the results")
    if d.exists() and not d.is_dir():
        raise GwmapError(f"--out {d}: exists and is not a directory; give a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GwmapError(f"--out {d}: cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise GwmapError(f"--out {d}: the directory is not writable; choose another --out")
    scans = d / "scans.h5"
    if scans.exists() and not (resume or overwrite):
        raise GwmapError(
            f"{scans} already exists; pass --resume to continue it, --overwrite to replace it, or choose another --out"
        )
    return d


def _executor(workers, cluster, threads=None, model=None):
    from .simulate.executors import default_workers, make_executor

    ex = make_executor(workers=workers, cluster=cluster, threads=threads, model=model)
    used = getattr(ex, "workers", 1) * getattr(ex, "threads", 1)
    if not cluster and used > default_workers():
        _err(f"warning: {used} workers x threads on {default_workers()} cores; frames will compete for them")
    return ex


class _Progress:
    """Progress of an acquisition, callable as ``progress(done, total)``.

    On a terminal: a rich bar with scans/s and ETA on stderr. Elsewhere (CI
    logs, pipes): a plain line at most every 10 % or 30 s, and at the end.
    """

    def __init__(self, label):
        self.label = label
        self.console = _console(stderr=True)
        self.live = self.console.is_terminal and not self.console.is_dumb_terminal
        self.bar = None
        self.task = None
        self.t0 = None
        self.first = None
        self.last_print = (-1.0, -1)

    def __enter__(self):
        if self.live:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn
            from rich.progress import TimeElapsedColumn, TimeRemainingColumn
            from rich.text import Text

            class _Rate(ProgressColumn):
                def render(self, task):
                    s = task.speed
                    return Text("-- scans/s" if s is None else f"{s:.2f} scans/s")

            self.bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                _Rate(),
                TextColumn("elapsed"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=self.console,
                transient=False,
            )
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False

    def __call__(self, done, total):
        now = time.perf_counter()
        if self.t0 is None:
            self.t0, self.first = now, done
        if self.bar is not None:
            if self.task is None:
                self.task = self.bar.add_task(self.label, total=total, completed=0)
            self.bar.update(self.task, completed=done, total=total)
            return
        # plain lines for logs
        t_last, d_last = self.last_print
        step = max(1, total // 10)
        if not (done == total or done - d_last >= step or now - t_last >= 30.0 or d_last < 0):
            return
        if done == d_last:
            return
        self.last_print = (now, done)
        elapsed = now - self.t0
        rate = (done - self.first) / elapsed if elapsed > 0 and done > self.first else None
        eta = (total - done) / rate if rate else None
        pct = 100.0 * done / total if total else 100.0
        parts = [f"{self.label}: {done}/{total} scans ({pct:.0f}%)"]
        if rate:
            parts.append(f"{rate:.2f} scans/s")
        if eta is not None:
            parts.append(f"ETA {_hms(eta)}")
        self.console.file.write(", ".join(parts) + "\n")
        self.console.file.flush()


def _hms(seconds) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


@contextmanager
def _interruptible(message="interrupted"):
    """Turn Ctrl-C inside the block into :class:`_Interrupted` with ``message``."""
    try:
        yield
    except KeyboardInterrupt:
        raise _Interrupted(message) from None


def _print_metrics(metrics, title):
    from .report import metrics_rows

    _print_table(title, ("measure", "value"), metrics_rows(metrics))


def _print_files(directory, since):
    """List the files of ``directory`` written since ``since`` (time.time()), and scans.h5."""
    d = Path(directory)
    files = []
    for p in sorted(d.iterdir()):
        try:
            fresh = p.stat().st_mtime >= since - 1.0
        except OSError:
            continue
        if p.is_file() and not p.name.startswith(".") and (fresh or p.name == "scans.h5"):
            files.append(p.name)
    _out(f"Files in {d}{os.sep}:")
    for name in files:
        _out(f"  {d / name}")
    if "report.md" in files:
        _out(f"Report: {d / 'report.md'}")


# -- root -----------------------------------------------------------------------------------


def _version_callback(value: bool):
    if value:
        _out(f"gwmap {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_callback, is_eager=True, help="Show the gwmap version and exit."),
    ] = False,
):
    """gwmap: guided-wave (SH) robotic mapping for non-destructive evaluation.

    Start with `gwmap demo`; `gwmap COMMAND --help` explains each command.
    """


# -- physics --------------------------------------------------------------------------------

ModeOpt = Annotated[str, typer.Option("--mode", help="SH mode: SH0, SH1, SH2, ...")]
ThicknessOpt = Annotated[float, typer.Option("--thickness-mm", help="Plate thickness [mm].")]
FrequencyOpt = Annotated[float, typer.Option("--frequency-khz", help="Frequency [kHz].")]
ShearOpt = Annotated[float, typer.Option("--shear-velocity-m-s", help="Bulk shear velocity c_T [m/s] (mild steel 3200).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")]
PlotOpt = Annotated[Optional[Path], typer.Option("--plot", help="Write the figure to this .png file.", dir_okay=False)]


def _physics_inputs(mode, thickness_mm, frequency_khz, shear_velocity_m_s):
    from . import units
    from .physics import SHMode

    _check_number("--thickness-mm", thickness_mm, high=1e3)
    _check_number("--frequency-khz", frequency_khz, high=1e5)
    _check_number("--shear-velocity-m-s", shear_velocity_m_s, high=1e5)
    return SHMode.parse(mode), units.mm(thickness_mm), units.khz(frequency_khz), float(shear_velocity_m_s)


@app.command()
def dispersion(
    mode: ModeOpt = "SH1",
    thickness_mm: ThicknessOpt = 10.0,
    frequency_khz: FrequencyOpt = 227.0,
    shear_velocity_m_s: ShearOpt = 3200.0,
    json_out: JsonOpt = False,
    plot: PlotOpt = None,
):
    """Exact SH-mode dispersion at one operating point (cutoff, velocities, wavelength).

    Example: gwmap dispersion --mode SH1 --thickness-mm 10 --frequency-khz 227
    """
    from types import SimpleNamespace

    from . import units
    from .physics import cutoff_frequency, group_velocity, phase_velocity, wavelength, wavenumber

    m, d, f, cT = _physics_inputs(mode, thickness_mm, frequency_khz, shear_velocity_m_s)
    fc = cutoff_frequency(m, d, cT)
    values = {
        "cutoff_khz": units.to_khz(fc),
        "phase_velocity_m_s": phase_velocity(m, f, d, cT),
        "group_velocity_m_s": group_velocity(m, f, d, cT),
        "wavelength_mm": units.to_mm(wavelength(m, f, d, cT)),
        "wavenumber_rad_m": wavenumber(m, f, d, cT),
    }
    values = {k: float(v) for k, v in values.items()}
    written = None
    if plot is not None:
        from .plot import new_figure, plot_dispersion

        fig, (a1, a2) = new_figure(1, 2, figsize=(10, 4))
        modes = sorted({0, 1, 2, 3, m.order})
        plot_dispersion(a1, a2, SimpleNamespace(shear_velocity=cT), d, modes=modes, operating=(m, f))
        written = _save_plot(fig, plot)
    if json_out:
        _json_result({"mode": str(m), "thickness_mm": float(thickness_mm), "frequency_khz": float(frequency_khz), **values},
                     written)  # fmt: skip
        return
    rows = [
        ("cutoff frequency", f"{values['cutoff_khz']:.4f}", "kHz"),
        ("phase velocity", f"{values['phase_velocity_m_s']:.2f}", "m/s"),
        ("group velocity (exact)", f"{values['group_velocity_m_s']:.2f}", "m/s"),
        ("wavelength", f"{values['wavelength_mm']:.3f}", "mm"),
        ("wavenumber", f"{values['wavenumber_rad_m']:.3f}", "rad/m"),
    ]
    title = f"{m} in a {thickness_mm:g} mm plate at {frequency_khz:g} kHz (c_T = {cT:g} m/s)"
    _print_table(title, ("quantity", "value", "unit"), rows)
    if plot is not None:
        _out(f"figure: {written}")


@app.command()
def directivity(
    rows: Annotated[int, typer.Option("--rows", help="Number of PPM magnet rows.")] = 6,
    frequency_khz: FrequencyOpt = 227.0,
    thickness_mm: ThicknessOpt = 10.0,
    aperture_mm: Annotated[float, typer.Option("--aperture-mm", help="Row length across the wave axis [mm].")] = 20.0,
    period_mm: Annotated[
        Optional[float], typer.Option("--period-mm", help="Magnet period [mm]; default: the mode's wavelength (matched).")
    ] = None,
    mode: ModeOpt = "SH1",
    shear_velocity_m_s: ShearOpt = 3200.0,
    json_out: JsonOpt = False,
    plot: PlotOpt = None,
):
    """Analytic PPM EMAT directivity D(theta) and its half-power beam width.

    Example: gwmap directivity --rows 6 --frequency-khz 227 --thickness-mm 10
    """
    import numpy as np

    from . import units
    from .physics import PPMEmat, wavelength, wavenumber

    m, d, f, cT = _physics_inputs(mode, thickness_mm, frequency_khz, shear_velocity_m_s)
    if not 1 <= rows <= 1000:
        raise GwmapError(f"--rows={rows} must be between 1 and 1000")
    _check_number("--aperture-mm", aperture_mm, high=1e4)
    _check_number("--period-mm", period_mm, high=1e4)
    k = wavenumber(m, f, d, cT)
    period = units.mm(period_mm) if period_mm is not None else wavelength(m, f, d, cT)
    emat = PPMEmat(rows, period, units.mm(aperture_mm), units.mm(40.0))  # receivers do not enter D(theta)
    angles = np.linspace(-180.0, 180.0, 721)
    amp = emat.directivity(np.radians(angles), k, normalise=False)
    peak = float(np.max(amp))
    if not peak > 0:
        raise GwmapError("the directivity is zero at every angle; check --period-mm against the wavelength")
    amp = amp / peak
    hpbw = emat.half_power_beamwidth(k)
    hpbw_deg = float(units.to_deg(hpbw))
    written = None
    if plot is not None:
        from .plot import new_figure, plot_directivity

        fig, ax = new_figure(subplot_kw={"projection": "polar"}, figsize=(5.5, 5.5))
        plot_directivity(ax, np.radians(angles), amp, hpbw=hpbw, label="analytic D(theta)")
        ax.set_title(
            f"PPM EMAT, {rows} rows, p = {units.to_mm(period):.2f} mm, W = {aperture_mm:g} mm\n"
            f"{m} at {frequency_khz:g} kHz, {thickness_mm:g} mm plate",
            fontsize="medium",
            pad=16,
        )
        written = _save_plot(fig, plot)
    if json_out:
        doc = {
            "angles_deg": [float(a) for a in angles],
            "amplitude": [float(a) for a in amp],
            "half_power_beamwidth_deg": hpbw_deg,
            "mode": str(m),
            "frequency_khz": float(frequency_khz),
            "thickness_mm": float(thickness_mm),
            "rows": int(rows),
            "period_mm": float(units.to_mm(period)),
            "aperture_mm": float(aperture_mm),
        }
        _json_result(doc, written)
        return
    table_rows = [
        ("magnet rows", f"{rows}", ""),
        ("period", f"{units.to_mm(period):.3f}", "mm"),
        ("aperture", f"{aperture_mm:g}", "mm"),
        ("wavelength", f"{units.to_mm(2 * math.pi / k):.3f}", "mm"),
        ("half-power beam width", f"{hpbw_deg:.2f}", "deg"),
    ]
    for a in (0, 15, 30, 45, 60, 75, 90):
        i = int(np.argmin(np.abs(angles - a)))
        table_rows.append((f"D({a} deg)", f"{amp[i]:.3f}", "-"))
    _print_table(f"{m} PPM EMAT directivity at {frequency_khz:g} kHz", ("quantity", "value", "unit"), table_rows)
    if written is not None:
        _out(f"figure: {written}")


# -- scenarios and runs -----------------------------------------------------------------------

ScenarioArg = Annotated[str, typer.Argument(help="Scenario: a .yaml file or a built-in name (see `gwmap scenarios`).")]
OutOpt = Annotated[str, typer.Option("--out", help="Output folder (created if needed).")]
WorkersOpt = Annotated[
    Optional[int],
    typer.Option("--workers", help="Local worker processes (1 = in this process). Default: the faster layout for "
                 "the model: fdtd one process with a thread per core, ray one process per core."),  # fmt: skip
]
ThreadsOpt = Annotated[
    Optional[int],
    typer.Option("--threads", help="Frames run at once in each worker, one thread each (default 1 with --workers; "
                 "keep workers x threads <= cores)."),  # fmt: skip
]
ClusterOpt = Annotated[Optional[str], typer.Option("--cluster", help="Dask scheduler address, e.g. tcp://host:8786.")]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue an interrupted DIR/scans.h5, skipping finished scans.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace an existing DIR/scans.h5.")]


def _describe(path) -> str:
    """One-line description of a scenario file: its first comment, else its name."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ""
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#"):
            s = s.lstrip("#").strip().rstrip(":")
            if s:
                return s
        elif s:
            break
    for line in text.splitlines():
        if line.startswith("name:"):
            return line.split(":", 1)[1].strip()
    return ""


@app.command()
def scenarios():
    """List the built-in scenarios (use a name wherever a SCENARIO is asked for)."""
    from .scenario import builtin_scenarios

    rows = [(name, _describe(p), str(p)) for name, p in builtin_scenarios().items()]
    _print_table("Built-in scenarios", ("name", "description", "path"), rows)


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
    from .scenario import resolve_scenario
    from .simulate.acquire import acquire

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
    from . import pipeline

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
    from .scenario import resolve_scenario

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
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the PNG figures and report.md.")] = False,
):
    """Map DIR/scans.h5 and write the map files (and metrics when the geometry is known) into DIR."""
    from . import pipeline
    from .scenario import resolve_scenario

    sc = resolve_scenario(scenario) if scenario is not None else None
    d = Path(directory)
    if d.is_dir() and not os.access(d, os.W_OK | os.X_OK):
        raise GwmapError(f"{d}: the directory is not writable; gwmap map writes its map files there")
    since = time.time()
    with _interruptible("interrupted"):
        metrics = pipeline.map_directory(d, sc, figures=not no_figures)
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
    from .scenario import resolve_scenario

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


# -- entry point ------------------------------------------------------------------------------


def _usage_line(exc) -> str:
    msg = _one_line(exc.format_message())
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, _CLICK.UsageError) and ctx is not None:
        msg += f" (see '{ctx.command_path} --help')"
    return msg


def main(argv=None) -> int:
    """Entry point of the ``gwmap`` console script; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).
    """
    args = sys.argv[1:] if argv is None else list(argv)
    # gwmap runs frames in parallel itself: a multi-threaded BLAS inside a frame only
    # competes with them (OpenBLAS's waiting threads took ~20% of a core in a
    # single-threaded run). Set before NumPy loads; the user's own setting wins.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        try:
            rc = app(args=args, prog_name="gwmap", standalone_mode=False)
        finally:
            sys.stdout.flush()
    except _NO_ARGS_IS_HELP as exc:
        _out(exc.format_message())
        return 0
    except _CLICK.ClickException as exc:
        _err(f"error: {_usage_line(exc)}")
        return 2
    except _ABORT:
        _err("interrupted")
        return 130
    except GwmapError as exc:
        _err(f"error: {exc}")
        return 2
    except _Interrupted as exc:
        _err(str(exc))
        return 130
    except KeyboardInterrupt:
        _err("interrupted")
        return 130
    except BrokenPipeError:
        # the reader went away (e.g. `gwmap directivity --json | head`): stop quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except Exception as exc:
        if os.environ.get("GWMAP_DEBUG", "") not in ("", "0"):
            raise
        if isinstance(exc, OSError) and exc.filename:
            _err(f"error: {exc.filename}: {exc.strerror or exc}")
            return 2
        _err(f"internal error: {type(exc).__name__}: {exc} (please report; rerun with GWMAP_DEBUG=1 for the traceback)")
        return 1
    if rc == 130:  # typer turned a Ctrl-C outside our blocks into Exit(130)
        _err("interrupted")
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
