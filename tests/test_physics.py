"""Tests of gwmap.physics: material, exact SH_n dispersion, tone burst, PPM EMAT.

References
----------
* SH_n dispersion of a free isotropic plate: Graff, *Wave Motion in Elastic Solids* (1975),
  sec. 8.1; Rose, *Ultrasonic Guided Waves in Solid Media* (2014), ch. 7. Closed forms as
  written in DESIGN.md section 3:  w^2 = cT^2 (k^2 + (n pi / d)^2),  f_c = n cT / (2 d),
  c_p = cT / sqrt(1 - (f_c/f)^2),  c_g = cT sqrt(1 - (f_c/f)^2),  c_g = dw/dk.
* PPM directivity: DESIGN.md section 3 (array factor x aperture factor x |cos|) with the
  row-width element factor documented in PPMEmat.directivity.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gwmap.errors import GwmapError, PhysicsError
from gwmap.physics import (
    MILD_STEEL,
    Material,
    PPMEmat,
    SHMode,
    ToneBurst,
    cutoff_frequency,
    cutoff_thickness,
    group_velocity,
    phase_velocity,
    ppm_frequency,
    wavelength,
    wavenumber,
)

CT = 3200.0  # m/s, the reference work's mild steel (its Table I)
D = 0.010  # m
F0 = 227e3  # Hz
LAM_OP = CT / math.sqrt(1 - (CT / (2 * D) / F0) ** 2) / F0  # operating wavelength, 19.87 mm

# hypothesis must not write its example database into the working tree
PROPERTY = settings(database=None, max_examples=200, deadline=None)


# ---------------------------------------------------------------------- material


def test_mild_steel_preset_and_shear_modulus():
    # issue 2: mild_steel = 7900 kg/m^3, 5900 m/s, 3200 m/s; mu = rho cT^2 (exact arithmetic)
    assert (MILD_STEEL.density, MILD_STEEL.longitudinal_velocity, MILD_STEEL.shear_velocity) == (7900.0, 5900.0, 3200.0)
    assert MILD_STEEL.shear_modulus == pytest.approx(7900.0 * 3200.0**2, rel=1e-15)


@pytest.mark.parametrize("field", ["density", "longitudinal_velocity", "shear_velocity"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "7900", None])
def test_material_rejects_non_positive_or_non_finite(field, bad):
    values = dict(density=7900.0, longitudinal_velocity=5900.0, shear_velocity=3200.0)
    values[field] = bad
    with pytest.raises(PhysicsError, match=field):
        Material(**values)


def test_material_requires_positive_poisson_ratio():
    # nu = (cL^2 - 2 cT^2) / (2 (cL^2 - cT^2)) > 0  <=>  cT < cL / sqrt(2)
    Material(7900.0, 5900.0, 0.999 * 5900.0 / math.sqrt(2))
    with pytest.raises(PhysicsError, match="shear_velocity"):
        Material(7900.0, 5900.0, 1.001 * 5900.0 / math.sqrt(2))


def test_material_accepts_numpy_scalars():
    # values read from arrays are numpy scalars; a valid number must not be refused
    m = Material(np.float32(7900.0), np.int64(5900), np.float32(3200.0))
    assert m.shear_modulus == pytest.approx(7900.0 * 3200.0**2, rel=1e-6)


# ---------------------------------------------------------------------- dispersion


def test_sh1_operating_point_closed_forms():
    """SH1, 10 mm steel, 227 kHz (DESIGN.md sec. 3 check values), tolerance 1e-6 relative."""
    fc = CT / (2 * D)
    r = math.sqrt(1 - (fc / F0) ** 2)
    assert cutoff_frequency("SH1", D, CT) == pytest.approx(160e3, rel=1e-12)
    cg = group_velocity("SH1", F0, D, CT)
    cp = phase_velocity("SH1", F0, D, CT)
    lam = wavelength("SH1", F0, D, CT)
    k = wavenumber("SH1", F0, D, CT)
    assert cg == pytest.approx(CT * r, rel=1e-6)
    assert cp == pytest.approx(CT / r, rel=1e-6)
    assert lam == pytest.approx(CT / r / F0, rel=1e-6)
    assert k == pytest.approx(math.sqrt((2 * math.pi * F0 / CT) ** 2 - (math.pi / D) ** 2), rel=1e-6)
    # the numbers quoted in issue 2, to the digits quoted
    assert cg == pytest.approx(2269.95, abs=0.005)
    assert cp == pytest.approx(4511.1, abs=0.05)
    assert lam * 1e3 == pytest.approx(19.87, abs=0.005)
    # the paper's 2159 m/s (commercial tool) is NOT the exact value
    assert abs(cg - 2159.0) > 100.0


def test_cutoff_thickness_of_sh1_at_227khz():
    # d_c = n cT / (2 f): 5 mm plate is below it (cutoff 320 kHz, DESIGN.md sec. 3)
    assert cutoff_thickness("SH1", F0, CT) == pytest.approx(CT / (2 * F0), rel=1e-12)
    assert cutoff_frequency("SH1", 0.005, CT) == pytest.approx(320e3, rel=1e-12)


def test_sh1_in_5mm_plate_at_227khz_raises_named_error():
    with pytest.raises(PhysicsError) as info:
        group_velocity("SH1", F0, 0.005, CT)
    msg = str(info.value)
    for part in ("SH1", "5 mm", "227 kHz", "320 kHz"):
        assert part in msg, f"{part!r} missing from {msg!r}"


@pytest.mark.parametrize("fn", [wavenumber, phase_velocity, group_velocity, wavelength])
@pytest.mark.parametrize("f", [F0 / 2, 160e3, np.array([300e3, 150e3])])
def test_below_or_at_cutoff_raises_never_nan(fn, f):
    with pytest.raises(PhysicsError, match="SH1"):
        fn("SH1", f, D, CT)


@pytest.mark.parametrize("args", [(F0, 0.0, CT), (F0, -D, CT), (F0, math.nan, CT), (F0, D, -CT), (-F0, D, CT), (math.inf, D, CT)])
def test_non_physical_arguments_raise(args):
    with pytest.raises(PhysicsError):
        group_velocity("SH1", *args)


def test_sh0_is_non_dispersive():
    # SH0: f_c = 0, so c_p = c_g = cT at every frequency (Graff 1975 sec. 8.1), exact
    f = np.geomspace(1.0, 5e6, 50)
    assert cutoff_frequency("SH0", D, CT) == 0.0
    np.testing.assert_allclose(phase_velocity("SH0", f, D, CT), CT, rtol=1e-14)
    np.testing.assert_allclose(group_velocity("SH0", f, D, CT), CT, rtol=1e-14)
    np.testing.assert_allclose(wavelength("SH0", f, D, CT), CT / f, rtol=1e-13)


@PROPERTY
@given(
    n=st.integers(0, 6),
    d=st.floats(1e-3, 0.1),
    ct=st.floats(500.0, 7000.0),
    above=st.floats(1e-4, 20.0),
)
def test_phase_times_group_velocity_is_ct_squared(n, d, ct, above):
    """c_p c_g = cT^2 for every SH_n above cutoff (Rose 2014 ch. 7), 1e-9 relative."""
    fc = n * ct / (2 * d)
    f = (fc if n else ct / d) * (1 + above)
    cp = phase_velocity(n, f, d, ct)
    cg = group_velocity(n, f, d, ct)
    assert math.isfinite(cp) and math.isfinite(cg)
    assert cp * cg == pytest.approx(ct**2, rel=1e-9)
    assert cg <= ct * (1 + 1e-12) <= cp * (1 + 1e-12)
    # wavelength and wavenumber are the same relation: k = 2 pi / lambda = 2 pi f / c_p
    assert wavenumber(n, f, d, ct) == pytest.approx(2 * math.pi * f / cp, rel=1e-9)
    assert wavelength(n, f, d, ct) == pytest.approx(cp / f, rel=1e-9)


@PROPERTY
@given(n=st.integers(1, 4), d=st.floats(2e-3, 0.05), above=st.floats(0.05, 5.0))
def test_group_velocity_is_dw_dk(n, d, above):
    """c_g = d omega / d k (Graff 1975 eq. for group velocity), central difference, 1e-6 relative."""
    f = n * CT / (2 * d) * (1 + above)
    df = 1e-5 * f
    dk = wavenumber(n, f + df, d, CT) - wavenumber(n, f - df, d, CT)
    assert 2 * math.pi * 2 * df / dk == pytest.approx(group_velocity(n, f, d, CT), rel=1e-6)


@PROPERTY
@given(n=st.integers(0, 4), d=st.floats(2e-3, 0.05), above=st.floats(1e-3, 5.0))
def test_ppm_frequency_inverts_wavelength(n, d, above):
    """f_n(p) = cT sqrt(1/p^2 + (n/(2d))^2) is the inverse of lambda(f) (DESIGN.md sec. 3), 1e-9."""
    f = (n * CT / (2 * d) if n else CT / d) * (1 + above)
    p = wavelength(n, f, d, CT)
    assert ppm_frequency(n, p, d, CT) == pytest.approx(f, rel=1e-9)
    if n:  # d_c(f_c(d)) = d
        assert cutoff_thickness(n, cutoff_frequency(n, d, CT), CT) == pytest.approx(d, rel=1e-12)


def test_ppm_frequency_at_the_operating_period():
    lam = wavelength("SH1", F0, D, CT)
    assert ppm_frequency("SH1", lam, D, CT) == pytest.approx(F0, rel=1e-12)
    assert ppm_frequency("SH0", lam, D, CT) == pytest.approx(CT / lam, rel=1e-12)
    with pytest.raises(PhysicsError, match="period"):
        ppm_frequency("SH1", 0.0, D, CT)


@pytest.mark.parametrize("ct", [-CT, 0.0, math.nan, math.inf])
def test_ppm_frequency_rejects_a_bad_shear_velocity(ct):
    # like every other SH relation here: a PhysicsError naming the argument, never NaN / < 0
    with pytest.raises(PhysicsError, match="shear_velocity"):
        ppm_frequency("SH1", LAM_OP, D, ct)


@pytest.mark.parametrize("text, order", [("SH1", 1), ("sh0", 0), (" SH12 ", 12), (3, 3), (np.int64(2), 2)])
def test_mode_parse(text, order):
    assert SHMode.parse(text).order == order
    assert str(SHMode.parse(text)) == f"SH{order}"


@pytest.mark.parametrize("bad", ["A0", "SH", "SH1.5", "S1", True, -1, "SH-1", 1.0])
def test_mode_parse_rejects(bad):
    with pytest.raises(PhysicsError):
        SHMode.parse(bad)


def test_physics_error_is_a_gwmap_error():
    assert issubclass(PhysicsError, GwmapError)


# ---------------------------------------------------------------------- excitation


def test_tone_burst_shape():
    b = ToneBurst(F0, 7)
    assert b.duration == pytest.approx(7 / F0, rel=1e-15)
    assert b.bandwidth == pytest.approx(2 * F0 / 7, rel=1e-15)
    t, s = b.samples(1 / (50 * F0))
    assert t[0] == 0.0 and t[-1] <= b.duration
    assert s[0] == 0.0 and abs(s[-1]) < 1e-9
    assert 0.95 < np.max(np.abs(s)) <= 1.0
    # zero outside [0, N/f0]
    assert np.all(b(np.array([-1e-6, b.duration + 1e-9, 1.0])) == 0.0)
    # Hann x sine, evaluated directly
    tt = np.linspace(0, b.duration, 101)
    np.testing.assert_allclose(b(tt), 0.5 * (1 - np.cos(2 * np.pi * F0 * tt / 7)) * np.sin(2 * np.pi * F0 * tt), atol=1e-15)


def test_tone_burst_spectrum_matches_numerical_fourier_transform():
    """Analytic S(f) = int s(t) exp(-2 pi i f t) dt vs a fine Riemann sum of the samples.

    The burst and its first two derivatives vanish at both ends, so the sum converges far
    faster than dt^2; tolerance 1e-6 of the spectrum's peak.
    """
    b = ToneBurst(F0, 7)
    dt = 1 / (400 * F0)
    t, s = b.samples(dt)
    f = np.linspace(0.0, 3 * F0, 301)
    numeric = dt * np.exp(-2j * np.pi * np.outer(f, t)) @ s
    analytic = b.spectrum(f)
    peak = np.max(np.abs(analytic))
    assert np.max(np.abs(analytic - numeric)) < 1e-6 * peak
    # the FFT of the zero-padded samples gives the same on its own bins
    nfft = 1 << 16
    ff = np.fft.rfftfreq(nfft, dt)[:2000]
    fft = dt * np.fft.rfft(s, nfft)[:2000]
    assert np.max(np.abs(b.spectrum(ff) - fft)) < 1e-6 * peak
    # |S(f0)| = T/4 for a unit sine under a Hann window (mean of the window 1/2, times 1/2)
    assert abs(b.spectrum([F0])[0]) == pytest.approx(b.duration / 4, rel=1e-3)
    # the main lobe ends at f0 +- 2 f0 / N
    assert np.all(np.abs(b.spectrum([F0 - b.bandwidth, F0 + b.bandwidth])) < 0.01 * peak)


@pytest.mark.parametrize("kw", [dict(frequency=0.0, cycles=7), dict(frequency=-1.0, cycles=7), dict(frequency=F0, cycles=0.5),
                                dict(frequency=math.nan, cycles=7), dict(frequency=F0, cycles=math.inf)])
def test_tone_burst_validation(kw):
    with pytest.raises(PhysicsError):
        ToneBurst(**kw)


def test_tone_burst_samples_reject_bad_dt():
    with pytest.raises(PhysicsError, match="dt"):
        ToneBurst(F0, 7).samples(0.0)


# ---------------------------------------------------------------------- PPM EMAT


@pytest.fixture(scope="module")
def emat():
    return PPMEmat(rows=6, period=wavelength("SH1", F0, D, CT), aperture=0.020, receiver_offset=0.040)


K0 = wavenumber("SH1", F0, D, CT)


def _directivity_reference(e, theta, k):
    """DESIGN.md sec. 3 formula plus the row-width element factor, written out without diric."""
    c, s = np.cos(theta), np.sin(theta)
    ap = np.abs(np.sinc(k * e.aperture * s / 2 / np.pi))
    el = np.abs(np.sinc(k * e.period * c / 4 / np.pi))
    psi = k * (e.period / 2) * c + np.pi
    den = e.rows * np.sin(psi / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        arr = np.where(np.abs(den) < 1e-12, 1.0, np.abs(np.sin(e.rows * psi / 2) / den))
    return ap * el * arr * np.abs(c)


def test_directivity_formula(emat):
    th = np.linspace(-np.pi, np.pi, 721)
    ref = _directivity_reference(emat, th, K0)
    np.testing.assert_allclose(emat.directivity(th, K0, normalise=False), ref, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(emat.directivity(th, K0), ref / _directivity_reference(emat, 0.0, K0), rtol=1e-9, atol=1e-15)


def test_directivity_is_symmetric_front_back_and_left_right(emat):
    # DESIGN.md sec. 3: the PPM is bidirectional, D(theta) = D(pi - theta) = D(-theta), 1e-12
    th = np.linspace(0, np.pi / 2, 181)
    d = emat.directivity(th, K0)
    np.testing.assert_allclose(emat.directivity(np.pi - th, K0), d, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(emat.directivity(-th, K0), d, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(emat.directivity(th + np.pi, K0), d, rtol=1e-12, atol=1e-15)


def test_directivity_peaks_on_the_axis(emat):
    th = np.linspace(-np.pi, np.pi, 3601)
    d = emat.directivity(th, K0)
    assert emat.directivity(0.0, K0) == pytest.approx(1.0, abs=1e-15)
    assert emat.directivity(np.pi, K0) == pytest.approx(1.0, abs=1e-12)
    assert np.max(d) <= 1.0 + 1e-12
    assert np.all(d[np.abs(np.abs(th) - np.pi / 2) < np.pi / 2 - np.radians(2)] >= 0)
    off = (np.abs(th) > np.radians(1)) & (np.abs(th) < np.radians(179))
    assert np.max(d[off]) < 1.0
    assert emat.directivity(np.pi / 2, K0) < 1e-12  # no SH along the rows (|cos| factor)


def test_half_power_beamwidth(emat):
    hp = emat.half_power_beamwidth(K0)
    # sane: a 20 mm aperture at lambda = 19.9 mm gives a wide beam, well inside (10, 90) deg
    assert 10.0 < math.degrees(hp) < 90.0
    assert emat.directivity(hp / 2, K0) == pytest.approx(1 / math.sqrt(2), abs=1e-6)
    inner = np.linspace(0, hp / 2 * 0.999, 200)
    assert np.all(emat.directivity(inner, K0) > 1 / math.sqrt(2))
    # wide aperture: the aperture sinc dominates; sinc(x) = 1/sqrt(2) at x = 1.39156 gives
    # half-width asin(2 * 1.39156 / (k W)), the other factors are ~1 there (1% tolerance)
    wide = PPMEmat(6, emat.period, 0.2, 0.04)
    expect = 2 * math.asin(2 * 1.39156 / (K0 * 0.2))
    assert wide.half_power_beamwidth(K0) == pytest.approx(expect, rel=0.01)
    assert wide.half_power_beamwidth(K0) < hp


def test_emat_geometry(emat):
    lam = emat.period
    assert emat.length == pytest.approx(3 * lam, rel=1e-15)
    assert emat.footprint_radius == pytest.approx(math.hypot(max(1.5 * lam, 0.04), 0.01), rel=1e-15)
    a = math.radians(30)
    ax = np.array([math.cos(a), math.sin(a)])
    nr = np.array([-ax[1], ax[0]])
    c = np.array([0.1, 0.2])
    ends, w = emat.source_lines(c, a)
    # N + 1 row boundaries p/2 apart, weights of the derivative of +1, -1, ... : 1, -2, 2, ..., -2, 1
    assert ends.shape == (7, 2, 2)
    np.testing.assert_array_equal(w, [1, -2, 2, -2, 2, -2, 1])
    mids = ends.mean(axis=1)
    np.testing.assert_allclose((mids - c) @ ax, -1.5 * lam + np.arange(7) * lam / 2, atol=1e-15)
    np.testing.assert_allclose((mids - c) @ nr, 0.0, atol=1e-15)
    np.testing.assert_allclose((ends[:, 1] - ends[:, 0]) @ nr, 0.02, rtol=1e-12)
    rec = emat.receiver_lines(c, a)
    assert rec.shape == (2, 2, 2)
    np.testing.assert_allclose((rec.mean(axis=1) - c) @ ax, [-0.04, 0.04], atol=1e-15)
    np.testing.assert_allclose((rec[:, 1] - rec[:, 0]) @ nr, 0.02, rtol=1e-12)


@pytest.mark.parametrize("kw", [dict(rows=0), dict(rows=2.5), dict(period=0.0), dict(aperture=-0.02),
                                dict(receiver_offset=math.nan), dict(period=math.inf)])
def test_emat_validation(kw):
    values = dict(rows=6, period=0.02, aperture=0.02, receiver_offset=0.04)
    values.update(kw)
    with pytest.raises(PhysicsError):
        PPMEmat(**values)
