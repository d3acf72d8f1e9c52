"""Echo estimation: the inter-receiver delay, the bearing windows and range
correction it gives, and the on-axis range estimator with its acceptance rule.

Physical basis (DESIGN.md section 3, two receivers at +-s on the wave axis): an
echo from a reflector at range R and bearing theta from the axis travels
EMAT centre -> reflector -> receiver, so the two receivers see it at paths
R + |q - r+| and R + |q - r-|; their difference is exactly 2 s on the axis and
about 2 s cos(theta) off it.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from gwmap.estimation import on_axis_ranges
from gwmap.estimation.delays import pair_delays
from gwmap.ranging import Echoes

S = 0.04  # receiver offset [m]
LAM = 0.0199  # SH1 wavelength at 227 kHz in a 10 mm plate [m]
K0 = 2 * math.pi / LAM
DX = 1e-3


def _paths(R, theta):
    """Exact paths [m] to the near (+s) and far (-s) receiver of a point reflector."""
    q = np.array([R * math.cos(theta), R * math.sin(theta)])
    return R + float(np.hypot(*(q - [S, 0.0]))), R + float(np.hypot(*(q - [-S, 0.0])))


def _pulse(x, x0, amp=1.0):
    """Compressed SH packet in the path domain: Gaussian envelope (~40 mm wide) on e^{i k0 (x - x0)}."""
    return amp * np.exp(-(((x - x0) / 0.012) ** 2)) * np.exp(1j * K0 * (x - x0))


def _signals(echoes, m=900):
    """(1, 2, m) [minus, plus] path-domain signals of + side echoes [(R, theta, amp)]."""
    x = np.arange(m) * DX
    g = np.zeros((1, 2, m), complex)
    for R, th, amp in echoes:
        near, far = _paths(R, th)
        g[0, 1] += _pulse(x, near, amp)
        g[0, 0] += _pulse(x, far, 0.97 * amp)  # a little more spreading on the far path
    return x, g


@pytest.mark.parametrize("theta_deg", [0.0, 3.0, 8.0, 15.0, 25.0, 35.0])
def test_delay_recovers_the_geometric_path_difference(theta_deg):
    # tolerance 0.05 mm: 1/400 of a wavelength, far below the 0.8 mm on-axis window
    R, th = 0.25, math.radians(theta_deg)
    x, g = _signals([(R, th, 1.0)])
    near, far = _paths(R, th)
    d = pair_delays(g, x, np.array([0]), np.array([1]), np.array([near]), S, K0, LAM)
    assert d[0] == pytest.approx(far - near, abs=5e-5)


def test_delay_is_unmeasured_past_the_record():
    x, g = _signals([(0.43, 0.0, 1.0)], m=900)  # far copy at 0.90 m: beyond the 0.9 m record
    near, _ = _paths(0.43, 0.0)
    assert np.isnan(pair_delays(g, x, np.array([0]), np.array([1]), np.array([near]), S, K0, LAM)[0])


def _scans_along_axis(n):
    """A straight run with the wave axis along the motion (where the delay decides alone)."""
    poses = np.stack([0.1 + 0.005 * np.arange(n), np.full(n, 0.2), np.zeros(n)], axis=1)
    return SimpleNamespace(header=SimpleNamespace(receiver_offset=S), poses=poses, probe_angles=np.zeros(n),
                           probe_positions=poses[:, :2])  # fmt: skip


@pytest.mark.parametrize(("theta_deg", "kept"), [(0.0, True), (5.0, True), (12.0, False), (25.0, False)])
def test_on_axis_estimator_keeps_only_echoes_from_the_axis(theta_deg, kept):
    # the default tolerance is 8 deg of bearing (0.78 mm of delay at s = 40 mm)
    n = 7
    R = 0.3 - 0.005 * np.arange(n)  # a wall ahead, closing as the robot advances
    th = math.radians(theta_deg)
    delays = np.array([2 * S * math.cos(th)] * n)
    ech = Echoes(frame=np.arange(n), side=np.ones(n, np.int8), range=R, amplitude=np.ones(n),
                 order=np.zeros(n, np.int64), n_frames=n)  # fmt: skip
    est = on_axis_ranges(ech, delays, _scans_along_axis(n), math.radians(22.5))
    assert np.all(np.isnan(est[:, 0]))  # no echo on the - side: abstain
    assert np.all(np.isfinite(est[:, 1]) == kept)
    if kept:
        np.testing.assert_allclose(est[:, 1], R)


def test_on_axis_estimator_abstains_without_a_delay_where_the_range_rate_is_blind():
    # axis along the motion: dR/ds = -cos(theta) is flat at 0, so without a delay nothing is kept
    n = 7
    ech = Echoes(frame=np.arange(n), side=np.ones(n, np.int8), range=0.3 - 0.005 * np.arange(n), amplitude=np.ones(n),
                 order=np.zeros(n, np.int64), n_frames=n)  # fmt: skip
    est = on_axis_ranges(ech, np.full(n, np.nan), _scans_along_axis(n), math.radians(22.5))
    assert np.all(np.isnan(est))


def test_beam_half_angle_is_the_main_lobe_of_a_bidirectional_beam():
    from gwmap.estimation import beam_half_angle

    # D = |cos a| is front/back symmetric; D >= 0.5 holds for |a| <= 60 deg, not up to 180 deg
    assert beam_half_angle(lambda a: np.abs(np.cos(a)), 0.5) == pytest.approx(math.radians(60.0), abs=math.radians(0.2))


# -- the two receivers' delay (DelayModel) -----------------------------------------------------


def _two_receiver_paths(R, theta, s=0.04):
    """Exact paths of an echo from a point at range R, bearing theta off the + axis,
    transmitted from the EMAT centre: (near receiver x0, far receiver x1) [m]."""
    q = R * np.array([math.cos(theta), math.sin(theta)])
    near = R + math.hypot(q[0] - s, q[1])
    far = R + math.hypot(q[0] + s, q[1])
    return near, far


def _image_paths(image, s=0.04):
    """Paths (near, far) [m] from an image source at ``image`` (2,) to receivers at +-s on the x axis."""
    return math.hypot(image[0] - s, image[1]), math.hypot(image[0] + s, image[1])


@pytest.mark.parametrize("theta_deg", [0.0, 10.0, 20.0, 30.0, 40.0])
def test_delay_corrects_the_range_of_a_wall_and_a_corner_exactly(theta_deg):
    """Ranging assumes the reflector is on the axis, R = (x0 + s)/2. A wall at normal
    distance d whose normal is theta off the axis is heard through the image source
    I = 2 d n, a right-angle corner c through I = 2 c (DESIGN.md section 3): with the
    measured path difference Delta = x1 - x0 the range comes back to 1e-9 m at any
    bearing, against 1.6 mm uncorrected for a wall at 80 mm and 30 deg."""
    from gwmap.estimation.bearing import corrected_range

    s = 0.04
    th = math.radians(theta_deg)
    for d in (0.08, 0.15, 0.4):
        x0, x1 = _image_paths(2 * d * np.array([math.cos(th), math.sin(th)]), s)
        ranged = (x0 + s) / 2
        got = float(corrected_range(np.array([ranged]), np.array([x1 - x0]), s)[0])
        assert abs(got - d) < 1e-9
        if theta_deg == 30 and d == 0.08:
            assert abs(ranged - d) > 1.5e-3  # the error the correction removes
    assert float(corrected_range(np.array([0.1]), np.array([np.nan]), s)[0]) == 0.1


@pytest.mark.parametrize("theta_deg", [0.0, 10.0, 20.0, 30.0])
def test_delay_corrects_a_point_reflector_to_within_its_stated_bound(theta_deg):
    """A point scatterer at range R, bearing theta (paths R + |q -+ s a|) is not an
    image source: the image form leaves it long by at most 0.35 mm at R = 150 mm,
    s = 40 mm, 30 deg (stated in corrected_range), against 1.6 and 3.5 mm uncorrected
    at 20 and 30 deg."""
    from gwmap.estimation.bearing import corrected_range

    s, R = 0.04, 0.150
    th = math.radians(theta_deg)
    x0, x1 = _two_receiver_paths(R, th, s)
    ranged = (x0 + s) / 2
    got = float(corrected_range(np.array([ranged]), np.array([x1 - x0]), s)[0])
    assert -1e-9 <= got - R < 0.36e-3
    if theta_deg >= 20:
        assert abs(ranged - R) > 1e-3


def test_delay_windows_hold_the_bearing_and_cut_the_range_rate_windows():
    """|theta| = acos(Delta / 2 s) lies inside [lo, hi]; a range-rate window on one side is
    cut to the overlap; one across the axis keeps its pieces on both sides; an echo the
    range rate could not place (NaN) gets both +-theta windows; one it placed outside the
    beam (empty window) stays empty; a delay above 2 s (noise) means on the axis, with the
    full on-axis width acos(1 - sigma / 2 s), not a narrower one."""
    from gwmap.estimation.bearing import cut_windows as _cut_windows, delay_windows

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


def test_an_echo_its_neighbours_contradict_as_one_reflector_gets_no_arc():
    """One fixed reflector changes its range by at most |ds| between poses |ds| apart
    (triangle inequality). On a straight path at 10 mm steps, a wall parallel to the path
    (R constant) is followed and fitted on the axis; an echo whose range grows 5 mm per
    mm of path (a multiple's turning image) is contradicted by every neighbour holding
    an echo, so it gets the empty window; without that rule it is only unfitted (NaN),
    which the delay-only arcs would draw. A lone pose has no neighbours: nothing
    contradicts it."""
    from gwmap.estimation.bearing import bearing_windows, local_tracks

    n = 9
    pos = np.c_[np.r_[0.01 * np.arange(n), 1.0], np.zeros(n + 1)]  # a straight leg, then one lone pose
    poses = np.c_[pos, np.zeros(n + 1)]
    angles = np.full(n + 1, math.pi / 2)
    ranges = np.zeros((n + 1, 2, 1))
    ranges[:, 1, 0] = 0.15  # plus side: the wall
    ranges[:, 0, 0] = 0.1 + 5 * pos[:, 0]  # minus side: |dR/ds| = 5 > 1
    counts = np.ones((n + 1, 2), dtype=np.int64)
    half_beam = math.radians(22.0)
    tracks = local_tracks(pos, angles, poses, 3)
    assert tracks[n] is None and all(t is not None for t in tracks[:n])
    empty = [math.pi, -math.pi, math.pi, -math.pi]
    win = bearing_windows(ranges, counts, poses, angles, half_beam, unconfirmed=False, positions=pos, tracks=tracks,
                          reject_contradicted=True)  # fmt: skip
    old = bearing_windows(ranges, counts, poses, angles, half_beam, unconfirmed=False, positions=pos, tracks=tracks)
    for f in range(n):
        np.testing.assert_array_equal(win[f, 0, 0], empty)
        assert np.all(np.isnan(old[f, 0, 0]))
        lo, hi = win[f, 1, 0, 2], win[f, 1, 0, 3]
        assert lo <= 0.0 <= hi and hi - lo < math.radians(8.0)  # the wall's foot, on the axis
        np.testing.assert_array_equal(win[f, 1], old[f, 1])
    assert np.all(np.isnan(win[n]))
