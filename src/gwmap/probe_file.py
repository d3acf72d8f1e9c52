"""Probe files: what a measured survey needs besides its A-scans and poses.

A probe file is a scenario without ``robot`` and ``simulation``: the sections
``material``, ``plate`` (``thickness_mm`` required; ``outline_mm``, ``holes_mm``
and ``wall_loss`` optional, and when the outline is given it is the truth the
metrics compare against), ``transducer`` and ``mapping``, in the scenario
file's units. ``transducer`` gains ``mount_mm: [dx, dy]``, the EMAT centre in
the robot frame (x forward, y left), and has no ``directions_deg``: each
frame's direction comes from the A-scan file.

``gwmap import`` stores the probe file's text in the scan file's
``scenario_yaml`` attribute; :func:`parse_stored` tells a stored scenario from
a stored probe file (a probe file has no ``robot`` key).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Optional

import numpy as np
from pydantic import Field

from . import units
from .errors import ScenarioError
from .geometry import Plate
from .physics import ToneBurst, group_velocity
from .physics.material import Material
from .schema import Strict
from .scenario import (MaterialIn, PlateIn, Scenario, SimulationConfig, Transducer, TransducerIn, _build_material,
                       _build_plate, _build_transducer, parse_scenario, validate_and_build, yaml_document)  # fmt: skip
from .settings import MappingConfig, MappingIn, check_names, mapping_config

__all__ = ["ProbeFile", "parse_probe", "load_probe", "parse_stored"]

Point = tuple[float, float]


class ProbePlateIn(PlateIn):
    outline_mm: Optional[list[Point]] = None


class ProbeTransducerIn(TransducerIn):
    mount_mm: tuple[float, float] = Field((0.0, 0.0))
    directions_deg: None = None  # refused with a message below when given


class ProbeFileIn(Strict):
    name: str = Field("measured", min_length=1, max_length=200)
    material: MaterialIn = MaterialIn()
    plate: ProbePlateIn
    transducer: ProbeTransducerIn
    mapping: MappingIn = MappingIn()


@dataclass(frozen=True)
class ProbeFile:
    """A validated probe file in SI units.

    Attributes
    ----------
    name : str
    material : Material
    thickness : float  plate thickness [m]
    transducer : Transducer  mode, frequency, burst, EMAT (``directions`` empty)
    mount : tuple of float  EMAT centre in the robot frame, x forward and y left [m]
    mapping : MappingConfig
    plate : Plate or None  the true plate when the file gives ``plate.outline_mm``
    source_text : str  the file's text
    period_matched : bool  True when the file gives no ``transducer.period_mm``: the EMAT's
        period is then the mode's wavelength at the file's c_T, which ``gwmap calibrate``
        re-matches at the c_T it measures
    """

    name: str
    material: Material
    thickness: float
    transducer: Transducer
    mount: tuple
    mapping: MappingConfig
    plate: Optional[Plate]
    source_text: str = field(default="", repr=False, compare=False)
    period_matched: bool = False

    @property
    def group_velocity(self) -> float:
        """Group velocity of the transducer's mode at its frequency in this plate [m/s]."""
        tr = self.transducer
        return float(group_velocity(tr.mode, tr.frequency, self.thickness, self.material.shear_velocity))

    def excitation(self, dt: float) -> np.ndarray:
        """The Hann tone burst sampled at ``dt`` [s] from t = 0: (n_exc,) float64."""
        return ToneBurst(self.transducer.frequency, self.transducer.cycles).samples(dt)[1]

    def header_metadata(self) -> dict:
        """The scan file's ``/metadata`` scalars that ranging reads (``gwmap.probe.ProbePhysics``)."""
        tr = self.transducer
        return {
            "source": "measured",
            "mode": str(tr.mode),
            "thickness_m": float(self.thickness),
            "shear_velocity_m_s": float(self.material.shear_velocity),
            "magnet_rows": int(tr.emat.rows),
            "period_m": float(tr.emat.period),
            "period_matched": bool(self.period_matched),
            "aperture_m": float(tr.emat.aperture),
            "calibration_delay_s": 0.0,
            "scenario_name": self.name,
        }

    def truth_scenario(self) -> Optional[Scenario]:
        """A Scenario holding the true plate for the metrics (no robot: the scans hold
        the poses), or None when the probe file gives no outline."""
        if self.plate is None:
            return None
        sim = SimulationConfig(model="measured", duration=None, noise_snr_db=None, seed=0, cell_size=None, cfl=0.9,
                               time_dispersion_correction=True)  # fmt: skip
        return Scenario(self.name, self.material, self.plate, self.transducer, None, sim, self.mapping,
                        source_text=self.source_text)  # fmt: skip


def _yaml(text: str, where: str):
    data = yaml_document(text, where)
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}a probe file must be a YAML mapping with keys plate and transducer")
    return data


def parse_probe(text: str, where: str = "") -> ProbeFile:
    """Parse and validate probe-file YAML text.

    Parameters
    ----------
    text : str  YAML document
    where : str  prefix of error messages (the file name and ': ')
    """
    data = _yaml(text, where)
    for key, fix in (("robot", "the poses come from --poses or --bag"),
                     ("simulation", "measured data are not simulated")):  # fmt: skip
        if key in data:
            raise ScenarioError(f"{where}{key}: not part of a probe file ({fix}); remove the section")
    if isinstance(data.get("transducer"), dict) and "directions_deg" in data["transducer"]:
        raise ScenarioError(f"{where}transducer.directions_deg: not part of a probe file (each frame's "
                            "direction_deg comes from the A-scan file); remove it")  # fmt: skip
    return validate_and_build(ProbeFileIn, data, _build, text, where)


def _build(raw: ProbeFileIn, text: str, where: str) -> ProbeFile:
    material = _build_material(raw.material, where)
    pl = raw.plate
    plate = _build_plate(pl, where) if pl.outline_mm is not None else None
    if plate is None and (pl.holes_mm or pl.wall_loss):
        raise ScenarioError(f"{where}plate.holes_mm / plate.wall_loss need plate.outline_mm (the truth plate); "
                            "give the outline or remove them")  # fmt: skip
    thickness = units.mm(pl.thickness_mm)
    # the transducer checks (mode above cutoff in this plate) need only the thickness
    tr = _build_transducer(raw.transducer.model_copy(update={"directions_deg": [0.0]}), pl,
                           plate if plate is not None else _Thickness(thickness), material, where)  # fmt: skip
    tr = Transducer(tr.mode, tr.frequency, tr.cycles, tr.emat, ())
    mount = tuple(units.mm(float(v)) for v in raw.transducer.mount_mm)
    if not all(math.isfinite(v) for v in mount):
        raise ScenarioError(f"{where}transducer.mount_mm must be two finite numbers [mm]")
    check_names(raw.mapping, where)
    return ProbeFile(raw.name, material, thickness, tr, mount, mapping_config(raw.mapping), plate, source_text=text,
                     period_matched=raw.transducer.period_mm is None)  # fmt: skip


@dataclass(frozen=True)
class _Thickness:
    """What the transducer checks read of a plate when the probe file gives no outline."""

    thickness: float


def load_probe(path) -> ProbeFile:
    """Read and validate a probe file (errors name the file)."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: no such probe file; give the PROBE.yaml with material, plate, transducer, mapping")
    try:
        text = p.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot be read as UTF-8 text ({type(exc).__name__})") from None
    if not text.strip():
        raise ScenarioError(f"{p}: is empty; see the README's 'Your own data' for the probe file")
    return parse_probe(text, f"{p.name}: ")


def parse_stored(text: str, where: str = ""):
    """The scenario or probe file stored in a scan file's ``scenario_yaml``.

    Returns
    -------
    Scenario or ProbeFile
    """
    data = _yaml(text, where)
    return parse_scenario(text, where) if "robot" in data else parse_probe(text, where)
