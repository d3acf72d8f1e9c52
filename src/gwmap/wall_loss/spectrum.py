"""Deep or shallow from the SH1 echo's spectrum: below cutoff across the band, or not.

At one frequency a region a little thicker than SH1's cutoff thickness
``d_c(f0)`` and a deeper one give the same mode ratio ``rho = |R0| / |R1|``
(10 -> 8.25 mm and 10 -> 5.15 mm both 0.32 over a 7-cycle burst at 227 kHz), and the SH1 strength
cannot part them either: a compact region of radius a returns
``g = sqrt(a / (a + R))`` of a straight edge's echo at range R (the reflected ray
tube of a convex cylinder, ``1 / rho_r = 1 / R + 2 / a`` at normal incidence:
Kline & Kay's geometrical optics), 0.39 for a = 25 mm at R = 140 mm, which is
what a shallow straight face gives. The band of the burst parts them:

* a region below the cutoff thickness at every frequency of the band reflects
  SH1 fully at all of them, ``|R1(f)| = 1``, as an edge does;
* a region above cutoff at the centre frequency is below it only at the band's
  low end, if at all: ``|R1(f)|`` falls with f (the Klein-Gordon impedance step,
  :func:`gwmap.physics.steps.step_reflection`): 10 -> 8.0 mm gives 0.60 at
  204 kHz and 0.23 at 250 kHz.

So each SH1 echo is measured twice more, in a low and a high sub-band of the
burst (:func:`sub_bands`: centred at the burst spectrum's -3 dB points, a
Gaussian of half that offset), and its high-to-low ratio ``h``, relative to
the edges' median (the EMAT's response, the dispersion and the burst cancel),
is compared with what each reading of ``rho`` predicts (:func:`band_ratio`):
the deep reading ``d2 = d1 (1 - rho) / (1 + rho)`` and the shallow one, the
``d2 > d_c`` whose ``R0 / |R1|`` is ``rho`` (:func:`shallow_thickness`).
The nearer prediction, in log ratio, wins; an echo that rises with f more than a
step below cutoff allows is none of them (:func:`deep_by_spectrum`).
"""

import dataclasses
import math

import numpy as np

from ..physics import cutoff_frequency, cutoff_thickness
from ..physics.steps import step_reflection
from ..scans.layout import ScanSet
from .classify import MIN_EDGE_ECHOES, mode_amplitudes

__all__ = ["Spectrum", "SubBands", "band_filtered", "band_mean_reflection", "band_ratio", "deep_by_spectrum",
           "shallow_thickness", "spectral_ratios", "sub_bands", "thickness_bound"]  # fmt: skip


@dataclasses.dataclass(frozen=True, eq=False)
class SubBands:
    """The two sub-bands of a burst.

    Attributes
    ----------
    low, high : float  centres [Hz]
    sigma : float  the Gaussians' standard deviation [Hz]
    freqs : (m,) ndarray of float  frequencies [Hz] of ``power``
    power : (m,) ndarray of float  the burst's power spectrum, peak 1 [-] (the weights of
        :func:`band_ratio` and :func:`band_mean_reflection`)
    """

    low: float
    high: float
    sigma: float
    freqs: np.ndarray
    power: np.ndarray


def sub_bands(excitation, dt, frequency):
    """Sub-bands at the -3 dB points of the excitation's spectrum around its peak near
    ``frequency``.

    For a Hann burst of N cycles at f0 those are ``f0 (1 +- 0.72 / N)`` (204 and
    250 kHz for 7 cycles at 227 kHz): the two still carry half the burst's peak
    power each, far enough apart for the cutoff to fall between them.

    Parameters
    ----------
    excitation : (k,) ndarray of float  the burst, sampled at dt (its mean is removed:
        a recorded excitation's offset would put the peak at 0 Hz)
    dt : float  [s]
    frequency : float  the centre frequency [Hz]; the peak is sought within a factor 2 of it

    Returns
    -------
    SubBands, or None where the spectrum has no half-power band around the peak that the
    grid resolves (the band cannot tell then)
    """
    x = np.asarray(excitation, dtype=float)
    x = x - x.mean()
    n_fft = 1 << max(14, int(math.ceil(math.log2(max(8 * len(x), 2)))))  # >= 8x the burst: a fine grid
    f = np.fft.rfftfreq(n_fft, dt)
    p = np.abs(np.fft.rfft(x, n_fft)) ** 2
    near = (f > 0.5 * frequency) & (f < 2.0 * frequency)
    if not near.any() or p[near].max() <= 0:
        return None
    i = int(np.nonzero(near)[0][np.argmax(p[near])])
    half = p >= 0.5 * p[i]
    lo, hi = i, i
    while lo > 0 and half[lo - 1]:
        lo -= 1
    while hi < len(p) - 1 and half[hi + 1]:
        hi += 1
    if hi - lo < 4:  # the half-power band spans too few bins to place two sub-bands in it
        return None
    low, high = float(f[lo]), float(f[hi])
    return SubBands(low, high, 0.25 * (high - low), f, p / p[i])


def _gauss(f, centre, sigma):
    return np.exp(-0.5 * ((f - centre) / sigma) ** 2)


def band_filtered(scans, centre, sigma) -> ScanSet:
    """The scans and their references through a zero-phase Gaussian band-pass.

    Parameters
    ----------
    scans : ScanSet
    centre, sigma : float  [Hz]

    Returns
    -------
    ScanSet  the same frames, samples and references filtered (float32)
    """
    h = scans.header
    n = h.n_samples
    nf = 2 * n  # no wrap-round of the filter's tails
    gain = _gauss(np.fft.rfftfreq(nf, h.dt), centre, sigma)

    def filt(a, chunk=256):
        a = np.asarray(a, dtype=np.float32)
        out = np.empty(a.shape, np.float32)
        for i in range(0, len(a), chunk):  # a chunk at a time: the complex spectra are 4x the samples
            spec = np.fft.rfft(a[i : i + chunk], nf, axis=-1)
            out[i : i + chunk] = np.fft.irfft(spec * gain, nf, axis=-1)[..., :n]
        return out

    header = dataclasses.replace(h, references=filt(h.references))
    return ScanSet(header, filt(scans.samples), scans.poses, scans.probe_positions, scans.probe_angles,
                   scans.reference_index, scans.frame_index)  # fmt: skip


def spectral_ratios(echoes, scans, probe, config, tolerance):
    """Each echo's envelope in the high sub-band over that in the low one, each relative
    to the frame's direct wave in the same sub-band.

    Parameters
    ----------
    echoes : Echoes  (k echoes) of ``scans``
    scans : ScanSet  the SH1 scans
    probe : ProbePhysics  of ``scans``
    config : MappingConfig
    tolerance : float  half-width [m] of the range window searched

    Returns
    -------
    h : (k,) ndarray of float  (NaN: not measured)
    bands : SubBands or None  (None: the burst has no band to split; ``h`` all NaN)
    """
    bands = sub_bands(scans.header.excitation, scans.header.dt, scans.header.frequency)
    if bands is None or len(echoes) == 0:
        return np.full(len(echoes), np.nan), bands
    lo, _ = mode_amplitudes(echoes, band_filtered(scans, bands.low, bands.sigma), probe, config, tolerance)
    hi, _ = mode_amplitudes(echoes, band_filtered(scans, bands.high, bands.sigma), probe, config, tolerance)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.nan)
    return h, bands


def _propagating(bands, d1, shear_velocity, mode_order):
    """Frequencies [Hz] of the burst above SH_n's cutoff in d1, and their power."""
    ok = (bands.freqs > cutoff_frequency(f"SH{mode_order}", d1, shear_velocity)) & (bands.power > 1e-4)
    return bands.freqs[ok], bands.power[ok]


def _weighted(w, r):
    total = np.sum(w, axis=-1)
    return np.where(total > 0, np.sum(w * r, axis=-1) / np.where(total > 0, total, 1.0), np.nan)


def band_ratio(bands, d1, d2, shear_velocity, mode_order=1) -> float:
    """Predicted high-to-low sub-band ratio of a step d1 -> d2's SH_n echo over an edge's:
    ``|R1(f)|`` averaged with each sub-band's weight (its Gaussian times the burst's power).

    Parameters
    ----------
    bands : SubBands
    d1, d2 : float  thicknesses [m]
    shear_velocity : float  [m/s]
    mode_order : int  n of SH_n

    Returns
    -------
    float  [-] (NaN: a sub-band holds no propagating frequency)
    """
    f, p = _propagating(bands, d1, shear_velocity, mode_order)
    if not len(f):
        return math.nan
    r = np.abs(step_reflection(f"SH{mode_order}", f, d1, d2, shear_velocity))
    lo = _weighted(p * _gauss(f, bands.low, bands.sigma), r)
    hi = _weighted(p * _gauss(f, bands.high, bands.sigma), r)
    return float(hi / lo) if lo > 0 else math.nan


def band_mean_reflection(bands, d1, d2, shear_velocity, mode_order=1):
    """``|R1|`` of steps d1 -> d2 averaged over the burst's power (what the full-band
    matched filter measures).

    Parameters
    ----------
    bands : SubBands;  d1 : float [m];  d2 : (k,) array_like of float [m]
    shear_velocity : float [m/s];  mode_order : int

    Returns
    -------
    (k,) ndarray of float  [-]
    """
    f, p = _propagating(bands, d1, shear_velocity, mode_order)
    d2 = np.atleast_1d(np.asarray(d2, dtype=float))
    if not len(f):
        return np.full(len(d2), np.nan)
    r = np.abs(step_reflection(f"SH{mode_order}", f[None, :], d1, d2[:, None], shear_velocity))
    return _weighted(p[None, :], r)


def _shallow_curve(bands, d1, frequency, shear_velocity, mode_order, samples=400):
    """d2 (m,) above the cutoff thickness at ``frequency`` (dense near it, where the ratio
    changes fastest) and their ``R0 / <|R1|>`` (m,)."""
    dc = cutoff_thickness(f"SH{mode_order}", frequency, shear_velocity)
    u = np.linspace(0.0, 1.0, samples + 2)[1:-1]
    d2 = dc + (d1 - dc) * u**2
    return d2, (d1 - d2) / (d1 + d2) / band_mean_reflection(bands, d1, d2, shear_velocity, mode_order)


def shallow_thickness(ratio, bands, d1, frequency, shear_velocity, mode_order=1):
    """The thickness d2 above SH_n's cutoff whose ``R0 / <|R1|>`` (the band's mean, as the
    full-band echoes measure it) is ``ratio``; NaN: none. The first crossing.

    Parameters
    ----------
    ratio : float  rho [-]
    bands : SubBands
    d1 : float  [m]
    frequency : float  SH_n's centre frequency [Hz] (where d_c is taken)
    shear_velocity : float  [m/s]
    mode_order : int

    Returns
    -------
    float  [m]
    """
    return _first_crossing(_shallow_curve(bands, d1, frequency, shear_velocity, mode_order), ratio)


def _first_crossing(curve, ratio):
    """d2 [m] where the curve (d2, rho) of :func:`_shallow_curve` first crosses ``ratio``; NaN: never."""
    d2, rho = curve
    k = np.nonzero(np.diff(np.sign(rho - ratio)) != 0)[0]
    if not len(k):
        return math.nan
    i = int(k[0])
    t = (ratio - rho[i]) / (rho[i + 1] - rho[i])
    return float(d2[i] + t * (d2[i + 1] - d2[i]))


def _nearest_end(curve, ratio):
    """The end of the shallow steps' range of ratios nearer ``ratio``: d2 [m] just above
    the cutoff thickness, or just below d1."""
    d2, rho = curve
    return float(d2[0] if abs(rho[0] - ratio) < abs(rho[-1] - ratio) else d2[-1])


def deep_by_spectrum(ratio, h, bands, d1, frequency, shear_velocity, mode_order=1):
    """Which reading of ``rho`` the measured ``h`` bears out: 1.0 deep, 0.0 shallow, -1.0
    neither, NaN undecided.

    With ``g`` the log gap between the two readings' predictions: deep where ``log h``
    lies within ``g / 2`` of the deep prediction; shallow where it lies nearer the
    shallow one or beyond it (the band falls faster still); neither where it lies
    beyond the deep prediction by more than ``g / 2`` (the echo rises with f more than
    a step below cutoff allows: an overlap of echoes, not a step). Undecided where
    ``h`` is unmeasured, where the deep reading is no deeper than the cutoff thickness
    (``rho <= R0(d_c)``), where a prediction is unknown and where the two predict alike
    (within 10 %). Where no shallow step gives ``rho``, the nearest one stands for the
    shallow reading: the band must still bear the deep one out.

    Parameters
    ----------
    ratio : (k,) ndarray of float  rho, the mode ratio
    h : (k,) ndarray of float  sub-band ratio relative to the edges' (:func:`spectral_ratios`)
    bands : SubBands
    d1 : float  [m]
    frequency : float  SH_n's [Hz]
    shear_velocity : float  [m/s]
    mode_order : int

    Returns
    -------
    (k,) ndarray of float
    """
    ratio, h = np.asarray(ratio, float), np.asarray(h, float)
    out = np.full(len(ratio), np.nan)
    dc = cutoff_thickness(f"SH{mode_order}", frequency, shear_velocity)
    todo = np.nonzero(np.isfinite(ratio) & np.isfinite(h) & (h > 0) & (ratio > 0) & (ratio < 1))[0]
    curve = _shallow_curve(bands, d1, frequency, shear_velocity, mode_order) if len(todo) else None  # the same for every echo
    for q in todo:
        deep = d1 * (1 - ratio[q]) / (1 + ratio[q])
        if deep >= dc:  # the deep reading is not below cutoff: the strength decides
            continue
        shallow = _first_crossing(curve, ratio[q])
        if not math.isfinite(shallow):  # beyond the shallow steps' ratios: the nearest of them
            shallow = _nearest_end(curve, ratio[q])
        h_deep = band_ratio(bands, d1, deep, shear_velocity, mode_order)
        h_shallow = band_ratio(bands, d1, shallow, shear_velocity, mode_order)
        if not (h_deep > 0 and h_shallow > 0) or not abs(math.log(h_deep / h_shallow)) >= 0.1:
            continue
        l_deep, l_shallow = math.log(h_deep), math.log(h_shallow)
        gap = abs(l_deep - l_shallow)
        x = (math.log(h[q]) - l_shallow) * math.copysign(1.0, l_deep - l_shallow)  # 0: shallow, gap: deep
        out[q] = 1.0 if abs(x - gap) <= 0.5 * gap else (0.0 if x < 0.5 * gap else -1.0)
    return out


#: smallest standard error of a region's median log h in :func:`thickness_bound`: the
#: sub-band envelopes are read at the full-band echo's range (+-lambda/4), not at their
#: own peaks, which a percent of amplitude does not resolve
BOUND_SE_FLOOR = 0.01


def thickness_bound(bands, h, d1, frequency, shear_velocity, mode_order=1, samples=200) -> float:
    """Upper bound [m] on a region's remaining thickness from its SH1 echoes' band ratios.

    A region below SH1's cutoff at every frequency of the band has ``h = 1``; one thinner
    than d_c(f0) but above the cutoff thickness at the band's top, c_T / (2 f), passes
    SH1 there, and its ``h`` (:func:`band_ratio`) falls as d2 rises towards d_c(f0). So
    the largest d2 whose prediction still reaches the measured ``h``, less two robust
    standard errors of its median (at least :data:`BOUND_SE_FLOOR`; an ``h`` above 1
    is read as 1), bounds the thickness: the issue's "d_c at the
    frequencies where SH1 is and is not reflected". Never above d_c(f0).

    Parameters
    ----------
    bands : SubBands
    h : (k,) ndarray of float  the region's echoes' h relative to the edges' (NaN ignored)
    d1 : float  [m];  frequency : float  SH_n's [Hz];  shear_velocity : float  [m/s]
    mode_order : int
    samples : int  thicknesses tried between d_c(f0) / 2 and d_c(f0)

    Returns
    -------
    float  [m]; d_c(f0) with fewer than 3 measured echoes
    """
    dc = cutoff_thickness(f"SH{mode_order}", frequency, shear_velocity)
    x = np.log(np.asarray(h, dtype=float))
    x = x[np.isfinite(x)]
    if len(x) < 3:
        return dc
    med = float(np.median(x))
    se = max(BOUND_SE_FLOOR, 1.4826 * float(np.median(np.abs(x - med))) / math.sqrt(len(x)))
    # h above 1 is what a region below cutoff across the band gives, within its error
    target = math.exp(min(med, 0.0) - 2.0 * se)
    for d2 in np.linspace(dc, 0.5 * dc, samples):  # from d_c down: the first that reaches h
        r = band_ratio(bands, d1, float(d2), shear_velocity, mode_order)
        if math.isfinite(r) and r >= target:
            return float(d2)
    return dc  # nothing reaches it: no bound below d_c


@dataclasses.dataclass(frozen=True, eq=False)
class Spectrum:
    """The SH1 echoes' sub-band ratios and what the classification needs to read them.

    Attributes
    ----------
    h : (k,) ndarray of float  high-to-low sub-band ratio per echo (:func:`spectral_ratios`)
    bands : SubBands
    plate_thickness : float  d1 [m]
    frequency : float  SH_n's centre frequency [Hz]
    shear_velocity : float  [m/s]
    wavelength : float  SH_n's [m]
    mode_order : int
    """

    h: np.ndarray
    bands: SubBands
    plate_thickness: float
    frequency: float
    shear_velocity: float
    wavelength: float
    mode_order: int = 1

    def relative(self, edge):
        """``h`` over the edge echoes' median, (k,); all NaN with fewer than
        MIN_EDGE_ECHOES edges measured (an edge's raw h need not be 1: the EMAT's
        response changes over the band).

        Parameters
        ----------
        edge : (k,) ndarray of bool
        """
        h = np.asarray(self.h, dtype=float)
        ref = h[np.asarray(edge, bool) & np.isfinite(h) & (h > 0)]
        return h / float(np.median(ref)) if len(ref) >= MIN_EDGE_ECHOES else np.full(len(h), np.nan)

    def bound(self, mine, edge) -> float:
        """:func:`thickness_bound` of the echoes ``mine`` (k,) bool (``edge`` (k,) bool: the reference)."""
        hn = self.relative(edge)[np.asarray(mine, bool)]
        return thickness_bound(self.bands, hn, self.plate_thickness, self.frequency, self.shear_velocity,
                               self.mode_order)  # fmt: skip

    def deep(self, ratio, edge):
        """:func:`deep_by_spectrum` of every echo not in ``edge``, (k,) (NaN for those in it).

        Parameters
        ----------
        ratio : (k,) ndarray of float;  edge : (k,) ndarray of bool
        """
        hn = self.relative(edge)
        out = np.full(len(hn), np.nan)
        todo = ~np.asarray(edge, bool) & np.isfinite(hn)
        out[todo] = deep_by_spectrum(np.asarray(ratio, float)[todo], hn[todo], self.bands, self.plate_thickness,
                                     self.frequency, self.shear_velocity, self.mode_order)  # fmt: skip
        return out
