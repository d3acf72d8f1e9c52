"""Time-of-flight primitives: matched filter, Hilbert envelope, sub-sample peak refinement.

Pure functions on arrays (float32 or float64 in, float64 out).
"""

import numpy as np
from scipy.signal import fftconvolve, hilbert

from .errors import GwmapError

__all__ = ["matched_filter", "envelope", "refine_peaks", "correlation_envelope"]


def matched_filter(x, excitation):
    """Cross-correlation of signals with the excitation, indexed by lag.

    c[k] = sum_m x[k + m] e[m]; c[k] peaks where a replica of the excitation
    starts at sample k.

    Parameters
    ----------
    x : (..., n) ndarray of float
        Signals sampled every dt.
    excitation : (m,) ndarray of float
        Excitation sampled at the same dt from its start.

    Returns
    -------
    (..., n) ndarray of float64
    """
    x = np.asarray(x, dtype=float)
    e = np.asarray(excitation, dtype=float)
    if e.ndim != 1 or e.size == 0:
        raise GwmapError("excitation must be a non-empty 1-D array")
    full = fftconvolve(x, e[::-1].reshape((1,) * (x.ndim - 1) + (-1,)), mode="full", axes=-1)
    m = e.size
    return full[..., m - 1 : m - 1 + x.shape[-1]]


def envelope(x):
    """Hilbert envelope |x + i H(x)| along the last axis, (..., n) -> (..., n)."""
    return np.abs(hilbert(np.asarray(x, dtype=float), axis=-1))


def correlation_envelope(x, excitation):
    """Envelope of the matched-filter output, normalised by the excitation energy.

    A replica a * e(t - tau) of the excitation gives a peak of height |a| at tau.
    """
    e = np.asarray(excitation, dtype=float)
    return envelope(matched_filter(x, e)) / float(np.dot(e, e))


def refine_peaks(y, idx):
    """Sub-sample peak positions by a parabola through each peak and its neighbours.

    Parameters
    ----------
    y : (n,) ndarray of float
    idx : (k,) ndarray of int  sample indices of local maxima

    Returns
    -------
    pos : (k,) ndarray of float  fractional sample positions
    val : (k,) ndarray of float  interpolated peak values
    """
    y = np.asarray(y, dtype=float)
    idx = np.asarray(idx, dtype=np.int64)
    pos = idx.astype(float)
    val = y[idx] if idx.size else np.zeros(0)
    inner = (idx > 0) & (idx < len(y) - 1)
    i = idx[inner]
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    delta = np.clip(delta, -0.5, 0.5)
    pos[inner] = i + delta
    val = val.copy()
    val[inner] = b - 0.25 * (a - c) * delta
    return pos, val
