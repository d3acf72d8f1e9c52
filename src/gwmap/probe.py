"""The probe's physics, built once from a scan file's header.

Ranging, echo estimation and mapping all need the same few facts about the
transducer and the plate it sits on: the SH mode, thickness and shear velocity
(for the dispersion-compensated path domain and the carrier wavenumber), the
EMAT (for the beam), the chain delay, the dead zone and the detectable range.
:meth:`ProbePhysics.from_header` reads them from ``/metadata`` and ``/probe`` of
a scan set. Scans without the optional metadata degrade here and only here:

* no ``thickness_m`` / ``shear_velocity_m_s`` / ``mode`` (or a frequency at or
  below the mode's cutoff): ``dispersive`` is False, so ranging uses the
  ``envelope`` method without side separation and no inter-receiver delay is
  measured;
* no ``magnet_rows`` / ``period_m`` / ``aperture_m``: the beam is a
  cosine-power pattern of 45 deg half-power full width (the half-power width of
  the 6-row PPM EMAT at 227 kHz in 10 mm steel), see :func:`fallback_directivity`;
* no ``channel_gain_plus`` / ``channel_phase_plus_rad`` (written by ``gwmap
  calibrate``): the receivers are balanced (gain 1, phase 0).
"""

from dataclasses import dataclass, replace
import math
from typing import Callable, Optional

import numpy as np

from .errors import GwmapError, ScanFileError
from .physics import PPMEmat, SHMode, wavenumber
from .physics.stencil import SCHEME_CELL_KEY

__all__ = ["ProbePhysics", "fallback_directivity"]

#: half-power full width [rad] of the beam assumed when the scan file does not describe the EMAT
FALLBACK_HALF_POWER_WIDTH = math.radians(45.0)


def fallback_directivity(half_power_width=FALLBACK_HALF_POWER_WIDTH):
    """A cosine-power beam D(a) = cos(a)^q, front half only, with D^2 = 1/2 (half
    power, D = 0.707) at a = half_power_width / 2: q = log(1/2) / (2 log cos(a)).

    Parameters
    ----------
    half_power_width : float  full width of the beam at half power [rad]

    Returns
    -------
    callable  D(a) of the bearing offset a [rad] (array in, array out)
    """
    hp = half_power_width / 2
    q = math.log(0.5) / (2 * math.log(math.cos(hp)))
    return lambda a: np.maximum(np.cos(np.clip(a, 0, math.pi / 2)), 0) ** q * (np.asarray(a) <= math.pi / 2)


@dataclass(frozen=True)
class ProbePhysics:
    """What ranging, estimation and mapping know about the probe (SI).

    Attributes
    ----------
    receiver_offset : float  s, each receiver's distance from the EMAT centre [m]
    frequency : float  centre frequency [Hz]
    group_velocity : float  group velocity used for ranging [m/s]
    chain_delay : float  fixed delay of the acquisition chain [s], as the dispersion
        ranger measures it (``calibration_delay_s``)
    chain_delay_envelope : float  the same as the envelope ranger measures it
        (``calibration_delay_envelope_s``; default ``calibration_delay_s``)
    dead_zone : float  path length [m] up to which an unsubtracted direct wave dominates
    max_path : float  last path length [m] whose compressed pulse lies wholly inside the
        time window: c_g (t0 + n dt - tau - T_exc)
    max_range : float  the detectable range [m], (max_path + s) / 2: no echo farther
        than this can be seen, so no free space is marked beyond it
    mode_order : int or None  n of SH_n (None: not known)
    thickness : float or None  plate thickness [m]
    shear_velocity : float or None  c_T [m/s]
    carrier_wavenumber : float or None  k0 of the centre frequency [rad/m] (None: not dispersive)
    emat : PPMEmat or None
    beam_wavenumber : float or None  wavenumber the EMAT's directivity is evaluated at [rad/m]
    channel_gain : float  gain of the plus receiver's chain relative to the minus one's
        (``channel_gain_plus``, default 1)
    scheme_cell : float or None  the full-wave solver's cell [m] when the scans are its
        output (``fdtd_cell_m``): the dispersion ranger then undoes the scheme's own
        dispersion (:mod:`gwmap.physics.stencil`); None for measured or ray-model scans
    channel_phase : float  phase [rad] of the plus chain relative to the minus one's
        (``channel_phase_plus_rad``, default 0): the plus channel's analytic signal is
        ``channel_gain * exp(i channel_phase)`` times what a balanced receiver gives
        (a positive phase is a lead)
    """

    receiver_offset: float
    frequency: float
    group_velocity: float
    chain_delay: float
    chain_delay_envelope: float
    dead_zone: float
    max_path: float
    max_range: float
    mode_order: Optional[int] = None
    thickness: Optional[float] = None
    shear_velocity: Optional[float] = None
    carrier_wavenumber: Optional[float] = None
    emat: Optional[PPMEmat] = None
    beam_wavenumber: Optional[float] = None
    channel_gain: float = 1.0
    channel_phase: float = 0.0
    scheme_cell: Optional[float] = None

    @property
    def channel_balance(self) -> complex:
        """The plus channel's complex factor relative to the minus one, gain e^{i phase}."""
        return self.channel_gain * complex(math.cos(self.channel_phase), math.sin(self.channel_phase))

    @property
    def balanced(self) -> bool:
        """True when the receivers need no correction (gain 1, phase 0 exactly)."""
        return self.channel_gain == 1.0 and self.channel_phase == 0.0

    @property
    def dispersive(self) -> bool:
        """True when the SH_n dispersion is known (thickness, c_T, mode, f above cutoff)."""
        return self.carrier_wavenumber is not None

    @property
    def cutoff_frequency(self) -> Optional[float]:
        """f_c = n c_T / (2 d) [Hz], None when not known."""
        if self.thickness is None or self.shear_velocity is None or self.mode_order is None:
            return None
        return self.mode_order * self.shear_velocity / (2 * self.thickness)

    @property
    def directivity(self) -> Callable:
        """Normalised transmit directivity D(a) of the bearing offset a [rad]."""
        if self.emat is not None:
            emat, k = self.emat, self.beam_wavenumber
            return lambda a: emat.directivity(a, k)
        return fallback_directivity()

    def ranging_method(self, requested: str) -> str:
        """The ranging method these scans allow: ``requested``, or ``envelope`` when
        the dispersion is not known."""
        return requested if (requested != "dispersion" or self.dispersive) else "envelope"

    @classmethod
    def from_header(cls, header, transducer=None) -> "ProbePhysics":
        """Probe physics of a scan set (see the module docstring for the fallbacks).

        Parameters
        ----------
        header : ScanHeader
        transducer : Transducer or None  the scenario's transducer, when the scans
            were simulated from a known scenario: its EMAT then gives the beam,
            evaluated at the mode's wavenumber in the scenario's plate
        """
        meta = header.metadata
        s = header.receiver_offset
        n, d, cT = _mode_metadata(meta)
        k0 = None
        if n is not None and header.frequency > n * cT / (2 * d):
            k0 = 2 * math.pi * math.sqrt(header.frequency**2 - (n * cT / (2 * d)) ** 2) / cT
        emat, kb = _emat_of(meta, s, transducer, d, cT)
        tau = float(meta.get("calibration_delay_s", 0.0))
        t_exc = len(header.excitation) * header.dt
        max_path = max(0.0, header.group_velocity * (header.t0 + header.n_samples * header.dt - tau - t_exc))
        return cls(
            receiver_offset=s,
            frequency=header.frequency,
            group_velocity=header.group_velocity,
            chain_delay=tau,
            chain_delay_envelope=float(meta.get("calibration_delay_envelope_s", tau)),
            dead_zone=s + header.group_velocity * t_exc,
            max_path=max_path,
            max_range=0.5 * (max_path + s),
            mode_order=n,
            thickness=d,
            shear_velocity=cT,
            carrier_wavenumber=k0,
            emat=emat,
            beam_wavenumber=kb,
            channel_gain=_balance_value(meta, "channel_gain_plus", 1.0, positive=True),
            channel_phase=_balance_value(meta, "channel_phase_plus_rad", 0.0),
            scheme_cell=_balance_value(meta, SCHEME_CELL_KEY, None, positive=True),
        )


def _balance_value(meta, key, default, positive=False):
    """A channel-balance (or other numeric) value of the metadata, ``default`` when absent;
    a bad one is refused."""
    if key not in meta:
        return default
    try:
        v = float(meta[key])
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v) or (positive and v <= 0):
        need = "a finite positive number" if positive else "a finite number"
        raise ScanFileError(f"metadata {key}={meta[key]!r} must be {need}; run gwmap calibrate again or remove the key")
    return v


def _mode_metadata(meta):
    """(n, d, c_T) from the scan metadata, or (None, None, None) when any is missing or bad."""
    try:
        d = float(meta["thickness_m"])
        cT = float(meta["shear_velocity_m_s"])
        n = SHMode.parse(meta.get("mode", "SH1")).order
    except (KeyError, ValueError, TypeError, GwmapError):
        return None, None, None
    if not (math.isfinite(d) and d > 0 and math.isfinite(cT) and cT > 0):
        return None, None, None
    return n, d, cT


def _emat_of(meta, receiver_offset, transducer, d, cT):
    """(PPMEmat, wavenumber of its beam) or (None, None) when the EMAT is not described.

    A matched period (``period_matched``: no ``period_mm`` in the probe file) is the
    metadata's, which ``gwmap calibrate`` re-matches at the measured c_T; the
    transducer's was derived from the probe file's c_T."""
    if transducer is not None and d is not None:
        emat = transducer.emat
        if meta.get("period_matched") is True:
            period = _balance_value(meta, "period_m", emat.period, positive=True)
            emat = replace(emat, period=period) if period != emat.period else emat
        return emat, wavenumber(transducer.mode, transducer.frequency, d, cT)
    try:
        period = float(meta["period_m"])
        emat = PPMEmat(int(meta["magnet_rows"]), period, float(meta["aperture_m"]), receiver_offset)
    except (KeyError, ValueError, TypeError, GwmapError):
        return None, None
    # the PPM period is the excited wavelength (DESIGN.md section 3)
    return emat, 2 * math.pi / period
