"""Chain delay, shear velocity and channel balance from the direct-wave references.

Each reference row r holds the direct wave at both receivers on a clear plate. On
the fit band (the excitation spectrum above 1e-2 of its peak) its spectra D_rc(w)
(c = minus, plus) are compared with the exact direct wave M_c(w; c_T) of the
EMAT (:class:`~gwmap.calibrate.model.DirectWaveModel`):

    D_rc(w) = a_rc e^{-i w delta_r} M_c(w; c_T) + noise

with a complex amplitude a_rc per channel (transduction gain and phase, any
frequency-independent phase of the chain), one delay delta_r per row, shared by
both channels (the chain's delay, what ranging corrects with one number), and one
shear velocity for the plate. For given (delta, c_T) the amplitudes are linear
least squares, a = <M e^{-i w delta}, D> / |M|^2, so the misfit is

    RSS_r(delta, c_T) = sum_c |D_rc|^2 - |sum_w conj(M_c) D_rc e^{i w delta}|^2 / |M_c|^2

minimised over delta per row (a cross-correlation of analytic signals, coarse on
a dt / 4 grid then Brent) and over c_T for all rows together (a scan of +-15 %
then Brent). Why c_T and not only delta: the EMAT's lines lie 10 mm to 70 mm from
each receiver and interfere with the phase k p / 2 per row, so the direct wave's
shape fixes the wavenumber k(w) = sqrt(w^2 / c_T^2 - (n pi / d)^2) (d from the
file); a wrong c_T (1 %: k off by ~2 %) would otherwise bias delta by ~50 ns. The
direct waves at -s and +s see the same set of line distances (the EMAT is
symmetric), so they do not give two path lengths: the spread of the lines does,
and an edge shot (:mod:`gwmap.calibrate.edge`) gives the long ones.

The channel balance of a row is b_r = a_r,plus / a_r,minus: the model already holds
the mirror symmetry of the two direct waves (equal for an even number of rows,
opposite for an odd one), so b = 1 for balanced receivers. It multiplies the plus
channel's positive-frequency (analytic) spectrum: a phase b > 0 is a lead.

Uncertainties (one standard deviation): the least-squares covariance of all the
parameters together (c_T, every delta_r and amplitude) under white noise whose level
each record's residual gives (a sandwich estimate, since the bins of a zero-padded
windowed record are correlated; :func:`_covariance`), so the coupling of c_T and
delta is in it; for a mean over rows, plus the rows' excess spread: the between-row
variance their own noise does not explain (directions that differ). A model mismatch
(a real EMAT, the full-wave model's discretisation) raises the residual and so the
noise level, but a mismatch that mimics a delay is not seen: on full-wave references
the delay differs from the model's own 0.2 m calibration by ~0.1 us, its group
velocity being ~0.14 % slow (tests/test_calibrate.py).
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.optimize import minimize_scalar

from ..errors import ScanFileError
from .model import DirectWaveModel

__all__ = ["ReferenceFit", "fit_references", "check_references"]

#: c_T is searched within this fraction of the claimed value
SEARCH = 0.15
#: relative step of the c_T scan before Brent (the misfit is unimodal over +-15 % with
#: a basin far wider than this: 1 % of c_T moves the phase at 70 mm by ~0.4 rad)
SCAN_STEP = 0.05
#: half-width [s] of the per-row delay search around the previous estimate
LOCAL = 3e-6


@dataclass(frozen=True)
class ReferenceFit:
    """What the references tell (SI; sigma: one standard deviation).

    Attributes
    ----------
    shear_velocity, shear_velocity_sigma : float  c_T [m/s]
    delay, delay_sigma : float  delta [s], the chain's delay against the model (mean over rows)
    balance : complex  plus channel relative to minus (mean over rows)
    gain_sigma : float  of |balance|
    phase_sigma : float  of arg(balance) [rad]
    row_delay : (r,) ndarray  delta of each reference row [s]
    row_balance : (r,) ndarray of complex
    row_shear_velocity : (r,) ndarray  c_T each row alone would give [m/s] (one Newton step)
    shear_velocity_delay_covariance : float  cov(c_T, delta) of the fit [m/s s], to carry the
        c_T uncertainty into a delay that depends on c_T
    residual : float  relative misfit sqrt(RSS / |D|^2) over the fit band
    window_end : float  end of the fitted part of each record [s] (echoes after it are ignored)
    """

    shear_velocity: float
    shear_velocity_sigma: float
    delay: float
    delay_sigma: float
    balance: complex
    gain_sigma: float
    phase_sigma: float
    row_delay: np.ndarray
    row_balance: np.ndarray
    row_shear_velocity: np.ndarray
    shear_velocity_delay_covariance: float
    residual: float
    window_end: float

    @property
    def n_rows(self) -> int:
        """Reference rows fitted."""
        return len(self.row_delay)


class _Problem:
    """The misfit of every reference row against the model, as a function of (delta, c_T)."""

    def __init__(self, model: DirectWaveModel, references):
        self.model = model
        s = model.setup
        self.w = 2 * math.pi * model.f[model.band]
        self.raw = np.asarray(references, float)
        self.D = np.fft.rfft(self.raw, model.nfft, axis=-1)[..., model.band]
        self.window_end = s.t0 + s.n_samples * s.dt
        self.win = np.ones(s.n_samples)
        self.cache = {}

    def set_window(self, t_end, taper):
        """Fit only the records up to t_end [s], a cosine taper of ``taper`` [s] after."""
        s = self.model.setup
        t = s.t0 + np.arange(s.n_samples) * s.dt
        u = np.clip((t - t_end) / taper, 0.0, 1.0)
        win = np.where(t <= t_end, 1.0, 0.5 * (1 + np.cos(math.pi * u)))
        self.D = np.fft.rfft(self.raw * win, self.model.nfft, axis=-1)[..., self.model.band]
        self.win = win
        self.window_end = float(min(t_end + taper, t[-1] + s.dt))
        self.cache = {}

    def spectra(self, cT):
        """(conj(M_c) D_rc (r, 2, F), |M_c|^2 (2,)) at c_T, the last one cached."""
        if cT not in self.cache:
            M = self.model.receiver_spectra(cT)
            self.cache = {cT: (np.conj(M)[None] * self.D, np.sum(np.abs(M) ** 2, axis=-1))}
        return self.cache[cT]

    def gain(self, cT, deltas, rows=slice(None)):
        """(r, q) sum_c |X_rc(delta)|^2 / |M_c|^2 at delays deltas (r, q) [s] of ``rows``."""
        C, nM = self.spectra(cT)
        ph = np.exp(1j * deltas[..., None] * self.w)  # (r, q, F)
        X = np.einsum("rcf,rqf->rqc", C[rows], ph)
        return np.sum(np.abs(X) ** 2 / nM, axis=-1)

    def amplitudes(self, cT, delta):
        """(r, 2) least-squares complex amplitudes a_rc at delays delta (r,)."""
        C, nM = self.spectra(cT)
        X = np.einsum("rcf,rf->rc", C, np.exp(1j * delta[:, None] * self.w))
        return X / nM

    def rss(self, cT, delta):
        """(r,) misfit of each row at its delay delta (r,)."""
        total = np.sum(np.abs(self.D) ** 2, axis=(1, 2))
        return total - self.gain(cT, delta[:, None])[:, 0]

    def coarse_delay(self, cT):
        """(r,) delay of each row from the analytic cross-correlation on a dt / 4 grid (any lag)."""
        C, nM = self.spectra(cT)
        m = self.model
        up = 4
        n = up * m.nfft
        full = np.zeros(C.shape[:2] + (n,), complex)
        full[..., np.nonzero(m.band)[0]] = C
        X = np.fft.ifft(full, axis=-1) * n  # X(delta_k), delta_k = k dt / up, circular
        g = np.sum(np.abs(X) ** 2 / nM[None, :, None], axis=1)
        k = np.argmax(g, axis=-1)
        k = np.where(k > n // 2, k - n, k)
        return k * m.setup.dt / up

    def best_delay(self, cT, start):
        """(r,) delay of each row minimising its misfit at c_T, searched near ``start`` (r,)."""
        dt = self.model.setup.dt
        offs = np.arange(-LOCAL, LOCAL + dt / 8, dt / 4)
        g = self.gain(cT, start[:, None] + offs[None, :])
        first = start + offs[np.argmax(g, axis=-1)]
        out = np.empty_like(first)
        for r, d0 in enumerate(first):
            def neg(d, r=r):
                return -self.gain(cT, np.full((1, 1), d), slice(r, r + 1))[0, 0]

            out[r] = minimize_scalar(neg, bounds=(d0 - dt / 4, d0 + dt / 4), method="bounded",
                                     options={"xatol": 1e-13}).x  # fmt: skip
        return out


def _profile(problem, cT, start):
    """(total misfit, (r,) delays, (r,) per-row misfits) at c_T, delays searched near ``start``."""
    delta = problem.best_delay(cT, start)
    r = problem.rss(cT, delta)
    return float(np.sum(r)), delta, r


def check_references(references, where="scans"):
    """The references (r, 2, n) as float, refused in one line when there are none or a channel is dead."""
    ref = np.asarray(references, float)
    if ref.ndim != 3 or ref.shape[0] == 0:
        raise ScanFileError(f"{where}: /references holds no direct-wave shots; calibration needs them (shots of the "
                            "same EMAT on a clear plate; import them with the A-scans as 'references')")  # fmt: skip
    energy = np.sum(ref**2, axis=-1)
    for r, c in zip(*np.nonzero(~(energy > 0))):
        name = ("minus", "plus")[c]
        raise ScanFileError(f"{where}: /references row {r}, channel {name} is all zero (a dead receiver?); "
                            "record the reference again or drop that row")  # fmt: skip
    return ref


def fit_references(model: DirectWaveModel, references, where="scans") -> ReferenceFit:
    """Fit the direct-wave model to every reference row (see the module docstring).

    Parameters
    ----------
    model : DirectWaveModel  of the scan file's probe
    references : (r, 2, n_samples) ndarray of float  the file's /references
    where : str  the file, for messages

    Returns
    -------
    ReferenceFit

    Raises
    ------
    ScanFileError  no references, or a dead channel in one
    """
    p = _Problem(model, check_references(references, where))
    s = model.setup
    cT0 = s.shear_velocity
    d0 = p.coarse_delay(cT0)
    # fit the direct wave alone: a clear plate's own edges may echo later in the record
    burst = len(s.excitation) * s.dt
    t_end = float(np.max(d0)) + model.energy_end(cT0 * (1 - SEARCH)) + 2 * burst
    if t_end < s.t0 + (s.n_samples - 1) * s.dt:
        p.set_window(t_end, burst)
    grid = cT0 * (1 + np.arange(-SEARCH, SEARCH + SCAN_STEP / 2, SCAN_STEP))
    scan, start = [], d0
    for c in grid:
        tot, start, _ = _profile(p, c, start)
        scan.append((tot, c, start))
    best = int(np.argmin([t for t, _, _ in scan]))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    seed = scan[best][2]
    res = minimize_scalar(lambda c: _profile(p, c, seed)[0], bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-7 * cT0})  # fmt: skip
    cT = float(res.x)
    if abs(cT / cT0 - 1) > SEARCH - SCAN_STEP / 2:
        raise ScanFileError(f"{where}: the references fit best at the end of the c_T search ({cT:.0f} m/s, "
                            f"+-{100 * SEARCH:.0f} % of shear_velocity_m_s {cT0:.0f}); check shear_velocity_m_s, "
                            "thickness_m, mode and the EMAT in /metadata, and that /references are direct-wave "
                            "shots")  # fmt: skip
    return _summarise(p, cT, seed)


def _covariance(p, cT, delta, a):
    """Covariance of the fitted (c_T, delta_1..R, Re a_rc, Im a_rc) under white noise (sandwich).

    The misfit is linear least squares in the bins' real and imaginary parts, with the
    Jacobian columns u (complex, one per parameter) on the fit band; the bins of a
    zero-padded windowed record are correlated, so the covariance is
    A^-1 B A^-1 with A = Re(U^H U) and B = sigma^2 sum_t w_t^2 Re(u~_t) Re(u~_t)^T,
    u~_t = sum_f u_f e^{i w_f t} the columns in the time domain (w_t the window),
    and the noise variance per sample of each record from its residual,
    sigma^2 = RSS / (n_band sum_t w_t^2).

    Returns
    -------
    (1 + 5 R, 1 + 5 R) ndarray  parameter order: c_T [m/s], delta_r [s], then
        (Re a_r,minus, Im a_r,minus, Re a_r,plus, Im a_r,plus) for each row r
    """
    m = p.model
    M = m.receiver_spectra(cT)
    h = 1e-4 * cT
    dM = (m.receiver_spectra(cT + h) - m.receiver_spectra(cT - h)) / (2 * h)
    R = len(delta)
    A = np.zeros((1 + 5 * R, 1 + 5 * R))
    B = np.zeros_like(A)
    bins = np.nonzero(m.band)[0]
    w2 = p.win**2
    n = len(w2)
    for r in range(R):
        E = np.exp(-1j * p.w * delta[r])
        for c in (0, 1):
            fit = a[r, c] * M[c] * E
            cols = np.stack([a[r, c] * dM[c] * E, -1j * p.w * fit, M[c] * E, 1j * M[c] * E])
            sig2 = float(np.sum(np.abs(p.D[r, c] - fit) ** 2)) / (len(bins) * float(np.sum(w2)))
            full = np.zeros((4, m.nfft), complex)
            full[:, bins] = cols
            ut = (np.fft.ifft(full, axis=-1) * m.nfft)[:, :n].real
            idx = np.array([0, 1 + r, 1 + R + 4 * r + 2 * c, 2 + R + 4 * r + 2 * c])
            A[np.ix_(idx, idx)] += np.real(np.conj(cols) @ cols.T)
            B[np.ix_(idx, idx)] += sig2 * (ut * w2) @ ut.T
    # the parameters' units differ by ~1e12 (s against m/s): invert the equilibrated matrix
    d = 1.0 / np.sqrt(np.maximum(np.diag(A), 1e-300))
    Ai = np.linalg.pinv(A * np.outer(d, d)) * np.outer(d, d)
    return Ai @ B @ Ai


def _balance_gradients(a, R):
    """d|b|, d arg b (rows: the mean b, then each row's b_r) over the amplitude parameters (4 R,)."""
    b = a[:, 1] / a[:, 0]
    bm = np.mean(b)

    def grad(kappa, ref):
        # d ref = sum kappa_k (dRe_k + i dIm_k): d|ref| = Re(q dz) / |ref|, d arg = Im(q dz) / |ref|^2, q = conj(ref) kappa
        q = np.conj(ref) * kappa
        g_abs = np.stack([q.real, -q.imag], axis=-1).ravel() / abs(ref)
        g_arg = np.stack([q.imag, q.real], axis=-1).ravel() / abs(ref) ** 2
        return g_abs, g_arg

    out = []
    for rows, scale, ref in [(range(R), 1.0 / R, bm)] + [([r], 1.0, b[r]) for r in range(R)]:
        kappa = np.zeros((R, 2), complex)
        for r in rows:
            kappa[r, 0] = -scale * a[r, 1] / a[r, 0] ** 2
            kappa[r, 1] = scale / a[r, 0]
        out.append(grad(kappa.ravel(), ref))
    return b, bm, out


def _with_excess(var_mean, values, var_rows):
    """sigma of a mean over rows: its statistical variance plus the rows' excess spread
    (the between-row variance their own noise does not explain: directions that differ)."""
    if len(values) < 2:
        return math.sqrt(max(var_mean, 0.0))
    excess = max(float(np.var(values, ddof=1)) - float(np.mean(var_rows)), 0.0)
    return math.sqrt(max(var_mean, 0.0) + excess)


def _summarise(p, cT, seed):
    """The fit at the optimum c_T: delays, balances and their uncertainties."""
    tot, delta, rss_r = _profile(p, cT, seed)
    R = len(delta)
    a = p.amplitudes(cT, delta)
    cov = _covariance(p, cT, delta, a)
    # each row's own c_T, one Newton step on its misfit (delays re-optimised)
    hc = 2e-3 * cT
    _, _, rp = _profile(p, cT + hc, delta)
    _, _, rm = _profile(p, cT - hc, delta)
    curv = np.maximum((rp + rm - 2 * rss_r) / hc**2, 1e-300)
    row_cT = cT - (rp - rm) / (2 * hc) / curv
    g_delay = np.zeros(len(cov))
    g_delay[1 : 1 + R] = 1.0 / R
    var_delta = np.diag(cov)[1 : 1 + R]
    amp = cov[1 + R :, 1 + R :]
    b, bm, grads = _balance_gradients(a, R)
    (ga, gp), rows = grads[0], grads[1:]
    var_gain_rows = [g @ amp @ g for g, _ in rows]
    var_phase_rows = [g @ amp @ g for _, g in rows]
    total = float(np.sum(np.abs(p.D) ** 2))
    return ReferenceFit(
        shear_velocity=cT,
        shear_velocity_sigma=_with_excess(cov[0, 0], row_cT, [R * cov[0, 0]] * R),
        delay=float(np.mean(delta)),
        delay_sigma=_with_excess(g_delay @ cov @ g_delay, delta, var_delta),
        shear_velocity_delay_covariance=float(cov[0] @ g_delay),
        balance=complex(bm),
        gain_sigma=_with_excess(ga @ amp @ ga, np.abs(b), var_gain_rows),
        phase_sigma=_with_excess(gp @ amp @ gp, np.angle(b / bm), var_phase_rows),
        row_delay=delta,
        row_balance=b,
        row_shear_velocity=row_cT,
        residual=math.sqrt(max(tot, 0.0) / total) if total > 0 else math.nan,
        window_end=p.window_end,
    )
