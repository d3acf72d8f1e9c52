"""Robot paths inside a generated plate: a loop or a lawnmower, per seed.

A path is kept at a clearance from every edge and hole by construction: the
plate (outline minus holes) is eroded by the clearance, and the path runs only
inside the eroded region (on its boundary or across it). The clearance is the
radius of the circle about the EMAT centre that holds its magnet rows and both
receivers, plus a margin (:func:`gwmap.suite.generate.emat_clearance_mm`), so
the EMAT fits at every pose *for any wave-axis direction and any heading*: the
path, and with it the plate's poses, depend on neither the scan step nor the
directions, and a study of those compares like with like.

Millimetres throughout: paths go into the scenario file.
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.ops import substring

from .plates import plate_polygon

__all__ = ["PATH_KINDS", "eroded_region", "loop_path", "lawnmower_path", "generate_path"]

#: path kinds, drawn with equal probability
PATH_KINDS = ("loop", "lawnmower")
#: tolerance [mm] of the loop's ring simplification; the clearance margin
#: (:data:`gwmap.suite.generate.CLEARANCE_MARGIN_MM`) is several times this
SIMPLIFY_MM = 1.0
#: segments per quarter circle of the erosion: the chords of a 60 mm arc then
#: sit at most 60 (1 - cos(45/16 deg)) = 0.07 mm inside it
QUAD_SEGS = 16
#: range [mm] of the lawnmower's line spacing: about one to two beam widths of
#: the EMAT at 100 mm range, so neighbouring runs overlap in what they see
SPACING_MM = (80.0, 140.0)
#: range [mm] of a loop's extra inset beyond the clearance (varies how far the
#: walls are from the path, as the built-in scenarios do: 100-130 mm)
LOOP_INSET_MM = (0.0, 60.0)
#: smallest region area [mm^2] worth a path (a 60 mm square)
MIN_AREA_MM2 = 3600.0
_EPS = 1e-6


def eroded_region(plate, clearance_mm) -> Polygon | None:
    """The largest connected part of the plate eroded by ``clearance_mm``.

    Parameters
    ----------
    plate : dict  a scenario ``plate`` section (``outline_mm``, ``holes_mm``) [mm]
    clearance_mm : float  distance kept from every edge and hole [mm]

    Returns
    -------
    shapely Polygon or None
        None where nothing of at least :data:`MIN_AREA_MM2` is left.
    """
    region = plate_polygon(plate).buffer(-float(clearance_mm), quad_segs=QUAD_SEGS)
    parts = list(region.geoms) if isinstance(region, MultiPolygon) else [region]
    # largest area first; ties broken by position so the choice is deterministic
    parts = sorted((p for p in parts if not p.is_empty), key=lambda p: (-round(p.area, 6), p.bounds))
    if not parts or parts[0].area < MIN_AREA_MM2:
        return None
    return parts[0]


def loop_path(region) -> list:
    """The region's outer ring, simplified, as a closed path [[x, y], ...] [mm]."""
    ring = region.exterior.simplify(SIMPLIFY_MM, preserve_topology=True)
    pts = np.asarray(ring.coords)
    # start at the lowest-left vertex: the same loop whatever ring order shapely chose
    k = int(np.lexsort((pts[:-1, 0], pts[:-1, 1]))[0])
    pts = np.concatenate([pts[k:-1], pts[:k], pts[k:k + 1]])
    return _rounded(pts)


def _pieces(region, y, xmin, xmax):
    """Pieces of the line at ``y`` inside ``region``, sorted along x."""
    cut = region.intersection(LineString([(xmin - 1, y), (xmax + 1, y)]))
    geoms = getattr(cut, "geoms", [cut])
    lines = [g for g in geoms if isinstance(g, LineString) and g.length > 1.0]
    out = []
    for g in lines:
        c = np.asarray(g.coords)
        out.append(c[np.argsort(c[:, 0])][[0, -1]])
    return sorted(out, key=lambda c: c[0, 0])


def _ring_walk(region, a, b):
    """Points along the region's boundary ring holding both ``a`` and ``b``
    (the shorter way round), or None when no ring holds both."""
    for ring in [region.exterior, *region.interiors]:
        line = LineString(ring.coords)
        if line.distance(_pt(a)) > 1e-3 or line.distance(_pt(b)) > 1e-3:
            continue
        da, db, total = line.project(_pt(a)), line.project(_pt(b)), line.length
        fwd = _forward(line, da, db, total)
        back = _forward(line, db, da, total)[::-1]
        return fwd if (db - da) % total <= (da - db) % total else back
    return None


def _forward(line, d0, d1, total):
    if d1 >= d0:
        return np.asarray(substring(line, d0, d1).coords)
    return np.concatenate([np.asarray(substring(line, d0, total).coords), np.asarray(substring(line, 0, d1).coords)])


def _pt(xy):
    return Point(float(xy[0]), float(xy[1]))


def _connect(region, covered, a, b):
    """Points from ``a`` to ``b`` that stay in the region, or None."""
    if covered.covers(LineString([a, b])):
        return np.asarray([a, b])
    return _ring_walk(region, a, b)


def lawnmower_path(region, spacing_mm, angle_deg) -> list | None:
    """Back-and-forth runs ``spacing_mm`` apart at ``angle_deg``, clipped to the region.

    Runs are joined by a straight segment where it stays in the region, else
    along the region's boundary; a run that cannot be joined is left out.

    Parameters
    ----------
    region : shapely Polygon [mm]
    spacing_mm : float  distance between runs [mm]
    angle_deg : float  direction of the runs [deg, counter-clockwise from +x]

    Returns
    -------
    list of [x, y] [mm], or None where fewer than two runs fit
    """
    local = affinity.rotate(region, -angle_deg, origin=(0, 0))
    covered = local.buffer(_EPS)
    xmin, ymin, xmax, ymax = local.bounds
    n = max(2, int(round((ymax - ymin) / spacing_mm)))
    pts, runs = [], 0
    for i in range(n):
        pieces = _pieces(local, ymin + (ymax - ymin) * (i + 0.5) / n, xmin, xmax)
        if i % 2:
            pieces = [p[::-1] for p in pieces[::-1]]
        for piece in pieces:
            if pts:
                link = _connect(local, covered, pts[-1], piece[0])
                if link is None:
                    continue
                pts.extend(link[1:])
            else:
                pts.append(piece[0])
            pts.append(piece[1])
            runs += 1
    if runs < 2:
        return None
    back = affinity.rotate(LineString(pts), angle_deg, origin=(0, 0))
    return _rounded(np.asarray(back.coords))


def _rounded(pts):
    """[[x, y], ...] rounded to 0.1 mm with repeated points dropped."""
    out = []
    for x, y in np.asarray(pts, dtype=float):
        p = [float(f"{x:.1f}"), float(f"{y:.1f}")]
        if not out or p != out[-1]:
            out.append(p)
    return out


def _main_direction(region) -> float:
    """Direction [deg] of the long side of the region's minimum rotated rectangle:
    the runs go along the plate, as a crawler would drive them."""
    c = np.asarray(region.minimum_rotated_rectangle.exterior.coords)
    e = np.diff(c[:3], axis=0)
    long = e[int(np.argmax(np.hypot(e[:, 0], e[:, 1])))]
    return math.degrees(math.atan2(long[1], long[0])) % 180.0


def generate_path(plate, clearance_mm, seed, loop_inset_mm=None):
    """The path of one seed on ``plate``, ``clearance_mm`` from every edge and hole.

    The draws come from ``np.random.default_rng([seed, 1])``, a stream of its own,
    so the plate of a seed does not change when the path rules change.

    Parameters
    ----------
    plate : dict  a scenario ``plate`` section [mm]
    clearance_mm : float  smallest distance from the path to the plate's boundary [mm]
    seed : int
    loop_inset_mm : (float, float) or None
        Where given, always a loop, inset by a draw from this range beyond the
        clearance (the same stream's draw scaled, so the seed's other draws stay)

    Returns
    -------
    kind : str  ``"loop"`` or ``"lawnmower"`` (a loop where no lawnmower fits)
    path : list of [x, y] [mm], or None where the eroded plate is empty
    """
    rng = np.random.default_rng([int(seed), 1])
    kind = PATH_KINDS[int(rng.integers(len(PATH_KINDS)))]
    spacing = float(rng.uniform(*SPACING_MM))
    inset = float(rng.uniform(*LOOP_INSET_MM))
    if loop_inset_mm is not None:
        u = (inset - LOOP_INSET_MM[0]) / (LOOP_INSET_MM[1] - LOOP_INSET_MM[0])
        inset = loop_inset_mm[0] + u * (loop_inset_mm[1] - loop_inset_mm[0])
    region = eroded_region(plate, clearance_mm)
    if region is None:
        return "loop", None
    if kind == "lawnmower" and loop_inset_mm is None:
        path = lawnmower_path(region, spacing, _main_direction(region))
        if path is not None:
            return kind, path
    # a loop further in where that leaves room, else at the clearance itself
    inner = eroded_region(plate, clearance_mm + inset) or region
    return "loop", loop_path(inner)
