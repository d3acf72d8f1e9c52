"""``gwmap calibrate DIR``: chain delay, velocities and channel balance from the scan file's own shots.

The work is :func:`gwmap.calibrate.calibrate_file`; this module parses the options
in the engineer's units, prints the table (or ``--json``) and the warnings (stderr).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import GwmapError
from ._common import JsonOpt, _check_number, _err, _json_result, _print_table, app


def _scans_path(directory) -> Path:
    """DIR/scans.h5 (or DIR itself when it is a file)."""
    d = Path(directory)
    if d.is_file():
        return d
    if not d.exists():
        raise GwmapError(f"{d}: no such folder; give the folder that holds scans.h5 (gwmap import or simulate --out)")
    return d / "scans.h5"


def _rows(cal):
    """(quantity, value, uncertainty, unit, note) rows of the table, engineer's units."""
    ref, edge = cal.references, cal.edge
    us = 1e6
    rows = [
        ("chain delay (dispersion ranger)", f"{cal.chain_delay * us:.4f}", _sig(cal.chain_delay_sigma * us), "us",
         "from the edge" if edge is not None else "from the references"),
        ("chain delay (envelope ranger)", f"{cal.chain_delay_envelope * us:.4f}",
         _sig(cal.chain_delay_envelope_sigma * us), "us", ""),
        ("shear velocity c_T", f"{cal.shear_velocity:.2f}", _sig(cal.shear_velocity_sigma), "m/s",
         _vs_file(cal.shear_velocity, cal.shear_velocity_claimed)),
        ("group velocity c_g", f"{cal.group_velocity:.2f}", _sig(cal.group_velocity_sigma), "m/s",
         _vs_file(cal.group_velocity, cal.group_velocity_claimed)),
        ("plus channel gain", f"{cal.channel_gain:.4f}", _sig(cal.channel_gain_sigma), "", "relative to minus"),
        ("plus channel phase", f"{math.degrees(cal.channel_phase):+.2f}", _sig(math.degrees(cal.channel_phase_sigma)),
         "deg", "a lead > 0"),
        ("references fitted", f"{ref.n_rows}", "", "", f"misfit {100 * ref.residual:.2f} %"),
    ]  # fmt: skip
    if cal.period is not None:
        rows.append(("EMAT period (matched)", f"{cal.period * 1e3:.4f}", "", "mm",
                     f"file {cal.period_claimed * 1e3:.4f} ({100 * (cal.period / cal.period_claimed - 1):+.2f} %)"))
    if edge is not None:
        rows += [
            ("chain delay (references only)", f"{cal.references_delay * us:.4f}", "", "us", ""),
            ("c_g of c_T and thickness_m", f"{cal.group_velocity_physics:.2f}", "", "m/s", ""),
            ("edge frames", f"{len(edge.frames)}", "", "", f"edge at {edge.distance * 1e3:g} mm"),
        ]
    return rows


def _sig(value):
    """An uncertainty to two significant digits."""
    return f"{value:.2g}"


def _vs_file(value, claimed):
    return f"file {claimed:.2f} ({100 * (value / claimed - 1):+.2f} %)"


def _doc(cal, path, written):
    """The --json object (engineer's units)."""
    edge = cal.edge
    doc = {
        "file": str(path),
        "written": bool(written),
        "method": cal.method,
        "chain_delay_us": cal.chain_delay * 1e6,
        "chain_delay_sigma_us": cal.chain_delay_sigma * 1e6,
        "chain_delay_envelope_us": cal.chain_delay_envelope * 1e6,
        "chain_delay_envelope_sigma_us": cal.chain_delay_envelope_sigma * 1e6,
        "shear_velocity_m_s": cal.shear_velocity,
        "shear_velocity_sigma_m_s": cal.shear_velocity_sigma,
        "shear_velocity_file_m_s": cal.shear_velocity_claimed,
        "group_velocity_m_s": cal.group_velocity,
        "group_velocity_sigma_m_s": cal.group_velocity_sigma,
        "group_velocity_file_m_s": cal.group_velocity_claimed,
        "group_velocity_physics_m_s": cal.group_velocity_physics,
        "channel_gain_plus": cal.channel_gain,
        "channel_gain_plus_sigma": cal.channel_gain_sigma,
        "channel_phase_plus_deg": math.degrees(cal.channel_phase),
        "channel_phase_plus_sigma_deg": math.degrees(cal.channel_phase_sigma),
        "n_references": cal.references.n_rows,
        "references_residual": cal.references.residual,
        "references_chain_delay_us": cal.references_delay * 1e6,
        "references_chain_delay_envelope_us": cal.references_delay_envelope * 1e6,
        "period_matched_mm": None if cal.period is None else cal.period * 1e3,
        "period_file_mm": None if cal.period_claimed is None else cal.period_claimed * 1e3,
        "edge_mm": None if edge is None else edge.distance * 1e3,
        "edge_frames": None if edge is None else [int(k) for k in edge.frames],
        "warnings": list(cal.warnings),
    }
    return doc


@app.command()
def calibrate(
    directory: Annotated[str, typer.Argument(help="Folder holding scans.h5 (or the file itself).", metavar="DIR")],
    edge_mm: Annotated[
        Optional[float],
        typer.Option("--edge-mm", help="Distance [mm] from the EMAT centre to a straight edge on its axis in the "
                     "frames given by --frames (default: every frame); refines the chain delay and measures c_g."),
    ] = None,
    frames: Annotated[
        Optional[str],
        typer.Option("--frames", help="Frames with the edge at --edge-mm: 0:10, 3 or 0:4,9 (0-based, stop exclusive)."),
    ] = None,
    warn_percent: Annotated[
        float, typer.Option("--warn-percent", help="Warn when a measured velocity differs from the file's by more.")
    ] = 2.0,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Measure and print; leave the file unchanged.")] = False,
    json_out: JsonOpt = False,
):
    """Measure the chain delay, velocities and receiver balance from DIR/scans.h5's references (and an edge shot),
    and write them into its metadata for ranging."""  # fmt: skip
    from ..calibrate import calibrate_file

    _check_number("--edge-mm", edge_mm, high=1e5)
    _check_number("--warn-percent", warn_percent, high=100.0)
    path = _scans_path(directory)
    cal = calibrate_file(path, None if edge_mm is None else edge_mm * 1e-3, frames, warn_percent / 100.0,
                         write=not dry_run)  # fmt: skip
    for line in cal.warnings:
        _err(f"warning: {line}")
    if json_out:
        _json_result(_doc(cal, path, not dry_run))
        return
    title = f"{path}: calibration ({cal.method})" + ("" if not dry_run else ", not written (--dry-run)")
    _print_table(title, ("quantity", "value", "± 1 sigma", "unit", "note"), _rows(cal), right=("value", "± 1 sigma"))
