"""Deep or shallow from the SH1 echo's band (issue 12, ``gwmap.wall_loss.spectrum``).

Physics reference: the scalar plate model's Klein-Gordon impedance step
(DESIGN.md section 3, :func:`gwmap.physics.steps.step_reflection`): |R1| = 1 where
the region is below SH1's cutoff thickness c_T / (2 f), and falls with f above it;
R0 = (d1 - d2) / (d1 + d2) for SH0. Reflection from a convex cylinder of radius a
at normal incidence (geometrical optics): a share sqrt(a / (a + R)) of a straight
edge's echo at range R.
"""

import math

import numpy as np
import pytest

from gwmap.physics.steps import step_reflection
from gwmap.ranging import Echoes
from gwmap.physics.excitation import ToneBurst
from gwmap.wall_loss import EDGE, PARTIAL, WALL_LOSS, classify_echoes
from gwmap.wall_loss.classify import compact_factor
from gwmap.wall_loss.spectrum import (Spectrum, SubBands, band_ratio, deep_by_spectrum, shallow_thickness,
                                      sub_bands)  # fmt: skip

D1, CT, F0 = 10e-3, 3200.0, 227e3
DC = CT / (2 * F0)
LAM = 0.0199


def _r1(f, d2):
    return abs(step_reflection("SH1", f, D1, d2, CT))


def test_sub_bands_of_a_hann_burst_sit_at_its_half_power_points():
    # the -3 dB half-width of an N-cycle Hann burst's spectrum is 0.72 f0 / N (numerically
    # from its closed-form spectrum; 0.7246 for N = 7), within 1 %
    dt = 1 / (16 * F0)
    b = sub_bands(ToneBurst(F0, 7).samples(dt)[1], dt)
    assert b.low == pytest.approx(F0 * (1 - 0.72 / 7), rel=0.01)
    assert b.high == pytest.approx(F0 * (1 + 0.72 / 7), rel=0.01)
    assert b.sigma == pytest.approx(0.25 * (b.high - b.low))


def test_band_ratio_is_the_step_coefficient_ratio_in_narrow_bands():
    # narrow sub-bands of a flat spectrum: the closed form |R1(f_hi)| / |R1(f_lo)|, to 0.5 %
    f = np.linspace(150e3, 300e3, 6001)
    b = SubBands(204e3, 250e3, 300.0, f, np.ones_like(f))
    for d2 in (7.5e-3, 8.0e-3, 8.5e-3, 9.2e-3):
        assert band_ratio(b, D1, d2, CT) == pytest.approx(_r1(250e3, d2) / _r1(204e3, d2), rel=5e-3)
    # below cutoff across the band: 1 exactly (|R1| = 1 at every frequency)
    assert band_ratio(b, D1, 5e-3, CT) == pytest.approx(1.0, abs=1e-12)
    # 10 -> 8 mm: 0.60 at 204 kHz (cutoff 200 kHz), 0.23 at 250 kHz
    assert _r1(204e3, 8e-3) == pytest.approx(0.60, abs=0.01) and _r1(250e3, 8e-3) == pytest.approx(0.23, abs=0.01)


def test_shallow_thickness_inverts_the_mode_ratio():
    for d2 in (7.3e-3, 8.08e-3, 8.5e-3, 9.2e-3):
        rho = ((D1 - d2) / (D1 + d2)) / _r1(F0, d2)
        assert shallow_thickness(rho, D1, F0, CT) == pytest.approx(d2, abs=2e-6)
    # a ratio no shallow step gives (R0 / |R1| lies in (R0(d_c), k1^2 / (w / c_T)^2) = (0.17, 0.50))
    assert math.isnan(shallow_thickness(0.6, D1, F0, CT))


def _bands():
    dt = 1 / (16 * F0)
    return sub_bands(ToneBurst(F0, 7).samples(dt)[1], dt)


def test_deep_and_shallow_readings_of_one_ratio_are_told_by_the_band():
    b = _bands()
    # 10 -> 5.15 mm and 10 -> 7.65 mm give the same rho 0.32; the band ratio of each
    rho = (D1 - 5.15e-3) / (D1 + 5.15e-3)
    shallow = shallow_thickness(rho, D1, F0, CT)
    assert 7.0e-3 < shallow < 8.0e-3
    h_deep, h_shallow = band_ratio(b, D1, 5.15e-3, CT), band_ratio(b, D1, shallow, CT)
    assert h_deep == pytest.approx(1.0, abs=1e-3) and h_shallow < 0.6
    got = deep_by_spectrum(np.full(4, rho), np.array([h_deep, h_shallow, 0.5 * h_shallow, 2.5]), b, D1, F0, CT)
    assert got[0] == 1.0 and got[1] == 0.0 and got[2] == 0.0
    assert got[3] == -1.0  # rising with f: no step does that


def _echoes(r1, ranges):
    ranges = np.asarray(ranges, float)
    a = np.asarray(r1, float) * 0.25 / np.sqrt(2 * ranges)
    k = len(a)
    return Echoes(np.arange(k), np.ones(k, np.int8), ranges, a, np.zeros(k, np.int64), k)


def test_a_compact_deep_region_is_wall_loss_and_a_shallow_face_partial():
    # 10 edges; a deep round region (10 -> 5 mm, radius 25 mm) at 140 mm: |R1| 1 but only
    # sqrt(a / (a + R)) = 0.39 of an edge's echo; a shallow straight face 10 -> 8.08 mm
    # (|R1| 0.29, R0 0.096: the same ratio 0.33); SH0 0.9 times as sensitive as SH1
    b = _bands()
    R = np.r_[np.linspace(0.1, 0.4, 10), np.full(3, 0.14), np.full(3, 0.14)]
    g = float(compact_factor(0.14, 0.025))
    assert g == pytest.approx(0.389, abs=1e-3)
    r1 = np.r_[np.ones(10), np.full(3, g), np.full(3, _r1(F0, 8.08e-3))]
    r0 = np.r_[np.ones(10), np.full(3, g / 3), np.full(3, (D1 - 8.08e-3) / (D1 + 8.08e-3))]
    h = np.r_[np.ones(10), np.ones(3), np.full(3, band_ratio(b, D1, 8.08e-3, CT))]
    e = _echoes(r1, R)
    a0 = 0.9 * r0 * 0.25 / np.sqrt(2 * R)
    with_band = classify_echoes(e, a0, D1, DC, spectrum=Spectrum(h, b, D1, F0, CT, LAM))
    assert list(with_band.label) == [EDGE] * 10 + [WALL_LOSS] * 3 + [PARTIAL] * 3
    # by strength alone the round region is as weak as the shallow face: both partial
    alone = classify_echoes(e, a0, D1, DC)
    assert list(alone.label[10:]) == [PARTIAL] * 6
