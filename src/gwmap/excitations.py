"""Excitations: the modes and frequencies one PPM EMAT fires at every pose and direction.

A PPM EMAT of period p launches the SH_n mode whose wavelength is p. With the
dispersion relation of the plate (c_T, thickness d), omega^2 = c_T^2 (k^2 +
(n pi / d)^2) at k = 2 pi / p, so the matched frequency is

    f_n = c_T / (2 pi) * sqrt((2 pi / p)^2 + (n pi / d)^2),

which is c_T / p for SH0 (161 kHz for p = 19.87 mm in mild steel) and 227 kHz for SH1
in 10 mm steel with the same magnets. The scenario key ``transducer.excitations``
lists them (``frequency_khz: auto`` is f_n); the first is the primary excitation, the
one the map is built from.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Literal, Optional, Union

from pydantic import Field

from .errors import PhysicsError, ScenarioError
from .physics import SHMode, cutoff_frequency, wavelength
from .schema import Strict

__all__ = ["ExcitationIn", "Excitation", "matched_frequency", "build_excitations"]


class ExcitationIn(Strict):
    mode: str = "SH1"
    frequency_khz: Union[Literal["auto"], float]
    cycles: Optional[float] = Field(None, ge=1, le=1000)


@dataclass(frozen=True)
class Excitation:
    """One excitation of the EMAT (SI).

    Attributes
    ----------
    mode : SHMode
    frequency : float  centre frequency [Hz]
    cycles : float  tone-burst cycles
    """

    mode: SHMode
    frequency: float
    cycles: float

    @property
    def name(self) -> str:
        """A name for files and groups, e.g. ``SH0_161kHz`` (frequency to 0.1 kHz)."""
        khz = f"{self.frequency / 1e3:.1f}".rstrip("0").rstrip(".")
        return f"{self.mode}_{khz.replace('.', 'p')}kHz"


def matched_frequency(mode: SHMode, period: float, thickness: float, shear_velocity: float) -> float:
    """Frequency [Hz] at which ``mode``'s wavelength equals the EMAT ``period`` [m] (module docstring)."""
    k = 2 * math.pi / period
    return shear_velocity / (2 * math.pi) * math.hypot(k, mode.order * math.pi / thickness)


def _mode(text, field: str) -> SHMode:
    try:
        return SHMode.parse(text)
    except PhysicsError as exc:
        raise ScenarioError(f"{field}: {exc}") from None


def _period(items, period, thickness, cT, where) -> float:
    """The EMAT period [m]: given, else the wavelength of the first excitation with a number frequency."""
    if period is not None:
        return period
    for i, (mode, f_khz, _) in enumerate(items):
        if f_khz != "auto":
            f = f_khz * 1e3
            if f <= cutoff_frequency(mode, thickness, cT):
                return math.nan  # refused with the cutoff message by the caller's check
            return wavelength(mode, f, thickness, cT)
    raise ScenarioError(f"{where}transducer.excitations: every frequency_khz is auto; give transducer.period_mm "
                        "(the magnets' period) or one frequency in kHz")  # fmt: skip


def build_excitations(items, cycles, period, thickness, shear_velocity, where="", field="transducer.excitations"):
    """Validated excitations and the EMAT period.

    Parameters
    ----------
    items : list of (mode str, frequency_khz float or "auto", cycles float or None)
    cycles : float  the transducer's default cycles
    period : float or None  ``transducer.period_mm`` [m]
    thickness : float  plate thickness [m]
    shear_velocity : float  c_T [m/s]
    where : str  message prefix (the file name)
    field : str  the key the items came from (named in messages)

    Returns
    -------
    (tuple of Excitation, float)  the excitations (primary first) and the period [m]
    """
    def at(i):  # the key of item i in messages: transducer.excitations[i] or transducer
        return f"{where}{field}[{i}]" if field.endswith("excitations") else f"{where}{field}"

    parsed = [(_mode(m, f"{at(i)}.mode"), f, c) for i, (m, f, c) in enumerate(items)]
    p = _period(parsed, period, thickness, shear_velocity, where)
    out = []
    for i, (mode, f_khz, c) in enumerate(parsed):
        f = matched_frequency(mode, p, thickness, shear_velocity) if f_khz == "auto" else f_khz * 1e3
        fc = cutoff_frequency(mode, thickness, shear_velocity)
        if not f > fc:
            raise ScenarioError(f"{at(i)}.frequency_khz={f / 1e3:.4g} is not above the {mode} cutoff {fc / 1e3:.4g} kHz "
                                f"of a {thickness * 1e3:g} mm plate; raise the frequency or use a lower mode")  # fmt: skip
        n_cycles = float(c if c is not None else cycles)
        if mode.order > 0 and f * (1 - 1.0 / n_cycles) <= fc and n_cycles < 2:
            raise ScenarioError(f"{at(i)}.cycles={n_cycles:g} is too few: most of the band lies below cutoff")
        out.append(Excitation(mode, float(f), n_cycles))
    names = [e.name for e in out]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{where}{field}: two excitations have the same mode and frequency ({names}); "
                            "remove the repeat")  # fmt: skip
    return tuple(out), float(p)
