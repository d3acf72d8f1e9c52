"""Receiver signals: raw A-scans and echo envelopes with the picked echoes (paper Fig. 8)."""

import math

import numpy as np

from ..errors import GwmapError
from ..units import to_mm, to_us
from ._common import _array, _legend

__all__ = ["plot_ascan", "plot_echo_envelopes"]

#: Colour of each receiver side, shared by A-scans, envelopes and echoes.
_SIDE_COLOUR = {-1: "tab:blue", 1: "tab:orange"}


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
