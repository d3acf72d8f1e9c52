"""Guided-wave physics: material, SH-mode dispersion, excitation, PPM EMAT."""

from .dispersion import (
    SHMode,
    cutoff_frequency,
    cutoff_thickness,
    group_velocity,
    phase_velocity,
    ppm_frequency,
    wavelength,
    wavenumber,
)
from .emat import PPMEmat
from .excitation import ToneBurst
from .material import MILD_STEEL, Material
from .steps import normal_wavenumber, step_impedances, step_reflection, step_transmission

__all__ = [
    "Material",
    "MILD_STEEL",
    "SHMode",
    "cutoff_frequency",
    "cutoff_thickness",
    "wavenumber",
    "phase_velocity",
    "group_velocity",
    "wavelength",
    "ppm_frequency",
    "ToneBurst",
    "PPMEmat",
    "normal_wavenumber",
    "step_impedances",
    "step_reflection",
    "step_transmission",
]
