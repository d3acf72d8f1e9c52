"""Per-frame windows of the full-wave model (gwmap.simulate.window, issue 15 part 1).

The claim (DESIGN.md sec. 3, "Windowed simulation"): an explicit scheme carries nothing
faster than its fastest group velocity c_max, so a receiver's trace up to the simulated
time T depends only on the plate within c_max T / 2 of the EMAT (plus the EMAT's own
extent). A window that holds that disc, with void outside, is exact inside the time
window; the waves its cut reflects come back too late.

"Float32 round-off" below: 4 float32 epsilons (4 x 1.19e-7) of the trace's peak. The
fields are float32, and two windows differ only in where the kernel's vector loops
start, so exact windows agree far closer than that (~1e-9 of the peak, measured).

Set-up: SH1 in 10 mm mild steel at 227 kHz, the reference work's 6-row PPM EMAT
(period = wavelength 19.87 mm, 20 mm aperture, receivers at +-40 mm), 7-cycle Hann burst,
default cell (lambda / 13) and time-dispersion correction, as FdtdModel runs them.
"""

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from gwmap.geometry import Plate, WallLoss
from gwmap.physics import MILD_STEEL, PPMEmat, ToneBurst, group_velocity, wavelength
from gwmap.scenario import parse_scenario
from gwmap.simulate.base import MAX_AUTO_RANGE, DurationCapWarning, auto_duration, frame_plan
from gwmap.simulate.fdtd import PAD_CELLS, build_grid, default_cell_size, max_eigenvalue, plate_lattice, simulate_emat
from gwmap.simulate.fdtd_model import FdtdModel
from gwmap.simulate.window import (interior_eigenvalue, plate_windows, scheme_max_group_velocity, window_half_cells,
                                   window_time_step)  # fmt: skip

F0 = 227e3
D = 0.010
CT = MILD_STEEL.shear_velocity
H = default_cell_size("SH1", F0, D, CT)
EMAT = PPMEmat(rows=6, period=wavelength("SH1", F0, D, CT), aperture=0.020, receiver_offset=0.040)
ROUND_OFF = 4 * np.finfo(np.float32).eps


def rect(xa, ya, xb, yb):
    return [[xa, ya], [xb, ya], [xb, yb], [xa, yb]]


def scenario(outline_mm, path_mm, duration_us, holes_mm=(), directions=(0, 90), model="fdtd", step_mm=None, heading=30):
    data = {
        "name": "window",
        "plate": {"thickness_mm": 10, "outline_mm": outline_mm, "holes_mm": list(holes_mm)},
        "transducer": {"frequency_khz": 227, "directions_deg": list(directions)},
        "robot": {"path_mm": path_mm, "heading": heading, "step_mm": step_mm or 1000},
        "simulation": {"model": model, "duration_us": duration_us},
    }
    return parse_scenario(json.dumps(data))  # JSON is YAML


# a 1000 x 850 mm plate with a 60 x 80 mm hole; 120 us (0.14 m of range) reach the left
# edge from pose 0, 110 mm from it (its window is cut by the plate there), and the hole
# from pose 1, 70 mm to its left and far from every edge (its window, 0.72 m across,
# lies inside the plate on every side). Axes at 30 and 120 deg: lines oblique to the cells.
HOLED = dict(outline_mm=rect(0, 0, 1000, 850), holes_mm=[rect(430, 385, 490, 465)], duration_us=120,
             path_mm=[[110, 250], [560, 425]])  # fmt: skip


@pytest.fixture(scope="module")
def holed():
    sc = scenario(**HOLED, step_mm=math.hypot(450, 175))
    model = FdtdModel(sc)
    whole = replace(build_grid(sc.plate, sc.material, 1, H), dt=model.dt)
    return sc, model, whole


def whole_plate_frame(model, whole, k):
    """Frame k on the whole plate's grid, with the model's time step, source and scaling."""
    out = simulate_emat(whole, EMAT, model.plan.positions[k], float(model.plan.angles[k]), model._source, None, model._tdc)
    return np.asarray(out[:, : model.n_samples] * model.scale, np.float32)


def test_the_model_uses_windows_smaller_than_the_plate(holed):
    _, model, whole = holed
    assert model.grid is None and model.windows is not None
    assert model.lattice == whole.grid  # the windows' lattice is the whole plate's grid
    ny, nx = whole.grid.shape
    assert 2 * model.windows.half + 1 < min(ny, nx)
    near = model.frame_grid(0)  # pose 0: the window reaches past the left edge
    assert near.offset[1] == 0 and near.grid.shape[1] < nx
    far = model.frame_grid(2)  # pose 1, first direction
    j0, i0 = far.offset
    assert j0 > 0 and i0 > 0 and j0 + far.grid.shape[0] < ny and i0 + far.grid.shape[1] < nx


@pytest.mark.parametrize("k", [0, 1, 2, 3], ids=["edge-0deg", "edge-90deg", "far-0deg", "far-90deg"])
def test_windowed_frames_equal_the_whole_plate(holed, k):
    """The same frame on its window and on the whole plate (same dt, source, scaling):
    equal to float32 round-off, echoes (hole, near edge) included."""
    _, model, whole = holed
    a = model.frame(k)
    b = whole_plate_frame(model, whole, k)
    peak = np.max(np.abs(b))
    assert np.max(np.abs(b[:, b.shape[1] // 2 :])) > 0.01 * peak  # echoes in the late half, not just zeros
    assert np.max(np.abs(a - b)) <= ROUND_OFF * peak


def test_results_do_not_depend_on_where_the_window_falls(holed):
    """Windows moved by a few cells, or larger, give the same traces (to round-off); the
    coefficients of a window are the whole plate's bit for bit (anchored lattice)."""
    _, model, whole = holed
    k = 2
    pos, ang = model.plan.positions[k], float(model.plan.angles[k])
    w = model.windows

    def run(g):
        return simulate_emat(g, EMAT, pos, ang, model._source, None, model._tdc)

    base = run(w.at(pos, model.dt))
    peak = np.max(np.abs(base))
    for half, shift in ((w.half, (5, -9)), (w.half + 13, (0, 0)), (w.half + 30, (-4, 11))):
        g = w.at(pos, model.dt, half=half, shift=shift)
        assert np.max(np.abs(run(g) - base)) <= ROUND_OFF * peak
        j0, i0 = g.offset
        m, n = g.grid.shape
        p = PAD_CELLS + 1  # away from the cut, where the window's faces are the plate's
        inner = (slice(j0 + p, j0 + m - p), slice(i0 + p, i0 + n - p))
        for name in ("irhod", "mass"):
            assert np.array_equal(getattr(g, name)[p:-p, p:-p], getattr(whole, name)[inner])
        assert np.array_equal(g.ax[p:-p, p : n - p], whole.ax[inner])  # faces p .. n-p-1
        assert np.array_equal(g.ay[p : m - p, p:-p], whole.ay[inner])


def test_the_window_radius_is_necessary():
    """SH0 (no cutoff: every frequency travels at c_T, so the bound c T / 2 is tight), the
    raw leapfrog run (no time-dispersion transform), on a plate far larger than the window:

    * the window of radius c_max T / 2 + r_e equals a 40 % larger one to round-off;
    * a window sized with 0.9 c_T T / 2 (10 % inside the equation's bound) meets the
      waves at its cut in time: the last 15 % of the samples change by more than 1e-3 of
      the peak, while the first 70 % stay equal;
    * sized with c_T itself (without the scheme's ~10 % faster short waves) it is already
      off by far more than the c_max window."""
    plate = Plate(np.array(rect(-0.6, -0.6, 0.6, 0.6)), D)
    lattice, rotation, pf = plate_lattice(plate, H)
    windows = plate_windows(pf, lattice, rotation, MILD_STEEL, 0, 1)
    dt = window_time_step(windows, pf, 0.9)
    c_max = scheme_max_group_velocity(CT, windows.levels, 0, H, dt)
    burst = ToneBurst(F0, 7)
    nt = int(150e-6 / dt)
    src = burst(np.arange(nt) * dt)
    t_sim = (nt - 1) * dt

    def run(speed, grow=1.0):
        half = int(grow * window_half_cells(H, speed, t_sim, EMAT.footprint_radius))
        return simulate_emat(windows.at((0.0, 0.0), dt, half=half), EMAT, (0.0, 0.0), 0.3, src)

    ref = run(c_max, 1.4)
    peak = np.max(np.abs(ref))
    full = np.max(np.abs(run(c_max) - ref))
    assert full <= ROUND_OFF * peak
    short = np.abs(run(0.9 * CT) - ref)
    assert np.max(short[:, int(0.85 * nt) :]) > 1e-3 * peak
    assert np.max(short[:, : int(0.7 * nt)]) <= ROUND_OFF * peak
    at_ct = np.max(np.abs(run(CT) - ref))
    print(f"window of c_max = {c_max / CT:.4f} c_T: {full / peak:.2e}; of c_T: {at_ct / peak:.2e}; "
          f"of 0.9 c_T: late {np.max(short[:, int(0.85 * nt):]) / peak:.2e} of the peak")
    assert at_ct > 100 * full


def test_fastest_group_velocity_of_the_scheme():
    """The 4th-order staggered stencil's group velocity is largest at k = 0, where it is
    c_T (SH0, dt -> 0: c_max / c_T in [1, 1.005], the evaluation's margin); the
    leapfrog step speeds short waves up by 1 / cos(w dt / 2), so at 0.9 of the stability
    limit c_max exceeds c_T, and grows with dt."""
    lam = interior_eigenvalue(CT, D, 0, H)
    dt09 = 0.9 * 2 / math.sqrt(lam)
    tiny = scheme_max_group_velocity(CT, [D], 0, H, 1e-3 * dt09)
    assert 1.0 <= tiny / CT <= 1.0051
    v = [scheme_max_group_velocity(CT, [D], 1, H, f * dt09) for f in (0.5, 0.8, 1.0)]
    assert v[0] < v[1] < v[2] and v[2] > 1.03 * CT


def test_interior_eigenvalue_bounds_plates_with_holes_and_the_window_step_is_stable():
    """interior_eigenvalue is the Gershgorin bound of any constant-thickness plate (the
    mirror at free faces only lowers rows): the power iteration on a plate with a hole
    stays below it. With wall loss the windows' time step comes from boxes around the
    regions and is no larger than the whole plate's."""
    holed = Plate(np.array(rect(-0.07, -0.05, 0.11, 0.05)), D, holes=(np.array(rect(0.065, -0.012, 0.085, 0.012)),))
    g = build_grid(holed, MILD_STEEL, 1, H)
    assert max_eigenvalue(g) / 1.02 <= interior_eigenvalue(CT, D, 1, g.h) * (1 + 1e-6)
    thin = Plate(np.array(rect(0, 0, 0.3, 0.2)), D, wall_loss=(WallLoss(np.array(rect(0.1, 0.05, 0.16, 0.12)), 0.005),))
    lattice, rotation, pf = plate_lattice(thin, H)
    windows = plate_windows(pf, lattice, rotation, MILD_STEEL, 1, 1)
    dt_w = window_time_step(windows, pf, 0.9)
    dt_whole = build_grid(thin, MILD_STEEL, 1, H).dt
    assert dt_w <= dt_whole * (1 + 1e-3)
    assert dt_w >= 0.97 * dt_whole  # and not needlessly small


def test_small_plates_keep_the_whole_plate_grid():
    """Where a window would be no smaller than the plate the model runs on the whole
    plate's grid, as before windows existed (same arrays, so the same bits)."""
    sc = scenario(rect(0, 0, 240, 160), [[90, 80]], "auto", holes_mm=[rect(170, 60, 200, 100)], directions=(0,))
    model = FdtdModel(sc)
    assert model.windows is None
    g = build_grid(sc.plate, sc.material, 1, H)
    assert model.grid.grid == g.grid and np.array_equal(model.grid.ax, g.ax)


def test_auto_duration_is_capped_on_large_plates():
    """duration_us: auto waits for the first echo of the farthest boundary on an axis,
    T = (2 R + s) / c_g + 1.5 T_burst, but never for one beyond MAX_AUTO_RANGE: a 3 m
    plate warns and gets the window of R = MAX_AUTO_RANGE; a 0.5 m plate is untouched."""
    cg = group_velocity("SH1", F0, D, CT)
    tail = 1.5 * ToneBurst(F0, 7).duration
    big = scenario(rect(0, 0, 3000, 3000), [[300, 1500]], "auto", directions=(0,), model="ray", heading=0)
    with pytest.warns(DurationCapWarning, match="duration_us"):
        t = auto_duration(big, frame_plan(big))
    assert t == pytest.approx((2 * MAX_AUTO_RANGE + EMAT.receiver_offset) / cg + tail, rel=1e-12)
    small = scenario(rect(0, 0, 500, 500), [[150, 250]], "auto", directions=(0,), model="ray", heading=0)
    assert auto_duration(small, frame_plan(small)) == pytest.approx((2 * 0.35 + EMAT.receiver_offset) / cg + tail, rel=1e-9)
