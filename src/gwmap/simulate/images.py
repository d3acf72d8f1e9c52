"""Image-source geometry of the ray model: walls, image sources and specular visibility.

The plate (outline, holes, and thickness regions below the mode's cutoff) is
reduced to straight :class:`Walls` with the propagating domain on their left;
the boundaries between two propagating thicknesses are :class:`Steps`, partial
reflectors that paths cross (:func:`with_steps`, :func:`step_records`).
:func:`image_sources` mirrors a point source across them order by order
(Allen & Berkley 1979; Borish 1984), and :func:`specular_paths` keeps the
images whose unfolded path from a receiver hits every mirror segment and
crosses no wall. The physics and its limits are described in
:mod:`gwmap.simulate.rays`. All lengths in metres.
"""

from dataclasses import dataclass
import math

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from ..errors import SimulationError
from ..physics import cutoff_thickness

__all__ = ["Walls", "ImageLevel", "propagating_domain", "plate_walls", "image_sources", "crossings",
           "unit_rows", "specular_paths", "EPS_LEN", "Steps", "thickness_steps", "with_steps",
           "step_records"]  # fmt: skip

#: [m] geometric tolerance: heights above a wall and distances below it count as zero
EPS_LEN = 1e-9
_EPS_PAR = 1e-9  # tolerance on segment parameters: a point at a wall end is on the wall
# candidate images per order and frame before we refuse: the count grows geometrically
# with the order, and finely faceted outlines would exhaust the memory
_MAX_IMAGES = 200_000


def propagating_domain(plate, mode, frequency, shear_velocity):
    """The plate minus its thickness regions below cutoff at ``frequency``.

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
    # in the order thickness_at applies them: an attachment over deep wall loss carries the mode again
    for region in plate.thickness_regions:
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
    step : (n,) int64 or None
        For walls made by :func:`with_steps`: the :class:`Steps` segment a wall
        stands for (a partial reflector), -1 for a full wall; None: all are full.
    """

    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    vertices: np.ndarray
    vertex_angle: np.ndarray
    vertex_face: np.ndarray
    vertex_walls: np.ndarray
    step: np.ndarray = None

    def __len__(self):
        return len(self.a)

    @property
    def n_full(self) -> int:
        """Number of full (blocking) walls; they come first."""
        return len(self.a) if self.step is None else int(np.count_nonzero(self.step < 0))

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
    partial : (m,) int64 or None  partial reflections (step walls) in the chain; None without steps
    """

    position: np.ndarray
    wall: np.ndarray
    parent: np.ndarray
    linear: np.ndarray
    partial: np.ndarray = None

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


def image_sources(walls, source, max_order, max_length=math.inf, adjacency=None, max_partial=None):
    """Image sources of a point source, order by order up to ``max_order``.

    An image is the mirror of its parent across a wall's line, kept when the
    parent lies strictly in front of the wall and the wall segment is within
    ``max_length`` [m] of the image. Visibility from a receiver is decided by
    :func:`specular_paths`. On walls with partial reflectors (:func:`with_steps`),
    ``max_partial`` bounds the partial reflections per chain (their number
    grows the image count like the order does).

    Parameters
    ----------
    walls : Walls
    source : (2,) array_like of float [m]
    max_order : int
    max_length : float  longest path of interest [m]
    adjacency : (n, n) bool or None  ``walls.adjacency()``
    max_partial : int or None  most partial reflections per chain (None: no limit)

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
        count = None
        if walls.step is not None:
            count = (levels[-1].partial[rows] if order > 1 else 0) + (walls.step[cols] >= 0)
            keep &= count <= (max_order if max_partial is None else max_partial)
            count = count[keep].astype(np.int64)
        parent = rows[keep] if order > 1 else np.full(int(keep.sum()), -1, np.int64)
        levels.append(ImageLevel(pos[keep], cols[keep].astype(np.int64), parent.astype(np.int64), lin[keep], count))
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


def specular_paths(walls, levels, source, receivers, max_length, steps=None, min_partial=0):
    """Visible specular paths from ``source`` to every receiver, one column dict per order.

    Each candidate is traced back from the receiver through its chain of images:
    every reflection point must lie on its wall segment, and no leg may cross
    another full wall (partial reflectors of :func:`with_steps` are crossed).

    Parameters
    ----------
    walls : Walls
    levels : list of ImageLevel  :func:`image_sources` of ``source``
    source : (2,) ndarray of float  [m]
    receivers : (r, 2) ndarray of float  [m]
    max_length : float  longest unfolded path kept [m]
    steps : Steps or None  thickness steps: each dict gains ``steps``, the
        :func:`step_records` of its paths (rows local to the dict)
    min_partial : int  keep only chains with at least this many partial reflections

    Returns
    -------
    list of dict
        Per order with a visible path, the columns of
        :class:`gwmap.simulate.rays.Paths` (same keys), p rows each.
    """
    out = []
    extra = {}
    nr = len(receivers)
    for order, lev in enumerate(levels, start=1):
        # every (receiver, image) pair, receiver-major
        rid = np.repeat(np.arange(nr), len(lev))
        idx = np.tile(np.arange(len(lev)), nr)
        r = receivers[rid]
        L = np.hypot(*(lev.position[idx] - r).T)
        alive = L <= max_length
        if lev.partial is not None and min_partial > 0:
            alive &= lev.partial[idx] >= min_partial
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
        blocking = _full_walls(walls)  # partial reflectors are crossed, not blocking
        excl = np.where(excl < len(blocking), excl, -1)
        blocked = crossings(np.concatenate(chain[:-1]), np.concatenate(chain[1:]), blocking, excl)
        vis = ~blocked.reshape(order + 1, m).any(axis=0)
        if not vis.any():
            continue
        nv, sel = int(vis.sum()), keep[vis]
        nan = np.full(nv, np.nan)
        if steps is not None:
            extra = {"steps": step_records([c[vis] for c in chain], [w[vis] for w in ws], walls, steps)}
        out.append(dict(**extra, receiver=rid[sel], length=L[sel], departure=unit_rows(chain[1][vis] - chain[0][vis])[0],
                        arrival=unit_rows(chain[-1][vis] - chain[-2][vis])[0], order=np.full(nv, order, np.int64),
                        image=lev.position[top[sel]], linear=lev.linear[top[sel]], vertex=np.full(nv, -1, np.int64),
                        rho_in=nan, rho_out=nan, phi_in=nan, phi_out=nan))  # fmt: skip
    return out


# --- thickness steps (partial reflectors) ------------------------------------------

#: [m] offset across a boundary at which its two sides' thicknesses are sampled
_SIDE = 1e-6


@dataclass(frozen=True)
class Steps:
    """Boundaries between two thicknesses in which the mode propagates (partial reflectors).

    Attributes
    ----------
    a, b : (s, 2) float64  segment ends [m]
    normal : (s, 2) float64  unit normal, pointing to the side of thickness ``d_plus``
    d_plus, d_minus : (s,) float64  thickness on the normal's side and on the other [m]
    plate : Plate  the plate (its :meth:`Plate.thickness_at` gives each leg's thickness)
    """

    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    d_plus: np.ndarray
    d_minus: np.ndarray
    plate: object

    def __len__(self):
        return len(self.a)


def thickness_steps(plate, mode, frequency, shear_velocity):
    """Every boundary between two propagating thicknesses of a plate, cut where boundaries cross.

    The boundaries of :attr:`Plate.thickness_regions` are noded (split where they
    meet) and each piece is kept where the thickness just either side of it
    differs and exceeds the cutoff thickness at ``frequency`` on both sides
    (a side below cutoff makes a full wall, :func:`propagating_domain`; void makes
    an edge). Thicknesses are sampled by :meth:`Plate.thickness_at`, so
    overlapping regions behave as it says (later ones win).

    Parameters
    ----------
    plate : Plate
    mode : SH mode or its name
    frequency : float  [Hz]
    shear_velocity : float  [m/s]

    Returns
    -------
    Steps, or None where the plate has no thickness region
        (a plate whose regions are all below cutoff has Steps of length 0)
    """
    regions = plate.thickness_regions
    if not regions:
        return None
    rings = [Polygon(np.asarray(r.polygon, dtype=float)).exterior for r in regions]
    noded = shapely.union_all(rings)
    segs = [np.asarray(g.coords) for g in getattr(noded, "geoms", [noded]) if not g.is_empty]
    empty = Steps(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), plate)
    if not segs:
        return empty
    a = np.concatenate([c[:-1] for c in segs])
    b = np.concatenate([c[1:] for c in segs])
    t, length = unit_rows(b - a)
    a, b, t = a[length > EPS_LEN], b[length > EPS_LEN], t[length > EPS_LEN]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    mid = 0.5 * (a + b)
    d_plus, d_minus = plate.thickness_at(mid + _SIDE * nrm), plate.thickness_at(mid - _SIDE * nrm)
    d_c = cutoff_thickness(mode, frequency, shear_velocity)
    keep = (np.minimum(d_plus, d_minus) > d_c) & (np.abs(d_plus - d_minus) > EPS_LEN)
    if not keep.any():
        return empty
    return Steps(a[keep], b[keep], nrm[keep], d_plus[keep], d_minus[keep], plate)


def with_steps(walls, steps) -> Walls:
    """Full walls followed by each step segment twice, once facing either side (:attr:`Walls.step`)."""
    a = np.concatenate([walls.a, steps.a, steps.b])
    b = np.concatenate([walls.b, steps.b, steps.a])
    nrm = np.concatenate([walls.normal, steps.normal, -steps.normal])
    s = np.arange(len(steps))
    step = np.concatenate([np.full(len(walls), -1, np.int64), s, s])
    return Walls(a, b, nrm, np.einsum("ij,ij->i", nrm, a), walls.vertices, walls.vertex_angle, walls.vertex_face,
                 walls.vertex_walls, step)  # fmt: skip


def _full_walls(walls) -> Walls:
    """The full (blocking) walls of ``walls``: all of them, or the first ``n_full``."""
    if walls.step is None:
        return walls
    n = walls.n_full
    return Walls(walls.a[:n], walls.b[:n], walls.normal[:n], walls.offset[:n], walls.vertices, walls.vertex_angle,
                 walls.vertex_face, walls.vertex_walls)  # fmt: skip


def step_records(chain, ws, walls, steps):
    """Thickness-step factors of specular paths: each reflection's and each crossing's two sides.

    Parameters
    ----------
    chain : list of (m, 2) ndarray  source, reflection points, receiver of m paths [m]
    ws : list of (m,) ndarray of int  the wall at each chain point (-1 at the ends)
    walls : Walls  the walls the paths reflect on
    steps : Steps

    Returns
    -------
    dict of ndarray
        Factors: ``row`` (q,) path, ``d_from`` (q,) thickness the wave is in [m],
        ``d_to`` (q,) thickness beyond the interface [m] (a reflection off a free
        edge, d_to = 0, is left out: R = +1), ``cos`` (q,) cosine of the angle of
        incidence, ``transmit`` (q,) bool (a crossing: factor T, else R).
        Legs: ``piece_row``, ``piece_thickness`` [m], ``piece_length`` [m] (s,):
        the stretches of every leg whose thickness is not the plate's.
    """
    plate = steps.plate
    cols = {k: [] for k in ("row", "d_from", "d_to", "cos", "transmit", "piece_row", "piece_thickness", "piece_length")}
    for j in range(len(chain) - 1):
        p, q = chain[j], chain[j + 1]
        u, leg = unit_rows(q - p)
        _leg_crossings(p, q, u, leg, ws[j], ws[j + 1], walls, steps, cols)
        if j + 1 < len(chain) - 1:  # a reflection at chain[j + 1] on wall ws[j + 1]
            w = ws[j + 1]
            n = walls.normal[w]
            d_f, d_b = plate.thickness_at(q + _SIDE * n), plate.thickness_at(q - _SIDE * n)
            on = (d_b > 0) & (d_f > 0)  # void behind: a free edge, R = +1; void in front: a corner
            cols["row"].append(np.nonzero(on)[0])
            cols["d_from"].append(d_f[on])
            cols["d_to"].append(d_b[on])
            cols["cos"].append(np.abs(np.einsum("ij,ij->i", u, n))[on])
            cols["transmit"].append(np.zeros(int(on.sum()), bool))
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}


def _leg_crossings(p, q, u, leg, w_start, w_end, walls, steps, cols):
    """Append the crossings of legs p -> q (m, 2) with the step segments, and their pieces, to ``cols``."""
    m = len(p)
    r, s = q - p, steps.b - steps.a
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    ok = np.abs(den) > 1e-15
    den = np.where(ok, den, 1.0)
    ap = steps.a[None, :, :] - p[:, None, :]
    t = (ap[..., 0] * s[None, :, 1] - ap[..., 1] * s[None, :, 0]) / den
    v = (ap[..., 0] * r[:, None, 1] - ap[..., 1] * r[:, None, 0]) / den
    hit = ok & (t > _EPS_PAR) & (t < 1 - _EPS_PAR) & (v >= -_EPS_PAR) & (v <= 1 + _EPS_PAR)
    if walls.step is not None:  # a leg does not cross the step it starts or ends on
        rows = np.arange(m)
        for w in (w_start, w_end):
            sw = np.where(w >= 0, walls.step[np.maximum(w, 0)], -1)
            hit[rows[sw >= 0], sw[sw >= 0]] = False
    i, k = np.nonzero(hit)
    tk = t[i, k]
    x = p[i] + tk[:, None] * r[i]
    d_from, d_to = steps.plate.thickness_at(x - _SIDE * u[i]), steps.plate.thickness_at(x + _SIDE * u[i])
    ok = (d_from > 0) & (d_to > 0)  # a crossing where a step meets an edge, grazing: no factor
    cols["row"].append(i[ok])
    cols["d_from"].append(d_from[ok])
    cols["d_to"].append(d_to[ok])
    cols["cos"].append(np.abs(np.einsum("ij,ij->i", u[i], steps.normal[k]))[ok])
    cols["transmit"].append(np.ones(int(ok.sum()), bool))
    # pieces between consecutive crossings (and the leg's ends), each of one thickness
    rows = np.concatenate([i, np.arange(m), np.arange(m)])
    ts = np.concatenate([tk, np.zeros(m), np.ones(m)])
    order = np.lexsort((ts, rows))
    rows, ts = rows[order], ts[order]
    same = rows[1:] == rows[:-1]
    pr, t0, t1 = rows[:-1][same], ts[:-1][same], ts[1:][same]
    mid = p[pr] + (0.5 * (t0 + t1))[:, None] * r[pr]
    d = steps.plate.thickness_at(mid)
    # a stretch whose middle is on a boundary (0: contains_xy excludes it) keeps the plate's thickness
    other = (np.abs(d - steps.plate.thickness) > EPS_LEN) & (d > 0)
    cols["piece_row"].append(pr[other])
    cols["piece_thickness"].append(d[other])
    cols["piece_length"].append(((t1 - t0) * leg[pr])[other])
