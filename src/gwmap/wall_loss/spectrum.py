"""Deep or shallow from the SH1 echo's spectrum: below cutoff across the band, or not.

At one frequency a region a little thicker than SH1's cutoff thickness
``d_c(f0)`` and a deeper one give the same mode ratio ``rho = |R0| / |R1|``
(10 -> 7.65 mm and 10 -> 5.15 mm both 0.32 at 227 kHz), and the SH1 strength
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
The nearer prediction, in log ratio, wins (:func:`deep_by_spectrum`).
"""

import dataclasses
import math

import numpy as np

from ..physics.steps import step_reflection
from ..scans.layout import ScanSet

__all__ = ["Spectrum", "SubBands", "sub_bands", "band_filtered", "spectral_ratios", "band_ratio", "shallow_thickness",
           "deep_by_spectrum"]  # fmt: skip


@dataclasses.dataclass(frozen=True)
class SubBands:
    """The two sub-bands of a burst: centres ``low``, ``high`` and Gaussian ``sigma`` [Hz],
    and the burst's power spectrum on ``freqs`` (the weights of :func:`band_ratio`)."""

    low: float
    high: float
    sigma: float
    freqs: np.ndarray
    power: np.ndarray


def sub_bands(excitation, dt, n_fft=1 << 14) -> SubBands:
    """Sub-bands at the -3 dB points of the excitation's spectrum around its peak.

    For a Hann burst of N cycles at f0 those are ``f0 (1 +- 0.72 / N)`` (204 and
    250 kHz for 7 cycles at 227 kHz): the two still carry half the burst's peak
    power each, far enough apart for the cutoff to fall between them.

    Parameters
    ----------
    excitation : (k,) ndarray of float  the burst, sampled at dt
    dt : float  [s]
    """
    x = np.asarray(excitation, dtype=float)
    f = np.fft.rfftfreq(n_fft, dt)
    p = np.abs(np.fft.rfft(x, n_fft)) ** 2
    i = int(np.argmax(p))
    half = p >= 0.5 * p[i]
    lo = i
    while lo > 0 and half[lo - 1]:
        lo -= 1
    hi = i
    while hi < len(p) - 1 and half[hi + 1]:
        hi += 1
    low, high = float(f[lo]), float(f[hi])
    sigma = 0.25 * (high - low)
    return SubBands(low, high, sigma, f, p / p[i])


def _gauss(f, centre, sigma):
    return np.exp(-0.5 * ((f - centre) / sigma) ** 2)


def band_filtered(scans, centre, sigma) -> ScanSet:
    """The scans and their references through a zero-phase Gaussian band-pass.

    Parameters
    ----------
    scans : ScanSet
    centre, sigma : float  [Hz]
    """
    h = scans.header
    n = h.n_samples
    nf = 2 * n  # no wrap-round of the filter's tails
    gain = _gauss(np.fft.rfftfreq(nf, h.dt), centre, sigma)

    def filt(a, chunk=256):
        a = np.asarray(a, dtype=np.float32)
        out = np.empty(a.shape, np.float32)
        for i in range(0, len(a), chunk):  # a chunk at a time: the spectra are 8x the samples
            spec = np.fft.rfft(a[i : i + chunk], nf, axis=-1)
            out[i : i + chunk] = np.fft.irfft(spec * gain, nf, axis=-1)[..., :n]
        return out

    header = dataclasses.replace(h, references=filt(h.references))
    return ScanSet(header, filt(scans.samples), scans.poses, scans.probe_positions, scans.probe_angles,
                   scans.reference_index, scans.frame_index)  # fmt: skip


def spectral_ratios(echoes, scans, probe, config, tolerance, amplitudes):
    """Each echo's envelope in the high sub-band over that in the low one, each relative
    to the frame's direct wave in the same sub-band.

    Parameters
    ----------
    echoes : Echoes  (k echoes) of ``scans``
    scans : ScanSet  the SH1 scans
    probe : ProbePhysics  of ``scans``
    config : MappingConfig
    tolerance : float  half-width [m] of the range window searched
    amplitudes : callable  :func:`gwmap.wall_loss.classify.mode_amplitudes`

    Returns
    -------
    h : (k,) ndarray of float  (NaN: not measured)
    bands : SubBands
    """
    bands = sub_bands(scans.header.excitation, scans.header.dt)
    lo, _ = amplitudes(echoes, band_filtered(scans, bands.low, bands.sigma), probe, config, tolerance)
    hi, _ = amplitudes(echoes, band_filtered(scans, bands.high, bands.sigma), probe, config, tolerance)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.nan)
    return h, bands


def band_ratio(bands, d1, d2, shear_velocity, mode_order=1):
    """Predicted high-to-low sub-band ratio of a step d1 -> d2's SH_n echo over an edge's:
    ``|R1(f)|`` averaged with each sub-band's weight (its Gaussian times the burst's power).

    Parameters
    ----------
    bands : SubBands
    d1, d2 : float  thicknesses [m]
    shear_velocity : float  [m/s]
    """
    f = bands.freqs
    ok = (f > mode_order * shear_velocity / (2 * d1)) & (bands.power > 1e-4)
    f, p = f[ok], bands.power[ok]
    r = np.abs(step_reflection(f"SH{mode_order}", f, d1, d2, shear_velocity))
    w_lo, w_hi = p * _gauss(f, bands.low, bands.sigma), p * _gauss(f, bands.high, bands.sigma)
    return float((np.sum(w_hi * r) / np.sum(w_hi)) / (np.sum(w_lo * r) / np.sum(w_lo)))


def shallow_thickness(ratio, d1, frequency, shear_velocity, mode_order=1, samples=400):
    """The thickness d2 above SH_n's cutoff whose ``R0 / |R1|`` at ``frequency`` is ``ratio``
    (NaN: none). ``R0 / |R1|`` rises from ``R0(d_c)`` at the cutoff thickness to
    ``k1^2 / (w / c_T)^2`` as d2 -> d1; the first crossing is returned.

    Parameters
    ----------
    ratio : float  rho [-]
    d1 : float  [m]
    frequency : float  SH_n's [Hz]
    shear_velocity : float  [m/s]
    """
    dc = mode_order * shear_velocity / (2 * frequency)
    d2 = np.linspace(dc, d1, samples + 2)[1:-1]
    r0 = (d1 - d2) / (d1 + d2)
    r1 = np.abs(step_reflection(f"SH{mode_order}", frequency, d1, d2, shear_velocity))
    rho = r0 / r1
    k = np.nonzero(np.diff(np.sign(rho - ratio)) != 0)[0]
    if not len(k):
        return math.nan
    i = int(k[0])
    t = (ratio - rho[i]) / (rho[i + 1] - rho[i])
    return float(d2[i] + t * (d2[i + 1] - d2[i]))


def _nearest_shallow(ratio, d1, frequency, shear_velocity, mode_order, eps=1e-3):
    """The end of the shallow steps' range of ``R0 / |R1|`` nearer ``ratio``: just above
    the cutoff thickness, or just below d1 [m]."""
    dc = mode_order * shear_velocity / (2 * frequency)
    ends = np.array([dc + eps * (d1 - dc), d1 - eps * (d1 - dc)])
    r1 = np.abs(step_reflection(f"SH{mode_order}", frequency, d1, ends, shear_velocity))
    rho = (d1 - ends) / (d1 + ends) / r1
    return float(ends[int(np.argmin(np.abs(rho - ratio)))])


def deep_by_spectrum(ratio, h, bands, d1, frequency, shear_velocity, mode_order=1):
    """Which reading of ``rho`` the measured ``h`` bears out: 1.0 deep, 0.0 shallow, -1.0
    neither, NaN undecided.

    With ``g`` the log gap between the two readings' predictions: deep where ``log h``
    lies within ``g / 2`` of the deep prediction; shallow where it lies within ``g / 2``
    of the shallow one or beyond it (the band falls faster still); neither where it
    lies beyond the deep prediction by more than ``g / 2`` (the echo rises with f more
    than a step below cutoff allows: an overlap of echoes, not a step); NaN where ``h``
    is unmeasured and where the two predict alike (within 10 %). Where no shallow step
    gives ``rho`` (outside about 0.17-0.50), the nearest one stands for the shallow
    reading: the band must still bear the deep one out.

    Parameters
    ----------
    ratio : (k,) ndarray of float  rho, the mode ratio
    h : (k,) ndarray of float  sub-band ratio relative to the edges' (:func:`spectral_ratios`)
    bands : SubBands
    d1 : float  [m];  frequency : float  SH_n's [Hz];  shear_velocity : float  [m/s]

    Returns
    -------
    (k,) ndarray of float
    """
    ratio, h = np.asarray(ratio, float), np.asarray(h, float)
    out = np.full(len(ratio), np.nan)
    for q in np.nonzero(np.isfinite(ratio) & np.isfinite(h) & (h > 0) & (ratio > 0) & (ratio < 1))[0]:
        shallow = shallow_thickness(ratio[q], d1, frequency, shear_velocity, mode_order)
        if not math.isfinite(shallow):  # beyond the shallow steps' ratios: the nearest of them
            shallow = _nearest_shallow(ratio[q], d1, frequency, shear_velocity, mode_order)
        deep = d1 * (1 - ratio[q]) / (1 + ratio[q])
        l_deep = math.log(band_ratio(bands, d1, deep, shear_velocity, mode_order))
        l_shallow = math.log(band_ratio(bands, d1, shallow, shear_velocity, mode_order))
        gap = abs(l_deep - l_shallow)
        if gap < 0.1:
            continue
        side = math.copysign(1.0, l_deep - l_shallow)  # + : the deep reading predicts the higher h
        x = (math.log(h[q]) - l_shallow) * side  # 0 at the shallow prediction, gap at the deep one
        out[q] = 1.0 if abs(x - gap) < 0.5 * gap else (0.0 if x < 0.5 * gap else -1.0)
    return out


#: edge echoes with a measured sub-band ratio needed to take their median as the
#: reference (fewer: the raw ratios are used)
MIN_EDGES = 5


@dataclasses.dataclass(frozen=True)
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
        """``h`` over the edge echoes' median (k,) (``edge`` (k,) bool)."""
        h = np.asarray(self.h, dtype=float)
        ref = h[np.asarray(edge, bool) & np.isfinite(h) & (h > 0)]
        return h / float(np.median(ref)) if len(ref) >= MIN_EDGES else h

    def deep(self, ratio, edge):
        """:func:`deep_by_spectrum` of every echo not in ``edge`` (k,) (NaN for those in it)."""
        hn = self.relative(edge)
        out = np.full(len(hn), np.nan)
        todo = ~np.asarray(edge, bool)
        out[todo] = deep_by_spectrum(np.asarray(ratio, float)[todo], hn[todo], self.bands, self.plate_thickness,
                                     self.frequency, self.shear_velocity, self.mode_order)  # fmt: skip
        return out
