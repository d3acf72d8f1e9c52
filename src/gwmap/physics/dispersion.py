"""Exact dispersion of the SH_n modes of a free isotropic plate.

For thickness d and bulk shear velocity cT (Graff, *Wave Motion in Elastic
Solids*, sec. 8.1; Rose, *Ultrasonic Guided Waves in Solid Media*, ch. 7):

    w^2 = cT^2 (k^2 + (n pi / d)^2),     f_c = n cT / (2 d)
    c_p = cT / sqrt(1 - (f_c/f)^2),      c_g = cT sqrt(1 - (f_c/f)^2)

All functions take SI values and accept NumPy arrays for the frequency. A mode
below its cutoff raises :class:`~gwmap.errors.PhysicsError` instead of
returning NaN.
"""

from dataclasses import dataclass
import functools
import re

import numpy as np

from ..errors import PhysicsError

__all__ = [
    "SHMode",
    "cutoff_frequency",
    "cutoff_thickness",
    "wavenumber",
    "phase_velocity",
    "group_velocity",
    "wavelength",
    "ppm_frequency",
]


@dataclass(frozen=True)
class SHMode:
    """Shear-horizontal mode order ``n`` (SH0, SH1, ...)."""

    order: int

    def __post_init__(self):
        if not isinstance(self.order, (int, np.integer)) or self.order < 0:
            raise PhysicsError(f"mode order {self.order!r} must be an integer >= 0 (SH0, SH1, ...)")

    @classmethod
    def parse(cls, text) -> "SHMode":
        """Parse ``"SH1"`` (case-insensitive) or an integer into a mode."""
        if isinstance(text, SHMode):
            return text
        if isinstance(text, (int, np.integer)) and not isinstance(text, bool):
            return cls(int(text))
        m = re.fullmatch(r"\s*SH(\d{1,2})\s*", str(text), flags=re.IGNORECASE)
        if not m:
            raise PhysicsError(f"mode={text!r} is not an SH mode; write SH0, SH1, SH2, ...")
        return cls(int(m.group(1)))

    def __str__(self):
        return f"SH{self.order}"


def _finite(func):
    """Refuse inputs whose result over- or underflows (e.g. a velocity of 1e-320 m/s)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with np.errstate(all="ignore"):
            out = func(*args, **kwargs)
        if not np.all(np.isfinite(out)) or np.any(np.asarray(out) < 0):
            raise PhysicsError(f"{func.__name__}{args!r} has no finite result: the inputs are out of physical range")
        return out

    return wrapper


def _order(mode) -> int:
    return SHMode.parse(mode).order


def _positive(name, value):
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise PhysicsError(f"{name}={value!r} must be positive and finite")
    return v


@_finite
def cutoff_frequency(mode, thickness, shear_velocity):
    """Cutoff frequency f_c = n cT / (2 d) [Hz] (0 for SH0).

    Parameters
    ----------
    mode : str or int
        ``"SH1"`` or the order n.
    thickness : float
        Plate thickness d [m].
    shear_velocity : float
        Bulk shear velocity cT [m/s].
    """
    n = _order(mode)
    _positive("thickness", thickness)
    _positive("shear_velocity", shear_velocity)
    return n * shear_velocity / (2.0 * thickness)


@_finite
def cutoff_thickness(mode, frequency, shear_velocity):
    """Thickness below which mode n cannot propagate at ``frequency``: d_c = n cT / (2 f) [m]."""
    n = _order(mode)
    f = _positive("frequency", frequency)
    _positive("shear_velocity", shear_velocity)
    return n * shear_velocity / (2.0 * f)


def _check_above_cutoff(mode, frequency, thickness, shear_velocity):
    f = _positive("frequency", frequency)
    fc = cutoff_frequency(mode, thickness, shear_velocity)
    if np.any(f <= fc):
        fmin = float(np.min(f))
        raise PhysicsError(
            f"{SHMode.parse(mode)} is cut off: frequency {fmin / 1e3:.4g} kHz is not above its "
            f"cutoff {fc / 1e3:.4g} kHz in a {thickness * 1e3:.4g} mm plate "
            f"(raise the frequency or use a thicker plate / lower mode)"
        )
    return f, fc


def _ratio(mode, frequency, thickness, shear_velocity):
    f, fc = _check_above_cutoff(mode, frequency, thickness, shear_velocity)
    r = np.sqrt(1.0 - (fc / f) ** 2)
    return r if np.ndim(r) else float(r)


@_finite
def wavenumber(mode, frequency, thickness, shear_velocity):
    """Real wavenumber k = sqrt(w^2/cT^2 - (n pi/d)^2) [rad/m]."""
    f, _ = _check_above_cutoff(mode, frequency, thickness, shear_velocity)
    n = _order(mode)
    k = np.sqrt((2 * np.pi * f / shear_velocity) ** 2 - (n * np.pi / thickness) ** 2)
    return k if np.ndim(k) else float(k)


@_finite
def phase_velocity(mode, frequency, thickness, shear_velocity):
    """Phase velocity c_p = cT / sqrt(1 - (f_c/f)^2) [m/s]."""
    return shear_velocity / _ratio(mode, frequency, thickness, shear_velocity)


@_finite
def group_velocity(mode, frequency, thickness, shear_velocity):
    """Group velocity c_g = cT sqrt(1 - (f_c/f)^2) [m/s]; c_p c_g = cT^2."""
    return shear_velocity * _ratio(mode, frequency, thickness, shear_velocity)


@_finite
def wavelength(mode, frequency, thickness, shear_velocity):
    """Wavelength 2 pi / k [m]."""
    return 2 * np.pi / wavenumber(mode, frequency, thickness, shear_velocity)


@_finite
def ppm_frequency(mode, period, thickness, shear_velocity):
    """Frequency at which a PPM of spatial period p (= wavelength) excites mode n [Hz].

    f_n = cT sqrt(1/p^2 + (n/(2d))^2).
    """
    n = _order(mode)
    p = _positive("period", period)
    _positive("thickness", thickness)
    _positive("shear_velocity", shear_velocity)
    f = shear_velocity * np.sqrt(1.0 / p**2 + (n / (2.0 * thickness)) ** 2)
    return f if np.ndim(f) else float(f)
