"""Full-wave kernel throughput against a plain NumPy implementation of the same stencil.

Prints one JSON object: cell updates per second of the numba time loop (1 and 2
threads) and of a NumPy version of the identical scheme (same 4th-order mirrored
stencil, same float32 fields) on the same grid in the same process, and their
ratios; with Devito installed (``pip install 'gwmap[bench]'``) also the same
variable-coefficient equation in Devito on the same grid, with its C backend
(1 thread) and its OpenMP backend (2 threads), each checked against our kernel;
and the machine's roofline from a numba STREAM triad over the same working set
(1 and 2 threads), as updates/s at the 28 bytes one update streams, with the
kernel's fraction of it. Best of ``--repeats`` runs for our kernel; the machine
should be otherwise idle.

    python benchmarks/bench_kernel.py [--n 1000] [--steps 200]
"""

import argparse
import json
import math
import os
import threading
import time

from numba import njit
import numpy as np

from gwmap.geometry import Plate
from gwmap.physics import MILD_STEEL
from gwmap.simulate.fdtd import build_grid
from gwmap.simulate.fdtd_kernel import run_leapfrog


def numpy_steps(g, lists, u0, u1, steps):
    """The same leapfrog update written with NumPy slicing (the reference)."""
    xptr, xf, xcell, xc, yptr, yf, ycell, yc, dptr, dcell, dkind, dface, ds = lists
    inv24h = np.float32(1.0 / (24.0 * g.h))
    dt2 = np.float32(g.dt**2)
    xrows = np.repeat(np.arange(len(xptr) - 1), np.diff(xptr))
    yrows = np.repeat(np.arange(len(yptr) - 1), np.diff(yptr))
    drows = np.repeat(np.arange(len(dptr) - 1), np.diff(dptr))
    ny, nx = u1.shape
    fx = np.zeros((ny, nx + 1), np.float32)
    fy = np.zeros((ny + 1, nx), np.float32)
    for _ in range(steps):
        fx[:, 2:-2] = g.ax[:, 2:-2] * (u1[:, :-3] - 27 * u1[:, 1:-2] + 27 * u1[:, 2:-1] - u1[:, 3:]) * inv24h
        fy[2:-2, :] = g.ay[2:-2, :] * (u1[:-3, :] - 27 * u1[1:-2, :] + 27 * u1[2:-1, :] - u1[3:, :]) * inv24h
        np.add.at(fx, (xrows, xf), xc * u1[xrows, xcell])
        np.add.at(fy, (yrows, yf), yc * u1[yrows + ycell[:, 0], ycell[:, 1]])
        lap = (27 * (fx[:, 1:] - fx[:, :-1]) - np.pad(fx[:, 2:], ((0, 0), (0, 1))) + np.pad(fx[:, :-2], ((0, 0), (1, 0)))
               + 27 * (fy[1:, :] - fy[:-1, :]) - np.pad(fy[2:, :], ((0, 1), (0, 0))) + np.pad(fy[:-2, :], ((1, 0), (0, 0))))  # fmt: skip
        fsel = np.where(dkind == 0, fx[drows, dface], np.where(dkind == 1, fy[drows, dface], fy[drows + 1, dface]))
        np.add.at(lap, (drows, dcell), ds * fsel)
        acc = lap * inv24h - g.mass * u1
        u0 = 2 * u1 - u0 + dt2 * g.irhod * acc
        u0, u1 = u1, u0
    return u1


def kernel_steps(g, lists, u0, u1, steps, threads=1):
    empty = np.zeros(0, np.int64)
    src_t = np.zeros(steps, np.float32)
    out = np.zeros((0, steps))
    run_leapfrog(u0, u1, g.ax, g.ay, g.irhod, g.mass, lists, empty, empty, np.zeros(0, np.float32), src_t,
                 empty, empty, np.zeros(0), empty, out, np.float32(g.dt**2), np.float32(1 / (24 * g.h)), threads=threads)  # fmt: skip
    return u0 if steps % 2 else u1


def devito_operator(g):
    """The same equation in Devito: u_tt = irhod (div(A grad u) - m u) with the face
    coefficients A on staggered points and 4th-order staggered derivatives, the
    same arrays (our mirrored free-edge corrections have no Devito counterpart;
    they touch only the plate's rim). Returns (apply(u_start, steps) -> u, seconds of
    the last apply) or None without Devito."""
    try:
        from devito import Eq, Function, Grid, Operator, TimeFunction, solve
    except ImportError:
        return None
    ny, nx = g.irhod.shape
    grid = Grid(shape=(ny, nx), extent=((ny - 1) * g.h, (nx - 1) * g.h), dtype=np.float32)
    d0, d1 = grid.dimensions  # Devito's x is our row axis (y), its y our x
    u = TimeFunction(name="u", grid=grid, time_order=2, space_order=4)
    # a Function staggered in d holds, at index i, the face between cells i and i+1
    ax = Function(name="ax", grid=grid, space_order=4, staggered=d1)
    ay = Function(name="ay", grid=grid, space_order=4, staggered=d0)
    irhod = Function(name="irhod", grid=grid)
    mass = Function(name="mass", grid=grid)
    ax.data[:] = g.ax[:, 1:]
    ay.data[:] = g.ay[1:, :]
    irhod.data[:] = g.irhod
    mass.data[:] = g.mass
    flux_x = ax * u.dy(x0={d1: d1 + d1.spacing / 2})
    flux_y = ay * u.dx(x0={d0: d0 + d0.spacing / 2})
    div = flux_x.dy(x0={d1: d1}) + flux_y.dx(x0={d0: d0})
    op = Operator([Eq(u.forward, solve(Eq(u.dt2, irhod * (div - mass * u)), u.forward))])
    timing = {}

    def apply(start, steps):
        u.data[:] = start  # u^{-1} = u^0 = start, as in kernel_steps
        t = time.perf_counter()
        op.apply(time_m=1, time_M=steps, dt=g.dt)
        timing["s"] = time.perf_counter() - t
        return u.data[(steps + 1) % 3].copy()

    return apply, timing


@njit(nogil=True, cache=True)
def _triad(a, b, c, s, reps):
    for _ in range(reps):
        for i in range(a.shape[0]):
            a[i] = b[i] + s * c[i]


def triad_bandwidth(nbytes, threads, repeats=5):
    """Bytes/s of a numba STREAM triad (a = b + s c, float32, 12 B per element as
    STREAM counts it) over three arrays of ``nbytes`` in all: the same working set
    as the kernel's grid, so it measures the memory level the kernel streams from.
    ``threads`` threads each run the triad on its own share of the arrays."""
    n = max(1024, int(nbytes) // 12)
    a, b, c = np.zeros(n, np.float32), np.ones(n, np.float32), np.ones(n, np.float32)
    parts = np.linspace(0, n, threads + 1).astype(int)
    reps = max(1, int(2e8 // n))

    def run(k):
        _triad(a[parts[k] : parts[k + 1]], b[parts[k] : parts[k + 1]], c[parts[k] : parts[k + 1]], np.float32(0.5), reps)

    run(0)  # compile
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        pool = [threading.Thread(target=run, args=(k,)) for k in range(threads)]
        for th in pool:
            th.start()
        for th in pool:
            th.join()
        best = min(best, time.perf_counter() - t)
    return 12.0 * n * reps / best


def devito_rates(g, start, steps, check_steps=20):
    """{language: updates/s} for Devito's C (1 thread) and OpenMP (2 threads) backends,
    and the largest difference from our kernel after ``check_steps`` (interior)."""
    try:
        from devito import configuration
    except ImportError:
        return None
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    ny, nx = g.irhod.shape
    out = {}
    for lang in ("C", "openmp"):
        configuration["language"] = lang
        apply, timing = devito_operator(g)
        got = apply(start, check_steps)
        ref = kernel_steps(g, g.kernel_lists, start.copy(), start.copy(), check_steps)
        m = 4 + 2 * check_steps  # the rim (mirrored edges) cannot reach further in check_steps
        diff = float(np.max(np.abs(got - ref)[m:-m, m:-m]) / np.max(np.abs(ref)))
        apply(start, steps)
        out[lang] = {"updates_per_s": nx * ny * steps / timing["s"], "max_rel_difference_vs_kernel": diff,
                     "threads": 1 if lang == "C" else int(os.environ["OMP_NUM_THREADS"])}  # fmt: skip
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="cells per side")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3, help="best of this many timed runs")
    args = ap.parse_args()
    h = 1.5e-3
    side = (args.n - 6) * h
    g = build_grid(Plate(np.array([[0, 0], [side, 0], [side, side], [0, side]]), 0.01), MILD_STEEL, 1, h)
    lists = g.kernel_lists
    ny, nx = g.irhod.shape
    rng = np.random.default_rng(0)
    start = (rng.standard_normal((ny, nx)) * (g.irhod > 0)).astype(np.float32)
    rates = {}
    for threads in (1, 2):
        kernel_steps(g, lists, start.copy(), start.copy(), 2, threads)  # compile
        best = math.inf
        for _ in range(args.repeats):
            t = time.perf_counter()
            kernel_steps(g, lists, start.copy(), start.copy(), args.steps, threads)
            best = min(best, time.perf_counter() - t)
        rates[threads] = nx * ny * args.steps / best
    n_np = max(2, args.steps // 10)
    t = time.perf_counter()
    b = numpy_steps(g, lists, start.copy(), start.copy(), n_np)
    t_numpy = time.perf_counter() - t
    check = kernel_steps(g, lists, start.copy(), start.copy(), n_np, 2)
    rate_n = nx * ny * n_np / t_numpy
    # a smooth pulse for the Devito agreement check (white noise is all Nyquist)
    yy, xx = np.mgrid[0:ny, 0:nx]
    smooth = (np.exp(-((xx - nx / 2) ** 2 + (yy - ny / 2) ** 2) / (2 * 6.0**2)) * (g.irhod > 0)).astype(np.float32)
    dev = devito_rates(g, smooth, args.steps)
    # roofline: the triad's bandwidth over the bytes one update streams (u^{n-1} read
    # and written, u^n, four coefficients: 7 float32)
    stream = 7 * 4
    roof = {k: triad_bandwidth(g.nbytes_per_cell * nx * ny, k) / stream for k in (1, 2)}
    res = {
        "grid": [ny, nx],
        "steps": args.steps,
        "kernel_updates_per_s_1_thread": rates[1],
        "kernel_updates_per_s_2_threads": rates[2],
        "numpy_updates_per_s": rate_n,
        "ratio_kernel_over_numpy_1_thread": rates[1] / rate_n,
        "ratio_kernel_over_numpy_2_threads": rates[2] / rate_n,
        "max_rel_difference_numpy_vs_kernel": float(np.max(np.abs(b - check)) / np.max(np.abs(check))),
        "bytes_per_cell": g.nbytes_per_cell,
        "bytes_streamed_per_update": stream,
        "triad_roofline_updates_per_s_1_thread": roof[1],
        "triad_roofline_updates_per_s_2_threads": roof[2],
        "fraction_of_roofline_1_thread": rates[1] / roof[1],
        "fraction_of_roofline_2_threads": rates[2] / roof[2],
        "devito": dev,
    }
    if dev:
        res["ratio_kernel_over_devito_1_thread"] = rates[1] / dev["C"]["updates_per_s"]
        res["ratio_kernel_over_devito_2_threads"] = rates[2] / dev["openmp"]["updates_per_s"]
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
