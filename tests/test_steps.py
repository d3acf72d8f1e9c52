"""Thickness steps: the closed forms of the scalar SH_n plate model, the full-wave
solver against them, and the ray model's partial reflectors against the full-wave
solver (issue 12).

Physics references: the scalar plate equation rho d u_tt = div(mu d grad u) -
mu (n pi)^2 / d u (DESIGN.md section 3) with u and the flux mu d du/dn continuous
at a step, so R = (Z1 - Z2) / (Z1 + Z2), T = 1 + R, Z = mu d k_n (the
transmission-line impedance step; Auld, Acoustic Fields and Waves in Solids,
vol. II, for SH modes; Graff 1975, sec. 8.1, for the dispersion); |R| = 1 where
the far side is evanescent; the energy flux ~ Re(Z) |u|^2.
"""

import json
import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.signal import hilbert

from gwmap.errors import PhysicsError
from gwmap.geometry import Plate, WallLoss
from gwmap.physics import group_velocity, step_impedances, step_reflection, step_transmission
from gwmap.scenario import parse_scenario
from gwmap.simulate.images import plate_walls, thickness_steps, with_steps
from gwmap.simulate.rays import RayModel, trace_paths

CT = 3200.0
MM = 1e-3


def k_sh(n, f, d):
    """SH_n wavenumber sqrt((2 pi f / cT)^2 - (n pi / d)^2), written out here (Graff 8.1)."""
    return math.sqrt((2 * math.pi * f / CT) ** 2 - (n * math.pi / d) ** 2)


# --- closed forms -----------------------------------------------------------------


@pytest.mark.parametrize(
    "mode, f, d2, rounded",
    [("SH1", 227e3, 8.5, 0.20), ("SH0", 227e3, 8.5, 0.08), ("SH0", 161e3, 5.0, 0.33), ("SH1", 227e3, 20.0, -0.45)],
)
def test_worked_examples_at_normal_incidence(mode, f, d2, rounded):
    """DESIGN.md / issue 12 worked values (10 mm steel, cT 3200 m/s): the exact
    algebra (Z = d k written out here) to 1e-12 and the quoted two digits to 0.005."""
    n = int(mode[2])
    z1, z2 = 10 * MM * k_sh(n, f, 10 * MM), d2 * MM * k_sh(n, f, d2 * MM)
    r = step_reflection(mode, f, 10 * MM, d2 * MM, CT)
    assert r == pytest.approx((z1 - z2) / (z1 + z2), rel=1e-12, abs=1e-15)
    assert abs(r.real - rounded) <= 0.005 and abs(r.imag) < 1e-15
    assert step_transmission(mode, f, 10 * MM, d2 * MM, CT) == pytest.approx(2 * z1 / (z1 + z2), rel=1e-12)


def test_sh0_is_the_thickness_ratio_at_any_frequency():
    """SH0 has k = w / cT on both sides: R = (d1 - d2) / (d1 + d2) (1e-12)."""
    f = np.linspace(50e3, 400e3, 8)
    for d2 in (2.0, 5.0, 8.5, 15.0):
        r = step_reflection("SH0", f, 10 * MM, d2 * MM, CT)
        assert np.allclose(r, (10 - d2) / (10 + d2), rtol=0, atol=1e-12)


def test_sh1_below_cutoff_reflects_totally_with_the_evanescent_phase():
    """10 -> 5 mm at 227 kHz (d_c = 7.05 mm): |R| = 1 and, with exp(+i w t) and the
    decaying branch k_n2 = -i kappa, R = exp(i phi), phi = 2 atan(d2 kappa / (d1 k1))
    (1e-12); the quoted |R| = 1 of the issue."""
    f = np.linspace(165e3, 300e3, 12)  # above the 10 mm cutoff, below the 5 mm one (320 kHz)
    r = step_reflection("SH1", f, 10 * MM, 5 * MM, CT)
    assert np.allclose(np.abs(r), 1.0, atol=1e-12)
    k1 = np.sqrt((2 * np.pi * f / CT) ** 2 - (np.pi / 0.01) ** 2)
    kappa = np.sqrt((np.pi / 0.005) ** 2 - (2 * np.pi * f / CT) ** 2)
    assert np.allclose(np.angle(r), 2 * np.arctan(5 * kappa / (10 * k1)), atol=1e-12)
    # the phase falls with frequency: the echo is delayed (group delay -dphi/dw > 0)
    assert np.all(np.diff(np.angle(r)) < 0)


def test_limits_no_step_and_reciprocity():
    """d2 = d1 gives R = 0, T = 1 (1e-15); reversing a step between two propagating
    thicknesses flips R at normal incidence, R(d2 -> d1) = -R(d1 -> d2) (1e-12)."""
    f = np.linspace(180e3, 400e3, 9)  # above the 9 mm cutoff, 177.8 kHz
    assert np.allclose(step_reflection("SH1", f, 10 * MM, 10 * MM, CT), 0.0, atol=1e-15)
    assert np.allclose(step_transmission("SH1", f, 10 * MM, 10 * MM, CT), 1.0, atol=1e-15)
    for d2 in (9.0, 12.0, 20.0):
        a = step_reflection("SH1", f, 10 * MM, d2 * MM, CT)
        b = step_reflection("SH1", f, d2 * MM, 10 * MM, CT)
        assert np.allclose(a, -b, atol=1e-12)


@pytest.mark.parametrize("mode", ["SH0", "SH1", "SH2"])
def test_energy_is_conserved_at_any_incidence(mode):
    """|R|^2 + Re(Z2) / Z1 |T|^2 = 1 (energy flux ~ Re(Z) |u|^2), 1e-12, over
    thicknesses, frequencies and angles, incl. beyond the critical angle (|R| = 1,
    Re Z2 = 0) and into a below-cutoff side (SH1, SH2)."""
    rng = np.random.default_rng(0)
    n = int(mode[2])
    m = 400
    f = rng.uniform(50e3, 600e3, m)
    d1 = rng.uniform(5e-3, 25e-3, m)
    d1 = np.maximum(d1, 1.01 * n * CT / (2 * f))  # the incident side propagates
    d2 = rng.uniform(1e-3, 30e-3, m)
    inc = rng.uniform(-1.4, 1.4, m)
    r = step_reflection(mode, f, d1, d2, CT, inc)
    t = step_transmission(mode, f, d1, d2, CT, inc)
    z1, z2 = step_impedances(mode, f, d1, d2, CT, inc)
    assert np.allclose(t, 1 + r, atol=1e-12)
    flux = np.abs(r) ** 2 + np.where(z1.real > 0, z2.real / np.where(z1.real > 0, z1.real, 1), 0) * np.abs(t) ** 2
    assert np.allclose(flux[z1.real > 0], 1.0, atol=1e-12)
    evanescent = np.abs(z2.real) < 1e-15
    assert np.allclose(np.abs(r[evanescent & (z1.real > 0)]), 1.0, atol=1e-12)
    assert evanescent.any() == (n > 0)  # SH0 has the same k on both sides: never evanescent


def test_critical_angle_into_a_faster_side():
    """SH1 10 -> 20 mm at 227 kHz: k2 = 417 > k1 = 316 rad/m, no critical angle;
    20 -> 10 mm: total reflection beyond asin(k_10 / k_20) = 49.3 deg (1e-12)."""
    k10, k20 = k_sh(1, 227e3, 0.01), k_sh(1, 227e3, 0.02)
    crit = math.asin(k10 / k20)
    assert math.degrees(crit) == pytest.approx(49.3, abs=0.05)
    assert abs(step_reflection("SH1", 227e3, 0.02, 0.01, CT, crit + 0.01)) == pytest.approx(1.0, abs=1e-12)
    assert abs(step_reflection("SH1", 227e3, 0.02, 0.01, CT, crit - 0.05)) < 1.0 - 1e-3
    assert abs(step_reflection("SH1", 227e3, 0.01, 0.02, CT, 1.3)) < 1.0


def test_bad_inputs_raise_physics_errors():
    with pytest.raises(PhysicsError, match="cut off in the incident thickness"):
        step_reflection("SH1", 227e3, 5e-3, 10e-3, CT)
    with pytest.raises(PhysicsError, match="incidence"):
        step_reflection("SH1", 227e3, 10e-3, 8e-3, CT, math.pi / 2)
    with pytest.raises(PhysicsError, match="d2"):
        step_transmission("SH1", 227e3, 10e-3, 0.0, CT)


# --- the ray model's step geometry ---------------------------------------------------

def square(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def test_thickness_steps_keep_only_boundaries_between_propagating_thicknesses():
    """SH1 at 227 kHz, d_c = 7.05 mm: a 8.5 mm region and a 20 mm attachment make
    four step segments each, a 5 mm region none (it is a full wall); a region
    touching the outline has no step along the edge (void behind)."""
    plate = Plate(square(0, 0, 1, 0.5), 0.01,
                  wall_loss=(WallLoss(square(0.1, 0.1, 0.2, 0.2), 8.5e-3), WallLoss(square(0.3, 0.1, 0.4, 0.2), 5e-3),
                             WallLoss(square(0.9, 0.1, 1.0, 0.2), 8.5e-3)),
                  attachments=(WallLoss(square(0.6, 0.1, 0.7, 0.2), 0.02),))  # fmt: skip
    st = thickness_steps(plate, "SH1", 227e3, CT)
    assert len(st) == 4 + 4 + 3
    pairs = sorted(zip(np.round(np.minimum(st.d_plus, st.d_minus) * 1e3, 6), np.round(np.maximum(st.d_plus, st.d_minus) * 1e3, 6)))
    assert pairs == [(8.5, 10.0)] * 7 + [(10.0, 20.0)] * 4
    # the normal points to the side of d_plus
    mid = 0.5 * (st.a + st.b)
    assert np.allclose(plate.thickness_at(mid + 1e-5 * st.normal), st.d_plus)
    assert thickness_steps(Plate(square(0, 0, 1, 0.5), 0.01), "SH1", 227e3, CT) is None


def test_partial_paths_include_the_far_face_through_the_near_one():
    """A 60 mm wide, 8.5 mm strip across the beam: first order in partial
    reflections gives the near face (R), the far face seen through the near one
    (T R' T': two crossings and one reflection from inside) and the edge behind
    (T T' twice, R = +1 at the edge, not a factor); lengths are the unfolded ones."""
    plate = Plate(square(0, 0, 0.6, 0.4), 0.01, wall_loss=(WallLoss(square(0.3, 0.0, 0.36, 0.4), 8.5e-3),))
    walls = plate_walls(plate, "SH1", 227e3, CT)
    st = thickness_steps(plate, "SH1", 227e3, CT)
    sw = with_steps(walls, st)
    src, rec = np.array([0.2, 0.2]), np.array([[0.2, 0.2]])
    p = trace_paths(walls, src, rec, 1, 2.0, steps=st, step_walls=sw)
    on_axis = np.abs(p.arrival[:, 1]) < 1e-9
    lengths = np.sort(p.length[on_axis & (p.arrival[:, 0] < 0)])
    assert np.allclose(lengths, [0.2, 0.32, 0.8], atol=1e-12)  # near face, far face, right edge
    rec_ = p.steps
    for L, n_t, n_r in ((0.2, 0, 1), (0.32, 2, 1), (0.8, 4, 0)):
        row = np.nonzero(on_axis & np.isclose(p.length, L))[0]
        assert len(row) == 1
        mine = rec_["row"] == row[0]
        assert int(np.sum(rec_["transmit"][mine])) == n_t and int(np.sum(~rec_["transmit"][mine])) == n_r
        pieces = rec_["piece_row"] == row[0]
        assert np.isclose(rec_["piece_length"][pieces].sum(), {0.2: 0.0, 0.32: 0.12, 0.8: 0.12}[L])


# --- against the full-wave solver ------------------------------------------------------

XS, XL, WIDTH = 270, 420, 240  # [mm] step at x = XS, plate to XL, strip width
EMAT = (150, 120)
DT = 0.25e-6  # common resampling step [s] (the models' own dt differ with the thickness map)
CASES = [("SH1", 227, 8.5), ("SH1", 227, 5.0), ("SH0", 161, 5.0), ("SH0", 161, 8.5), ("SH1", 227, 20.0)]


def strip(x1, x0=0):
    return [[x0, 0], [x1, 0], [x1, WIDTH], [x0, WIDTH]]


def step_scenario(model, mode, f_khz, x_end=XL, d2=None):
    plate = {"thickness_mm": 10, "outline_mm": strip(x_end)}
    if d2 is not None:
        plate["attachments" if d2 > 10 else "wall_loss"] = [{"polygon_mm": strip(XL, XS), "thickness_mm": d2}]
    data = {"name": "step", "plate": plate,
            "transducer": {"mode": mode, "frequency_khz": f_khz, "directions_deg": [0], "period_mm": 19.87},
            "robot": {"path_mm": [list(EMAT)], "heading": 0},
            "simulation": {"model": model, "duration_us": 170, "cell_mm": 1.5}}  # fmt: skip
    return parse_scenario(json.dumps(data))


def plus_trace(model):
    """The plus receiver's A-scan, resampled to DT (cubic spline: > 17 samples a period, < 1e-4)."""
    x = model.frame(0)[1].astype(float)
    t = np.arange(len(x)) * model.dt
    return CubicSpline(t, x)(np.arange(int(t[-1] / DT)) * DT)


def run(model_name, mode, f_khz, **kw):
    sc = step_scenario(model_name, mode, f_khz, **kw)
    if model_name == "fdtd":
        from gwmap.simulate.fdtd_model import FdtdModel

        return plus_trace(FdtdModel(sc, window=False))
    return plus_trace(RayModel(sc))


def echoes(model_name, mode, f_khz, d2, cache):
    """Gated step echo and edge echo at the same range: (plate with the step) - (plate
    without it) and (plate ending at the step) - (plate without it). The subtraction
    removes the direct wave and every echo that does not meet x = XS; the gate keeps
    the one from x = XS (the next, from the far end, comes 100 us later)."""
    key = (model_name, mode)
    if key not in cache:
        cache[key] = run(model_name, mode, f_khz), run(model_name, mode, f_khz, x_end=XS)
    c, b = cache[key]
    a = run(model_name, mode, f_khz, d2=d2)
    n = min(len(a), len(b), len(c))
    t = np.arange(n) * DT
    cg = group_velocity(mode, f_khz * 1e3, 0.01, CT)
    t_echo = (2 * (XS - EMAT[0]) - 40) * MM / cg + 3.5 / (f_khz * 1e3)
    gate = np.exp(-0.5 * ((t - t_echo) / 25e-6) ** 8)
    return t, (a[:n] - c[:n]) * gate, (b[:n] - c[:n]) * gate


def r_at(f, step, edge):
    """The ratio of the echoes' spectra at f: R of the step at normal incidence."""
    freqs = np.fft.rfftfreq(8192, DT)
    i = int(np.argmin(np.abs(freqs - f)))
    return complex(np.fft.rfft(step, 8192)[i] / np.fft.rfft(edge, 8192)[i])


@pytest.fixture(scope="module")
def measured():
    cache, out = {}, {}
    for mode, f, d2 in CASES:
        out[(mode, d2)] = {m: echoes(m, mode, f, d2, cache) for m in ("fdtd", "ray")}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("mode, f_khz, d2", CASES)
def test_full_wave_step_matches_the_closed_form(measured, mode, f_khz, d2):
    """R from the full-wave solver (step echo over the same plate's edge echo at the
    same range, both at f0) against the closed form. Tolerance |dR| <= 0.02 + 0.12 |R|:
    0.02 for the scheme's wavenumber error (the default cell's -0.16 % in c_g, made
    ~3x larger by the thin side's nearness to cutoff: ~0.003 in R for 10 -> 8.5 SH1)
    and the gate's leakage, and 0.12 rad of phase for where the 4th-order stencil puts
    the step inside its face's cells (h/8 of interface position: 2 k1 h / 8 at 227 kHz).
    Measured |dR|: 0.005, 0.005, 0.018, 0.002, 0.044 (the attachment's phase, 0.1 rad)."""
    _, step, edge = measured[(mode, d2)]["fdtd"]
    r_fw = r_at(f_khz * 1e3, step, edge)
    r_cf = step_reflection(mode, f_khz * 1e3, 10 * MM, d2 * MM, CT)
    assert abs(r_fw - r_cf) <= 0.02 + 0.12 * abs(r_cf), (r_fw, r_cf)
    if d2 == 5.0 and mode == "SH1":
        assert abs(abs(r_fw) - 1.0) < 0.01  # total reflection: tunnelling through 150 mm is exp(-66)
    assert np.sign(r_fw.real) == np.sign(r_cf.real)  # the sign tells a thicker step from a thinner one


@pytest.mark.slow
@pytest.mark.parametrize("mode, f_khz, d2", CASES)
def test_ray_step_echo_matches_the_full_wave(measured, mode, f_khz, d2):
    """Issue 12's check: the ray model's step echo (the partial reflector, or the
    evanescent phase of a below-cutoff step, per frequency bin) against the full-wave
    one: envelope peak within 10 % and its time within 1 us; both models' R at f0
    against the closed form within 0.02 + 0.12 |R| (as above)."""
    t, s_fw, _ = measured[(mode, d2)]["fdtd"]
    t_r, s_ray, e_ray = measured[(mode, d2)]["ray"]
    n = min(len(t), len(t_r))
    env_fw, env_ray = np.abs(hilbert(s_fw[:n])), np.abs(hilbert(s_ray[:n]))
    assert env_ray.max() == pytest.approx(env_fw.max(), rel=0.10)
    assert abs(t[np.argmax(env_ray)] - t[np.argmax(env_fw)]) <= 1e-6
    r_ray = r_at(f_khz * 1e3, s_ray, e_ray)
    r_cf = step_reflection(mode, f_khz * 1e3, 10 * MM, d2 * MM, CT)
    assert abs(r_ray - r_cf) <= 0.02 + 0.12 * abs(r_cf), (r_ray, r_cf)


def strip_scenario(model, x_end, region=True):
    """The step plate with an 8.5 mm strip x = 270..330 mm across it instead of the step."""
    plate = {"thickness_mm": 10, "outline_mm": strip(x_end)}
    if region:
        plate["wall_loss"] = [{"polygon_mm": strip(330, 270), "thickness_mm": 8.5}]
    data = {"name": "strip", "plate": plate,
            "transducer": {"mode": "SH1", "frequency_khz": 227, "directions_deg": [0], "period_mm": 19.87},
            "robot": {"path_mm": [list(EMAT)], "heading": 0},
            "simulation": {"model": model, "duration_us": 300, "cell_mm": 1.5}}  # fmt: skip
    return parse_scenario(json.dumps(data))


@pytest.mark.slow
def test_ray_far_face_and_edge_behind_a_shallow_strip_match_the_full_wave():
    """Through a 60 mm wide 8.5 mm strip (SH1, 227 kHz; c_g 1789 m/s inside against
    2270): the far face seen through the near one (T R' T', from (strip) - (no strip))
    and the edge 90 mm behind the strip (T T' both ways and 120 mm at the slower
    speed: 14 us late; from (strip, edge at 420 mm) - (strip, plate to 800 mm)).
    Envelope peaks within 10 % and their times within 1 us, as for the step; the
    waveforms correlate above 0.98. Legs are not refracted (the paraxial spreading
    correction stands in). Times are envelope centroids in the gates (the far face's
    echo has two humps). Measured: amplitude ratio ray / full-wave 0.97 and 1.07,
    time differences 0.8 and 0.7 us."""
    from gwmap.simulate.fdtd_model import FdtdModel

    traces = {}
    for name in ("fdtd", "ray"):
        make = (lambda s: FdtdModel(s, window=False)) if name == "fdtd" else RayModel
        a, c = plus_trace(make(strip_scenario(name, XL))), plus_trace(make(strip_scenario(name, XL, region=False)))
        d = plus_trace(make(strip_scenario(name, 800)))
        n = min(len(a), len(c), len(d))
        traces[name] = (a[:n] - c[:n], a[:n] - d[:n])
    n = min(len(traces["fdtd"][0]), len(traces["ray"][0]))
    t = np.arange(n) * DT
    for which, (lo, hi) in ((0, (140e-6, 195e-6)), (1, (190e-6, 270e-6))):
        g = (t > lo) & (t < hi)
        fw, ray = traces["fdtd"][which][:n][g], traces["ray"][which][:n][g]
        env_fw, env_ray = np.abs(hilbert(fw)), np.abs(hilbert(ray))
        assert env_ray.max() == pytest.approx(env_fw.max(), rel=0.10), which
        # the far face's echo is split in two humps by the strip's near-cutoff dispersion:
        # its time is the envelope's energy centroid in the gate, not the higher hump's
        t_fw, t_ray = (np.sum(t[g] * e**2) / np.sum(e**2) for e in (env_fw, env_ray))
        assert abs(t_ray - t_fw) <= 1e-6, which
        assert np.corrcoef(fw, ray)[0, 1] > 0.98, which
