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

from numba import njit
import numpy as np
from scipy.signal import find_peaks, hilbert

from .errors import GwmapError
from .probe import ProbePhysics
from .signal import compensate, dispersion_compensation, matched_filter, refine_peak

__all__ = ["Echoes", "RangingConfig", "range_scans", "RANGERS", "path_envelopes", "iter_blocks", "SignalBlock", "BlockSignals", "EchoPicker", "echoes_from_columns"]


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
            source_lines=p.emat.axial_lines() if p.emat is not None else None, cell=p.scheme_cell)  # fmt: skip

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
    g = np.ascontiguousarray(g, dtype=complex)
    if not 0 < n < g.shape[-1]:
        return g.copy()
    return _cancel(g.reshape(-1, 2, g.shape[-1]), a, n).reshape(g.shape)


@njit(cache=True, nogil=True)
def _cancel(g, a, n):
    """g[:, c, i] - a[i] g[:, 1 - c, i - n] for i >= n (g itself below), part by part
    (as numpy's real-times-complex product rounds: each part once)."""
    out = np.empty_like(g)
    for q in range(g.shape[0]):
        for c in range(2):
            out[q, c, :n] = g[q, c, :n]
            for i in range(n, g.shape[2]):
                o, v = g[q, 1 - c, i - n], g[q, c, i]
                out[q, c, i] = complex(v.real - a[i] * o.real, v.imag - a[i] * o.imag)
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


#: frames per block: keeps memory flat on long surveys (~50 MB a block), and makes the
#: matched filter's product one BLAS call of 512 rows (with BLAS threads, fewer calls
#: wait less for each other)
BLOCK = 256


class BlockSignals:
    """The work of :func:`iter_blocks` on one block of frames, set up once per scan set.

    The parameters are :func:`iter_blocks`' (``frames`` aside). Called on a block's
    frame numbers it gives that block's :class:`SignalBlock`, reading only the scans
    and what it set up; the compiled loops release the GIL, so blocks may be computed
    in any order and on several threads at once, each with the serial pass's bits.
    """

    def __init__(self, scans, method="dispersion", directional=False, probe=None, blank=None):
        h = scans.header
        if method not in RANGERS:
            raise GwmapError(f"ranging method {method!r} is not one of {sorted(RANGERS)}")
        self.scans, self.directional = scans, directional
        self.blank = directional if blank is None else blank
        self.probe = probe = ProbePhysics.from_header(h) if probe is None else probe
        self.x = _path_grid(h)
        self.ranger = RANGERS[method](h, self.x, probe)
        # a block's signals as its ranger takes them: for the compensation's block FFT
        # float32 zero-padded to its length, written once (no cast or padding copy)
        self.width = (self.ranger._nfft, np.float32) if method == "dispersion" else (h.n_samples, np.float64)
        self.ref_peaks = None
        if h.n_refs:
            self.ref_peaks = np.abs(_balance(self.ranger.analytic(h.references.astype(float)), probe)).max(axis=(1, 2))
        # frames without a reference keep their direct wave: blank its dead zone
        # before combining the receivers, or it would leave a ghost at 3 s
        self.dead = self.x <= probe.dead_zone

    def blocks(self, frames=None):
        """The frames (default all) in consecutive blocks of :data:`BLOCK`: a list of arrays."""
        idx_all = np.arange(self.scans.n_frames) if frames is None else np.asarray(frames)
        return [idx_all[a : a + BLOCK] for a in range(0, len(idx_all), BLOCK)]

    def __call__(self, idx) -> SignalBlock:
        """The :class:`SignalBlock` of the frames ``idx`` (one of :meth:`blocks`)."""
        scans, h, dead = self.scans, self.scans.header, self.dead
        ri = scans.reference_index[idx] if h.n_refs else np.full(len(idx), -1)
        has = ri >= 0
        ref_peak = np.ones(len(idx))
        run = len(idx) > 0 and bool(np.all(np.diff(idx) == 1)) and isinstance(scans.samples, np.ndarray)
        if run and np.all(has):  # the same subtraction in one pass, without the masked copies
            out = np.empty((len(idx), scans.samples.shape[1], self.width[0]), self.width[1])
            sig = _minus_references(scans.samples, int(idx[0]), h.references, ri.astype(np.int64), out)
            ref_peak = self.ref_peaks[ri]
        else:
            sig = scans.samples[idx].astype(float)
            if np.any(has):
                sig[has] -= h.references[ri[has]]
                ref_peak[has] = self.ref_peaks[ri[has]]
        g = _balance(self.ranger.analytic(sig), self.probe)
        if np.any(~has):  # the direct wave itself sets the scale
            ref_peak[~has] = np.abs(g[~has][..., dead]).max(axis=(1, 2))
        if self.blank and not np.all(has):
            g = np.where((~has)[:, None, None] & dead[None, None, :], 0.0, g)
        if self.directional:
            env = np.abs(_directional(g, self.x, h.receiver_offset))
        else:
            env = np.abs(g)
        return SignalBlock(idx, g, env, ref_peak, has)


def iter_blocks(scans, method="dispersion", frames=None, directional=False, probe=None, blank=None):
    """The reference-subtracted path-domain signals, a block of frames at a time
    (one :class:`BlockSignals` over the blocks, in order).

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
    signals = BlockSignals(scans, method, directional, probe, blank)
    for idx in signals.blocks(frames):
        yield signals.x, signals(idx)


@njit(cache=True, nogil=True)
def _minus_references(samples, start, refs, ri, out):
    """samples[start + q] - refs[ri[q]] in float64 for the block's frames q (ri >= 0), into
    ``out`` (n, c, >= m): cast to its dtype (the cast numpy's ``astype`` does), zeros past m."""
    n, c, m = ri.shape[0], samples.shape[1], samples.shape[2]
    for q in range(n):
        for k in range(c):
            for i in range(m):
                out[q, k, i] = np.float64(samples[start + q, k, i]) - np.float64(refs[ri[q], k, i])
            out[q, k, m:] = 0.0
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
    x, envs, peaks = _path_grid(scans.header), [], []
    for x, b in iter_blocks(scans, method, frames, directional):
        envs.append(b.envelope)
        peaks.append(b.ref_peak)
    m = len(x)
    return x, (np.concatenate(envs) if envs else np.empty((0, 2, m))), (np.concatenate(peaks) if peaks else np.empty(0))


class EchoPicker:
    """Peaks of the envelopes -> echoes per side (built once per scan set).

    A peak above ``threshold`` times the direct wave's peak, beyond the EMAT's
    footprint (or the dead zone, without a reference), is an echo. With
    side-separated envelopes a peak whose other-receiver copy lies past the
    window is dropped (the separation could not cancel it), and so is a ghost
    4 s behind an echo; without, a peak is an echo of its receiver's side when
    the other receiver shows it 2 s later, and the far copy otherwise.

    The peaks are those of ``scipy.signal.find_peaks`` (height, distance) refined
    by :func:`gwmap.signal.refine_peaks`, computed by one compiled loop over a
    block of frames (the same operations in the same order: the same bits).
    """

    def __init__(self, header, probe, x, config):
        s = header.receiver_offset
        self.x, self.s, self.config = x, s, config
        self.dx = x[1] - x[0]
        self.sep = max(2, int(round(0.5 * header.group_velocity * len(header.excitation) * header.dt / self.dx)))
        self.shift = 2 * s / self.dx  # far copy lags by 2 s in path
        self.gate = probe.dead_zone
        self.x_end = probe.max_path

    def pick_block(self, env, ref_peak, has_reference):
        """Echoes of a block of frames, columnar, in (frame, side, range) order.

        Parameters
        ----------
        env : (b, 2, m) ndarray of float  envelopes over the path grid, [minus, plus]
        ref_peak : (b,) ndarray of float  envelope peak of each frame's direct wave
        has_reference : (b,) ndarray of bool  the frame's direct wave was subtracted

        Returns
        -------
        q : (k,) int64 frame within the block; side : (k,) int8 +1/-1;
        R : (k,) float64 range [m]; amplitude : (k,) float64; order : (k,) int64
        """
        cfg = self.config
        env = np.ascontiguousarray(env, dtype=float)
        ref_peak = np.ascontiguousarray(ref_peak, dtype=float)
        has_reference = np.ascontiguousarray(has_reference, dtype=bool)
        geometry = (float(self.x[0]), float(self.dx), float(self.s), int(self.sep))
        ends = (float(self.x_end), bool(cfg.directional), float(self.shift))
        R, V, N = _pick_block(env, ref_peak, has_reference, float(cfg.threshold), *geometry, float(self.gate), *ends,
                              int(cfg.max_echoes))  # fmt: skip
        for q, c in zip(*np.nonzero(N < 0)):
            idx, _ = find_peaks(env[q, c], height=cfg.threshold * ref_peak[q], distance=self.sep)
            x_min = self.s if has_reference[q] else self.gate
            N[q, c] = _pick_channel(env[q, c], env[q, 1 - c], idx.astype(np.int64), *geometry, float(x_min), *ends,
                                    R[q, c], V[q, c])  # fmt: skip
        q, c, j = np.nonzero(np.arange(R.shape[2])[None, None, :] < N[:, :, None])
        return q.astype(np.int64), (2 * c - 1).astype(np.int8), R[q, c, j], V[q, c, j], j.astype(np.int64)

    def __call__(self, env, ref_peak, has_reference):
        """Echoes of one frame: dict side -> sorted list of (R [m], amplitude)."""
        one = (np.asarray(env)[None], np.array([ref_peak], dtype=float), np.array([bool(has_reference)]))
        _, side, R, v, _ = self.pick_block(*one)
        return {sd: [(float(r), float(a)) for r, a, c in zip(R, v, side) if c == sd] for sd in (-1, 1)}


@njit(cache=True, nogil=True)
def _find_peaks(e, height, distance):
    """Indices of ``scipy.signal.find_peaks(e, height=height, distance=distance)``
    (integer ``distance`` >= 1): local maxima (a plateau by its middle sample), those
    at least ``height``, then the highest first, each removing the lower peaks closer
    than ``distance``. Returns (peaks, tied): with ``tied`` two candidates are exactly
    as high, whose order scipy's sort decides (the caller asks scipy then)."""
    n = e.shape[0]
    peaks = np.empty(n // 2 + 2, np.int64)
    m, i = 0, 1
    while i < n - 1:
        if e[i - 1] < e[i]:
            ahead = i + 1
            while ahead < n - 1 and e[ahead] == e[i]:
                ahead += 1
            if e[ahead] < e[i]:
                peaks[m] = (i + ahead - 1) // 2
                m += 1
                i = ahead
        i += 1
    k = 0
    for a in range(m):
        if height <= e[peaks[a]]:
            peaks[k] = peaks[a]
            k += 1
    peaks = peaks[:k]
    keep = np.ones(k, np.bool_)
    order = np.argsort(e[peaks], kind="mergesort")
    for r in range(k - 1):
        if e[peaks[order[r]]] == e[peaks[order[r + 1]]]:
            return peaks, True
    for r in range(k - 1, -1, -1):
        j = order[r]
        if not keep[j]:
            continue
        a = j - 1
        while a >= 0 and peaks[j] - peaks[a] < distance:
            keep[a] = False
            a -= 1
        a = j + 1
        while a < k and peaks[a] - peaks[j] < distance:
            keep[a] = False
            a += 1
    return peaks[keep], False


@njit(cache=True, nogil=True)
def _interp_index(xv, fp):
    """``numpy.interp(xv, arange(len(fp)), fp)`` at one point (numpy's own formula)."""
    n = fp.shape[0]
    if np.isnan(xv):
        return xv
    if xv < 0.0:
        return fp[0]
    if xv >= n - 1:
        return fp[n - 1]
    j = int(np.floor(xv))
    if j == xv:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / 1.0
    out = slope * (xv - j) + fp[j]
    if np.isnan(out):
        out = slope * (xv - (j + 1)) + fp[j + 1]
        if np.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@njit(cache=True, nogil=True)
def _pick_channel(e, o, idx, x0, dx, s, sep, x_min, x_end, directional, shift, out_R, out_v):
    """Echoes of one receiver channel ``e`` (``o`` the other one) at its peaks ``idx``:
    fills ``out_R``, ``out_v`` with the first ones by (R, amplitude) and returns their count."""
    fr = np.empty(idx.shape[0])
    fv = np.empty(idx.shape[0])
    nf = 0
    for i in idx:
        p, v = refine_peak(e, i)
        xp = x0 + p * dx
        R = (xp + s) / 2
        if xp <= x_min:  # inside the EMAT footprint: the direct wave (or its residue)
            continue
        if directional:
            if xp > x_end - 2 * s:
                continue
            # the channel is already this side's; drop ghosts 4 s behind an echo
            ghost = False
            for k in range(nf):
                if abs(xp - (2 * fr[k] - s) - 4 * s) < sep * dx and v <= 1.1 * fv[k]:
                    ghost = True
                    break
            if ghost:
                continue
        else:
            ahead = _interp_index(p + shift, o)
            if not (ahead >= _interp_index(p - shift, o) and ahead >= 0.25 * v):
                continue
        fr[nf] = R
        fv[nf] = v
        nf += 1
    for a in range(1, nf):  # sorted by (R, amplitude), as Python sorts the tuples
        r, v = fr[a], fv[a]
        b = a - 1
        while b >= 0 and (fr[b] > r or (fr[b] == r and fv[b] > v)):
            fr[b + 1], fv[b + 1] = fr[b], fv[b]
            b -= 1
        fr[b + 1], fv[b + 1] = r, v
    n = min(nf, out_R.shape[0])
    out_R[:n] = fr[:n]
    out_v[:n] = fv[:n]
    return n


@njit(cache=True, nogil=True)
def _pick_block(env, ref_peak, has_ref, threshold, x0, dx, s, sep, gate, x_end, directional, shift, cap):
    """Echoes of a block (b, 2, m) of envelopes: ranges, amplitudes (b, 2, cap), counts
    (b, 2), -1 where two peaks tie in height (see :func:`_find_peaks`)."""
    b = env.shape[0]
    R = np.zeros((b, 2, cap))
    V = np.zeros((b, 2, cap))
    N = np.zeros((b, 2), np.int64)
    for q in range(b):
        x_min = s if has_ref[q] else gate
        for c in range(2):
            idx, tied = _find_peaks(env[q, c], threshold * ref_peak[q], sep)
            if tied:
                N[q, c] = -1  # for the caller: scipy's find_peaks breaks the tie
                continue
            N[q, c] = _pick_channel(env[q, c], env[q, 1 - c], idx, x0, dx, s, sep, x_min, x_end, directional, shift,
                                    R[q, c], V[q, c])  # fmt: skip
    return R, V, N


def echoes_from_columns(parts, n_frames) -> Echoes:
    """Columnar :class:`Echoes` from per-block columns (frame, side, R, amplitude, order)."""
    cols = list(zip(*parts)) if parts else [()] * 5
    dtypes = (np.int64, np.int8, float, float, np.int64)
    frame, side, R, amp, order = (np.concatenate(c).astype(d) if c else np.empty(0, d) for c, d in zip(cols, dtypes))
    return Echoes(frame=frame, side=side, range=R, amplitude=amp, order=order, n_frames=n_frames)


def range_scans(scans, config: RangingConfig = RangingConfig(), probe=None) -> Echoes:
    """Echoes of every frame of a :class:`~gwmap.scans.ScanSet`.

    Parameters
    ----------
    scans : ScanSet
    config : RangingConfig
    probe : ProbePhysics or None  default: built from the scans' header
    """
    probe = ProbePhysics.from_header(scans.header) if probe is None else probe
    parts, picker = [], None
    for x, b in iter_blocks(scans, config.method, directional=config.directional, probe=probe):
        picker = picker or EchoPicker(scans.header, probe, x, config)
        q, side, R, v, order = picker.pick_block(b.envelope, b.ref_peak, b.has_reference)
        parts.append((np.asarray(b.frames, dtype=np.int64)[q], side, R, v, order))
    return echoes_from_columns(parts, scans.n_frames)
