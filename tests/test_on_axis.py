"""The on-axis range estimator: inter-receiver delay and its acceptance rule.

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

from gwmap.pipeline import on_axis_ranges
from gwmap.ranging import Echoes, pair_delays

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
    from gwmap.pipeline import beam_half_angle

    # D = |cos a| is front/back symmetric; D >= 0.5 holds for |a| <= 60 deg, not up to 180 deg
    assert beam_half_angle(lambda a: np.abs(np.cos(a)), 0.5) == pytest.approx(math.radians(60.0), abs=math.radians(0.2))
