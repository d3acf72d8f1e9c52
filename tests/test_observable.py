"""Tests of gwmap.observable on hand-made plates whose answers are known by construction."""

import math

import numpy as np
import pytest
from shapely.geometry import LineString

from gwmap.errors import GwmapError
from gwmap.evaluate import edge_metrics, sample_boundary
from gwmap.geometry import Plate
from gwmap.mapping.grid import GridSpec, OccupancyMap
from gwmap.observable import (
    _boundary,
    corner_recall,
    observable_edge_metrics,
    observable_fraction,
    observable_mask,
    plate_corners,
    specular_first_ranges,
    specular_points,
    specular_range_fit,
)
from gwmap.physics.emat import PPMEmat

D = 0.010  # plate thickness [m]; irrelevant to the geometry
OCC, FREE = 4.0, -4.0  # log-odds: p = 0.982 (occupied), 0.018 (free)


def cos2(a):
    """Simple normalised directivity: cos^2 of the offset inside +-90 deg."""
    return np.cos(a) ** 2 * (np.abs(a) < np.pi / 2)


def box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def circle(cx, cy, r, n=64):
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=-1)


RECT = Plate(box(0.0, 0.0, 0.6, 0.4), D)


def _map(plate, res, occupied_points=(), margin=0.01):
    """Map of ``plate``'s box, FREE except the cells holding ``occupied_points`` (k, 2)."""
    grid = GridSpec.covering(*plate.bounds, res, margin)
    lo = np.full(grid.shape, FREE)
    pts = np.asarray(occupied_points, dtype=float).reshape(-1, 2)
    if len(pts):
        iy, ix = grid.index_of(pts)
        lo[iy, ix] = OCC
    return OccupancyMap(lo, grid)


# ---------------------------------------------------------------- specular points


def test_path_parallel_to_a_wall_observes_exactly_its_foot_span():
    # Path along y = 0.1 from x = 0.15 to 0.35 (1 mm steps), wave axis along y (normal to
    # the bottom wall). The top wall (0.3 m) is beyond max_range, the side walls' feet lie
    # at 90 deg (D = 0): only the bottom wall's feet, x in [0.15, 0.35], are seen.
    h = 1e-3
    xs = np.linspace(0.15, 0.35, 201)
    pos = np.stack([xs, np.full_like(xs, 0.1)], axis=-1)
    sp = specular_points(RECT, pos, np.full(len(xs), np.pi / 2), cos2, 0.5, 0.2)
    assert len(sp) == len(xs)
    np.testing.assert_array_equal(sp.side, 0)  # bottom wall is on the minus side
    np.testing.assert_allclose(sp.distance, 0.1, atol=1e-12)
    np.testing.assert_allclose(sp.foot[:, 1], 0.0, atol=1e-12)

    samples = sample_boundary(RECT.boundary, h)
    mask = observable_mask(samples, sp.foot, h)
    seen = samples[mask]
    np.testing.assert_allclose(seen[:, 1], 0.0, atol=1e-12)  # only the bottom wall
    # within one boundary sample of the span [0.15, 0.35] ...
    assert seen[:, 0].min() >= 0.15 - h - 1e-12 and seen[:, 0].max() <= 0.35 + h + 1e-12
    # ... and all of the span
    on_span = (np.abs(samples[:, 1]) < 1e-12) & (samples[:, 0] >= 0.15 - 1e-12) & (samples[:, 0] <= 0.35 + 1e-12)
    assert np.all(mask[on_span])
    assert observable_fraction(samples, sp.foot, h) == pytest.approx(mask.sum() / len(samples), abs=0)
    assert 201 <= mask.sum() <= 203


def test_hole_behind_a_hole_is_shadowed():
    # Path x = 0.1, y in [0.2, 0.3], looking along x: a large front hole at x = 0.35 hides
    # the small rear hole at x = 0.65 behind it. The rear hole's far faces can never be
    # seen (their sight lines run through the rear hole itself); its near faces only
    # without the front hole.
    ys = np.linspace(0.2, 0.3, 51)
    pos = np.stack([np.full_like(ys, 0.1), ys], axis=-1)
    front, rear = circle(0.35, 0.25, 0.10), circle(0.65, 0.25, 0.04)
    tol = 2e-3
    for holes, near_seen in (((front, rear), False), ((rear,), True)):
        plate = Plate(box(0.0, 0.0, 1.0, 0.5), D, holes=holes)
        sp = specular_points(plate, pos, np.zeros(len(ys)), cos2, 0.5, 1.0)
        samples = sample_boundary(plate.boundary, 1e-3)
        on_rear = np.abs(np.hypot(samples[:, 0] - 0.65, samples[:, 1] - 0.25) - 0.04) < 1e-3
        mask = observable_mask(samples, sp.foot, tol)
        far = on_rear & (samples[:, 0] > 0.65)
        near = on_rear & (samples[:, 0] < 0.65)
        assert not mask[far].any()
        if near_seen:
            # feet on the near face at bearings within ~atan(0.05 / 0.51): a span of
            # about +-0.04 * 0.1 rad of arc around the axis, several samples
            assert mask[near].sum() >= 5
        else:
            assert not mask[near].any()


def test_beam_limit_excludes_a_foot_outside_the_beam():
    # Centre of the rectangle, axis at 50 deg: the side walls' feet lie 50 deg off the
    # axis (D = cos^2 50 = 0.413), the top/bottom walls' feet 40 deg off (D = 0.587).
    pos, ang = np.array([[0.3, 0.2]]), np.array([math.radians(50.0)])
    narrow = specular_points(RECT, pos, ang, cos2, 0.5, 1.0)
    np.testing.assert_allclose(sorted(map(tuple, narrow.foot)), [(0.3, 0.0), (0.3, 0.4)], atol=1e-12)
    np.testing.assert_allclose(narrow.directivity, math.cos(math.radians(40.0)) ** 2, rtol=1e-12)
    assert dict(zip(map(tuple, np.round(narrow.foot, 9)), narrow.side)) == {(0.3, 0.0): 0, (0.3, 0.4): 1}
    wide = specular_points(RECT, pos, ang, cos2, 0.4, 1.0)
    expect = [(0.0, 0.2), (0.3, 0.0), (0.3, 0.4), (0.6, 0.2)]
    np.testing.assert_allclose(sorted(map(tuple, wide.foot)), expect, atol=1e-12)
    # the right wall is not observable in the narrow beam, it is in the wide one
    samples = sample_boundary(RECT.boundary, 1e-3)
    right = np.abs(samples[:, 0] - 0.6) < 1e-12
    # (a tolerance between samples: the count does not hang on rounding at 5 mm)
    assert not observable_mask(samples, narrow.foot, 5.5e-3)[right].any()
    assert observable_mask(samples, wide.foot, 5.5e-3)[right].sum() == 11  # 0.195 ... 0.205


def _brute_force_feet(plate, pos, ang, directivity, dmin, rmax):
    """(frame, side, segment, distance) by loops and shapely, the slow obvious way."""
    a, b, _ = _boundary(plate)
    out = []
    for i, (p, th) in enumerate(zip(pos, ang)):
        axis = np.array([math.cos(th), math.sin(th)])
        for j in range(len(a)):
            e = b[j] - a[j]
            t = np.dot(p - a[j], e) / np.dot(e, e)
            if not 0.0 <= t <= 1.0:
                continue
            f = a[j] + t * e
            v = f - p
            d = float(np.hypot(*v))
            sgn = 1.0 if np.dot(v, axis) >= 0 else -1.0
            off = math.atan2(sgn * (axis[0] * v[1] - axis[1] * v[0]), sgn * np.dot(v, axis))
            # sight line pulled 1 nm back from the boundary it ends on
            if d <= rmax and directivity(np.array([off]))[0] >= dmin and plate.polygon.covers(LineString([p, f - 1e-9 * v / d])):
                out.append((i, int(sgn > 0), j, d))
    return sorted(out)


def test_specular_points_match_a_brute_force_reference():
    plate = Plate(
        box(0.0, 0.0, 0.8, 0.5), D, holes=(circle(0.25, 0.25, 0.06, 24), circle(0.55, 0.3, 0.05, 24), box(0.4, 0.05, 0.5, 0.12))
    )
    rng = np.random.default_rng(7)
    pts = rng.uniform([0.0, 0.0], [0.8, 0.5], size=(200, 2))
    pos = pts[plate.contains(pts)][:60]
    ang = rng.uniform(-np.pi, np.pi, len(pos))
    emat = PPMEmat(rows=6, period=0.01987, aperture=0.03, receiver_offset=0.02)
    k = 2.0 * np.pi / 0.01987

    def ppm(a):
        return emat.directivity(a, k)

    sp = specular_points(plate, pos, ang, ppm, 0.3, 0.45)
    ref = _brute_force_feet(plate, pos, ang, ppm, 0.3, 0.45)
    assert len(ref) > 50  # the comparison means something
    got = sorted(zip(sp.frame.tolist(), sp.side.tolist(), sp.segment.tolist(), sp.distance.tolist()))
    assert [g[:3] for g in got] == [r[:3] for r in ref]
    np.testing.assert_allclose([g[3] for g in got], [r[3] for r in ref], rtol=0, atol=1e-12)


# ----------------------------------------------------------- observable edge metrics


def test_observable_edge_metrics_judge_only_the_observable_span():
    xs = np.linspace(0.15, 0.35, 201)
    pos = np.stack([xs, np.full_like(xs, 0.1)], axis=-1)
    feet = specular_points(RECT, pos, np.full(len(xs), np.pi / 2), cos2, 0.5, 0.2).foot
    res, tol = 1e-3, 5.5e-3  # between samples, so the counts do not hang on rounding
    cells_x = np.arange(0.1405, 0.36, res)  # bottom-row cells, centres 0.5 mm off the wall
    full = _map(RECT, res, np.stack([cells_x, np.full_like(cells_x, 0.0005)], axis=-1))
    m = observable_edge_metrics(full, RECT, feet, tol)
    # observable: bottom-wall samples within 5.5 mm of the feet, x in [0.145, 0.355]
    assert m["n_observable"] == 211
    assert m["observable_fraction"] == pytest.approx(211 / 2000, abs=1e-12)
    assert m["edge_recall_observable"] == 1.0 and m["edge_f1_observable"] == 1.0
    assert edge_metrics(full, RECT.boundary, tol)["edge_recall"] < 0.15  # the whole boundary

    # half the span mapped, plus one false edge in the middle of the plate
    half_x = cells_x[cells_x < 0.25]
    pts = np.concatenate([np.stack([half_x, np.full_like(half_x, 0.0005)], axis=-1), [[0.3, 0.2]]])
    half = _map(RECT, res, pts)
    m = observable_edge_metrics(half, RECT, feet, tol)
    # recalled samples x in [0.145, 0.2495 + sqrt(5.5^2 - 0.5^2) mm] -> 0.145 ... 0.254: 110
    assert m["edge_recall_observable"] == pytest.approx(110 / 211, abs=1e-12)
    prec = edge_metrics(half, RECT.boundary, tol)["edge_precision"]
    assert prec == pytest.approx(len(half_x) / (len(half_x) + 1), abs=1e-12)
    r = 110 / 211
    assert m["edge_f1_observable"] == pytest.approx(2 * prec * r / (prec + r), rel=1e-12)

    nothing = observable_edge_metrics(_map(RECT, res), RECT, np.empty((0, 2)), tol)
    assert nothing["n_observable"] == 0 and nothing["edge_recall_observable"] is None


# ------------------------------------------------------------------------- corners

# a 0.4 x 0.3 rectangle with its top-right corner cut at 45 deg: three 90 deg corners
# and two 135 deg ones
CHAMFER = Plate(np.array([[0.0, 0.0], [0.4, 0.0], [0.4, 0.2], [0.3, 0.3], [0.0, 0.3]]), D)
RIGHT = np.array([[0.0, 0.0], [0.4, 0.0], [0.0, 0.3]])
OBTUSE = np.array([[0.4, 0.2], [0.3, 0.3]])


def test_plate_corners_measure_the_material_angle():
    pts, ang = plate_corners(CHAMFER)
    np.testing.assert_allclose(sorted(map(tuple, pts)), sorted(map(tuple, RIGHT)), atol=1e-12)
    np.testing.assert_allclose(ang, np.pi / 2, rtol=1e-12)
    pts, ang = plate_corners(CHAMFER, max_angle_deg=135.0)
    assert len(pts) == 5
    np.testing.assert_allclose(sorted(ang), [np.pi / 2] * 3 + [0.75 * np.pi] * 2, rtol=1e-12)
    # a square hole's corners leave 270 deg of material; an L-shaped hole's re-entrant
    # vertex leaves 90 deg and counts
    sq = Plate(box(0, 0, 0.6, 0.4), D, holes=(box(0.1, 0.1, 0.2, 0.2),))
    assert len(plate_corners(sq)[0]) == 4
    ell = np.array([[0.1, 0.1], [0.3, 0.1], [0.3, 0.2], [0.2, 0.2], [0.2, 0.3], [0.1, 0.3]])
    pts, _ = plate_corners(Plate(box(0, 0, 0.6, 0.4), D, holes=(ell,)))
    assert len(pts) == 5 and np.any(np.all(np.abs(pts - [0.2, 0.2]) < 1e-12, axis=1))


def test_corner_recall_counts_only_qualifying_corners():
    pos = np.array([[0.2, 0.15]])
    res = 2e-3
    assert corner_recall(_map(CHAMFER, res, RIGHT), CHAMFER, pos, 1.0) == 1.0
    assert corner_recall(_map(CHAMFER, res), CHAMFER, pos, 1.0) == 0.0
    # the 135 deg corners do not count: marking them recalls nothing
    assert corner_recall(_map(CHAMFER, res, OBTUSE), CHAMFER, pos, 1.0) == 0.0
    assert corner_recall(_map(CHAMFER, res, RIGHT[:2]), CHAMFER, pos, 1.0) == pytest.approx(2 / 3, abs=1e-12)
    # a cell 6 mm from a corner is outside the 5 mm tolerance
    off = _map(CHAMFER, res, RIGHT + [0.0061, 0.0061] * np.array([[1, 1], [-1, 1], [1, -1]]))
    assert corner_recall(off, CHAMFER, pos, 1.0) == 0.0
    assert corner_recall(off, CHAMFER, pos, 1.0, tolerance=0.01) == 1.0
    # nothing within range: no corner qualifies
    assert corner_recall(_map(CHAMFER, res, RIGHT), CHAMFER, pos, 0.05) is None


def test_corner_recall_needs_a_line_of_sight():
    # L plate; from inside the horizontal arm the two corners at the top of the vertical
    # arm are hidden behind the re-entrant corner (0.1, 0.1)
    ell = Plate(np.array([[0, 0], [0.4, 0], [0.4, 0.1], [0.1, 0.1], [0.1, 0.4], [0, 0.4]], dtype=float), D)
    pos = np.array([[0.35, 0.05]])
    seen = np.array([[0.0, 0.0], [0.4, 0.0], [0.4, 0.1]])
    hidden = np.array([[0.1, 0.4], [0.0, 0.4]])
    assert len(plate_corners(ell)[0]) == 5
    assert corner_recall(_map(ell, 2e-3, seen), ell, pos, 1.0) == 1.0
    assert corner_recall(_map(ell, 2e-3, hidden), ell, pos, 1.0) == 0.0
    # from the corner of the L both arms are in sight
    assert corner_recall(_map(ell, 2e-3, seen), ell, [[0.05, 0.05]], 1.0) == pytest.approx(3 / 5, abs=1e-12)


# ------------------------------------------------------------- specular first range


def test_first_range_on_the_axis_is_the_wall_distance():
    r = specular_first_ranges(RECT, [[0.2, 0.15]], [0.0], cos2, 0.5, 1.0)
    assert r.shape == (1, 2)
    np.testing.assert_allclose(r, [[0.2, 0.4]], rtol=0, atol=1e-12)  # [left wall, right wall]
    # beyond the time window: nothing returns
    r = specular_first_ranges(RECT, [[0.2, 0.15]], [0.0], cos2, 0.5, 0.3)
    assert r[0, 0] == pytest.approx(0.2, abs=1e-12) and np.isnan(r[0, 1])


def test_first_range_at_45_deg_is_the_corner_double_bounce():
    # Centre (0.1, 0.1), plus axis towards the corner (0, 0). The walls' feet lie 45 deg
    # off the axis (D = 0.5): outside a 0.6 beam, the first return is the corner at
    # 0.1 * sqrt(2); the minus side sees the opposite corner (0.6, 0.4), 14 deg off.
    ang = [math.radians(225.0)]
    r = specular_first_ranges(RECT, [[0.1, 0.1]], ang, cos2, 0.6, 1.0)
    np.testing.assert_allclose(r, [[math.hypot(0.5, 0.3), 0.1 * math.sqrt(2.0)]], rtol=0, atol=1e-12)
    # a wider beam takes the nearer feet: walls at 0.1 (plus) and 0.3 (minus, top wall)
    r = specular_first_ranges(RECT, [[0.1, 0.1]], ang, cos2, 0.4, 1.0)
    np.testing.assert_allclose(r, [[0.3, 0.1]], rtol=0, atol=1e-12)
    # without the double bounce the narrow beam would hear nothing within 0.2 m
    r = specular_first_ranges(RECT, [[0.1, 0.1]], ang, cos2, 0.6, 0.2)
    assert np.isnan(r[0, 0]) and r[0, 1] == pytest.approx(0.1 * math.sqrt(2.0), abs=1e-12)
    # a small hole on the line to the corner hides the double bounce (line of sight)
    hidden = Plate(RECT.outline, D, holes=(box(0.04, 0.04, 0.06, 0.06),))
    assert np.all(np.isnan(specular_first_ranges(hidden, [[0.1, 0.1]], ang, cos2, 0.6, 0.2)))


def test_first_range_in_a_60_deg_corner_is_rho_sin_alpha():
    # Equilateral triangle, centre on the bisector of the corner at the origin, rho from
    # it, minus axis towards the corner. The double bounce reflects at (0.577 rho, 0)
    # and at 0.577 rho along the other wall, 30 deg off the axis (D = 0.75): half its
    # path is rho sin 60. The feet (60 deg off, D = 0.25) are outside the beam.
    tri = Plate(np.array([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3.0) / 2.0]]), D)
    rho = 0.3
    p = rho * np.array([math.cos(math.pi / 6), math.sin(math.pi / 6)])
    r = specular_first_ranges(tri, [p], [math.pi / 6], cos2, 0.6, 2.0)
    assert r[0, 0] == pytest.approx(rho * math.sin(math.pi / 3), abs=1e-12)
    assert r[0, 0] < rho - 0.03  # not the corner distance


def test_first_range_is_nan_off_the_plate_and_shapes_hold():
    r = specular_first_ranges(RECT, [[0.2, 0.15], [1.0, 1.0]], [0.0, 0.0], cos2, 0.5, 1.0)
    assert r.shape == (2, 2) and np.all(np.isnan(r[1])) and np.all(np.isfinite(r[0]))
    assert specular_first_ranges(RECT, np.empty((0, 2)), [], cos2, 0.5, 1.0).shape == (0, 2)
    with pytest.raises(GwmapError, match="angles"):
        specular_first_ranges(RECT, [[0.2, 0.15]], [0.0, 1.0], cos2, 0.5, 1.0)
    with pytest.raises(GwmapError, match="max_range"):
        specular_points(RECT, [[0.2, 0.15]], [0.0], cos2, 0.5, -1.0)


def test_specular_range_fit_hand_computed():
    ref = np.array([[1.0, 2.0], [3.0, np.nan]])
    # both finite at [1, 2, 3] vs [1, 2, 4]: 1 - 1 / 2; every reference has an estimate
    out = specular_range_fit(np.array([[1.0, 2.0], [4.0, 5.0]]), ref)
    assert out["range_fit_nmse_specular"] == pytest.approx(0.5, rel=1e-15)
    assert out["range_detection_rate_specular"] == 1.0
    # [1, 3] vs [1, 4]: SST 2, SSE 1; two of the three references have an estimate
    out = specular_range_fit(np.array([[1.0, np.nan], [4.0, 5.0]]), ref)
    assert out["range_fit_nmse_specular"] == pytest.approx(0.5, rel=1e-15)
    assert out["range_detection_rate_specular"] == pytest.approx(2 / 3, rel=1e-15)
    with pytest.raises(GwmapError, match="shape"):
        specular_range_fit(np.zeros((2, 2)), np.zeros((3, 2)))
