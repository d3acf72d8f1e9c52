"""Wall-loss regions drawn for a suite plate (issue 12's generated plates).

A seed's plate and path (:mod:`gwmap.suite.plates`, :mod:`gwmap.suite.paths`)
get :data:`N_REGIONS` regions of reduced thickness, placed where the crawler
sees them and never stands on them. Millimetres, as the scenario file.

Variants (:data:`VARIANTS`):

* ``deep``: every other region below SH1's cutoff thickness (2.5-6.5 mm of the
  10 mm plate remaining, d_c = 7.05 mm at 227 kHz: to be flagged), the others
  shallow (8.0-9.2 mm: above d_c, must not be flagged);
* ``shallow``: every region shallow;
* ``none``: the same plate and path without regions (the baseline of the edge
  measures).

A region is a rectangle or an ellipse (compact corrosion, the layer's fill
assumes convex regions), :data:`SIZE_MM` across (at least 2 lambda of SH1,
40 mm, the issue's "larger than 2 lambda"), at any angle. It lies inside the
plate, :data:`EDGE_GAP_MM` from every edge, hole and other region (a lambda and
a half: its echoes are its own, not an edge's within the same pulse), and
between :data:`PATH_GAP_MM` of the path: beyond the EMAT's footprint radius
and the suite's 10 mm margin (41.7 + 10 mm, rounded up as
:data:`gwmap.suite.plates.PATH_CLEARANCE_MM`: the crawler never drives onto one)
and within 160 mm (the built-in scenarios' regions are 60-130 mm from the path;
a 40 mm face a few times further away falls inside few beams).

Small plates have room for fewer regions (on the test split's first 30 seeds,
14 plates hold two or more); ``benchmarks/wall_loss_suite.py`` takes the first
seeds of a split that hold at least two, a choice made on geometry alone.

Draws come from ``np.random.default_rng((seed, STREAM))``, a stream of its own, so
a seed's plate and path are unchanged, and ``deep``, ``shallow`` and ``none``
of one seed share their regions' places.
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import LineString, Polygon

from .plates import plate_polygon

__all__ = ["VARIANTS", "WALL_LOSS_INSET_MM", "N_REGIONS", "SIZE_MM", "EDGE_GAP_MM", "PATH_GAP_MM", "DEEP_MM", "SHALLOW_MM",
           "generate_wall_loss", "excitations_doc"]  # fmt: skip

#: the variants of a seed's regions (module notes)
VARIANTS = ("deep", "shallow", "none")
#: regions per plate, where they fit
N_REGIONS = 4
#: side lengths [mm] drawn for a region: (long side range, short side range)
SIZE_MM = ((45.0, 80.0), (40.0, 60.0))
#: gap [mm] to every edge, hole and other region
EDGE_GAP_MM = 30.0
#: distance [mm] from the path: (nearest, farthest)
PATH_GAP_MM = (55.0, 160.0)
#: remaining thickness [mm] of a deep region (below d_c) and of a shallow one
DEEP_MM = (2.5, 6.5)
SHALLOW_MM = (8.0, 9.2)
#: inset [mm] of the loop path beyond the EMAT's clearance on a wall-loss plate
#: (:func:`gwmap.suite.paths.generate_path`): room for a region between the path
#: and the outline, PATH_GAP_MM[0] + the shorter side + EDGE_GAP_MM = 125-145 mm
WALL_LOSS_INSET_MM = (80.0, 140.0)
#: draws per region before it is given up (deterministic per seed)
TRIES = 300
#: the rng stream of the regions (a seed's plate and path use the seed alone)
STREAM = 12
#: vertices of an elliptical region
ELLIPSE_VERTICES = 24


def _shape(rng) -> Polygon:
    """A region centred on the origin: a rectangle or an ellipse, at any angle."""
    a = rng.uniform(*SIZE_MM[0])
    b = rng.uniform(*SIZE_MM[1])
    if rng.uniform() < 0.5:
        poly = Polygon([(-a / 2, -b / 2), (a / 2, -b / 2), (a / 2, b / 2), (-a / 2, b / 2)])
    else:
        t = np.linspace(0.0, 2 * math.pi, ELLIPSE_VERTICES, endpoint=False)
        poly = Polygon(np.c_[a / 2 * np.cos(t), b / 2 * np.sin(t)])
    return affinity.rotate(poly, rng.uniform(0.0, 180.0), origin=(0, 0))


def generate_wall_loss(plate, path_mm, seed, variant) -> list:
    """The ``plate.wall_loss`` entries of one seed.

    Parameters
    ----------
    plate : dict  a scenario ``plate`` section (``outline_mm``, ``holes_mm``) [mm]
    path_mm : list of [x, y]  the robot's path [mm]
    seed : int
    variant : str  one of :data:`VARIANTS`

    Returns
    -------
    list of dict  ``{"polygon_mm": [[x, y], ...], "thickness_mm": t}``, at most
        :data:`N_REGIONS` (fewer where no place is left); empty for ``none``
    """
    if variant not in VARIANTS:
        raise ValueError(f"wall-loss variant {variant!r} is not one of {VARIANTS}")
    room = plate_polygon(plate).buffer(-EDGE_GAP_MM)
    if variant == "none" or room.is_empty:
        return []
    rng = np.random.default_rng((int(seed), STREAM))
    path = LineString(np.asarray(path_mm, float))
    placed, out = [], []
    x0, y0, x1, y1 = room.bounds
    for _ in range(N_REGIONS):
        deep = rng.uniform(*DEEP_MM)
        shallow = rng.uniform(*SHALLOW_MM)
        shape = _shape(rng)
        for _ in range(TRIES):
            cand = affinity.translate(shape, rng.uniform(x0, x1), rng.uniform(y0, y1))
            d = cand.distance(path)
            if not room.contains(cand) or not PATH_GAP_MM[0] <= d <= PATH_GAP_MM[1]:
                continue
            if any(cand.distance(p) < EDGE_GAP_MM for p in placed):
                continue
            placed.append(cand)
            thickness = deep if (variant == "deep" and len(out) % 2 == 0) else shallow
            ring = np.asarray(cand.exterior.coords)[:-1]
            out.append({"polygon_mm": [[round(float(x), 1), round(float(y), 1)] for x, y in ring],
                        "thickness_mm": round(float(thickness), 2)})  # fmt: skip
            break
    return out


def excitations_doc(transducer: dict) -> dict:
    """``transducer`` with SH1 at its frequency and SH0 at ``auto`` (the same EMAT
    period) in place of ``mode`` and ``frequency_khz`` (unchanged when it has
    ``excitations`` already)."""
    if "excitations" in transducer:
        return transducer
    out = {k: v for k, v in transducer.items() if k not in ("mode", "frequency_khz")}
    out["excitations"] = [{"mode": transducer.get("mode", "SH1"), "frequency_khz": transducer.get("frequency_khz", 227.0)},
                          {"mode": "SH0", "frequency_khz": "auto"}]  # fmt: skip
    return out
