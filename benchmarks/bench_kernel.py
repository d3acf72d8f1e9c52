"""Full-wave kernel throughput against a plain NumPy implementation of the same stencil.

Prints one JSON object: cell updates per second of the numba time loop and of a
NumPy version of the identical scheme (same 4th-order mirrored stencil, same
float32 fields) on the same grid in the same process, and their ratio; with
Devito installed (``pip install 'gwmap[bench]'``) also the same equation in
Devito on the same grid.

    python benchmarks/bench_kernel.py [--n 1000] [--steps 200]
"""

import argparse
import json
import math
import time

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


def kernel_steps(g, lists, u0, u1, steps):
    empty = np.zeros(0, np.int64)
    src_t = np.zeros(steps, np.float32)
    out = np.zeros((0, steps))
    run_leapfrog(u0, u1, g.ax, g.ay, g.irhod, g.mass, lists, empty, empty, np.zeros(0, np.float32), src_t,
                 empty, empty, np.zeros(0), empty, out, np.float32(g.dt**2), np.float32(1 / (24 * g.h)))  # fmt: skip
    return u0 if steps % 2 else u1


def devito_rate(g, steps):
    """Same equation in Devito (constant coefficients here: its best case), or None."""
    try:
        from devito import Eq, Function, Grid, Operator, TimeFunction, solve
    except ImportError:
        return None
    ny, nx = g.irhod.shape
    grid = Grid(shape=(ny, nx), extent=((ny - 1) * g.h, (nx - 1) * g.h))
    u = TimeFunction(name="u", grid=grid, time_order=2, space_order=4)
    c2 = Function(name="c2", grid=grid)
    c2.data[:] = MILD_STEEL.shear_velocity**2
    kc2 = (math.pi / 0.01) ** 2
    eq = Eq(u.dt2, c2 * (u.laplace - kc2 * u))
    op = Operator([Eq(u.forward, solve(eq, u.forward))])
    u.data[:] = 0
    op.apply(time_M=5, dt=g.dt)
    t = time.perf_counter()
    op.apply(time_M=steps, dt=g.dt)
    return nx * ny * steps / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="cells per side")
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    h = 1.5e-3
    side = (args.n - 6) * h
    g = build_grid(Plate(np.array([[0, 0], [side, 0], [side, side], [0, side]]), 0.01), MILD_STEEL, 1, h)
    lists = g.kernel_lists
    ny, nx = g.irhod.shape
    rng = np.random.default_rng(0)
    start = (rng.standard_normal((ny, nx)) * (g.irhod > 0)).astype(np.float32)
    kernel_steps(g, lists, start.copy(), start.copy(), 2)  # compile
    t = time.perf_counter()
    a = kernel_steps(g, lists, start.copy(), start.copy(), args.steps)
    t_kernel = time.perf_counter() - t
    n_np = max(2, args.steps // 10)
    t = time.perf_counter()
    b = numpy_steps(g, lists, start.copy(), start.copy(), n_np)
    t_numpy = time.perf_counter() - t
    check = kernel_steps(g, lists, start.copy(), start.copy(), n_np)
    rate_k = nx * ny * args.steps / t_kernel
    rate_n = nx * ny * n_np / t_numpy
    dev = devito_rate(g, args.steps)
    print(json.dumps({
        "grid": [ny, nx],
        "kernel_updates_per_s": rate_k,
        "numpy_updates_per_s": rate_n,
        "ratio_kernel_over_numpy": rate_k / rate_n,
        "devito_updates_per_s": dev,
        "ratio_kernel_over_devito": (rate_k / dev) if dev else None,
        "max_rel_difference_numpy_vs_kernel": float(np.max(np.abs(b - check)) / np.max(np.abs(check))),
        "bytes_per_cell": g.nbytes_per_cell,
        "threads": 1,
    }, indent=1))  # fmt: skip
    del a


if __name__ == "__main__":
    main()
