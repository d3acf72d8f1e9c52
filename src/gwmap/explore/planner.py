"""Where to look next: safe states on a lattice, their expected information, the path.

The robot moves on a square lattice of ``robot.step_mm`` spacing laid at its start
pose, along the start heading: eight moves (the axes and the diagonals). With the
``along_path`` heading rule the heading is the direction of the move, so a state
is (node, one of 8 headings) and the robot may also turn in place by 45 deg; with
a fixed heading there is one heading and every move keeps it. The wave axes are
then always the start heading plus multiples of 45 deg plus the EMAT directions:
a finite set, whose direct-wave references the forward model shoots once.

**What it optimises.** The expected information about the map per metre driven:
for every reachable safe state, the map entropy (bits, H(p) of each cell's
occupancy) that its scan would look at, summed along rays inside the main lobe of
each beam side (weighted by the directivity D, from the footprint's end to the
window's range, stopped behind the first cell the map believes occupied), each
cell's share discounted by how often it was already inside a beam
(``exp(-looks / NOVELTY_LOOKS)``: what stays uncertain after several looks is not
what a new look resolves), with the central ray counting double on cells that
lean occupied (a suspected wall seen at normal incidence is the echo that
confirms it), times :func:`revisit_factor` (a scan where one was taken repeats
it). The state with the largest ``gain / (distance + D0)`` wins; the path to it is
the shortest in driven length through the states the loop lets it plan through
(:func:`scipy.sparse.csgraph.dijkstra`; the loop passes those clear of mapped
walls, and verifies every pose as it is reached), turns in place and driving on
in reverse costing a token length.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from ..mapping.sensor_model import SENSOR_MODELS, free_evidence, pack_evidence
from .safety import TURN_STEP, bar_kernel, safe_cells

__all__ = ["Lattice", "Plan", "lattice_for", "state_safety", "shortest_paths", "looks", "state_gains", "plan_next",
           "revisit_factor", "NOVELTY_LOOKS", "D0"]  # fmt: skip

#: looks after which a cell's remaining entropy counts 1/e
NOVELTY_LOOKS = 10.0
#: distance [m] added to every state's path length in the score (a nearby state
#: with little to see does not win by its short path alone)
D0 = 0.1
#: the 8 moves (i, j) on the lattice, in heading order (k * 45 deg)
MOVES = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)])
_TURN_COST = 1e-3  # [m] a token length, so equal paths prefer fewer turns
_RAYS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # ray offsets in units of the half beam
_OCCUPIED_P = 0.65


@dataclass(frozen=True)
class Lattice:
    """The planner's lattice: node (i, j) sits at ``origin + spacing (i u + j v)``.

    Attributes
    ----------
    origin : (2,) float  the start position [m]
    angle : float  the start heading [rad]; u = (cos, sin), v = u turned 90 deg
    spacing : float  [m]
    i0, j0 : int  lowest indices; ni, nj : int  counts
    headings : tuple of float  absolute headings [rad] of the states (8 or 1)
    """

    origin: tuple
    angle: float
    spacing: float
    i0: int
    j0: int
    ni: int
    nj: int
    headings: tuple

    @property
    def n_nodes(self) -> int:
        return self.ni * self.nj

    def xy(self, nodes) -> np.ndarray:
        """(n, 2) positions [m] of node numbers ``nodes``."""
        nodes = np.asarray(nodes, dtype=np.int64)
        i, j = nodes // self.nj + self.i0, nodes % self.nj + self.j0
        u = np.array([math.cos(self.angle), math.sin(self.angle)])
        v = np.array([-u[1], u[0]])
        return np.asarray(self.origin)[None, :] + self.spacing * (i[:, None] * u[None, :] + j[:, None] * v[None, :])

    def node(self, i, j) -> int:
        return (int(i) - self.i0) * self.nj + (int(j) - self.j0)

    def move_heading(self, m) -> int:
        """State heading index of move ``m`` (the move itself, or the fixed heading)."""
        return int(m) if len(self.headings) == 8 else 0


def lattice_for(grid, origin, angle, spacing, fixed_heading=None) -> Lattice:
    """The lattice at ``origin`` [m] along ``angle`` [rad] that covers ``grid``'s box."""
    x0, x1, y0, y1 = grid.extent
    corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) - np.asarray(origin)[None, :]
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    pu, pv = corners @ u / spacing, corners @ v / spacing
    i0, i1 = int(math.floor(pu.min())), int(math.ceil(pu.max()))
    j0, j1 = int(math.floor(pv.min())), int(math.ceil(pv.max()))
    heads = (float(fixed_heading),) if fixed_heading is not None else tuple(angle + k * math.pi / 4 for k in range(8))
    return Lattice(tuple(map(float, origin)), float(angle), float(spacing), i0, j0, i1 - i0 + 1, j1 - j0 + 1, heads)


def _sample_nodes(mask, grid, lat: Lattice):
    """(n_nodes,) values of the cell mask at the lattice nodes (False off the grid)."""
    xy = lat.xy(np.arange(lat.n_nodes))
    ix = np.floor((xy[:, 0] - grid.origin[0]) / grid.resolution).astype(np.int64)
    iy = np.floor((xy[:, 1] - grid.origin[1]) / grid.resolution).astype(np.int64)
    ok = (ix >= 0) & (ix < grid.shape[1]) & (iy >= 0) & (iy < grid.shape[0])
    out = np.zeros(lat.n_nodes, bool)
    out[ok] = mask[iy[ok], ix[ok]]
    return out


def state_safety(trusted, grid, lat: Lattice, fp):
    """Safe states and safe turns.

    Parameters
    ----------
    trusted : (ny, nx) bool  cells the robot may cover (:func:`~gwmap.explore.safety.trusted_cells`)
    grid : GridSpec
    lat : Lattice
    fp : Footprint  already grown by the margin

    Returns
    -------
    safe : (n_headings, n_nodes) bool ; turn : (n_headings, n_nodes) bool, turning
        from heading k to k + 1 (mod 8) in place is safe (all False with one heading)
    """
    nh = len(lat.headings)
    safe = np.stack([_sample_nodes(safe_cells(trusted, bar_kernel(fp, [h], grid.resolution)), grid, lat) for h in lat.headings])
    turn = np.zeros_like(safe)
    if nh == 8:
        for k, h in enumerate(lat.headings):
            sweep = h + np.arange(0.0, math.pi / 4 + 1e-9, TURN_STEP)
            turn[k] = _sample_nodes(safe_cells(trusted, bar_kernel(fp, sweep, grid.resolution)), grid, lat)
    return safe, turn


def _move_edges(safe, lat: Lattice):
    """Source states, target states and lengths [m] of the safe moves."""
    n = lat.n_nodes
    ii, jj = np.divmod(np.arange(n), lat.nj)
    src, dst, cost = [], [], []
    for m, (di, dj) in enumerate(MOVES):
        k = lat.move_heading(m)
        ti, tj = ii + di, jj + dj
        ok = (ti >= 0) & (ti < lat.ni) & (tj >= 0) & (tj < lat.nj)
        a = np.nonzero(ok)[0]
        b = ti[a] * lat.nj + tj[a]
        keep = safe[k, a] & safe[k, b]
        src.append(k * n + a[keep])
        dst.append(k * n + b[keep])
        cost.append(np.full(int(keep.sum()), lat.spacing * math.hypot(di, dj)))
    return src, dst, cost


def shortest_paths(safe, turn, lat: Lattice, start_state: int):
    """Driven length [m] to every state from ``start_state``, and the predecessors
    (:func:`scipy.sparse.csgraph.dijkstra`); unreachable states are inf."""
    n, nh = lat.n_nodes, len(lat.headings)
    safe = safe.copy()
    safe.flat[start_state] = True  # where the robot stands now is where it stands
    src, dst, cost = _move_edges(safe, lat)
    if nh == 8:
        for k in range(8):
            # a 45 deg turn sweeps the bars; heading + 180 deg is the same footprint
            # (the bars are symmetric): the crawler drives on in reverse
            for k2, ok in (((k + 1) % 8, turn[k]), ((k + 4) % 8, np.ones(n, bool))):
                a = np.nonzero(ok & safe[k] & safe[k2])[0]
                for s, t in ((k * n + a, k2 * n + a), (k2 * n + a, k * n + a)):
                    src.append(s)
                    dst.append(t)
                    cost.append(np.full(len(a), _TURN_COST))
    s, t, c = np.concatenate(src), np.concatenate(dst), np.concatenate(cost)
    graph = csr_matrix((c, (s, t)), shape=(nh * n, nh * n))
    dist, pred = dijkstra(graph, directed=True, indices=int(start_state), return_predecessors=True)
    return dist, pred


def looks(result, scans, config) -> np.ndarray:
    """(ny, nx) float: how many beam looks (weighted by D) each cell has had, out to
    each side's first echo or, without one, the window's range."""
    rng, count, _ = pack_evidence(result.estimates, SENSOR_MODELS["paper"](), scans.n_frames, 1)
    wide = replace(config, free_directivity=config.min_directivity)  # the whole main lobe, as the gain's rays
    acc = free_evidence(result.occupancy.grid, scans.probe_positions, scans.probe_angles, rng, count, result.directivity,
                        wide, result.half_beam, result.max_range, 1, True)  # fmt: skip
    return acc[0] / math.log(config.p_free / (1 - config.p_free))


def _cell_values(field, grid, xy, outside):
    ix = np.floor((xy[..., 0] - grid.origin[0]) / grid.resolution).astype(np.int64)
    iy = np.floor((xy[..., 1] - grid.origin[1]) / grid.resolution).astype(np.int64)
    ok = (ix >= 0) & (ix < grid.shape[1]) & (iy >= 0) & (iy < grid.shape[0])
    out = np.full(xy.shape[:-1], outside, dtype=float)
    out[ok] = field[iy[ok], ix[ok]]
    return out


def state_gains(prob, n_looks, grid, centres, headings, directions, half_beam, directivity, r_min, r_max, dr):
    """Expected information [bits] of a scan at each state (module notes).

    Parameters
    ----------
    prob : (ny, nx) float  occupancy probability; n_looks : (ny, nx) float
    grid : GridSpec
    centres : (s, 2) float  EMAT centres [m]; headings : (s,) float  [rad]
    directions : sequence of float  EMAT directions [rad]
    half_beam : float  [rad]; directivity : callable D(a)
    r_min, r_max, dr : float  ray start, end and sample step [m]

    Returns
    -------
    (s,) float
    """
    p = np.clip(prob, 1e-9, 1 - 1e-9)
    ent = -(p * np.log2(p) + (1 - p) * np.log2(1 - p)) * np.exp(-n_looks / NOVELTY_LOOKS)
    r = np.arange(r_min, r_max + 1e-12, dr)
    offs = np.array(_RAYS) * half_beam
    wd = np.asarray(directivity(np.abs(offs)), float)
    axes = np.concatenate([np.asarray(directions, float), np.asarray(directions, float) + math.pi])
    total = np.zeros(len(centres))
    for a in axes:
        for o, w in zip(offs, wd):
            phi = np.asarray(headings, float) + a + o
            d = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
            xy = np.asarray(centres)[:, None, :] + r[None, :, None] * d[:, None, :]
            h = _cell_values(ent, grid, xy, 1.0)
            pc = _cell_values(prob, grid, xy, 0.5)
            # what lies behind a (suspected) wall is hidden: visibility falls from 1 at
            # p = 0.5 to 0 at the occupied threshold, cell by cell along the ray
            block = np.clip((pc - 0.5) / (_OCCUPIED_P - 0.5), 0.0, 1.0)
            vis = np.cumprod(np.concatenate([np.ones((len(pc), 1)), 1.0 - block[:, :-1]], axis=1), axis=1)
            if o == 0.0:
                h = h * np.where(pc >= 0.5, 2.0, 1.0)
            total += w * (vis * h).sum(axis=1) * dr
    return total


def revisit_factor(centres, visited, length):
    """(s,) ``1 - exp(-(d / length)^2)``, d the distance [m] from each centre (s, 2) to
    the nearest visited position (v, 2): a second scan where one was taken repeats it."""
    d, _ = cKDTree(np.asarray(visited, float)).query(np.asarray(centres, float))
    return 1.0 - np.exp(-((d / length) ** 2))


@dataclass(frozen=True)
class Plan:
    """The chosen move: the states from the current one to the target.

    Attributes
    ----------
    states : (m,) int64  state numbers (heading k * n_nodes + node), current first
    xy : (m, 2) float  their positions [m]; headings : (m,) float [rad]
    gain : float  expected information of the target [bits]; length : float [m]
    """

    states: np.ndarray
    xy: np.ndarray
    headings: np.ndarray
    gain: float
    length: float


def _walk_back(pred, target, start):
    out = [int(target)]
    while out[-1] != start:
        nxt = int(pred[out[-1]])
        if nxt < 0:
            break
        out.append(nxt)
    return np.array(out[::-1], dtype=np.int64)


def plan_next(dist, pred, gains, candidates, lat: Lattice, start_state: int, min_length: float):
    """The best state by ``gain / (length + D0)`` among ``candidates`` (state numbers,
    with ``gains``) at least ``min_length`` [m] away, and the path to it; None when no
    candidate is reachable."""
    d = dist[candidates]
    ok = np.isfinite(d) & (d >= min_length)
    if not ok.any():
        return None
    score = np.where(ok, gains / (np.where(ok, d, 0.0) + D0), -np.inf)
    best = int(np.argmax(score))
    states = _walk_back(pred, candidates[best], start_state)
    n = lat.n_nodes
    heads = np.asarray(lat.headings)[states // n]
    return Plan(states, lat.xy(states % n), heads, float(gains[best]), float(d[best]))
