"""Tests of gwmap.signal: matched filter, Hilbert envelope, peak picking (plant and recover).

Echoes are replicas a * e(t - tau) of the tone burst planted at known delays tau (also
between samples) in seeded white noise; DESIGN.md section 3 (ToF: cross-correlate with the
excitation, Hilbert envelope, pick peaks). Issue 2: recovered within one sample, for float32
and float64 inputs.
"""

import numpy as np
import pytest

from gwmap.errors import GwmapError
from gwmap.physics import ToneBurst
from gwmap.signal import correlation_envelope, envelope, matched_filter, pick_peaks, refine_peaks

F0 = 227e3
DT = 0.25e-6  # s, about the full-wave solver's step (~17 samples per cycle)
BURST = ToneBurst(F0, 7)
EXC = BURST.samples(DT)[1]
N = 4000


def planted(delays, amps, sigma, seed, n=N):
    """Signal with replicas of the burst starting at ``delays`` [s] plus N(0, sigma^2) noise."""
    t = np.arange(n) * DT
    x = sum(a * BURST(t - tau) for tau, a in zip(delays, amps))
    return x + sigma * np.random.default_rng(seed).standard_normal(n)


def test_matched_filter_definition():
    # c[k] = sum_m x[k + m] e[m] (x taken as 0 past its end), checked by direct summation
    rng = np.random.default_rng(3)
    x = rng.standard_normal(57)
    e = rng.standard_normal(9)
    direct = np.array([sum(x[k + m] * e[m] for m in range(len(e)) if k + m < len(x)) for k in range(len(x))])
    np.testing.assert_allclose(matched_filter(x, e), direct, atol=1e-12)
    # (..., n) inputs: each row filtered on its own
    xx = rng.standard_normal((2, 3, 57))
    out = matched_filter(xx, e)
    assert out.shape == xx.shape and out.dtype == np.float64
    np.testing.assert_allclose(out[1, 2], matched_filter(xx[1, 2], e), atol=1e-12)


def test_envelope_of_a_modulated_carrier():
    # |x + iH(x)| of a(t) cos(w t) is a(t) for a slowly varying a (Bedrosian); 1e-3 inside
    t = np.arange(4096) * DT
    a = np.exp(-(((t - t.mean()) / 150e-6) ** 2))
    env = envelope(a * np.cos(2 * np.pi * F0 * t))
    inner = slice(500, 3500)
    np.testing.assert_allclose(env[inner], a[inner], atol=1e-3)


def test_correlation_envelope_peak_height_is_the_echo_amplitude():
    # normalised by the excitation energy: a replica a * e(t - tau) peaks at |a| at lag tau (1%)
    x = planted([200 * DT], [-0.7], 0.0, 0)
    env = correlation_envelope(x, EXC)
    assert int(np.argmax(env)) == 200
    assert env.max() == pytest.approx(0.7, rel=0.01)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(5))
def test_tof_recovers_planted_echoes_within_one_sample(dtype, seed):
    rng = np.random.default_rng(100 + seed)
    # three echoes, separated by more than a burst, at fractional sample delays
    starts = np.sort(rng.uniform(150, 3500, 3))
    while np.min(np.diff(starts)) < 2 * len(EXC):
        starts = np.sort(rng.uniform(150, 3500, 3))
    delays = starts * DT
    amps = np.array([1.0, -0.6, 0.35])
    x = planted(delays, amps, sigma=0.05, seed=seed).astype(dtype)  # SNR 17 dB for the weakest
    env = envelope(matched_filter(x, EXC)) / float(EXC @ EXC)
    assert env.dtype == np.float64
    t, h = pick_peaks(env, DT, threshold=0.2, min_separation=BURST.duration)
    assert len(t) == 3, t / DT
    np.testing.assert_array_less(np.abs(t - delays), DT)  # within one sample
    np.testing.assert_allclose(h, np.abs(amps), rtol=0.1)
    # the one-call form gives the same
    t2, _ = pick_peaks(correlation_envelope(x, EXC), DT, 0.2, BURST.duration)
    np.testing.assert_allclose(t2, t, atol=1e-3 * DT)


def test_float32_and_float64_inputs_agree():
    x = planted([400.3 * DT, 1500.8 * DT], [1.0, 0.5], 0.05, seed=7)
    e64 = correlation_envelope(x, EXC)
    e32 = correlation_envelope(x.astype(np.float32), EXC.astype(np.float32))
    assert e32.dtype == np.float64
    np.testing.assert_allclose(e32, e64, atol=1e-6)
    t64, _ = pick_peaks(e64, DT, 0.2, BURST.duration)
    t32, _ = pick_peaks(e32, DT, 0.2, BURST.duration)
    np.testing.assert_allclose(t32, t64, atol=0.01 * DT)


def test_min_separation_keeps_the_stronger_of_close_peaks():
    sep = 1.5 * BURST.duration  # resolved envelopes, 47 us apart
    delays = np.array([800 * DT, 800 * DT + sep])
    env = correlation_envelope(planted(delays, [0.6, 1.0], 0.0, 0), EXC)
    t, h = pick_peaks(env, DT, threshold=0.1, min_separation=0.5 * sep)
    np.testing.assert_array_less(np.abs(t - delays), DT)
    t, h = pick_peaks(env, DT, threshold=0.1, min_separation=2 * sep)
    assert len(t) == 1
    assert abs(t[0] - delays[1]) < DT and h[0] == pytest.approx(1.0, rel=0.01)


def test_threshold_max_peaks_start_and_t0():
    delays = np.array([300, 1200, 2500]) * DT
    env = correlation_envelope(planted(delays, [1.0, 0.3, 0.6], 0.0, 0), EXC)
    t, h = pick_peaks(env, DT, threshold=0.4, min_separation=BURST.duration)
    np.testing.assert_array_less(np.abs(t - delays[[0, 2]]), DT)  # the 0.3 echo is below 0.4
    t, h = pick_peaks(env, DT, threshold=0.2, min_separation=BURST.duration)
    assert len(t) == 3
    assert np.all(np.diff(t) > 0)  # earliest first
    t, _ = pick_peaks(env, DT, 0.2, BURST.duration, max_peaks=2)
    np.testing.assert_array_less(np.abs(t - delays[:2]), DT)
    t, _ = pick_peaks(env, DT, 0.2, BURST.duration, start=delays[0] + 10 * DT)
    np.testing.assert_array_less(np.abs(t - delays[1:]), DT)
    t, _ = pick_peaks(env, DT, 0.2, BURST.duration, t0=-5e-6)
    np.testing.assert_array_less(np.abs(t - (delays - 5e-6)), DT)
    t, h = pick_peaks(env, DT, 2.0, BURST.duration)
    assert t.shape == (0,) and h.shape == (0,)


def test_refine_peaks_is_exact_on_a_parabola():
    x = np.arange(20.0)
    for p in (7.0, 7.3, 6.6):
        y = 5.0 - (x - p) ** 2
        pos, val = refine_peaks(y, [int(round(p))])
        assert pos[0] == pytest.approx(p, abs=1e-12)
        assert val[0] == pytest.approx(5.0, abs=1e-12)
    # end samples and flat tops are left as they are, never NaN
    pos, val = refine_peaks(np.array([3.0, 1.0, 2.0, 2.0, 2.0, 0.0]), [0, 3])
    np.testing.assert_array_equal(pos, [0.0, 3.0])
    np.testing.assert_array_equal(val, [3.0, 2.0])
    pos, val = refine_peaks(np.ones(4), np.zeros(0, int))
    assert pos.shape == (0,) and val.shape == (0,)


def test_bad_inputs():
    with pytest.raises(GwmapError):
        matched_filter(np.zeros(10), np.zeros((2, 3)))
    with pytest.raises(GwmapError):
        matched_filter(np.zeros(10), np.zeros(0))
    with pytest.raises(GwmapError):
        pick_peaks(np.zeros((2, 10)), DT, 0.1, 1e-6)
