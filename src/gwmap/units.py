"""The one place where engineer's units (files, CLI) meet SI (code).

Files and the CLI speak mm, kHz, us and degrees with the unit in the key
(``thickness_mm``); everything inside gwmap is SI (m, Hz, s, rad).
"""

import numpy as np

__all__ = ["mm", "to_mm", "khz", "to_khz", "us", "to_us", "deg", "to_deg"]

_MM = 1e-3
_KHZ = 1e3
_US = 1e-6


def mm(value):
    """Millimetres -> metres (scalars or arrays)."""
    return np.asarray(value, dtype=float) * _MM if np.ndim(value) else float(value) * _MM


def to_mm(value):
    """Metres -> millimetres."""
    return np.asarray(value, dtype=float) / _MM if np.ndim(value) else float(value) / _MM


def khz(value):
    """Kilohertz -> hertz."""
    return float(value) * _KHZ


def to_khz(value):
    """Hertz -> kilohertz."""
    return np.asarray(value, dtype=float) / _KHZ if np.ndim(value) else float(value) / _KHZ


def us(value):
    """Microseconds -> seconds."""
    return float(value) * _US


def to_us(value):
    """Seconds -> microseconds."""
    return np.asarray(value, dtype=float) / _US if np.ndim(value) else float(value) / _US


def deg(value):
    """Degrees -> radians."""
    return np.deg2rad(value) if np.ndim(value) else float(np.deg2rad(value))


def to_deg(value):
    """Radians -> degrees."""
    return np.rad2deg(value) if np.ndim(value) else float(np.rad2deg(value))
