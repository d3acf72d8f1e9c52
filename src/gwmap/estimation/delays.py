"""Inter-receiver delay of each echo: the path difference Delta = 2 s cos(theta)
between the receiver on the echo's side and the other one."""

import math

from numba import njit
import numpy as np

from ..signal import refine_peak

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
    frame = np.asarray(frame, dtype=np.int64)
    channel = np.asarray(channel, dtype=np.int64)
    out = np.full(len(frame), np.nan)
    if len(frame) == 0 or len(lags) == 0:
        return out
    start, best, coarse = _lag_search(np.abs(g), frame, channel, np.asarray(near_path, dtype=float), float(x[0]), float(dx),
                                      lags.astype(np.int64), int(hw))  # fmt: skip
    ok = best >= 0
    if np.any(ok):
        # the phase as numpy computes it (vectorised rounding of the complex sum and
        # the arctangent differ from a compiled loop's in the last bits)
        f, c = frame[ok, None], channel[ok, None]
        w = start[ok, None] + np.arange(2 * hw + 1)[None, :]
        lag = lags[best[ok]]
        ph = np.angle(np.sum(g[f, c, w] * np.conj(g[f, 1 - c, w + lag[:, None]]), axis=1))
        fine = lag * dx + ph / k0
        out[ok] = fine + lam * np.rint((coarse[ok] - fine) / lam)
    return out


@njit(cache=True, nogil=True)
def _lag_search(env, frame, channel, near_path, x0, dx, lags, hw):
    """The coarse stage of :func:`pair_delays` for every echo, one compiled loop.

    The envelope correlations are summed in order here (numpy summed them pairwise and
    through the BLAS); they only choose the lag and, rounded, the carrier cycle, so a
    last-bit difference could move a delay only where two lags tie exactly.

    Parameters
    ----------
    env : (n, 2, m) ndarray of float  |g|
    frame, channel : (k,) ndarray of int; near_path : (k,) ndarray of float [m]
    x0, dx : float  first sample and step of the path grid [m]
    lags : (L,) ndarray of int  lag search range [samples]; hw : int  half window [samples]

    Returns
    -------
    start : (k,) int  first sample of the near window; best : (k,) int  lag index of the
    fine stage (-1: unmeasured); coarse : (k,) float  refined envelope lag [m]
    """
    k, m, nl, nw = frame.shape[0], env.shape[2], lags.shape[0], 2 * hw + 1
    start = np.full(k, -1, np.int64)
    best = np.full(k, -1, np.int64)
    coarse = np.full(k, np.nan)
    ce = np.empty(nl)
    for q in range(k):
        f, c = frame[q], channel[q]
        lo = round((near_path[q] - x0) / dx) - hw
        if lo < 0 or lo + nw - 1 + lags[nl - 1] >= m:
            continue
        near = env[f, c, lo : lo + nw]
        nn = 0.0
        for v in near:
            nn += v * v
        ok = True
        for j in range(nl):
            far = env[f, 1 - c, lo + lags[j] : lo + lags[j] + nw]
            ff, cr = 0.0, 0.0
            for w in range(nw):
                ff += far[w] * far[w]
                cr += near[w] * far[w]
            norm = math.sqrt(nn * ff)
            if not norm > 0:
                ok = False
                break
            ce[j] = cr / norm
        b = int(np.argmax(ce)) if ok else 0
        if b == 0:
            continue  # best below 2 s cos(41 deg): an overlapping echo, or outside any usable beam
        # at the upper bound a following echo pulls the envelope match late; the
        # nearest carrier cycle is then still the one within 0.8 lambda above 2 s
        pos = refine_peak(ce, b)[0] if b < nl - 1 else float(b)
        start[q] = lo
        best[q] = round(pos)
        coarse[q] = (lags[0] + pos) * dx
    return start, best, coarse
