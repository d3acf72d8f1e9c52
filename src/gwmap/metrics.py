"""The measures of a map and its ranges against the true plate (DESIGN.md section 4).

:func:`measure` computes every key of ``metrics.json`` that needs the truth (None for
measured data without a plate) from the scans, the map result (echoes, estimates,
occupancy, probe) and the scenario. Truth is evaluated where the robot really was:
under ``robot.pose_noise`` the scan file holds the believed poses, and the true
ones come from the scenario's frame plan.
"""

from types import SimpleNamespace

import numpy as np

from .estimation import axis_confirmed, on_axis_ranges
from .evaluate import edge_metrics, free_metrics, range_detection_rate, range_fit_nmse, reference_ranges
from .evaluate import wall_loss_measures
from .observable import corner_recall, observable_edge_metrics, specular_first_ranges, specular_points, specular_range_fit

__all__ = ["METRIC_KEYS", "measure", "true_track"]

#: keys every metrics.json has (null where they cannot be computed)
METRIC_KEYS = (
    "range_fit_nmse",
    "range_detection_rate",
    "range_fit_nmse_first_echo",
    "range_detection_rate_first_echo",
    "range_fit_nmse_axis",
    "range_detection_rate_axis",
    "range_fit_nmse_specular",
    "range_detection_rate_specular",
    "edge_precision",
    "edge_recall",
    "edge_f1",
    "edge_tolerance_mm",
    "observable_fraction",
    "edge_recall_observable",
    "edge_f1_observable",
    "corner_recall",
    "chamfer_mm",
    "free_precision",
    "free_recall",
    "wall_loss_regions",
    "wall_loss_detection_rate",
    "wall_loss_false_regions",
    "wall_loss_iou",
    "wall_loss_thickness_error_mm",
    "n_scans",
    "n_echoes",
    "frames_skipped",
    "resolution_mm",
    "model",
    "wall_time_s",
    "gwmap_version",
)

_TRUTH_KEYS = ("range_fit_nmse", "range_fit_nmse_first_echo", "range_fit_nmse_axis", "range_fit_nmse_specular",
               "range_detection_rate_specular", "edge_precision", "edge_recall", "edge_f1", "chamfer_mm",
               "observable_fraction", "edge_recall_observable", "edge_f1_observable", "corner_recall", "free_precision",
               "free_recall")  # fmt: skip


def true_track(scenario, scans):
    """Where the EMAT really was: ``probe_positions`` (n, 2) [m] and ``probe_angles``
    (n,) [rad] of the scans, or of the scenario's true frame plan under pose noise."""
    robot = getattr(scenario, "robot", None)
    if robot is None or getattr(robot, "pose_noise", None) is None:
        return scans
    from .simulate.base import frame_plan

    plan = frame_plan(scenario)
    idx = np.asarray(scans.frame_index, dtype=np.int64)
    return SimpleNamespace(probe_positions=plan.positions[idx], probe_angles=plan.angles[idx], poses=plan.poses[idx])


def _range_measures(out, scenario, scans, result, track):
    first = result.echoes.first_ranges()
    axis = axis_confirmed(first, scans, result.half_beam)
    est = result.on_axis if result.on_axis is not None else on_axis_ranges(
        result.echoes, np.full(len(result.echoes), np.nan), scans, result.half_beam)  # fmt: skip
    out["range_detection_rate"] = range_detection_rate(est)
    out["range_detection_rate_first_echo"] = range_detection_rate(first)
    out["range_detection_rate_axis"] = range_detection_rate(axis)
    if scenario is None:
        return
    ref = reference_ranges(scenario.plate, track)
    out["range_fit_nmse"] = range_fit_nmse(ref, est)
    out["range_fit_nmse_first_echo"] = range_fit_nmse(ref, first)
    out["range_fit_nmse_axis"] = range_fit_nmse(ref, axis)
    spec = specular_first_ranges(scenario.plate, track.probe_positions, track.probe_angles, result.directivity,
                                 _min_directivity(scenario), result.max_range)  # fmt: skip
    out.update(specular_range_fit(first, spec))


def _min_directivity(scenario):
    return scenario.mapping.min_directivity


def _edge_measures(out, scenario, result, track, tolerance):
    plate = scenario.plate
    # a wall-loss boundary is neither a hit nor a false positive of the edge layer
    occ = ignore_near(result.occupancy, [w.polygon for w in plate.wall_loss], plate.boundary, tolerance)
    em = edge_metrics(occ, plate.boundary, tolerance=tolerance)
    out.update({k: em[k] for k in ("edge_precision", "edge_recall", "edge_f1", "chamfer_mm")})
    out["n_occupied"] = em.get("n_occupied")
    feet = specular_points(plate, track.probe_positions, track.probe_angles, result.directivity,
                           _min_directivity(scenario), result.max_range).foot  # fmt: skip
    ob = observable_edge_metrics(occ, plate, feet, tolerance, edge_precision=em["edge_precision"])
    out.update({k: ob[k] for k in ("observable_fraction", "edge_recall_observable", "edge_f1_observable")})
    out["corner_recall"] = corner_recall(occ, plate, track.probe_positions, result.max_range, tolerance=tolerance)
    out.update(free_metrics(result.occupancy, plate.polygon))


def measure(scenario, scans, result, tolerance=5e-3) -> dict:
    """Every truth and range measure of one mapped scan set.

    Parameters
    ----------
    scenario : Scenario or None  the truth (None: measured data, truth keys null)
    scans : ScanSet
    result : MapResult  (gwmap.pipeline) echoes, on-axis ranges, occupancy, beam
    tolerance : float  edge tolerance [m]

    Returns
    -------
    dict  ``range_*``, ``edge_*``, ``observable_fraction``, ``corner_recall``,
    ``chamfer_mm``, ``free_precision``, ``free_recall`` (DESIGN.md section 4; ``*_first_echo``: the raw first echo of
    each side, the reference work's estimator; ``*_axis``: first echoes confirmed
    by the range rate alone; ``*_specular``: first echoes against the geometric
    first specular return inside the beam)
    """
    out = {k: None for k in _TRUTH_KEYS}
    out["edge_tolerance_mm"] = tolerance * 1e3
    track = true_track(scenario, scans) if scenario is not None else scans
    _range_measures(out, scenario, scans, result, track)
    if scenario is not None:
        _edge_measures(out, scenario, result, track, tolerance)
    out.update(_wall_loss(scenario, result))
    return out


def ignore_near(occupancy, polygons, boundary, tolerance):
    """The occupancy with the occupied cells within ``tolerance`` of a polygon's
    boundary (and not of ``boundary``) set to unknown (log-odds 0).

    Parameters
    ----------
    occupancy : OccupancyMap
    polygons : sequence of (m, 2) array_like [m]  e.g. the wall-loss regions
    boundary : shapely geometry  the true edges (cells near them are kept)
    tolerance : float  [m]
    """
    if not polygons:
        return occupancy
    import shapely
    from shapely.geometry import MultiLineString, Polygon

    from .mapping.grid import OccupancyMap

    lines = MultiLineString([np.asarray(Polygon(p).exterior.coords) for p in polygons])
    g = occupancy.grid
    iy, ix = np.nonzero(occupancy.log_odds > 0)
    if len(iy) == 0:
        return occupancy
    pts = shapely.points(g.origin[0] + (ix + 0.5) * g.resolution, g.origin[1] + (iy + 0.5) * g.resolution)
    drop = (shapely.distance(pts, lines) <= tolerance) & (shapely.distance(pts, boundary) > tolerance)
    lo = np.array(occupancy.log_odds, dtype=float, copy=True)
    lo[iy[drop], ix[drop]] = 0.0
    return OccupancyMap(lo, g)


def _wall_loss(scenario, result):
    """The ``wall_loss_*`` keys (null where they cannot be computed)."""
    wl = getattr(result, "wall_loss", None)
    layer = wl.layer if wl is not None else None
    probe = getattr(result, "probe", None)
    plate = scenario.plate if scenario is not None else None
    if probe is not None and probe.mode_order and probe.shear_velocity:
        dc = probe.mode_order * probe.shear_velocity / (2 * probe.frequency)
    elif scenario is not None:
        t = scenario.transducer
        dc = t.mode.order * scenario.material.shear_velocity / (2 * t.frequency)
    else:
        dc = None
    return wall_loss_measures(plate, layer, dc)
