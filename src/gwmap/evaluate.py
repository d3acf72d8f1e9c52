"""Measures of a map against the ground truth (DESIGN.md section 4).

The function and dictionary-key names are the keys of ``metrics.json``:

- :func:`range_fit_nmse` -- the reference paper's goodness of fit of the ranges;
- :func:`range_detection_rate` -- share of (pose, direction, side) with an estimate;
- :func:`edge_metrics` -- ``edge_precision``, ``edge_recall``, ``edge_f1``,
  ``chamfer_mm``, ``edge_tolerance_mm``, ``n_occupied`` of an occupancy map against
  the true plate boundary;
- :func:`free_metrics` -- ``free_precision``, ``free_recall`` of the cells the map
  calls free against the solid plate.

Everything is SI inside (m); only the ``*_mm`` outputs are in millimetres, as their
names say.
"""

import math

import numpy as np
import shapely
from scipy.spatial import cKDTree

from .errors import GwmapError
from .mapping.grid import FREE_P, OccupancyMap
from .units import to_mm

__all__ = ["range_fit_nmse", "range_detection_rate", "sample_boundary", "edge_metrics", "free_metrics", "reference_ranges",
           "wall_loss_measures", "WALL_LOSS_KEYS"]

#: the wall-loss keys of metrics.json (DESIGN.md section 4)
WALL_LOSS_KEYS = ("wall_loss_regions", "wall_loss_detection_rate", "wall_loss_false_regions", "wall_loss_iou",
                  "wall_loss_thickness_error_mm")  # fmt: skip

# Relative slack when counting how many equal steps of at most ``spacing`` cover a
# length, so that a length that is an exact multiple of the spacing up to rounding
# (25 mm / 1 mm = 25.000000000000004) is not split into one step too many.
_STEP_SLACK = 1e-9

# Nearest boundary samples examined per point in the exact distance search, pass by
# pass: a few neighbours certify the result for most points cheaply (about 98 % with
# 4), a wider search settles nearly all the rest, GEOS the remainder
# (see _distance_to_segments).
_K_CANDIDATES = (4, 32)


# --------------------------------------------------------------------------- ranges


def range_fit_nmse(reference, estimate):
    """Goodness of fit of estimated ranges, MATLAB's classic NMSE fit.

    ``1 - sum((ref - est)^2) / sum((ref - mean(ref))^2)`` over the entries where both
    ``reference`` and ``estimate`` are finite: 1 is a perfect fit, 0 is no better than
    predicting the mean of the reference, and it is unbounded below.

    Parameters
    ----------
    reference : ndarray of float, any shape [m]
        True range of each (pose, direction, side): the distance from the EMAT centre
        along the wave axis to the first plate boundary. NaN where undefined.
    estimate : ndarray of float, same shape as ``reference`` [m]
        Estimated range; NaN where there is no estimate.

    Returns
    -------
    float or None
        The fit, or None when fewer than two entries can be compared or the compared
        reference ranges are all equal (the fit is undefined then).
    """
    ref = np.asarray(reference, dtype=float)
    est = np.asarray(estimate, dtype=float)
    if ref.shape != est.shape:
        raise GwmapError(f"range_fit_nmse: reference shape {ref.shape} and estimate shape {est.shape} differ")
    both = np.isfinite(ref) & np.isfinite(est)
    ref, est = ref[both], est[both]
    # An exact equality test rather than a variance threshold: identical values give a
    # rounding-sized variance from the computed mean, which would make the ratio huge.
    if ref.size < 2 or np.all(ref == ref[0]):
        return None
    sse = np.sum((ref - est) ** 2)
    sst = np.sum((ref - ref.mean()) ** 2)
    return float(1.0 - sse / sst)


def range_detection_rate(estimate):
    """Share of (pose, direction, side) entries that have a range estimate.

    Parameters
    ----------
    estimate : ndarray of float, any shape [m]
        Estimated ranges; NaN (or any non-finite value) means no estimate.

    Returns
    -------
    float or None
        Finite entries / all entries, in [0, 1]; None when ``estimate`` is empty.
    """
    est = np.asarray(estimate, dtype=float)
    if est.size == 0:
        return None
    return float(np.count_nonzero(np.isfinite(est)) / est.size)


# ------------------------------------------------------------------------- boundary


_MULTI = (
    shapely.GeometryType.MULTIPOINT,
    shapely.GeometryType.MULTILINESTRING,
    shapely.GeometryType.MULTIPOLYGON,
    shapely.GeometryType.GEOMETRYCOLLECTION,
)


def _collect(geometry, lines, points):
    """Append the ring/line coordinates and point coordinates of ``geometry``."""
    kind = shapely.get_type_id(geometry)
    if kind in _MULTI:
        # Collections may nest (a GeometryCollection holding a MultiPolygon).
        for part in shapely.get_parts(geometry):
            _collect(part, lines, points)
    elif kind == shapely.GeometryType.POLYGON:
        if not geometry.is_empty:
            for ring in [geometry.exterior, *geometry.interiors]:
                lines.append(shapely.get_coordinates(ring))
    elif kind in (shapely.GeometryType.LINESTRING, shapely.GeometryType.LINEARRING):
        lines.append(shapely.get_coordinates(geometry))
    elif kind == shapely.GeometryType.POINT:
        points.append(shapely.get_coordinates(geometry))


def _lines_of(geometry):
    """Coordinate arrays of the linear parts of a geometry, and point coordinates.

    Returns
    -------
    lines : list of (n_i, 2) ndarray of float [m]
        One per LineString or LinearRing (polygons contribute their rings), repeated
        consecutive vertices removed.
    points : (p, 2) ndarray of float [m]
        Coordinates of any Point parts (a boundary may be given as bare points).
    """
    if not isinstance(geometry, shapely.Geometry):
        raise GwmapError(f"boundary must be a shapely geometry, got {type(geometry).__name__}")
    lines, points = [], []
    _collect(geometry, lines, points)
    cleaned = []
    for xy in lines:
        if len(xy) == 0:
            continue
        keep = np.ones(len(xy), dtype=bool)
        keep[1:] = np.any(np.diff(xy, axis=0) != 0.0, axis=1)
        cleaned.append(xy[keep])
    pts = np.concatenate(points, axis=0) if points else np.empty((0, 2))
    return cleaned, pts.reshape(-1, 2)


def _check_spacing(spacing):
    spacing = float(spacing)
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise GwmapError(f"boundary sample spacing={spacing!r} m must be a positive length")
    return spacing


def _subdivide(a, b, h, include_end):
    """Samples along segments a-b (s, 2) [m], each cut into equal pieces of at most ``h``.

    Returns the (m, 2) sample coordinates, the (m,) index of the segment each belongs
    to and the (s,) piece length of each segment [m]. Every segment contributes its
    start; its end too if ``include_end``.
    """
    seg_len = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    n_pieces = np.maximum(1, np.ceil(seg_len / h * (1.0 - _STEP_SLACK)).astype(np.int64))
    per_seg = n_pieces + 1 if include_end else n_pieces
    owner = np.repeat(np.arange(len(a)), per_seg)
    first = np.repeat(np.cumsum(per_seg) - per_seg, per_seg)
    t = (np.arange(len(owner)) - first) / n_pieces[owner]
    return a[owner] + t[:, None] * (b - a)[owner], owner, seg_len / n_pieces


def _sample_line(xy, spacing):
    """(m, 2) samples along one polyline (n, 2) [m], at most ``spacing`` apart."""
    if len(xy) == 1:
        return xy
    samples, _, _ = _subdivide(xy[:-1], xy[1:], spacing, include_end=False)
    if np.array_equal(xy[0], xy[-1]):
        return samples  # a ring's end is its start, already sampled
    return np.concatenate([samples, xy[-1:]], axis=0)


def sample_boundary(boundary, spacing):
    """Points along a boundary, at most ``spacing`` apart, vertices included.

    Each straight segment between consecutive vertices is cut into the fewest equal
    pieces no longer than ``spacing``, so every vertex (every corner) is a sample and
    the samples are evenly spread along each segment. Where the geometry's own
    vertices are closer than ``spacing`` (a finely polygonised hole) the samples are
    as dense as its vertices. Closed rings do not repeat their start point.

    Parameters
    ----------
    boundary : shapely geometry
        LineString, LinearRing, MultiLineString, Polygon or MultiPolygon (their rings:
        outline and holes), or a GeometryCollection of these; Point parts are taken as
        they are.
    spacing : float
        Largest distance between consecutive samples along the boundary [m] (a piece
        may exceed it by 1e-9 relative, so that a length that is a whole number of
        spacings up to rounding is not cut into one piece too many).

    Returns
    -------
    (m, 2) ndarray of float
        Sample coordinates [m], ordered along each part; (0, 2) for an empty geometry.
    """
    spacing = _check_spacing(spacing)
    lines, points = _lines_of(boundary)
    parts = [_sample_line(xy, spacing) for xy in lines] + [points]
    return np.concatenate(parts, axis=0).reshape(-1, 2)


def _segments_of(boundary):
    """(s, 2, 2) straight segments [m] of the linear parts of ``boundary``.

    Point parts become zero-length segments, which the distance formula handles.
    """
    lines, points = _lines_of(boundary)
    segs = [np.stack([xy[:-1], xy[1:]], axis=1) for xy in lines if len(xy) > 1]
    segs += [np.stack([xy, xy], axis=1) for xy in lines if len(xy) == 1]
    segs.append(np.stack([points, points], axis=1))
    return np.concatenate(segs, axis=0).reshape(-1, 2, 2)


def _point_segment_distance(points, a, b):
    """Exact distance [m] from points (..., 2) to segments a-b (..., 2), broadcast."""
    ab = b - a
    ap = points - a
    ab2 = np.sum(ab * ab, axis=-1)
    # Zero-length segments (points) project onto their start.
    t = np.divide(np.sum(ap * ab, axis=-1), ab2, out=np.zeros_like(ab2), where=ab2 > 0.0)
    t = np.clip(t, 0.0, 1.0)
    foot = a + t[..., None] * ab
    return np.hypot(points[..., 0] - foot[..., 0], points[..., 1] - foot[..., 1])


def _distance_to_segments(points, segments, h):
    """Exact distance [m] from each point to the nearest of ``segments``, vectorised.

    Every segment is sampled at most ``h`` apart (ends included) and the samples put in
    a k-d tree. Each point's k nearest samples name candidate segments; the exact
    distance ``d`` to the nearest candidate is certainly the true minimum when the k-th
    sample lies at ``r_k >= sqrt(d^2 + h^2 / 4)``: any segment closer than ``d`` has its
    nearest point within ``h / 2`` (along the segment) of one of its samples, hence a
    sample within ``sqrt(d^2 + h^2 / 4)`` of the point, which would be among the k
    nearest. Points that fail the test (near the medial axis of two boundary parts)
    are searched again with more neighbours, and the last few resolved by GEOS.

    Parameters
    ----------
    points : (n, 2) ndarray of float [m]
    segments : (s, 2, 2) ndarray of float [m], s >= 1
    h : float
        Sample spacing along the segments [m]; any positive value gives the exact
        answer, it only trades tree size against certification rate.

    Returns
    -------
    (n,) ndarray of float [m]
    """
    a, b = segments[:, 0], segments[:, 1]
    # Both ends of every segment are its own samples: the certification argument needs
    # each point of a segment within h / 2 of a sample owned by that same segment.
    samples, owner, piece = _subdivide(a, b, h, include_end=True)
    h_max = float(np.max(piece))
    tree = cKDTree(samples)
    d = np.empty(len(points))
    todo = np.arange(len(points))
    for k in _K_CANDIDATES:
        k = min(k, len(samples))
        r, idx = tree.query(points[todo], k=k, workers=-1)
        r, idx = r.reshape(len(todo), k), idx.reshape(len(todo), k)
        cand = owner[idx]  # (n, k) segment owning each neighbouring sample
        d[todo] = _point_segment_distance(points[todo, None, :], a[cand], b[cand]).min(axis=1)
        if k == len(samples):
            return d  # every sample, hence every segment, was a candidate
        certain = r[:, -1] ** 2 >= d[todo] ** 2 + 0.25 * h_max**2
        todo = todo[~certain]
        if todo.size == 0:
            return d
    which, dist = shapely.STRtree(shapely.linestrings(segments)).query_nearest(
        shapely.points(points[todo]), return_distance=True, all_matches=False
    )
    d[todo[which[0]]] = dist
    return d


# ---------------------------------------------------------------------------- edges


def edge_metrics(occupancy, boundary, tolerance=5e-3, occupied_threshold=0.65):
    """Edge precision, recall, F1 and Chamfer distance of a map against the true boundary.

    Occupied cells are those with ``probability > occupied_threshold`` (nav2's
    occupied_thresh by default), represented by their centres. The true boundary is
    sampled every map resolution with :func:`sample_boundary`.

    - ``edge_precision``: share of occupied cells within ``tolerance`` of the boundary
      (exact distance to its segments).
    - ``edge_recall``: share of boundary samples within ``tolerance`` of an occupied
      cell centre.
    - ``edge_f1``: harmonic mean of the two; 0 when both are 0.
    - ``chamfer_mm``: mean of the two directed mean distances (occupied cells ->
      boundary, boundary samples -> occupied cells) [mm].

    "Within" includes the tolerance itself.

    Parameters
    ----------
    occupancy : OccupancyMap
        Map on an (ny, nx) grid.
    boundary : shapely geometry
        True plate boundary in the map frame [m] (see :func:`sample_boundary` for the
        geometry types; a Polygon stands for its outline and holes).
    tolerance : float
        Edge tolerance [m], 5 mm by default.
    occupied_threshold : float
        Probability above which a cell counts as occupied, in (0, 1).

    Returns
    -------
    dict
        ``edge_precision`` (float or None: None when no cell is occupied),
        ``edge_recall`` (float), ``edge_f1`` (float), ``chamfer_mm`` (float or None:
        None when no cell is occupied), ``edge_tolerance_mm`` (float),
        ``n_occupied`` (int).
    """
    if not isinstance(occupancy, OccupancyMap):
        raise GwmapError(f"edge_metrics needs an OccupancyMap, got {type(occupancy).__name__}")
    tolerance = float(tolerance)
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise GwmapError(f"edge tolerance={tolerance!r} m must be a positive length")
    occupied_threshold = float(occupied_threshold)
    if not 0.0 < occupied_threshold < 1.0:
        raise GwmapError(f"occupied_threshold={occupied_threshold!r} must lie strictly between 0 and 1")

    grid = occupancy.grid
    samples = sample_boundary(boundary, grid.resolution)
    if len(samples) == 0:
        raise GwmapError("edge_metrics: the true boundary is empty; give the plate outline")

    iy, ix = np.nonzero(occupancy.probability > occupied_threshold)
    result = {"edge_tolerance_mm": to_mm(tolerance), "n_occupied": int(iy.size)}
    if iy.size == 0:
        result.update(edge_precision=None, edge_recall=0.0, edge_f1=0.0, chamfer_mm=None)
        return result

    # Only the occupied centres are built, not the whole (ny, nx, 2) centre array.
    cells = np.stack([grid.x_centres()[ix], grid.y_centres()[iy]], axis=-1)
    d_cells = _distance_to_segments(cells, _segments_of(boundary), grid.resolution)
    d_samples, _ = cKDTree(cells).query(samples, k=1, workers=-1)

    precision = float(np.mean(d_cells <= tolerance))
    recall = float(np.mean(d_samples <= tolerance))
    f1 = 0.0 if precision + recall == 0.0 else 2.0 * precision * recall / (precision + recall)
    chamfer = 0.5 * (float(np.mean(d_cells)) + float(np.mean(d_samples)))
    result.update(edge_precision=precision, edge_recall=recall, edge_f1=float(f1), chamfer_mm=to_mm(chamfer))
    return result


def free_metrics(occupancy, solid, free_threshold=FREE_P):
    """How far the free cells of a map can be trusted to be plate: a robot plans on them.

    - ``free_precision``: share of the cells with ``probability < free_threshold``
      whose centre lies on the solid plate (not off its outline, not in a hole);
    - ``free_recall``: those cells' area over the solid plate's area inside the grid.

    Parameters
    ----------
    occupancy : OccupancyMap  on an (ny, nx) grid
    solid : shapely Polygon  the solid plate in the map frame [m] (outline minus holes)
    free_threshold : float  in (0, 1)

    Returns
    -------
    dict  ``free_precision`` (None when no cell is free), ``free_recall`` (None when the
        plate does not meet the grid)
    """
    g = occupancy.grid
    iy, ix = np.nonzero(occupancy.probability < float(free_threshold))
    inside = shapely.contains_xy(solid, g.x_centres()[ix], g.y_centres()[iy])
    x0, x1, y0, y1 = g.extent
    area = shapely.intersection(solid, shapely.box(x0, y0, x1, y1)).area
    return {"free_precision": float(np.mean(inside)) if len(iy) else None,
            "free_recall": float(np.sum(inside) * g.resolution**2 / area) if area > 0 else None}  # fmt: skip


def reference_ranges(plate, scans):
    """Distance from each EMAT centre along -axis and +axis to the first boundary.

    The ``ref`` of :func:`range_fit_nmse` (DESIGN.md section 4).

    Parameters
    ----------
    plate : Plate  the true geometry
    scans : ScanSet  probe positions (n, 2) [m] and wave-axis angles (n,) [rad]

    Returns
    -------
    (n, 2) ndarray of float [m], columns [minus, plus] side
    """
    return np.stack(
        [plate.ray_distances(scans.probe_positions, scans.probe_angles + np.pi), plate.ray_distances(scans.probe_positions, scans.probe_angles)],
        axis=1,
    )


# ---------------------------------------------------------------------------- wall loss


def _inside(polygon, grid):
    """(ny, nx) bool: cells whose centre lies inside ``polygon`` ((m, 2) [m])."""
    ny, nx = grid.shape
    h = grid.resolution
    yy, xx = np.mgrid[0:ny, 0:nx]
    return shapely.contains_xy(shapely.Polygon(polygon), grid.origin[0] + (xx + 0.5) * h, grid.origin[1] + (yy + 0.5) * h)


def wall_loss_measures(plate, layer, cutoff_thickness) -> dict:
    """The wall-loss measures of a flagged layer against the true regions.

    True regions are the plate's ``wall_loss`` regions thinner than the cutoff
    thickness d_c of the primary excitation; a flagged region that overlaps none
    (a shallow region's included) is a false region.

    Parameters
    ----------
    plate : Plate or None  the truth (None: only the flagged regions are listed)
    layer : WallLossLayer or None  (``regions`` (ny, nx) int labels, ``grid``,
        ``region_info`` with ``thickness`` [m] and ``thickness_bound`` [m])
    cutoff_thickness : float or None  d_c [m]

    Returns
    -------
    dict  ``wall_loss_regions`` (true regions below d_c), ``wall_loss_detection_rate``,
    ``wall_loss_false_regions``, ``wall_loss_iou``, ``wall_loss_thickness_error_mm``
    (median |estimate - truth| over detected regions with an estimate), and
    ``wall_loss_table`` (per true region: thickness, area, detected, estimate, bound)
    and ``wall_loss_flagged`` (per flagged region) where known; null where not computable
    """
    out = {k: None for k in WALL_LOSS_KEYS}
    true = [] if plate is None or cutoff_thickness is None else [w for w in plate.wall_loss if w.thickness < cutoff_thickness]
    if plate is not None and cutoff_thickness is not None:
        out["wall_loss_regions"] = len(true)
    if layer is None:
        return out
    regions = np.asarray(layer.regions)
    info = {r.label: r for r in layer.region_info}
    out["wall_loss_flagged"] = [{"area_mm2": r.area * 1e6, "centroid_mm": [to_mm(r.centroid[0]), to_mm(r.centroid[1])],
                                 "thickness_mm": None if not math.isfinite(r.thickness) else to_mm(r.thickness),
                                 "thickness_bound_mm": to_mm(r.thickness_bound), "n_echoes": r.n_echoes}
                                for r in layer.region_info]  # fmt: skip
    if plate is None or cutoff_thickness is None:
        return out
    masks = [_inside(w.polygon, layer.grid) for w in true]
    union = np.zeros(regions.shape, bool)
    for m in masks:
        union |= m
    flagged = regions > 0
    labels = [int(v) for v in np.unique(regions[flagged])]
    out["wall_loss_false_regions"] = sum(1 for v in labels if not union[regions == v].any())
    table, errors, hits = [], [], 0
    for w, m in zip(true, masks):
        over = [int(v) for v in np.unique(regions[m & flagged])]
        est = [info[v].thickness for v in over if v in info and math.isfinite(info[v].thickness)]
        hits += bool(over)
        e = float(np.median(est)) if est else None
        if e is not None:
            errors.append(abs(e - w.thickness))
        table.append({"thickness_mm": to_mm(w.thickness), "area_mm2": float(shapely.Polygon(w.polygon).area) * 1e6,
                      "detected": bool(over), "estimated_mm": None if e is None else to_mm(e),
                      "bound_mm": to_mm(max((info[v].thickness_bound for v in over if v in info), default=cutoff_thickness))
                      if over else None})  # fmt: skip
    for w in plate.wall_loss:  # shallow regions: listed, never to be flagged
        if w.thickness >= cutoff_thickness:
            m = _inside(w.polygon, layer.grid)
            table.append({"thickness_mm": to_mm(w.thickness), "area_mm2": float(shapely.Polygon(w.polygon).area) * 1e6,
                          "detected": bool((m & flagged).any()), "estimated_mm": None, "bound_mm": None, "shallow": True})  # fmt: skip
    out["wall_loss_table"] = table
    if true:
        out["wall_loss_detection_rate"] = hits / len(true)
    inter, uni = int((flagged & union).sum()), int((flagged | union).sum())
    out["wall_loss_iou"] = inter / uni if uni else None
    out["wall_loss_thickness_error_mm"] = float(to_mm(np.median(errors))) if errors else None
    return out
