"""The full-wave scheme's own dispersion (gwmap.physics.stencil) and its removal in ranging.

References: the 4th-order staggered first difference (1, -27, 27, -1) / (24 h) and its
symbol K(q) = (27 sin(qh/2) - sin(3qh/2)) / (12 h) (Levander, Geophysics 53 (1988)
1425-1436, eq. 4; Fornberg 1988); the SH_n dispersion w^2 = c_T^2 (k^2 + (n pi/d)^2)
(Graff 1975, sec. 8.1).
"""

import math

import numpy as np
import pytest

from gwmap.physics import group_velocity, wavelength
from gwmap.physics.stencil import stencil_symbol, stencil_wavenumber

F0, D, CT = 227e3, 0.010, 3200.0
H = wavelength("SH1", F0, D, CT) / 13.0  # the solver's default cell


def test_symbol_is_the_difference_applied_to_a_plane_wave():
    """D exp(i q x) sampled on the staggered points equals i K(q) exp(i q x) to round-off."""
    q = np.linspace(10.0, 0.9 * math.pi / H, 7)
    x = 0.0123
    taps = np.array([1.0, -27.0, 27.0, -1.0]) / (24.0 * H)
    pts = x + np.array([-1.5, -0.5, 0.5, 1.5]) * H
    applied = np.array([taps @ np.exp(1j * qq * pts) for qq in q])
    assert np.allclose(applied, 1j * stencil_symbol(q, H) * np.exp(1j * q * x), rtol=1e-12, atol=0)


def test_wavenumber_solves_the_discrete_relation_and_tends_to_the_continuum():
    """K(k cos phi)^2 + K(k sin phi)^2 = kappa^2 to 1e-10 relative; the error k/kappa - 1
    falls as h^4 (a 4th-order scheme): halving the cell divides it by 16 within 2 %
    (the h^6 term: 15.7-15.9 measured)."""
    kappa = np.array([300.0, 400.0, 500.0])
    for phi in (0.0, 0.3, math.pi / 4):
        k = stencil_wavenumber(kappa, H, phi)
        lhs = stencil_symbol(k * math.cos(phi), H) ** 2 + stencil_symbol(k * math.sin(phi), H) ** 2
        assert np.allclose(lhs, kappa**2, rtol=1e-10)
        assert np.all(k > kappa)
        e1 = stencil_wavenumber(kappa, H, phi) / kappa - 1
        e2 = stencil_wavenumber(kappa, H / 2, phi) / kappa - 1
        assert np.allclose(e1 / e2, 16.0, rtol=0.02)
    mean = stencil_wavenumber(kappa, H)
    assert np.all((mean > stencil_wavenumber(kappa, H, math.pi / 4)) & (mean < stencil_wavenumber(kappa, H, 0.0)))


def test_group_velocity_error_of_the_default_cell():
    """The scheme's c_g at f0 along the grid axis and the diagonal, from the relation
    (what the module docstring states: 0.13 % and 0.03 % slow, 0.08 % on average)."""
    f = np.array([F0 * (1 - 1e-4), F0 * (1 + 1e-4)])
    kappa = 2 * np.pi * np.sqrt(f**2 - (CT / (2 * D)) ** 2) / CT
    cg = group_velocity("SH1", F0, D, CT)
    errs = []
    for phi in (0.0, math.pi / 4, None):
        k = stencil_wavenumber(kappa, H, phi)
        errs.append(2 * np.pi * (f[1] - f[0]) / (k[1] - k[0]) / cg - 1)
    assert errs[0] == pytest.approx(-1.26e-3, abs=0.05e-3)
    assert errs[1] == pytest.approx(-0.32e-3, abs=0.05e-3)
    assert errs[2] == pytest.approx(-0.79e-3, abs=0.05e-3)


@pytest.mark.slow
def test_full_wave_range_at_one_metre_matches_the_exact_dispersion(tmp_path):
    """Issue 15 item 5: a far wall ranged by the dispersion ranger from full-wave scans
    is within 1 mm of the same wall ranged from ray-model scans (exact continuum
    dispersion) at 0.4 and 1.0 m on the grid axis, with the scheme's wavenumber; with
    the continuum's it is ~1.6 mm long per metre (measured: 0.62 and 1.42 mm; corrected
    0.29 and 0.49 mm). Plate 1.15 x 1.3 m, side walls 0.65 m off the axis so that no
    side bounce falls within 0.3 m of path of the far wall's echo."""
    from dataclasses import replace

    from gwmap.probe import ProbePhysics
    from gwmap.ranging import DispersionRanger, _path_grid
    from gwmap.scans import read_scans
    from gwmap.scenario import parse_scenario
    from gwmap.signal import refine_peaks
    from gwmap.simulate.acquire import acquire

    length, width, xs = 1.15, 1.3, (0.13, 0.745)
    text = f"""
name: range-at-a-metre
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [{length * 1e3}, 0], [{length * 1e3}, {width * 1e3}], [0, {width * 1e3}]]
transducer:
  frequency_khz: 227
  directions_deg: [0]
robot:
  path_mm: [[{xs[0] * 1e3}, {width * 500}], [{xs[1] * 1e3}, {width * 500}]]
  step_mm: {(xs[1] - xs[0]) * 1e3}
simulation:
  model: MODEL
  duration_us: 960
"""

    def far_wall_paths(model):
        sc = parse_scenario(text.replace("MODEL", model))
        acquire(sc, tmp_path / f"{model}.h5")
        scans = read_scans(tmp_path / f"{model}.h5")
        probe = ProbePhysics.from_header(scans.header)
        x = _path_grid(scans.header)
        rangers = [DispersionRanger(scans.header, x, p) for p in (probe, replace(probe, scheme_cell=None))]
        s = scans.header.receiver_offset
        out = []
        for k in range(scans.n_frames):
            r = length - float(scans.probe_positions[k][0])
            row = []
            for rg in rangers:
                env = rg(scans.samples[k].astype(float))[1]  # plus receiver: the far wall's side
                near = np.flatnonzero(np.abs(x - (2 * r - s)) < 0.02)
                pos, _ = refine_peaks(env, np.array([near[np.argmax(env[near])]]))
                row.append(float(x[0] + pos[0] * (x[1] - x[0])))
            out.append((r, row))
        return out, probe

    full, probe = far_wall_paths("fdtd")
    ray, _ = far_wall_paths("ray")
    assert probe.scheme_cell == pytest.approx(H, rel=1e-6)
    for (r, (fixed, raw)), (_, (exact, _)) in zip(full, ray):
        err_fixed, err_raw = (fixed - exact) / 2, (raw - exact) / 2
        print(f"far wall at {r:.3f} m: range error {err_fixed * 1e3:+.3f} mm (continuum k: {err_raw * 1e3:+.3f} mm)")
        assert abs(err_fixed) <= 1e-3 * max(r, 0.5)
        assert err_raw > err_fixed  # the scheme's waves are slow: uncorrected ranges read long
    far = int(np.argmax([r for r, _ in full]))
    assert (full[far][1][1] - ray[far][1][0]) / 2 > 1.2e-3  # uncorrected, at 1 m: past the target
