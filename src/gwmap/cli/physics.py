"""``gwmap dispersion`` and ``gwmap directivity``: one operating point, no scenario needed.

These commands import only the physics (no numba kernels), so they start quickly.
"""

from __future__ import annotations

import math
from typing import Annotated, Optional

import typer

from ..errors import GwmapError
from ._common import JsonOpt, PlotOpt, _check_number, _json_result, _out, _print_table, _save_plot, app

ModeOpt = Annotated[str, typer.Option("--mode", help="SH mode: SH0, SH1, SH2, ...")]
ThicknessOpt = Annotated[float, typer.Option("--thickness-mm", help="Plate thickness [mm].")]
FrequencyOpt = Annotated[float, typer.Option("--frequency-khz", help="Frequency [kHz].")]
ShearOpt = Annotated[float, typer.Option("--shear-velocity-m-s", help="Bulk shear velocity c_T [m/s] (mild steel 3200).")]


def _physics_inputs(mode, thickness_mm, frequency_khz, shear_velocity_m_s):
    from .. import units
    from ..physics import SHMode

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

    from .. import units
    from ..physics import cutoff_frequency, group_velocity, phase_velocity, wavelength, wavenumber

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
        from ..plot import new_figure, plot_dispersion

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


def _plot_directivity(path, theta, amp, hpbw, title):
    """Write the polar plot of ``amp`` over ``theta`` [rad] to ``path``; returns the path written."""
    from ..plot import new_figure, plot_directivity

    fig, ax = new_figure(subplot_kw={"projection": "polar"}, figsize=(5.5, 5.5))
    plot_directivity(ax, theta, amp, hpbw=hpbw, label="analytic D(theta)")
    ax.set_title(title, fontsize="medium", pad=16)
    return _save_plot(fig, path)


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

    from .. import units
    from ..physics import PPMEmat, wavelength, wavenumber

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
        title = (f"PPM EMAT, {rows} rows, p = {units.to_mm(period):.2f} mm, W = {aperture_mm:g} mm\n"
                 f"{m} at {frequency_khz:g} kHz, {thickness_mm:g} mm plate")  # fmt: skip
        written = _plot_directivity(plot, np.radians(angles), amp, hpbw, title)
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
