"""Ranging: A-scan pairs -> echoes (range, side, amplitude) on each side of the EMAT axis.

Steps for each frame (DESIGN.md section 3):

1. Subtract the frame's direct-wave reference (when the scan file has one)
   instead of gating the direct wave, so echoes inside the burst are kept.
2. Turn each receiver's signal into an envelope over *path length* x (centre
   of the EMAT -> reflector -> receiver), by one of the registered methods:

   * ``envelope`` (the reference work): cross-correlate with the excitation,
     Hilbert envelope, x = c_g (t - tau0) with the exact group velocity;
   * ``dispersion`` (default): the matched filter is applied in the frequency
     domain and each frequency is propagated back by its own SH_n wavenumber
     (Wilcox, "A rapid signal processing technique to remove the effect of
     dispersion from guided wave signals", IEEE UFFC 50 (2003) 419-427). The
     packet re-compresses at its true path length: near cutoff SH1 is strongly
     dispersive, and the time-domain envelope peak of a 7-cycle burst runs ahead
     of x / c_g(f0) by ~6 mm of range at 0.7 m of path.

   tau0 (x0) is the chain's fixed delay, from the scan file's calibration
   (``metadata.calibration_delay_s``, measured on a reference run), so no
   fudge constant enters.
3. Pick peaks of both envelopes above ``threshold`` times the direct wave's
   envelope peak. A peak at x on the receiver at side c is an echo from side c
   when the other receiver shows the same echo 2 s later in path (x + 2 s), and
   is the far copy of an echo from the other side otherwise; far copies are
   dropped. Range R = (x + s) / 2 (pseudo pulse-echo).
"""

from dataclasses import dataclass
import math

import numpy as np

from .errors import GwmapError
from .physics import SHMode
from scipy.signal import find_peaks, hilbert

from .signal import matched_filter, refine_peaks

__all__ = ["Echoes", "RangingConfig", "range_scans", "RANGERS", "path_envelopes", "receiver_delays", "pair_delays"]


@dataclass(frozen=True)
class RangingConfig:
    """Ranging parameters.

    Parameters
    ----------
    method : str  a key of :data:`RANGERS`
    threshold : float  peak height relative to the direct wave's envelope peak
    max_echoes : int  echoes kept per side, earliest first
    directional : bool  separate the sides by combining the two receivers
        (else: pair each peak with the other receiver's copy 2 s later)
    """

    method: str = "dispersion"
    threshold: float = 0.1
    max_echoes: int = 4
    directional: bool = True


@dataclass(frozen=True)
class Echoes:
    """Echoes of a scan set, one row per echo (columnar).

    Attributes
    ----------
    frame : (k,) int64  frame number in the ScanSet
    side : (k,) int8  +1: from the +axis side, -1: from the -axis side
    range : (k,) float64  R [m] from the EMAT centre
    amplitude : (k,) float64  envelope peak relative to the direct wave
    order : (k,) int64  0 for the first echo on its side, 1 for the next, ...
    n_frames : int
    """

    frame: np.ndarray
    side: np.ndarray
    range: np.ndarray
    amplitude: np.ndarray
    order: np.ndarray
    n_frames: int

    def __len__(self):
        return len(self.frame)

    def first_ranges(self):
        """(n_frames, 2) first-echo range per frame, columns [minus, plus] side; NaN when none."""
        out = np.full((self.n_frames, 2), np.nan)
        m = self.order == 0
        out[self.frame[m], (self.side[m] > 0).astype(int)] = self.range[m]
        return out


class _Ranger:
    """Envelope over path length for a scan set's sampling (built once per file)."""

    def __init__(self, header, x):
        self.header = header
        self.x = x  # (m,) path-length grid [m]

    def analytic(self, signals):  # pragma: no cover - abstract
        """Complex (analytic) matched-filter output over path length, (..., n) -> (..., m)."""
        raise NotImplementedError

    def __call__(self, signals):
        """Envelope over path length, (..., n) -> (..., m)."""
        return np.abs(self.analytic(signals))


class EnvelopeRanger(_Ranger):
    """Cross-correlation + Hilbert envelope; x = c_g (t - tau0) (the reference work)."""

    name = "envelope"

    def analytic(self, signals):
        h = self.header
        e = np.asarray(h.excitation, dtype=float)
        c = hilbert(matched_filter(signals, e), axis=-1) / float(np.dot(e, e))
        t = h.t0 + np.arange(h.n_samples) * h.dt
        tau = float(h.metadata.get("calibration_delay_s", 0.0))
        xs = h.group_velocity * (t - tau)
        # interpolate at baseband: a linear interpolation of the carrier itself
        # would ripple the modulus between samples and fake peaks
        w0 = 2 * np.pi * h.frequency
        tx = self.x / h.group_velocity + tau
        flat = c.reshape(-1, c.shape[-1]) * np.exp(-1j * w0 * t)
        out = np.stack([np.interp(self.x, xs, v.real) + 1j * np.interp(self.x, xs, v.imag) for v in flat])
        return (out * np.exp(1j * w0 * tx)).reshape(c.shape[:-1] + (len(self.x),))


class DispersionRanger(_Ranger):
    """Dispersion-compensated matched filter (Wilcox 2003), envelope over path length."""

    name = "dispersion"

    def __init__(self, header, x):
        super().__init__(header, x)
        meta = header.metadata
        try:
            d = float(meta["thickness_m"])
            cT = float(meta["shear_velocity_m_s"])
            n = SHMode.parse(meta.get("mode", "SH1")).order
        except (KeyError, ValueError, TypeError):
            raise GwmapError(
                "ranging method 'dispersion' needs metadata thickness_m, shear_velocity_m_s and mode in the scan file; "
                "add them or use the 'envelope' method"
            ) from None
        nfft = 1 << int(math.ceil(math.log2(2 * header.n_samples)))
        f = np.fft.rfftfreq(nfft, header.dt)
        spec = np.fft.rfft(header.excitation, nfft)
        fc = n * cT / (2 * d)
        band = (f > fc * 1.02) & (np.abs(spec) > 1e-2 * np.abs(spec).max())
        k = 2 * np.pi * np.sqrt(np.maximum(f[band] ** 2 - fc**2, 0.0)) / cT
        w = 2 * np.pi * f[band]
        tau = float(meta.get("calibration_delay_s", 0.0))
        # matched filter, time shift to the file's t0 and the chain delay, then
        # back-propagation by k(w) x: the phases line up where x is the path length
        weight = np.conj(spec[band]) * np.exp(-1j * w * (header.t0 - tau))
        self._nfft = nfft
        self._band = band
        # complex64: the envelope needs ~1e-4 relative accuracy, and the
        # product below is the ranging's hot spot (a survey is many frames)
        self._kernel = (weight[:, None] * np.exp(1j * np.outer(k, x))).astype(np.complex64)
        self._norm = 1.0 / float(np.sum(np.abs(spec[band]) ** 2))

    def analytic(self, signals):
        sig = np.asarray(signals, dtype=float)
        U = np.fft.rfft(sig, self._nfft, axis=-1)[..., self._band].astype(np.complex64)
        return (U @ self._kernel).astype(np.complex128) * self._norm


#: name -> ranger class; the envelope over path length of each receiver
RANGERS = {"envelope": EnvelopeRanger, "dispersion": DispersionRanger}


def _path_grid(header):
    x_max = header.group_velocity * (header.t0 + header.n_samples * header.dt) * 1.05
    # the compressed envelope is ~40 mm wide: 1 mm samples and a parabolic
    # refinement put its peak to well under 0.1 mm
    dx = min(1e-3, header.group_velocity / header.frequency / 10)
    # a whole number of cells in 2 s, so the receivers' relative shift is exact
    dx = 2 * header.receiver_offset / max(1, round(2 * header.receiver_offset / dx))
    return np.arange(0.0, x_max, dx)


def _directional(g, x, s):
    """Separate the two sides with the two receivers.

    An echo from the + side reaches the + receiver at path x0 and the - receiver
    at x0 + 2 s with the same compressed waveform (spreading aside), so
    D+(x) = G+(x) - a G-(x + 2 s)... written as shifts of the complex path-domain
    signals G (..., 2, m):

        D-(x) = G-(x) - a(x) G+(x - 2 s),   D+(x) = G+(x) - a(x) G-(x - 2 s)

    cancel the other side's echoes (a = sqrt((x - 2 s)/x): cylindrical
    spreading over the extra 2 s). Each true echo leaves a weaker ghost 4 s
    later, which the peak picking rejects.
    """
    n = int(round(2 * s / (x[1] - x[0])))
    a = np.sqrt(np.clip(x - 2 * s, 0.0, None) / np.maximum(x, 1e-12))
    out = g.copy()
    if 0 < n < g.shape[-1]:
        out[..., 0, n:] -= a[n:] * g[..., 1, :-n]
        out[..., 1, n:] -= a[n:] * g[..., 0, :-n]
    return out


def path_envelopes(scans, method="dispersion", frames=None, directional=False):
    """Envelopes over path length of the reference-subtracted signals.

    With ``directional`` the two channels are the side-separated envelopes
    |D-|, |D+| (see :func:`_directional`) instead of the receivers' own.

    Returns
    -------
    x : (m,) ndarray [m]  path-length grid
    env : (n, 2, m) ndarray  envelopes of the selected frames, [minus, plus]
    ref_peak : (n,) ndarray  envelope peak of each frame's direct wave (its reference's,
        or for a frame without one the peak inside the dead zone)
    """
    h = scans.header
    if method not in RANGERS:
        raise GwmapError(f"ranging method {method!r} is not one of {sorted(RANGERS)}")
    x = _path_grid(h)
    ranger = RANGERS[method](h, x)
    idx = np.arange(scans.n_frames) if frames is None else np.asarray(frames)
    sig = scans.samples[idx].astype(float)
    ri = scans.reference_index[idx] if h.n_refs else np.full(len(idx), -1)
    ref_peak = np.ones(len(idx))
    if h.n_refs:
        ref_env = ranger(h.references.astype(float))  # (n_refs, 2, m)
        peaks = ref_env.max(axis=(1, 2))
        has = ri >= 0
        sig[has] -= h.references[ri[has]]
        ref_peak[has] = peaks[ri[has]]
    env = np.empty((len(idx), 2, len(x)))
    # frames without a reference keep their direct wave: blank its dead zone
    # before combining the receivers, or it would leave a ghost at 3 s
    dead = x <= dead_zone(h)
    for a in range(0, len(idx), 64):  # blocks keep memory flat on long surveys
        g = ranger.analytic(sig[a : a + 64])
        no_ref = ri[a : a + 64] < 0
        if np.any(no_ref):  # the direct wave itself sets the scale
            ref_peak[a : a + 64][no_ref] = np.abs(g[no_ref][..., dead]).max(axis=(1, 2))
        if directional:
            blank = (ri[a : a + 64] < 0)[:, None, None] & dead[None, None, :]
            g = np.where(blank, 0.0, g)
            g = _directional(g, x, h.receiver_offset)
        env[a : a + 64] = np.abs(g)
    return x, env, ref_peak


def dead_zone(header):
    """Path length [m] up to which the direct wave dominates when it is not subtracted:
    the receiver offset plus the excitation's length."""
    return header.receiver_offset + header.group_velocity * len(header.excitation) * header.dt


def range_scans(scans, config: RangingConfig = RangingConfig()) -> Echoes:
    """Echoes of every frame of a :class:`~gwmap.scans.ScanSet`.

    Parameters
    ----------
    scans : ScanSet
    config : RangingConfig
    """
    h = scans.header
    s = h.receiver_offset
    x, env, ref_peak = path_envelopes(scans, config.method, directional=config.directional)
    dx = x[1] - x[0]
    sep = max(2, int(round(0.5 * h.group_velocity * len(h.excitation) * h.dt / dx)))
    shift = 2 * s / dx  # far copy lags by 2 s in path
    # without a reference the direct wave is gated out (the reference work's
    # dead zone): its envelope lasts about a burst length beyond x = s
    gate = dead_zone(h)
    tau = float(h.metadata.get("calibration_delay_s", 0.0))
    # last path length whose compressed pulse lies wholly inside the window
    x_end = h.group_velocity * (h.t0 + h.n_samples * h.dt - tau - len(h.excitation) * h.dt)
    rows = []
    for k in range(scans.n_frames):
        found = {-1: [], 1: []}
        no_ref = h.n_refs == 0 or scans.reference_index[k] < 0
        x_min = gate if no_ref else s
        for c, side in ((0, -1), (1, 1)):
            e = env[k, c]
            o = env[k, 1 - c]
            idx, _ = find_peaks(e, height=config.threshold * ref_peak[k], distance=sep)
            pos, val = refine_peaks(e, idx)
            for p, v in zip(pos, val):
                xp = x[0] + p * dx
                R = (xp + s) / 2
                if xp <= x_min:  # inside the EMAT footprint: the direct wave (or its residue)
                    continue
                if config.directional:
                    if xp > x_end - 2 * s:
                        # the other receiver's copy of this echo lies past the window's
                        # end, so the side separation could not cancel it
                        continue
                    # the channel is already this side's; drop ghosts 4 s behind an echo
                    ghost = any(abs(xp - (2 * r0 - s) - 4 * s) < sep * dx and v <= 1.1 * v0 for r0, v0 in found[side])
                    if not ghost:
                        found[side].append((R, v))
                    continue
                ahead = np.interp(p + shift, np.arange(len(o)), o)
                behind = np.interp(p - shift, np.arange(len(o)), o)
                if ahead >= behind and ahead >= 0.25 * v:
                    found[side].append((R, v))
        for side in (-1, 1):
            for order, (R, v) in enumerate(sorted(found[side])[: config.max_echoes]):
                rows.append((k, side, R, v, order))
    a = np.array(rows, dtype=float).reshape(-1, 5)
    return Echoes(
        frame=a[:, 0].astype(np.int64),
        side=a[:, 1].astype(np.int8),
        range=a[:, 2],
        amplitude=a[:, 3],
        order=a[:, 4].astype(np.int64),
        n_frames=scans.n_frames,
    )


def pair_delays(g, x, frame, channel, near_path, receiver_offset, k0, half_window):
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
    lags = np.arange(math.floor((2 * s - 1.1 * lam) / dx), math.ceil((2 * s + 0.3 * lam) / dx) + 1)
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


def receiver_delays(scans, echoes, half_window=None):
    """Inter-receiver delay Delta [m] of every echo (see :func:`pair_delays`).

    Needs the dispersion-compensated path domain (metadata thickness_m,
    shear_velocity_m_s, mode), where the carrier's phase advances at the SH_n
    wavenumber k0 of the centre frequency; without that metadata every delay
    is NaN (unmeasured).

    Parameters
    ----------
    scans : ScanSet
    echoes : Echoes  (k echoes)
    half_window : float or None  correlation half-window [m]; default one
        wavelength, about the half-width of the compressed pulse

    Returns
    -------
    (k,) ndarray of float [m]
    """
    h = scans.header
    meta = h.metadata
    out = np.full(len(echoes), np.nan)
    try:
        d = float(meta["thickness_m"])
        cT = float(meta["shear_velocity_m_s"])
        n = SHMode.parse(meta.get("mode", "SH1")).order
    except (KeyError, ValueError, TypeError, GwmapError):
        return out  # delays are an extra: metadata that cannot give them leaves them unmeasured
    if not (math.isfinite(d) and d > 0 and math.isfinite(cT) and cT > 0):
        return out
    fc = n * cT / (2 * d)
    if len(echoes) == 0 or h.frequency <= fc:
        return out
    k0 = 2 * math.pi * math.sqrt(h.frequency**2 - fc**2) / cT
    hw = 2 * math.pi / k0 if half_window is None else float(half_window)
    x = _path_grid(h)
    ranger = DispersionRanger(h, x)
    s = h.receiver_offset
    dead = x <= dead_zone(h)
    for a in range(0, scans.n_frames, 64):  # blocks keep memory flat on long surveys
        sel = (echoes.frame >= a) & (echoes.frame < a + 64)
        if not np.any(sel):
            continue
        idx = np.arange(a, min(a + 64, scans.n_frames))
        sig = scans.samples[idx].astype(float)
        ri = scans.reference_index[idx] if h.n_refs else np.full(len(idx), -1)
        has = ri >= 0
        if np.any(has):
            sig[has] -= h.references[ri[has]]
        g = ranger.analytic(sig)
        g[~has] = np.where(dead, 0.0, g[~has])  # no reference: the direct wave is gated, as in ranging
        out[sel] = pair_delays(g, x, echoes.frame[sel] - a, (echoes.side[sel] > 0).astype(int),
                               2 * echoes.range[sel] - s, s, k0, hw)  # fmt: skip
    return out
