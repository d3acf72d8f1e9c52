"""What every forward model shares: the frame plan, the time window, noise.

A forward model turns a :class:`~gwmap.scenario.Scenario` into one A-scan pair
per frame (pose x EMAT direction). Its constructor does the per-scenario work
once (grids, references, calibration); :meth:`ForwardModel.frame` simulates one
frame and must depend only on the scenario and the frame index, so that any
executor (serial, process pool, dask) gives the same bits.

The model simulates the TRUE poses (``ForwardModel.plan``); under pose noise the
scan file records the poses the robot believes (:func:`recorded_plan`).
"""

from dataclasses import dataclass
import math
import warnings

import numpy as np

from .. import __version__
from ..errors import GwmapWarning
from ..scenario import MAX_AUTO_RANGE
from ..physics import ToneBurst, group_velocity, wavenumber
from ..scans import ScanHeader

__all__ = ["FramePlan", "frame_plan", "recorded_plan", "auto_duration", "ForwardModel", "add_noise", "MAX_AUTO_RANGE",
           "DurationCapWarning"]


@dataclass(frozen=True)
class FramePlan:
    """Acquisition plan of a scenario.

    Attributes
    ----------
    poses : (n, 3) float64  robot pose x [m], y [m], heading [rad]
    positions : (n, 2) float64  EMAT centre [m] (the robot's reference point)
    angles : (n,) float64  EMAT wave-axis direction in the plate frame [rad]
    """

    poses: np.ndarray
    positions: np.ndarray
    angles: np.ndarray

    def __len__(self):
        return len(self.angles)


def frame_plan(scenario, believed=False) -> FramePlan:
    """Every (pose, direction) of the scenario, poses outer, directions inner.

    The true poses by default (what a forward model simulates); ``believed=True``
    gives the poses the robot believes (``robot.pose_noise`` added), with the EMAT
    centre and wave axis following from them through the same mount geometry.
    """
    rows = [(p.x, p.y, p.theta, p.theta + d) for p, d in scenario.frames(believed=believed)]
    a = np.asarray(rows, dtype=float).reshape(-1, 4)
    angles = np.mod(a[:, 3] + np.pi, 2 * np.pi) - np.pi
    return FramePlan(a[:, :3].copy(), a[:, :2].copy(), angles)


def recorded_plan(scenario, plan=None) -> FramePlan:
    """The plan a scan file records: the believed poses under pose noise, else the
    true plan (``plan`` when given, so no noise means the very same arrays)."""
    if scenario.robot.pose_noise is None:
        return plan if plan is not None else frame_plan(scenario)
    return frame_plan(scenario, believed=True)


# MAX_AUTO_RANGE (defined in gwmap.scenario, whose map-size check bounds the window by it;
# imported above): the farthest reflector [m] that ``simulation.duration_us: auto`` waits
# for, a stated survey range, so that auto on a large plate does not mean "the whole
# plate". At 1 m (0.95 ms for SH1 in 10 mm steel at 227 kHz) a full-wave frame's window
# (:mod:`gwmap.simulate.window`) is 3.6 m across, 5.6 M cells and ~3900 steps: ~40 s
# a scan on one core; and the full-wave group-velocity error of the default cell
# (-0.16 %, issue 15) is already 1.6 mm of range there. Every built-in scenario and
# every plate of the generated suite (farthest boundary 0.91 m on the first 40 seeds
# of both splits) lies inside it. A longer window is given as a number.


class DurationCapWarning(GwmapWarning):
    """``duration_us: auto`` stopped at :data:`MAX_AUTO_RANGE`: farther boundaries are not in the window."""


def auto_duration(scenario, plan: FramePlan) -> float:
    """Window [s] that holds the first echo from the farthest boundary on any axis.

    T = (2 R_max + s) / c_g + 1.5 T_burst with R_max the longest first-boundary
    distance along +-axis over all frames (the reference ranges), capped at
    :data:`MAX_AUTO_RANGE` with a :class:`DurationCapWarning`.
    """
    tr = scenario.transducer
    plate = scenario.plate
    cg = group_velocity(tr.mode, tr.frequency, plate.thickness, scenario.material.shear_velocity)
    r_plus = plate.ray_distances(plan.positions, plan.angles)
    r_minus = plate.ray_distances(plan.positions, plan.angles + np.pi)
    r_max = float(np.nanmax(np.concatenate([r_plus, r_minus])))
    if r_max > MAX_AUTO_RANGE:
        warnings.warn(f"simulation.duration_us: auto waits for boundaries up to {MAX_AUTO_RANGE * 1e3:.0f} mm away, not the "
                      f"farthest one at {r_max * 1e3:.0f} mm; give simulation.duration_us to see farther",
                      DurationCapWarning, stacklevel=2)  # fmt: skip
        r_max = MAX_AUTO_RANGE
    burst = ToneBurst(tr.frequency, tr.cycles)
    return (2 * r_max + tr.emat.receiver_offset) / cg + 1.5 * burst.duration


def add_noise(samples, snr_db, seed, frame_index):
    """Add white Gaussian noise of RMS 10^(-snr/20) (relative to the direct-wave peak, 1).

    Seeded per frame from (seed, frame_index) so results do not depend on the
    order in which frames are run.
    """
    if snr_db is None:
        return samples
    rng = np.random.default_rng([int(seed), int(frame_index)])
    sigma = 10.0 ** (-snr_db / 20.0)
    return samples + sigma * rng.standard_normal(samples.shape)


class ForwardModel:
    """Base class: subclasses set ``name`` and implement ``_setup`` and ``_simulate``."""

    name = "base"
    #: frames run in parallel threads of one process at full speed (their hot loop
    #: releases the GIL); otherwise parallel frames want processes
    threaded_frames = False

    def __init__(self, scenario, *, threads=1):
        self.scenario = scenario
        self.setup_threads = max(1, int(threads))
        self.plan = frame_plan(scenario)  # true poses: what the waves see
        tr = scenario.transducer
        d = scenario.plate.thickness
        cT = scenario.material.shear_velocity
        self.burst = ToneBurst(tr.frequency, tr.cycles)
        self.group_velocity = group_velocity(tr.mode, tr.frequency, d, cT)
        self.wavenumber = wavenumber(tr.mode, tr.frequency, d, cT)
        sim = scenario.simulation
        self.duration = sim.duration if sim.duration is not None else auto_duration(scenario, self.plan)
        self._setup()

    def _setup(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _simulate(self, k) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def n_frames(self) -> int:
        return len(self.plan)

    def header(self) -> ScanHeader:
        """Scan-file header of this scenario and model."""
        return ScanHeader(
            n_samples=self.n_samples,
            dt=self.dt,
            t0=0.0,
            excitation=self.burst.samples(self.dt)[1],
            receiver_offset=self.scenario.transducer.emat.receiver_offset,
            frequency=self.scenario.transducer.frequency,
            group_velocity=self.group_velocity,
            references=self.references.astype(np.float32),
            scenario_yaml=self.scenario.source_text,
            metadata={
                "model": self.name,
                "mode": str(self.scenario.transducer.mode),
                "scenario_name": self.scenario.name,
                "scenario_hash": self.scenario.hash,
                "acquisition_hash": self.scenario.acquisition_hash,
                "source": "simulated",
                "gwmap_version": __version__,
                "calibration_delay_s": float(self.calibration_delay),
                "seed": int(self.scenario.simulation.seed),
                "thickness_m": float(self.scenario.plate.thickness),
                "magnet_rows": int(self.scenario.transducer.emat.rows),
                "period_m": float(self.scenario.transducer.emat.period),
                "aperture_m": float(self.scenario.transducer.emat.aperture),
                "shear_velocity_m_s": float(self.scenario.material.shear_velocity),
            },
        )

    def reference_index(self, k) -> int:
        """Row of the header's references that holds frame k's direct wave."""
        return int(self._ref_index[k])

    def frame(self, k) -> np.ndarray:
        """A-scan pair of frame k: (2, n_samples) float32, [minus, plus] receiver."""
        out = self._simulate(k)
        out = add_noise(out, self.scenario.simulation.noise_snr_db, self.scenario.simulation.seed, k)
        return np.asarray(out, dtype=np.float32)


def unique_angles(angles, decimals=9):
    """Unique wave-axis angles and the index of each frame's angle among them."""
    key = np.round(np.mod(angles, 2 * math.pi), decimals)
    key[np.isclose(key, 2 * math.pi)] = 0.0
    uniq, inv = np.unique(key, return_inverse=True)
    return uniq, inv
