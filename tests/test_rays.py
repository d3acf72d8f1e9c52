"""The ray (image-source) model: geometry of the image sources, propagation, and
agreement with the full-wave model and the ranging chain.

Physics references: SH_n dispersion and the 2-D Green's function of the
Helmholtz equation -i/4 H0^(2)(k r) (Graff 1975, sec. 8.1; Morse & Feshbach
1953); unit reflection of SH at a free edge (Neumann boundary: the image
source has the same sign); image sources and their visibility (Allen &
Berkley 1979, Borish 1984); pseudo pulse-echo range R = (c_g t + s) / 2
(DESIGN.md section 3); UTD for a hard wedge (Kouyoumjian & Pathak 1974).
"""

import json
import math
import pickle

import numpy as np
import pytest

from gwmap.geometry import Plate
from gwmap.physics import wavenumber
from gwmap.ranging import RANGERS, path_envelopes, range_scans
from gwmap.scans import ScanSet
from gwmap.scenario import parse_scenario
from gwmap.signal import correlation_envelope
from gwmap.simulate import rays
from gwmap.simulate.rays import RayModel, image_sources, plate_walls, trace_paths, transmit_pattern

MM = 1e-3


def scenario(outline, path, directions=(0,), heading=0, duration_us=None, holes=(), wall_loss=(), **sim):
    sim = {"model": "ray", **sim}
    if duration_us is not None:
        sim["duration_us"] = duration_us
    data = {
        "name": "ray-test",
        "plate": {"thickness_mm": 10, "outline_mm": [list(p) for p in outline], "holes_mm": [[list(p) for p in h] for h in holes],
                  "wall_loss": list(wall_loss)},
        "transducer": {"frequency_khz": 227, "directions_deg": list(directions)},
        "robot": {"path_mm": [list(p) for p in path], "heading": heading},
        "simulation": sim,
    }  # fmt: skip
    return parse_scenario(json.dumps(data))  # JSON is YAML


def rect(w, h, x0=0.0, y0=0.0):
    return [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]


def scan_set(model):
    plan = model.plan
    frames = np.stack([model.frame(k) for k in range(model.n_frames)])
    ref = np.array([model.reference_index(k) for k in range(model.n_frames)], np.int32)
    return ScanSet(model.header(), frames, plan.poses, plan.positions, plan.angles, ref, np.arange(model.n_frames))


def first_ranges(model):
    return range_scans(scan_set(model)).first_ranges()


# --- geometry -------------------------------------------------------------------


def test_convex_plate_has_one_first_order_image_per_edge():
    """Inside a convex polygon the source is in front of every edge's line, so
    each edge gives exactly one first-order image (Allen & Berkley 1979); exact count."""
    hexagon = [(300 + 200 * math.cos(a), 300 + 200 * math.sin(a)) for a in np.radians(np.arange(0, 360, 60) + 10)]
    walls = plate_walls(Plate(np.array(hexagon) * MM, 0.01))
    levels = image_sources(walls, (0.31, 0.27), max_order=1)
    assert len(walls) == 6
    assert len(levels[0]) == 6
    # each image is the mirror of the source: the edge's line is its perpendicular bisector
    for pos, w in zip(levels[0].position, levels[0].wall):
        mid = 0.5 * (pos + np.array([0.31, 0.27]))
        assert abs(mid @ walls.normal[w] - walls.offset[w]) < 1e-12


def test_non_convex_plate_has_fewer_first_order_images_than_edges():
    """An L-shaped plate seen from its lower arm at (320, 70) mm: the re-entrant edge
    x = 150 mm faces away (the source is behind its line), so 5 of the 6 edges give
    an image; of these the top edge y = 400 mm (x 0..150 mm) has its normal-incidence
    point off the segment, so 4 paths back to the source remain (exact counts)."""
    L = [(0, 0), (400, 0), (400, 150), (150, 150), (150, 400), (0, 400)]
    walls = plate_walls(Plate(np.array(L) * MM, 0.01))
    src = np.array([0.32, 0.07])
    assert len(walls) == 6
    assert len(image_sources(walls, src, max_order=1)[0]) == 5
    p = trace_paths(walls, src, [src], max_order=1)
    mirrors = {(round(x / MM), round(y / MM)) for x, y in p.image}
    assert mirrors == {(320, -70), (480, 70), (320, 230), (-320, 70)}, mirrors


def test_images_behind_a_hole_are_not_visible():
    """A square hole between the source and the top edge: the top edge's image
    exists (the source is in front of its line) but its path runs through the
    hole, so it is not visible; with the hole removed it is (control). The hole's
    far faces give no image at all (the source is behind their lines)."""
    outline = np.array(rect(400, 400)) * MM
    hole = np.array(rect(100, 100, 150, 150)) * MM
    src = np.array([0.2, 0.06])
    receivers = [src + (-0.04, 0.0), src + (0.04, 0.0)]
    with_hole = plate_walls(Plate(outline, 0.01, holes=(hole,)))
    without = plate_walls(Plate(outline, 0.01))
    top_image = np.array([0.2, 0.74])  # mirror of the source in y = 400 mm

    lev = image_sources(with_hole, src, 1)[0]
    assert len(with_hole) == 8 and len(lev) == 5  # 4 outer edges + the hole's near face (y = 150 mm)
    assert np.any(np.all(np.isclose(lev.position, top_image), axis=1))
    p = trace_paths(with_hole, src, receivers, 1)
    assert not np.any(np.all(np.isclose(p.image, top_image), axis=1))
    assert np.sum(np.all(np.isclose(p.image, [0.2, 0.24]), axis=1)) == 2  # the hole's face, both receivers

    q = trace_paths(without, src, receivers, 1)
    assert np.sum(np.all(np.isclose(q.image, top_image), axis=1)) == 2


def test_second_order_corner_path_has_the_unfolded_length():
    """A rectangle's corner reflects through two images (x- and y-mirror, which
    commute): exactly one of the two orders is geometrically valid for a given
    receiver, and its length is the distance to the doubly mirrored source; 1e-12 m."""
    walls = plate_walls(Plate(np.array(rect(500, 300)) * MM, 0.01))
    src, rec = np.array([0.12, 0.08]), np.array([0.20, 0.05])
    p = trace_paths(walls, src, [rec], 2)
    corner = np.hypot(0.20 + 0.12, 0.05 + 0.08)
    hit = np.abs(p.length - corner) < 1e-12
    assert np.sum(hit) == 1 and p.order[hit][0] == 2
    assert np.allclose(p.image[hit][0], [-0.12, -0.08])
    # every first-order path of a rectangle is visible from inside it
    assert np.sum(p.order == 1) == 4


# --- propagation ----------------------------------------------------------------


def test_transmit_pattern_modulus_is_the_ppm_directivity():
    """|A(theta)| / |A(0)| of the exact line-source far field equals
    PPMEmat.directivity (array x element x aperture x |cos| factors) to 1e-9."""
    sc = scenario(rect(300, 300), [(150, 150)])
    emat = sc.transducer.emat
    k = np.array([wavenumber("SH1", 227e3, 0.01, 3200.0)])
    th = np.radians(np.linspace(-85, 265, 71))
    a = np.abs(transmit_pattern(emat, np.cos(th), np.sin(th), k)[:, 0])
    a0 = np.abs(transmit_pattern(emat, [1.0], [0.0], k)[0, 0])
    assert np.allclose(a / a0, emat.directivity(th, k[0]), rtol=0, atol=1e-9)


def test_line_by_line_sum_tends_to_the_far_field_pattern():
    """The image of every source line propagated on its own tends, far from the
    EMAT (50 m >> 2 D^2 / lambda = 0.36 m), to the analytic pattern at the centre
    frequency; within 1% of the on-axis level."""
    sc = scenario(rect(300, 300), [(150, 150)], duration_us=300)
    m = RayModel(sc)
    ib = int(np.argmin(np.abs(m._k - m.wavenumber)))
    on = abs(m.path_spectrum(50.0, 0.0)[ib])
    for deg in (10.0, 20.0, 30.0, 150.0):
        got = abs(m.path_spectrum(50.0, deg)[ib]) / on
        want = sc.transducer.emat.directivity(math.radians(deg), m._k[ib])
        assert abs(got - want) < 0.01, (deg, got, want)


def test_line_by_line_images_match_the_exact_near_field_on_axis():
    """Near field of the 60 mm array: on the axis, the echo model (each source line
    on its own, far field across the 20 mm aperture plus its mean Fresnel delay)
    against the exact double integral of the 2-D Green's function over the source
    lines and a receiver line (the direct-wave computation) at 0.1-0.4 m: the
    matched-filter envelope peak within 0.06 us and its height within 1.5%."""
    sc = scenario(rect(300, 300), [(150, 150)], duration_us=300)
    m = RayModel(sc)
    emat = sc.transducer.emat
    nfft = m._nfft
    exc = m.burst.samples(m.dt)[1]
    spec = np.fft.rfft(exc, nfft)
    f = np.fft.rfftfreq(nfft, m.dt)
    kk = (2 * math.pi * f / 3200.0) ** 2 - (math.pi / 0.01) ** 2
    k, kap = np.sqrt(np.maximum(kk, 0)), np.sqrt(np.maximum(-kk, 0))
    ends, w = emat.source_lines((0.0, 0.0), 0.0)

    def peak(trace):
        env = correlation_envelope(trace, exc)
        i = int(np.argmax(env))
        a, b, c = env[i - 1 : i + 2]
        return (i + 0.5 * (a - c) / (a - 2 * b + c)) * m.dt, b

    for D in (0.1, 0.2, 0.4):
        T = (w[:, None] * rays.line_to_line(k, kap, np.abs(D - ends[:, 0, 0]), emat.aperture)).sum(axis=0)
        t_ex, a_ex = peak(np.fft.irfft(spec * T, nfft)[: m.n_samples] * m.scale)
        t_ray, a_ray = peak(m.path_response(D))
        assert abs(t_ray - t_ex) < 0.06e-6, (D, t_ray - t_ex)
        assert abs(a_ray / a_ex - 1) < 0.015, (D, a_ray / a_ex)


def test_amplitude_falls_as_one_over_sqrt_path_length_without_directivity():
    """2-D cylindrical spreading: with an isotropic source the energy of an echo
    (dispersion conserves it) falls as 1/L, i.e. the amplitude as 1/sqrt(L), and so
    does the dispersion-compensated envelope peak; within 2%."""
    sc = scenario(rect(300, 300), [(150, 150)], duration_us=1000)
    m = RayModel(sc, directivity=False)
    lengths = np.array([0.2, 0.4, 0.8, 1.2])
    traces = np.stack([m.path_response(L) for L in lengths])
    rms = np.sqrt(np.sum(traces**2, axis=1))
    assert np.allclose(rms * np.sqrt(lengths) / (rms[0] * math.sqrt(lengths[0])), 1.0, atol=0.02)
    x = np.arange(0.0, 1.5, 2e-4)
    env = RANGERS["dispersion"](m.header(), x)(traces)
    peak = env.max(axis=1)
    at = x[env.argmax(axis=1)]
    assert np.allclose(peak * np.sqrt(lengths) / (peak[0] * math.sqrt(lengths[0])), 1.0, atol=0.02)
    assert np.allclose(at, lengths - m.calibration_delay * m.group_velocity, atol=2e-3)


def test_echo_is_dispersed_with_the_exact_sh1_wavenumber():
    """Exact SH1 dispersion (Graff 1975): the phase of a path of length L is k(w) L.
    Back-propagating the spectrum by k(w) L leaves the same phase at every L; 1e-3 rad."""
    sc = scenario(rect(300, 300), [(150, 150)], duration_us=600)
    m = RayModel(sc, directivity=False)
    ph = [np.angle(m.path_spectrum(L) * np.exp(1j * m._k * L) * math.sqrt(L)) for L in (0.3, 0.6)]
    w = np.abs(m.path_spectrum(0.3)) > 0.05 * np.abs(m.path_spectrum(0.3)).max()
    # the only L-dependence left is the (1 + i / (8 k L)) term of the Hankel expansion
    corr = np.angle((1 + 0.125j / (m._k * 0.3)) / (1 + 0.125j / (m._k * 0.6)))
    assert np.allclose(np.angle(np.exp(1j * (ph[0] - ph[1] - corr)))[w], 0.0, atol=1e-3)


def test_direct_wave_is_the_reference_and_front_back_symmetric():
    """The free-plate direct wave depends on neither pose nor direction, so every
    reference equals the frame's direct wave (subtraction is exact); an EMAT of
    6 rows (even number) radiates the same pulse front and back (even parity of
    the derivative line pattern). Amplitudes are relative to the direct wave's peak."""
    sc = scenario(rect(300, 300), [(150, 150)], directions=(0, 37, 90), duration_us=150)
    m = RayModel(sc)
    assert m.references.shape == (3, 2, m.n_samples)
    assert np.array_equal(m.references[0], m.references[2])
    assert np.allclose(m.references[0, 0], m.references[0, 1], atol=1e-12)
    assert math.isclose(np.max(np.abs(m.references)), 1.0, rel_tol=1e-12)
    # the ray model has no acquisition chain: the delay the dispersion ranger is
    # calibrated with is what its near-field model leaves (~8 ns, 18 um of path), the
    # envelope ranger's the envelope peak's lag behind the group delay (positive)
    assert abs(m.calibration_delay) < 0.05e-6
    assert 0 < m.calibration_delay_envelope < 2e-6


# --- the chain ------------------------------------------------------------------


@pytest.mark.parametrize("heading, side", [(180, 1), (0, -1)])
def test_single_edge_echo_is_ranged_at_its_distance(heading, side):
    """A single straight free edge 200 mm from the EMAT (the other edges beyond
    the 260 us window, which holds the whole dispersed echo): the echo arrives at
    (2R - s) / c_g on the receiver facing it, so ranging puts the first echo at
    R = 200 mm within 1 mm, on that side only."""
    sc = scenario(rect(1000, 1000), [(200, 500)], heading=heading, duration_us=260)
    r = first_ranges(RayModel(sc))[0]
    col = 1 if side > 0 else 0
    assert abs(r[col] - 0.200) < 1e-3, r
    assert np.isnan(r[1 - col]), r


def test_calibration_distance_is_the_full_wave_models():
    """Both models define the chain delay at the same on-axis distance (exact)."""
    from gwmap.simulate.fdtd_model import CALIBRATION_DISTANCE

    assert rays.CALIBRATION_DISTANCE == CALIBRATION_DISTANCE


def test_single_edge_echo_time_matches_the_full_wave_model():
    """Cross-check of the two simulators (DESIGN.md section 6) on a 300 x 250 mm
    plate, EMAT 150 mm from the left and the right edge: the first echoes on both
    sides, ranged by the same chain, agree within 1 us (2 dR / c_g), and the
    path-domain envelopes correlate above 0.98. The full-wave grid puts each edge
    on the nearest cell face (cells are solid when their centre is on the plate),
    up to h/2 = 0.77 mm away; corrected for that staircase offset the echo times
    agree within 0.2 us."""
    from gwmap.simulate.fdtd_model import FdtdModel

    sc = scenario(rect(300, 250), [(150, 125)], heading=180, duration_us=200)
    ray_model, fdtd_model = RayModel(sc), FdtdModel(sc.with_model("fdtd"))
    ray, fdtd = scan_set(ray_model), scan_set(fdtd_model)
    rr, rf = range_scans(ray).first_ranges()[0], range_scans(fdtd).first_ranges()[0]
    cg = ray_model.group_velocity
    assert np.all(np.isfinite(rr)) and np.all(np.isfinite(rf))
    assert np.all(2 * np.abs(rr - rf) / cg < 1e-6), (rr, rf)
    # heading 180 deg: the minus side faces the right edge x = 300 mm, the plus side the left edge x = 0
    g = fdtd_model.grid.grid
    x0, h = g.origin[0], g.resolution

    def face(x):
        return x0 + h * round((x - x0) / h)

    staircase = np.array([face(0.3) - 0.3, 0.0 - face(0.0)])
    assert np.all(2 * np.abs(rf - rr - staircase) / cg < 0.2e-6), (rr, rf, staircase)
    xr, er, _ = path_envelopes(ray)
    xf, ef, _ = path_envelopes(fdtd)
    n = min(len(xr), len(xf))
    assert np.allclose(xr[:n], xf[:n])
    assert np.corrcoef(er[0, :, :n].ravel(), ef[0, :, :n].ravel())[0, 1] > 0.98


def test_rotating_and_translating_the_scenario_keeps_the_ascans():
    """Rotation and translation invariance: the same plate, path and EMAT turned by
    90 deg and shifted give the same A-scans (to float32 rounding, 1e-5)."""
    outline = [(0, 0), (400, 0), (400, 150), (150, 150), (150, 300), (0, 300)]
    holes = [rect(40, 30, 60, 200)]
    path = [(80, 70), (300, 70)]

    def turn(p):
        return (-p[1] + 700.0, p[0] + 50.0)

    a = RayModel(scenario(outline, path, directions=(0, 60), heading="along_path", duration_us=250, holes=holes))
    b = RayModel(scenario([turn(p) for p in outline], [turn(p) for p in path], directions=(0, 60), heading="along_path",
                          duration_us=250, holes=[[turn(p) for p in h] for h in holes]))  # fmt: skip
    assert a.n_frames == b.n_frames > 4
    for k in range(a.n_frames):
        assert np.allclose(a.frame(k), b.frame(k), atol=1e-5)


def test_wall_loss_below_cutoff_reflects_fully_and_above_cutoff_weakly():
    """SH1 at 227 kHz is cut off below d_c = cT / (2 f) = 7.05 mm: a 4 mm region
    reflects fully with the evanescent step's phase, R = exp(i phi(f)), whose group
    delay -dphi/dw (1.69 us, gwmap.physics.steps; the full-wave model shows it,
    tests/test_steps.py) ranges it c_g tau / 2 = 1.9 mm behind its near edge (1 mm);
    a 9 mm region is a partial reflector, R = 0.12, below the ranger's detection:
    no echo on that side."""
    from gwmap.physics import group_velocity, step_reflection

    region = [(300, 200), (400, 200), (400, 400), (300, 400)]
    ranges = {}
    for t in (4.0, 9.0):
        sc = scenario(rect(1000, 600), [(150, 300)], heading=0, duration_us=200,
                      wall_loss=[{"polygon_mm": region, "thickness_mm": t}])  # fmt: skip
        ranges[t] = first_ranges(RayModel(sc))[0]
    df = 100.0
    phi = [np.angle(step_reflection("SH1", 227e3 + s * df, 0.01, 0.004, 3200.0)) for s in (-1, 1)]
    tau = -(phi[1] - phi[0]) / (4 * math.pi * df)
    shift = group_velocity("SH1", 227e3, 0.01, 3200.0) * tau / 2
    assert 1.5e-3 < shift < 2.5e-3
    assert abs(ranges[4.0][1] - (0.150 + shift)) < 1e-3, (ranges, shift)
    assert abs(step_reflection("SH1", 227e3, 0.01, 0.009, 3200.0)) < 0.15
    assert np.isnan(ranges[9.0][1]), ranges


def test_corner_diffraction_makes_the_field_continuous_at_the_shadow_boundary():
    """UTD (Kouyoumjian & Pathak 1974): where a hole face's specular point leaves
    the face at its corner, the reflected field jumps from full to zero; the
    corner's diffracted field makes the total continuous (within 2% across a 0.2 mm
    step), and without it the jump is the full reflected amplitude (control)."""
    sc = scenario(rect(1000, 1000), [(700, 300)], duration_us=300, holes=[rect(200, 200, 400, 400)],
                  ray_order=1, ray_diffraction=True)  # fmt: skip
    m = RayModel(sc, directivity=False)
    ib = int(np.argmin(np.abs(m._k - m.wavenumber)))
    src = np.array([0.7, 0.3])

    def field(rx, diffraction):
        p = trace_paths(m.walls, src, [(rx, 0.3)], 1, 5.0, diffraction)
        h = m.path_spectra(p, np.zeros(2), 0.0)[:, ib]
        corner = (p.vertex >= 0) & np.all(np.isclose(m.walls.vertices[np.maximum(p.vertex, 0)], [0.4, 0.4]), axis=1)
        face = (p.vertex < 0) & np.all(np.isclose(p.image, [0.7, 0.5]), axis=1)  # mirror in y = 400 mm
        return abs(h[corner | face].sum()), abs(h[face].sum())

    # the specular point ((0.7 + rx) / 2, 0.4) reaches the corner x = 0.4 at rx = 0.1
    lit, lit_go = field(0.1001, True)
    shadow, shadow_go = field(0.0999, True)
    assert abs(lit - shadow) < 0.02 * lit_go
    assert shadow_go == 0.0 and lit_go > 0


def test_model_pickles_and_runs_the_same_in_a_copy():
    """Models travel to worker processes by pickle: a copy gives the same bits."""
    sc = scenario(rect(300, 300), [(150, 150)], directions=(0, 45), duration_us=150, ray_diffraction=True,
                  holes=[rect(30, 30, 200, 200)])  # fmt: skip
    m = RayModel(sc)
    copy = pickle.loads(pickle.dumps(m))
    for k in range(m.n_frames):
        assert np.array_equal(m.frame(k), copy.frame(k))


def test_pipeline_runs_with_the_ray_model(tmp_path):
    """`simulation.model: ray` through acquisition, scan store, ranging, mapping
    and evaluation unchanged: metrics.json is written and names the model."""
    from gwmap.pipeline import run
    from gwmap.simulate.executors import SerialExecutor

    sc = scenario(rect(300, 300), [(100, 100), (200, 100), (200, 200)], directions=(0, 90, 180, 270),
                  heading="along_path", holes=[rect(40, 40, 60, 200)])  # fmt: skip
    _, acq = run(sc, tmp_path / "out", executor=SerialExecutor(), figures=False)
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert saved["model"] == "ray" and acq.model == "ray"
    assert saved["n_scans"] == acq.n_frames > 8
    assert saved["range_detection_rate"] > 0.5
    assert saved["range_fit_nmse"] is not None
