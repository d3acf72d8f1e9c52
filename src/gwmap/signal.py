"""Time-of-flight primitives: matched filter, Hilbert envelope, sub-sample peak
refinement, and the dispersion-compensated matched filter over path length.

Pure functions on arrays (float32 or float64 in, float64 out).
"""

import math

from numba import njit
import numpy as np
import scipy.fft
from scipy.signal import fftconvolve, hilbert

from .errors import GwmapError
from .physics.stencil import stencil_wavenumber

__all__ = ["matched_filter", "envelope", "refine_peaks", "refine_peak", "correlation_envelope", "dispersion_compensation", "compensate",
           "near_field_phase"]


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


@njit(cache=True)
def refine_peak(y, i):
    """:func:`refine_peaks` at one index, for compiled loops (the same operations).

    Parameters
    ----------
    y : (n,) ndarray of float
    i : int  sample index of a local maximum

    Returns
    -------
    (pos, val) : float, float  fractional sample position and interpolated peak value
    """
    if i <= 0 or i >= y.shape[0] - 1:
        return float(i), y[i]
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    delta = 0.5 * (a - c) / den if den < 0 else 0.0
    delta = min(max(delta, -0.5), 0.5)
    return i + delta, b - 0.25 * (a - c) * delta


def dispersion_compensation(excitation, dt, n_samples, t0, chain_delay, thickness, shear_velocity, mode_order, x,
                            source_lines=None, cell=None):  # fmt: skip
    """Operator of the dispersion-compensated matched filter over path length (Wilcox 2003).

    With the spectra U(w) of a signal and S(w) of the excitation (``numpy.fft``,
    e^{-i w t} forward), the compensated analytic signal at path length x is

        G(x) = sum_{w in band} U(w) conj(S(w)) e^{-i w (t0 - tau)} e^{i k(w) x} / sum_band |S|^2

    with the exact SH_n wavenumber k(w) = sqrt(f^2 - f_c^2) 2 pi / c_T,
    f_c = n c_T / (2 d): each frequency is propagated back by its own
    wavenumber, so a packet that travelled x re-compresses at x whatever the
    dispersion. The band is f > 1.02 f_c where |S| exceeds 1e-2 of its peak. The
    chain delay tau enters as the pure phase e^{i w tau}.

    Parameters
    ----------
    excitation : (q,) ndarray of float  excitation sampled every dt from its start
    dt : float  sampling interval [s]
    n_samples : int  samples per signal (sets the FFT length, a power of 2 >= 2 n_samples)
    t0 : float  time of the signals' first sample [s]
    chain_delay : float  tau, the acquisition chain's fixed delay [s]
    thickness : float  plate thickness d [m]
    shear_velocity : float  c_T [m/s]
    mode_order : int  n of SH_n
    x : (m,) ndarray of float  path-length grid [m]
    source_lines : (xi, weights, aperture) or None
        Also undo the transducer's near field along the axis (:func:`near_field_phase`):
        axial offsets xi (J,) [m] of its source lines from its centre, their weights
        (J,), and the lines' length across the axis [m]. None (default): far field.
    cell : float or None
        The signals come from gwmap's full-wave solver with this cell [m]: k(w) is then
        the scheme's own (:func:`gwmap.physics.stencil.stencil_wavenumber`), so its
        numerical dispersion is undone too. None (default): the exact continuum.

    Returns
    -------
    nfft : int  FFT length
    band : (nfft // 2 + 1,) ndarray of bool  frequency bins used
    kernel : (n_band, m) ndarray of complex64  weight x back-propagation phase
    norm : float  1 / sum_band |S|^2 (a replica a e(t - x / c) of the excitation peaks at ~|a|)
    """
    d, cT, n = thickness, shear_velocity, mode_order
    nfft = 1 << int(math.ceil(math.log2(2 * n_samples)))
    f = np.fft.rfftfreq(nfft, dt)
    spec = np.fft.rfft(excitation, nfft)
    fc = n * cT / (2 * d)
    band = (f > fc * 1.02) & (np.abs(spec) > 1e-2 * np.abs(spec).max())
    k = 2 * np.pi * np.sqrt(np.maximum(f[band] ** 2 - fc**2, 0.0)) / cT
    if cell is not None:
        k = stencil_wavenumber(k, cell)
    w = 2 * np.pi * f[band]
    tau = chain_delay
    # matched filter, time shift to the signals' t0 and the chain delay, then
    # back-propagation by k(w) x: the phases line up where x is the path length
    weight = np.conj(spec[band]) * np.exp(-1j * w * (t0 - tau))
    # complex64: the envelope needs ~1e-4 relative accuracy, and the product in
    # :func:`compensate` is the ranging's hot spot (a survey is many frames)
    prop = np.exp(1j * np.outer(k, x))
    if source_lines is not None:
        prop = prop * np.conj(near_field_phase(k, x, *source_lines))
    kernel = (weight[:, None] * prop).astype(np.complex64)
    norm = 1.0 / float(np.sum(np.abs(spec[band]) ** 2))
    return nfft, band, kernel, norm


def near_field_phase(k, x, xi, weights, aperture=0.0):
    """Phase of a line-array transducer's on-axis response at path x relative to its far field.

    Lines at axial offsets xi_j with weights w_j (e.g. a PPM EMAT's magnet-row
    edges), each of length W across the axis, radiate to a parallel line a path x
    from the array centre as sum_j w_j e^{-i k L_j} / sqrt(L_j) with L_j = x - xi_j
    plus the two lines' mean Fresnel path W^2 / (12 L_j). The far field the
    compensation assumes is e^{-i k x} / sqrt(x) sum_j w_j e^{i k xi_j}. Near the
    array the lines nearer the far end weigh more, which puts the compressed pulse
    ahead of x, and the Fresnel term delays it by W^2 / (12 x): for the 6-row EMAT
    of period 19.9 mm and W = 20 mm the net is ~0.23 mm m / x ahead (2.3 mm of path
    at x = 0.1 m), a bias in 1/x that no constant delay removes.

    Parameters
    ----------
    k : (f,) ndarray of float  wavenumbers [rad/m]
    x : (m,) ndarray of float  path lengths [m] (taken as at least 2 max|xi| there)
    xi : (J,) array_like of float  axial line offsets [m]
    weights : (J,) array_like of float
    aperture : float  W [m]

    Returns
    -------
    (f, m) ndarray of complex  unit modulus where the far field is not nearly zero,
        smaller there (regularised by 1e-3 of the largest product)
    """
    xi = np.asarray(xi, dtype=float)
    wts = np.asarray(weights, dtype=float)
    k = np.asarray(k, dtype=float)[:, None]
    xm = np.maximum(np.asarray(x, dtype=float), 2 * np.max(np.abs(xi)))[None, :]
    near = sum(wj * np.sqrt(xm / (xm - xj)) * np.exp(1j * k * (xj - aperture**2 / (12 * (xm - xj))))
               for wj, xj in zip(wts, xi))  # fmt: skip
    far = sum(wj * np.exp(1j * k * xj) for wj, xj in zip(wts, xi))  # real for a symmetric array
    r = near * np.conj(far)
    return r / (np.abs(r) + 1e-3 * np.max(np.abs(r)))


def compensate(signals, nfft, band, kernel, norm):
    """Dispersion-compensated analytic signal over path length, (..., n) -> (..., m).

    Parameters
    ----------
    signals : (..., n) ndarray of float  signals sampled as the operator's (n <= nfft; zeros
        past the record, up to nfft, change nothing)
    nfft, band, kernel, norm : the operator from :func:`dispersion_compensation`

    Returns
    -------
    (..., m) ndarray of complex128  G(x) on the operator's path grid; its modulus
        is the compensated envelope
    """
    sig = np.asarray(signals)
    if sig.dtype != np.float32 or sig.ndim < 2:
        sig = np.asarray(sig, dtype=float)
    if sig.ndim > 1:
        # blocks of frames: a single-precision FFT, twice as fast; its round-off (~1e-7 of
        # the block's largest sample, after the reference is subtracted in float64) is
        # that of the complex64 spectrum the kernel takes anyway. A float32 block
        # (already zero-padded to nfft, by ranging) goes in as it is: the same input.
        U = scipy.fft.rfft(sig.astype(np.float32, copy=False), nfft, axis=-1)[..., band]
    else:
        U = np.fft.rfft(sig, nfft, axis=-1)[..., band].astype(np.complex64)
    if U.ndim > 2:
        # one GEMM over every row: a stacked (b, 2, f) @ (f, m) product calls the BLAS
        # once per leading index, with two rows each (~10x slower, the same bits)
        G = (U.reshape(-1, U.shape[-1]) @ kernel).reshape(U.shape[:-1] + (kernel.shape[1],))
    elif U.ndim == 2:
        G = U @ kernel
    else:
        # one trace (the chain-delay calibrations): not through the BLAS, whose threads
        # split a matrix-vector product differently with their number, so a model's
        # calibrated delay (and every map made with it) does not depend on
        # OPENBLAS_NUM_THREADS (einsum sums in one fixed order)
        G = np.einsum("f,fm->m", U, kernel)
    G = G.astype(np.complex128)
    G *= norm
    return G
