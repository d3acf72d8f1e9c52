"""Observable boundary: what a specular SH1 echo can show from a given path (DESIGN.md 4).

A straight free edge reflects SH1 specularly: the pseudo pulse-echo hears a wall only
from the foot of the perpendicular from the EMAT centre, when that foot lies on the
wall, inside the beam (directivity >= ``min_directivity``), inside the time window
(``max_range``) and in sight through the solid plate. A corner of the material returns
a double bounce (at 90 deg from the corner point itself). These measures judge a map
on what the path could have shown:

feet (:func:`specular_points`), observable recall and F1, corner recall, and the first
specular return from image sources of order 1 and 2 (``range_fit_nmse_specular``).

Conventions. Sides are indexed ``0`` = minus (along ``angle + pi``) and ``1`` = plus
(along ``angle``), the columns of :func:`gwmap.evaluate.reference_ranges`. A direction
belongs to the side whose half-plane holds it (that receiver hears it first); its
bearing offset is measured from that side's axis, so it lies in [-pi/2, pi/2] and the
``directivity`` callable is only asked there. Wall-loss regions are not boundary: only
the outline and the holes of :class:`~gwmap.geometry.Plate` reflect here. SI units (m,
rad) throughout.
"""

from dataclasses import dataclass
import math

import numpy as np
import shapely
from scipy.spatial import cKDTree

from .errors import GwmapError
from .evaluate import edge_metrics, range_detection_rate, range_fit_nmse, sample_boundary
from .geometry import Plate
from .mapping.grid import OccupancyMap

__all__ = [
    "SpecularPoints", "specular_points", "observable_mask", "observable_fraction", "observable_edge_metrics",
    "plate_corners", "corner_recall", "specular_first_ranges", "specular_range_fit",
]

# A sight line is an open segment: intersections closer than this fraction of its
# length to either end are its own end points touching the boundary they lie on (the
# foot's own segment, the two segments meeting at a corner), not obstacles. Rounding
# puts those at ~1e-16; a genuine obstacle that close would be a sub-micrometre sliver.
_END_SLACK = 1e-9
# Slack on "the point lies on the segment" (segment parameter in [0, 1]) and on the
# side tests, relative: a sight line through a vertex, or a double bounce whose two
# reflection points coincide at a right-angled corner, must not slip through rounding.
_ON_SLACK = 1e-9
# Elements per chunk of the (sight lines x segments) and (frames x segments) arrays:
# a few MiB per temporary keeps the working set in cache and the memory flat.
_PAIR_BLOCK = 1 << 20
_FRAME_BLOCK = 1 << 16


# --------------------------------------------------------------------------- inputs


def _positive(value, name):
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise GwmapError(f"{name}={value!r} must be a positive length in metres")
    return v


def _positions(positions):
    p = np.asarray(positions, dtype=float)
    p = p.reshape(0, 2) if p.size == 0 else p
    if p.ndim != 2 or p.shape[1] != 2:
        raise GwmapError(f"positions must have shape (n, 2) [m], got {np.shape(positions)}")
    if not np.all(np.isfinite(p)):
        raise GwmapError("positions must be finite")
    return p


def _poses(positions, angles):
    p = _positions(positions)
    a = np.asarray(angles, dtype=float).reshape(-1)
    if len(a) != len(p):
        raise GwmapError(f"angles has {len(a)} entries but positions has {len(p)} rows; give one wave-axis angle per position")
    if not np.all(np.isfinite(a)):
        raise GwmapError("angles must be finite")
    return p, a


def _gain(directivity, offset):
    """Directivity at bearing offsets (k,) [rad], as a (k,) float array."""
    if offset.size == 0:
        return np.empty(0)
    g = np.asarray(directivity(offset), dtype=float)
    try:
        return np.broadcast_to(g, offset.shape)
    except ValueError:
        raise GwmapError(f"directivity must map an array of offsets (k,) to (k,) gains, it returned shape {g.shape}") from None


# ------------------------------------------------------------------------- boundary


def _boundary(plate):
    """Boundary segments with the solid plate on their left: starts a (s, 2) [m], ends
    b (s, 2) [m] (outline counter-clockwise, then holes clockwise) and nxt (s,), the
    index of the segment that starts where segment j ends."""
    if not isinstance(plate, Plate):
        raise GwmapError(f"expected a Plate, got {type(plate).__name__}")
    poly = shapely.geometry.polygon.orient(plate.polygon, 1.0)
    a, b, nxt, base = [], [], [], 0
    for ring in [poly.exterior, *poly.interiors]:
        xy = np.asarray(ring.coords, dtype=float)[:-1]  # drop the closing repeat
        xy = xy[np.any(xy != np.roll(xy, 1, axis=0), axis=1)]  # and repeated vertices
        m = len(xy)  # >= 3: the Plate validates its rings
        a.append(xy)
        b.append(np.roll(xy, -1, axis=0))
        nxt.append(base + (np.arange(m) + 1) % m)
        base += m
    return np.concatenate(a), np.concatenate(b), np.concatenate(nxt)


def _cross(u, v):
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _material_angle(a, b, nxt):
    """(s,) angle [rad] of solid plate at the vertex ``b[j]`` between segments j, nxt[j]."""
    e1, e2 = b - a, b[nxt] - a[nxt]
    # The plate is on the left, so a left turn by phi leaves pi - phi of material.
    return np.pi - np.arctan2(_cross(e1, e2), np.sum(e1 * e2, axis=-1))


def _crossed(starts, ends, a, b):
    """Whether each open sight line ``starts -> ends`` (k, 2) [m] meets a segment a-b (s, 2).

    Intersections within ``_END_SLACK`` of either end of the sight line are ignored (the
    line's own end points on the boundary); segments parallel to the line never block it
    (a sight line along a wall grazes it). Returns (k,) bool.
    """
    out = np.zeros(len(starts), dtype=bool)
    e = b - a
    step = max(1, _PAIR_BLOCK // len(a))
    with np.errstate(divide="ignore", invalid="ignore"):
        for lo in range(0, len(starts), step):
            o = starts[lo : lo + step, None, :]
            r = ends[lo : lo + step, None, :] - o
            wx, wy = a[:, 0] - o[..., 0], a[:, 1] - o[..., 1]
            den = r[..., 0] * e[:, 1] - r[..., 1] * e[:, 0]
            u = (wx * e[:, 1] - wy * e[:, 0]) / den  # along the sight line
            v = (wx * r[..., 1] - wy * r[..., 0]) / den  # along the segment
            hit = (u > _END_SLACK) & (u < 1.0 - _END_SLACK) & (v >= -_ON_SLACK) & (v <= 1.0 + _ON_SLACK)
            out[lo : lo + step] = hit.any(axis=1)
    return out


def _side_offset(v, axis):
    """Side (0 minus, 1 plus) and bearing offset [rad] from that side's axis of v (k, 2)."""
    dot, cr = np.sum(v * axis, axis=-1), _cross(axis, v)
    sign = np.where(dot >= 0.0, 1.0, -1.0)
    return (dot >= 0.0).astype(np.int8), np.arctan2(sign * cr, sign * dot)


# ------------------------------------------------------------------ specular points


@dataclass(frozen=True)
class SpecularPoints:
    """First-order specular points, one row per (frame, side, segment), sorted by frame.

    Attributes
    ----------
    frame : (k,) ndarray of int
        Index of the probe position / wave-axis angle.
    side : (k,) ndarray of int8
        0 = minus side (along angle + pi), 1 = plus side (along angle).
    segment : (k,) ndarray of int
        Index of the boundary segment (outline counter-clockwise, then each hole).
    foot : (k, 2) ndarray of float [m]
        Foot of the perpendicular from the EMAT centre on the segment.
    distance : (k,) ndarray of float [m]
        EMAT centre to foot: the one-way range the pseudo pulse-echo reports.
    directivity : (k,) ndarray of float
        Normalised directivity at the foot's bearing offset.
    """

    frame: np.ndarray
    side: np.ndarray
    segment: np.ndarray
    foot: np.ndarray
    distance: np.ndarray
    directivity: np.ndarray

    def __len__(self):
        return len(self.frame)


def _feet_candidates(p, axis, on, a, b, directivity, min_directivity, max_range):
    """In-beam, in-window feet (no line-of-sight test yet): columns of SpecularPoints."""
    e = b - a
    e2 = np.sum(e * e, axis=-1)  # > 0: _boundary drops repeated vertices
    cols = {k: [] for k in ("frame", "side", "segment", "foot", "distance", "directivity")}
    step = max(1, _FRAME_BLOCK // len(a))
    for lo in range(0, max(len(p), 1), step):  # one pass even without frames: typed empties
        P = p[lo : lo + step, None, :]
        t = np.sum((P - a) * e, axis=-1) / e2  # (B, s) foot parameter along each segment
        i, j = np.nonzero(on[lo : lo + step, None] & (t >= 0.0) & (t <= 1.0))
        foot = a[j] + t[i, j, None] * e[j]
        v = foot - p[lo + i]
        d = np.hypot(v[:, 0], v[:, 1])
        ok = (d > 0.0) & (d <= max_range)
        i, j, foot, v, d = i[ok], j[ok], foot[ok], v[ok], d[ok]
        side, off = _side_offset(v, axis[lo + i])
        g = _gain(directivity, off)
        ok = g >= min_directivity
        for k, val in zip(cols, (lo + i, side, j, foot, d, g)):
            cols[k].append(val[ok])
    return {k: np.concatenate(v) for k, v in cols.items()}


def _specular(plate, positions, angles, directivity, min_directivity, max_range):
    p, ang = _poses(positions, angles)
    min_directivity = float(min_directivity)
    if not math.isfinite(min_directivity):
        raise GwmapError(f"min_directivity={min_directivity!r} must be a finite normalised amplitude")
    max_range = _positive(max_range, "max_range")
    a, b, nxt = _boundary(plate)
    axis = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    on = plate.contains(p) if len(p) else np.zeros(0, dtype=bool)
    return p, axis, on, (a, b, nxt), min_directivity, max_range


def specular_points(plate, positions, angles, directivity, min_directivity, max_range):
    """Specular points of the plate boundary seen from each (frame, side).

    For every frame and every boundary segment (outline and holes), the foot of the
    perpendicular from the EMAT centre is kept when it lies on the segment (ends
    included), its bearing offset ``o`` from its side's axis has
    ``directivity(o) >= min_directivity``, its distance is at most ``max_range``, and the
    open sight line from the centre to it crosses no boundary (it stays on the solid
    plate). Frames whose centre is off the solid plate see nothing.

    Parameters
    ----------
    plate : Plate
        True geometry; its wall-loss regions are ignored.
    positions : (n, 2) array_like of float [m]
        EMAT centres.
    angles : (n,) array_like of float [rad]
        Wave-axis angles, counter-clockwise from +x.
    directivity : callable
        ``directivity(offset)``: (k,) bearing offsets [rad] in [-pi/2, pi/2] ->
        (k,) normalised amplitudes (1 on the axis), front/back symmetric.
    min_directivity : float
        Smallest amplitude that still counts as inside the beam.
    max_range : float
        Largest one-way range inside the time window [m].

    Returns
    -------
    SpecularPoints
        k rows: ``frame`` (k,), ``side`` (k,), ``segment`` (k,), ``foot`` (k, 2) [m],
        ``distance`` (k,) [m], ``directivity`` (k,).
    """
    p, axis, on, (a, b, _), dmin, rmax = _specular(plate, positions, angles, directivity, min_directivity, max_range)
    return _seen_feet(p, axis, on, a, b, directivity, dmin, rmax)


def _seen_feet(p, axis, on, a, b, directivity, min_directivity, max_range):
    c = _feet_candidates(p, axis, on, a, b, directivity, min_directivity, max_range)
    seen = ~_crossed(p[c["frame"]], c["foot"], a, b)
    order = np.lexsort((c["distance"][seen], c["side"][seen], c["frame"][seen]))
    return SpecularPoints(**{k: v[seen][order] for k, v in c.items()})


# ------------------------------------------------------------- observable boundary


def observable_mask(boundary_samples, feet, tolerance):
    """Which boundary samples lie within ``tolerance`` of a specular foot point.

    Feet of successive poses move along a wall by the pose step projected on it: a step
    above ``2 * tolerance`` leaves gaps in the observable span.

    Parameters
    ----------
    boundary_samples : (m, 2) array_like of float [m]
        Points along the true boundary (e.g. :func:`gwmap.evaluate.sample_boundary`).
    feet : (k, 2) array_like of float [m]
        Specular points, e.g. ``specular_points(...).foot``.
    tolerance : float
        Largest distance [m] (inclusive) from a foot point.

    Returns
    -------
    (m,) ndarray of bool
    """
    s = np.asarray(boundary_samples, dtype=float).reshape(-1, 2)
    return _near(s, np.asarray(feet, dtype=float).reshape(-1, 2), _positive(tolerance, "tolerance"))


def observable_fraction(boundary_samples, feet, tolerance):
    """Share of boundary samples within ``tolerance`` of a foot point (``observable_fraction``).

    Parameters are those of :func:`observable_mask`. Returns a float in [0, 1], or None
    when there are no samples.
    """
    mask = observable_mask(boundary_samples, feet, tolerance)
    return float(np.mean(mask)) if mask.size else None


def _occupied_centres(occupancy, occupied_threshold):
    if not isinstance(occupancy, OccupancyMap):
        raise GwmapError(f"expected an OccupancyMap, got {type(occupancy).__name__}")
    th = float(occupied_threshold)
    if not 0.0 < th < 1.0:
        raise GwmapError(f"occupied_threshold={occupied_threshold!r} must lie strictly between 0 and 1")
    g = occupancy.grid
    iy, ix = np.nonzero(occupancy.probability > th)
    return np.stack([g.x_centres()[ix], g.y_centres()[iy]], axis=-1)


def _near(points, targets, tolerance):
    """(m,) bool: points (m, 2) within ``tolerance`` [m] (inclusive) of one of targets (k, 2)."""
    if len(targets) == 0 or len(points) == 0:
        return np.zeros(len(points), dtype=bool)
    d, _ = cKDTree(targets).query(points, k=1, distance_upper_bound=tolerance * (1.0 + 1e-12), workers=-1)
    return d <= tolerance


def observable_edge_metrics(occupancy, plate, feet, tolerance, occupied_threshold=0.65, edge_precision=None):
    """Edge recall and F1 over the observable boundary only.

    The boundary (outline, holes) is sampled at the map resolution as in
    :func:`gwmap.evaluate.edge_metrics`; a sample is observable within ``tolerance`` of a
    foot point. ``edge_recall_observable``: observable samples within ``tolerance`` of
    an occupied cell centre (``p > occupied_threshold``) / observable samples;
    ``edge_f1_observable``: its harmonic mean with the usual ``edge_precision`` (false
    edges anywhere still count against the map).

    Parameters
    ----------
    occupancy : OccupancyMap
    plate : Plate
        True geometry in the map frame.
    feet : (k, 2) array_like of float [m]
        Specular points, e.g. ``specular_points(...).foot``.
    tolerance : float
        Edge tolerance [m] (5 mm in DESIGN.md), used for both tests.
    occupied_threshold : float
        Probability above which a cell is occupied.
    edge_precision : float or None
        ``edge_metrics(...)["edge_precision"]`` for the same map, threshold and
        tolerance when already computed; computed here otherwise.

    Returns
    -------
    dict
        ``observable_fraction`` (float), ``n_observable`` (int, samples),
        ``edge_recall_observable`` (float, or None without observable samples),
        ``edge_f1_observable`` (float, or None without observable samples; 0 when no
        cell is occupied).
    """
    tol = _positive(tolerance, "tolerance")
    cells = _occupied_centres(occupancy, occupied_threshold)
    if not isinstance(plate, Plate):
        raise GwmapError(f"expected a Plate, got {type(plate).__name__}")
    samples = sample_boundary(plate.boundary, occupancy.grid.resolution)
    mask = observable_mask(samples, feet, tol)
    result = {"observable_fraction": float(np.mean(mask)) if mask.size else 0.0, "n_observable": int(mask.sum())}
    if not mask.any():
        result.update(edge_recall_observable=None, edge_f1_observable=None)
        return result
    recall = float(np.mean(_near(samples[mask], cells, tol)))
    if edge_precision is None and len(cells):
        edge_precision = edge_metrics(occupancy, plate.boundary, tol, occupied_threshold)["edge_precision"]
    prec = 0.0 if edge_precision is None else float(edge_precision)
    f1 = 0.0 if prec + recall == 0.0 else 2.0 * prec * recall / (prec + recall)
    result.update(edge_recall_observable=recall, edge_f1_observable=float(f1))
    return result


# ------------------------------------------------------------------------- corners


def plate_corners(plate, max_angle_deg=120.0):
    """Corners of the solid plate whose material angle is at most ``max_angle_deg``.

    The angle is measured inside the plate material. A convex corner of the outline
    (a rectangle's, 90 deg) counts: seen from inside the plate it is a corner reflector
    returning a double bounce from its tip. A hole's corners are re-entrant for the
    material (a square hole's are 270 deg) and do not count, except a hole's own
    re-entrant vertices (the inner corner of an L-shaped cut-out leaves 90 deg of
    material). Vertices of polygonised circles (close to 180 deg) never count.

    Parameters
    ----------
    plate : Plate
    max_angle_deg : float
        Largest material angle [deg] that counts as a corner.

    Returns
    -------
    points : (c, 2) ndarray of float [m]
    angles : (c,) ndarray of float [rad]
        Material angle at each corner.
    """
    a, b, nxt = _boundary(plate)
    ang = _material_angle(a, b, nxt)
    keep = ang <= math.radians(float(max_angle_deg)) * (1.0 + 1e-12)
    return b[keep], ang[keep]


def _visible(points, p, a, b, max_range):
    """(c,) bool: each point in sight (through the plate, within max_range) of some p."""
    seen = np.zeros(len(points), dtype=bool)
    step = max(1, _FRAME_BLOCK // max(1, len(points)))
    for lo in range(0, len(p), step):
        todo = np.nonzero(~seen)[0]
        if todo.size == 0:
            break
        P = p[lo : lo + step]
        d = np.hypot(points[todo, None, 0] - P[:, 0], points[todo, None, 1] - P[:, 1])
        ci, pi = np.nonzero((d <= max_range) & (d > 0.0))
        ok = ~_crossed(P[pi], points[todo[ci]], a, b)
        seen[todo[ci[ok]]] = True
    return seen


def corner_recall(occupancy, plate, positions, max_range, tolerance=5e-3, max_angle_deg=120.0, occupied_threshold=0.65):
    """Share of the corners seen from the path that the map marks (``corner_recall``).

    A corner (:func:`plate_corners`: material angle <= ``max_angle_deg``) qualifies when
    some probe position on the solid plate sees it: within ``max_range`` and an open
    straight sight line that crosses no boundary. The beam is not asked for: a
    corner is mapped from many headings, and the path is what limits it. A
    qualifying corner is recalled when an occupied cell centre (``p >
    occupied_threshold``) lies within ``tolerance`` of it.

    Parameters
    ----------
    occupancy : OccupancyMap
    plate : Plate
    positions : (n, 2) array_like of float [m]
        Probe (EMAT centre) positions along the path.
    max_range : float
        Largest one-way range inside the time window [m].
    tolerance : float
        Distance [m] from the corner to an occupied cell centre, inclusive.
    max_angle_deg : float
        Largest material angle of a corner [deg].
    occupied_threshold : float

    Returns
    -------
    float or None
        Recalled / qualifying corners; None when no corner qualifies.
    """
    tol, rmax, p = _positive(tolerance, "tolerance"), _positive(max_range, "max_range"), _positions(positions)
    cells = _occupied_centres(occupancy, occupied_threshold)
    corners, _ = plate_corners(plate, max_angle_deg)
    a, b, _ = _boundary(plate)
    corners = corners[_visible(corners, p[plate.contains(p)] if len(p) else p, a, b, rmax)]
    if len(corners) == 0:
        return None
    return float(np.mean(_near(corners, cells, tol)))


# ------------------------------------------------------------ first specular return


def _reflect(P, a, e, e2):
    """Mirror images of points P (..., 2) in the lines a + t e (..., 2) [m]."""
    t = np.sum((P - a) * e, axis=-1) / e2
    return 2.0 * (a + t[..., None] * e) - P


def _meet(o, d, a, e):
    """Parameter t of the point a + t e where the line o + s d crosses it (..., broadcast)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _cross(a - o, d) / _cross(d, e)


def _bounce_order(P, A, eA, B, eB):
    """Second-order image path P -> wall A -> wall B -> P, for (B, c) frame-corner pairs.

    Returns the reflection points q1 (on A) and q2 (on B), (B, c, 2) [m], half the
    round-trip length (B, c) [m] and whether the path is geometrically valid (both
    reflection points on their segments, the legs on the plate side of both walls).
    """
    lA, lB = np.linalg.norm(eA, axis=-1), np.linalg.norm(eB, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):  # parallel legs: NaN, then not ok
        return _bounce_points(P, A, eA, B, eB, lA, lB)


def _bounce_points(P, A, eA, B, eB, lA, lB):
    p1 = _reflect(P, A, eA, lA**2)
    p2 = _reflect(p1, B, eB, lB**2)
    t2 = _meet(P, p2 - P, B, eB)  # the unfolded ray P -> p2 meets wall B at q2 ...
    q2 = B + t2[..., None] * eB
    t1 = _meet(p1, q2 - p1, A, eA)  # ... and the ray p1 -> q2 meets wall A at q1
    q1 = A + t1[..., None] * eA
    half = 0.5 * np.linalg.norm(p2 - P, axis=-1)
    ok = (_cross(eA, P - A) > 0.0) & (_cross(eB, P - B) > 0.0)  # P in front of both walls
    ok &= _cross(eB, p2 - B) < 0.0  # P -> p2 does cross wall B ...
    ok &= _cross(eA, q2 - A) >= -_ON_SLACK * lA**2  # ... in front of wall A (or at its end)
    ok &= (t1 >= -_ON_SLACK) & (t1 <= 1.0 + _ON_SLACK) & (t2 >= -_ON_SLACK) & (t2 <= 1.0 + _ON_SLACK)
    return q1, q2, half, ok


def _double_bounces(p, axis, on, boundary, directivity, min_directivity, max_range):
    """Second-order returns from pairs of segments meeting at a corner (< 180 deg).

    The path leaves towards q1 (one wall), reflects to q2 (the other) and comes back:
    it is heard on the side of its arrival direction (q2), and is in the beam when the
    directivity towards both q1 and q2 (transmission, reception) reaches
    ``min_directivity``. Returns frame (k,), side (k,), half the round trip (k,) [m].
    """
    a, b, nxt = boundary
    corner = np.nonzero(_material_angle(a, b, nxt) < np.pi * (1.0 - 1e-9))[0]
    frames, sides, halves = [], [], []
    if corner.size == 0 or len(p) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int8), np.empty(0)
    step = max(1, _FRAME_BLOCK // corner.size)
    for first, second in ((corner, nxt[corner]), (nxt[corner], corner)):
        A, eA, B, eB = a[first], b[first] - a[first], a[second], b[second] - a[second]
        for lo in range(0, len(p), step):
            P = p[lo : lo + step, None, :]
            q1, q2, half, ok = _bounce_order(P, A, eA, B, eB)
            i, j = np.nonzero(ok & on[lo : lo + step, None] & (half <= max_range) & (half > 0.0))
            fi = lo + i
            side, off_in = _side_offset(q2[i, j] - p[fi], axis[fi])
            _, off_out = _side_offset(q1[i, j] - p[fi], axis[fi])
            g = np.minimum(_gain(directivity, off_in), _gain(directivity, off_out))
            keep = g >= min_directivity
            fi, q1k, q2k = fi[keep], q1[i, j][keep], q2[i, j][keep]
            # Line of sight along all three legs (the middle one vanishes at a right angle).
            blocked = _crossed(p[fi], q1k, a, b) | _crossed(q1k, q2k, a, b) | _crossed(q2k, p[fi], a, b)
            frames.append(fi[~blocked])
            sides.append(side[keep][~blocked])
            halves.append(half[i, j][keep][~blocked])
    return np.concatenate(frames), np.concatenate(sides), np.concatenate(halves)


def specular_first_ranges(plate, positions, angles, directivity, min_directivity, max_range):
    """Geometric first specular return per side, from image sources of order 1 and 2.

    First order: the nearest foot point of :func:`specular_points` on that side. Second
    order: the double bounce between two boundary segments that meet at a corner with
    less than 180 deg of material (both reflection points on their segments, each leg
    in sight through the plate, the directions to both reflection points in the beam;
    the side is that of the arrival direction). At a 90 deg corner the reflection
    points merge into the corner and the range is the corner distance; at a material
    angle alpha it is ``rho * sin(alpha)`` for a centre ``rho`` from the corner. Higher
    orders and pairs of segments not sharing a vertex are left out (weaker returns).

    Parameters
    ----------
    plate, positions, angles, directivity, min_directivity, max_range
        As in :func:`specular_points`: Plate, (n, 2) [m], (n,) [rad], callable,
        float, float [m].

    Returns
    -------
    (n, 2) ndarray of float [m]
        Columns [minus, plus]: half the round-trip path of the earliest return, the
        range a pseudo pulse-echo reports; NaN where nothing returns within
        ``max_range`` (and for centres off the plate).
    """
    p, axis, on, boundary, dmin, rmax = _specular(plate, positions, angles, directivity, min_directivity, max_range)
    a, b, _ = boundary
    out = np.full((len(p), 2), np.nan)
    sp = _seen_feet(p, axis, on, a, b, directivity, dmin, rmax)
    np.fmin.at(out, (sp.frame, sp.side.astype(np.int64)), sp.distance)
    frame, side, half = _double_bounces(p, axis, on, boundary, directivity, dmin, rmax)
    np.fmin.at(out, (frame, side.astype(np.int64)), half)
    return out


def specular_range_fit(first, specular):
    """``range_fit_nmse_specular`` and ``range_detection_rate_specular``.

    Parameters
    ----------
    first : (n, 2) array_like of float [m]
        Each side's first echo range [minus, plus]; NaN where there is none.
    specular : (n, 2) array_like of float [m]
        :func:`specular_first_ranges` for the same frames.

    Returns
    -------
    dict
        ``range_fit_nmse_specular``: :func:`gwmap.evaluate.range_fit_nmse` with the
        specular ranges as reference, over (frame, side) where both are finite (None
        when undefined); ``range_detection_rate_specular``: share of the (frame, side)
        with a specular reference that have an estimate (None when none has one).
    """
    est = np.asarray(first, dtype=float)
    ref = np.asarray(specular, dtype=float)
    if est.shape != ref.shape:
        raise GwmapError(f"specular_range_fit: first-echo shape {est.shape} and specular shape {ref.shape} differ")
    has_ref = np.isfinite(ref)
    return {
        "range_fit_nmse_specular": range_fit_nmse(ref, est),
        "range_detection_rate_specular": range_detection_rate(est[has_ref]),
    }
