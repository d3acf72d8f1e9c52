"""Poses in, scans out: the closed loop's only window on the world.

The exploration loop (:mod:`gwmap.explore.loop`) asks a *crawler* for the scans
at a list of poses and gets back a :class:`~gwmap.scans.ScanSet`; it never sees
the plate. :class:`SimulatedCrawler` answers with one of the forward models of
:mod:`gwmap.simulate` run on the scenario's true plate; a real crawler (drive to
the poses, fire the EMAT, return the A-scans) can take its place by offering the
same two members, ``header`` and ``scan``.

The forward models are set up once per scenario for a fixed frame plan (their
reference shots, one per wave-axis angle, and the time window). Here the model is
set up once for the angles the planner can use (the start heading and the
lattice headings, times the EMAT directions) and a fixed window, then each batch
of poses runs on a shallow copy whose plan holds every frame so far, so frame k
is frame k of the whole exploration (its noise seed included), whatever the
batches were.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
import math
from typing import Protocol

import numpy as np

from ..errors import SimulationError
from ..scans import ScanSet
from ..scenario import Pose, Robot
from ..simulate.base import FramePlan, auto_duration, frame_plan, unique_angles
from ..simulate.executors import SerialExecutor
from ..simulate.registry import get_model

__all__ = ["Crawler", "SimulatedCrawler", "acquisition_window", "frames_of"]


class Crawler(Protocol):
    """What the loop needs from the world: a scan header and scans at given poses."""

    header: object

    def scan(self, poses) -> ScanSet:  # pragma: no cover - protocol
        """Scans at ``poses`` (n, 3) [m, m, rad], every EMAT direction at each pose."""


@dataclass(frozen=True)
class _PlannedRobot(Robot):
    """A robot that stands at given poses (the forward model's set-up plan)."""

    planned: tuple = ()

    def poses(self) -> list:
        return [Pose(float(x), float(y), float(t)) for x, y, t in self.planned]


def acquisition_window(scenario) -> float:
    """Time window [s] of every explored scan: the scenario's ``duration_us``, or with
    ``auto`` the window of its own fixed path (one setting for the whole run, as on a
    real acquisition card, so explored and fixed-path scans share one header)."""
    sim = scenario.simulation
    if sim.duration is not None:
        return float(sim.duration)
    return float(auto_duration(scenario, frame_plan(scenario)))


def frames_of(poses, directions) -> FramePlan:
    """Frame plan of poses x directions (poses outer, directions inner).

    Parameters
    ----------
    poses : (n, 3) array_like  x [m], y [m], heading [rad]
    directions : sequence of float  wave-axis angles relative to the heading [rad]
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    d = np.asarray(directions, dtype=float)
    rep = np.repeat(p, len(d), axis=0)
    ang = (p[:, 2:3] + d[None, :]).reshape(-1)
    ang = np.mod(ang + np.pi, 2 * np.pi) - np.pi
    return FramePlan(rep.copy(), rep[:, :2].copy(), ang)


def _angle_keys(angles):
    key = np.round(np.mod(np.asarray(angles, float), 2 * math.pi), 9)
    key[np.isclose(key, 2 * math.pi)] = 0.0
    return key


class SimulatedCrawler:
    """A forward model of the scenario's true plate, behind the crawler interface.

    Parameters
    ----------
    scenario : Scenario  the truth (plate, material, transducer, simulation; the ray
        model runs with ``ray_diffraction`` on, whatever the scenario says)
    headings : sequence of float  every heading [rad] the planner may use; the
        model's reference shots cover these times the EMAT directions
    model : str or None  forward model name (default ``scenario.simulation.model``)
    executor : SerialExecutor, ProcessExecutor or DaskExecutor or None
    threads : int  threads of the model's set-up
    """

    def __init__(self, scenario, headings, *, model=None, executor=None, threads=1):
        name = model or scenario.simulation.model
        start = scenario.robot.poses()[0]
        planned = tuple((start.x, start.y, float(h)) for h in headings)
        # the ray model always traces corner diffraction here: without it a convex hole
        # corner approached head-on returns nothing, where real waves (and the full-wave
        # model) return its diffracted echo, and the safety certificate would drive into it
        sim = replace(scenario.simulation, model=name, duration=acquisition_window(scenario), ray_diffraction=True)
        robot = _PlannedRobot(scenario.robot.path, scenario.robot.step, scenario.robot.heading, None, planned=planned)
        self._scenario = replace(scenario, robot=robot, simulation=sim)
        self._model = get_model(name)(self._scenario, threads=threads)
        self._keys, _ = unique_angles(self._model.plan.angles)
        self._same_refs = bool(np.all(self._model.references == self._model.references[:1]))
        self.header = self._model.header()
        self.directions = tuple(scenario.transducer.directions)
        self.executor = executor or SerialExecutor()
        self._poses = np.zeros((0, 3))
        self.model_name = name

    @property
    def n_frames(self) -> int:
        """Frames scanned so far."""
        return len(self._poses) * len(self.directions)

    def _reference_rows(self, angles):
        key = _angle_keys(angles)
        idx = np.clip(np.searchsorted(self._keys, key), 0, len(self._keys) - 1)
        hit = np.abs(self._keys[idx] - key) < 1e-6
        if not hit.all() and not self._same_refs:
            bad = math.degrees(float(np.asarray(angles)[~hit][0]))
            raise SimulationError(f"explore: wave-axis angle {bad:.3f} deg has no reference shot; plan only the lattice headings")
        return np.where(hit, idx, 0).astype(np.int32)

    def scan(self, poses) -> ScanSet:
        """Simulate the frames of ``poses`` (n, 3) [m, m, rad], every direction at each.

        Returns
        -------
        ScanSet  the new frames only; ``frame_index`` counts from the first scan of
        this crawler
        """
        new = np.asarray(poses, dtype=float).reshape(-1, 3)
        k0 = self.n_frames
        self._poses = np.concatenate([self._poses, new])
        plan = frames_of(self._poses, self.directions)
        model = copy.copy(self._model)
        model.plan = plan
        model._ref_index = self._reference_rows(plan.angles)
        ks = list(range(k0, len(plan)))
        out = dict(self.executor.map_frames(model, ks))
        samples = np.stack([out[k] for k in ks]) if ks else np.zeros((0, 2, self.header.n_samples), np.float32)
        sl = slice(k0, len(plan))
        return ScanSet(self.header, samples, plan.poses[sl], plan.positions[sl], plan.angles[sl], model._ref_index[sl],
                       np.arange(k0, len(plan), dtype=np.int64))  # fmt: skip
