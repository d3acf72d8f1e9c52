"""What every ``gwmap`` command shares: the typer app, printing, option types, the entry point.

The command modules (:mod:`.physics`, :mod:`.info`, :mod:`.run`) register their
commands on :data:`app`; :func:`main` turns every way a command can fail into an
exit code and one line on stderr (see the exit codes in :mod:`gwmap.cli`).
"""

from __future__ import annotations

from contextlib import contextmanager
import json
import math
import os
from pathlib import Path
import sys
import time
import warnings
from typing import Annotated, Optional

import typer

from .. import __version__
from ..errors import GwmapError

__all__ = ["app", "main"]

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


# -- options more than one command module takes ----------------------------------------------

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")]
PlotOpt = Annotated[Optional[Path], typer.Option("--plot", help="Write the figure to this .png file.", dir_okay=False)]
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


# -- small helpers (parsing and printing only) ---------------------------------------------


def _one_line(text) -> str:
    """``text`` folded onto one line."""
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr, like the errors."""
    _err(f"warning: {_one_line(message)}")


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
    from ..plot import save_figure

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
    from ..simulate.executors import default_workers, make_executor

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
    from ..report import metrics_rows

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

    Returns
    -------
    int
        0 on success, 1 for an internal error, 2 for bad input (a MemoryError
        included: the input asks for more than the machine has), 130 when
        interrupted, 141 when the reader of stdout went away.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    # gwmap runs frames in parallel itself: a multi-threaded BLAS inside a frame only
    # competes with them (OpenBLAS's waiting threads took ~20% of a core in a
    # single-threaded run). Set before NumPy loads; the user's own setting wins.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # NumPy asks the kernel for transparent huge pages on every array of 4 MB or more
    # (madvise). Where the first touch of a huge page is slow (a virtual machine with
    # THP defrag on madvise: on the 2-core development VM 1 GiB of fresh array took
    # 8.7 s to fill with them, 0.36 s without), every large array a command allocates
    # pays it: `gwmap import` of 10,032 frames (128 MB of samples) took 2.3 s with
    # them and 0.42 s without. gwmap streams its large arrays once, where huge pages
    # buy little. Also read when NumPy loads; the user's own setting wins.
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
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
    except MemoryError as exc:
        # numpy says which array did not fit ("Unable to allocate 1.5 TiB for an array with shape ...")
        detail = f" ({_one_line(exc)})" if str(exc) else ""
        _err(f"error: not enough memory for this command{detail}; use a coarser mapping.resolution_mm, a smaller "
             "plate or a shorter simulation.duration_us, or run it on a machine with more memory")  # fmt: skip
        return 2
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
