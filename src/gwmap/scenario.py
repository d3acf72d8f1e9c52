"""Scenario files: YAML in engineer's units -> a validated, frozen, SI :class:`Scenario`.

The schema below is a contract (keys and meanings stay; optional keys may be
added). Every rule a user can break raises :class:`~gwmap.errors.ScenarioError`
with one line that names the field and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import hashlib
import json
import math
from pathlib import Path
from typing import Literal, Optional, Union

import numpy as np
from pydantic import Field, field_validator
import yaml

from . import units
from .errors import PhysicsError, ScenarioError
from .schema import Strict, validate_and_build, yaml_document
from .settings import MappingConfig, MappingIn, check_names, mapping_config
from .excitations import ExcitationIn, build_excitations
from .names import MODELS
from .geometry import Plate, WallLoss, polygon_from_points
from .physics import PPMEmat, SHMode
from .physics.material import MILD_STEEL, Material

__all__ = [
    "Scenario",
    "Transducer",
    "Robot",
    "PoseNoise",
    "SimulationConfig",
    "MappingConfig",
    "Pose",
    "load_scenario",
    "parse_scenario",
    "builtin_scenarios",
    "resolve_scenario",
]

_MAX_LEN_MM = 1e5  # 100 m: larger plates are typos, and would not fit in memory anyway
MAX_POSES = 100_000
MAX_AUTO_RANGE = 1.0  # farthest reflector [m] simulation.duration_us: auto waits for (gwmap.simulate.base)
#: largest map grid [cells] a scenario may ask for: 1.6 GB of float64 log-odds, ~2.8 GB with the mapping's
#: other per-cell arrays (~14 B a cell), what a 4-8 GB laptop holds (the paper's 2 mm map: 0.3 M cells)
MAX_MAP_CELLS = 200_000_000

Point = tuple[float, float]


class MaterialIn(Strict):
    density_kg_m3: float = Field(MILD_STEEL.density, gt=0, lt=1e5)
    longitudinal_velocity_m_s: float = Field(MILD_STEEL.longitudinal_velocity, gt=0, lt=1e5)
    shear_velocity_m_s: float = Field(MILD_STEEL.shear_velocity, gt=0, lt=1e5)


class WallLossIn(Strict):
    polygon_mm: list[Point]
    thickness_mm: float = Field(gt=0, lt=1e3)


class PlateIn(Strict):
    thickness_mm: float = Field(gt=0, lt=1e3)
    outline_mm: list[Point]
    holes_mm: list[list[Point]] = []
    wall_loss: list[WallLossIn] = []
    attachments: list[WallLossIn] = []

    @field_validator("outline_mm")
    @classmethod
    def _size(cls, v):
        if any(abs(c) > _MAX_LEN_MM for p in v for c in p):
            raise ValueError(f"coordinates must be within +-{_MAX_LEN_MM:g} mm")
        return v


class TransducerIn(Strict):
    mode: str = "SH1"
    frequency_khz: Optional[float] = Field(None, gt=0, lt=1e5)
    excitations: Optional[list[ExcitationIn]] = Field(None, min_length=1, max_length=8)
    cycles: float = Field(7, ge=1, le=1000)
    magnet_rows: int = Field(6, ge=1, le=1000)
    aperture_mm: float = Field(20, gt=0, lt=1e4)
    receiver_offset_mm: float = Field(40, gt=0, lt=1e4)
    period_mm: Optional[float] = Field(None, gt=0, lt=1e4)
    directions_deg: list[float] = [0.0, 45.0, 90.0]

    @field_validator("directions_deg")
    @classmethod
    def _dirs(cls, v):
        if not v:
            raise ValueError("give at least one direction")
        if len(v) > 3600:
            raise ValueError("at most 3600 directions")
        if len({round(d % 360.0, 9) for d in v}) != len(v):
            raise ValueError("directions must be distinct (modulo 360)")
        return v


class PoseNoiseIn(Strict):
    position_mm: float = Field(0, ge=0, lt=_MAX_LEN_MM)
    heading_deg: float = Field(0, ge=0, le=180)
    seed: int = Field(0, ge=0, lt=2**63)


class RobotIn(Strict):
    path_mm: list[Point]
    step_mm: float = Field(5, gt=0, lt=_MAX_LEN_MM)
    heading: Union[Literal["along_path"], float] = "along_path"
    pose_noise: Optional[PoseNoiseIn] = None

    @field_validator("path_mm")
    @classmethod
    def _path(cls, v):
        if len(v) < 1:
            raise ValueError("give at least one point")
        return v

    @field_validator("heading", mode="before")
    @classmethod
    def _heading(cls, v):
        try:  # true/false get the base's message
            if v == "along_path" or isinstance(v, bool) or math.isfinite(float(v)):
                return v
        except (TypeError, ValueError):
            pass
        raise ValueError("must be 'along_path' or a finite number in degrees")


class SimulationIn(Strict):
    model: str = "fdtd"
    duration_us: Union[Literal["auto"], float] = "auto"
    noise_snr_db: Optional[float] = Field(None, ge=-40, le=200)
    seed: int = Field(0, ge=0, lt=2**63)
    cell_mm: Optional[float] = Field(None, gt=0, lt=100)
    cfl: float = Field(0.9, gt=0, le=0.99)
    time_dispersion_correction: bool = True
    ray_order: int = Field(2, ge=0, le=6)
    ray_diffraction: bool = False

    @field_validator("duration_us")
    @classmethod
    def _dur(cls, v):
        if v != "auto" and not (0 < v <= 1e5):
            raise ValueError("must be 'auto' or a positive number of microseconds up to 1e5")
        return v


class ScenarioIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    material: MaterialIn = MaterialIn()
    plate: PlateIn
    transducer: TransducerIn
    robot: RobotIn
    simulation: SimulationIn = SimulationIn()
    mapping: MappingIn = MappingIn()


# --- SI value objects ------------------------------------------------------------


@dataclass(frozen=True)
class Transducer:
    """SI transducer set-up.

    Parameters
    ----------
    mode : SHMode
    frequency : float  centre frequency [Hz]
    cycles : float     tone-burst cycles
    emat : PPMEmat     geometry
    directions : tuple of float  wave-axis angles relative to the robot heading [rad]
    excitations : tuple of Excitation  every excitation fired at each pose and direction,
        the primary (``mode``, ``frequency``, ``cycles``) first
    """

    mode: SHMode
    frequency: float
    cycles: float
    emat: PPMEmat
    directions: tuple
    excitations: tuple = ()

    def for_excitation(self, k: int) -> "Transducer":
        """The same transducer firing only excitation ``k`` (its mode, frequency, cycles)."""
        e = self.excitations[k]
        return replace(self, mode=e.mode, frequency=e.frequency, cycles=e.cycles, excitations=(e,))


@dataclass(frozen=True)
class Pose:
    """Robot pose (x [m], y [m], heading [rad])."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class PoseNoise:
    """Error of the robot's own pose estimate: Gaussian, seeded, one draw per pose.

    Parameters
    ----------
    position : float  standard deviation of x and of y [m]
    heading : float   standard deviation of the heading [rad]
    seed : int        seed of ``np.random.default_rng``
    """

    position: float
    heading: float
    seed: int

    def errors(self, n: int) -> np.ndarray:
        """(n, 3) float64 pose errors (dx [m], dy [m], dtheta [rad]) of poses 0..n-1.

        Drawn for the whole plan at once from the seed, so pose k's error does not
        depend on which frames run where or when (workers, threads, resume).
        """
        z = np.random.default_rng(int(self.seed)).standard_normal((int(n), 3))
        return z * np.array([self.position, self.position, self.heading])


@dataclass(frozen=True)
class Robot:
    """Robot path.

    Parameters
    ----------
    path : (m, 2) ndarray of float [m]
    step : float  distance between scans along the path [m]
    heading : None (along the path) or float [rad]
    pose_noise : PoseNoise or None
        Error of the poses the robot believes (and records); None: it knows them exactly.
    """

    path: np.ndarray
    step: float
    heading: Optional[float]
    pose_noise: Optional[PoseNoise] = None

    def poses(self) -> list:
        """Poses every ``step`` along the path, heading along the segment or fixed.

        A pose exactly at a corner takes the heading of the segment that starts
        there; on a closed loop the end point, which repeats the start, is skipped.
        """
        p = np.asarray(self.path, dtype=float)
        if len(p) == 1:
            return [Pose(float(p[0, 0]), float(p[0, 1]), self.heading or 0.0)]
        seg = np.diff(p, axis=0)
        seglen = np.hypot(seg[:, 0], seg[:, 1])
        keep = seglen > 0
        if not np.any(keep):  # every point the same (fixed heading): one pose there
            return [Pose(float(p[0, 0]), float(p[0, 1]), self.heading or 0.0)]
        p0, seg, seglen = p[:-1][keep], seg[keep], seglen[keep]
        cum = np.concatenate([[0.0], np.cumsum(seglen)])
        total = cum[-1]
        # compared as a product: total / step overflows for a denormal step
        if float(total) > MAX_POSES * self.step:
            count = f"{float(total) / self.step:.3g}" if self.step > float(total) * 1e-300 else "more than 1e300"
            raise ScenarioError(
                f"robot.step_mm={self.step * 1e3:g} gives {count} poses along the path; "
                f"use at most {MAX_POSES} (a larger step)"
            )
        n = int(math.floor(total / self.step + 1e-9))
        out = []
        for s in np.arange(n + 1) * self.step:
            i = min(int(np.searchsorted(cum, s + 1e-12, side="right") - 1), len(seglen) - 1)
            frac = (s - cum[i]) / seglen[i]
            xy = p0[i] + frac * seg[i]
            th = math.atan2(seg[i, 1], seg[i, 0]) if self.heading is None else self.heading
            out.append(Pose(float(xy[0]), float(xy[1]), float(th)))
        if len(out) > 1 and math.hypot(out[-1].x - out[0].x, out[-1].y - out[0].y) < 1e-9:
            out.pop()
        return out

    def believed_poses(self, poses=None) -> list:
        """The poses the robot believes it was at: the true ones (``poses()`` when None)
        plus its seeded pose error; the true poses themselves without ``pose_noise``."""
        poses = self.poses() if poses is None else list(poses)
        if self.pose_noise is None:
            return poses
        err = self.pose_noise.errors(len(poses))
        return [Pose(p.x + float(e[0]), p.y + float(e[1]), p.theta + float(e[2])) for p, e in zip(poses, err)]


@dataclass(frozen=True)
class SimulationConfig:
    """Simulation settings (SI). ``duration`` None means auto."""

    model: str
    duration: Optional[float]
    noise_snr_db: Optional[float]
    seed: int
    cell_size: Optional[float]
    cfl: float
    time_dispersion_correction: bool
    ray_order: int = 2
    ray_diffraction: bool = False


@dataclass(frozen=True)
class Scenario:
    """A validated scenario in SI units."""

    name: str
    material: Material
    plate: Plate
    transducer: Transducer
    robot: Robot
    simulation: SimulationConfig
    mapping: MappingConfig
    source_text: str = field(default="", repr=False, compare=False)

    @property
    def hash(self) -> str:
        """SHA-256 of the normalised scenario (key order and formatting do not matter)."""
        return _hash_normalised(self.source_text)

    @property
    def acquisition_hash(self) -> str:
        """SHA-256 of the normalised scenario without its ``mapping`` section: what the
        scans depend on, so a resume accepts new mapping settings (or defaults)."""
        return _hash_normalised(self.source_text, drop=("mapping",))

    def frames(self, believed: bool = False):
        """Acquisition plan: list of (pose, direction) with direction relative to heading [rad].

        ``believed=True`` gives the poses the robot believes (with ``robot.pose_noise``),
        what the scan file records; the default gives the true poses, what is simulated.
        Every direction of one pose shares that pose's error.
        """
        poses = self.robot.believed_poses() if believed else self.robot.poses()
        return [(p, d) for p in poses for d in self.transducer.directions]

    def for_excitation(self, k: int) -> "Scenario":
        """The same scenario firing only ``transducer.excitations[k]`` (what one forward-model
        run simulates; the source text, and so the hashes, stay the scenario's)."""
        return replace(self, transducer=self.transducer.for_excitation(k))

    def with_model(self, model: str) -> "Scenario":
        """A copy that simulates with another model (same everything else)."""
        data = yaml.safe_load(self.source_text)
        data.setdefault("simulation", {})["model"] = model
        return parse_scenario(yaml.safe_dump(data, sort_keys=False))


def _hash_normalised(text: str, drop=()) -> str:
    data = yaml.safe_load(text) if text else {}
    norm = ScenarioIn.model_validate(data).model_dump(mode="json")
    for key in drop:
        norm.pop(key, None)
    # keys added later hash as before they existed when they are empty
    if not norm["plate"].get("attachments"):
        norm["plate"].pop("attachments", None)
    if norm["transducer"].get("excitations") is None:
        norm["transducer"].pop("excitations", None)
    # no pose noise, spelled out or not, hashes as before the key existed
    noise = norm["robot"].get("pose_noise")
    if noise is None or (noise["position_mm"] == 0 and noise["heading_deg"] == 0):
        norm["robot"].pop("pose_noise", None)
    return hashlib.sha256(json.dumps(norm, sort_keys=True).encode()).hexdigest()


def parse_scenario(text: str, where: str = "") -> Scenario:
    """Parse and validate scenario YAML text.

    Parameters
    ----------
    text : str
        YAML document.
    where : str
        Prefix for error messages (e.g. the file name followed by ': ').
    """
    data = yaml_document(text, where)
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}a scenario must be a YAML mapping with keys name, plate, transducer, robot")
    return validate_and_build(ScenarioIn, data, _build, text, where)


def _build(raw: ScenarioIn, text: str, where: str) -> Scenario:
    material = _build_material(raw.material, where)
    plate = _build_plate(raw.plate, where)
    transducer = _build_transducer(raw.transducer, raw.plate, plate, material, where)
    robot = _build_robot(raw.robot, plate, transducer, raw.transducer.directions_deg, where)
    simulation = _build_simulation(raw.simulation, where)
    mp = raw.mapping
    check_names(mp, where)
    mapping = mapping_config(mp)
    _check_map_size(robot, plate, transducer, material, simulation, mapping.resolution, where)
    return Scenario(raw.name, material, plate, transducer, robot, simulation, mapping, source_text=text)


def _check_map_size(robot, plate, transducer, material, simulation, resolution, where: str) -> None:
    """Refuse a map grid of more than :data:`MAX_MAP_CELLS` cells before anything is simulated: the
    path's box grown by the detectable range 0.5 (c_g (T - T_burst) + s) of the window T, as
    ``gwmap.mapping`` lays it out (``auto``'s T bounded by the farthest outline vertex, at most
    ``MAX_AUTO_RANGE``)."""
    from .physics import ToneBurst, group_velocity

    cg = group_velocity(transducer.mode, transducer.frequency, plate.thickness, material.shear_velocity)
    s, burst = transducer.emat.receiver_offset, ToneBurst(transducer.frequency, transducer.cycles).duration
    lo, hi = np.min(robot.path, axis=0), np.max(robot.path, axis=0)
    duration = simulation.duration
    if duration is None:
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        far = np.max(np.hypot(*(plate.outline[:, None, :] - corners[None]).T))
        duration = (2 * min(far, MAX_AUTO_RANGE) + s) / cg + 1.5 * burst
    reach = 0.5 * (cg * max(duration - burst, 0.0) + s)
    cells = math.ceil((hi[0] - lo[0] + 2 * reach) / resolution) * math.ceil((hi[1] - lo[1] + 2 * reach) / resolution)
    if cells > MAX_MAP_CELLS:
        coarser = units.to_mm(resolution * math.sqrt(cells / MAX_MAP_CELLS) * 1.01)
        unit = 10.0 ** (math.floor(math.log10(coarser)) - 1)  # two digits, rounded up
        raise ScenarioError(
            f"{where}mapping.resolution_mm={units.to_mm(resolution):g} makes a map grid of {cells:.3g} cells (the path's "
            f"box grown by the {units.to_mm(reach):.0f} mm detectable range), more than the {MAX_MAP_CELLS:.0e} a map may "
            f"have (~14 B a cell); use mapping.resolution_mm >= {math.ceil(coarser / unit) * unit:.3g} or a shorter "
            "simulation.duration_us")


def _build_material(m: MaterialIn, where: str) -> Material:
    try:
        return Material(m.density_kg_m3, m.longitudinal_velocity_m_s, m.shear_velocity_m_s)
    except PhysicsError as exc:
        raise ScenarioError(f"{where}{exc}") from None


def _build_plate(pl: PlateIn, where: str) -> Plate:
    outline = units.mm(np.asarray(pl.outline_mm, dtype=float).reshape(-1, 2))
    shell = polygon_from_points(outline, f"{where}plate.outline_mm")
    holes, hole_polys = [], []
    for i, h in enumerate(pl.holes_mm):
        hp = units.mm(np.asarray(h, dtype=float).reshape(-1, 2))
        hpoly = polygon_from_points(hp, f"{where}plate.holes_mm[{i}]")
        if not shell.contains(hpoly):
            raise ScenarioError(f"{where}plate.holes_mm[{i}] is not inside plate.outline_mm; move it onto the plate")
        for j, other in enumerate(hole_polys):
            if other.intersects(hpoly):
                raise ScenarioError(f"{where}plate.holes_mm[{i}] overlaps plate.holes_mm[{j}]; merge them into one hole")
        holes.append(hp)
        hole_polys.append(hpoly)
    walls = []
    for i, w in enumerate(pl.wall_loss):
        wp = units.mm(np.asarray(w.polygon_mm, dtype=float).reshape(-1, 2))
        wpoly = polygon_from_points(wp, f"{where}plate.wall_loss[{i}].polygon_mm")
        if not shell.contains(wpoly):
            raise ScenarioError(f"{where}plate.wall_loss[{i}].polygon_mm is not inside plate.outline_mm")
        for j, hpoly in enumerate(hole_polys):  # a through-hole has no wall left to lose
            if hpoly.intersection(wpoly).area > 0:
                raise ScenarioError(f"{where}plate.wall_loss[{i}].polygon_mm lies in plate.holes_mm[{j}]; "
                                    "move it onto the plate, outside every hole")  # fmt: skip
        if w.thickness_mm >= pl.thickness_mm:
            raise ScenarioError(
                f"{where}plate.wall_loss[{i}].thickness_mm={w.thickness_mm:g} must be below plate.thickness_mm={pl.thickness_mm:g}"
            )
        walls.append(WallLoss(wp, units.mm(w.thickness_mm)))
    return Plate(outline=outline, thickness=units.mm(pl.thickness_mm), holes=tuple(holes), wall_loss=tuple(walls),
                 attachments=_build_attachments(pl, shell, where))


def _build_attachments(pl: PlateIn, shell, where: str) -> tuple:
    """``plate.attachments``: regions welded on the plate, thicker than it, inside the outline."""
    out = []
    for i, a in enumerate(pl.attachments):
        ap = units.mm(np.asarray(a.polygon_mm, dtype=float).reshape(-1, 2))
        apoly = polygon_from_points(ap, f"{where}plate.attachments[{i}].polygon_mm")
        if not shell.contains(apoly):
            raise ScenarioError(f"{where}plate.attachments[{i}].polygon_mm is not inside plate.outline_mm")
        if a.thickness_mm <= pl.thickness_mm:
            raise ScenarioError(f"{where}plate.attachments[{i}].thickness_mm={a.thickness_mm:g} must be above "
                                f"plate.thickness_mm={pl.thickness_mm:g} (a thinner region is plate.wall_loss)")  # fmt: skip
        out.append(WallLoss(ap, units.mm(a.thickness_mm)))
    return tuple(out)


def _build_transducer(tr: TransducerIn, pl: PlateIn, plate: Plate, material: Material, where: str) -> Transducer:
    if tr.excitations is not None:
        given = sorted({"mode", "frequency_khz"} & tr.model_fields_set)
        if given:
            raise ScenarioError(f"{where}transducer: give either transducer.excitations or "
                                f"transducer.{' and transducer.'.join(given)}, not both (excitations replaces them)")  # fmt: skip
        items = [(e.mode, e.frequency_khz, e.cycles) for e in tr.excitations]
        field = "transducer.excitations"
    elif tr.frequency_khz is None:
        raise ScenarioError(f"{where}transducer.frequency_khz: is required (or give transducer.excitations)")
    else:
        items, field = [(tr.mode, tr.frequency_khz, None)], "transducer"
    # the burst's band must also propagate, or the pulse never leaves the EMAT (checked per excitation)
    excitations, period = build_excitations(items, tr.cycles, units.mm(tr.period_mm) if tr.period_mm else None,
                                            plate.thickness, material.shear_velocity, where, field)  # fmt: skip
    emat = PPMEmat(tr.magnet_rows, period, units.mm(tr.aperture_mm), units.mm(tr.receiver_offset_mm))
    e = excitations[0]
    return Transducer(e.mode, e.frequency, e.cycles, emat, tuple(units.deg(d) for d in tr.directions_deg), excitations)


def _build_robot(rb: RobotIn, plate: Plate, transducer: Transducer, directions_deg, where: str) -> Robot:
    path = units.mm(np.asarray(rb.path_mm, dtype=float).reshape(-1, 2))
    heading = None if rb.heading == "along_path" else units.deg(rb.heading)
    if heading is None and (len(path) < 2 or np.all(np.hypot(*np.diff(path, axis=0).T) == 0)):
        raise ScenarioError(f"{where}robot.heading=along_path needs a path of at least two distinct points; give a fixed heading in degrees")
    robot = Robot(path, units.mm(rb.step_mm), heading, _build_pose_noise(rb.pose_noise))
    for i, pt in enumerate(path):
        if not plate.contains(pt):
            raise ScenarioError(
                f"{where}robot.path_mm[{i}]={np.round(units.to_mm(pt), 3).tolist()} is off the plate or inside a hole; move it onto the plate"
            )
    try:
        poses = robot.poses()
    except ScenarioError as exc:
        raise ScenarioError(f"{where}{exc}") from None
    _check_footprints(poses, plate, transducer, directions_deg, where)
    return robot


def _build_pose_noise(pn: Optional[PoseNoiseIn]) -> Optional[PoseNoise]:
    """None when there is no noise to add (absent, or both sigmas zero)."""
    if pn is None or (pn.position_mm == 0 and pn.heading_deg == 0):
        return None
    return PoseNoise(units.mm(pn.position_mm), units.deg(pn.heading_deg), int(pn.seed))


def _check_footprints(poses, plate: Plate, transducer: Transducer, directions_deg, where: str) -> None:
    """The EMAT must fit on the plate at every true pose and direction."""
    emat = transducer.emat
    half_len = max(emat.length / 2, emat.receiver_offset) + 0.5 * 1e-3
    half_w = emat.aperture / 2
    for k, pose in enumerate(poses):
        for d, ddeg in zip(transducer.directions, directions_deg):
            if not plate.footprint_inside((pose.x, pose.y), pose.theta + d, half_len, half_w):
                raise ScenarioError(
                    f"{where}robot.path_mm: the EMAT does not fit on the plate at pose {k} "
                    f"(x={units.to_mm(pose.x):.1f} mm, y={units.to_mm(pose.y):.1f} mm, direction {ddeg:g} deg); "
                    "keep the path further from edges and holes"
                )


def _build_simulation(sm: SimulationIn, where: str) -> SimulationConfig:
    if sm.model not in MODELS:
        raise ScenarioError(f"{where}simulation.model={sm.model!r} is not one of {sorted(MODELS)}")
    return SimulationConfig(
        model=sm.model,
        duration=None if sm.duration_us == "auto" else units.us(sm.duration_us),
        noise_snr_db=sm.noise_snr_db,
        seed=sm.seed,
        cell_size=units.mm(sm.cell_mm) if sm.cell_mm else None,
        cfl=sm.cfl,
        time_dispersion_correction=sm.time_dispersion_correction,
        ray_order=sm.ray_order,
        ray_diffraction=sm.ray_diffraction,
    )


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file (errors name the file)."""
    p = Path(path)
    where = f"{p.name}: "
    if not p.exists():
        raise ScenarioError(f"{p}: no such scenario file; give a path or a built-in name (gwmap scenarios)")
    if p.is_dir():
        raise ScenarioError(f"{p}: is a directory; give a scenario .yaml file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot be read ({exc.strerror})") from None
    if len(raw) > 10_000_000:
        raise ScenarioError(f"{p}: is {len(raw)} bytes; a scenario file is a small YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{p}: is not UTF-8 text; a scenario is a YAML file") from None
    if not text.strip():
        raise ScenarioError(f"{p}: is empty; see the README for the scenario format")
    return parse_scenario(text, where)


_BUILTIN_DIR = Path(__file__).parent / "scenarios"


def builtin_scenarios() -> dict:
    """Built-in scenario names -> file paths."""
    return {p.stem: p for p in sorted(_BUILTIN_DIR.glob("*.yaml"))}


def resolve_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    s = str(name_or_path)
    builtins = builtin_scenarios()
    if s in builtins and not Path(s).exists():
        return load_scenario(builtins[s])
    if not Path(s).exists() and not s.endswith((".yaml", ".yml")):
        raise ScenarioError(f"{s!r} is neither a scenario file nor a built-in scenario ({', '.join(builtins)})")
    return load_scenario(s)
