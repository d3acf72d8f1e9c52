"""The closed loop: scan, map, plan, drive, until the budget is spent or nothing is
left to learn.

:func:`explore` talks to the world only through a crawler
(:mod:`gwmap.explore.forward`: poses in, scans out) and sees only what the robot
knows: its start pose, its transducer, its mapping settings and the scans. The
true plate is not among its arguments.

Each round maps every scan so far (:func:`gwmap.pipeline.map_scans`), derives
the cells the robot may cover (:mod:`gwmap.explore.safety`), the safe lattice
states and the shortest paths to them, scores them (:mod:`gwmap.explore.planner`)
and drives at most ``horizon`` of the path to the best one, scanning every
``step`` of driven length (the first scan at the start) and after every turn in
place (the turned cones see what the last heading left blind), then maps again. The
path length never exceeds the budget: the last leg is cut where it runs out.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np

from ..errors import GwmapError
from ..pipeline import map_scans
from ..scans import ScanSet
from ..estimation import estimate_echoes
from ..probe import ProbePhysics
from .planner import lattice_for, looks, plan_next, revisit_factor, shortest_paths, state_gains, state_safety
from .safety import add_pose, footprint_of, knowledge_of, pose_is_safe, same_place, stood_on, trusted_cells, turn_is_safe

#: scored states at most (beyond it, only nodes every ``candidate_spacing``)
MAX_CANDIDATES = 4000

__all__ = ["ExploreSettings", "Checkpoint", "ExploreResult", "explore", "concat_scans", "sample_path"]


@dataclass(frozen=True)
class ExploreSettings:
    """Settings of the loop (SI).

    Attributes
    ----------
    budget : float  path length to drive at most [m]
    step : float  driven length between scans [m] (also the lattice spacing)
    margin : float  safety margin round the footprint [m]: 5 mm, two and a half
        cells of the default 2 mm map, the map's own edge tolerance
    horizon : float  longest leg driven between two plans [m]
    stop_fraction : float  stop when the best state's expected information falls
        below this share of the first round's best
    candidate_spacing : float  spacing [m] of the lattice nodes that are scored
    max_rounds : int  a bound on the rounds (each drives at least one step)
    revisit_length : float  [m] a scan this close to an earlier one adds little: its
        expected information is scaled by ``1 - exp(-(d / revisit_length)^2)``
    max_blocked : int  plans in a row whose first move fails before the loop gives up
    plan_resolution : float  [m] cell size of the loop's own maps (at least the
        mapping's). The safety test is conservative by up to a cell and a half (the
        footprint kernel grown by half a cell diagonal, trusted cells by their
        centres), so at 4 mm that ate more than the 5 mm margin: the suite's start
        pose (10 mm clear beyond the footprint's radius, 4 mm beyond the grown
        footprint's corners) could not turn in place, and 3 of 4 tune plates never
        moved. 2 mm is the mapping's default.
    """

    budget: float
    step: float
    margin: float = 5e-3
    horizon: float = 0.1
    stop_fraction: float = 0.02
    candidate_spacing: float = 0.02
    max_rounds: int = 10_000
    revisit_length: float = 0.03
    plan_resolution: float = 2e-3
    max_blocked: int = 40


@dataclass(frozen=True)
class Checkpoint:
    """The map after a round: driven length [m], frames so far, the map result."""

    length: float
    n_frames: int
    result: object = field(repr=False)


@dataclass(frozen=True)
class ExploreResult:
    """What the loop did.

    Attributes
    ----------
    poses : (n, 3) float  scanned poses x [m], y [m], heading [rad]
    arc : (n,) float  driven length [m] at each pose
    path : (m, 2) float  the driven polyline [m] (start first)
    length : float  driven length [m]
    scans : ScanSet  every frame
    checkpoints : tuple of Checkpoint
    stop_reason : str  ``budget``, ``nothing left to learn``, ``no safe move``
    """

    poses: np.ndarray
    arc: np.ndarray
    path: np.ndarray
    length: float
    scans: ScanSet
    checkpoints: tuple
    stop_reason: str


def concat_scans(parts) -> ScanSet:
    """One ScanSet of several with the same header, in order."""
    parts = list(parts)
    names = ("samples", "poses", "probe_positions", "probe_angles", "reference_index", "frame_index")
    return ScanSet(parts[0].header, *(np.concatenate([getattr(p, n) for p in parts]) for n in names))


def sample_path(xy, headings, step, next_s, s0):
    """Poses every ``step`` of arc length along a polyline.

    Parameters
    ----------
    xy : (m, 2) float  vertices [m]; headings : (m,) float  heading at each vertex
        [rad], that of the move leaving it (the last one: the arrival heading)
    step : float  [m]; next_s : float  arc length of the next scan [m]
    s0 : float  arc length at ``xy[0]`` [m]

    Returns
    -------
    poses : (k, 3) float, arc : (k,) float, next_s : float, s_end : float
    """
    out, arc = [], []
    s = s0
    for a, b, h_leave in zip(xy[:-1], xy[1:], headings[:-1]):
        seg = float(np.hypot(*(b - a)))
        while seg > 0 and next_s <= s + seg + 1e-9:
            t = (next_s - s) / seg
            p = a + t * (b - a)
            out.append((p[0], p[1], math.atan2(b[1] - a[1], b[0] - a[0]) if h_leave is None else h_leave))
            arc.append(next_s)
            next_s += step
        s += seg
    return np.asarray(out, float).reshape(-1, 3), np.asarray(arc, float), next_s, s


@dataclass
class _State:
    """The loop's running state (private, mutable while the loop runs)."""

    parts: list
    poses: np.ndarray
    arc: np.ndarray
    path: list
    node: tuple
    heading_index: int
    length: float
    next_s: float
    heading: float = math.nan
    site: np.ndarray = None
    site_bound: np.ndarray = None
    track: list = field(default_factory=list)
    first_gain: float = math.nan
    checkpoints: list = field(default_factory=list)
    blocked: set = field(default_factory=set)


def _round(st: _State, crawler, start, transducer, mapping, settings: ExploreSettings, fixed):
    """One round: map, plan and drive. Returns the stop reason or None."""
    scans = concat_scans(st.parts)
    mapping = replace(mapping, resolution=max(mapping.resolution, settings.plan_resolution))
    result = map_scans(scans, None, mapping=mapping, transducer=transducer)
    st.checkpoints.append(Checkpoint(st.length, scans.n_frames, result))
    if st.length >= settings.budget - 1e-9:
        return "budget"
    fp = footprint_of(transducer)
    # where it has stood: every scan pose and every lattice node it drove to (each
    # verified before it drove there), so the way back is always certified
    stood = np.vstack([st.poses, np.asarray(st.track, float).reshape(-1, 3)])
    kn = knowledge_of(result, mapping, fp, settings.margin, settings.step, stood)
    lat = lattice_for(kn.grid, (start.x, start.y), start.theta, settings.step, fixed)
    # plan optimistically, through every state clear of the mapped walls (and not found
    # blocked since the robot last moved); each pose is verified against the trusted
    # cells as it is reached, and the leg ends before one that is not
    trusted = trusted_cells(result, scans, stood, kn)
    grown = fp.grown(settings.margin)
    # the robot's own track is plannable even where a wall was mapped near it since
    plannable, turn = state_safety(~kn.walls | trusted, kn.grid, lat, grown)
    for i, j, k in st.blocked:
        if lat.i0 <= i < lat.i0 + lat.ni and lat.j0 <= j < lat.j0 + lat.nj:
            plannable[k, lat.node(i, j)] = False
    here = st.heading_index * lat.n_nodes + lat.node(*st.node)
    score = _Scorer(result, looks(result, scans, mapping), transducer, kn, lat, st, settings)
    plan = score.plan(*shortest_paths(plannable, turn, lat, here), here)
    if plan is not None:
        if math.isnan(st.first_gain):
            st.first_gain = plan.gain
        if plan.gain < settings.stop_fraction * st.first_gain:
            return "nothing left to learn"
        length0 = st.length
        reason = _drive(st, crawler, plan, lat, trusted, kn, transducer, mapping, settings, fixed)
        if st.length > length0 + 1e-12 or reason is not None:
            return reason
    # the optimistic plan's first move could not be verified (it turns or drives
    # where the robot has no certificate yet), or there is none: take the best state
    # reachable through states already safe on the trusted cells
    safe, safe_turn = state_safety(trusted, kn.grid, lat, grown)
    safe_plan = score.plan(*shortest_paths(safe, safe_turn, lat, here), here)
    if safe_plan is None:
        # (a safe state with little to see is still driven to: back along the track is
        # often the way to where the robot can turn)
        return "no safe move" if plan is None else None
    return _drive(st, crawler, safe_plan, lat, trusted, kn, transducer, mapping, settings, fixed)


@dataclass(frozen=True)
class _Scorer:
    """Scores a round's reachable states and picks the plan (:func:`plan_next`)."""

    result: object
    n_looks: np.ndarray
    transducer: object
    kn: object
    lat: object
    st: object
    settings: ExploreSettings

    def plan(self, dist, pred, here):
        """The best plan over the states reachable in ``dist`` from state ``here``, or None."""
        lat, kn, res, tr = self.lat, self.kn, self.result, self.transducer
        cand = _candidates(dist, lat, self.settings)
        n = lat.n_nodes
        xy = lat.xy(cand % n)
        gains = state_gains(res.occupancy.probability, self.n_looks, kn.grid, xy,
                            np.asarray(lat.headings)[cand // n], tr.directions, res.half_beam, res.directivity,
                            kn.fp.half_length, res.max_range, max(2 * kn.grid.resolution, self.settings.candidate_spacing / 2))  # fmt: skip
        gains = gains * revisit_factor(xy, self.st.poses[:, :2], self.settings.revisit_length)
        return plan_next(dist, pred, gains, cand, lat, here, self.settings.step - 1e-9)


def _candidates(dist, lat, settings):
    """State numbers of the scored states: every reachable one, thinned to the nodes
    every ``candidate_spacing`` when there are more than :data:`MAX_CANDIDATES`."""
    reach = np.nonzero(np.isfinite(dist))[0]
    if len(reach) <= MAX_CANDIDATES:
        return reach
    every = max(1, int(round(settings.candidate_spacing / lat.spacing)))
    node = reach % lat.n_nodes
    i, j = node // lat.nj + lat.i0, node % lat.nj + lat.j0
    return reach[(i % every == 0) & (j % every == 0)]


def _leg(plan, settings, st, fixed):
    """The states of the plan this round drives: up to ``horizon`` (on a node), or cut
    exactly where the budget runs out. Returns (xy (m, 2), headings (m,), states (m,))."""
    heads = plan.headings if fixed is None else np.full(len(plan.headings), float(fixed))
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(plan.xy, axis=0).T))])
    left = settings.budget - st.length
    limit = min(settings.horizon, left)
    k = int(np.searchsorted(cum, limit + 1e-9, side="right")) - 1  # >= 0: cum[0] = 0 <= limit
    last = left <= settings.horizon and cum[-1] > left + 1e-9
    if k == 0 and not last:
        # at least one edge; on the last leg (limit = left) k = 0 means the first edge
        # alone is longer than the budget left, and it is cut below
        k = 1
    xy, hd, states = plan.xy[: k + 1], heads[: k + 1], plan.states[: k + 1]
    if last and k + 1 < len(plan.xy):
        # the last leg: drive on to exactly where the budget runs out
        t = (left - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
        end = plan.xy[k] + t * (plan.xy[k + 1] - plan.xy[k])
        xy, hd, states = np.vstack([xy, end]), np.r_[hd, heads[k + 1]], np.r_[states, -1]
    return xy, hd, states


def _drive(st: _State, crawler, plan, lat, trusted, kn, transducer, mapping, settings, fixed):
    """Drive the round's leg vertex by vertex, scanning every ``step``; stop before a
    pose (or a turn) whose grown footprint is not on trusted cells."""
    xy, hd, states = _leg(plan, settings, st, fixed)
    fp = kn.fp.grown(kn.margin)
    probe = ProbePhysics.from_header(crawler.header, transducer)
    length0 = st.length
    first_move = None
    for v in range(1, len(xy)):
        seg = float(np.hypot(*(xy[v] - xy[v - 1])))
        if first_move is None and seg > 0:
            first_move = v
        # a vertex where the plan turns in place takes the heading of the move that
        # leaves it; the robot's state changes only once the turn is verified
        want = float(hd[v] if seg == 0 else hd[v - 1])
        turns = abs(math.remainder(want - st.heading, math.pi)) > 1e-9
        if turns and not turn_is_safe(trusted, kn.grid, xy[v - 1], st.heading, want, fp):
            break
        poses, arc, next_s, s_end = sample_path(xy[v - 1 : v + 1], hd[v - 1 : v + 1], settings.step, st.next_s, st.length)
        # an edge of the lattice is driven whole or not at all, so the robot always
        # stands on a node between rounds; its end must be safe as well as its scans
        end = (xy[v][0], xy[v][1], want)
        if seg > 0 and not _verified(trusted, kn, fp, poses, end):
            # the move's footprint may reach into a direction the heading's cones leave
            # blind: turn 45 deg, scan, turn back, and look again (once per vertex)
            if not (_peek(st, crawler, lat, xy[v - 1], probe, mapping, trusted, kn, fp) and _verified(trusted, kn, fp, poses, end)):
                break
        if seg == 0 and turns and not _scanned_here(st, xy[v], want):
            # a turn in place turns the detection cones: the scan there certifies the
            # directions the last heading left blind (:mod:`gwmap.explore.safety`)
            poses, arc = np.array([[xy[v][0], xy[v][1], want]]), np.array([st.length])
        for pose, s in zip(poses, arc):
            _scan_one(st, crawler, pose, s, probe, mapping, trusted, kn)
        if seg > 0:
            st.track.append(end)
            trusted |= stood_on(kn.grid, [end], fp)
        st.heading = want
        st.path.append(tuple(xy[v]))
        st.length, st.next_s = s_end, next_s
        if states[v] >= 0:
            st.heading_index = int(states[v] // lat.n_nodes)
            node = int(states[v] % lat.n_nodes)
            st.node = (node // lat.nj + lat.i0, node % lat.nj + lat.j0)
    if st.length > length0 + 1e-12:
        st.blocked.clear()
        return None
    # the plan's first move could not be verified: do not plan it again until the
    # robot has moved on (turns alone are no progress)
    bad = int(plan.states[first_move if first_move is not None else 1])
    node = bad % lat.n_nodes
    st.blocked.add((node // lat.nj + lat.i0, node % lat.nj + lat.j0, bad // lat.n_nodes))
    if len(st.blocked) > settings.max_blocked:
        return "no safe move"
    return None


def _verified(trusted, kn, fp, poses, end) -> bool:
    """Whether every scan pose of a move and its end are safe."""
    return all(pose_is_safe(trusted, kn.grid, p, fp) for p in [*poses, end])


def _peek(st, crawler, lat, xy, probe, mapping, trusted, kn, fp) -> bool:
    """Turn 45 deg either way (the first whose sweep is safe), scan there and turn back
    (the same sweep); False where neither turn is safe or the lattice has one heading."""
    if len(lat.headings) != 8:
        return False
    for delta in (math.pi / 4, -math.pi / 4):
        h = st.heading + delta
        if _scanned_here(st, xy, h):
            continue
        if turn_is_safe(trusted, kn.grid, xy, st.heading, h, fp):
            _scan_one(st, crawler, (xy[0], xy[1], h), st.length, probe, mapping, trusted, kn)
            return True
    return False


def _scanned_here(st, xy, heading) -> bool:
    """Whether the robot has scanned at ``xy`` [m], the place of its last scan, under
    ``heading`` [rad] or its reverse (the same cones): a second scan would repeat it."""
    if st.site is None or not same_place(xy, st.site):
        return False
    here = same_place(st.poses[:, :2], st.site)
    d = np.remainder(st.poses[here, 2] - heading + math.pi / 2, math.pi) - math.pi / 2
    return bool(np.any(np.abs(d) < 1e-9))


def _scan_one(st, crawler, pose, s, probe, mapping, trusted, kn):
    """Scan at ``pose``, keep the frames, and add what they vouch for to ``trusted``
    (combined with the scans just before it at the same place)."""
    new = crawler.scan(np.asarray(pose, float)[None, :])
    st.parts.append(new)
    st.poses = np.vstack([st.poses, np.asarray(pose, float)[None, :]])
    st.arc = np.r_[st.arc, s]
    first = estimate_echoes(new, probe, mapping).echoes.first_ranges()
    xy = np.asarray(pose[:2], float)
    same = st.site is not None and same_place(xy, st.site)
    st.site_bound = add_pose(trusted, kn, pose, new.probe_angles, first, st.site_bound if same else None)
    st.site = xy


def explore(crawler, start, transducer, mapping, settings: ExploreSettings, fixed_heading=None) -> ExploreResult:
    """Explore from ``start`` until the budget is spent or nothing is left to learn.

    Parameters
    ----------
    crawler : Crawler  poses in, scans out (:mod:`gwmap.explore.forward`)
    start : Pose  the start pose (x [m], y [m], heading [rad])
    transducer : Transducer  the EMAT (footprint, directions)
    mapping : MappingConfig
    settings : ExploreSettings
    fixed_heading : float or None  the scenario's fixed heading [rad]; None: along the path

    Returns
    -------
    ExploreResult
    """
    if not settings.budget > 0:
        raise GwmapError(f"--budget-mm={settings.budget * 1e3:g} must be positive; give the path length to drive")
    first = np.array([[start.x, start.y, start.theta if fixed_heading is None else fixed_heading]])
    st = _State([crawler.scan(first)], first, np.zeros(1), [(start.x, start.y)], (0, 0), 0, 0.0, settings.step, float(first[0, 2]))
    reason = "budget"
    for _ in range(settings.max_rounds):
        reason = _round(st, crawler, start, transducer, mapping, settings, fixed_heading)
        if reason is not None:
            break
    if reason != "budget" or st.checkpoints[-1].length < st.length:
        scans = concat_scans(st.parts)
        if st.checkpoints[-1].n_frames != scans.n_frames:
            coarse = replace(mapping, resolution=max(mapping.resolution, settings.plan_resolution))
            st.checkpoints.append(Checkpoint(st.length, scans.n_frames, map_scans(scans, None, mapping=coarse, transducer=transducer)))
    return ExploreResult(st.poses, st.arc, np.asarray(st.path, float), st.length, concat_scans(st.parts), tuple(st.checkpoints), reason)
