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


import numpy as np

__all__ = ["phantom_mask"]

#: a candidate is a phantom when re-cancelling leaves less than this share of it
PHANTOM_RESIDUE = 0.25
#: [m] an echo whose delay is within this of 2 s is on the axis, where the 2 s shift
#: already cancels its copy: the residue |1 - exp(i k0 e)| = 2 pi e / lambda of a
#: shift error e is 0.03 of the echo at e = 0.1 mm (lambda = 19.9 mm), below every
#: threshold; the delay's own scatter is ~0.03 mm on clean echoes
ON_AXIS_SLACK = 0.1e-3


def _shifted(g, x, delta, k0, xs):
    """g (m,) complex path-domain signal evaluated at xs - delta, interpolated at
    baseband (the carrier e^{i k0 x} removed first, so a linear interpolation of
    the slowly varying envelope does not ripple)."""
    base = g * np.exp(-1j * k0 * x)
    at = xs - delta
    b = np.interp(at, x, base.real, left=0.0, right=0.0) + 1j * np.interp(at, x, base.imag, left=0.0, right=0.0)
    return b * np.exp(1j * k0 * at)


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
    s = receiver_offset
    out = np.zeros(len(frame), bool)
    path = 2 * np.asarray(ranges, dtype=float) - s
    dx = x[1] - x[0]
    hw = max(1, int(round(half_width / dx)))
    for p in range(len(frame)):
        q = np.nonzero((frame == frame[p]) & (side != side[p]) & np.isfinite(delay) & (delay < 2 * s - ON_AXIS_SLACK))[0]
        q = q[(path[p] >= path[q] + delay[q] - half_width) & (path[p] <= path[q] + 2 * s + half_width)]
        if len(q) == 0:
            continue
        c = 1 if side[p] > 0 else 0
        i0 = int(round((path[p] - x[0]) / dx))
        idx = np.arange(max(0, i0 - hw), min(len(x), i0 + hw + 1))
        if len(idx) == 0:
            continue
        xs = x[idx]
        own = g[frame[p], c, idx]
        corrected = own.copy()
        for j in q:
            d = float(delay[j])
            a = np.sqrt(np.clip(xs - d, 0.0, None) / np.maximum(xs, 1e-12))
            corrected = corrected - a * _shifted(g[frame[p], 1 - c], x, d, k0, xs)
        left = float(np.abs(corrected).max())
        # what the 2 s shift left there is the candidate; re-cancelled, a phantom is gone
        before = max(float(amplitude[p]), 1e-30)
        out[p] = left < max(float(floor[p]), PHANTOM_RESIDUE * before)
    return out
