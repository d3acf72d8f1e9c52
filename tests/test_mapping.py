"""Occupancy-grid mapping: a straight edge maps to a line, the log-odds sum is
order-independent and clamped (Thrun, Burgard, Fox 2006, eq. 9.7 with l_0 = 0),
and the mapper does not need the true geometry."""

import math

import numpy as np
import pytest

from gwmap.mapping.grid import GridSpec, logit
from gwmap.estimation import estimates_from_echoes
from gwmap.mapping.sensor_model import SENSOR_MODELS, build_map
from gwmap.physics import PPMEmat, wavenumber
from gwmap.ranging import Echoes
from gwmap.settings import MappingConfig
from types import SimpleNamespace

K = wavenumber("SH1", 227e3, 0.01, 3200.0)
EMAT = PPMEmat(6, 2 * math.pi / K, 0.02, 0.04)


def directivity(a):
    return EMAT.directivity(a, K)


def _map(echoes, positions, angles, poses, config, delays=None, grid=None, max_range=0.4):
    """build_map of synthetic echoes: estimates from the echoes, then the map."""
    n = len(positions)
    poses = np.column_stack([positions, np.zeros(n)]) if poses is None else poses
    track = SimpleNamespace(poses=poses, probe_positions=positions, probe_angles=angles, header=SimpleNamespace(receiver_offset=EMAT.receiver_offset))
    delays = np.full(len(echoes), np.nan) if delays is None else delays
    est = estimates_from_echoes(echoes, delays, track, directivity, config)
    return build_map(est, positions, angles, directivity, config, max_range, grid=grid)


#: the parameters these tests were written for (the former SensorModel defaults)
BASE = dict(p_occupied=0.75, p_free=0.35, min_directivity=0.3, clamp=6.0)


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
    cfg = MappingConfig(sensor_model=name, resolution=res, arc_width=1.5 * res, **BASE)
    occ = _map(echoes, positions, angles, poses, cfg, delays=np.full(len(echoes.range), 2 * EMAT.receiver_offset))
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
    # unit look weights and the beam's free space: the weights and the sight lines' widths
    # follow the path's order (the path length a frame stands for), the sum itself must not
    cfg = MappingConfig(sensor_model="paper", resolution=0.002, arc_width=0.003, look_length=None, free_space="beam",
                        **dict(BASE, clamp=2.0))  # fmt: skip
    grid = GridSpec.covering(-0.4, -0.4, 0.7, 0.6, 0.002)
    a = _map(echoes, positions, angles, None, cfg, grid=grid)
    order = np.random.default_rng(3).permutation(len(angles))
    inv = np.argsort(order)
    shuffled = Echoes(inv[echoes.frame], echoes.side, echoes.range, echoes.amplitude, echoes.order, echoes.n_frames)
    b = _map(shuffled, positions[order], angles[order], None, cfg, grid=grid)
    np.testing.assert_allclose(a.log_odds, b.log_odds, rtol=0, atol=1e-12)
    assert a.log_odds.max() == pytest.approx(2.0)  # many overlapping observations exceed the clamp
    assert a.log_odds.min() >= -2.0


def test_a_vaguely_placed_echo_shares_its_evidence_over_its_arc():
    """An echo is one reflector somewhere on its arc: with windows spanning 4 spread
    lengths of arc, each cell gets a quarter of the evidence a narrow window gives it
    (the same cell, the same directivity), so with the defaults one full-weight look
    marks a cell occupied on a narrow arc but not on the wide one, which needs other
    looks to agree. Without ``spread`` both give the full evidence."""
    from gwmap.estimation import beam_half_angle
    from gwmap.mapping.sensor_model import arc_evidence

    cfg = MappingConfig()
    R, spread = 0.2, cfg.spread_length
    half = beam_half_angle(directivity, cfg.min_directivity)
    wide = 4 * spread / R / 2  # half-angle [rad]: the two halves span 4 spread lengths
    assert wide < half
    grid = GridSpec.covering(-0.05, 0.0, 0.05, 0.25, cfg.resolution)
    pos, ang = np.zeros((1, 2)), np.array([math.pi / 2])
    rng, count = np.full((1, 2, 1), R), np.array([[0, 1]])
    got = {}
    for name, h in (("narrow", 0.4 * spread / R), ("wide", wide)):  # spans of 0.8 and 4 spread lengths
        win = np.array([-h, 0.0, 0.0, h])[None, None, None, :].repeat(2, axis=1)
        for sp in (spread, None):
            acc = arc_evidence(grid, pos, ang, rng, count, win, directivity, cfg, half, 1, spread=sp)
            got[name, sp] = acc[0]
    on_axis = got["narrow", spread] > 0
    on_axis &= got["wide", spread] > 0
    assert on_axis.sum() >= 2  # the cells both arcs cross at the axis
    np.testing.assert_allclose(got["wide", spread][on_axis], 0.25 * got["narrow", spread][on_axis], rtol=1e-12)
    np.testing.assert_array_equal(got["wide", None][on_axis], got["narrow", None][on_axis])
    np.testing.assert_array_equal(got["narrow", None], got["narrow", spread])  # narrower than spread: untouched
    p = lambda l: 1 / (1 + math.exp(-l))  # noqa: E731
    assert p(got["narrow", spread].max()) > 0.65 > p(got["wide", spread].max())


@pytest.mark.parametrize("arc_bins, arc, kept", [
    ((10, 11), 1.0, True),    # two adjacent bins: one orientation split by a bin boundary
    ((47, 0), 1.0, True),     # adjacent across the circle's seam
    ((10, 12), 1.0, False),   # two orientations 15 deg apart: neither alone is sure
    ((10,), 1.5, False),      # one bin below logit(0.85) = 1.73
    ((10,), 2.0, True),
])
def test_confirmed_arcs_survive_free_evidence(arc_bins, arc, kept):
    """Free evidence (an absent echo read as if the wall were infinite) erases a cell's
    arcs bin by bin; arcs of one orientation (two adjacent bins) reaching p_confirmed
    keep the cell occupied (mapping.sensor_model.combine)."""
    from gwmap.mapping.sensor_model import combine

    arcs = np.zeros((48, 1, 1))
    for b in arc_bins:
        arcs[b] = arc
    acc = arcs - 3.0  # every bin also heard free space
    keep = float(logit(0.85))
    assert combine(acc, 6.0)[0, 0] < 0  # Konolige's rule alone: free
    out = combine(acc, 6.0, arcs, keep)[0, 0]
    if kept:
        assert out == pytest.approx(arc * len(arc_bins))
        assert out > logit(0.65)
    else:
        assert out < 0
