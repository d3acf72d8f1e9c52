"""The simulated reference a measured one is compared with: the EMAT's exact direct wave.

The direct wave from the PPM EMAT to a receiver is known up to the EMAT's extent,
and that extent is known too: ``magnet_rows`` rows of width ``period_m`` / 2, whose
force pattern is a set of line sources across the axis at the row boundaries
(weights +1, -2, +2, ..., :meth:`gwmap.physics.PPMEmat.source_lines`), each
``aperture_m`` long; the receivers are lines of the same length at -s and +s. At
10 mm to 70 mm from the lines (s = 40 mm, a 60 mm EMAT) the receivers are in the
near field, so this module evaluates the exact line-to-line integral of the 2-D
Green's function ``-i/4 H0^(2)(k r)`` of the scalar SH_n plate equation
(evanescent ``K0(kappa r) / 2 pi`` below cutoff), the very direct wave the ray
model simulates (:mod:`gwmap.simulate.rays`): for a ray-simulated file the model
equals the stored reference to float32 rounding, and the full-wave model differs
by its discretisation.

The same model gives the calibration pulse of the simulated scans
(:mod:`gwmap.simulate.calibration`): the one-way trace on a receiver line at
``CALIBRATION_DISTANCE`` on the axis. Its delays under the two estimators
(``dispersion_delay``, ``envelope_delay``) are what a chain without delay would
have as ``calibration_delay_s`` / ``calibration_delay_envelope_s``; a chain that
delays every signal by delta adds delta to both, since both estimators are exact
under a pure time shift.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.fft import next_fast_len

from ..errors import GwmapError, ScanFileError
from ..physics import PPMEmat, SHMode, group_velocity, wavelength
from ..simulate.calibration import CALIBRATION_DISTANCE, dispersion_delay, envelope_delay
from ..simulate.rays import line_to_line

__all__ = ["ProbeSetup", "DirectWaveModel", "probe_setup"]

#: fit band: frequencies where the excitation spectrum exceeds this fraction of its peak (-40 dB:
#: all but 1e-4 of its energy)
FIT_BAND = 1e-2
#: band of the calibration pulse (the ray model's, so its delays agree with a ray file's)
PULSE_BAND = 1e-7


@dataclass(frozen=True)
class ProbeSetup:
    """What the calibration needs from a scan file's header (SI).

    Attributes
    ----------
    excitation : (q,) ndarray of float  drive signal sampled every dt from t = 0
    dt : float  [s]
    t0 : float  time of sample 0 after the start of the excitation [s]
    n_samples : int
    receiver_offset : float  s [m]
    frequency : float  centre frequency [Hz]
    thickness : float  d [m]
    shear_velocity : float  c_T the file claims [m/s]
    mode_order : int  n of SH_n
    emat : PPMEmat  the EMAT at the claimed c_T
    period_matched : bool  True when the file's period is only the mode's wavelength at
        the claimed c_T (``/metadata period_matched``: the probe file left
        ``transducer.period_mm`` out): the model's period then follows the c_T it is
        evaluated at (:meth:`emat_at`), as a matched EMAT's does
    """

    excitation: np.ndarray
    dt: float
    t0: float
    n_samples: int
    receiver_offset: float
    frequency: float
    thickness: float
    shear_velocity: float
    mode_order: int
    emat: PPMEmat
    period_matched: bool = False

    def emat_at(self, shear_velocity) -> PPMEmat:
        """The EMAT at c_T [m/s]: the file's, or when ``period_matched`` the one whose
        period is the mode's wavelength at this c_T and the centre frequency."""
        if not self.period_matched:
            return self.emat
        period = wavelength(SHMode(self.mode_order), self.frequency, self.thickness, shear_velocity)
        return replace(self.emat, period=float(period))

    def group_velocity(self, shear_velocity=None) -> float:
        """Exact c_g [m/s] at the centre frequency for c_T (default the claimed one)."""
        cT = self.shear_velocity if shear_velocity is None else shear_velocity
        return float(group_velocity(SHMode(self.mode_order), self.frequency, self.thickness, cT))


def probe_setup(header, where="scans") -> ProbeSetup:
    """The :class:`ProbeSetup` of a ScanHeader, refusing a header the model cannot describe.

    Raises
    ------
    ScanFileError  naming the missing or bad /metadata key and the fix
    """
    meta = header.metadata
    fix = "add it to /metadata (the probe file's plate, material and transducer sections) and calibrate again"
    vals = {}
    for key in ("thickness_m", "shear_velocity_m_s", "period_m", "aperture_m", "magnet_rows"):
        if key not in meta:
            raise ScanFileError(f"{where}: /metadata has no {key}, which calibration needs for the EMAT's direct "
                                f"wave; {fix}")  # fmt: skip
        try:
            vals[key] = float(meta[key])
        except (TypeError, ValueError):
            vals[key] = math.nan
        if not (math.isfinite(vals[key]) and vals[key] > 0):
            raise ScanFileError(f"{where}: /metadata {key}={meta[key]!r} must be a positive number; {fix}")
    rows = vals["magnet_rows"]
    if rows != int(rows):
        raise ScanFileError(f"{where}: /metadata magnet_rows={meta['magnet_rows']!r} must be an integer; {fix}")
    try:
        mode = SHMode.parse(meta.get("mode", "SH1"))
    except GwmapError:
        raise ScanFileError(f"{where}: /metadata mode={meta.get('mode')!r} is not an SH mode; write SH0, SH1, "
                            "...") from None  # fmt: skip
    d, cT = vals["thickness_m"], vals["shear_velocity_m_s"]
    if header.frequency <= mode.order * cT / (2 * d) * 1.02:
        raise ScanFileError(f"{where}: frequency {header.frequency / 1e3:.1f} kHz is at or below the {mode} cutoff "
                            "of the /metadata plate; check thickness_m, shear_velocity_m_s and /probe "
                            "frequency")  # fmt: skip
    emat = PPMEmat(int(rows), vals["period_m"], vals["aperture_m"], header.receiver_offset)
    return ProbeSetup(np.asarray(header.excitation, float), header.dt, header.t0, header.n_samples,
                      header.receiver_offset, header.frequency, d, cT, mode.order, emat,
                      meta.get("period_matched") is True)  # fmt: skip


class DirectWaveModel:
    """The EMAT's exact direct wave at its receivers, and its calibration pulse, for any c_T.

    Parameters
    ----------
    setup : ProbeSetup
    nfft : int or None  FFT length (default: the ray model's rule, at least twice the record)
    """

    def __init__(self, setup: ProbeSetup, nfft=None):
        self.setup = setup
        self.nfft = int(nfft) if nfft else next_fast_len(2 * setup.n_samples, real=True)
        self.f = np.fft.rfftfreq(self.nfft, setup.dt)
        self.spec = np.fft.rfft(setup.excitation, self.nfft)
        mag = np.abs(self.spec)
        #: (F,) bool  bins the fit compares (both propagating and evanescent ones: the
        #: near field of the EMAT holds both)
        self.band = mag > FIT_BAND * mag.max()
        self._pulse_band = mag > PULSE_BAND * mag.max()

    def _wavenumbers(self, f, shear_velocity):
        s = self.setup
        kk = (2 * math.pi * f / shear_velocity) ** 2 - (s.mode_order * math.pi / s.thickness) ** 2
        return np.sqrt(np.maximum(kk, 0.0)), np.sqrt(np.maximum(-kk, 0.0))

    def _lines_to(self, positions, f_mask, shear_velocity):
        """(r, F_mask) response of receiver lines at axial ``positions`` [m] to the EMAT's lines."""
        k, kappa = self._wavenumbers(self.f[f_mask], shear_velocity)
        emat = self.setup.emat_at(shear_velocity)
        ends, weights = emat.source_lines((0.0, 0.0), 0.0)
        dist = np.abs(np.asarray(positions, float)[:, None] - ends[None, :, 0, 0])
        uniq, inv = np.unique(np.round(dist, 12), return_inverse=True)
        ll = line_to_line(k, kappa, uniq, emat.aperture)[inv.reshape(dist.shape)]
        return self.spec[f_mask] * np.einsum("l,rlf->rf", weights, ll)

    def receiver_spectra(self, shear_velocity):
        """(2, n_band) spectra on :attr:`band` of the direct wave at [minus, plus],
        as the scan file samples it (sample 0 at t0; numpy's rfft convention)."""
        s = self.setup
        U = self._lines_to([-s.receiver_offset, s.receiver_offset], self.band, shear_velocity)
        return U * np.exp(2j * math.pi * self.f[self.band] * s.t0)

    def receiver_traces(self, shear_velocity):
        """(2, n_samples) the direct wave at [minus, plus] as sampled (up to the scan's amplitude scale)."""
        full = np.zeros((2, len(self.f)), complex)
        full[:, self.band] = self.receiver_spectra(shear_velocity)
        return np.fft.irfft(full, self.nfft, axis=-1)[:, : self.setup.n_samples]

    def calibration_pulse(self, shear_velocity):
        """(nfft,) the one-way pulse on the axis at CALIBRATION_DISTANCE, first sample at t = 0."""
        full = np.zeros(len(self.f), complex)
        full[self._pulse_band] = self._lines_to([CALIBRATION_DISTANCE], self._pulse_band, shear_velocity)[0]
        return np.fft.irfft(full, self.nfft)

    def chain_delays(self, shear_velocity, group_velocity=None):
        """(dispersion, envelope) chain delays [s] of a chain that does not delay at all.

        What the simulated scans' calibration (:mod:`gwmap.simulate.calibration`)
        gives on this model's calibration pulse, with the estimators' own biases (the
        compensated pulse of the 60 mm line array, the envelope of a dispersed burst).

        Parameters
        ----------
        shear_velocity : float  c_T [m/s]
        group_velocity : float or None  the c_g the envelope ranger uses [m/s]
            (default: the exact one of c_T)
        """
        s = self.setup
        emat = s.emat_at(shear_velocity)
        cg_exact = s.group_velocity(shear_velocity)
        cg = cg_exact if group_velocity is None else group_velocity
        cal = self.calibration_pulse(shear_velocity)
        # the ranging operator's FFT (a power of 2 >= 2 n_samples) must hold the trace
        cal = cal[: 1 << int(math.ceil(math.log2(2 * s.n_samples)))]
        tau = dispersion_delay(cal, s.excitation, s.dt, CALIBRATION_DISTANCE, cg_exact, s.thickness, shear_velocity,
                               s.mode_order, s.n_samples, source_lines=emat.axial_lines())  # fmt: skip
        burst = len(s.excitation) * s.dt
        # the window the ray model searches (its near field ends after 3 x the EMAT's reach)
        near = (s.receiver_offset + emat.length / 2) / cg_exact + burst
        t_ref = min(max(3.0 * near, CALIBRATION_DISTANCE / cg_exact + 2.5 * burst), 0.5 * self.nfft * s.dt)
        n_peak = int(t_ref / s.dt)
        tau_env = envelope_delay(cal[: int(math.ceil(1.15 * t_ref / s.dt))], s.excitation, s.dt, CALIBRATION_DISTANCE,
                                 cg, n_peak)  # fmt: skip
        return float(tau), float(tau_env)

    def energy_end(self, shear_velocity, fraction=1e-5):
        """Time [s] (on the scan's clock) after which the direct wave holds less than
        ``fraction`` of its energy at either receiver."""
        tr = self.receiver_traces(shear_velocity)
        e = np.cumsum(np.sum(tr**2, axis=0))
        i = int(np.searchsorted(e, (1.0 - fraction) * e[-1]))
        return self.setup.t0 + min(i, self.setup.n_samples - 1) * self.setup.dt
