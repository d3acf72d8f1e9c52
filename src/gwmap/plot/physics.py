"""Figures of the wave physics: SH dispersion (paper Fig. 6) and EMAT directivity (Figs. 7, 9)."""

import math

import numpy as np
from matplotlib.patches import Polygon

from ..errors import GwmapError
from ..physics import SHMode, cutoff_frequency, group_velocity, wavelength
from ..units import to_deg, to_khz, to_mm
from ._common import _array, _legend, _positive

__all__ = ["plot_dispersion", "plot_directivity"]


# -- dispersion (Fig. 6) -----------------------------------------------------------------


def plot_dispersion(
    ax_wavelength,
    ax_group,
    material,
    thickness,
    modes=(0, 1, 2, 3),
    f_max=None,
    operating=None,
    *,
    n_points=600,
    wavelength_max=None,
):
    """Wavelength and group velocity of the SH modes versus frequency (paper Fig. 6).

    Each mode is sampled only above its cutoff (the physics functions raise
    below it), densely near the cutoff where the curves are steep. Cutoffs are
    drawn as dashed vertical lines on both axes. The values are the exact
    analytic ones (DESIGN.md §3); the reference work's GUIGUW group velocity
    at 227 kHz (2159 m/s) differs from the exact 2270 m/s.

    Parameters
    ----------
    ax_wavelength, ax_group : matplotlib.axes.Axes
        Axes for wavelength [mm] and group velocity [m/s], both over frequency
        [kHz].
    material : gwmap.physics.Material
        Only ``shear_velocity`` [m/s] is used.
    thickness : float
        Plate thickness d [m].
    modes : iterable of int or str
        Mode orders or names (``"SH1"``).
    f_max : float, optional
        Upper frequency [Hz]; default 1.5 times the largest of the highest
        cutoff, the SH1 cutoff and the operating frequency.
    operating : (mode, float), optional
        Operating point ``(mode, frequency [Hz])``; marked on both axes with
        its wavelength and group velocity in the legend. Raises
        :class:`~gwmap.errors.PhysicsError` if below that mode's cutoff.
    n_points : int
        Samples per mode curve.
    wavelength_max : float, optional
        Top of the wavelength axis [m] (wavelengths diverge at cutoff);
        default max(10 d, 3 x operating wavelength).

    Returns
    -------
    dict
        ``"wavelength"``, ``"group"``: lists of Line2D, one per mode (labelled
        ``"SH<n>"``); ``"cutoffs"``: list of vertical Line2D;
        ``"cutoff_labels"``: list of Text; ``"operating"``: list of the two
        marker Line2D (empty without ``operating``).
    """
    cT = float(material.shear_velocity)
    thickness = _positive("thickness [m]", thickness)
    orders = sorted({SHMode.parse(m).order for m in modes})
    if not orders:
        raise GwmapError("modes is empty; give at least one SH mode, e.g. modes=(0, 1)")
    cutoffs = {n: cutoff_frequency(n, thickness, cT) for n in orders}
    op = _operating_point(operating, thickness, cT)
    if f_max is None:
        base = max(max(cutoffs.values()), cT / (2 * thickness), op[1] if op else 0.0)
        f_max = 1.5 * base
    f_max = _positive("f_max [Hz]", f_max)
    if wavelength_max is None:
        wavelength_max = max(10 * thickness, 3 * op[2] if op else 0.0)

    curves = _draw_modes(ax_wavelength, ax_group, cutoffs, f_max, thickness, cT, n_points)
    op_artists = _draw_operating_point(ax_wavelength, ax_group, op) if op else []
    _finish_dispersion_axes(ax_wavelength, ax_group, thickness, cT, f_max, wavelength_max)
    _legend(ax_wavelength, loc="center right")
    if op_artists:  # the modes share colours with the wavelength legend
        _legend(ax_group, handles=[op_artists[1]], loc="upper left")
    else:
        _legend(ax_group, loc="upper left", ncols=len(curves["group"]))
    return {**curves, "operating": op_artists}


def _operating_point(operating, thickness, cT):
    """Checked operating point of :func:`plot_dispersion`.

    Parameters
    ----------
    operating : (mode, float) or None
        ``(mode, frequency [Hz])`` as given by the caller.
    thickness : float
        Plate thickness [m].
    cT : float
        Shear velocity [m/s].

    Returns
    -------
    tuple or None
        ``(SHMode, frequency [Hz], wavelength [m], group velocity [m/s])``;
        None without ``operating``.
    """
    if operating is None:
        return None
    try:
        op_mode, op_f = operating
    except (TypeError, ValueError):
        raise GwmapError(f"operating={operating!r} must be (mode, frequency [Hz])") from None
    op_mode = SHMode.parse(op_mode)
    op_f = float(op_f)
    return (op_mode, op_f, wavelength(op_mode, op_f, thickness, cT),
            group_velocity(op_mode, op_f, thickness, cT))


def _draw_modes(ax_wavelength, ax_group, cutoffs, f_max, thickness, cT, n_points):
    """Curves of each mode below ``f_max`` on both axes, with its dashed, labelled cutoff.

    Parameters
    ----------
    ax_wavelength, ax_group : matplotlib.axes.Axes
    cutoffs : dict
        Mode order -> cutoff frequency [Hz], in drawing order.
    f_max : float
        Upper frequency [Hz]; modes cut off at or above it are left out.
    thickness, cT : float
        Plate thickness [m] and shear velocity [m/s].
    n_points : int
        Samples per mode curve.

    Returns
    -------
    dict
        ``"wavelength"``, ``"group"``, ``"cutoffs"``, ``"cutoff_labels"`` as
        in :func:`plot_dispersion`.
    """
    u = np.linspace(0.0, 1.0, int(n_points) + 1)[1:] ** 2
    lam_lines, cg_lines, cut_lines, cut_texts = [], [], [], []
    for n, fc in cutoffs.items():
        if fc >= f_max:
            continue
        # quadratic spacing from just above the cutoff (u > 0 so f > fc strictly)
        f = fc + (f_max - fc) * u
        f = f[f > fc]
        name = f"SH{n}"
        (l1,) = ax_wavelength.plot(to_khz(f), to_mm(wavelength(n, f, thickness, cT)), label=name)
        (l2,) = ax_group.plot(to_khz(f), group_velocity(n, f, thickness, cT), label=name,
                              color=l1.get_color())
        lam_lines.append(l1)
        cg_lines.append(l2)
        if fc > 0:
            for ax in (ax_wavelength, ax_group):
                v = ax.axvline(to_khz(fc), color=l1.get_color(), linestyle="--", linewidth=0.8,
                               label="_nolegend_")
                cut_lines.append(v)
            t = ax_wavelength.text(to_khz(fc), 0.98, f"{name} cutoff \n{to_khz(fc):.0f} kHz ",
                                   transform=ax_wavelength.get_xaxis_transform(),
                                   fontsize="x-small", color=l1.get_color(), va="top", ha="right")
            cut_texts.append(t)
    return {"wavelength": lam_lines, "group": cg_lines, "cutoffs": cut_lines, "cutoff_labels": cut_texts}


def _draw_operating_point(ax_wavelength, ax_group, op):
    """Star markers of the operating point, its wavelength and group velocity in their labels.

    Parameters
    ----------
    ax_wavelength, ax_group : matplotlib.axes.Axes
    op : tuple
        As returned by :func:`_operating_point`.

    Returns
    -------
    list of Line2D
        The wavelength marker, then the group-velocity marker.
    """
    m, f, lam, cg = op
    (p1,) = ax_wavelength.plot(to_khz(f), to_mm(lam), "k*", markersize=11, linestyle="none",
                               label=f"{m} at {to_khz(f):.0f} kHz: \u03bb = {to_mm(lam):.1f} mm")
    (p2,) = ax_group.plot(to_khz(f), cg, "k*", markersize=11, linestyle="none",
                          label=f"{m} at {to_khz(f):.0f} kHz: c_g = {cg:.0f} m/s (exact)")
    return [p1, p2]


def _finish_dispersion_axes(ax_wavelength, ax_group, thickness, cT, f_max, wavelength_max):
    """Limits, labels, grids and titles of both dispersion axes (the legends come after).

    Parameters
    ----------
    ax_wavelength, ax_group : matplotlib.axes.Axes
    thickness, cT : float
        Plate thickness [m] and shear velocity [m/s], named in the titles.
    f_max, wavelength_max : float
        Right end of the frequency axes [Hz] and top of the wavelength axis [m].
    """
    for ax in (ax_wavelength, ax_group):
        ax.set_xlim(0.0, to_khz(f_max))
        ax.set_xlabel("Frequency [kHz]")
        ax.grid(True, linewidth=0.3)
    ax_wavelength.set_ylim(0.0, to_mm(wavelength_max))
    ax_wavelength.set_ylabel("Wavelength [mm]")
    # headroom above c_T keeps the group-velocity legend clear of the SH0 line
    ax_group.set_ylim(0.0, 1.25 * cT)
    ax_group.set_ylabel("Group velocity [m/s]")
    title = f"SH modes, {to_mm(thickness):.3g} mm plate, c_T = {cT:.0f} m/s"
    ax_wavelength.set_title(title, fontsize="medium")
    ax_group.set_title(title, fontsize="medium")


# -- directivity (Figs. 7, 9) -------------------------------------------------------------


def plot_directivity(ax, theta, amplitude, hpbw=None, label=None):
    """Polar directivity of the EMAT (paper Figs. 7 and 9).

    Call again on the same axes to overlay a second pattern (e.g. simulated
    over analytic); each call normalises its own curve to a maximum of 1.

    Parameters
    ----------
    ax : matplotlib.projections.polar.PolarAxes
        Made with ``projection="polar"``.
    theta : (n,) array_like of float
        Angle in the plate frame measured from the wave axis [rad]
        (counter-clockwise positive); drawn with 0 to the right.
    amplitude : (n,) array_like of float
        Amplitude at ``theta`` (any scale; normalised to its maximum |value|).
    hpbw : float, optional
        Full half-power beamwidth [rad] (e.g. ``PPMEmat.half_power_beamwidth``):
        shaded about both lobes (0 and 180 deg; the PPM EMAT is bidirectional)
        and given in deg in the legend.
    label : str, optional
        Legend label of the curve.

    Returns
    -------
    dict
        ``"line"``: Line2D; ``"hpbw"``: list of the two shading Polygons
        (empty without ``hpbw``); ``"legend"``: Legend or None.
    """
    if getattr(ax, "name", None) != "polar":
        raise GwmapError("plot_directivity needs polar axes: new_figure(subplot_kw={'projection': 'polar'})")
    th = _array("theta", theta, ndim=1)
    amp = np.abs(_array("amplitude", amplitude, ndim=1))
    if th.shape != amp.shape:
        raise GwmapError(f"theta {th.shape} and amplitude {amp.shape} must have the same shape")
    peak = np.nanmax(amp) if amp.size and np.any(np.isfinite(amp)) else 0.0
    if not peak > 0:
        raise GwmapError("amplitude is zero everywhere; nothing to normalise")
    (line,) = ax.plot(th, amp / peak, label=label if label is not None else "_nolegend_")
    shades = []
    if hpbw is not None:
        hpbw = _positive("hpbw [rad]", hpbw)
        if hpbw > math.pi:
            raise GwmapError(f"hpbw={hpbw!r} must be a full beamwidth in (0, pi] [rad]")
        arc = np.linspace(-hpbw / 2, hpbw / 2, 61)
        for centre, lab in ((0.0, f"HPBW {to_deg(hpbw):.1f} deg"), (math.pi, "_nolegend_")):
            t = np.concatenate([[0.0], centre + arc, [0.0]])
            r = np.concatenate([[0.0], np.ones_like(arc), [0.0]])
            patch = Polygon(np.column_stack([t, r]), closed=True, facecolor=line.get_color(),
                            alpha=0.15, edgecolor="none", label=lab)
            ax.add_patch(patch)
            shades.append(patch)
    ax.set_theta_zero_location("E")
    ax.set_theta_direction(1)
    ax.set_ylim(0.0, 1.05)
    ax.set_rlabel_position(112.5)
    ax.set_xlabel("Angle from wave axis [deg]")
    ax.set_ylabel("Normalised amplitude [-]", labelpad=28)
    handles, labels = ax.get_legend_handles_labels()
    leg = _legend(ax, loc="upper left", bbox_to_anchor=(0.85, 1.1)) if labels else None
    return {"line": line, "hpbw": shades, "legend": leg}
