"""Occupancy-grid mapping: a straight edge maps to a line, the log-odds sum is
order-independent and clamped (Thrun, Burgard, Fox 2006, eq. 9.7 with l_0 = 0),
and the mapper does not need the true geometry."""

import math

import numpy as np
import pytest

from gwmap.mapping.grid import GridSpec, logit
from gwmap.mapping.sensor_model import SENSOR_MODELS, build_map
from gwmap.physics import PPMEmat, wavenumber
from gwmap.ranging import Echoes

K = wavenumber("SH1", 227e3, 0.01, 3200.0)
EMAT = PPMEmat(6, 2 * math.pi / K, 0.02, 0.04)


def directivity(a):
    return EMAT.directivity(a, K)


def _wall_survey(wall_y=0.200, n=100, step=0.005):
    """Poses along y = 0 moving +x, wave axis +y: the + side sees the wall y = wall_y
    at normal incidence (range wall_y), the - side sees nothing."""
    x = 0.1 + step * np.arange(n)
    positions = np.stack([x, np.zeros(n)], axis=1)
    poses = np.column_stack([positions, np.zeros(n)])
    angles = np.full(n, math.pi / 2)
    echoes = Echoes(
        frame=np.arange(n), side=np.ones(n, np.int8), range=np.full(n, wall_y),
        amplitude=np.full(n, 0.3), order=np.zeros(n, np.int64), n_frames=n,
    )  # fmt: skip
    return echoes, positions, poses, angles


@pytest.mark.parametrize("name", sorted(SENSOR_MODELS))
def test_straight_edge_maps_to_a_line_within_one_cell(name):
    """The ``tangent`` and default ``delay`` models put every occupied cell within one cell of the
    wall (the issue's check). The beam-wide ``paper`` model leaves the arcs' tails beyond
    the ends of the survey, where no other pose carves them (the wide-beam blur of
    DESIGN.md section 3): for it the check covers the span minus one beam
    footprint (R tan 30 deg) at each end."""
    echoes, positions, poses, angles = _wall_survey()
    res = 0.002
    # at normal incidence the wall's echo reaches the two receivers 2 s apart (on the axis)
    occ = build_map(echoes, positions, angles, directivity, SENSOR_MODELS[name](arc_width=1.5 * res), res, 0.4, poses=poses,
                    delays=np.full(len(echoes.range), 2 * EMAT.receiver_offset), receiver_offset=EMAT.receiver_offset)  # fmt: skip
    p = occ.probability
    centres = occ.grid.cell_centres()
    occupied = centres[p > 0.65]
    narrow = name in ("tangent", "delay")
    if not narrow:
        foot = 0.2 * math.tan(math.radians(30))
        inner = (occupied[:, 0] > 0.1 + foot) & (occupied[:, 0] < 0.1 + 0.005 * 99 - foot)
        assert np.any(~inner)  # the tails exist: this check is not vacuous
        occupied = occupied[inner]
    assert len(occupied) > 0
    # every occupied cell lies within one cell of the wall (the beam-wide models
    # smear arcs of neighbouring poses into a band: two cells for them)
    tol = res if narrow else 2 * res
    assert np.max(np.abs(occupied[:, 1] - 0.200)) <= tol + 1e-12, np.max(np.abs(occupied[:, 1] - 0.200))
    # and the wall is covered along the poses' span (inner span for the beam-wide models)
    xs = np.unique(np.round(occupied[:, 0], 6))
    margin = 0.01 if narrow else 0.2 * math.tan(math.radians(30)) + 0.01
    span = (xs.min() <= 0.1 + margin) and (xs.max() >= 0.1 + 0.005 * 99 - margin)
    assert span, (xs.min(), xs.max())


def test_log_odds_sum_is_order_independent_and_clamped():
    echoes, positions, poses, angles = _wall_survey()
    model = SENSOR_MODELS["paper"](arc_width=0.003, clamp=2.0)
    grid = GridSpec.covering(-0.4, -0.4, 0.7, 0.6, 0.002)
    a = build_map(echoes, positions, angles, directivity, model, 0.002, 0.4, grid=grid)
    order = np.random.default_rng(3).permutation(len(angles))
    inv = np.argsort(order)
    shuffled = Echoes(inv[echoes.frame], echoes.side, echoes.range, echoes.amplitude, echoes.order, echoes.n_frames)
    b = build_map(shuffled, positions[order], angles[order], directivity, model, 0.002, 0.4, grid=grid)
    np.testing.assert_allclose(a.log_odds, b.log_odds, rtol=0, atol=1e-12)
    assert a.log_odds.max() == pytest.approx(2.0)  # many overlapping observations exceed the clamp
    assert a.log_odds.min() >= -2.0


def test_single_observation_is_not_enough_to_mark_occupied():
    """With the default p_occupied one full-weight observation stays below nav2's
    occupied threshold 0.65: a cell needs two consistent echoes."""
    from gwmap.settings import MappingIn

    p = MappingIn().p_occupied
    assert 1 / (1 + math.exp(-logit(p))) < 0.65
    assert 1 / (1 + math.exp(-2 * logit(p))) > 0.65


# -- the two receivers' delay (DelayModel) -----------------------------------------------------


def _two_receiver_paths(R, theta, s=0.04):
    """Exact paths of an echo from a point at range R, bearing theta off the + axis,
    transmitted from the EMAT centre: (near receiver x0, far receiver x1) [m]."""
    q = R * np.array([math.cos(theta), math.sin(theta)])
    near = R + math.hypot(q[0] - s, q[1])
    far = R + math.hypot(q[0] + s, q[1])
    return near, far


@pytest.mark.parametrize("theta_deg", [0.0, 10.0, 20.0, 30.0])
def test_delay_corrects_the_range_of_an_off_axis_echo(theta_deg):
    """Ranging assumes the reflector is on the axis, R = (x0 + s)/2, which is long by
    about s (1 - cos theta)/2 off it (1.2 mm at 20 deg, s = 40 mm). With the measured
    path difference Delta = x1 - x0 = 2 s cos(theta) (far field) the exact two-leg
    geometry gives R back: within 0.25 mm at R = 150 mm (the far-field Delta is itself
    up to 1% short there, at 30 deg: 0.21 mm of range), against 1.6 and 3.5 mm
    uncorrected at 20 and 30 deg."""
    from gwmap.mapping.sensor_model import corrected_range

    s, R = 0.04, 0.150
    th = math.radians(theta_deg)
    x0, x1 = _two_receiver_paths(R, th, s)
    ranged = (x0 + s) / 2
    got = float(corrected_range(np.array([ranged]), np.array([x1 - x0]), s)[0])
    assert abs(got - R) < 0.25e-3
    if theta_deg >= 20:
        assert abs(ranged - R) > 1e-3
    assert float(corrected_range(np.array([ranged]), np.array([np.nan]), s)[0]) == ranged


def test_delay_windows_hold_the_bearing_and_cut_the_range_rate_windows():
    """|theta| = acos(Delta / 2 s) lies inside [lo, hi]; a range-rate window on one side is
    cut to the overlap; one across the axis keeps its pieces on both sides; an echo the
    range rate could not place (NaN) gets both +-theta windows; one it placed outside the
    beam (empty window) stays empty; a delay above 2 s (noise) means on the axis, with the
    full on-axis width acos(1 - sigma / 2 s), not a narrower one."""
    from gwmap.mapping.sensor_model import _cut_windows, delay_windows

    s, sig = 0.04, 0.4e-3
    th = math.radians(15.0)
    lo, hi = delay_windows(np.array([2 * s * math.cos(th)]), s, sig)
    lo, hi = float(lo[0]), float(hi[0])
    assert lo < th < hi and hi - lo < math.radians(4.0)
    r = math.radians
    empty = [math.pi, -math.pi, math.pi, -math.pi]
    win = np.array([[[[r(12), r(20), r(12), r(20)]], [[math.nan] * 4]],
                     [[[-r(25), r(25), math.pi, -math.pi]], [empty]]])  # (2 frames, 2 sides, 1 echo, 4)
    cut = _cut_windows(win, np.full((2, 2, 1), lo), np.full((2, 2, 1), hi))
    assert cut[0, 0, 0, 2] == pytest.approx(max(r(12), lo)) and cut[0, 0, 0, 3] == pytest.approx(min(r(20), hi))
    assert not cut[0, 0, 0, 0] <= cut[0, 0, 0, 1]  # no piece on the - side
    assert np.allclose(cut[0, 1, 0], [-hi, -lo, lo, hi])
    assert np.allclose(cut[1, 0, 0], [-hi, -lo, lo, hi])  # across the axis: both sides
    assert not (cut[1, 1, 0, 0] <= cut[1, 1, 0, 1] or cut[1, 1, 0, 2] <= cut[1, 1, 0, 3])
    untouched = _cut_windows(win, np.full((2, 2, 1), np.nan), np.full((2, 2, 1), np.nan))
    assert np.array_equal(untouched, win, equal_nan=True)
    lo_on, hi_on = delay_windows(np.array([2 * s, 2 * s + 1.4e-3, 2 * s + 5e-3]), s, sig)
    assert np.all(lo_on == 0) and np.allclose(hi_on, math.acos(1 - sig / (2 * s)))
