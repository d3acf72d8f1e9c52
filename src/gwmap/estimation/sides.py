"""Side separation with the measured delay: drop the wrong-side residue of off-axis echoes.

Ranging separates the sides by cancelling the other receiver's copy of each echo
with a shift of exactly 2 s (:func:`gwmap.ranging._directional`). That copy
arrives 2 s cos(theta) later for an echo theta off the axis, so the shift misses
it by 2 s (1 - cos theta): for a Gaussian packet at the EMAT's wavelength and
s = 40 mm the residue is 0.25 of the echo at 8 deg and 0.82 at 15 deg, both inside
the beam. It shows as a phantom echo on the wrong side, between x0 + Delta and
x0 + 2 s in path (range about R + s).

Here every candidate on one side is tested against each echo of the other side
whose measured delay Delta (:func:`gwmap.estimation.delays.pair_delays`) is short
of 2 s and whose copy could lie under it: the candidate's channel is re-cancelled
locally with that echo's own shift Delta. A phantom vanishes; a real echo that
happens to lie there keeps its amplitude (the re-cancellation removes only the
copy of that one echo).
"""


import math

from numba import njit
import numpy as np

__all__ = ["phantom_mask"]

#: a candidate is a phantom when re-cancelling leaves less than this share of it
PHANTOM_RESIDUE = 0.25
#: [m] an echo whose delay is within this of 2 s is on the axis, where the 2 s shift
#: already cancels its copy: the residue |1 - exp(i k0 e)| = 2 pi e / lambda of a
#: shift error e is 0.03 of the echo at e = 0.1 mm (lambda = 19.9 mm), below every
#: threshold; the delay's own scatter is ~0.03 mm on clean echoes
ON_AXIS_SLACK = 0.1e-3


@njit(cache=True, nogil=True)
def _shifted(g, x, delta, k0, at):
    """g (m,) complex path-domain signal evaluated at ``at - delta`` [m], interpolated at
    baseband (the carrier e^{i k0 x} removed first, so a linear interpolation of the
    slowly varying envelope does not ripple) as ``numpy.interp`` does; zero outside x."""
    xs = at - delta
    m = x.shape[0]
    if not (x[0] <= xs <= x[m - 1]):
        return 0j
    j = min(m - 1, max(0, int((xs - x[0]) / (x[1] - x[0]))))
    while j > 0 and x[j] > xs:
        j -= 1
    while j < m - 1 and x[j + 1] <= xs:
        j += 1
    b0 = g[j] * np.exp(-1j * k0 * x[j])
    if j == m - 1 or x[j] == xs:
        return b0 * np.exp(1j * k0 * xs)
    b1 = g[j + 1] * np.exp(-1j * k0 * x[j + 1])
    step = x[j + 1] - x[j]
    re = (b1.real - b0.real) / step * (xs - x[j]) + b0.real
    im = (b1.imag - b0.imag) / step * (xs - x[j]) + b0.imag
    return complex(re, im) * np.exp(1j * k0 * xs)


def phantom_mask(frame, side, ranges, amplitude, delay, g, x, receiver_offset, k0, half_width, floor):
    """Which candidate echoes of a block are wrong-side residue (True: phantom).

    Parameters
    ----------
    frame : (k,) ndarray of int  frame of each candidate within the block (0-based)
    side : (k,) ndarray of int  +1 / -1
    ranges : (k,) ndarray of float  R = (x0 + s)/2 [m]
    amplitude : (k,) ndarray of float  peak of the side-separated envelope
    delay : (k,) ndarray of float  measured Delta [m] (NaN: unmeasured)
    g : (b, 2, m) ndarray of complex  receivers' path-domain signals [minus, plus]
    x : (m,) ndarray of float  uniform path grid [m]
    receiver_offset : float  s [m]
    k0 : float  carrier wavenumber in the path domain [rad/m]
    half_width : float  half-length [m] of the window the candidate's peak is
        looked for in (half the compressed pulse)
    floor : (k,) ndarray of float  the echo threshold of each candidate's frame

    Returns
    -------
    (k,) ndarray of bool
    """
    x = np.asarray(x, dtype=float)
    dx = x[1] - x[0]
    hw = max(1, int(round(half_width / dx)))
    frame = np.asarray(frame, dtype=np.int64)
    by_frame = np.argsort(frame, kind="stable")  # each frame's candidates, in their order
    sorted_frames = frame[by_frame]
    first, last = np.searchsorted(sorted_frames, frame, "left"), np.searchsorted(sorted_frames, frame, "right")
    return _phantoms(frame, np.asarray(side, dtype=np.int64), 2 * np.asarray(ranges, dtype=float) - receiver_offset,
                     np.asarray(amplitude, dtype=float), np.asarray(delay, dtype=float), np.ascontiguousarray(g, dtype=complex),
                     x, float(receiver_offset), float(k0), float(half_width), hw, np.asarray(floor, dtype=float),
                     by_frame, first, last)  # fmt: skip


@njit(cache=True, nogil=True)
def _phantoms(frame, side, path, amplitude, delay, g, x, s, k0, half_width, hw, floor, by_frame, first, last):
    """:func:`phantom_mask` in one compiled loop (``path`` (k,) = 2 R - s [m], ``hw`` the
    window's half-length in samples; the candidates of p's frame are
    ``by_frame[first[p]:last[p]]``, in index order)."""
    k, m = frame.shape[0], x.shape[0]
    out = np.zeros(k, np.bool_)
    for p in range(k):
        c = 1 if side[p] > 0 else 0
        i0 = int(round((path[p] - x[0]) / (x[1] - x[0])))
        lo, hi = max(0, i0 - hw), min(m, i0 + hw + 1)
        if hi <= lo:
            continue
        corrected = g[frame[p], c, lo:hi].copy()
        found = False
        for q in by_frame[first[p] : last[p]]:
            if side[q] == side[p] or not (np.isfinite(delay[q]) and delay[q] < 2 * s - ON_AXIS_SLACK):
                continue
            if not (path[q] + delay[q] - half_width <= path[p] <= path[q] + 2 * s + half_width):
                continue
            found = True
            d = delay[q]
            for w in range(hi - lo):
                xs = x[lo + w]
                a = math.sqrt(max(xs - d, 0.0) / max(xs, 1e-12))
                corrected[w] -= a * _shifted(g[frame[p], 1 - c], x, d, k0, xs)
        if not found:
            continue
        left = np.abs(corrected).max()
        # what the 2 s shift left there is the candidate; re-cancelled, a phantom is gone
        out[p] = left < max(floor[p], PHANTOM_RESIDUE * max(amplitude[p], 1e-30))
    return out
