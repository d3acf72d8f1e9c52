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

import numpy as np

from .errors import GwmapError
from .probe import ProbePhysics
from scipy.signal import find_peaks, hilbert

from .signal import compensate, dispersion_compensation, matched_filter, refine_peaks

__all__ = ["Echoes", "RangingConfig", "range_scans", "RANGERS", "path_envelopes", "iter_blocks", "SignalBlock", "EchoPicker", "echo_rows", "echoes_from_rows"]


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

    def __init__(self, header, x, probe=None):
        self.header = header
        self.x = x  # (m,) path-length grid [m]
        self.probe = ProbePhysics.from_header(header) if probe is None else probe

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
        tau = self.probe.chain_delay_envelope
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

    def __init__(self, header, x, probe=None):
        super().__init__(header, x, probe)
        p = self.probe
        if p.thickness is None:
            raise GwmapError(
                "ranging method 'dispersion' needs metadata thickness_m, shear_velocity_m_s and mode in the scan file; "
                "add them or use the 'envelope' method"
            )
        d, cT, n = p.thickness, p.shear_velocity, p.mode_order
        self._nfft, self._band, self._kernel, self._norm = dispersion_compensation(
            header.excitation, header.dt, header.n_samples, header.t0, p.chain_delay, d, cT, n, x,
            source_lines=p.emat.axial_lines() if p.emat is not None else None)  # fmt: skip

    def analytic(self, signals):
        return compensate(signals, self._nfft, self._band, self._kernel, self._norm)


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


def _balance(g, probe):
    """The path-domain signals (..., 2, m) with the plus receiver's chain balanced to the minus one's.

    ``gwmap calibrate`` measures the plus channel's complex factor b = gain e^{i phase}
    (:attr:`ProbePhysics.channel_balance`); the analytic signals are linear in the
    A-scans, so dividing the plus one by b undoes it before the receivers are
    subtracted from each other (an unbalanced pair leaves a phantom of |1 - b| of
    every echo on the other side). Balanced receivers leave ``g`` untouched.
    """
    if probe.balanced:
        return g
    out = np.array(g, dtype=complex, copy=True)
    out[..., 1, :] /= probe.channel_balance
    return out


@dataclass(frozen=True)
class SignalBlock:
    """Path-domain signals of a block of consecutive frames (one pass over the scans).

    Attributes
    ----------
    frames : (b,) ndarray of int  frame numbers
    analytic : (b, 2, m) ndarray of complex  each receiver's matched-filter output over
        path length [minus, plus], the direct wave subtracted (frames with a reference)
        or blanked inside the dead zone (frames without one, when ``directional``)
    envelope : (b, 2, m) ndarray of float  the envelopes ranging picks: side-separated
        |D-|, |D+| when ``directional``, else the receivers' own
    ref_peak : (b,) ndarray of float  envelope peak of each frame's direct wave
    has_reference : (b,) ndarray of bool
    """

    frames: np.ndarray
    analytic: np.ndarray
    envelope: np.ndarray
    ref_peak: np.ndarray
    has_reference: np.ndarray


#: frames per block: keeps memory flat on long surveys
BLOCK = 64


def iter_blocks(scans, method="dispersion", frames=None, directional=False, probe=None, blank=None):
    """The reference-subtracted path-domain signals, a block of frames at a time.

    Parameters
    ----------
    scans : ScanSet
    method : str  a key of :data:`RANGERS`
    frames : (b,) array of int or None  frames to process (default all)
    directional : bool  combine the receivers into side-separated envelopes
    probe : ProbePhysics or None  default: built from the scans' header
    blank : bool or None  zero the analytic signals of frames without a reference
        inside the dead zone (default: with ``directional``)

    Yields
    ------
    x : (m,) ndarray [m], and a :class:`SignalBlock`
    """
    h = scans.header
    if method not in RANGERS:
        raise GwmapError(f"ranging method {method!r} is not one of {sorted(RANGERS)}")
    probe = ProbePhysics.from_header(h) if probe is None else probe
    x = _path_grid(h)
    ranger = RANGERS[method](h, x, probe)
    idx_all = np.arange(scans.n_frames) if frames is None else np.asarray(frames)
    ref_peaks = None
    if h.n_refs:
        ref_peaks = np.abs(_balance(ranger.analytic(h.references.astype(float)), probe)).max(axis=(1, 2))
    # frames without a reference keep their direct wave: blank its dead zone
    # before combining the receivers, or it would leave a ghost at 3 s
    dead = x <= probe.dead_zone
    for a in range(0, len(idx_all), BLOCK):
        idx = idx_all[a : a + BLOCK]
        sig = scans.samples[idx].astype(float)
        ri = scans.reference_index[idx] if h.n_refs else np.full(len(idx), -1)
        has = ri >= 0
        ref_peak = np.ones(len(idx))
        if np.any(has):
            sig[has] -= h.references[ri[has]]
            ref_peak[has] = ref_peaks[ri[has]]
        g = _balance(ranger.analytic(sig), probe)
        if np.any(~has):  # the direct wave itself sets the scale
            ref_peak[~has] = np.abs(g[~has][..., dead]).max(axis=(1, 2))
        if directional if blank is None else blank:
            g = np.where((~has)[:, None, None] & dead[None, None, :], 0.0, g)
        if directional:
            env = np.abs(_directional(g, x, h.receiver_offset))
        else:
            env = np.abs(g)
        yield x, SignalBlock(idx, g, env, ref_peak, has)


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
    x, envs, peaks = _path_grid(scans.header), [], []
    for x, b in iter_blocks(scans, method, frames, directional):
        envs.append(b.envelope)
        peaks.append(b.ref_peak)
    m = len(x)
    return x, (np.concatenate(envs) if envs else np.empty((0, 2, m))), (np.concatenate(peaks) if peaks else np.empty(0))


class EchoPicker:
    """Peaks of one frame's envelopes -> echoes per side (built once per scan set).

    A peak above ``threshold`` times the direct wave's peak, beyond the EMAT's
    footprint (or the dead zone, without a reference), is an echo. With
    side-separated envelopes a peak whose other-receiver copy lies past the
    window is dropped (the separation could not cancel it), and so is a ghost
    4 s behind an echo; without, a peak is an echo of its receiver's side when
    the other receiver shows it 2 s later, and the far copy otherwise.
    """

    def __init__(self, header, probe, x, config):
        s = header.receiver_offset
        self.x, self.s, self.config = x, s, config
        self.dx = x[1] - x[0]
        self.sep = max(2, int(round(0.5 * header.group_velocity * len(header.excitation) * header.dt / self.dx)))
        self.shift = 2 * s / self.dx  # far copy lags by 2 s in path
        self.gate = probe.dead_zone
        self.x_end = probe.max_path

    def __call__(self, env, ref_peak, has_reference):
        """Echoes of one frame: dict side -> sorted list of (R [m], amplitude)."""
        cfg, s, dx, sep = self.config, self.s, self.dx, self.sep
        x_min = s if has_reference else self.gate
        found = {-1: [], 1: []}
        for c, side in ((0, -1), (1, 1)):
            e, o = env[c], env[1 - c]
            idx, _ = find_peaks(e, height=cfg.threshold * ref_peak, distance=sep)
            pos, val = refine_peaks(e, idx)
            for p, v in zip(pos, val):
                xp = self.x[0] + p * dx
                R = (xp + s) / 2
                if xp <= x_min:  # inside the EMAT footprint: the direct wave (or its residue)
                    continue
                if cfg.directional:
                    if xp > self.x_end - 2 * s:
                        continue
                    # the channel is already this side's; drop ghosts 4 s behind an echo
                    ghost = any(abs(xp - (2 * r0 - s) - 4 * s) < sep * dx and v <= 1.1 * v0 for r0, v0 in found[side])
                    if not ghost:
                        found[side].append((R, v))
                    continue
                ahead = np.interp(p + self.shift, np.arange(len(o)), o)
                behind = np.interp(p - self.shift, np.arange(len(o)), o)
                if ahead >= behind and ahead >= 0.25 * v:
                    found[side].append((R, v))
        return {side: sorted(found[side])[: cfg.max_echoes] for side in (-1, 1)}


def echo_rows(frame, found):
    """Rows (frame, side, R, amplitude, order) of one frame's picked echoes."""
    return [(frame, side, R, v, order) for side in (-1, 1) for order, (R, v) in enumerate(found[side])]


def echoes_from_rows(rows, n_frames) -> Echoes:
    """Columnar :class:`Echoes` from rows (frame, side, R, amplitude, order)."""
    a = np.array(rows, dtype=float).reshape(-1, 5)
    return Echoes(
        frame=a[:, 0].astype(np.int64),
        side=a[:, 1].astype(np.int8),
        range=a[:, 2],
        amplitude=a[:, 3],
        order=a[:, 4].astype(np.int64),
        n_frames=n_frames,
    )


def range_scans(scans, config: RangingConfig = RangingConfig(), probe=None) -> Echoes:
    """Echoes of every frame of a :class:`~gwmap.scans.ScanSet`.

    Parameters
    ----------
    scans : ScanSet
    config : RangingConfig
    probe : ProbePhysics or None  default: built from the scans' header
    """
    probe = ProbePhysics.from_header(scans.header) if probe is None else probe
    rows, picker = [], None
    for x, b in iter_blocks(scans, config.method, directional=config.directional, probe=probe):
        picker = picker or EchoPicker(scans.header, probe, x, config)
        for q, f in enumerate(b.frames):
            rows += echo_rows(int(f), picker(b.envelope[q], b.ref_peak[q], bool(b.has_reference[q])))
    return echoes_from_rows(rows, scans.n_frames)
