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
from gwmap.physics.excitation import ToneBurst
from gwmap.wall_loss import EDGE, PARTIAL, WALL_LOSS, classify_echoes
from gwmap.wall_loss.classify import compact_factor
from gwmap.wall_loss.spectrum import (Spectrum, SubBands, band_mean_reflection, band_ratio, deep_by_spectrum,
                                      shallow_thickness, sub_bands)  # fmt: skip
from test_wall_loss import _echoes  # synthetic SH1 echoes: |R1| times a straight edge's echo

D1, CT, F0 = 10e-3, 3200.0, 227e3
DC = CT / (2 * F0)
LAM = 0.0199


def _r1(f, d2):
    return abs(step_reflection("SH1", f, D1, d2, CT))


def test_sub_bands_of_a_hann_burst_sit_at_its_half_power_points():
    # the -3 dB half-width of an N-cycle Hann burst's spectrum is 0.72 f0 / N (numerically
    # from its closed-form spectrum; 0.7246 for N = 7), within 1 %
    dt = 1 / (16 * F0)
    burst = ToneBurst(F0, 7).samples(dt)[1]
    b = sub_bands(burst, dt, F0)
    assert b.low == pytest.approx(F0 * (1 - 0.72 / 7), rel=0.01)
    assert b.high == pytest.approx(F0 * (1 + 0.72 / 7), rel=0.01)
    # a recorded burst with a DC offset: the same bands (the offset is not the peak)
    off = sub_bands(burst + 0.5, dt, F0)
    assert off.low == pytest.approx(b.low, rel=0.01) and off.high == pytest.approx(b.high, rel=0.01)
    # a single sample has no half-power band around f0: no bands, the strength decides
    assert sub_bands(np.r_[1.0], dt, F0) is None or sub_bands(np.r_[1.0], dt, F0).low < F0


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


def _bands():
    dt = 1 / (16 * F0)
    return sub_bands(ToneBurst(F0, 7).samples(dt)[1], dt, F0)


def test_shallow_thickness_inverts_the_band_mean_mode_ratio():
    # the full-band echo measures R0 / <|R1|> over the burst's power
    b = _bands()
    for d2 in (7.3e-3, 8.08e-3, 8.5e-3, 9.2e-3):
        rho = ((D1 - d2) / (D1 + d2)) / band_mean_reflection(b, D1, [d2], CT)[0]
        assert shallow_thickness(rho, b, D1, F0, CT) == pytest.approx(d2, abs=5e-6)
    # near cutoff the band's mean |R1| exceeds |R1(f0)| (the band's low end is below cutoff)
    assert band_mean_reflection(b, D1, [7.47e-3], CT)[0] > _r1(F0, 7.47e-3) + 0.05
    # a ratio no shallow step gives (their R0 / <|R1|> stays below 0.5)
    assert math.isnan(shallow_thickness(0.6, b, D1, F0, CT))


def test_deep_and_shallow_readings_of_one_ratio_are_told_by_the_band():
    b = _bands()
    # 10 -> 5.15 mm and 10 -> 8.25 mm give the same rho 0.32 over the band; the band ratio of each
    rho = (D1 - 5.15e-3) / (D1 + 5.15e-3)
    shallow = shallow_thickness(rho, b, D1, F0, CT)
    assert shallow == pytest.approx(8.25e-3, abs=0.05e-3)
    h_deep, h_shallow = band_ratio(b, D1, 5.15e-3, CT), band_ratio(b, D1, shallow, CT)
    assert h_deep == pytest.approx(1.0, abs=1e-3) and h_shallow < 0.6
    got = deep_by_spectrum(np.full(4, rho), np.array([h_deep, h_shallow, 0.5 * h_shallow, 2.5]), b, D1, F0, CT)
    assert got[0] == 1.0 and got[1] == 0.0 and got[2] == 0.0
    assert got[3] == -1.0  # rising with f: no step does that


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


def test_undecided_cases_leave_the_strength_to_decide():
    b = _bands()
    # rho below R0(d_c) = 0.173: the deep reading (7.39 mm for 0.15) is not below cutoff
    assert np.isnan(deep_by_spectrum(np.r_[0.15, 0.15], np.r_[1.0, 0.43], b, D1, F0, CT)).all()
    # sub-bands below the plate's SH1 cutoff (157 kHz in 10 mm): no prediction, no verdict
    f = np.linspace(50e3, 400e3, 3501)
    low = SubBands(120e3, 140e3, 5e3, f, np.exp(-0.5 * ((f - 130e3) / 5e3) ** 2))
    assert math.isnan(band_ratio(low, D1, 5e-3, CT))
    assert np.isnan(deep_by_spectrum(np.r_[0.32], np.r_[1.0], low, D1, F0, CT)).all()
    # beyond the shallow ratios (0.55: 10 -> 2.9 mm): the nearest shallow step stands in
    assert list(deep_by_spectrum(np.r_[0.55, 0.55], np.r_[1.0, 0.5], b, D1, F0, CT)) == [1.0, 0.0]


def test_edges_set_the_band_reference():
    # h relative to the edges' median: scaling every h (the EMAT's response over the band)
    # changes nothing; fewer than 5 edges measured: no reference, no verdict
    b = _bands()
    edge = np.r_[np.ones(6, bool), np.zeros(2, bool)]
    rho = np.r_[np.ones(6), 0.32, 0.32]
    h = np.r_[np.ones(6), 1.0, band_ratio(b, D1, 8.25e-3, CT)]
    for scale in (1.0, 0.8):
        got = Spectrum(scale * h, b, D1, F0, CT, LAM).deep(rho, edge)
        assert list(got[6:]) == [1.0, 0.0] and np.isnan(got[:6]).all()
    few = np.r_[np.ones(4, bool), np.zeros(4, bool)]
    assert np.isnan(Spectrum(h, b, D1, F0, CT, LAM).deep(rho, few)).all()


def test_band_verdicts_and_the_strength_floor():
    # with the band saying deep the floor is 0.5 sqrt(lambda / (lambda + R)) (0.176 at 140 mm):
    # an echo at 0.25 is wall loss, one at 0.12 partial; a shallow verdict on an echo
    # stronger than one reflector gives (2.0 > MAX_STRENGTH) leaves it unclassified
    b = _bands()
    R = np.r_[np.linspace(0.1, 0.4, 10), np.full(3, 0.14)]
    s1 = np.r_[np.ones(10), 0.25, 0.12, 2.0]
    r0 = np.r_[np.ones(10), s1[10:] * 0.32]
    h = np.r_[np.ones(10), 1.0, 1.0, band_ratio(b, D1, 8.25e-3, CT)]
    c = classify_echoes(_echoes(s1, R), 0.9 * r0 * 0.25 / np.sqrt(2 * R), D1, DC,
                        spectrum=Spectrum(h, b, D1, F0, CT, LAM))  # fmt: skip
    assert 0.5 * float(compact_factor(0.14, LAM)) == pytest.approx(0.176, abs=1e-3)
    assert list(c.label[10:]) == [WALL_LOSS, PARTIAL, 0]


def test_thickness_bound_from_the_band():
    # a region whose echoes show the band ratio of 10 -> 6.5 mm (partly above cutoff at the
    # band's top, c_T / (2 f) = 6.4 mm at 250 kHz) is bounded at 6.5 mm, not d_c = 7.05 mm;
    # one fully below cutoff (h = 1, or above: read as 1) where the prediction falls two
    # standard errors (the floor, 1 %) below 1 (6.2 mm); fewer than 3 echoes: d_c
    from gwmap.wall_loss.spectrum import thickness_bound

    b = _bands()
    h65 = band_ratio(b, D1, 6.5e-3, CT)
    assert thickness_bound(b, np.full(9, h65), D1, F0, CT) == pytest.approx(6.5e-3, abs=0.02e-3)
    flat = thickness_bound(b, np.ones(9), D1, F0, CT)
    assert band_ratio(b, D1, flat, CT) == pytest.approx(np.exp(-0.02), abs=2e-3) and 6.0e-3 < flat < 6.3e-3
    assert thickness_bound(b, np.full(9, 1.3), D1, F0, CT) == flat
    assert thickness_bound(b, np.ones(2), D1, F0, CT) == pytest.approx(DC)
    # scatter widens the bound (two standard errors of the median), never past d_c
    noisy = np.exp(np.random.default_rng(0).normal(np.log(h65), 0.1, 9))
    assert 6.5e-3 - 0.1e-3 <= thickness_bound(b, noisy, D1, F0, CT) <= DC
