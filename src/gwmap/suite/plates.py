"""Plates drawn from a seed: outlines of many kinds with 0-3 through-holes.

Everything here is in millimetres, the unit of the scenario file these plates
are written into (the suite builds scenario text, the file edge of gwmap).
Every draw comes from ``np.random.default_rng(seed)``, in a fixed order, so a
seed is a plate on every machine and NumPy version that keeps the generator's
stream (NumPy promises that for ``default_rng``'s PCG64).
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

__all__ = [
    "OUTLINE_KINDS",
    "HOLE_KINDS",
    "HOLE_GAP_MM",
    "PLATE_THICKNESS_MM",
    "generate_plate",
    "plate_polygon",
]

#: outline kinds, drawn with equal probability
OUTLINE_KINDS = ("rectangle", "L", "T", "U", "trapezoid", "convex", "concave")
#: hole kinds, drawn with equal probability
HOLE_KINDS = ("rectangle", "circle", "slot", "triangle")
#: smallest gap [mm] between two holes and between a hole and the outline:
#: three EMAT apertures (20 mm), so no hole touches or nearly touches another
#: feature (two edges closer than the beam resolves would read as one). Where a
#: gap is narrower than a path needs (twice the clearance, ~110 mm) the path
#: goes round instead; :func:`_room_left` keeps room for it
HOLE_GAP_MM = 60.0
#: nominal thickness [mm]: the README's 10 mm plate, where SH1 at 227 kHz is well
#: above its 160 kHz cutoff (the suite varies the geometry, not the mode)
PLATE_THICKNESS_MM = 10.0
#: vertices of a circular hole (the README's "polygons of ~48 vertices")
CIRCLE_VERTICES = 48
#: smallest arm / bar width [mm] of L, T and U outlines: more than twice the
#: default EMAT clearance (~57 mm), so a path fits into every arm
MIN_ARM_MM = 150.0
#: clearance [mm] of the default EMAT's path (its footprint radius 41.7 mm and
#: the 10 mm margin of :mod:`gwmap.suite.generate`, rounded up): a hole is kept
#: only where the plate eroded by this stays one region with room for a path
PATH_CLEARANCE_MM = 55.0
#: share of the hole-free eroded area a plate's holes may take at most
MAX_HOLE_SHARE = 0.6
#: attempts to place one hole before giving up on it (deterministic per seed)
HOLE_TRIES = 200


def _rect(w, h):
    return [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]


def _outline_rectangle(rng):
    return _rect(rng.uniform(300, 800), rng.uniform(300, 800))


def _outline_L(rng):
    w, h = rng.uniform(400, 800, size=2)
    a = rng.uniform(max(MIN_ARM_MM, 0.3 * w), 0.65 * w)
    b = rng.uniform(max(MIN_ARM_MM, 0.3 * h), 0.65 * h)
    return [(0.0, 0.0), (w, 0.0), (w, b), (a, b), (a, h), (0.0, h)]


def _outline_T(rng):
    w, h = rng.uniform(450, 800, size=2)
    stem = rng.uniform(max(MIN_ARM_MM, 0.3 * w), 0.6 * w)
    bar = rng.uniform(max(MIN_ARM_MM, 0.3 * h), 0.55 * h)
    x0 = rng.uniform(0.1 * w, 0.9 * w - stem)  # the stem need not be centred
    return [(x0, 0.0), (x0 + stem, 0.0), (x0 + stem, h - bar), (w, h - bar), (w, h), (0.0, h), (0.0, h - bar), (x0, h - bar)]


def _outline_U(rng):
    w, h = rng.uniform(500, 800, size=2)
    base = rng.uniform(MIN_ARM_MM, 0.5 * h)
    notch = rng.uniform(100, w - 2 * MIN_ARM_MM)  # the gap between the arms
    left = rng.uniform(MIN_ARM_MM, w - notch - MIN_ARM_MM)
    return [(0.0, 0.0), (w, 0.0), (w, h), (left + notch, h), (left + notch, base), (left, base), (left, h), (0.0, h)]


def _outline_trapezoid(rng):
    w, h = rng.uniform(350, 800), rng.uniform(300, 700)
    top = w * rng.uniform(0.45, 0.9)
    shift = rng.uniform(0.0, w - top)
    return [(0.0, 0.0), (w, 0.0), (shift + top, h), (shift, h)]


def _star(rng, n, r_lo):
    """Vertices at sorted random angles, radii in [r_lo, 1] of an ellipse of
    axis ratio 0.5-1, scaled so the outline's longest extent (that of its
    minimum rotated rectangle) is 300-800 mm."""
    ratio, target = rng.uniform(0.5, 1.0), rng.uniform(300, 800)
    gaps = rng.uniform(0.6, 1.4, size=n)
    ang = np.cumsum(gaps) / gaps.sum() * 2 * math.pi + rng.uniform(0, 2 * math.pi)
    rad = rng.uniform(r_lo, 1.0, size=n)
    pts = np.column_stack([rad * np.cos(ang), ratio * rad * np.sin(ang)])
    return pts * (target / _extent(Polygon(pts).convex_hull))


def _extent(poly) -> float:
    """Longest side of the minimum rotated rectangle of ``poly``."""
    c = np.asarray(poly.minimum_rotated_rectangle.exterior.coords)
    return float(np.max(np.hypot(*np.diff(c[:3], axis=0).T)))


def _outline_convex(rng):
    pts = _star(rng, int(rng.integers(5, 10)), 0.85)
    hull = Polygon(pts).convex_hull
    return list(hull.exterior.coords)[:-1]


def _outline_concave(rng):
    # radii down to 0.55 of the ellipse dent the outline; each vertex keeps its
    # angular order, so the ring is simple (star-shaped about the centre)
    return [tuple(p) for p in _star(rng, int(rng.integers(7, 13)), 0.55)]


_OUTLINES = {
    "rectangle": _outline_rectangle,
    "L": _outline_L,
    "T": _outline_T,
    "U": _outline_U,
    "trapezoid": _outline_trapezoid,
    "convex": _outline_convex,
    "concave": _outline_concave,
}


def _hole_shape(kind, rng):
    """A hole polygon of ``kind`` centred near the origin [mm]."""
    if kind == "rectangle":
        poly = Polygon(_rect(*rng.uniform(30, 120, size=2)))
    elif kind == "circle":
        r = rng.uniform(15, 60)
        t = np.arange(CIRCLE_VERTICES) * 2 * math.pi / CIRCLE_VERTICES
        poly = Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)]))
    elif kind == "slot":
        length, width = rng.uniform(60, 160), rng.uniform(20, 50)
        # a stadium: a segment buffered by half the width, 13 vertices per end
        poly = LineString([(0, 0), (length - width, 0)]).buffer(width / 2, quad_segs=6)
    else:
        poly = _triangle(rng)
    poly = affinity.rotate(poly, rng.uniform(0, 180), origin="centroid")
    c = poly.centroid
    return affinity.translate(poly, -c.x, -c.y)


def _triangle(rng):
    """A triangle with sides of 50-130 mm and no angle below 25 deg (no slivers,
    whose tips the map could never resolve at 2 mm cells)."""
    while True:
        a, b = rng.uniform(50, 130, size=2)
        gamma = rng.uniform(math.radians(40), math.radians(110))
        pts = np.array([(0.0, 0.0), (a, 0.0), (b * math.cos(gamma), b * math.sin(gamma))])
        ang = []
        for i in range(3):
            u, v = pts[i - 1] - pts[i], pts[(i + 1) % 3] - pts[i]
            ang.append(math.acos(np.clip(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)), -1, 1)))
        if min(ang) >= math.radians(25):
            return Polygon(pts)


def _place_holes(rng, shell, n_holes):
    """Up to ``n_holes`` holes inside ``shell``, HOLE_GAP_MM from it and each other."""
    inner = shell.buffer(-HOLE_GAP_MM)
    holes, kinds = [], []
    if inner.is_empty:
        return holes, kinds
    xmin, ymin, xmax, ymax = inner.bounds
    free = shell.buffer(-PATH_CLEARANCE_MM).area
    for _ in range(n_holes):
        kind = HOLE_KINDS[int(rng.integers(len(HOLE_KINDS)))]
        shape = _hole_shape(kind, rng)
        for _ in range(HOLE_TRIES):
            cand = affinity.translate(shape, rng.uniform(xmin, xmax), rng.uniform(ymin, ymax))
            if inner.contains(cand) and all(cand.distance(h) >= HOLE_GAP_MM for h in holes) and _room_left(shell, holes + [cand], free):
                holes.append(cand)
                kinds.append(kind)
                break
    return holes, kinds


def _room_left(shell, holes, free):
    """Whether a path still fits with these holes: the plate eroded by
    PATH_CLEARANCE_MM keeps most of its area, nearly all of it in one part
    (so neither a loop nor a lawnmower leaves a cut-off part unvisited)."""
    region = shell.difference(unary_union(holes)).buffer(-PATH_CLEARANCE_MM)
    parts = getattr(region, "geoms", [region])
    largest = max((g.area for g in parts), default=0.0)
    return region.area >= (1 - MAX_HOLE_SHARE) * free and largest >= 0.95 * region.area


def _ring(poly):
    """Counter-clockwise vertex list [[x, y], ...] [mm] rounded to 0.1 mm, not closed."""
    coords = np.asarray(orient(poly, 1.0).exterior.coords)[:-1]
    return [[float(f"{x:.1f}"), float(f"{y:.1f}")] for x, y in coords]


def generate_plate(seed) -> dict:
    """The plate of one seed, in the scenario file's units.

    Parameters
    ----------
    seed : int
        Any non-negative integer; the same seed always gives the same plate.

    Returns
    -------
    dict
        ``kind`` (one of :data:`OUTLINE_KINDS`), ``rotation_deg`` (of the outline
        about its lower-left corner), ``hole_kinds`` (list of :data:`HOLE_KINDS`),
        ``thickness_mm``, ``outline_mm`` (list of [x, y] [mm], counter-clockwise,
        lower-left of the bounding box at (0, 0)) and ``holes_mm`` (list of such
        rings). The last three are the scenario's ``plate`` section.
    """
    rng = np.random.default_rng(seed)
    kind = OUTLINE_KINDS[int(rng.integers(len(OUTLINE_KINDS)))]
    shell = orient(Polygon(_OUTLINES[kind](rng)), 1.0)
    rotation = float(rng.uniform(0, 360))
    shell = affinity.rotate(shell, rotation, origin=(0, 0))
    xmin, ymin, _, _ = shell.bounds
    shell = Polygon(_ring(affinity.translate(shell, -xmin, -ymin)))
    holes, kinds = _place_holes(rng, shell, int(rng.integers(0, 4)))
    return {
        "kind": kind,
        "rotation_deg": round(rotation, 3),
        "hole_kinds": kinds,
        "thickness_mm": PLATE_THICKNESS_MM,
        "outline_mm": _ring(shell),
        "holes_mm": [_ring(h) for h in holes],
    }


def plate_polygon(plate) -> Polygon:
    """The solid region (outline minus holes) of a plate dict as a shapely polygon [mm].

    Parameters
    ----------
    plate : dict  with ``outline_mm`` and optional ``holes_mm`` (a scenario ``plate`` section)
    """
    holes = [np.asarray(h, dtype=float) for h in plate.get("holes_mm") or []]
    return Polygon(np.asarray(plate["outline_mm"], dtype=float), holes)

