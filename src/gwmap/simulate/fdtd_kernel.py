"""Numba kernels of the full-wave SH_n solver (the whole time loop compiled).

Discrete operator (see fdtd.py for the derivation):

    (M^-1 L u)_i = irhod_i * ( -(D^T A D u)_i - m_i u_i )

with D the 4th-order staggered difference (1, -27, 27, -1) / (24 h), A the face
coefficients mu*d (0 on faces touching void) and u mirrored across free faces
inside D. The interior is a branch-free stencil (void cells hold u = 0 and
irhod = 0, inactive faces a = 0); the mirror enters through short correction
lists built once per grid (:func:`boundary_corrections`), so the hot loops
vectorise.

The step is fused: one sweep over the rows computes the
x-face fluxes of the row and the y-face fluxes into a 4-row ring buffer just
before they are needed, so fluxes never travel to memory. The stream per cell
is u^{n-1}, u^n and four coefficients: the two face coefficients and the
cell's 1/(rho d) and mass term, each scaled once per shot by the constants it
multiplies (:func:`scaled_coefficients`), so a step does no multiplication
that is the same for every step.

Array layout: cells (ny, nx) with 3 void cells of padding on every side; x
faces ax[j, i] lie between cells (j, i-1) and (j, i) (shape (ny, nx+1)); y
faces ay[j, i] between (j-1, i) and (j, i) (shape (ny+1, nx)).
"""

import os
import platform
import threading

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
import numpy as np

__all__ = ["run_leapfrog", "apply_operator", "boundary_corrections", "scaled_coefficients", "KernelLists"]

# float32 constants: a float64 literal would promote the float32 stencil to float64
_C27 = np.float32(27.0)
_TWO = np.float32(2.0)


class KernelLists:
    """Boundary correction lists in row-major order with per-row pointers.

    Flux corrections ``f[face] += c * u[cell]`` (the plain stencil reads u = 0
    in a void cell where the mirror wants the solid neighbour). Divergence
    corrections ``acc[cell] += s * f[face]`` (the transpose of the same
    substitution).
    """

    def __init__(self, xptr, xface, xcell, xc, yptr, yface, ycell, yc, dptr, dcell, dkind, dface, ds):
        self.arrays = (xptr, xface, xcell, xc, yptr, yface, ycell, yc, dptr, dcell, dkind, dface, ds)


def _ptr(rows, n):
    return np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int64)


def boundary_corrections(ax, ay, irhod, inv24h):
    """Build the :class:`KernelLists` for a grid (see the class docstring)."""
    solid = irhod != 0
    ny, nx = solid.shape
    # x faces between (j, i-1) and (j, i): stencil cells i-2, i-1, i, i+1
    jj, ii = np.nonzero(ax[:, 1:-1] != 0)
    ii = ii + 1
    a = ax[jj, ii].astype(float) * inv24h
    m1 = ~solid[jj, ii - 2]  # u[i-2] -> u[i-1]
    m2 = ~solid[jj, ii + 1]  # u[i+1] -> u[i]
    xr = np.concatenate([jj[m1], jj[m2]])
    xf = np.concatenate([ii[m1], ii[m2]])
    xcell = np.concatenate([ii[m1] - 1, ii[m2]])
    xc = np.concatenate([a[m1], -a[m2]])
    o = np.argsort(xr, kind="stable")
    xptr, xf, xcell, xc = _ptr(xr, ny), xf[o], xcell[o], xc[o]
    # y faces between (j-1, i) and (j, i)
    jj, ii = np.nonzero(ay[1:-1, :] != 0)
    jj = jj + 1
    a = ay[jj, ii].astype(float) * inv24h
    m1 = ~solid[jj - 2, ii]
    m2 = ~solid[jj + 1, ii]
    yr = np.concatenate([jj[m1], jj[m2]])
    yf = np.concatenate([ii[m1], ii[m2]])
    # cell row offset relative to the face row: -1 or 0
    ycell = np.concatenate([np.stack([np.full(m1.sum(), -1), ii[m1]], 1), np.stack([np.zeros(m2.sum()), ii[m2]], 1)]).astype(np.int64)
    yc = np.concatenate([a[m1], -a[m2]])
    o = np.argsort(yr, kind="stable")
    yptr, yf, ycell, yc = _ptr(yr, ny + 1), yf[o], ycell[o], yc[o]
    # divergence: void left -> -F(i+1/2); void right -> +F(i-1/2); same in y
    cj, ci = np.nonzero(solid)
    parts = []
    for mask, kind, face, sign in (
        (~solid[cj, ci - 1], 0, ci + 1, -1.0),
        (~solid[cj, ci + 1], 0, ci, 1.0),
        (~solid[cj - 1, ci], 2, ci, -1.0),  # kind 2: fy row j+1
        (~solid[cj + 1, ci], 1, ci, 1.0),  # kind 1: fy row j
    ):
        parts.append((cj[mask], ci[mask], np.full(mask.sum(), kind), face[mask], np.full(mask.sum(), sign)))
    dr, dcell, dkind, dface, ds = (np.concatenate(p) for p in zip(*parts))
    o = np.argsort(dr, kind="stable")
    return KernelLists(
        xptr, xf.astype(np.int64), xcell.astype(np.int64), xc,
        yptr, yf.astype(np.int64), ycell, yc,
        _ptr(dr, ny), dcell[o].astype(np.int64), dkind[o].astype(np.int64), dface[o].astype(np.int64), ds[o],
    )  # fmt: skip


# atomics for the per-step barrier of the row-block threads: numba has no CPU
# atomics, so these two emit LLVM's atomicrmw / load atomic directly
@intrinsic
def _atomic_add(typingctx, arr, idx, val):
    """arr[idx] += val atomically (sequentially consistent); returns the old value."""
    sig = types.int64(arr, idx, val)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        return builder.atomic_rmw("add", ptr, args[2], "seq_cst")

    return sig, codegen


@intrinsic
def _atomic_load(typingctx, arr, idx):
    """arr[idx] read atomically (acquire), so a spin loop re-reads it every time."""
    sig = types.int64(arr, idx)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


# libc's usleep, by symbol (so the cached kernel stays valid): a thread that has
# spun ~50-100 us at the barrier (about one step of a paper frame) sleeps
# briefly, giving its core to whatever runs instead of its partner on a loaded
# machine (sched_yield does not: it keeps the core when the partner waits on the
# other one's run queue). Off POSIX the call is pruned at compile time (the
# global is a constant to numba) and a waiting thread only spins.
_usleep = types.ExternalFunction("usleep", types.int32(types.uint32))
_CAN_NAP = os.name == "posix"
_SPINS = 100_000
_NAP_US = 20

# x86 MXCSR: bit 15 flushes subnormal results to zero (FTZ), bit 6 reads
# subnormal inputs as zero (DAZ)
_X86 = platform.machine().lower() in ("x86_64", "amd64", "x86", "i386", "i686")
_FTZ_DAZ = np.uint32(0x8040)


def _mxcsr_call(builder, name, ptr):
    fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer()])
    fn = cgutils.get_or_insert_function(builder.module, fnty, name)
    builder.call(fn, [builder.bitcast(ptr, ir.IntType(8).as_pointer())])


@intrinsic
def _mxcsr_get(typingctx):
    """The thread's MXCSR (0 where there is none)."""
    sig = types.uint32()

    def codegen(context, builder, signature, args):
        ptr = cgutils.alloca_once_value(builder, ir.Constant(ir.IntType(32), 0))
        if _X86:
            _mxcsr_call(builder, "llvm.x86.sse.stmxcsr", ptr)
        return builder.load(ptr)

    return sig, codegen


@intrinsic
def _mxcsr_set(typingctx, value):
    """Load ``value`` into the thread's MXCSR (nothing where there is none)."""
    sig = types.void(types.uint32)

    def codegen(context, builder, signature, args):
        if _X86:
            _mxcsr_call(builder, "llvm.x86.sse.ldmxcsr", cgutils.alloca_once_value(builder, args[0]))
        return context.get_dummy_value()

    return sig, codegen


# no 'nnan'/'ninf' fast-math flags: with them LLVM folds the isfinite guard away; no
# 'contract' or 'reassoc' either: with them the vector body and the scalar remainder
# of a row rounded differently, so a cell's bits depended on the row's length and a
# window (issue 15) matched the whole plate to 3e-8-6e-8 of the peak instead of
# 2e-12, for no measurable speed (812-847 Mcell/s on 1000^2 with and without)
@njit(fastmath={"arcp", "nsz"}, cache=True, nogil=True)
def _leapfrog_rows(u0, u1, bx, by, cc, ee, lists, src_j, src_i, src_w, src_t, rec_j, rec_i, rec_u,
                   j_lo, j_hi, nthreads, sync, nt):  # fmt: skip
    """Cell rows ``j_lo <= j < j_hi`` of the first ``nt`` leapfrog steps.

    Coefficients as :func:`scaled_coefficients` returns them; ``src_w`` is
    already times dt^2/(rho d) at its cell.

    ``nthreads`` callers with disjoint row blocks share u0/u1 and meet at a
    barrier (``sync[0]``) after each step; ``sync[8]`` flags a non-finite field
    so that every block stops at the same step; ``sync[16]`` set by the caller
    aborts a waiting block (returns -2) when another one failed. ``rec_u[r, n]`` records u^n at
    receiver cell r (the caller sums them, in a fixed order, so the traces do
    not depend on the number of blocks). Sources and receivers passed in lie
    in the block's rows. Returns -1, or the step at which the field stopped
    being finite.

    The loop body is written out in this one function on purpose: split into
    a called function, LLVM can no longer prove the scratch rows do not alias
    the fields and the stencil runs ~3x slower (measured: 226 vs 664 Mcell/s).
    The y-face loop spans columns 2 .. nx-3 only (all the update reads): over
    the whole row LLVM vectorised the step worse, at half the speed.
    """
    xptr, xf, xcell, xc, yptr, yf, ycell, yc, dptr, dcell, dkind, dface, ds = lists
    nx = u1.shape[1]
    rg = np.zeros((4, nx), dtype=u1.dtype)  # ring of y-face flux rows
    fb = np.zeros(nx + 1, dtype=u1.dtype)  # x-face fluxes of the current row
    for n in range(nt):
        for r in range(rec_j.shape[0]):
            rec_u[r, n] = u1[rec_j[r], rec_i[r]]
        # y faces j_lo-1 .. j_hi+1 bound the block's cells; the two at each end
        # are also computed by the neighbouring block (same arithmetic, same bits)
        for r in range(j_lo - 1, j_hi + 2):
            s = r & 3
            for i in range(2, nx - 2):
                rg[s, i] = by[r, i] * (_C27 * (u1[r, i] - u1[r - 1, i]) - (u1[r + 1, i] - u1[r - 2, i]))
            for k in range(yptr[r], yptr[r + 1]):
                rg[s, yf[k]] += yc[k] * u1[r + ycell[k, 0], ycell[k, 1]]
            j = r - 2
            if j >= j_lo:
                for i in range(2, nx - 1):
                    fb[i] = bx[j, i] * (_C27 * (u1[j, i] - u1[j, i - 1]) - (u1[j, i + 1] - u1[j, i - 2]))
                for k in range(xptr[j], xptr[j + 1]):
                    fb[xf[k]] += xc[k] * u1[j, xcell[k]]
                sm, s0, s1, s2 = (j - 1) & 3, j & 3, (j + 1) & 3, (j + 2) & 3
                for i in range(2, nx - 2):
                    lap = _C27 * (fb[i + 1] - fb[i] + rg[s1, i] - rg[s0, i]) - (fb[i + 2] - fb[i - 1]) - (rg[s2, i] - rg[sm, i])
                    u0[j, i] = _TWO * u1[j, i] - u0[j, i] + (cc[j, i] * lap - ee[j, i] * u1[j, i])
                for k in range(dptr[j], dptr[j + 1]):
                    i = dcell[k]
                    kind = dkind[k]
                    if kind == 0:
                        f = fb[dface[k]]
                    elif kind == 1:
                        f = rg[s0, dface[k]]
                    else:
                        f = rg[s1, dface[k]]
                    u0[j, i] += cc[j, i] * ds[k] * f
        g = src_t[n]
        for s in range(src_j.shape[0]):
            u0[src_j[s], src_i[s]] += src_w[s] * g
        check = n % 64 == 63
        if check and not np.isfinite(np.sum(u0[j_lo:j_hi, nx // 2])):
            if nthreads == 1:
                return n
            _atomic_add(sync, 8, 1)
        if nthreads > 1:
            # every block must finish step n before any reads u^{n+1} next to it
            _atomic_add(sync, 0, 1)
            target = nthreads * (n + 1)
            spins = 0
            while _atomic_load(sync, 0) < target:
                if _atomic_load(sync, 16) > 0:
                    return -2
                spins += 1
                if _CAN_NAP and spins > _SPINS:
                    _usleep(_NAP_US)
            if check and _atomic_load(sync, 8) > 0:
                return n
        u0, u1 = u1, u0
    return -1


@njit(cache=True, nogil=True)
def _leapfrog_rows_ftz(u0, u1, bx, by, cc, ee, lists, src_j, src_i, src_w, src_t, rec_j, rec_i, rec_u,
                       j_lo, j_hi, nthreads, sync, nt):  # fmt: skip
    """:func:`_leapfrog_rows` with subnormal numbers flushed to zero (x86 MXCSR
    FTZ and DAZ, the caller's flags restored on return).

    Why: ahead of the physical wavefront the discrete stencil leaves a precursor
    that decays through the float32 subnormal range (below 1.2e-38 of the O(1)
    field), where each operation costs ~100x; flushing it changes the traces by
    float32 round-off only (measured on a ``paper`` frame: 1.3e-7 of the peak)
    and made that frame 17 % faster. Elsewhere than on x86 the flags are left alone.
    """
    old = _mxcsr_get()
    _mxcsr_set(old | _FTZ_DAZ)
    status = _leapfrog_rows(u0, u1, bx, by, cc, ee, lists, src_j, src_i, src_w, src_t, rec_j, rec_i, rec_u,
                            j_lo, j_hi, nthreads, sync, nt)  # fmt: skip
    _mxcsr_set(old)
    return status


def scaled_coefficients(ax, ay, irhod, mass, dt2, inv24h, dtype):
    """The kernel's coefficients, rounded once to ``dtype``: ``bx``, ``by`` the face
    coefficients times 1/(24 h), ``cc`` = dt^2 / (24 h rho d) and ``ee`` = dt^2 m / (rho d),
    so that a step is ``u0 = 2 u1 - u0 + cc (27 dF - dF') - ee u1`` (dF: flux differences).

    Parameters
    ----------
    ax : (ny, nx + 1) ndarray; ay : (ny + 1, nx) ndarray  face coefficients mu*d [N/m]
    irhod, mass : (ny, nx) ndarray  1/(rho d) [m^2/kg] and mu (n pi)^2 / d [N/m^3]
    dt2 : float  dt^2 [s^2]; inv24h : float  1/(24 h) [1/m]

    Returns
    -------
    bx, by, cc, ee : ndarrays of ``dtype``, shapes as ax, ay, irhod, irhod
    """
    dt2, inv24h = float(dt2), float(inv24h)
    ir = np.asarray(irhod, dtype=np.float64)
    bx = (np.asarray(ax, dtype=np.float64) * inv24h).astype(dtype)
    by = (np.asarray(ay, dtype=np.float64) * inv24h).astype(dtype)
    cc = (ir * (dt2 * inv24h)).astype(dtype)
    ee = (ir * np.asarray(mass, dtype=np.float64) * dt2).astype(dtype)
    return bx, by, cc, ee


def run_leapfrog(u0, u1, ax, ay, irhod, mass, lists, src_j, src_i, src_w, src_t, rec_j, rec_i, rec_w, rec_c, out, dt2, inv24h,
                 threads=1):  # fmt: skip
    """Leapfrog time loop: u^{n+1} = 2 u^n - u^{n-1} + dt2 (M^-1 L u^n + s^n).

    ``out[c, n]`` accumulates receiver c at step n (from u^n). Returns -1, or
    the step at which the field stopped being finite (``out`` then untouched).

    With ``threads`` > 1 the rows are split into blocks, each run by its own
    thread through the whole time loop (no GIL) with a spin barrier per step;
    the result is bit-identical for any number of threads. Threads spin while
    they wait, so use no more threads than free cores.

    Parameters
    ----------
    u0, u1 : (ny, nx) ndarray of float32 (or float64)  u^{-1}, u^0; overwritten
    ax : (ny, nx + 1) ndarray; ay : (ny + 1, nx) ndarray  face coefficients mu*d (0 on inactive faces)
    irhod, mass : (ny, nx) ndarray  1/(rho d) (0 in void) and the cutoff (mass) term
    src_j, src_i : (m,) int64; src_w : (m,) float32; src_t : (nt,) ndarray  source cells, weights, time function
    rec_j, rec_i, rec_c : (k,) int64; rec_w : (k,) float64  receiver cells, channel, weight
    out : (n_channels, nt) ndarray of float64
    dt2, inv24h : float32  dt^2 [s^2] and 1/(24 h) [1/m]; threads : int
    """
    ny, nx = u1.shape
    nt = src_t.shape[0]
    bx, by, cc, ee = scaled_coefficients(ax, ay, irhod, mass, dt2, inv24h, u1.dtype)
    src_w = (np.asarray(src_w, np.float64) * float(dt2) * irhod[src_j, src_i]).astype(u1.dtype)  # times dt^2/(rho d)
    j0, j1 = 3, ny - 3
    threads = max(1, min(int(threads), (j1 - j0) // 16))
    bounds = np.linspace(j0, j1, threads + 1).round().astype(np.int64)
    sync = np.zeros(24, np.int64)  # barrier, non-finite flag, abort: a cache line each
    blocks = []
    for b in range(threads):
        lo, hi = int(bounds[b]), int(bounds[b + 1])
        sm = (src_j >= lo) & (src_j < hi)
        rm = (rec_j >= lo) & (rec_j < hi)
        blocks.append((lo, hi, sm, rm, np.zeros((int(rm.sum()), nt), u1.dtype)))
    status = [-1] * threads
    errors = []

    def block(b, steps):
        lo, hi, sm, rm, ru = blocks[b]
        try:
            status[b] = _leapfrog_rows_ftz(
                u0, u1, bx, by, cc, ee, lists, src_j[sm], src_i[sm], src_w[sm], src_t,
                rec_j[rm], rec_i[rm], ru, lo, hi, threads, sync, steps,
            )  # fmt: skip
        except BaseException as exc:  # noqa: BLE001 - re-raised by the caller below
            sync[16] = 1  # release the blocks waiting for this one
            errors.append(exc)

    if threads == 1:
        block(0, nt)
    else:
        block(0, 0)  # compile here, with the same types: a dispatcher failure comes before any thread waits
        pool = []
        try:
            if not errors:
                for b in range(1, threads):
                    t = threading.Thread(target=block, args=(b, nt), daemon=True)
                    t.start()
                    pool.append(t)
                block(0, nt)
        except BaseException:
            sync[16] = 1  # e.g. no thread could start, or Ctrl-C before block 0 ran
            raise
        finally:
            for t in pool:
                t.join()
    if errors:
        raise errors[0]
    bad = [s for s in status if s >= 0]
    if bad:  # the traces overflowed: the caller reports the step, not them
        return min(bad)
    rec_u = np.zeros((rec_j.shape[0], nt), u1.dtype)
    for lo, hi, sm, rm, ru in blocks:
        rec_u[rm] = ru
    for r in range(rec_j.shape[0]):  # receiver cells in a fixed order: same sums for any block split
        out[rec_c[r]] += rec_w[r] * rec_u[r]
    return -1


def apply_operator(u, ax, ay, irhod, mass, lists, inv24h):
    """M^{-1} L u by one step of the time loop (u^{n-1} = 0, dt2 = 1, no source).

    Parameters
    ----------
    u : (ny, nx) ndarray of float64 (or float32)

    Returns
    -------
    (ny, nx) ndarray, same dtype as u
    """
    u0 = np.zeros_like(u)
    none_i = np.zeros(0, np.int64)
    one = u.dtype.type(1.0)
    run_leapfrog(
        u0, u.copy(), ax, ay, irhod, mass, lists, none_i, none_i, np.zeros(0, u.dtype), np.zeros(1, u.dtype),
        none_i, none_i, np.zeros(0), none_i, np.zeros((0, 1)), one, u.dtype.type(inv24h),
    )  # fmt: skip
    return u0 - 2.0 * u
