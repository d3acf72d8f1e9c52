"""One scenario of the suite: a seed's plate and path, the README's transducer,
and the users' overrides, as scenario YAML text that :func:`parse_scenario` accepts.

The scenario is the file edge of gwmap, so this module speaks its units (mm,
kHz, deg); the EMAT's extent is computed in SI by :mod:`gwmap.physics` and
converted here once.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
import math

import yaml

from .. import units
from ..errors import GwmapError, ScenarioError
from ..physics import MILD_STEEL, PPMEmat, SHMode, wavelength
from ..scenario import parse_scenario
from .paths import generate_path
from .plates import generate_plate
from .wall_loss import WALL_LOSS_INSET_MM, excitations_doc, generate_wall_loss

__all__ = [
    "DEFAULT_TRANSDUCER",
    "CLEARANCE_MARGIN_MM",
    "SuiteCase",
    "apply_overrides",
    "emat_clearance_mm",
    "case_clearance_mm",
    "suite_case",
    "suite_scenario",
]

#: the README's transducer (SH1 at 227 kHz, 7 cycles, 6 rows, 20 mm aperture,
#: receivers at +-40 mm); ``directions_deg`` is set per call
DEFAULT_TRANSDUCER = {
    "mode": "SH1",
    "frequency_khz": 227.0,
    "cycles": 7,
    "magnet_rows": 6,
    "aperture_mm": 20.0,
    "receiver_offset_mm": 40.0,
}
#: margin [mm] beyond the EMAT's footprint radius: ten times the path's
#: simplification tolerance (1 mm) and the 0.1 mm rounding of the coordinates,
#: so the validation's footprint test never decides on a rounding
CLEARANCE_MARGIN_MM = 10.0
#: clearance added [mm] per retry when validation still refuses a path
CLEARANCE_RETRY_MM = 10.0
#: retries before a seed is given up (a refusal there is a defect of the generator)
CLEARANCE_RETRIES = 4


@dataclass(frozen=True)
class SuiteCase:
    """A generated scenario and what it was drawn from.

    Parameters
    ----------
    seed : int
    text : str  scenario YAML (engineer's units)
    scenario : Scenario  ``text`` parsed and validated (SI)
    plate_kind : str  outline kind (:data:`gwmap.suite.plates.OUTLINE_KINDS`)
    hole_kinds : tuple of str  kind of each hole
    path_kind : str  ``"loop"`` or ``"lawnmower"``
    clearance_mm : float  smallest distance kept from the path to the boundary [mm]
    """

    seed: int
    text: str
    scenario: object
    plate_kind: str
    hole_kinds: tuple
    path_kind: str
    clearance_mm: float


def apply_overrides(doc, overrides) -> dict:
    """A copy of the scenario dict ``doc`` with dotted keys set.

    Parameters
    ----------
    doc : dict  scenario document (engineer's units)
    overrides : dict or None  ``{"transducer.receiver_offset_mm": 30, ...}``;
        missing sections are created, unknown keys are left for the scenario's
        validation to refuse (naming them)
    """
    out = copy.deepcopy(doc)
    for key, value in (overrides or {}).items():
        parts = str(key).split(".")
        if not all(parts):
            raise ScenarioError(f"override {key!r}: give a dotted scenario key such as transducer.receiver_offset_mm")
        node = out
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"override {key!r}: {'.'.join(parts[:i + 1])} is not a section of the scenario")
        node[parts[-1]] = copy.deepcopy(value)
    return out


def emat_clearance_mm(doc) -> float:
    """Distance [mm] to keep from every edge so the EMAT fits at any pose and direction.

    The radius of the circle about the EMAT centre that holds the magnet rows
    (N p / 2 long, ``aperture`` wide) and both receivers (at +-s), measured as
    the scenario's validation measures the footprint (half-length max(N p / 2,
    s) + 0.5 mm), plus :data:`CLEARANCE_MARGIN_MM`. A disk of that radius fits
    every rotation of the footprint, so the path serves every direction set.

    Parameters
    ----------
    doc : dict  scenario document with ``transducer``, ``plate`` (and ``material``)
    """
    tr = {**DEFAULT_TRANSDUCER, **(doc.get("transducer") or {})}
    try:
        if tr.get("period_mm"):
            period = units.mm(tr["period_mm"])
        else:
            c_t = float((doc.get("material") or {}).get("shear_velocity_m_s", MILD_STEEL.shear_velocity))
            period = wavelength(SHMode.parse(tr["mode"]), units.khz(tr["frequency_khz"]), units.mm(doc["plate"]["thickness_mm"]), c_t)
        emat = PPMEmat(int(tr["magnet_rows"]), float(period), units.mm(tr["aperture_mm"]), units.mm(tr["receiver_offset_mm"]))
    except (GwmapError, KeyError, TypeError, ValueError):
        # an invalid transducer: the scenario's validation names the field; any
        # clearance does until then
        return 60.0
    half_len = max(emat.length / 2.0, emat.receiver_offset) + units.mm(0.5)
    return units.to_mm(math.hypot(half_len, emat.aperture / 2.0)) + CLEARANCE_MARGIN_MM


def case_clearance_mm(seed, overrides=None) -> float:
    """The EMAT clearance [mm] of a seed's scenario under ``overrides``
    (:func:`emat_clearance_mm`); a sweep runs all its values at the largest."""
    return emat_clearance_mm(apply_overrides(_document(seed, generate_plate(seed), 10, (0,), "ray"), overrides))


def _document(seed, plate, step_mm, directions_deg, model):
    return {
        "name": f"suite-{int(seed)}",
        "plate": {k: plate[k] for k in ("thickness_mm", "outline_mm", "holes_mm")},
        "transducer": {**DEFAULT_TRANSDUCER, "directions_deg": [float(d) for d in directions_deg]},
        "robot": {"path_mm": [], "step_mm": float(step_mm), "heading": "along_path"},
        "simulation": {"model": str(model), "seed": int(seed)},
    }


def _dump(doc, header):
    body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120)
    return f"# {header}\n{body}"


def suite_case(seed, step_mm=10, directions_deg=(0, 45, 90), model="ray", overrides=None, clearance_mm=None,
               wall_loss=None) -> SuiteCase:
    """The validated scenario of one seed (see :func:`suite_scenario`).

    Parameters
    ----------
    clearance_mm : float or None
        Distance [mm] from the path to every edge and hole; None: that of the
        EMAT in the (overridden) scenario, :func:`emat_clearance_mm`. A sweep
        passes the largest over its values so every value runs the same path.
    wall_loss : str or None
        None: no wall loss, one excitation. Otherwise a variant of
        :mod:`gwmap.suite.wall_loss` (``deep``, ``shallow``, ``none``): its regions
        beside the path, and both excitations (SH1 and SH0 at ``auto``).

    Raises
    ------
    ScenarioError
        When an override makes the scenario invalid, or no path fits.
    """
    plate = generate_plate(seed)
    doc = apply_overrides(_document(seed, plate, step_mm, directions_deg, model), overrides)
    user_path = "robot.path_mm" in (overrides or {})
    base = emat_clearance_mm(doc) if clearance_mm is None else float(clearance_mm)
    where = f"suite seed {int(seed)}: "
    last, path_kind = None, "given"
    for attempt in range(CLEARANCE_RETRIES + 1):
        clearance = base + attempt * CLEARANCE_RETRY_MM
        if not user_path:
            path_kind, path = generate_path(doc["plate"], clearance, seed, None if wall_loss is None else WALL_LOSS_INSET_MM)
            if path is None:
                raise ScenarioError(f"{where}the plate has no room for an EMAT {clearance:.0f} mm from every edge; use a smaller transducer")
            doc.setdefault("robot", {})["path_mm"] = path
        header = f"gwmap.suite seed {int(seed)}: {plate['kind']} plate, {len(plate['holes_mm'])} holes, {path_kind} path"
        if wall_loss is not None:
            doc["transducer"] = excitations_doc(doc["transducer"])
            doc["plate"]["wall_loss"] = generate_wall_loss(doc["plate"], doc["robot"]["path_mm"], seed, wall_loss)
            header += f", wall loss '{wall_loss}' ({len(doc['plate']['wall_loss'])} regions)"
        text = _dump(doc, header)
        try:
            scenario = parse_scenario(text, where)
        except ScenarioError as exc:
            if user_path or "robot.path_mm" not in str(exc):
                raise
            last = exc
            continue
        return SuiteCase(int(seed), text, scenario, plate["kind"], tuple(plate["hole_kinds"]), path_kind, clearance)
    raise last


def suite_scenario(seed, step_mm=10, directions_deg=(0, 45, 90), model="ray", overrides=None) -> str:
    """Scenario YAML text of one seed of the suite.

    Parameters
    ----------
    seed : int  the plate and path (:func:`~gwmap.suite.plates.generate_plate`,
        :func:`~gwmap.suite.paths.generate_path`)
    step_mm : float  scan step along the path [mm]
    directions_deg : sequence of float  wave-axis directions relative to the heading [deg]
    model : str  ``"ray"`` or ``"fdtd"``
    overrides : dict or None  dotted scenario keys -> values, applied last
        (:func:`apply_overrides`), e.g. ``{"transducer.receiver_offset_mm": 30}``

    Returns
    -------
    str  YAML text that :func:`gwmap.scenario.parse_scenario` accepts; the same
        arguments always give the same text
    """
    return suite_case(seed, step_mm, directions_deg, model, overrides).text
