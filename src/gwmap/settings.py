"""Every tunable of ranging, echo estimation and mapping, in one frozen value.

:class:`MappingConfig` is what the ranging, estimation and mapping stages read; it
holds SI values. The file form is the ``mapping:`` section of a scenario, or a
settings file holding only that section (:func:`load_mapping_settings`): measured
data have no plate, and their mapping settings must load without one.

Where each default comes from (README, "Mapping settings"):

========================  ======  =====================================================
field                     unit    origin of the default
========================  ======  =====================================================
resolution                m       2 mm: a tenth of the SH1 wavelength at 227 kHz (19.9 mm)
sensor_model              -       ``delay`` (module docstring of mapping.sensor_model)
p_occupied, p_free        -       0.8 / 0.3 per full-weight look; p_occupied with spread_length and
                                  orientation_bins on the tune split (below), p_free issue 8; scale
                                  set by look_length
arc_width                 m       3 mm, 1.5 cells; None: 1.5 x resolution
clamp                     -       6 (p = 0.9975), Thrun et al. 2006 practice
min_directivity           -       0.7: the beam's half-power width (D^2 >= 0.5)
threshold                 -       0.1 of the direct wave's envelope peak (20 dB)
max_echoes                -       1 echo per side mapped
ranging                   -       ``dispersion`` (Wilcox 2003)
ranging_echoes            -       4 echoes per side kept by the ranger (estimation sees
                                  the later ones as candidates)
delay_sigma               m       1.5 mm, swept on the built-in scenarios (issue 8); rechecked on
                                  the tune split: 1.0 mm gains 0.005 F1 under the ray model (30
                                  plates) but loses 0.025 on 4 full-wave tune plates, so 1.5 stays
on_axis_tolerance         rad     8 deg: 0.8 mm of delay at s = 40 mm, ~4x the delay
                                  scatter of clean on-axis echoes
range_rate_sensitive      rad     20 deg: below it the range rate is second order in
                                  the bearing
range_rate_window         poses   3 poses each side in the range-rate fit
bearing_floor             rad     3 deg: smallest half-width of a bearing window
orientation_bins          -       48 (7.5 deg; Konolige 1997 keeps evidence per orientation): the
                                  looks that see a wall cell at normal incidence are the frames whose
                                  bearing windows cover it, within the window's half-width (the 3 deg
                                  floor plus the gapless half step, ~1.4 deg at 10 mm and 200 mm) of
                                  its normal: a span of ~8 deg. A bin that wide keeps them together;
                                  15 deg bins also took free evidence from looks up to 7.5 deg off the
                                  normal, which miss a short face or see past a wall's end, and
                                  erased the wall there (tune split: 36, 48, 60, 72 tried)
lag_low, lag_high         lambda  search of the inter-receiver lag,
                                  [2 s - 1.1 lambda, 2 s + 0.3 lambda]
look_length               m       5 mm of path per full-weight look (tune split)
window_length             m       0: no arc-length floor of the bearing windows
free_directivity          -       0.97: free space only in the beam's core (tune split; rechecked
                                  at 48 bins: 0.7-0.9 gain precision, lose 12-direction F1)
occlusion                 -       on: no arcs behind a wall the first pass maps
occlusion_passes          -       1 (2 tried on the tune split: precision 0.719 -> 0.677)
occlusion_margin          m       None: 2 arc widths + 2 cells short of the cell (4.5 and
                                  7 mm tried on the tune split: F1 0.749 / 0.753 vs 0.763)
share_directions          -       on: overlapping directions share one look
delay_only_arcs           -       on: an echo without a range-rate fit gets both delay
                                  windows +-theta (off, tried on 15 tune plates: 3 dir.
                                  precision 0.719 -> 0.796 but F1 0.763 -> 0.752; 12 dir.
                                  F1 0.754 -> 0.727)
spread_length             m       10 mm: one echo's occupied evidence is that of at most this
                                  much arc, shared over a longer window (tune split: 30 plates at
                                  5, 10 and 20 mm steps with 3 directions and at 10 mm with 12,
                                  chosen with p_occupied 0.8 and 48 orientation bins; README
                                  "Generated benchmark suite")
reject_contradicted       -       on: no arc for an echo most of its neighbouring frames
                                  contradict as one fixed reflector (triangle
                                  inequality; estimation.bearing.bearing_windows)
p_confirmed               -       0.85: a cell whose arcs alone, in two adjacent orientation bins
                                  (15 deg: a bin boundary may split the ~8 deg of looks that see a
                                  wall cell at normal incidence), reach this probability stays
                                  occupied whatever its free evidence. Free space is inferred from
                                  the absence of an echo, as if every wall were infinite: a look
                                  whose specular point on a finite face (or past a wall's end) is
                                  off the face hears nothing and erased true walls (tune seed 1000:
                                  390 of 1,150 wall cells with above-threshold arcs). None: off.
                                  Tune split, 0.8-0.95 at 5, 10, 20 mm with 3 directions and 10 mm
                                  with 12: 0.85 had the highest mean edge F1 (0.815 against 0.790
                                  without), precision plus observable F1 within 0.001 of the best
free_space                -       ``sight``: a cell is free only on the sight line of a mapped
                                  echo, short of its range and of any mapped wall
                                  (gwmap.mapping.sight); ``beam``: wherever the binned free
                                  evidence says so (the beam's core up to the first echo,
                                  up to the detectable range on a side without one)
========================  ======  =====================================================
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Optional

from pydantic import Field, ValidationError

from . import units
from .errors import ScenarioError
from .names import FREE_SPACE_RULES, RANGING_METHODS, SENSOR_MODEL_NAMES
from .schema import Strict, pydantic_message, yaml_document

__all__ = ["MappingIn", "MappingConfig", "mapping_config", "load_mapping_settings", "check_names"]


#: top-level sections of a scenario or probe file (gwmap.scenario.ScenarioIn,
#: gwmap.probe_file.ProbeFileIn), any of which a settings file may hold
FILE_SECTIONS = ("name", "material", "plate", "transducer", "robot", "simulation", "mapping")


class MappingIn(Strict):
    """The ``mapping:`` section in the engineer's units."""

    resolution_mm: float = Field(2, gt=0, lt=1e3)
    sensor_model: str = "delay"
    p_occupied: float = Field(0.8, gt=0.5, lt=1)
    p_free: float = Field(0.3, gt=0, lt=0.5)
    arc_width_mm: Optional[float] = Field(3.0, gt=0, lt=1e3)
    clamp: float = Field(6.0, gt=0, le=50)
    min_directivity: float = Field(0.7, gt=0, le=1)
    threshold: float = Field(0.1, gt=0, lt=1)
    max_echoes: int = Field(1, ge=1, le=100)
    ranging: str = "dispersion"
    look_length_mm: Optional[float] = Field(5.0, gt=0, lt=1e3)
    occlusion: bool = True
    share_directions: bool = True
    delay_sigma_mm: float = Field(1.5, gt=0, lt=100)
    on_axis_tolerance_deg: float = Field(8.0, gt=0, lt=90)
    range_rate_sensitive_deg: float = Field(20.0, gt=0, lt=90)
    range_rate_window: int = Field(3, ge=1, le=50)
    bearing_floor_deg: float = Field(3.0, gt=0, lt=90)
    orientation_bins: int = Field(48, ge=1, le=360)
    free_directivity: float = Field(0.97, ge=0, le=1)
    window_length_mm: float = Field(0.0, ge=0, lt=1e3)
    spread_length_mm: Optional[float] = Field(10.0, gt=0, lt=1e4)
    free_space: str = "sight"
    p_confirmed: Optional[float] = Field(0.85, gt=0.5, lt=1)


@dataclass(frozen=True)
class MappingConfig:
    """Ranging, estimation and mapping settings (SI); see the module docstring for
    the unit and the origin of every default."""

    resolution: float = 2e-3
    sensor_model: str = "delay"
    p_occupied: float = 0.8
    p_free: float = 0.3
    arc_width: Optional[float] = 3e-3
    clamp: float = 6.0
    min_directivity: float = 0.7
    threshold: float = 0.1
    max_echoes: int = 1
    ranging: str = "dispersion"
    ranging_echoes: int = 4
    delay_sigma: float = 1.5e-3
    on_axis_tolerance: float = math.radians(8.0)
    range_rate_sensitive: float = math.radians(20.0)
    range_rate_window: int = 3
    bearing_floor: float = math.radians(3.0)
    orientation_bins: int = 48
    lag_low: float = 1.1
    lag_high: float = 0.3
    look_length: Optional[float] = 5e-3
    window_length: float = 0.0
    free_directivity: float = 0.97
    occlusion: bool = True
    occlusion_passes: int = 1
    occlusion_margin: Optional[float] = None
    share_directions: bool = True
    delay_only_arcs: bool = True
    reject_contradicted: bool = True
    spread_length: Optional[float] = 10e-3
    free_space: str = "sight"
    p_confirmed: Optional[float] = 0.85

    @property
    def arc(self) -> float:
        """Full width of the occupied arc [m] (``arc_width``, or 1.5 cells)."""
        return self.arc_width if self.arc_width else 1.5 * self.resolution


def mapping_config(mp: Optional[MappingIn] = None) -> MappingConfig:
    """SI mapping settings from a ``mapping:`` section (defaults when None)."""
    mp = mp or MappingIn()
    return MappingConfig(
        resolution=units.mm(mp.resolution_mm),
        sensor_model=mp.sensor_model,
        p_occupied=mp.p_occupied,
        p_free=mp.p_free,
        arc_width=units.mm(mp.arc_width_mm) if mp.arc_width_mm else None,
        clamp=mp.clamp,
        min_directivity=mp.min_directivity,
        threshold=mp.threshold,
        max_echoes=mp.max_echoes,
        ranging=mp.ranging,
        ranging_echoes=max(4, mp.max_echoes),
        look_length=units.mm(mp.look_length_mm) if mp.look_length_mm else None,
        occlusion=mp.occlusion,
        share_directions=mp.share_directions,
        delay_sigma=units.mm(mp.delay_sigma_mm),
        on_axis_tolerance=units.deg(mp.on_axis_tolerance_deg),
        range_rate_sensitive=units.deg(mp.range_rate_sensitive_deg),
        range_rate_window=mp.range_rate_window,
        bearing_floor=units.deg(mp.bearing_floor_deg),
        orientation_bins=mp.orientation_bins,
        free_directivity=mp.free_directivity,
        window_length=units.mm(mp.window_length_mm),
        spread_length=units.mm(mp.spread_length_mm) if mp.spread_length_mm else None,
        free_space=mp.free_space,
        p_confirmed=mp.p_confirmed,
    )


def load_mapping_settings(path) -> MappingConfig:
    """Mapping settings from a YAML file: a scenario (its ``mapping:`` section is
    used, the plate ignored) or a file holding only ``mapping:``."""
    p = Path(path)
    where = f"{p}: "
    if not p.is_file():
        raise ScenarioError(f"{where}no such file; give a YAML file with a 'mapping:' section")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}cannot be read as UTF-8 text ({type(exc).__name__})") from None
    doc = yaml_document(text, where)
    if not isinstance(doc, dict) or not isinstance(doc.get("mapping") or {}, dict):
        raise ScenarioError(f"{where}needs a 'mapping:' section (see the README's scenario format)")
    # a misspelt section ("maping:") would otherwise leave the stored settings silently in
    # force; a scenario or probe file without one means the defaults
    odd = [k for k in doc if k not in FILE_SECTIONS]
    if odd:
        raise ScenarioError(f"{where}{odd[0]!r}: unknown section; the settings go under 'mapping:' "
                            f"(a scenario or probe file has {', '.join(FILE_SECTIONS)})")  # fmt: skip
    section = doc.get("mapping") or {}
    bad = [k for k in section if not isinstance(k, str)]
    if bad:
        raise ScenarioError(f"{where}mapping: key {bad[0]!r} is not a name; keys are the README's mapping settings")
    try:
        mp = MappingIn.model_validate(section)
    except ValidationError as err:
        raise ScenarioError(pydantic_message(err, f"{where}mapping.")) from None
    check_names(mp, where)
    return mapping_config(mp)


def check_names(mp: MappingIn, where: str = "") -> None:
    """Refuse a ``mapping:`` section naming a sensor model, ranging method or free-space
    rule gwmap does not have (one line naming the field and the choices)."""
    if mp.sensor_model not in SENSOR_MODEL_NAMES:
        raise ScenarioError(f"{where}mapping.sensor_model={mp.sensor_model!r} is not one of {sorted(SENSOR_MODEL_NAMES)}")
    if mp.ranging not in RANGING_METHODS:
        raise ScenarioError(f"{where}mapping.ranging={mp.ranging!r} is not one of {sorted(RANGING_METHODS)}")
    if mp.free_space not in FREE_SPACE_RULES:
        raise ScenarioError(f"{where}mapping.free_space={mp.free_space!r} is not one of {sorted(FREE_SPACE_RULES)}")
