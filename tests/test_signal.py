"""Tests of gwmap.signal: matched filter, Hilbert envelope, peak refinement (plant and recover).

Echoes are replicas a * e(t - tau) of the tone burst planted at known delays tau (also
between samples) in seeded white noise; DESIGN.md section 3 (ToF: cross-correlate with the
excitation, Hilbert envelope, pick peaks). Issue 2: recovered within one sample, for float32
and float64 inputs.
"""

import numpy as np
import pytest
from scipy.signal import find_peaks

import synthetic_sh

from gwmap.errors import GwmapError
from gwmap.physics import ToneBurst
from gwmap.signal import (compensate, correlation_envelope, dispersion_compensation, envelope, matched_filter,
                          refine_peaks)  # fmt: skip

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


def pick_peaks(env, dt, threshold, min_separation):
    """Refined times [s] and heights of the envelope peaks above ``threshold``, earliest first.

    The picking gwmap.ranging does (find_peaks, then refine_peaks); the recovery
    tests below check the matched filter and the envelope through it.
    """
    idx, _ = find_peaks(env, height=threshold, distance=max(1, int(round(min_separation / dt))))
    pos, val = refine_peaks(env, idx)
    return pos * dt, val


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


# --- dispersion-compensated matched filter (Wilcox 2003) -------------------------

CT, THICK, S_OFF = 3200.0, 0.010, 0.04


def sh1_pulse(L, tau, n=N, dt=DT):
    """The burst after a path L [m] with exact SH1 dispersion and a further delay tau [s]
    (:func:`synthetic_sh.sh1_pulse`); no spreading."""
    return synthetic_sh.sh1_pulse(EXC, L, tau, n, dt, CT, THICK)


def test_dispersion_compensation_is_the_rangers_operator():
    """The operator and its output are bit for bit those of the default ranger
    (gwmap.ranging.DispersionRanger), so the ranger can be built on them."""
    from gwmap.physics import group_velocity
    from gwmap.ranging import DispersionRanger
    from gwmap.scans import ScanHeader

    tau, t0 = 0.37e-6, 3e-6
    header = ScanHeader(n_samples=N, dt=DT, t0=t0, excitation=EXC, receiver_offset=S_OFF, frequency=F0,
                        group_velocity=group_velocity("SH1", F0, THICK, CT), references=np.zeros((0, 2, N), np.float32),
                        metadata={"thickness_m": THICK, "shear_velocity_m_s": CT, "mode": "SH1",
                                  "calibration_delay_s": tau})  # fmt: skip
    x = np.arange(0.0, 0.8, 1e-3)
    ranger = DispersionRanger(header, x)
    op = dispersion_compensation(header.excitation, DT, N, t0, tau, THICK, CT, 1, x)
    assert op[0] == ranger._nfft and np.array_equal(op[1], ranger._band)
    assert op[2].dtype == np.complex64 and op[2].shape == (op[1].sum(), len(x))
    assert np.array_equal(op[2], ranger._kernel) and op[3] == ranger._norm
    sig = np.stack([sh1_pulse(L, tau) for L in (0.15, 0.5)]).astype(np.float32)
    out = compensate(sig, *op)
    assert out.dtype == np.complex128 and out.shape == (2, len(x))
    assert np.array_equal(out, ranger.analytic(sig))


@pytest.mark.parametrize("L", [0.1, 0.3, 0.6])
def test_compensation_recompresses_a_dispersed_pulse_at_its_path_length(L):
    """A burst dispersed over L with exact SH1 dispersion (near cutoff: f_c = 160 kHz)
    and delayed by the chain delay re-compresses at x = L, height 1 (the norm), however
    long the path: |x_peak - L| < 1 um on a 0.5 mm grid with parabolic refinement
    (a parabola through a ~40 mm wide peak is off by ~0.1 um), height within 1e-5. The time-domain
    envelope of the same pulse, x = c_g(f0) (t - tau), is off by more than 1 mm at 0.3 m
    and beyond (the defect the compensation removes)."""
    from gwmap.physics import group_velocity

    tau = 1.3e-6
    x = np.arange(0.0, 0.8, 5e-4)
    sig = sh1_pulse(L, tau)
    env = np.abs(compensate(sig, *dispersion_compensation(EXC, DT, N, 0.0, tau, THICK, CT, 1, x)))
    i = int(np.argmax(env))
    pos, val = refine_peaks(env, [i])
    assert abs(pos[0] * 5e-4 - L) < 1e-6, (pos[0] * 5e-4 - L)
    assert val[0] == pytest.approx(1.0, abs=1e-5)
    if L >= 0.3:
        cg = group_velocity("SH1", F0, THICK, CT)
        e = correlation_envelope(sig, EXC)
        j = int(np.argmax(e))
        assert abs(cg * ((refine_peaks(e, [j])[0][0]) * DT - tau) - L) > 1e-3


#: a 6-row PPM EMAT's source lines (row edges) along the axis, their weights, and their length W
P_EMAT = 0.0198727
XI = (np.arange(7) - 3) * P_EMAT / 2
W_LINES = np.array([1.0, -2.0, 2.0, -2.0, 2.0, -2.0, 1.0])
W_AP = 0.02


def array_pulse(L, n=N, dt=DT):
    """The burst from the lines XI (weights W_LINES) to a parallel line a path L from the
    array centre: each line over its own L_j = L - xi_j with exact SH1 dispersion, 1/sqrt(L_j)
    spreading and the mean Fresnel path W^2 / (12 L_j) (the ray model's line-by-line form)."""
    def lines(f, k, kap):
        return sum(w * np.exp(-1j * k * (L - xj + W_AP**2 / (12 * (L - xj))) - kap * (L - xj)) / np.sqrt(L - xj)
                   for w, xj in zip(W_LINES, XI))  # fmt: skip

    return synthetic_sh.sh1_response(EXC, n, dt, CT, THICK, lines)


@pytest.mark.parametrize("L", [0.1, 0.2, 0.4])
def test_near_field_term_removes_the_arrays_1_over_x_bias(L):
    """Near a line array (a 6-row EMAT, 60 mm long) the compensated pulse of the far-field
    operator runs ahead of its path by ~0.23 mm m / L (more than 0.4 mm up to 0.4 m):
    with the array's near-field phase (near_field_phase) it re-compresses at L within
    5 um (0.5 mm grid, parabolic refinement)."""
    x = np.arange(0.05, 0.6, 5e-4)
    sig = array_pulse(L)

    def peak(**kw):
        env = np.abs(compensate(sig, *dispersion_compensation(EXC, DT, N, 0.0, 0.0, THICK, CT, 1, x, **kw)))
        return x[0] + refine_peaks(env, [int(np.argmax(env))])[0][0] * 5e-4

    far = peak()
    assert far - L < -0.4e-3 and abs((far - L) * L + 0.23e-3) < 0.05e-3, (far - L) * L
    near = peak(source_lines=(XI, W_LINES, W_AP))
    assert abs(near - L) < 5e-6, (near - L)
