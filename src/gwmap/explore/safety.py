"""Where the crawler may stand: the footprint, the cells it trusts, safe poses.

A crawler that drives off an edge or into a hole is lost, so a pose is safe only
when its whole footprint, grown by a margin, lies on cells the robot has reason
to believe are plate. The footprint is what the scenario's validation checks
(:func:`gwmap.scenario._check_footprints`): at every EMAT direction the rows and
both receivers, ``max(N p / 2, s) + 0.5 mm`` each way along the wave axis and
half the aperture across it.

What the robot knows (it never sees the true plate):

* **Where it has stood.** Every footprint it has occupied (grown by the margin,
  which it checked before driving there) is plate. At the start it knows a disc
  of the footprint's radius plus the margin: the operator put it down on the
  plate, clear of edges and holes at every direction (the scenario's validation
  checks the footprint at the first pose; the suite keeps that disc clear).
* **A straight-wall certificate per scanned pose.** A straight wall whose normal
  psi points into a side's detection cone (D >= :data:`DETECT_D`) and whose foot
  is nearer than that side's first echo would have echoed first: no such wall is
  nearer than the echo less the arc half-width (a side without any echo vouches
  for ``reach``). A wall nearer than the footprint's support in direction psi
  would cut the footprint the robot stands on. Ahead without an echo the robot
  assumes no wall nearer than ``blind`` (one footprint, the margin and two
  steps): it creeps into the unknown a step at a time. Between the cones (three
  directions 45 deg apart leave the two diagonals 135 deg from the heading
  blind) a pose vouches for nothing beyond its footprint: a wall whose normal
  lies there never echoes to that heading, so a robot that renewed a blind
  assumption at every step drove into it (a test-split plate, 34 poses off the
  edge). Only the start pose (the operator's disc) assumes ``blind`` there. Scans
  at one place under headings 45 deg apart cover each other's gaps: their bounds
  combine (a wall must agree with every one), so the robot scans after every turn
  in place, and where a move cannot be verified it first turns 45 deg, scans and
  turns back (a peek, :mod:`gwmap.explore.loop`).
  A cell at distance r and bearing b is certified when every wall through it
  (normal psi, passing at r cos(psi - b)) is excluded.
* **Walls.** Cells within the margin of a cell the map believes occupied
  (p > :data:`WALL_P`) are not trusted, except on the robot's own track: a
  footprint it stood on holds no wall (a wall cell there is a phantom and is
  dropped), and the footprint with its margin stays trusted, so the robot can
  always go back the way it came.

Trusted = (certified, or the start disc, and not near a wall) or stood on. A pose is safe when its
footprint plus margin covers trusted cells only; a turn in place is safe when
every intermediate heading (5 deg apart) is.

Known limit: a convex corner of a hole (or a re-entrant corner of the outline)
seen from inside its normal cone returns no specular echo at all, only its
diffracted one (the explore forward model traces it,
:class:`gwmap.explore.forward.SimulatedCrawler`), which is weak and not always
found by the ranger, so a straight-wall certificate cannot exclude the corner;
the creeping rule and the margin bound the risk, they do not remove it (a turned
square hole's corner approached head-on, test seed 2002: 7 poses).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.signal import fftconvolve


__all__ = ["Footprint", "Knowledge", "footprint_of", "bar_kernel", "stood_on", "start_disc", "certified_free",
           "knowledge_of", "near_walls", "trusted_cells", "add_pose", "safe_cells", "pose_is_safe", "turn_is_safe",
           "detection_half_angle", "same_place", "SAME_PLACE", "TURN_STEP", "DETECT_D"]  # fmt: skip

#: heading step [rad] at which a turn in place is checked
TURN_STEP = math.radians(5.0)
#: occupancy above which a map cell counts as a wall for safety (nav2's occupied_thresh,
#: the edge measures' threshold: one look's arc, which spans the whole beam, stays below it)
WALL_P = 0.65


@dataclass(frozen=True)
class Footprint:
    """The EMAT's footprint: one bar per direction.

    Attributes
    ----------
    half_length : float  half-length along the wave axis [m]
    half_width : float  half-width across it [m]
    directions : tuple of float  wave-axis angles relative to the heading [rad]
    """

    half_length: float
    half_width: float
    directions: tuple

    def grown(self, margin: float) -> "Footprint":
        """The footprint grown by ``margin`` [m] on every side."""
        return replace(self, half_length=self.half_length + margin, half_width=self.half_width + margin)

    @property
    def clear_radius(self) -> float:
        """Radius [m] within which every straight line crosses a bar.

        A straight wall passing closer than this to the EMAT centre would cut the
        footprint, so where the robot has stood, the disc of this radius holds no
        straight wall: the least, over the wall's normal direction psi, of the
        footprint's support ``max over bars of (L |cos(a - psi)| + W |sin(a - psi)|)``
        (bars at a, half-length L, half-width W), sampled every 0.5 deg.
        """
        psi = np.radians(np.arange(0.0, 180.0, 0.5))
        a = np.asarray(self.directions, float)[:, None] - psi[None, :]
        support = self.half_length * np.abs(np.cos(a)) + self.half_width * np.abs(np.sin(a))
        return float(support.max(axis=0).min())

    @property
    def radius(self) -> float:
        """Radius [m] of the circle about the EMAT centre that holds every bar."""
        return math.hypot(self.half_length, self.half_width)


def footprint_of(transducer) -> Footprint:
    """The scenario validation's footprint of a :class:`~gwmap.scenario.Transducer`."""
    emat = transducer.emat
    return Footprint(max(emat.length / 2, emat.receiver_offset) + 0.5e-3, emat.aperture / 2, tuple(transducer.directions))


def bar_kernel(fp: Footprint, headings, resolution: float) -> np.ndarray:
    """Boolean (2 m + 1, 2 m + 1) kernel of the footprint's bars at every heading.

    Parameters
    ----------
    fp : Footprint
    headings : sequence of float  headings [rad]; the kernel is the union over them
    resolution : float  cell size [m]

    A cell belongs when any point of it may touch a bar: each bar is tested grown
    by half a cell diagonal, so the kernel covers the continuous footprint.
    """
    m = int(math.ceil(fp.radius / resolution)) + 1
    c = np.arange(-m, m + 1) * resolution
    xx, yy = np.meshgrid(c, c)
    grow = resolution * math.sqrt(0.5)
    out = np.zeros(xx.shape, bool)
    for h in np.atleast_1d(headings):
        for d in fp.directions:
            a = float(h) + float(d)
            along = np.abs(xx * math.cos(a) + yy * math.sin(a))
            across = np.abs(-xx * math.sin(a) + yy * math.cos(a))
            out |= (along <= fp.half_length + grow) & (across <= fp.half_width + grow)
    return out


def _cell_of(grid, xy):
    """(iy, ix) of the cells holding points ``xy`` (n, 2) [m] (may lie outside)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    ix = np.floor((xy[:, 0] - grid.origin[0]) / grid.resolution).astype(np.int64)
    iy = np.floor((xy[:, 1] - grid.origin[1]) / grid.resolution).astype(np.int64)
    return iy, ix


def start_disc(grid, centre, radius) -> np.ndarray:
    """(ny, nx) bool: cells whose centre lies within ``radius`` [m] of ``centre`` (2,) [m]."""
    xs = grid.x_centres() - centre[0]
    ys = grid.y_centres() - centre[1]
    return np.hypot(xs[None, :], ys[:, None]) <= radius


def stood_on(grid, poses, fp: Footprint) -> np.ndarray:
    """(ny, nx) bool: cells under the footprint of any of ``poses`` (n, 3) [m, m, rad]."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    out = np.zeros(grid.shape, bool)
    shrink = fp
    cache = {}
    for x, y, th in poses:
        key = round(float(th), 9)
        if key not in cache:
            k = bar_kernel(shrink, [th], grid.resolution)
            cache[key] = np.argwhere(k) - k.shape[0] // 2
        off = cache[key]
        iy, ix = _cell_of(grid, [[x, y]])
        yy, xx = off[:, 0] + iy[0], off[:, 1] + ix[0]
        ok = (yy >= 0) & (yy < grid.shape[0]) & (xx >= 0) & (xx < grid.shape[1])
        out[yy[ok], xx[ok]] = True
    return out


_PSI = np.radians(np.arange(0.0, 360.0, 1.0))  # wall-normal directions sampled for the certificate


def _support(fp: Footprint, heading: float) -> np.ndarray:
    """(360,) distance [m] below which a straight line of normal psi cuts the footprint."""
    a = heading + np.asarray(fp.directions, float)[:, None] - _PSI[None, :]
    return (fp.half_length * np.abs(np.cos(a)) + fp.half_width * np.abs(np.sin(a))).max(axis=0)


def _pose_bound(fp, heading, angles, first, cone, tau, reach, blind, gap=0.0):
    """(360,) the closest a straight wall of normal psi can be to the EMAT centre at one
    pose.

    Inside a side's detection cone (``cone`` about its axis) a nearer wall facing
    the EMAT would have echoed first: the bound is the first echo less ``tau``
    (``reach`` without one, ``blind`` on the side ahead). Between the cones (with three
    directions 45 deg apart, the two diagonals 135 deg from the heading) no beam
    looks: there the bound is ``gap`` [m] (0 but at the start pose, see the module
    notes). Never less than the footprint's support (the robot stands there).
    """
    bound = np.full(_PSI.shape, np.inf)
    for ang, (r_minus, r_plus) in zip(angles, first):
        for axis, r in ((ang + np.pi, r_minus), (ang, r_plus)):
            off = np.abs(np.mod(_PSI - axis + np.pi, 2 * np.pi) - np.pi)
            # without an echo the side ahead vouches no further than the blind directions:
            # the robot creeps into the unknown a step at a time, never by a look's reach
            ahead = abs(math.remainder(axis - heading, 2 * math.pi)) < 1e-6
            side = (blind if ahead else reach) if not np.isfinite(r) else max(float(r) - tau, 0.0)
            inside = off <= cone
            bound[inside] = np.where(np.isinf(bound[inside]), side, np.minimum(bound[inside], side))
    bound = np.where(np.isfinite(bound), bound, gap)
    return np.maximum(bound, _support(fp, heading))


def _star_radius(bound):
    """(360,) rho(b): cells at bearing b closer than rho hold no straight wall: a wall
    through (r, b) with normal psi passes at r cos(psi - b) from the centre, so
    rho(b) = min over |psi - b| < 90 deg of bound(psi) / cos(psi - b)."""
    d = np.radians(np.arange(-89.0, 90.0, 1.0))
    idx = (np.arange(360)[:, None] + np.arange(-89, 90)[None, :]) % 360
    return (bound[idx] / np.cos(d)[None, :]).min(axis=1)


#: [m] two scans this close are at one place (a lattice node and a pose sampled on
#: the way to it differ by float round-off)
SAME_PLACE = 1e-9


def same_place(a, b):
    """Whether positions ``a`` and ``b`` [m] are one place (:data:`SAME_PLACE`).

    Parameters
    ----------
    a, b : (..., 2) array_like of float  positions, broadcast against each other [m]

    Returns
    -------
    bool, or (...,) ndarray of bool for stacks of positions
    """
    out = np.all(np.abs(np.asarray(a, float) - np.asarray(b, float)) < SAME_PLACE, axis=-1)
    return bool(out) if out.ndim == 0 else out


def certified_free(grid, scans, first, fp: Footprint, cone, tau, reach, blind) -> np.ndarray:
    """(ny, nx) bool: cells that no straight wall can cross, by the scans of some pose.

    Parameters
    ----------
    grid : GridSpec
    scans : ScanSet  every frame so far (frames of one pose are consecutive)
    first : (n_frames, 2) float  first echo range [m] per frame, [minus, plus] (NaN: none)
    fp : Footprint  the footprint (not grown)
    cone : float  detection half-angle [rad] about each axis; tau : float  arc half-width [m]
    reach : float  how far [m] a side without an echo vouches for (the side ahead: not at all)
    blind : float  how far [m] the side ahead without an echo is trusted, and the
        blind directions between the cones from the start pose (the first frames)
    """
    out = np.zeros(grid.shape, bool)
    pos = np.asarray(scans.probe_positions)
    poses = np.asarray(scans.poses)
    new_pose = np.r_[True, np.any(np.diff(poses, axis=0) != 0, axis=1)]
    starts = np.nonzero(new_pose)[0]
    ends = np.r_[starts[1:], len(pos)]
    site, bound = None, None
    for a, b in zip(starts, ends):
        gap = blind if a == 0 else 0.0
        here = _pose_bound(fp, float(poses[a, 2]), scans.probe_angles[a:b], first[a:b], cone, tau, reach, blind, gap)
        # scans at one place under other headings exclude walls together (a wall must
        # be consistent with all of them): their bounds combine before the star
        same = site is not None and same_place(poses[a, :2], site)
        bound = np.maximum(bound, here) if same else here
        site = poses[a, :2]
        _rasterise_star(out, grid, pos[a], _star_radius(bound))
    return out


def _rasterise_star(out, grid, centre, rho):
    """Mark the cells of ``out`` closer to ``centre`` [m] than rho at their bearing."""
    m = int(float(rho.max()) / grid.resolution) + 1
    iy, ix = _cell_of(grid, [centre])
    y0, y1 = max(0, int(iy[0]) - m), min(grid.shape[0], int(iy[0]) + m + 1)
    x0, x1 = max(0, int(ix[0]) - m), min(grid.shape[1], int(ix[0]) + m + 1)
    if y0 >= y1 or x0 >= x1:
        return
    xs = grid.origin[0] + (np.arange(x0, x1) + 0.5) * grid.resolution - centre[0]
    ys = grid.origin[1] + (np.arange(y0, y1) + 0.5) * grid.resolution - centre[1]
    dx, dy = np.meshgrid(xs, ys)
    b = np.mod(np.round(np.degrees(np.arctan2(dy, dx))).astype(np.int64), 360)
    # cell centres: the footprint kernel is already grown by half a cell diagonal
    out[y0:y1, x0:x1] |= np.hypot(dx, dy) < rho[b]


#: relative directivity down to which a near wall at normal incidence still echoes
#: (the PPM pattern of the README's EMAT falls to 0.3 at 35 deg off the axis)
DETECT_D = 0.3
#: share of the window's range that a side without any echo (not the side ahead)
#: vouches for
NO_ECHO_REACH = 0.0


def detection_half_angle(directivity) -> float:
    """Half-angle [rad] of the cone where D >= :data:`DETECT_D`."""
    a = np.radians(np.arange(0.0, 90.0, 0.25))
    d = np.asarray(directivity(a), float)
    return float(a[np.argmax(d < DETECT_D)]) if (d < DETECT_D).any() else math.pi / 2


def near_walls(result, margin: float, stood=None) -> np.ndarray:
    """(ny, nx) bool: cells within ``margin`` [m] (and a cell) of a cell the map leans
    occupied on (p > :data:`WALL_P`).

    ``stood`` : (ny, nx) bool or None, cells under footprints the robot has stood on
    (not grown). A wall there is impossible (the robot stood on plate), so such cells
    are no walls: a multiple's phantom arc across the robot's own track would
    otherwise strand it where it stands.
    """
    grid = result.occupancy.grid
    wall = result.occupancy.probability > WALL_P
    if stood is not None:
        wall &= ~stood
    if not wall.any():
        return wall
    return distance_transform_edt(~wall) * grid.resolution <= margin + grid.resolution


@dataclass(frozen=True)
class Knowledge:
    """What the safety check of one round knows besides the trusted cells.

    Attributes
    ----------
    grid : GridSpec ; fp : Footprint (not grown) ; margin : float [m]
    cone, tau : float  detection half-angle [rad], arc half-width [m]
    reach, blind : float  how far a side without echo vouches [m], how far the blind
        directions between the cones are trusted [m]
    walls : (ny, nx) bool  cells near a mapped wall (:func:`near_walls`)
    """

    grid: object
    fp: Footprint
    margin: float
    cone: float
    tau: float
    reach: float
    blind: float
    walls: np.ndarray = field(repr=False)


def knowledge_of(result, config, fp: Footprint, margin: float, step: float, poses=None) -> Knowledge:
    """The round's :class:`Knowledge` from its map result; ``poses`` (n, 3) [m, m, rad],
    the poses stood on so far (their footprints hold no wall, :func:`near_walls`)."""
    blind = fp.radius + margin + 2 * step  # the next step's footprint, with room for the cells' rounding
    reach = max(blind, NO_ECHO_REACH * result.max_range)
    grid = result.occupancy.grid
    stood = None if poses is None else stood_on(grid, poses, fp)
    return Knowledge(grid, fp, margin, detection_half_angle(result.directivity), config.arc / 2, reach,
                     blind, near_walls(result, margin, stood))  # fmt: skip


def trusted_cells(result, scans, poses, kn: Knowledge) -> np.ndarray:
    """(ny, nx) bool: the cells the robot may cover (module notes)."""
    grid = kn.grid
    free = certified_free(grid, scans, result.echoes.first_ranges(), kn.fp, kn.cone, kn.tau, kn.reach, kn.blind)
    free |= start_disc(grid, np.asarray(poses)[0, :2], kn.fp.radius + kn.margin)
    # the robot's own track (each footprint with the margin it was verified with) stays
    # trusted when a wall is mapped near it later: a pose it stood on is as safe as it
    # was, and the way it came is the way out of a dead end
    return (free & ~kn.walls) | stood_on(grid, poses, kn.fp.grown(kn.margin))


def add_pose(trusted, kn: Knowledge, pose, angles, first, bound_with=None) -> np.ndarray:
    """Add in place what one newly scanned pose vouches for: its footprint and its star.

    Parameters
    ----------
    trusted : (ny, nx) bool  updated in place
    kn : Knowledge
    pose : (3,) float  x [m], y [m], heading [rad]
    angles : (d,) float  its frames' wave-axis angles [rad]; first : (d, 2) float  their first echoes [m]
    bound_with : (360,) float or None  the bound of earlier scans at the same place
        (another heading), combined with this one's (:func:`certified_free`)

    Returns
    -------
    (360,) float  the (combined) bound at this place
    """
    bound = _pose_bound(kn.fp, float(pose[2]), angles, first, kn.cone, kn.tau, kn.reach, kn.blind)
    if bound_with is not None:
        bound = np.maximum(bound, bound_with)
    add = np.zeros(kn.grid.shape, bool)
    _rasterise_star(add, kn.grid, np.asarray(pose[:2], float), _star_radius(bound))
    trusted |= (add & ~kn.walls) | stood_on(kn.grid, [pose], kn.fp.grown(kn.margin))
    return bound


def safe_cells(trusted: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """(ny, nx) bool: cells where ``kernel`` centred on the cell covers trusted cells only
    (outside the grid counts as untrusted)."""
    m = kernel.shape[0] // 2
    bad = np.pad(~trusted, m, constant_values=True).astype(np.float32)
    hits = fftconvolve(bad, kernel[::-1, ::-1].astype(np.float32), mode="valid")
    return hits < 0.5


def pose_is_safe(trusted: np.ndarray, grid, pose, fp: Footprint) -> bool:
    """Whether the footprint ``fp`` (already grown by the margin) at ``pose`` (x, y,
    heading) covers trusted cells of ``grid`` only."""
    k = bar_kernel(fp, [pose[2]], grid.resolution)
    m = k.shape[0] // 2
    iy, ix = _cell_of(grid, [pose[:2]])
    y0, x0 = int(iy[0]) - m, int(ix[0]) - m
    if y0 < 0 or x0 < 0 or y0 + k.shape[0] > grid.shape[0] or x0 + k.shape[1] > grid.shape[1]:
        return False
    return bool(trusted[y0 : y0 + k.shape[0], x0 : x0 + k.shape[1]][k].all())


def turn_is_safe(trusted: np.ndarray, grid, xy, h0: float, h1: float, fp: Footprint) -> bool:
    """Whether turning in place at ``xy`` [m] from heading ``h0`` to ``h1`` [rad] keeps the
    grown footprint ``fp`` on trusted cells, every :data:`TURN_STEP`.

    The bars are symmetric about the EMAT centre, so heading h + 180 deg is the same
    footprint as h (the crawler drives on in reverse): only the turn modulo 180 deg
    is swept, the short way."""
    d = math.remainder(h1 - h0, math.pi)
    n = max(1, int(math.ceil(abs(d) / TURN_STEP)))
    return all(pose_is_safe(trusted, grid, (xy[0], xy[1], h0 + d * i / n), fp) for i in range(n + 1))
