"""Tests of gwmap.evaluate: hand-made maps and ranges with answers known by construction."""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import GeometryCollection, LinearRing, LineString, MultiLineString, Point, Polygon, box

from gwmap.errors import GwmapError
from gwmap.evaluate import (
    _distance_to_segments,
    _segments_of,
    edge_metrics,
    range_detection_rate,
    range_fit_nmse,
    sample_boundary,
)
from gwmap.mapping.grid import GridSpec, OccupancyMap

RES = 1e-3  # 1 mm cells
OCC, FREE = 4.0, -4.0  # log-odds: p = 0.982 (occupied), 0.018 (free)


def _map(grid, occupied):
    """OccupancyMap with log-odds OCC where ``occupied`` (ny, nx) is True, FREE elsewhere."""
    return OccupancyMap(np.where(occupied, OCC, FREE), grid)


# ---------------------------------------------------------------------- range fit


def test_nmse_perfect_fit_is_one():
    ref = np.array([[0.10, 0.25], [0.31, 0.07]])
    assert range_fit_nmse(ref, ref.copy()) == pytest.approx(1.0, abs=1e-15)


def test_nmse_mean_prediction_is_zero():
    ref = np.array([0.10, 0.25, 0.31, 0.07])
    assert range_fit_nmse(ref, np.full(4, ref.mean())) == pytest.approx(0.0, abs=1e-12)


def test_nmse_hand_computed_three_values():
    # ref mean 2: SST = 1 + 0 + 1 = 2; SSE = 0 + 0 + 1 = 1 -> 1 - 1/2.
    assert range_fit_nmse([1.0, 2.0, 3.0], [1.0, 2.0, 4.0]) == pytest.approx(0.5, rel=1e-15)


def test_nmse_can_be_negative():
    # SST = 2, SSE = 4 + 0 + 4 = 8 -> 1 - 4 = -3.
    assert range_fit_nmse([1.0, 2.0, 3.0], [3.0, 2.0, 1.0]) == pytest.approx(-3.0, rel=1e-15)


def test_nmse_excludes_missing_estimates_and_undefined_references():
    ref = np.array([1.0, 2.0, 3.0, 7.0, np.nan])
    est = np.array([1.0, 2.0, 4.0, np.nan, 9.0])
    # Only the first three pairs count: the hand-computed 0.5 again, not polluted by 7 or 9.
    assert range_fit_nmse(ref, est) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize(
    "ref, est",
    [
        ([1.0, 2.0], [np.nan, 2.0]),  # one comparable entry
        ([], []),
        ([0.3, 0.3, 0.3], [0.2, 0.3, 0.4]),  # zero variance of the reference
    ],
)
def test_nmse_undefined_is_none(ref, est):
    assert range_fit_nmse(ref, est) is None


def test_nmse_shape_mismatch_raises():
    with pytest.raises(GwmapError, match="shape"):
        range_fit_nmse(np.zeros(3), np.zeros(4))


def test_detection_rate():
    est = np.array([[0.1, np.nan], [np.nan, np.nan], [0.3, 0.2]])
    assert range_detection_rate(est) == pytest.approx(0.5)
    assert range_detection_rate(np.array([])) is None
    assert range_detection_rate(np.full(3, np.nan)) == 0.0


# ------------------------------------------------------------------ boundary samples


def _max_gap(samples):
    return float(np.max(np.hypot(*np.diff(samples, axis=0).T)))


def test_sample_square_includes_corners_and_respects_spacing():
    square = box(0.0, 0.0, 0.010, 0.010)
    s = sample_boundary(square, 3e-3)
    # 10 mm sides cut into 4 pieces of 2.5 mm: 4 samples per side, no repeated start.
    assert s.shape == (16, 2)
    for corner in [(0, 0), (0.010, 0), (0.010, 0.010), (0, 0.010)]:
        assert np.min(np.hypot(*(s - corner).T)) < 1e-15
    closed = np.vstack([s, s[:1]])
    assert _max_gap(closed) == pytest.approx(2.5e-3, rel=1e-12)
    assert len(np.unique(np.round(s, 12), axis=0)) == len(s)


def test_sample_open_line_has_both_ends():
    s = sample_boundary(LineString([(0, 0), (0.025, 0)]), 1e-3)
    assert s.shape == (26, 2)  # 25 mm in 1 mm steps, not 27 from rounding
    np.testing.assert_allclose(s[:, 0], np.arange(26) * 1e-3, atol=1e-15)


def test_sample_polygon_with_hole_covers_both_rings():
    plate = box(0, 0, 0.2, 0.1).difference(Point(0.1, 0.05).buffer(0.01))
    s = sample_boundary(plate, 2e-3)
    d = shapely.distance(shapely.points(s), plate.boundary)
    assert np.max(d) < 1e-12
    on_hole = np.abs(np.hypot(s[:, 0] - 0.1, s[:, 1] - 0.05) - 0.01) < 1e-3
    assert 20 < np.count_nonzero(on_hole) < len(s) - 100


@pytest.mark.parametrize(
    "geometry",
    [
        MultiLineString([[(0, 0), (0.01, 0)], [(0, 0.01), (0.01, 0.01)]]),
        GeometryCollection([LineString([(0, 0), (0.01, 0)]), LineString([(0, 0.01), (0.01, 0.01)])]),
        GeometryCollection([MultiLineString([[(0, 0), (0.01, 0)], [(0, 0.01), (0.01, 0.01)]])]),
    ],
)
def test_sample_collections(geometry):
    s = sample_boundary(geometry, 1e-3)
    assert s.shape == (22, 2)
    assert set(np.round(s[:, 1], 9)) == {0.0, 0.01}


def test_sample_ring_and_empty():
    ring = LinearRing([(0, 0), (0.004, 0), (0.004, 0.003)])
    s = sample_boundary(ring, 1e-3)
    assert _max_gap(np.vstack([s, s[:1]])) <= 1e-3 + 1e-15
    assert sample_boundary(LineString(), 1e-3).shape == (0, 2)


@pytest.mark.parametrize("spacing", [0.0, -1e-3, float("nan"), float("inf")])
def test_sample_bad_spacing(spacing):
    with pytest.raises(GwmapError, match="spacing"):
        sample_boundary(box(0, 0, 1, 1), spacing)


def test_sample_rejects_non_geometry():
    with pytest.raises(GwmapError, match="shapely geometry"):
        sample_boundary([(0, 0), (1, 1)], 0.1)


# ------------------------------------------------------------------------- distances


def test_exact_distance_matches_geos_including_medial_axis():
    # A plate with a hole, queried everywhere including the hole's centre and the
    # plate's mid-lines, where many boundary parts are (nearly) equidistant and the
    # k-nearest certification must fall back to wider searches.
    plate = box(0, 0, 0.3, 0.2).difference(Point(0.15, 0.1).buffer(0.02))
    rng = np.random.default_rng(7)
    pts = np.vstack([
        rng.uniform(-0.05, 0.35, (4000, 2)),
        [[0.15, 0.1], [0.15, 0.05], [0.1, 0.1], [0.15, 0.1 + 1e-9]],
    ])
    got = _distance_to_segments(pts, _segments_of(plate), 1e-3)
    want = shapely.distance(shapely.points(pts), plate.boundary)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("x_step", [0.1e-3, 0.01e-3])
def test_exact_distance_when_nearest_samples_lie_on_a_farther_line(x_step):
    # The point is 0.1 mm from a coarsely sampled segment (samples 1 mm apart, the
    # nearest 0.51 mm away) and 0.2 mm from a finely polygonised line whose vertices
    # crowd the point: its nearest samples all belong to the wrong line. The answer
    # must still be 0.1 mm (with 0.01 mm vertices even 32 neighbours are not enough
    # and the GEOS fallback decides).
    near = LineString([(-5e-3, 0.0), (5e-3, 0.0)])
    xs = np.arange(-5e-3, 5e-3 + x_step / 2, x_step)
    far = LineString(np.stack([xs, np.full_like(xs, 0.3e-3)], axis=-1))
    p = np.array([[0.5e-3, 0.1e-3]])
    got = _distance_to_segments(p, _segments_of(MultiLineString([near, far])), 1e-3)
    assert got[0] == pytest.approx(0.1e-3, rel=1e-12)


# ------------------------------------------------------------------------------ edges


def test_edges_on_boundary_through_centres_are_perfect():
    grid = GridSpec((0.0, 0.0), RES, (20, 30))
    xc, yc = grid.x_centres(), grid.y_centres()
    # Rectangle whose sides run through the centres of rows 2, 17 and columns 3, 26.
    outline = box(xc[3], yc[2], xc[26], yc[17])
    occupied = np.zeros(grid.shape, dtype=bool)
    occupied[[2, 17], 3:27] = True
    occupied[2:18, [3, 26]] = True
    m = edge_metrics(_map(grid, occupied), outline, tolerance=1e-4)
    assert m["n_occupied"] == 2 * 24 + 2 * 14
    assert m["edge_precision"] == 1.0
    assert m["edge_recall"] == 1.0
    assert m["edge_f1"] == 1.0
    assert m["chamfer_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["edge_tolerance_mm"] == pytest.approx(0.1)


def test_chamfer_of_shifted_line_is_the_shift():
    # Occupied row 5, columns 2..27; the true edge runs d = 0.3 mm above their centres,
    # over exactly the same x span, so every cell is d from the edge and every edge
    # sample (1 mm apart, starting on a cell centre) is d from a cell: Chamfer = d
    # exactly, up to rounding (tolerance 1e-9 relative).
    grid = GridSpec((0.0, 0.0), RES, (10, 30))
    xc, yc = grid.x_centres(), grid.y_centres()
    d = 0.3e-3
    edge = LineString([(xc[2], yc[5] + d), (xc[27], yc[5] + d)])
    occupied = np.zeros(grid.shape, dtype=bool)
    occupied[5, 2:28] = True
    m = edge_metrics(_map(grid, occupied), edge, tolerance=0.5e-3)
    assert m["chamfer_mm"] == pytest.approx(0.3, rel=1e-9)
    assert m["edge_precision"] == 1.0 and m["edge_recall"] == 1.0
    # With a tolerance below the shift nothing matches, in either direction.
    m = edge_metrics(_map(grid, occupied), edge, tolerance=0.2e-3)
    assert m["edge_precision"] == 0.0 and m["edge_recall"] == 0.0 and m["edge_f1"] == 0.0
    assert m["chamfer_mm"] == pytest.approx(0.3, rel=1e-9)


def _two_rows_map():
    """Edge y = 0 from x = -10 mm to 30 mm; 10 cells at y = 4 mm (x = 0..9 mm) and 5 at y = 6 mm."""
    grid = GridSpec((-0.5e-3, -0.5e-3), RES, (10, 12))  # centre of [iy, ix] is (ix, iy) mm
    occupied = np.zeros(grid.shape, dtype=bool)
    occupied[4, 0:10] = True
    occupied[6, 0:5] = True
    edge = LineString([(-10e-3, 0.0), (30e-3, 0.0)])
    return _map(grid, occupied), edge


def test_precision_counts_cells_within_tolerance():
    occ, edge = _two_rows_map()
    assert edge_metrics(occ, edge, tolerance=5e-3)["edge_precision"] == pytest.approx(10 / 15)
    assert edge_metrics(occ, edge, tolerance=3e-3)["edge_precision"] == 0.0
    assert edge_metrics(occ, edge, tolerance=7e-3)["edge_precision"] == 1.0


def test_recall_and_f1_hand_computed():
    occ, edge = _two_rows_map()
    m = edge_metrics(occ, edge, tolerance=4.5e-3)
    # 41 edge samples at x = -10..30 mm; a sample at x is within 4.5 mm of the row
    # y = 4 mm (x = 0..9) iff its x-gap is <= sqrt(4.5^2 - 4^2) = 2.06 mm: x = -2..11,
    # 14 samples. The y = 6 mm row is never within 4.5 mm.
    precision, recall = 10 / 15, 14 / 41
    assert m["edge_precision"] == pytest.approx(precision)
    assert m["edge_recall"] == pytest.approx(recall)
    assert m["edge_f1"] == pytest.approx(2 * precision * recall / (precision + recall))
    assert m["n_occupied"] == 15
    # Chamfer: cells -> edge (10 * 4 + 5 * 6) / 15 mm; samples -> cells by brute force.
    samples = np.stack([np.arange(-10, 31) * 1e-3, np.zeros(41)], axis=-1)
    iy, ix = np.nonzero(occ.probability > 0.65)
    cells = np.stack([ix * 1e-3, iy * 1e-3], axis=-1)
    to_cells = np.min(np.hypot(*(samples[:, None, :] - cells[None]).transpose(2, 0, 1)), axis=1)
    want = 0.5 * ((10 * 4 + 5 * 6) / 15 + to_cells.mean() * 1e3)
    assert m["chamfer_mm"] == pytest.approx(want, rel=1e-9)


def test_empty_map():
    grid = GridSpec((0.0, 0.0), RES, (8, 8))
    m = edge_metrics(_map(grid, np.zeros(grid.shape, dtype=bool)), box(0, 0, 0.008, 0.008))
    assert m == {
        "edge_precision": None,
        "edge_recall": 0.0,
        "edge_f1": 0.0,
        "chamfer_mm": None,
        "edge_tolerance_mm": 5.0,
        "n_occupied": 0,
    }


def test_threshold_is_strict():
    grid = GridSpec((0.0, 0.0), RES, (4, 4))
    lo = np.full(grid.shape, FREE)
    lo[1, 1] = 0.0  # p = 0.5 exactly: not above a threshold of 0.5
    lo[2, 2] = 1e-6  # p just above 0.5
    m = edge_metrics(OccupancyMap(lo, grid), box(0, 0, 0.004, 0.004), occupied_threshold=0.5)
    assert m["n_occupied"] == 1


def test_polygon_boundary_includes_hole():
    # Occupied cells on the hole's rim only: all precise, recall = the hole's share of the boundary.
    grid = GridSpec((0.0, 0.0), RES, (100, 100))
    plate = box(0, 0, 0.1, 0.1).difference(Point(0.05, 0.05).buffer(0.01))
    c = grid.cell_centres()
    rim = np.abs(np.hypot(c[..., 0] - 0.05, c[..., 1] - 0.05) - 0.01) < 0.6e-3
    m = edge_metrics(_map(grid, rim), plate, tolerance=1e-3)
    assert m["edge_precision"] == 1.0
    hole_share = (2 * math.pi * 0.01) / (2 * math.pi * 0.01 + 0.4)
    assert m["edge_recall"] == pytest.approx(hole_share, abs=0.02)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"tolerance": 0.0}, "tolerance"), ({"tolerance": float("nan")}, "tolerance"),
     ({"occupied_threshold": 1.0}, "occupied_threshold"), ({"occupied_threshold": 0.0}, "occupied_threshold")],
)
def test_edge_metrics_bad_parameters(kwargs, match):
    grid = GridSpec((0.0, 0.0), RES, (4, 4))
    with pytest.raises(GwmapError, match=match):
        edge_metrics(_map(grid, np.ones(grid.shape, dtype=bool)), box(0, 0, 0.004, 0.004), **kwargs)


def test_edge_metrics_empty_boundary_raises():
    grid = GridSpec((0.0, 0.0), RES, (4, 4))
    with pytest.raises(GwmapError, match="boundary is empty"):
        edge_metrics(_map(grid, np.ones(grid.shape, dtype=bool)), Polygon())


def test_edge_metrics_matches_brute_force_on_random_map():
    grid = GridSpec((-0.01, -0.01), 2e-3, (70, 90))
    plate = box(0, 0, 0.16, 0.12).difference(Point(0.08, 0.06).buffer(0.015))
    rng = np.random.default_rng(3)
    occupied = rng.random(grid.shape) < 0.2
    m = edge_metrics(_map(grid, occupied), plate, tolerance=3e-3)
    c = grid.cell_centres()[occupied]
    d_cells = shapely.distance(shapely.points(c), plate.boundary)
    s = sample_boundary(plate, grid.resolution)
    d_samples = np.min(np.hypot(*(s[:, None, :] - c[None]).transpose(2, 0, 1)), axis=1)
    assert m["edge_precision"] == pytest.approx(np.mean(d_cells <= 3e-3), abs=1e-12)
    assert m["edge_recall"] == pytest.approx(np.mean(d_samples <= 3e-3), abs=1e-12)
    assert m["chamfer_mm"] == pytest.approx(0.5e3 * (d_cells.mean() + d_samples.mean()), rel=1e-12)
