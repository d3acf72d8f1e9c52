"""Full-wave SH1 solver (gwmap.simulate.fdtd) checked against physics with known answers.

Set-up shared by the module (one run per plate, module-scoped): SH1 in 10 mm mild steel at
227 kHz, the 6-row PPM EMAT of the reference work (period = wavelength 19.87 mm, 20 mm
aperture, receivers at +-40 mm), 7-cycle Hann burst, the default cell (lambda / 13) and the
time-dispersion correction (Koene et al. 2018) as FdtdModel uses them. All plate edges lie on
multiples of the cell size, so each straight edge is a grid face.

Plates (mm; EMAT centred at the origin, wave axis +x unless said):

* OPEN   x -200..400, y -250..250: nothing reflects before the windows used here end;
  receivers on the axis, at the image points of the edge tests, and on a 75 mm ring.
* EDGE   x -200..120, same y: a free edge 120 mm ahead of the EMAT.
* WALL   OPEN with a 5 mm thick strip x 100..140 across the whole width.

Reference for the free field: the exact solution of the same continuous equation
(DESIGN.md sec. 3, constant d: rho d u_tt = mu d lap u - mu (pi/d)^2 u + f, i.e. the 2-D
Helmholtz equation with the exact SH1 wavenumber k(w) = sqrt(w^2/cT^2 - (pi/d)^2)), whose
Green's function is (-i/4) H0^(2)(k r) (Morse & Feshbach 1953, sec. 7.2), summed over the
EMAT's line sources and convolved with the same burst. It is built here from the EMAT's
parameters, independently of PPMEmat.source_lines.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from scipy.special import hankel2

from gwmap.errors import SimulationError
from gwmap.geometry import Plate, WallLoss
from gwmap.physics import MILD_STEEL, PPMEmat, ToneBurst, group_velocity, phase_velocity, wavelength, wavenumber
from gwmap.signal import correlation_envelope, refine_peaks
from gwmap.simulate.fdtd import build_grid, default_cell_size, line_weights, simulate_emat
from gwmap.simulate.time_dispersion import TimeDispersion

F0 = 227e3
D = 0.010
CT = MILD_STEEL.shear_velocity
CG = group_velocity("SH1", F0, D, CT)  # 2269.95 m/s, exact
K0 = wavenumber("SH1", F0, D, CT)
LAM = wavelength("SH1", F0, D, CT)
H = default_cell_size("SH1", F0, D, CT)
EMAT = PPMEmat(rows=6, period=LAM, aperture=0.020, receiver_offset=0.040)
S = EMAT.receiver_offset
BURST = ToneBurst(F0, 7)
T_END = 200e-6  # s, simulated time of every run


def snap(v):
    """Round a coordinate [m] to a multiple of the cell size (edges on grid faces)."""
    return round(v / H) * H


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


X_BACK, Y_SIDE, X_FRONT, X_EDGE = snap(-0.200), snap(0.250), snap(0.400), snap(0.120)
WALL_X0, WALL_X1 = snap(0.100), snap(0.140)
OPEN = Plate(rect(X_BACK, -Y_SIDE, X_FRONT, Y_SIDE), D)
EDGE = Plate(rect(X_BACK, -Y_SIDE, X_EDGE, Y_SIDE), D)
WALL = Plate(OPEN.outline, D, wall_loss=(WallLoss(rect(WALL_X0, -Y_SIDE, WALL_X1, Y_SIDE), 0.005),))

# receivers of the OPEN run
GV_X = (0.080, 0.250)  # on-axis points for the group velocity
RING_R = 0.075  # the reference work's directivity radius (its Fig. 7)
RING_DEG = np.arange(-180.0, 180.0, 2.5)
IMAGE_X = {  # image-principle points: an echo from a straight edge at X is the free field at 2X - x
    "edge+": 2 * X_EDGE - S,
    "edge-": 2 * X_EDGE + S,
    "wall+": 2 * WALL_X0 - S,
}
BEHIND_X = 0.250  # behind the wall-loss strip


def across(centre, axis_angle, length):
    """Receiver line of ``length`` across the direction ``axis_angle`` at ``centre``."""
    c = np.asarray(centre, dtype=float)
    nrm = np.array([-math.sin(axis_angle), math.cos(axis_angle)])
    return np.array([c - 0.5 * length * nrm, c + 0.5 * length * nrm])


def point(centre, axis_angle=0.0):
    """A 1 mm receiver line: a point receiver that averages bilinearly over a few cells."""
    return across(centre, axis_angle, 1e-3)


def ring_points():
    a = np.radians(RING_DEG)
    return RING_R * np.stack([np.cos(a), np.sin(a)], axis=-1)


def open_receivers():
    lines = [point((x, 0.0)) for x in GV_X]
    lines += [across((x, 0.0), 0.0, EMAT.aperture) for x in IMAGE_X.values()]
    lines += [across((BEHIND_X, 0.0), 0.0, EMAT.aperture)]
    lines += [point(p, a + math.pi / 2) for p, a in zip(ring_points(), np.radians(RING_DEG))]
    return np.array(lines)


def unpack_open(out):
    n_gv, n_img = len(GV_X), len(IMAGE_X)
    rec = out[2:]
    return dict(
        minus=out[0], plus=out[1],
        gv=rec[:n_gv],
        image=dict(zip(IMAGE_X, rec[n_gv : n_gv + n_img])),
        behind=rec[n_gv + n_img],
        ring=rec[n_gv + n_img + 1 :],
    )


# ---------------------------------------------------------------------- module-scoped runs


@pytest.fixture(scope="module")
def grids():
    g = {name: build_grid(p, MILD_STEEL, 1, H) for name, p in (("open", OPEN), ("edge", EDGE), ("wall", WALL))}
    dt = min(x.dt for x in g.values())  # one time step for all, as FdtdModel does
    return {k: replace(v, dt=dt) for k, v in g.items()}


@pytest.fixture(scope="module")
def dt(grids):
    return grids["open"].dt


@pytest.fixture(scope="module")
def shot(dt):
    """Run one EMAT shot with the time-dispersion correction, like FdtdModel."""
    nt = int(math.ceil(T_END / dt))
    tdc = TimeDispersion(nt, dt, F0 * (1 + 4.0 / BURST.cycles))
    src = tdc.warp_source(BURST(np.arange(nt) * dt))

    def run(grid, centre=(0.0, 0.0), angle=0.0, extra=None):
        return simulate_emat(grid, EMAT, np.asarray(centre, float), float(angle), src, extra, tdc)

    return run


@pytest.fixture(scope="module")
def open_run(grids, shot):
    return unpack_open(shot(grids["open"], extra=open_receivers()))


@pytest.fixture(scope="module")
def edge_run(grids, shot):
    return shot(grids["edge"])


@pytest.fixture(scope="module")
def wall_run(grids, shot):
    return shot(grids["wall"], extra=np.array([across((BEHIND_X, 0.0), 0.0, EMAT.aperture)]))


@pytest.fixture(scope="module")
def exact(dt):
    """Exact free-field traces at the OPEN run's point receivers (see the module docstring)."""
    nt = int(math.ceil(T_END / dt))
    pts = np.vstack([np.array([[x, 0.0] for x in GV_X]), ring_points()])
    tr = exact_free_field(pts, dt, nt)
    return dict(gv=tr[: len(GV_X)], ring=tr[len(GV_X) :])


def exact_free_field(points, dt, n, ds=0.4e-3):
    """Free-plate response at ``points`` (m, 2) to the EMAT at the origin, axis +x.

    The row pattern P(xi) = +1, -1, ... (rows of width p/2) enters as its axial derivative
    (DESIGN.md sec. 3 / gwmap.physics.emat): line sources across the axis at the row
    boundaries xi_j = -N p / 4 + j p / 2 with weights +1, -2, +2, ..., +-1.
    """
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfftfreq(nfft, dt)
    spec = np.fft.rfft(BURST.samples(dt)[1], nfft)
    n_rows, p, w_ap = EMAT.rows, EMAT.period, EMAT.aperture
    xi = -n_rows * p / 4 + np.arange(n_rows + 1) * p / 2
    polarity = np.concatenate([[0.0], (-1.0) ** np.arange(n_rows), [0.0]])
    weight = np.diff(polarity)
    m = int(math.ceil(w_ap / ds))
    y = (np.arange(m) + 0.5) / m * w_ap - w_ap / 2
    src = np.array([(x, yy) for x in xi for yy in y])
    wsrc = np.repeat(weight, m) * w_ap / m
    r = np.hypot(points[:, None, 0] - src[None, :, 0], points[:, None, 1] - src[None, :, 1])
    fc = CT / (2 * D)
    band = np.nonzero((f > fc * 1.005) & (np.abs(spec) > 1e-4 * np.abs(spec).max()))[0]
    out = np.zeros((len(points), len(f)), complex)
    for b in band:
        k = 2 * np.pi * math.sqrt(f[b] ** 2 - fc**2) / CT
        out[:, b] = ((-0.25j) * hankel2(0, k * r)) @ wsrc * spec[b]
    return np.fft.irfft(out, nfft, axis=-1)[:, :n]


# ---------------------------------------------------------------------- helpers


def env(x):
    """Correlation envelope with the excitation (DESIGN.md sec. 3 ToF processing)."""
    return correlation_envelope(x, BURST.samples(_DT[0])[1])


_DT = [None]


@pytest.fixture(scope="module", autouse=True)
def _remember_dt(dt):
    _DT[0] = dt


def peak(x, dt, t_max):
    """(time [s], height) of the correlation-envelope maximum before t_max, sub-sample refined."""
    e = env(x)[: int(t_max / dt)]
    i = int(np.argmax(e))
    pos, val = refine_peaks(e, [i])
    return pos[0] * dt, val[0]


def db(x):
    return 20 * np.log10(x)


# ---------------------------------------------------------------------- grid


def test_default_cell_and_float32_fields(grids):
    assert H == pytest.approx(LAM / 13, rel=1e-12)
    g = grids["open"]
    for a in (g.ax, g.ay, g.irhod, g.mass):
        assert a.dtype == np.float32
    # rasterised solid cells are those of the plate (cell centres), faces touching void are off
    solid = g.irhod > 0
    np.testing.assert_array_equal(solid, OPEN.rasterise(g.grid) > 0)
    assert np.all(g.ax[:, 1:-1][~(solid[:, 1:] & solid[:, :-1])] == 0)
    assert np.all(g.ay[1:-1, :][~(solid[1:, :] & solid[:-1, :])] == 0)
    mu = MILD_STEEL.shear_modulus
    np.testing.assert_allclose(g.mass[solid], mu * math.pi**2 / D, rtol=1e-6)
    np.testing.assert_allclose(g.irhod[solid], 1 / (MILD_STEEL.density * D), rtol=1e-6)
    wall = grids["wall"]
    thin = (wall.irhod > 0) & (wall.mass > 1.5 * mu * math.pi**2 / D)
    assert np.count_nonzero(thin) == pytest.approx((WALL_X1 - WALL_X0) * 2 * Y_SIDE / H**2, rel=1e-6)


def test_time_step_is_inside_the_cfl_bound(grids):
    # interior bound of the 4th-order staggered stencil: max |D| = 28 / (24 h) per axis, so
    # lambda_max = cT^2 (2 (7 / (3 h))^2 + (pi / d)^2); leapfrog is stable for dt < 2 / sqrt(lambda_max).
    # build_grid uses cfl 0.9 with a 2% eigenvalue margin: 0.9 / sqrt(1.02) of the bound, within 0.5%.
    g = build_grid(EDGE, MILD_STEEL, 1, H)
    bound = 2.0 / (CT * math.sqrt(2 * (7 / (3 * H)) ** 2 + (math.pi / D) ** 2))
    assert g.dt < 0.9 * bound
    assert g.dt == pytest.approx(0.9 / math.sqrt(1.02) * bound, rel=5e-3)


def test_memory_per_cell_is_at_most_32_bytes(grids):
    # issue 3 target: fields and coefficients <= 32 bytes per grid cell
    for g in grids.values():
        assert g.nbytes_per_cell <= 32.0, g.nbytes_per_cell


def test_line_weights_sum_to_the_line_strength(grids):
    g = grids["open"].grid
    ends, w = EMAT.source_lines((0.0013, -0.0021), 0.3)
    j, i, wt, line = line_weights(g, ends, w)
    for li in range(len(w)):
        assert wt[line == li].sum() * H**2 == pytest.approx(w[li] * EMAT.aperture, rel=1e-9)
    j, i, wt, line = line_weights(g, EMAT.receiver_lines((0.0, 0.0), 0.3))
    np.testing.assert_allclose(np.bincount(line, weights=wt), 1.0, rtol=1e-12)


# ---------------------------------------------------------------------- physics


def test_free_field_matches_the_exact_solution(open_run, exact, dt):
    """Waveforms at 80 and 250 mm on the axis vs the exact 2-D solution: correlation > 0.999.

    The absolute scale is a convention (the solver's source units); it is fitted once from
    the first receiver and must then hold at the other within 2% (2-D spreading, SH1 only).
    """
    t_max = [(x + 0.06) / CG + 40e-6 for x in GV_X]
    scale = None
    for sim, ex, tm in zip(open_run["gv"], exact["gv"], t_max):
        w = slice(0, int(tm / dt))
        a, b = sim[w], ex[w]
        assert a @ b / np.linalg.norm(a) / np.linalg.norm(b) > 0.999
        ratio = (a @ b) / (b @ b)
        scale = ratio if scale is None else scale
        assert ratio == pytest.approx(scale, rel=0.02)


def test_group_velocity_matches_the_exact_sh1_value(open_run, exact, dt):
    """Measured c_g within 0.3% of the exact SH1 value (issue 3; Graff 1975 sec. 8.1).

    Method: arrival times from the correlation-envelope peak at two on-axis receivers
    (80 and 250 mm). That peak of a 7-cycle SH1 burst near cutoff, launched by a 60 mm long
    EMAT, is itself biased (dispersion and near field move it by ~2% of the travel time), so
    the same processing is applied to the exact solution of the same burst and source
    (exact k(w), exact 2-D spreading) and its bias is removed:
        c_g,meas = dL / (dt_sim - (dt_exact - dL / c_g)).
    What remains is the solver's own dispersion error. The phase velocity at f0 is measured
    from the phase of the simulated spectrum against the exact one at both receivers.
    """
    t_max = [(x + 0.06) / CG + 30e-6 for x in GV_X]
    ts = [peak(x, dt, tm)[0] for x, tm in zip(open_run["gv"], t_max)]
    te = [peak(x, dt, tm)[0] for x, tm in zip(exact["gv"], t_max)]
    dl = GV_X[1] - GV_X[0]
    bias = (te[1] - te[0]) - dl / CG
    cg_meas = dl / ((ts[1] - ts[0]) - bias)
    err = cg_meas / CG - 1
    print(f"group velocity {cg_meas:.2f} m/s vs exact {CG:.2f} m/s: {100 * err:+.3f}% "
          f"(raw envelope-peak estimate {dl / (ts[1] - ts[0]):.1f} m/s)")
    assert abs(err) < 3e-3
    # phase velocity at f0 (issue 3: phase error under 0.5% over 1 m)
    nfft = 1 << 13
    ib = int(round(F0 * nfft * dt))
    f_b = ib / (nfft * dt)
    ph = []
    for x, y, tm in zip(open_run["gv"], exact["gv"], t_max):
        w = slice(0, int(tm / dt))
        ph.append(np.angle(np.fft.rfft(x[w], nfft)[ib] / np.fft.rfft(y[w], nfft)[ib]))
    k_b = wavenumber("SH1", f_b, D, CT)
    dk = -(ph[1] - ph[0]) / dl  # U ~ exp(-i k x): a larger k makes the phase more negative
    cp_err = k_b / (k_b + dk) - 1
    print(f"phase velocity error at {f_b / 1e3:.1f} kHz: {100 * cp_err:+.4f}%  "
          f"(phase error over 1 m: {abs(dk) * 1.0:.4f} rad of {k_b * 1.0:.1f})")
    assert abs(cp_err) < 5e-3


def test_free_edge_reflects_with_unit_amplitude(open_run, edge_run, dt):
    """|R| = 1 within 2% for a straight free edge at normal incidence (issue 3).

    Image principle for a stress-free edge (Neumann; Graff 1975 sec. 8.1, SH at a free
    boundary reflects without conversion, R = +1): on EDGE the echo (EDGE minus OPEN at the
    same receiver, which removes the direct wave and the shared reflections of the back and
    side edges) equals the free field at the image point 2 X_edge - x, recorded on OPEN by
    a receiver of the same shape. Window: before any wave that differs between the two
    plates other than the edge echo (second bounces arrive after 500 mm of path).
    """
    t_max = 0.50 / CT  # fastest possible arrival of anything else (cT bounds SH1 c_g)
    n = int(t_max / dt)
    for side, col in (("edge+", 1), ("edge-", 0)):
        echo = (edge_run[col] - (open_run["plus"] if col else open_run["minus"]))[:n]
        inc = open_run["image"][side][:n]
        (te, he), (ti, hi) = peak(echo, dt, t_max), peak(inc, dt, t_max)
        r_env = he / hi
        r_proj = (echo @ inc) / (inc @ inc)
        print(f"{side}: |R| (envelope peak) {r_env:.5f}, R (projection) {r_proj:+.5f}, "
              f"echo - image arrival {(te - ti) / dt:+.3f} samples")
        assert r_env == pytest.approx(1.0, abs=0.02)
        assert r_proj == pytest.approx(1.0, abs=0.02)
        assert abs(te - ti) < dt  # arrival at the image path length, within one sample
    # direction: the echo from the + side reaches the + receiver first, later at the - one
    # by the 2 s of extra path (DESIGN.md sec. 3; 2 s / c_g within 3%, dispersion over 80 mm)
    tp = peak((edge_run[1] - open_run["plus"])[:n], dt, t_max)[0]
    tm = peak((edge_run[0] - open_run["minus"])[:n], dt, t_max)[0]
    assert tm - tp == pytest.approx(2 * S / CG, rel=0.03)


def test_emission_is_symmetric_front_back(grids, shot, open_run, dt):
    """Bidirectional PPM (DESIGN.md sec. 3): the +/- receivers of an EMAT at the centre of a
    symmetric plate record the same signal (equal weights +1, -2, ..., -2, +1 for 6 rows),
    to float32 round-off: max |u+ - u-| < 1e-4 max |u+|. Checked for the axis along x
    (mirror symmetry) and at 30 deg (point symmetry of the rectangle about its centre)."""
    centre = (0.5 * (X_BACK + X_EDGE), 0.0)
    for angle in (0.0, math.radians(30)):
        out = shot(grids["edge"], centre, angle)
        sign = np.sign(out[0] @ out[1])
        mis = np.max(np.abs(out[1] - sign * out[0])) / np.max(np.abs(out[1]))
        print(f"front/back at {math.degrees(angle):.0f} deg: sign {sign:+.0f}, max mismatch {mis:.2e}")
        assert sign > 0
        assert mis < 1e-4
    # on the asymmetric OPEN plate the emitted pattern is still front/back symmetric before
    # the first reflection: ring amplitudes at theta and 180 - theta within 0.05 dB
    amp = ring_amplitudes(open_run, dt)
    deg = RING_DEG
    for a in np.arange(0.0, 90.0, 2.5):
        i, j = np.argmin(np.abs(deg - a)), np.argmin(np.abs(deg - (180.0 - a if a > 0 else -180.0)))
        assert db(amp[i] / amp[j]) == pytest.approx(0.0, abs=0.05), a


def ring_amplitudes(run, dt):
    """Correlation-envelope peak at each ring receiver, before the first reflection arrives."""
    t_max = (2 * abs(X_BACK) - RING_R - EMAT.length / 2) / CT  # back edge, fastest speed
    return np.array([peak(x, dt, t_max)[1] for x in run["ring"]])


def test_directivity_at_75mm_matches_the_analytic_pattern(open_run, exact, dt):
    """Ring of point receivers at 75 mm (the reference work's Fig. 7) vs PPMEmat.directivity.

    Main lobe: where the analytic D >= 0.5 (-6 dB, |theta| <~ 28 deg); tolerance 1 dB (issue
    3). 75 mm is inside the near field of a 60 mm long array (L^2 / lambda = 180 mm), so the
    analytic far-field pattern is not expected to hold in the side lobes; the simulated
    pattern is also compared with the exact near-field solution at the same radius, which
    must hold within 0.5 dB at every angle down to -30 dB (solver accuracy).
    """
    amp = ring_amplitudes(open_run, dt)
    on_axis = amp[np.argmin(np.abs(RING_DEG))]
    sim = amp / on_axis
    th = np.radians(RING_DEG)
    ana = EMAT.directivity(th, K0)
    lobe = ana >= 0.5
    err = db(sim[lobe] / ana[lobe])
    half = ana >= 1 / math.sqrt(2)
    print(f"directivity at 75 mm: worst error {np.max(np.abs(err)):.3f} dB in the -6 dB main lobe "
          f"(+-{np.max(np.abs(RING_DEG[lobe & (np.abs(RING_DEG) < 90)])):.1f} deg), "
          f"{np.max(np.abs(db(sim[half] / ana[half]))):.3f} dB in the -3 dB lobe")
    assert np.count_nonzero(lobe) >= 20
    assert np.max(np.abs(err)) <= 1.0
    # simulated vs exact near field (same processing)
    t_max = (2 * abs(X_BACK) - RING_R - EMAT.length / 2) / CT
    ex = np.array([peak(x, dt, t_max)[1] for x in exact["ring"]])
    ex = ex / ex[np.argmin(np.abs(RING_DEG))]
    keep = ex > 10 ** (-30 / 20)
    worst = np.max(np.abs(db(sim[keep] / ex[keep])))
    print(f"simulated vs exact near field at 75 mm: worst {worst:.3f} dB over {keep.sum()} angles")
    assert worst < 0.5
    # left/right symmetry of the simulated pattern (mirror symmetry of the set-up), 0.05 dB
    for a in np.arange(2.5, 180.0, 2.5):
        i, j = np.argmin(np.abs(RING_DEG - a)), np.argmin(np.abs(RING_DEG + a))
        assert db(sim[i] / sim[j]) == pytest.approx(0.0, abs=0.05)


def test_sh1_does_not_pass_a_wall_loss_below_cutoff(open_run, wall_run, dt):
    """5 mm is below the SH1 cutoff thickness at 227 kHz (d_c = cT / (2 f) = 7.05 mm;
    DESIGN.md sec. 3): the mode is evanescent in the strip (decay 443 1/m at f0, 2e-8 over
    its 40 mm) and is reflected. Transmitted: correlation-envelope peak behind the strip
    below 1% (-40 dB) of the same receiver on OPEN. Reflected: the echo (WALL minus OPEN at
    the + receiver) carries the incident energy, |R| = 1 in L2 norm (lossless, no transmitted
    mode; Parseval) within 5%, compared with the free field at the image point on OPEN."""
    t_max = (2 * X_FRONT - BEHIND_X - EMAT.length / 2) / CT  # front-edge echo, fastest speed
    n = int(t_max / dt)
    trans = peak(wall_run[2][:n], dt, t_max)[1] / peak(open_run["behind"][:n], dt, t_max)[1]
    raw = np.max(np.abs(wall_run[2][:n])) / np.max(np.abs(open_run["behind"][:n]))
    t_r = 0.40 / CT  # before anything that has been to the back or side edges
    m = int(t_r / dt)
    echo = (wall_run[1] - open_run["plus"])[:m]
    inc = open_run["image"]["wall+"][:m]
    r_l2 = np.linalg.norm(echo) / np.linalg.norm(inc)
    r_env = peak(echo, dt, t_r)[1] / peak(inc, dt, t_r)[1]
    print(f"wall loss: transmission {trans:.2e} (envelope), {raw:.2e} (raw peak); "
          f"reflection {r_l2:.4f} (L2), {r_env:.4f} (envelope peak)")
    assert trans < 0.01
    assert r_l2 == pytest.approx(1.0, abs=0.05)


def test_rotation_and_translation_leave_arrival_times_unchanged(grids, shot, edge_run, dt):
    """Rotate (30 deg: a staircased edge) and translate the whole set-up: the arrival times
    of every correlation-envelope peak above 10% of the largest agree within one sample."""
    rot, shift = math.radians(30.0), np.array([0.0371, -0.0123])
    moved = EDGE.transformed(rot, shift)
    g = replace(build_grid(moved, MILD_STEEL, 1, H), dt=dt)
    out = shot(g, shift, rot)
    worst = 0.0
    for c in (0, 1):
        e0, e1 = env(edge_run[c]), env(out[c])
        ref = e0.max()
        from scipy.signal import find_peaks

        i0, _ = find_peaks(e0, height=0.1 * ref, distance=int(0.5 * BURST.duration / dt))
        p0, _ = refine_peaks(e0, i0)
        assert len(p0) >= 2  # direct wave and the edge echo at least
        for p in p0:
            lo, hi = int(p) - 10, int(p) + 11
            j = lo + int(np.argmax(e1[lo:hi]))
            q = refine_peaks(e1, [j])[0][0]
            worst = max(worst, abs(q - p))
    print(f"rotation/translation: worst arrival-time change {worst:.3f} samples")
    assert worst < 1.0


def test_instability_is_an_error_not_nan(grids, dt):
    """A time step past the CFL bound (cfl 1.5 of it) raises SimulationError."""
    g = grids["edge"]
    bad = replace(g, dt=g.dt * 1.5 / 0.9)
    n = 400
    src = BURST(np.arange(n) * bad.dt)
    with pytest.raises(SimulationError, match="unstable|non-finite"):
        simulate_emat(bad, EMAT, np.zeros(2), 0.0, src)


def test_source_off_the_plate_is_an_error(grids):
    g = grids["edge"]
    with pytest.raises(SimulationError, match="not fully on the plate"):
        simulate_emat(g, EMAT, np.array([X_EDGE - 0.01, 0.0]), 0.0, np.zeros(10))
