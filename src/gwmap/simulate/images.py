"""Image-source geometry of the ray model: walls, image sources and specular visibility.

The plate (outline, holes, and wall-loss regions below the mode's cutoff) is
reduced to straight :class:`Walls` with the propagating domain on their left.
:func:`image_sources` mirrors a point source across them order by order
(Allen & Berkley 1979; Borish 1984), and :func:`specular_paths` keeps the
images whose unfolded path from a receiver hits every mirror segment and
crosses no wall. The physics and its limits are described in
:mod:`gwmap.simulate.rays`. All lengths in metres.
"""

from dataclasses import dataclass
import math

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from ..errors import SimulationError
from ..physics import cutoff_thickness

__all__ = ["Walls", "ImageLevel", "propagating_domain", "plate_walls", "image_sources", "crossings",
           "unit_rows", "specular_paths", "EPS_LEN"]  # fmt: skip

#: [m] geometric tolerance: heights above a wall and distances below it count as zero
EPS_LEN = 1e-9
_EPS_PAR = 1e-9  # tolerance on segment parameters: a point at a wall end is on the wall
# candidate images per order and frame before we refuse: the count grows geometrically
# with the order, and finely faceted outlines would exhaust the memory
_MAX_IMAGES = 200_000


def propagating_domain(plate, mode, frequency, shear_velocity):
    """The plate minus its wall-loss regions below cutoff at ``frequency``.

    Parameters
    ----------
    plate : Plate
    mode : SH mode or its name, e.g. ``"SH1"``
    frequency : float  [Hz]
    shear_velocity : float  [m/s]

    Returns
    -------
    shapely Polygon or MultiPolygon  [m]
    """
    d_c = cutoff_thickness(mode, frequency, shear_velocity)
    blocked = Polygon()
    for region in plate.wall_loss:
        poly = Polygon(np.asarray(region.polygon, dtype=float))
        blocked = blocked.union(poly) if region.thickness <= d_c else blocked.difference(poly)
    return plate.polygon.difference(blocked) if not blocked.is_empty else plate.polygon


@dataclass(frozen=True)
class Walls:
    """Straight reflecting segments with the propagating domain on their left.

    Attributes
    ----------
    a, b : (n, 2) float64  start and end points [m]
    normal : (n, 2) float64  unit normal into the domain
    offset : (n,) float64  ``normal . a``; the domain side is ``normal . x > offset``
    vertices : (v, 2) float64  reflex vertices (field angle > pi) [m]
    vertex_angle : (v,) float64  field angle alpha there [rad]
    vertex_face : (v,) float64  direction of the wedge's 0-face (the outgoing wall) [rad]
    vertex_walls : (v, 2) int64  incoming and outgoing wall of each reflex vertex
    """

    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    vertices: np.ndarray
    vertex_angle: np.ndarray
    vertex_face: np.ndarray
    vertex_walls: np.ndarray

    def __len__(self):
        return len(self.a)

    @classmethod
    def from_geometry(cls, geom) -> "Walls":
        """Walls of a shapely Polygon or MultiPolygon (collinear vertices merged)."""
        a, b, verts, vang, vface, vwalls = [], [], [], [], [], []
        for part in getattr(geom, "geoms", [geom]):
            if part.is_empty:
                continue
            part = orient(part.simplify(0.0), 1.0)  # exterior CCW, holes CW: domain on the left
            for ring in [part.exterior, *part.interiors]:
                p = np.asarray(ring.coords, dtype=float)[:-1]
                m, base = len(p), len(a)
                a += list(p)
                b += list(np.roll(p, -1, axis=0))
                for i in range(m):  # vertex i joins wall i-1 (in) and wall i (out)
                    d_in, d_out = p[i] - p[i - 1], p[(i + 1) % m] - p[i]
                    turn = math.atan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], float(np.dot(d_in, d_out)))
                    if math.pi - turn > math.pi + 1e-9:
                        verts.append(p[i])
                        vang.append(math.pi - turn)
                        vface.append(math.atan2(d_out[1], d_out[0]))
                        vwalls.append((base + (i - 1) % m, base + i))
        a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
        t = (b - a) / np.hypot(*(b - a).T)[:, None]
        nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
        return cls(a, b, nrm, np.einsum("ij,ij->i", nrm, a), np.asarray(verts, float).reshape(-1, 2),
                   np.asarray(vang, float), np.asarray(vface, float), np.asarray(vwalls, np.int64).reshape(-1, 2))  # fmt: skip

    def adjacency(self) -> np.ndarray:
        """(n, n) bool: wall j may follow wall i (each has a point strictly in front of the other)."""
        ends = np.stack([self.a, self.b], axis=1)
        h = np.einsum("jek,ik->ije", ends, self.normal) - self.offset[:, None, None]
        front = h.max(axis=2) > EPS_LEN  # front[i, j]: wall j reaches in front of wall i
        adj = front & front.T
        np.fill_diagonal(adj, False)
        return adj


def plate_walls(plate, mode="SH1", frequency=None, shear_velocity=None) -> Walls:
    """Walls of a plate: outline and holes, and below-cutoff regions when ``frequency`` is given.

    Parameters
    ----------
    plate : Plate
    mode : SH mode or its name, e.g. ``"SH1"``
    frequency : float or None  [Hz]; None ignores the wall-loss regions
    shear_velocity : float or None  [m/s]; None ignores the wall-loss regions

    Returns
    -------
    Walls
    """
    if frequency is None or shear_velocity is None:
        return Walls.from_geometry(plate.polygon)
    return Walls.from_geometry(propagating_domain(plate, mode, frequency, shear_velocity))


@dataclass(frozen=True)
class ImageLevel:
    """Image sources of one reflection order.

    Attributes
    ----------
    position : (m, 2) float64  image positions [m]
    wall : (m,) int64  the wall mirrored last
    parent : (m,) int64  row in the previous order's level (-1 at order 1)
    linear : (m, 2, 2) float64  linear part of the image map (product of the mirrors)
    """

    position: np.ndarray
    wall: np.ndarray
    parent: np.ndarray
    linear: np.ndarray

    def __len__(self):
        return len(self.wall)


def _mirror(points, linear, walls, idx):
    """Mirror points (m, 2) and linear maps (m, 2, 2) across walls ``idx``; heights of the points in front."""
    nrm = walls.normal[idx]
    h = np.einsum("ij,ij->i", points, nrm) - walls.offset[idx]
    ref = np.eye(2) - 2.0 * nrm[:, :, None] * nrm[:, None, :]
    return points - 2.0 * h[:, None] * nrm, ref @ linear, h


def _segment_distance(points, walls, idx):
    """Distance [m] of points (m, 2) to the wall segments ``idx`` (m,), one each: (m,)."""
    a, d = walls.a[idx], walls.b[idx] - walls.a[idx]
    t = np.clip(np.einsum("ij,ij->i", points - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return np.hypot(*(points - a - t[:, None] * d).T)


def image_sources(walls, source, max_order, max_length=math.inf, adjacency=None):
    """Image sources of a point source, order by order up to ``max_order``.

    An image is the mirror of its parent across a wall's line, kept when the
    parent lies strictly in front of the wall and the wall segment is within
    ``max_length`` [m] of the image. Visibility from a receiver is decided by
    :func:`specular_paths`.

    Parameters
    ----------
    walls : Walls
    source : (2,) array_like of float [m]
    max_order : int
    max_length : float  longest path of interest [m]
    adjacency : (n, n) bool or None  ``walls.adjacency()``

    Returns
    -------
    list of ImageLevel, one per order 1..max_order
    """
    adj = walls.adjacency() if adjacency is None else adjacency
    n = len(walls)
    rows = np.zeros(n, np.int64)
    cols = np.arange(n)
    prev_pos = np.asarray(source, dtype=float).reshape(1, 2)
    prev_lin = np.eye(2)[None]
    levels = []
    for order in range(1, max_order + 1):
        if order > 1:
            rows, cols = np.nonzero(adj[levels[-1].wall])
            if len(rows) > _MAX_IMAGES:
                raise SimulationError(f"the ray model would trace {len(rows):,} image sources of order {order}; "
                                      "lower simulation.ray_order or simplify the plate outline")  # fmt: skip
        pos, lin, h = _mirror(prev_pos[rows], prev_lin[rows], walls, cols)
        keep = (h > EPS_LEN) & (_segment_distance(pos, walls, cols) <= max_length)
        parent = rows[keep] if order > 1 else np.full(int(keep.sum()), -1, np.int64)
        levels.append(ImageLevel(pos[keep], cols[keep].astype(np.int64), parent.astype(np.int64), lin[keep]))
        prev_pos, prev_lin = levels[-1].position, levels[-1].linear
    return levels


def crossings(p, q, walls, exclude):
    """Whether each segment p->q properly crosses a wall other than those it may touch.

    Parameters
    ----------
    p, q : (m, 2) ndarray of float  segment ends [m]
    walls : Walls
    exclude : (m, j) ndarray of int  walls each segment starts or ends on (-1: none)

    Returns
    -------
    (m,) ndarray of bool
    """
    if len(p) == 0 or len(walls) == 0:
        return np.zeros(len(p), dtype=bool)
    r, s = q - p, walls.b - walls.a
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    ok = np.abs(den) > 1e-15
    den = np.where(ok, den, 1.0)
    ap = walls.a[None, :, :] - p[:, None, :]
    t = (ap[..., 0] * s[None, :, 1] - ap[..., 1] * s[None, :, 0]) / den
    u = (ap[..., 0] * r[:, None, 1] - ap[..., 1] * r[:, None, 0]) / den
    hit = ok & (t > _EPS_PAR) & (t < 1 - _EPS_PAR) & (u >= -_EPS_PAR) & (u <= 1 + _EPS_PAR)
    rows = np.arange(len(p))
    for e in exclude.T:
        hit[rows[e >= 0], e[e >= 0]] = False
    return hit.any(axis=1)


def unit_rows(v):
    """Rows of v (m, 2) scaled to unit length (zero rows stay zero), and their lengths (m,)."""
    n = np.hypot(v[:, 0], v[:, 1])
    return v / np.where(n > 0, n, 1.0)[:, None], n


def specular_paths(walls, levels, source, receivers, max_length):
    """Visible specular paths from ``source`` to every receiver, one column dict per order.

    Each candidate is traced back from the receiver through its chain of images:
    every reflection point must lie on its wall segment, and no leg may cross
    another wall.

    Parameters
    ----------
    walls : Walls
    levels : list of ImageLevel  :func:`image_sources` of ``source``
    source : (2,) ndarray of float  [m]
    receivers : (r, 2) ndarray of float  [m]
    max_length : float  longest unfolded path kept [m]

    Returns
    -------
    list of dict
        Per order with a visible path, the columns of
        :class:`gwmap.simulate.rays.Paths` (same keys), p rows each.
    """
    out = []
    nr = len(receivers)
    for order, lev in enumerate(levels, start=1):
        # every (receiver, image) pair, receiver-major
        rid = np.repeat(np.arange(nr), len(lev))
        idx = np.tile(np.arange(len(lev)), nr)
        r = receivers[rid]
        L = np.hypot(*(lev.position[idx] - r).T)
        alive = L <= max_length
        rid, idx, r, L = rid[alive], idx[alive], r[alive], L[alive]
        if len(L) == 0:
            continue
        top, q, alive = idx, r, np.ones(len(L), bool)
        pts, wl = [None] * order, [None] * order
        for lv in range(order - 1, -1, -1):  # back from the receiver to the source
            img, w = levels[lv].position[idx], levels[lv].wall[idx]
            nrm, d = walls.normal[w], q - img
            den = np.einsum("ij,ij->i", nrm, d)
            good = den > 1e-12
            tpar = (walls.offset[w] - np.einsum("ij,ij->i", nrm, img)) / np.where(good, den, 1.0)
            p = img + tpar[:, None] * d
            seg = walls.b[w] - walls.a[w]
            u = np.einsum("ij,ij->i", p - walls.a[w], seg) / np.einsum("ij,ij->i", seg, seg)
            alive &= good & (tpar > 0) & (tpar < 1) & (u >= -_EPS_PAR) & (u <= 1 + _EPS_PAR)
            pts[lv], wl[lv], q, idx = p, w, p, levels[lv].parent[idx]
        keep = np.nonzero(alive)[0]
        m = len(keep)
        if m == 0:
            continue
        chain = [np.repeat(source[None, :], m, 0)] + [p[keep] for p in pts] + [r[keep]]
        ws = [np.full(m, -1, np.int64)] + [w[keep] for w in wl] + [np.full(m, -1, np.int64)]
        excl = np.concatenate([np.stack([ws[j], ws[j + 1]], axis=1) for j in range(order + 1)])
        blocked = crossings(np.concatenate(chain[:-1]), np.concatenate(chain[1:]), walls, excl)
        vis = ~blocked.reshape(order + 1, m).any(axis=0)
        if not vis.any():
            continue
        nv, sel = int(vis.sum()), keep[vis]
        nan = np.full(nv, np.nan)
        out.append(dict(receiver=rid[sel], length=L[sel], departure=unit_rows(chain[1][vis] - chain[0][vis])[0],
                        arrival=unit_rows(chain[-1][vis] - chain[-2][vis])[0], order=np.full(nv, order, np.int64),
                        image=lev.position[top[sel]], linear=lev.linear[top[sel]], vertex=np.full(nv, -1, np.int64),
                        rho_in=nan, rho_out=nan, phi_in=nan, phi_out=nan))  # fmt: skip
    return out
