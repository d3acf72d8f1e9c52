"""Full-wave SH1 solver (gwmap.simulate.fdtd) checked against physics with known answers.

Set-up shared by the module (one run per plate, module-scoped): SH1 in 10 mm mild steel at
227 kHz, the 6-row PPM EMAT of the reference work (period = wavelength 19.87 mm, 20 mm
aperture, receivers at +-40 mm), 7-cycle Hann burst, the default cell (lambda / 13) and the
time-dispersion correction (Koene et al. 2018) as FdtdModel uses them. All plate edges of
the reference set-up lie on multiples of the cell size (each straight edge is a grid face);
the invariance tests move the set-up off that lattice on purpose.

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
from scipy.signal import find_peaks
from scipy.special import j0, y0

from gwmap.errors import SimulationError
from gwmap.geometry import Plate, WallLoss
from gwmap.physics import MILD_STEEL, PPMEmat, ToneBurst, group_velocity, wavelength, wavenumber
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


def rect(xa, ya, xb, yb):
    return np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]])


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


def exact_free_field(points, dt, n, ds=1e-3):
    """Free-plate response at ``points`` (m, 2) to the EMAT at the origin, axis +x.

    The row pattern P(xi) = +1, -1, ... (rows of width p/2) enters as its axial derivative
    (DESIGN.md sec. 3 / gwmap.physics.emat): line sources across the axis at the row
    boundaries xi_j = -N p / 4 + j p / 2 with weights +1, -2, +2, ..., +-1, each integrated
    by the midpoint rule at ``ds`` (20 points per wavelength; the receivers are >= 45 mm away).
    H0^(2)(z) = J0(z) - i Y0(z).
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
        kr = k * r
        out[:, b] = ((-0.25j) * (j0(kr) - 1j * y0(kr))) @ wsrc * spec[b]
    return np.fft.irfft(out, nfft, axis=-1)[:, :n]


# ---------------------------------------------------------------------- helpers


def env(x, dt):
    """Correlation envelope with the excitation sampled at dt (DESIGN.md sec. 3 ToF processing)."""
    return correlation_envelope(x, BURST.samples(dt)[1])


def peak(x, dt, t_max):
    """(time [s], height) of the correlation-envelope maximum before t_max, sub-sample refined."""
    e = env(x, dt)[: int(t_max / dt)]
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


def test_time_dispersion_transforms():
    """Koene et al. (2018): the source is warped to S(psi(w)), psi(w) = (2/dt) sin(w dt/2),
    and traces back by psi^-1, so unwarp(warp(s)) = s up to the band limit f_max. Tolerances:
    spectrum against ToneBurst.spectrum at psi(f), 1e-3 of its peak; round trip 5e-3 of the
    burst's peak with FdtdModel's f_max = f0 (1 + 4/N) (the Hann tail beyond it is ~ -50 dB)
    and 1e-3 with f_max = 3 f0."""
    dt, n = 0.25e-6, 1024
    tdc = TimeDispersion(n, dt, F0 * (1 + 4.0 / BURST.cycles))
    s = BURST(np.arange(n) * dt)
    w = tdc.warp_source(s)
    nfft = 1 << 14
    f = np.fft.rfftfreq(nfft, dt)
    keep = (f > 0.5 * F0) & (f < 1.5 * F0)
    psi_f = np.sin(np.pi * f[keep] * dt) / (np.pi * dt)
    spec = dt * np.fft.rfft(w, nfft)[keep]
    peak_s = np.max(np.abs(BURST.spectrum(f[keep])))
    assert np.max(np.abs(spec - BURST.spectrum(psi_f))) < 1e-3 * peak_s
    assert np.max(np.abs(spec - BURST.spectrum(f[keep]))) > 0.05 * peak_s  # the warp is not trivial
    np.testing.assert_allclose(tdc.unwarp_trace(w), s, atol=5e-3)
    wide = TimeDispersion(n, dt, 3 * F0)
    np.testing.assert_allclose(wide.unwarp_trace(wide.warp_source(s)), s, atol=1e-3)
    both = tdc.unwarp_trace(np.stack([w, 2 * w]))  # (..., n) traces
    np.testing.assert_allclose(both[1], 2 * both[0], atol=1e-12)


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


def edge_echoes(grids, shot, open_run, edge_run, rot, shift):
    """Edge echoes at the [minus, plus] receivers and the free field at their image points.

    rot = 0, shift = 0 uses the module's runs; otherwise OPEN and EDGE are both moved
    rigidly (with the EMAT and the image receivers) and run again.
    """
    if rot == 0 and not np.any(shift):
        echo = [edge_run[0] - open_run["minus"], edge_run[1] - open_run["plus"]]
        return echo, [open_run["image"]["edge-"], open_run["image"]["edge+"]]
    c, s = math.cos(rot), math.sin(rot)
    m = np.array([[c, -s], [s, c]])
    lines = np.array([across(m @ np.array([IMAGE_X[k], 0.0]) + shift, rot, EMAT.aperture) for k in ("edge-", "edge+")])
    dt = grids["open"].dt
    # rotation=0: keep the world-aligned grid, so the turned edge is a staircase (a grid
    # in the plate's own frame, the default, would line it up with the cells again)
    go = replace(build_grid(OPEN.transformed(rot, shift), MILD_STEEL, 1, H, rotation=0.0), dt=dt)
    ge = replace(build_grid(EDGE.transformed(rot, shift), MILD_STEEL, 1, H, rotation=0.0), dt=dt)
    o = shot(go, shift, rot, lines)
    e = shot(ge, shift, rot)
    return [e[0] - o[0], e[1] - o[1]], [o[2], o[3]]


@pytest.mark.parametrize("rot_deg, shift_cells", [(0.0, (0.0, 0.0)), (30.0, (0.0, 0.0)), (0.0, (0.4, 0.0))],
                         ids=["edge-on-grid-face", "edge-at-30deg", "edge-0.4-cell-off-face"])
def test_free_edge_reflects_with_unit_amplitude(grids, shot, open_run, edge_run, dt, rot_deg, shift_cells):
    """|R| = 1 within 2% for a straight free edge at normal incidence (issue 3), and the echo
    arrives at the image path length within one sample.

    Image principle for a stress-free edge (Neumann; Graff 1975 sec. 8.1: SH at a free
    boundary reflects without conversion, R = +1): on EDGE the echo (EDGE minus OPEN at the
    same receiver, which removes the direct wave and the shared reflections of the back and
    side edges) equals the free field at the image point 2 X_edge - x, recorded on OPEN by a
    receiver of the same shape. Window: before any other wave that differs between the two
    plates (second bounces need more than 500 mm of path; cT bounds SH1's speed).
    |R| is the ratio of correlation-envelope peaks and of L2 norms. Cases: the edge on a grid
    face; the whole set-up rotated by 30 deg (staircased edge); the whole set-up shifted by
    0.4 cell along the axis (edge between faces).
    """
    rot, shift = math.radians(rot_deg), np.array(shift_cells) * H
    echoes, images = edge_echoes(grids, shot, open_run, edge_run, rot, shift)
    t_max = 0.50 / CT
    n = int(t_max / dt)
    times, rows = [], []
    for side, echo, inc in zip(("-", "+"), echoes, images):
        echo, inc = echo[:n], inc[:n]
        (te, he), (ti, hi) = peak(echo, dt, t_max), peak(inc, dt, t_max)
        rows.append((he / hi, np.linalg.norm(echo) / np.linalg.norm(inc), (echo @ inc) / (inc @ inc), (te - ti) / dt))
        times.append(te)
        print(f"{rot_deg:g} deg, shift {shift_cells[0]:g} cell, receiver {side}: |R| {rows[-1][0]:.4f} (envelope), "
              f"{rows[-1][1]:.4f} (L2), R {rows[-1][2]:+.4f} (projection); echo - image arrival {rows[-1][3]:+.2f} samples")
    for r_env, r_l2, r_proj, lag in rows:
        assert r_env == pytest.approx(1.0, abs=0.02)
        assert r_l2 == pytest.approx(1.0, abs=0.02)
        assert r_proj > 0  # no sign change at a free edge
        assert abs(lag) < 1.0  # samples
    # direction: the echo from the + side reaches the + receiver first and the - receiver
    # 2 s later in path (DESIGN.md sec. 3); 2 s / c_g within 3% (dispersion over 80 mm)
    assert times[0] - times[1] == pytest.approx(2 * S / CG, rel=0.03)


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


def matched_arrivals(a, b, dt, rel_height=0.1, search=12):
    """Correlation-envelope peaks of ``a`` above ``rel_height`` of its largest, each matched
    with the largest value of ``b``'s envelope within +-``search`` samples.

    Returns (positions in a, positions in b) [samples] and (heights in a, heights in b).
    """
    ea, eb = env(a, dt), env(b, dt)
    idx, _ = find_peaks(ea, height=rel_height * ea.max(), distance=int(0.5 * BURST.duration / dt))
    pa, ha = refine_peaks(ea, idx)
    pb, hb = [], []
    for p in idx:
        lo = max(int(p) - search, 0)
        j = lo + int(np.argmax(eb[lo : int(p) + search + 1]))
        q, v = refine_peaks(eb, [j])
        pb.append(q[0])
        hb.append(v[0])
    return (pa, np.array(pb)), (ha, np.array(hb))


@pytest.mark.parametrize("rot_deg, shift_cells", [(30.0, (24.27, -8.05)), (0.0, (0.4, 0.0))],
                         ids=["rotate30+translate", "translate0.4cell"])
def test_rotation_and_translation_leave_arrival_times_unchanged(grids, shot, edge_run, dt, rot_deg, shift_cells):
    """Move the whole EDGE set-up (plate and EMAT) rigidly: every correlation-envelope peak
    above 10% of the largest (direct wave, edge echo, back-edge echo) arrives at the same
    time within one sample (issue 3; heights are reported, |R| is asserted in
    test_free_edge_reflects_with_unit_amplitude). Cases: 30 deg with an arbitrary shift (37.1, -12.3) mm,
    and a pure shift of 0.4 cell along the axis."""
    rot, shift = math.radians(rot_deg), np.array(shift_cells) * H
    g = replace(build_grid(EDGE.transformed(rot, shift), MILD_STEEL, 1, H), dt=dt)
    out = shot(g, shift, rot)
    worst, worst_h = 0.0, 0.0
    for c in (0, 1):
        (pa, pb), (ha, hb) = matched_arrivals(edge_run[c], out[c], dt)
        assert len(pa) >= 2  # direct wave and the edge echo at least
        worst = max(worst, float(np.max(np.abs(pb - pa))))
        worst_h = max(worst_h, float(np.max(np.abs(hb / ha - 1))))
    print(f"rotate {rot_deg:g} deg, shift {shift_cells} cells: worst arrival-time change {worst:.3f} samples, "
          f"worst height change {100 * worst_h:.2f}%")
    assert worst < 1.0


SMALL = """
name: small-rt
plate:
  thickness_mm: 10
  outline_mm: {outline}
  holes_mm: [{hole}]
transducer: {{frequency_khz: 227, directions_deg: [0, 90]}}
robot: {{path_mm: {path}, step_mm: 10}}
simulation: {{duration_us: 150}}
"""


def small_scenario(rot_deg, shift_mm):
    c, s = math.cos(math.radians(rot_deg)), math.sin(math.radians(rot_deg))

    def tf(pts):
        return [[round(x * c - y * s + shift_mm[0], 9), round(x * s + y * c + shift_mm[1], 9)] for x, y in pts]

    from gwmap.scenario import parse_scenario

    return parse_scenario(SMALL.format(
        outline=tf([[0, 0], [240, 0], [240, 160], [0, 160]]),
        hole=tf([[170, 60], [200, 60], [200, 100], [170, 100]]),
        path=tf([[90, 80], [100, 80]]),
    ))


@pytest.fixture(scope="module")
def small_model():
    from gwmap.simulate.fdtd_model import FdtdModel

    return FdtdModel(small_scenario(0.0, (0.0, 0.0)))


def echo_arrivals(x, dt, rel_height=0.2):
    """Times [s] of the correlation-envelope peaks after the direct wave, above rel_height of
    the direct wave's peak, at least half a burst apart."""
    e = env(x, dt)
    i0 = int(np.argmax(e))
    idx, _ = find_peaks(e, height=rel_height * e[i0], distance=int(0.5 * BURST.duration / dt))
    idx = idx[idx > i0 + int(BURST.duration / dt)]
    return refine_peaks(e, idx)[0] * dt


@pytest.mark.slow
@pytest.mark.parametrize("rot_deg, shift_mm", [(90.0, (0.0, 0.0)), (30.0, (37.1, -12.3))], ids=["rotate90", "rotate30+translate"])
def test_rotating_and_translating_a_scenario_keeps_arrival_times(small_model, rot_deg, shift_mm):
    """The same check through the whole chain (Scenario -> FdtdModel frames): a 240 x 160 mm
    plate with a 30 x 40 mm hole, two poses along the path, directions 0 and 90 deg, and the
    same scenario rotated and shifted. The first echo after the direct wave (peak above 20%
    of it) on each receiver of every frame arrives at the same time within one sample
    (issue 3). The grid is built in the frame of the outline's mean edge direction
    (fdtd.grid_orientation) and centred on the plate, so it turns and moves with the
    scenario; with a world-aligned grid the 30 deg case moved arrival times by up to ~4
    samples (staircased edges). A 90 deg turn about the origin maps the grid onto itself."""
    from gwmap.simulate.fdtd_model import FdtdModel

    m0 = small_model
    m1 = FdtdModel(small_scenario(rot_deg, shift_mm))
    assert m1.n_frames == m0.n_frames == 4
    np.testing.assert_allclose(np.mod(m1.plan.angles - m0.plan.angles, 2 * np.pi), math.radians(rot_deg), atol=1e-9)
    assert m1.dt == pytest.approx(m0.dt, rel=1e-3)
    shifts = []
    for k in range(m0.n_frames):
        a, b = m0.frame(k), m1.frame(k)
        for c in (0, 1):
            ta = echo_arrivals(a[c], m0.dt)
            tb = echo_arrivals(b[c], m1.dt)
            assert len(ta) and len(tb)
            near = tb[np.argmin(np.abs(tb - ta[0]))]
            shifts.append(float((near - ta[0]) / m0.dt))
    print(f"scenario rotate {rot_deg:g} deg + shift {shift_mm} mm: first-echo arrival change per "
          f"(frame, receiver) {np.round(shifts, 2).tolist()} samples")
    assert np.max(np.abs(shifts)) < 1.0


def test_instability_is_caught_in_the_time_loop(grids):
    """run_leapfrog's contract (fdtd_kernel): it returns the step at which the field stopped
    being finite, so simulate_emat stops there and says so ("became unstable at step N").
    At cfl 1.5 the field overflows float32 within ~50 steps of 400: a SimulationError
    naming the fix, never NaN."""
    g = grids["edge"]
    bad = replace(g, dt=g.dt * 1.5 / 0.9)
    src = BURST(np.arange(400) * bad.dt)
    with pytest.raises(SimulationError, match="became unstable at step") as info:
        simulate_emat(bad, EMAT, np.zeros(2), 0.0, src)
    assert "lower simulation.cfl" in str(info.value)


def test_source_off_the_plate_is_an_error(grids):
    g = grids["edge"]
    with pytest.raises(SimulationError, match="not fully on the plate"):
        simulate_emat(g, EMAT, np.array([X_EDGE - 0.01, 0.0]), 0.0, np.zeros(10))


# -- threads of one shot -------------------------------------------------------------------


HOLED = Plate(rect(-0.07, -0.05, 0.11, 0.05), D, holes=(rect(0.065, -0.012, 0.085, 0.012),))


@pytest.mark.parametrize("threads", [2, 3])
def test_threaded_time_loop_is_bit_identical(threads):
    """Row blocks on several threads (fdtd_kernel.run_leapfrog) compute every cell with
    the same arithmetic as one thread, and the receiver sums run in one fixed order, so
    the traces must be equal bit for bit: the executors' promise (issue 6) holds for
    any thread count. The plate has a hole and the EMAT straddles the block seams,
    so boundary corrections, sources and receivers fall in more than one block."""
    g = build_grid(HOLED, MILD_STEEL, 1, default_cell_size(1, 227e3, D, MILD_STEEL.shear_velocity))
    src = BURST(np.arange(500) * g.dt)
    one = simulate_emat(g, EMAT, np.array([-0.01, 0.0]), 0.3, src)
    many = simulate_emat(g, EMAT, np.array([-0.01, 0.0]), 0.3, src, threads=threads)
    assert np.max(np.abs(one)) > 0
    assert np.array_equal(one, many)


def test_threaded_time_loop_stops_every_block_on_instability(grids):
    """A non-finite field seen by one block stops all blocks at the same step (a block
    that carried on would wait at the next barrier for ever)."""
    g = grids["edge"]
    bad = replace(g, dt=g.dt * 1.5 / 0.9)
    src = BURST(np.arange(400) * bad.dt)
    with pytest.raises(SimulationError, match="became unstable at step"):
        simulate_emat(bad, EMAT, np.zeros(2), 0.0, src, threads=2)


def test_grid_orientation_follows_the_outline():
    """fdtd.grid_orientation: exactly 0 for an axis-aligned outline (those grids are
    unchanged), the turn modulo 90 deg in (-45, 45] for a turned rectangle or L, 0 when no
    direction dominates (regular octagon)."""
    from gwmap.simulate.fdtd import grid_orientation

    rect_pts = np.array([[0, 0], [0.5, 0], [0.5, 0.3], [0, 0.3]])
    ell = np.array([[0, 0], [0.4, 0], [0.4, 0.1], [0.1, 0.1], [0.1, 0.3], [0, 0.3]])
    assert grid_orientation(rect_pts) == 0.0 and grid_orientation(ell) == 0.0
    for turn in (10.0, 30.0, 44.0, 60.0, 100.0, -75.0):
        t = math.radians(turn)
        m = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        want = math.remainder(t, math.pi / 2)
        for pts in (rect_pts, ell):
            assert grid_orientation(pts @ m.T + [0.3, -0.2]) == pytest.approx(want, abs=1e-12)
    k = np.arange(8) * math.pi / 4
    assert grid_orientation(np.stack([np.cos(k), np.sin(k)], axis=1)) == 0.0


def test_threaded_time_loop_fails_cleanly_when_a_thread_cannot_start(grids, monkeypatch):
    """Found in review: the blocks wait for each other every step, so a block that never
    runs must release the others (an abort word) instead of leaving them spinning for
    ever. With the third thread refused, the error comes back and nothing hangs."""
    import threading

    real_start = threading.Thread.start
    started = []

    def start(self):
        if len(started) == 1:
            raise RuntimeError("can't start new thread")
        started.append(self)
        real_start(self)

    monkeypatch.setattr(threading.Thread, "start", start)
    g = grids["edge"]
    src = BURST(np.arange(300) * g.dt)
    with pytest.raises(RuntimeError, match="can't start new thread"):
        simulate_emat(g, EMAT, np.zeros(2), 0.0, src, threads=3)
    assert len(started) == 1 and not started[0].is_alive()
