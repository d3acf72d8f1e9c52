"""Inter-receiver delay of each echo: the path difference Delta = 2 s cos(theta)
between the receiver on the echo's side and the other one."""

import math

import numpy as np

from ..signal import refine_peaks

__all__ = ["pair_delays"]


def pair_delays(g, x, frame, channel, near_path, receiver_offset, k0, half_window, lag_low=1.1, lag_high=0.3):
    """Inter-receiver delay of each echo, in path length, from the complex path-domain signals.

    An echo from bearing theta off the wave axis (its side's half) reaches the
    receiver on its own side at path x0 and the other receiver, 2 s farther
    along the axis, at x0 + Delta with Delta = 2 s cos(theta) in the far field
    (exactly 2 s for any reflector on the axis: for a point on the axis at
    range R the paths are 2R - s and 2R + s, and a wall normal to the axis is
    the same through its image source). Delta is found in two stages:

    * coarse: the lag L maximising the correlation of the two envelopes,
      near-receiver window ``x0 +- half_window`` against the far receiver, with
      L in [2 s - 1.1 lambda, 2 s + 0.3 lambda] (bearings up to ~41 deg: wider
      bearings are outside every usable beam, and searching past 2 s would lock
      onto the next echo);
    * fine: the phase of the complex correlation at the coarse lag. Both
      channels carry the carrier e^{i k0 x} in the (dispersion-compensated)
      path domain, so arg C(L) = k0 (Delta - L) modulo 2 pi; the cycle is the
      one nearest the coarse lag.

    Parameters
    ----------
    g : (n, 2, m) ndarray of complex  path-domain signals of the two receivers
        [minus, plus], the direct wave removed
    x : (m,) ndarray of float  uniform path-length grid [m]
    frame : (k,) ndarray of int  frame of each echo
    channel : (k,) ndarray of int  0 for an echo from the - side, 1 for the + side
    near_path : (k,) ndarray of float  path x0 of each echo on its own side's receiver [m]
    receiver_offset : float  s [m]
    k0 : float  carrier wavenumber in the path domain [rad/m]
    half_window : float  half-length of the correlation window [m]
    lag_low, lag_high : float  the lag search runs over [2 s - lag_low lambda,
        2 s + lag_high lambda] [wavelengths]

    Returns
    -------
    (k,) ndarray of float  Delta [m]; NaN where it cannot be measured (window
    past the record, envelopes best matched at the lower search bound)
    """
    g = np.asarray(g)
    x = np.asarray(x, dtype=float)
    dx = x[1] - x[0]
    lam = 2 * math.pi / k0
    s = receiver_offset
    lags = np.arange(math.floor((2 * s - lag_low * lam) / dx), math.ceil((2 * s + lag_high * lam) / dx) + 1)
    lags = lags[lags > 0]
    hw = max(1, round(half_window / dx))
    out = np.full(len(frame), np.nan)
    m = len(x)
    for q, (f, c, x0) in enumerate(zip(frame, channel, near_path)):
        i0 = round((x0 - x[0]) / dx)
        i = np.arange(i0 - hw, i0 + hw + 1)
        if i[0] < 0 or i[-1] + lags[-1] >= m:
            continue
        gn = g[f, c, i]
        gf = g[f, 1 - c][i[:, None] + lags[None, :]]  # (window, lags)
        an, af = np.abs(gn), np.abs(gf)
        norm = np.sqrt(np.sum(an**2) * np.sum(af**2, axis=0))
        if not np.all(norm > 0):
            continue
        ce = (an @ af) / norm
        b = int(np.argmax(ce))
        if b == 0:
            continue  # best below 2 s cos(41 deg): an overlapping echo, or outside any usable beam
        # at the upper bound a following echo pulls the envelope match late; the
        # nearest carrier cycle is then still the one within 0.8 lambda above 2 s
        pos = refine_peaks(ce, np.array([b]))[0] if b < len(lags) - 1 else np.array([float(b)])
        coarse = (lags[0] + float(pos[0])) * dx
        bb = round(float(pos[0]))
        ph = float(np.angle(np.sum(gn * np.conj(gf[:, bb]))))
        fine = lags[bb] * dx + ph / k0
        fine += lam * round((coarse - fine) / lam)
        out[q] = fine
    return out
