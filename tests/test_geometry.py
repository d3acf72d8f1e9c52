"""Tests of gwmap.geometry on hand-made plates whose answers are known by construction."""

import math

import numpy as np
import pytest

from gwmap.errors import ScenarioError
from gwmap.geometry import Plate, WallLoss, polygon_from_points
from gwmap.mapping.grid import GridSpec

MM = 1e-3
D = 0.010


def sq(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) * MM


SQUARE = Plate(sq(0, 0, 100, 100), D)
HOLED = Plate(sq(0, 0, 100, 100), D, holes=(sq(20, 30, 40, 60),), wall_loss=(WallLoss(sq(60, 10, 90, 30), 0.005),))
# concave: an L of two 40 mm wide arms
L_SHAPE = Plate(np.array([[0, 0], [100, 0], [100, 40], [40, 40], [40, 100], [0, 100]]) * MM, D)
GRID = GridSpec((-5 * MM, -5 * MM), 1 * MM, (110, 110))  # cell centres at half millimetres


def test_rasterise_square_and_hole_cell_by_cell():
    t = SQUARE.rasterise(GRID)
    assert t.shape == (110, 110)
    # cells with centres inside [0, 100] mm: indices 5..104 on both axes, exactly
    expect = np.zeros((110, 110))
    expect[5:105, 5:105] = D
    np.testing.assert_array_equal(t, expect)
    t = HOLED.rasterise(GRID)
    expect[5 + 30 : 5 + 60, 5 + 20 : 5 + 40] = 0.0  # the hole (rows are y, columns x)
    expect[5 + 10 : 5 + 30, 5 + 60 : 5 + 90] = 0.005  # the wall loss
    np.testing.assert_array_equal(t, expect)


def test_rasterise_rotated_plate_keeps_area_and_membership():
    rot, shift = math.radians(30), np.array([0.3, -0.2])
    moved = HOLED.transformed(rot, shift)
    grid = GridSpec((0.2, -0.25), 0.5 * MM, (400, 400))
    t = moved.rasterise(grid)
    area = 100 * 100 - 20 * 30  # mm^2
    # staircase error: at most half a cell along each boundary (perimeter 400 + 100 mm)
    assert abs(np.count_nonzero(t) * 0.25 - area) < 0.5 * 0.5 * 500
    wl = np.count_nonzero(t == 0.005) * 0.25
    assert abs(wl - 30 * 20) < 0.5 * 0.5 * 100
    # every cell centre is solid in the moved plate iff its pre-image is solid in the original
    c, s = math.cos(rot), math.sin(rot)
    pts = grid.cell_centres().reshape(-1, 2)
    back = (pts - shift) @ np.array([[c, -s], [s, c]])  # inverse rotation (row vectors)
    np.testing.assert_array_equal(moved.contains(pts), HOLED.contains(back))
    np.testing.assert_array_equal(moved.thickness_at(pts), HOLED.thickness_at(back))


def test_contains_and_thickness_at():
    pts = np.array([[50, 50], [30, 45], [75, 20], [-1, 50], [150, 150], [10, 99]]) * MM
    np.testing.assert_array_equal(HOLED.contains(pts), [True, False, True, False, False, True])
    np.testing.assert_array_equal(HOLED.thickness_at(pts), [D, 0.0, 0.005, 0.0, 0.0, D])
    assert HOLED.contains(pts.reshape(2, 3, 2)).shape == (2, 3)


@pytest.mark.parametrize("origin, angle_deg, expect_mm", [
    ((50, 50), 0, 50), ((50, 50), 90, 50), ((50, 50), 180, 50), ((50, 50), -90, 50),
    ((50, 50), 45, 50 * math.sqrt(2)), ((25, 10), 0, 75), ((25, 10), 180, 25), ((25, 10), 270, 10),
])
def test_ray_distances_in_a_square(origin, angle_deg, expect_mm):
    r = SQUARE.ray_distances([np.array(origin) * MM], [math.radians(angle_deg)])
    assert r.shape == (1,)
    assert r[0] == pytest.approx(expect_mm * MM, abs=1e-12)


def test_ray_distances_stop_at_holes_and_concave_edges():
    o = np.array([[10, 45], [10, 45], [30, 20], [30, 20], [70, 45], [20, 70], [70, 20], [20, 20]]) * MM
    a = np.radians([0, 180, 90, 0, 180, 0, 90, 45])
    expect = np.array([10, 10, 10, 70, 30, 20, 20, 20 * math.sqrt(2)]) * MM
    got = HOLED.ray_distances(o[:5], a[:5])
    np.testing.assert_allclose(got, expect[:5], atol=1e-12)
    got = L_SHAPE.ray_distances(o[5:], a[5:])
    np.testing.assert_allclose(got, expect[5:], atol=1e-12)


def test_ray_distances_nan_off_the_plate_and_in_holes():
    o = np.array([[-10, 50], [30, 45], [70, 70]]) * MM
    r = L_SHAPE.ray_distances(o, np.zeros(3))
    assert np.isnan(r[0]) and np.isnan(r[2])
    r = HOLED.ray_distances(o[:2], np.zeros(2))
    assert np.all(np.isnan(r))


def test_ray_distances_invariant_under_rotation_and_translation():
    rng = np.random.default_rng(0)
    o = rng.uniform(0, 100, (200, 2)) * MM
    a = rng.uniform(-np.pi, np.pi, 200)
    rot, shift = math.radians(37), np.array([1.5, -0.25])
    c, s = math.cos(rot), math.sin(rot)
    o2 = o @ np.array([[c, s], [-s, c]]) + shift
    r1 = HOLED.ray_distances(o, a)
    r2 = HOLED.transformed(rot, shift).ray_distances(o2, a + rot)
    np.testing.assert_array_equal(np.isnan(r1), np.isnan(r2))
    ok = ~np.isnan(r1)
    assert ok.sum() > 150
    np.testing.assert_allclose(r2[ok], r1[ok], atol=1e-9)


def test_footprint_inside():
    # 60 x 20 mm footprint (EMAT length x aperture)
    assert SQUARE.footprint_inside((50 * MM, 50 * MM), 0.0, 30 * MM, 10 * MM)
    assert not SQUARE.footprint_inside((25 * MM, 50 * MM), 0.0, 30 * MM, 10 * MM)  # 5 mm past x = 0
    assert SQUARE.footprint_inside((25 * MM, 50 * MM), math.pi / 2, 30 * MM, 10 * MM)  # turned along y
    assert not HOLED.footprint_inside((50 * MM, 45 * MM), 0.0, 30 * MM, 10 * MM)  # over the hole
    # rotated by 45 deg near a corner: the corners of the rectangle decide
    half_diag = math.hypot(30, 10)
    inside = (half_diag + 0.5) / math.sqrt(2) * MM
    assert SQUARE.footprint_inside((40 * MM, 40 * MM), math.radians(45), 30 * MM, 10 * MM)
    assert not SQUARE.footprint_inside((inside - 5 * MM, 50 * MM), math.radians(45), 30 * MM, 10 * MM)
    assert not L_SHAPE.footprint_inside((60 * MM, 30 * MM), math.pi / 2, 30 * MM, 10 * MM)


def test_transformed_moves_everything_rigidly():
    rot, shift = math.pi / 2, np.array([1.0, 2.0])
    m = HOLED.transformed(rot, shift)
    assert m.thickness == D
    assert m.polygon.area == pytest.approx(HOLED.polygon.area, rel=1e-12)
    xmin, ymin, xmax, ymax = m.bounds
    np.testing.assert_allclose([xmin, ymin, xmax, ymax], [1.0 - 0.1, 2.0, 1.0, 2.1], atol=1e-12)
    # the hole at x 20..40, y 30..60 mm goes to x -60..-30, y 20..40 (then shifted)
    np.testing.assert_allclose(m.holes[0].min(axis=0), shift + np.array([-60, 20]) * MM, atol=1e-12)
    np.testing.assert_allclose(m.wall_loss[0].polygon.max(axis=0), shift + np.array([-10, 90]) * MM, atol=1e-12)
    assert m.wall_loss[0].thickness == 0.005
    assert len(m.boundary_rings()) == 2
    # the inverse transform gives the original back
    r_inv = np.array([[math.cos(-rot), -math.sin(-rot)], [math.sin(-rot), math.cos(-rot)]])
    back = m.transformed(-rot, -(r_inv @ shift))
    np.testing.assert_allclose(back.outline, HOLED.outline, atol=1e-12)


def test_either_orientation_and_closing_point():
    ccw = sq(0, 0, 10, 10)
    for pts in (ccw, ccw[::-1], np.vstack([ccw, ccw[:1]])):
        poly = polygon_from_points(pts, "plate.outline_mm")
        assert poly.area == pytest.approx(1e-4, rel=1e-12)
        assert poly.exterior.is_ccw
    assert Plate(ccw[::-1], D).polygon.area == pytest.approx(Plate(ccw, D).polygon.area, rel=1e-12)


@pytest.mark.parametrize("pts, words", [
    (np.array([[0, 0], [10, 10], [10, 0], [0, 10]]) * MM, "simple"),  # bow tie
    (np.array([[0, 0], [10, 0]]) * MM, "3"),
    (np.zeros((0, 2)), "3"),
    (np.array([[0, 0], [5, 0], [10, 0]]) * MM, "plate.outline_mm"),  # collinear: no area
    (np.array([[0, 0], [10, 0], [np.nan, 10]]) * MM, "finite"),
    (np.array([0.0, 1.0, 2.0]), "points"),
])
def test_polygon_errors_name_the_field(pts, words):
    with pytest.raises(ScenarioError, match="plate.outline_mm") as info:
        polygon_from_points(pts, "plate.outline_mm")
    assert words in str(info.value)
