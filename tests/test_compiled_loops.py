"""The compiled loops of ranging, estimation and mapping give what the code they
replaced gave (issue #14: mapping 10,000 frames fast, maps unchanged).

Each loop is checked against an oracle written the plain way: ``scipy.signal.find_peaks``
with :func:`gwmap.signal.refine_peaks` for the echo picker, Python's ``math.remainder``,
``max`` and ``min``, ``numpy.interp``, the range-rate fit in Python floats, a walk over
every cell with the exact ``atan2`` route for the free-space pass, and the full
half-cell walk for the occlusion test. Tolerance: bit for bit (``array_equal``), except
the neighbourhood geometry of :func:`local_tracks`, whose scatter matrix and projection
reproduce OpenBLAS's fused products (exact on the machine the digests were made on,
1e-12 relative anywhere). The whole pipeline is held to its stored digests by
``tests/test_bit_identity.py``.
"""

from fractions import Fraction
import math

from numba import njit
import numpy as np
import pytest
from scipy.signal import find_peaks

from gwmap.estimation.bearing import bearing_windows, local_tracks
from gwmap.estimation.numerics import fma, py_max, py_min, remainder
from gwmap.mapping import kernels
from gwmap.ranging import EchoPicker, RangingConfig, _find_peaks, _interp_index
from gwmap.signal import refine_peaks


def _envelope(rng, n=600, plateau=False):
    """A smooth positive random signal (a sum of bumps), optionally with a flat top."""
    x = np.arange(n)
    e = np.zeros(n)
    for c, w, a in zip(rng.uniform(0, n, 12), rng.uniform(3, 20, 12), rng.uniform(0.05, 1.0, 12)):
        e += a * np.exp(-0.5 * ((x - c) / w) ** 2)
    if plateau:
        k = int(rng.integers(50, n - 80))
        e[k : k + 9] = e[k : k + 9].max() + 0.1  # a plateau: the peak is its middle sample
    return e


@pytest.mark.parametrize("plateau", [False, True])
def test_peaks_are_scipys(plateau):
    rng = np.random.default_rng(4)
    for _ in range(200):
        e = _envelope(rng, plateau=plateau)
        height, distance = float(rng.uniform(0.02, 0.3)), int(rng.integers(1, 40))
        got, tied = _find_peaks(e, height, distance)
        assert not tied
        np.testing.assert_array_equal(got, find_peaks(e, height=height, distance=distance)[0])


def test_exactly_equal_peaks_are_left_to_scipy():
    e = np.zeros(200)
    e[[40, 60]] = 1.0  # two peaks of the same height, closer than the distance
    assert _find_peaks(e, 0.5, 30)[1]


def _oracle_pick(picker, env, ref_peak, has_reference):
    """The echo picker written with scipy and numpy, frame by frame (the loop it replaced)."""
    cfg, s, dx, sep = picker.config, picker.s, picker.dx, picker.sep
    x_min = s if has_reference else picker.gate
    found = {-1: [], 1: []}
    for c, side in ((0, -1), (1, 1)):
        e, o = env[c], env[1 - c]
        idx, _ = find_peaks(e, height=cfg.threshold * ref_peak, distance=sep)
        for p, v in zip(*refine_peaks(e, idx)):
            xp = picker.x[0] + p * dx
            if xp <= x_min:
                continue
            if cfg.directional:
                ghost = any(abs(xp - (2 * r0 - s) - 4 * s) < sep * dx and v <= 1.1 * v0 for r0, v0 in found[side])
                if xp <= picker.x_end - 2 * s and not ghost:
                    found[side].append(((xp + s) / 2, v))
                continue
            ahead = np.interp(p + picker.shift, np.arange(len(o)), o)
            if ahead >= np.interp(p - picker.shift, np.arange(len(o)), o) and ahead >= 0.25 * v:
                found[side].append(((xp + s) / 2, v))
    return {side: sorted(found[side])[: cfg.max_echoes] for side in (-1, 1)}


@pytest.mark.parametrize("directional", [True, False])
def test_picker_is_the_scipy_picker(directional):
    rng = np.random.default_rng(7)
    x = np.arange(600) * 1e-3
    header = type("H", (), {"receiver_offset": 0.04, "group_velocity": 2270.0, "excitation": np.ones(120), "dt": 2.5e-7})
    probe = type("P", (), {"dead_zone": 0.075, "max_path": 0.55})
    picker = EchoPicker(header, probe, x, RangingConfig("dispersion", 0.1, 3, directional))
    env = np.stack([[_envelope(rng, plateau=(q % 3 == 0)) for _ in range(2)] for q in range(24)])
    env[5, 0, 100:400] = 0.3  # a plateau as wide as the record: exactly tied peaks
    env[5, 0, 250] = 0.2
    ref_peak, has = rng.uniform(0.5, 2.0, 24), np.arange(24) % 4 != 0
    q, side, R, amp, order = picker.pick_block(env, ref_peak, has)
    for f in range(24):
        want = _oracle_pick(picker, env[f], ref_peak[f], bool(has[f]))
        for sd in (-1, 1):
            m = (q == f) & (side == sd)
            assert list(zip(R[m], amp[m])) == want[sd]
            np.testing.assert_array_equal(order[m], np.arange(m.sum()))


def test_interpolation_is_numpys():
    rng = np.random.default_rng(2)
    fp = rng.standard_normal(50)
    for xv in np.r_[rng.uniform(-3, 53, 300), np.arange(-1, 51), [49.0, 0.0, np.nan]]:
        want = np.interp(xv, np.arange(50), fp)
        assert _interp_index(xv, fp) == want or (np.isnan(want) and np.isnan(_interp_index(xv, fp)))


def test_remainder_and_min_max_are_pythons():
    rng = np.random.default_rng(3)
    y = 2 * math.pi
    xs = np.r_[rng.uniform(-20, 20, 2000), [k * 0.5 * 4.0 for k in range(-9, 10)]]
    for x in xs:
        for yy in (y, 4.0):
            assert remainder(float(x), yy) == math.remainder(float(x), yy)
    for a, b in [(0.0, -0.0), (-0.0, 0.0), (1.0, math.nan), (math.nan, 1.0), (2.0, 1.0), (1.0, 2.0)]:
        for mine, py in ((py_max, max), (py_min, min)):
            got, want = mine(a, b), py(a, b)
            assert (math.isnan(got) and math.isnan(want)) or (got == want and math.copysign(1, got) == math.copysign(1, want))


def _oracle_fit(R, col, nb, s, ranges, counts):
    """The range-rate fit in Python floats (the code the compiled one replaced)."""
    ss, rr = [0.0], [R]
    for g, sj in zip(nb, s):
        cand = ranges[g, col, : counts[g, col]]
        if cand.size == 0:
            continue
        best = int(np.argmin(np.abs(cand - R)))
        if abs(cand[best] - R) <= abs(sj) * 1.05 + 2e-3:
            ss.append(sj)
            rr.append(cand[best])
    if len(ss) < 3:
        return None
    n = len(ss)
    ms, mr = sum(ss) / n, sum(rr) / n
    sxx = sum((v - ms) ** 2 for v in ss)
    if sxx <= 0:
        return None
    slope = sum((v - ms) * (w - mr) for v, w in zip(ss, rr)) / sxx
    res2 = sum((w - mr - slope * (v - ms)) ** 2 for v, w in zip(ss, rr))
    return slope, math.sqrt(res2 / (n - 2) / sxx)


def _survey(rng, n=240):
    """Poses along two straight legs, three EMAT directions, jittered positions."""
    t = np.repeat(np.arange(n // 3), 3)
    heading = np.where(t < n // 6, 0.0, math.pi / 2)
    pos = np.c_[np.where(t < n // 6, 2e-3 * t, 2e-3 * (n // 6)), np.where(t < n // 6, 0.0, 2e-3 * (t - n // 6))]
    pos = pos + rng.normal(0, 3e-4, pos.shape)
    angles = heading + np.tile([0.0, math.pi / 4, math.pi / 2], n // 3)
    return pos, angles, np.c_[pos, heading]


def test_bearing_windows_are_the_python_fit():
    rng = np.random.default_rng(5)
    pos, angles, poses = _survey(rng)
    n = len(pos)
    ranges = np.sort(rng.uniform(0.05, 0.4, (n, 2, 2)), axis=2)
    ranges[:, :, 0] = 0.2 + 0.3 * pos[:, :1] + rng.normal(0, 2e-4, (n, 1))  # a wall the robot drives away from
    counts = rng.integers(0, 3, (n, 2))
    half_beam, floor = math.radians(22.0), math.radians(3.0)
    tracks = local_tracks(pos, angles, poses, 3)
    win = bearing_windows(ranges, counts, poses, angles, half_beam, floor=floor, unconfirmed=False, positions=pos, tracks=tracks)
    fitted = 0
    for f, track in enumerate(tracks):
        for col in range(2):
            for e in range(counts[f, col]):
                fit = None if track is None else _oracle_fit(ranges[f, col, e], col, track[0], track[1], ranges, counts)
                if fit is None:
                    assert np.all(np.isnan(win[f, col, e]))
                    continue
                fitted += 1
                slope, sm = fit
                beta = math.acos(max(-1.0, min(1.0, -slope)))
                dbeta = max(floor, sm / max(math.sin(beta), 1e-3))
                phi = angles[f] + (math.pi if col == 0 else 0.0)
                c = [a for a in (math.remainder(track[2] + g * beta - phi, 2 * math.pi) for g in (1.0, -1.0))
                     if abs(a) <= half_beam + dbeta]  # fmt: skip
                want = (c[0] - dbeta, c[0] + dbeta, c[-1] - dbeta, c[-1] + dbeta) if c else (math.pi, -math.pi, math.pi, -math.pi)
                np.testing.assert_array_equal(win[f, col, e], want)
    assert fitted > 50


def test_local_tracks_are_the_principal_directions():
    rng = np.random.default_rng(6)
    pos, angles, poses = _survey(rng)
    got = local_tracks(pos, angles, poses, 3)
    assert sum(t is not None for t in got) > 150
    for f, t in enumerate(got):
        if t is None:
            continue
        nb, along, motion = t
        pts = pos[np.sort(np.r_[nb, f])]
        c = pts - pts.mean(axis=0)
        w, v = np.linalg.eigh(c.T @ c)
        tdir = v[:, 1] if np.dot(pts[-1] - pts[0], v[:, 1]) >= 0 else -v[:, 1]
        np.testing.assert_allclose(along, (pos[nb] - pos[f]) @ tdir, rtol=1e-12, atol=1e-15)
        assert motion == pytest.approx(math.atan2(tdir[1], tdir[0]), abs=1e-12)


def _fma_exact(a, b, c):
    """a * b + c rounded once (rational arithmetic: float() of a Fraction rounds correctly)."""
    return float(Fraction(float(a)) * Fraction(float(b)) + Fraction(float(c)))


def test_fused_multiply_add_rounds_once():
    rng = np.random.default_rng(9)
    a, b, c = rng.standard_normal((3, 3000)) * np.exp(rng.uniform(-20, 20, (3, 3000)))
    got = _fma_loop(a, b, c)
    np.testing.assert_array_equal(got, [_fma_exact(*v) for v in zip(a, b, c)])
    assert np.any(got != a * b + c)  # the inputs do tell a fused product from a rounded one


@njit
def _fma_loop(a, b, c):
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = fma(a[i], b[i], c[i])
    return out


def _oracle_free(acc, x0, y0, res, px, py, ang, rng, nech, r_empty, dtab, dmin, amax, tau, l_free, wf):
    """The free-space pass over every cell of the grid by the exact route alone."""
    nb, ny, nx = acc.shape
    cidx = (len(dtab) - 1) * kernels.INV_PI
    for f in range(len(px)):
        for sd in range(2):
            phi = ang[f] + (math.pi if sd == 0 else 0.0)
            c, s = math.cos(phi), math.sin(phi)
            r_free = rng[f, sd, 0] - tau if nech[f, sd] else r_empty
            for j in range(ny):
                for i in range(nx):
                    dx, dy = x0 + (i + 0.5) * res - px[f], y0 + (j + 0.5) * res - py[f]
                    if not (math.sqrt(dx * dx + dy * dy) < r_free and dx * c + dy * s > 0.0):
                        continue
                    # the arithmetic of the fastmath loop the compiled one replaced
                    dx, dy = _fma_exact(i + 0.5, res, x0 - px[f]), _fma_exact(j + 0.5, res, y0 - py[f])
                    a = math.atan2(_fma_exact(-dx, s, dy * c), _fma_exact(dx, c, dy * s))
                    k = int(_fma_exact(abs(a), cidx, 0.5))
                    b = int(_fma_exact(_fma_exact(math.atan2(-dy, -dx), kernels.INV_2PI, 0.5), nb, 0.5)) % nb
                    if dtab[k] >= dmin:
                        acc[b, j, i] = _fma_exact(dtab[k] * l_free, wf[f], acc[b, j, i])
    return acc


@pytest.mark.parametrize("bins", [1, 12, 24])
def test_free_space_series_route_is_the_exact_route(bins):
    rng = np.random.default_rng(bins)
    n, res, x0 = 12, 4e-3, -0.1
    px = np.r_[rng.uniform(-0.05, 0.05, n - 2), [x0 + 12.5 * res, x0 + 20.5 * res]]  # two EMATs on cell centres
    py = np.r_[rng.uniform(-0.05, 0.05, n - 2), [x0 + 12.5 * res, x0 + 20.5 * res]]
    ang = np.r_[rng.uniform(0, 2 * math.pi, n - 4), [math.pi / 4, 0.0, math.pi / 4, 3 * math.pi / 4]]  # diagonals
    rngs = np.sort(rng.uniform(0.03, 0.12, (n, 2, 1)), axis=2)
    nech = rng.integers(0, 2, (n, 2))
    a = np.linspace(0, np.pi, 1801)
    dtab = np.abs(np.cos(a)) ** 2  # a bidirectional beam: D(pi - a) = D(a)
    dmin, amax = 0.97, math.acos(math.sqrt(0.97)) + 1e-3
    wf = rng.uniform(0.5, 1.5, n)
    args = (x0, x0, res, px, py, ang, rngs, nech, 0.15, dtab, dmin, amax, 1.5e-3, -0.85)
    got = np.zeros((bins, 50, 50))
    kernels.free_space(got, *args, True, wf)
    want = _oracle_free(np.zeros((bins, 50, 50)), *args, wf)
    assert np.count_nonzero(want) > 500
    np.testing.assert_array_equal(got, want)


def test_occlusion_skips_only_clear_runs():
    rng = np.random.default_rng(8)
    block = rng.random((80, 90)) < 0.01
    sat = np.zeros((81, 91), np.int64)
    sat[1:, 1:] = np.cumsum(np.cumsum(block, axis=0), axis=1)
    res, x0, y0 = 2e-3, 0.0, 0.0
    for _ in range(400):
        px, py = rng.uniform(0, 0.18), rng.uniform(0, 0.16)
        dx, dy = rng.uniform(-0.2, 0.2, 2)
        reach = math.hypot(dx, dy) - 0.01
        r = math.hypot(dx, dy)
        walk = False
        for k in range(1, int(reach / (0.5 * res)) + 1 if reach > 0 else 1):
            t = k * 0.5 * res / r
            i, j = int((px + t * dx - x0) / res), int((py + t * dy - y0) / res)
            walk |= bool(0 <= i < 90 and 0 <= j < 80 and block[j, i])
        assert kernels.occluded(block.astype(np.uint8), sat, x0, y0, res, px, py, dx, dy, reach) == walk
