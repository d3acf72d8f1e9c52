"""Matplotlib figures of the guided-wave mapping chain.

Every plotting function takes a matplotlib ``Axes`` first, draws on it and
returns a ``dict`` of the artists it made (keys documented per function).
pyplot is never used: figures are plain :class:`matplotlib.figure.Figure`
objects from :func:`new_figure`, written by :func:`save_figure`, so importing
this module changes neither the backend nor any global matplotlib state.

Arguments are SI (m, s, Hz, rad); axes are labelled in engineer's units (mm,
us, kHz, deg, m/s). Apart from :mod:`gwmap.physics` (dispersion curves) every
function takes plain NumPy arrays. The figures follow the reference work:
Figs. 4/10 scenario and path, 6 dispersion, 7/9 directivity, 8 echo
envelopes, 11 occupancy map.
"""

from io import BytesIO
import math
import os
from pathlib import Path
import tempfile

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from .errors import GwmapError
from .physics import SHMode, cutoff_frequency, group_velocity, wavelength
from .units import to_deg, to_khz, to_mm, to_us

__all__ = [
    "new_figure",
    "save_figure",
    "plot_dispersion",
    "plot_directivity",
    "plot_scenario",
    "plot_ascan",
    "plot_echo_envelopes",
    "plot_range_fit",
    "plot_map",
]

#: NMSE goodness of fit of the reference work (its Sec. IV).
REFERENCE_NMSE = 0.78

#: Colour of each receiver side, shared by A-scans, envelopes and echoes.
_SIDE_COLOUR = {-1: "tab:blue", 1: "tab:orange"}


# -- figures ---------------------------------------------------------------------------


def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8), subplot_kw=None, *, layout="constrained"):
    """Make a figure and its axes without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        Grid of subplots.
    figsize : (2,) tuple of float
        Figure size [inch].
    subplot_kw : dict, optional
        Passed to ``Figure.subplots``; ``{"projection": "polar"}`` for
        :func:`plot_directivity`.
    layout : str or None
        Figure layout engine; ``"constrained"`` (default) also handles polar
        axes and colorbars without warnings.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : Axes or ndarray of Axes
        A single Axes for a 1 x 1 grid, else as ``Figure.subplots`` with
        ``squeeze=True``.
    """
    fig = Figure(figsize=figsize, layout=layout)
    axes = fig.subplots(nrows, ncols, subplot_kw=subplot_kw, squeeze=True)
    return fig, axes


def save_figure(fig, path, dpi=150):
    """Write ``fig`` as a PNG, atomically.

    The image is rendered to memory first, then written to a temporary file in
    the target directory and moved over ``path`` with :func:`os.replace`, so
    a reader never sees a half-written file. Missing parent directories are
    created.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Target file; its suffix must be ``.png``.
    dpi : float
        Resolution [dots per inch].

    Returns
    -------
    pathlib.Path
        The written file.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise GwmapError(f"figure path {str(path)!r} must end in .png (save_figure writes PNG)")
    dpi = _positive("dpi", dpi)
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    data = buf.getvalue()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


# -- validation helpers -------------------------------------------------------------------


def _array(name, value, ndim=None, shape=None):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GwmapError(f"{name} must be an array of numbers ({exc})") from None
    if ndim is not None and a.ndim != ndim:
        raise GwmapError(f"{name} must have {ndim} dimension(s), got shape {a.shape}")
    if shape is not None:
        for i, n in enumerate(shape):
            if n is not None and a.shape[i] != n:
                raise GwmapError(f"{name} has shape {a.shape}; axis {i} must have length {n}")
    return a


def _points(name, value, min_points=1):
    """(n, 2) float array of finite points [m]."""
    a = _array(name, value, ndim=2, shape=(None, 2))
    if a.shape[0] < min_points:
        raise GwmapError(f"{name} needs at least {min_points} points, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        raise GwmapError(f"{name} contains NaN or infinite coordinates")
    return a


def _positive(name, value, allow_zero=False):
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``)."""
    v = float(value)
    if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise GwmapError(f"{name}={value!r} must be a finite number {'>=' if allow_zero else '>'} 0")
    return v


def _centroid(poly):
    """Area centroid of a simple polygon (n, 2); the vertex mean if degenerate."""
    x, y = poly[:, 0], poly[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-30:
        return poly.mean(axis=0)
    return np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6.0 * area)


def _legend(ax, **kw):
    """Legend at a fixed place (``loc="best"`` can warn on large data)."""
    kw.setdefault("loc", "upper right")
    kw.setdefault("fontsize", "small")
    return ax.legend(**kw)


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
    op = None
    if operating is not None:
        try:
            op_mode, op_f = operating
        except (TypeError, ValueError):
            raise GwmapError(f"operating={operating!r} must be (mode, frequency [Hz])") from None
        op_mode = SHMode.parse(op_mode)
        op_f = float(op_f)
        op = (op_mode, op_f, wavelength(op_mode, op_f, thickness, cT),
              group_velocity(op_mode, op_f, thickness, cT))
    if f_max is None:
        base = max(max(cutoffs.values()), cT / (2 * thickness), op[1] if op else 0.0)
        f_max = 1.5 * base
    f_max = _positive("f_max [Hz]", f_max)
    if wavelength_max is None:
        wavelength_max = max(10 * thickness, 3 * op[2] if op else 0.0)

    u = np.linspace(0.0, 1.0, int(n_points) + 1)[1:] ** 2
    lam_lines, cg_lines, cut_lines, cut_texts = [], [], [], []
    for n in orders:
        fc = cutoffs[n]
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

    op_artists = []
    if op:
        m, f, lam, cg = op
        (p1,) = ax_wavelength.plot(to_khz(f), to_mm(lam), "k*", markersize=11, linestyle="none",
                                   label=f"{m} at {to_khz(f):.0f} kHz: \u03bb = {to_mm(lam):.1f} mm")
        (p2,) = ax_group.plot(to_khz(f), cg, "k*", markersize=11, linestyle="none",
                              label=f"{m} at {to_khz(f):.0f} kHz: c_g = {cg:.0f} m/s (exact)")
        op_artists = [p1, p2]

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
    _legend(ax_wavelength, loc="center right")
    if op_artists:  # the modes share colours with the wavelength legend
        _legend(ax_group, handles=[op_artists[1]], loc="upper left")
    else:
        _legend(ax_group, loc="upper left", ncols=len(cg_lines))
    return {"wavelength": lam_lines, "group": cg_lines, "cutoffs": cut_lines,
            "cutoff_labels": cut_texts, "operating": op_artists}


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


# -- scenario and robot path (Figs. 4, 10) -------------------------------------------------


def plot_scenario(
    ax,
    outline,
    holes=(),
    wall_loss=(),
    path=None,
    probe_positions=None,
    probe_angles=None,
    receiver_offset=None,
    every=1,
    *,
    arrow_length=None,
):
    """Plate geometry, robot path and EMAT poses, top view (paper Figs. 4 and 10).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    outline : (n, 2) array_like of float
        Plate outline [m] (closed implicitly); filled light grey.
    holes : sequence of (k, 2) array_like of float
        Through holes [m]; white with a black edge.
    wall_loss : sequence of ((k, 2) array_like, float)
        Wall-loss regions: polygon [m] and remaining thickness [m]; hatched
        orange, labelled with the thickness in mm.
    path : (m, 2) array_like of float, optional
        Robot path polyline [m].
    probe_positions : (p, 2) or (p, 3) array_like of float, optional
        EMAT centres [m]; a third column is taken as the wave-axis angle
        [rad] when ``probe_angles`` is not given.
    probe_angles : float or (p,) array_like of float, optional
        Wave-axis angle of each pose, counter-clockwise from +x [rad]. Each
        drawn pose is a pair of arrows along the axis: filled towards the
        + receiver side, hollow towards the - side (the EMAT is bidirectional).
    receiver_offset : float, optional
        Receiver distance s from the EMAT centre along the axis [m]; the two
        receivers are drawn as dots (filled: + side, hollow: - side).
    every : int
        Draw every ``every``-th pose (and receiver pair).
    arrow_length : float, optional
        Length of each arrow [m]; default 4 % of the outline's larger extent.

    Returns
    -------
    dict
        ``"plate"``: Polygon; ``"holes"``: list of Polygon; ``"wall_loss"``:
        list of Polygon; ``"wall_loss_labels"``: list of Text; ``"path"``:
        Line2D or None; ``"probes"``: list of Quiver (+ side, - side) or of one
        Line2D of centres without angles; ``"receivers"``: list of Line2D
        (- side, + side); ``"legend"``: Legend.
    """
    plate = _points("outline", outline, min_points=3)
    out = {"holes": [], "wall_loss": [], "wall_loss_labels": [], "path": None,
           "probes": [], "receivers": []}
    out["plate"] = ax.add_patch(Polygon(to_mm(plate), closed=True, facecolor="0.85",
                                        edgecolor="black", linewidth=1.0, label="plate", zorder=1))
    for i, h in enumerate(holes):
        hole = _points(f"holes[{i}]", h, min_points=3)
        out["holes"].append(ax.add_patch(Polygon(
            to_mm(hole), closed=True, facecolor="white", edgecolor="black", linewidth=1.0,
            label="hole" if i == 0 else "_nolegend_", zorder=2)))
    for i, item in enumerate(wall_loss):
        try:
            poly, t = item
        except (TypeError, ValueError):
            raise GwmapError(f"wall_loss[{i}] must be (polygon (k, 2) [m], thickness [m])") from None
        poly = _points(f"wall_loss[{i}] polygon", poly, min_points=3)
        t = _positive(f"wall_loss[{i}] thickness [m]", t, allow_zero=True)
        out["wall_loss"].append(ax.add_patch(Polygon(
            to_mm(poly), closed=True, facecolor="orange", alpha=0.6, edgecolor="darkorange",
            hatch="//", linewidth=1.0, label="wall loss" if i == 0 else "_nolegend_", zorder=2)))
        cx, cy = to_mm(_centroid(poly))
        out["wall_loss_labels"].append(ax.text(cx, cy, f"{to_mm(t):.1f} mm", ha="center",
                                               va="center", fontsize="small", zorder=5))
    if path is not None:
        p = to_mm(_points("path", path))
        (out["path"],) = ax.plot(p[:, 0], p[:, 1], color="tab:blue", linewidth=1.2,
                                 label="robot path", zorder=3)

    if probe_positions is not None:
        pos = _array("probe_positions", probe_positions, ndim=2)
        if pos.shape[1] not in (2, 3):
            raise GwmapError(f"probe_positions has shape {pos.shape}; use (p, 2) or (p, 3) [m, m, rad]")
        if probe_angles is None and pos.shape[1] == 3:
            probe_angles = pos[:, 2]
        pos = pos[:, :2]
        if not np.all(np.isfinite(pos)):
            raise GwmapError("probe_positions contains NaN or infinite coordinates")
        if not (isinstance(every, (int, np.integer)) and every >= 1):
            raise GwmapError(f"every={every!r} must be an integer >= 1")
        sel = np.arange(0, pos.shape[0], int(every))
        c = pos[sel]
        if probe_angles is None:
            if receiver_offset is not None:
                raise GwmapError("receiver_offset needs the wave-axis angles: give probe_angles "
                                 "or (p, 3) probe_positions")
            (dots,) = ax.plot(*to_mm(c).T, "r.", linestyle="none", label="EMAT position", zorder=4)
            out["probes"].append(dots)
        else:
            ang = np.broadcast_to(_array("probe_angles", probe_angles), (pos.shape[0],))
            if not np.all(np.isfinite(ang)):
                raise GwmapError("probe_angles contains NaN or infinite values")
            u = np.column_stack([np.cos(ang[sel]), np.sin(ang[sel])])
            if arrow_length is None:
                arrow_length = 0.04 * float(np.ptp(plate, axis=0).max())
            L = to_mm(float(arrow_length))
            cm = to_mm(c)
            q_kw = dict(angles="xy", scale_units="xy", scale=1.0, width=0.004, zorder=4)
            qp = ax.quiver(cm[:, 0], cm[:, 1], L * u[:, 0], L * u[:, 1], color="red",
                           label="EMAT wave axis (+ side)", **q_kw)
            qm = ax.quiver(cm[:, 0], cm[:, 1], -L * u[:, 0], -L * u[:, 1], color="white",
                           edgecolor="red", linewidth=0.6, label="EMAT wave axis (- side)", **q_kw)
            out["probes"] = [qp, qm]
            if receiver_offset is not None:
                s = _positive("receiver_offset [m]", receiver_offset)
                for side, face in ((-1, "white"), (1, "black")):
                    r = to_mm(c + side * s * u)
                    (dots,) = ax.plot(r[:, 0], r[:, 1], "o", markersize=3, markerfacecolor=face,
                                      markeredgecolor="black", markeredgewidth=0.6,
                                      linestyle="none", zorder=5,
                                      label=f"receiver {'+' if side > 0 else '-'}")
                    out["receivers"].append(dots)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    out["legend"] = _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small")
    return out


# -- signals (Fig. 8) ---------------------------------------------------------------------


def plot_ascan(ax, t, samples, labels=("receiver -", "receiver +")):
    """Received A-scans versus time.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : (n,) array_like of float
        Sample times [s].
    samples : (m, n) array_like of float
        One row per receiver (default two rows: - side, + side), any unit
        (drawn as arbitrary units).
    labels : sequence of str, length m
        Legend label of each row.

    Returns
    -------
    dict
        ``"lines"``: list of Line2D, one per row; ``"legend"``: Legend.
    """
    t = _array("t", t, ndim=1)
    x = _array("samples", samples)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != t.size:
        raise GwmapError(f"samples has shape {x.shape}; it must be (m, {t.size}) to match t")
    labels = list(labels)
    if len(labels) != x.shape[0]:
        raise GwmapError(f"labels has {len(labels)} entries for {x.shape[0]} rows of samples")
    colours = [_SIDE_COLOUR[-1], _SIDE_COLOUR[1]] if x.shape[0] == 2 else [None] * x.shape[0]
    lines = []
    for row, lab, col in zip(x, labels, colours):
        (ln,) = ax.plot(to_us(t), row, label=lab, color=col, linewidth=0.8)
        lines.append(ln)
    ax.set_xlabel("Time [us]")
    ax.set_ylabel("Amplitude [a.u.]")
    ax.grid(True, linewidth=0.3)
    return {"lines": lines, "legend": _legend(ax)}


def _echo_fields(e):
    """(time [s], side, amplitude, range [m]) of an echo object or tuple."""
    def attr(names):
        for n in names:
            if hasattr(e, n):
                return getattr(e, n)
        raise AttributeError(names[0])
    try:
        fields = (attr(("time", "tof", "t")), attr(("side",)),
                  attr(("amplitude", "amp", "peak")), attr(("range", "range_m", "distance")))
    except AttributeError:
        try:
            fields = tuple(e)[:4]
            if len(fields) != 4:
                raise ValueError
        except (TypeError, ValueError):
            raise GwmapError(f"echo {e!r} must be (time [s], side +-1, amplitude, range [m]) "
                             "or have those attributes") from None
    t, side, amp, rng = fields
    side = int(np.sign(side)) if side is not None else 0
    if side not in (-1, 1):
        raise GwmapError(f"echo {e!r}: side must be +1 or -1")
    return float(t), side, (np.nan if amp is None else float(amp)), float(rng)


def plot_echo_envelopes(ax, t, envelopes, echoes=(), direct_end=None):
    """Envelopes of the cross-correlated receiver signals with picked echoes (paper Fig. 8).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : (n,) array_like of float
        Lag times [s].
    envelopes : (2, n) array_like of float
        Hilbert envelopes of the cross-correlation with the excitation, row 0
        the - receiver, row 1 the + receiver.
    echoes : iterable
        Picked echoes, each a tuple ``(time [s], side +-1, amplitude, range [m])``
        or an object with attributes ``time`` (or ``tof``), ``side``,
        ``amplitude`` and ``range``. A NaN/None amplitude is read off that
        side's envelope. Marked in the side's colour and annotated with the
        range in mm.
    direct_end : float, optional
        End of the direct wave [s]; ``[t[0], direct_end]`` is shaded as the
        dead zone (the first arrival is not an echo).

    Returns
    -------
    dict
        ``"lines"``: two Line2D (- , +); ``"echoes"``: dict side -> Line2D of
        markers; ``"labels"``: list of Text; ``"dead_zone"``: Patch (from
        ``axvspan``) or None;
        ``"legend"``: Legend.
    """
    t = _array("t", t, ndim=1)
    env = _array("envelopes", envelopes, ndim=2, shape=(2, t.size))
    lines = []
    for row, side in zip(env, (-1, 1)):
        (ln,) = ax.plot(to_us(t), row, color=_SIDE_COLOUR[side], linewidth=1.0,
                        label=f"receiver {'+' if side > 0 else '-'}")
        lines.append(ln)
    dead = None
    if direct_end is not None:
        dead = ax.axvspan(to_us(t[0]), to_us(float(direct_end)), color="0.5", alpha=0.2,
                          label="direct wave (not an echo)")
    picked = {-1: [], 1: []}
    for e in echoes:
        te, side, amp, rng = _echo_fields(e)
        if not math.isfinite(amp):
            amp = float(np.interp(te, t, env[0 if side < 0 else 1]))
        picked[side].append((te, amp, rng))
    markers, texts = {}, []
    for side, rows in picked.items():
        if not rows:
            continue
        arr = np.array(rows)
        sign = "+" if side > 0 else "-"
        (m,) = ax.plot(to_us(arr[:, 0]), arr[:, 1], linestyle="none", marker="v" if side > 0 else "^",
                       markersize=7, markerfacecolor=_SIDE_COLOUR[side], markeredgecolor="black",
                       label=f"echo, {sign} side", zorder=4)
        markers[side] = m
        for te, amp, rng in rows:
            texts.append(ax.annotate(f"{to_mm(rng):.0f} mm", (to_us(te), amp), xytext=(0, 7),
                                     textcoords="offset points", ha="center", fontsize="x-small",
                                     color=_SIDE_COLOUR[side]))
    ax.set_xlabel("Time [us]")
    ax.set_ylabel("Envelope [a.u.]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, linewidth=0.3)
    return {"lines": lines, "echoes": markers, "labels": texts, "dead_zone": dead,
            "legend": _legend(ax)}


# -- evaluation ---------------------------------------------------------------------------


def plot_range_fit(ax, reference, estimate, nmse=None, on_axis=None, on_axis_nmse=None):
    """Estimated versus reference range per scan, with the NMSE fit in the title.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    reference : (n,) array_like of float
        Reference range [m] (EMAT centre to the first boundary along the
        axis); NaN where there is none.
    estimate : (n,) array_like of float
        Estimated range [m] (the first echo); NaN where no echo was found (not
        drawn, counted in the legend).
    nmse : float, optional
        Goodness of fit of ``estimate``; if None it is computed here with the
        same formula over the pairs that have both values.
    on_axis : (n,) array_like of float, optional
        A second estimate [m], the on-axis estimator (NaN where it abstains):
        drawn over the first echo, and its fit leads the title.
    on_axis_nmse : float, optional
        Its goodness of fit (computed here if None).

    Returns
    -------
    dict
        ``"reference"``, ``"estimate"`` (and ``"on_axis"``): Line2D; ``"title"``:
        Text; ``"legend"``: Legend.
    """
    from .evaluate import range_fit_nmse  # the one definition (DESIGN.md section 4)

    ref = _array("reference", reference, ndim=1)
    est = _array("estimate", estimate, ndim=1)
    if ref.shape != est.shape:
        raise GwmapError(f"reference {ref.shape} and estimate {est.shape} must have the same shape")
    if nmse is None:
        nmse = range_fit_nmse(ref, est)

    def fmt(v):
        return "n/a" if v is None or not math.isfinite(float(v)) else f"{float(v):.2f}"

    idx = np.arange(ref.size)
    found = int(np.isfinite(est).sum())
    # markers, not a line: consecutive entries alternate sides and directions
    (lr,) = ax.plot(idx, to_mm(ref), linestyle="none", marker="_", markersize=5, color="black", label="reference")
    out = {"reference": lr}
    if on_axis is None:
        (le,) = ax.plot(idx, to_mm(est), linestyle="none", marker=".", color="tab:red",
                        label=f"estimate ({found} of {ref.size})")  # fmt: skip
        title = f"Range fit NMSE = {fmt(nmse)} (reference work: {REFERENCE_NMSE:.2f})"
    else:
        axis = _array("on_axis", on_axis, ndim=1)
        if axis.shape != ref.shape:
            raise GwmapError(f"reference {ref.shape} and on_axis {axis.shape} must have the same shape")
        if on_axis_nmse is None:
            on_axis_nmse = range_fit_nmse(ref, axis)
        (le,) = ax.plot(idx, to_mm(est), linestyle="none", marker="o", markersize=3, markerfacecolor="none",
                        color="0.6", label=f"first echo ({found} of {ref.size})")  # fmt: skip
        (la,) = ax.plot(idx, to_mm(axis), linestyle="none", marker=".", color="tab:red",
                        label=f"on-axis estimate ({int(np.isfinite(axis).sum())} of {ref.size})")  # fmt: skip
        out["on_axis"] = la
        title = (f"Range fit NMSE = {fmt(on_axis_nmse)} on-axis, {fmt(nmse)} first echo "
                 f"(reference work: {REFERENCE_NMSE:.2f})")  # fmt: skip
    out["estimate"] = le
    out["title"] = ax.set_title(title, fontsize="medium")
    ax.set_xlabel("Scan index [-]")
    ax.set_ylabel("Range [mm]")
    ax.grid(True, linewidth=0.3)
    out["legend"] = _legend(ax, loc="best")
    return out


# -- occupancy map (Fig. 11) --------------------------------------------------------------


def plot_map(ax, probability, extent, occupied_threshold=0.65, path=None, true_boundary=None):
    """Occupancy-probability map with occupied cells, path and true boundary (paper Fig. 11).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    probability : (ny, nx) array_like of float
        Occupancy probability in [0, 1], indexed ``[iy, ix]`` with cell
        ``[0, 0]`` at the lower left; NaN is drawn transparent. Grey scale:
        free white, unknown (0.5) grey, occupied black.
    extent : (4,) array_like of float
        ``(xmin, xmax, ymin, ymax)`` of the grid's outer cell edges [m].
    occupied_threshold : float
        Cells with p > threshold are overlaid in yellow (nav2's
        ``occupied_thresh`` 0.65 by default).
    path : (m, 2) array_like of float, optional
        Robot path [m], drawn red.
    true_boundary : sequence of (k, 2) array_like of float, optional
        True boundary rings or polylines [m], drawn as thin cyan lines.

    Returns
    -------
    dict
        ``"image"``: AxesImage of the probability (pass to
        ``fig.colorbar``); ``"occupied"``: AxesImage of the overlay;
        ``"path"``: Line2D or None; ``"boundary"``: LineCollection or None.
    """
    p = _array("probability", probability, ndim=2)
    ext = _array("extent", extent, ndim=1, shape=(4,))
    if not (np.all(np.isfinite(ext)) and ext[0] < ext[1] and ext[2] < ext[3]):
        raise GwmapError(f"extent={tuple(ext)} must be finite (xmin, xmax, ymin, ymax) with min < max [m]")
    if not 0.0 <= occupied_threshold <= 1.0:
        raise GwmapError(f"occupied_threshold={occupied_threshold!r} must be in [0, 1]")
    ext_mm = tuple(float(v) for v in to_mm(ext))
    im = ax.imshow(p, origin="lower", extent=ext_mm, cmap="gray_r", vmin=0.0, vmax=1.0,
                   interpolation="nearest", zorder=1)
    rgba = np.zeros(p.shape + (4,))
    occ = np.nan_to_num(p, nan=0.0) > occupied_threshold
    rgba[occ] = (1.0, 0.9, 0.0, 1.0)
    occ_im = ax.imshow(rgba, origin="lower", extent=ext_mm, interpolation="nearest", zorder=2)
    out = {"image": im, "occupied": occ_im, "path": None, "boundary": None}
    if true_boundary is not None:
        segs = [to_mm(_points(f"true_boundary[{i}]", b, min_points=2))
                for i, b in enumerate(true_boundary)]
        if segs:
            lc = LineCollection(segs, colors="cyan", linewidths=0.8, zorder=3, label="true boundary")
            out["boundary"] = ax.add_collection(lc, autolim=False)
    if path is not None:
        pm = to_mm(_points("path", path))
        (out["path"],) = ax.plot(pm[:, 0], pm[:, 1], color="red", linewidth=1.0,
                                 label="robot path", zorder=4)
    ax.set_xlim(ext_mm[0], ext_mm[1])
    ax.set_ylim(ext_mm[2], ext_mm[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Occupancy map (yellow: p > {occupied_threshold:g})", fontsize="medium")
    return out
