"""Compiled loops of the inverse sensor models (:mod:`gwmap.mapping.sensor_model`).

Each loop visits the cells of one beam or arc per (frame, side) and adds that look's
evidence to per-orientation-bin accumulators. The frames are summed in acquisition
order, so the maps are the same bits whatever the loop's inner layout.

The free-space pass (:func:`free_space`) is the mapping's hot spot: tens of millions
of cells on a survey of 10,000 frames. Each cell needs its bearing offset a from the
beam axis (for the directivity table's index) and its direction from the EMAT (for
the orientation bin). Both are integer parts, ``int(|a| / pi * ntab + 0.5)`` and
``int(normal / 2 pi * nb + 0.5)``. A vectorised pass takes a from a short series for
atan (error below 1e-15 rad); only where that value lies within ``GUARD`` of an
integer step does the cell take the exact route, :func:`_cell_steps`, which repeats
the arithmetic of the loop this one replaced (compiled with ``fastmath``: fused
multiply-adds, reassociated constants) operation for operation. Away from a step the
two agree (they differ by 1e-12 of a step at most), on it the exact route decides as
before: a cell on a bin boundary (a 45 deg diagonal with 12 bins) keeps its bin.
"""
import math

from numba import njit
import numpy as np

from ..estimation.numerics import fma as _fma

__all__ = ["sector_row", "free_space", "free_space_tile", "free_boxes", "arcs", "arcs_tile", "occluded", "summed_area", "combine_bins", "arc_pairs"]

#: |cross / along| up to which :func:`_atan_small` stands for atan: its series to t^15
#: leaves out at most t^17 / 17 = 6e-16 rad at 0.15 (8.5 deg, wider than any beam core)
SMALL = 0.15
#: distance [steps] from an integer step of the table index or the orientation bin
#: inside which the cell takes the exact atan2 route (the series is within 1e-12 of a step)
GUARD = 1e-9
#: steps of the occlusion walk tested at once against the summed-area table
RUN = 16
#: 1 / pi and 1 / (2 pi) as the fastmath loop folded them (reciprocals of the doubles)
INV_PI = 1.0 / math.pi
INV_2PI = 1.0 / (2 * math.pi)


@njit(cache=True, fastmath=True)
def sector_row(dy, ex, res, phi, amax, r_far, i0, i1):
    """Cells [k0, k1) of one grid row that can lie in the sector of half angle ``amax``
    around ``phi`` and radius ``r_far`` whose apex is ``ex`` [m] right of the grid's
    left edge and ``dy`` [m] below the row's centre line (cells i0..i1 are the
    sector's bounding box).

    The sector is convex for ``amax`` < 90 deg, so it cuts the row's centre line in one
    interval: inside the circle, and on the inner side of both bounding rays (each a
    linear inequality in x). The interval is widened by two cells, so that only cells
    the per-cell tests of :func:`free_space` would reject anyway are skipped (the
    result is bit for bit the bounding-box loop's); wider sectors keep the whole box.
    """
    if amax >= 0.5 * math.pi - 1e-6 or abs(dy) > r_far:
        return (i0, i1) if amax >= 0.5 * math.pi - 1e-6 else (i0, i0)
    half = math.sqrt(r_far * r_far - dy * dy)
    lo, hi = -half, half  # x relative to the apex
    for sgn in (-1.0, 1.0):
        # inner side of the ray at phi + sgn*amax: sgn * cross(u, (x, dy)) <= 0
        ux = math.cos(phi + sgn * amax)
        uy = math.sin(phi + sgn * amax)
        a = -sgn * uy  # sgn * (ux*dy - uy*x) <= 0  <=>  a x + b <= 0 with a = -sgn uy, b = sgn ux dy
        b = sgn * ux * dy
        if abs(a) < 1e-12:
            if b > 0.0:
                return i0, i0
            continue
        xb = -b / a
        if a > 0.0:
            hi = min(hi, xb)
        else:
            lo = max(lo, xb)
    if lo > hi:
        return i0, i0
    k0 = max(i0, int(math.floor((ex + lo) / res - 0.5)) - 2)
    k1 = min(i1, int(math.floor((ex + hi) / res - 0.5)) + 3)
    return k0, max(k0, k1)


@njit(cache=True)
def _atan_small(t):
    """atan(t) for |t| <= SMALL (Taylor series to t^15, Horner in t^2)."""
    t2 = t * t
    p = -1.0 / 15
    p = p * t2 + 1.0 / 13
    p = p * t2 - 1.0 / 11
    p = p * t2 + 1.0 / 9
    p = p * t2 - 1.0 / 7
    p = p * t2 + 1.0 / 5
    p = p * t2 - 1.0 / 3
    p = p * t2 + 1.0
    return t * p


@njit(cache=True, fastmath=True)
def _sector_box(px, py, phi, amax, r_far, x0, y0, res, nx, ny):
    """Cells [i0, i1) x [j0, j1) of the bounding box of the beam's sector: apex, arc
    ends, and the arc's extreme points where it crosses a multiple of 90 deg."""
    bx0 = bx1 = px
    by0 = by1 = py
    for q in range(-1, 6):
        t = phi - amax if q == -1 else (phi + amax if q == 0 else (math.floor((phi - amax) / (0.5 * math.pi)) + q) * 0.5 * math.pi)
        if q > 0 and not (phi - amax <= t <= phi + amax):
            continue
        ex = px + r_far * math.cos(t)
        ey = py + r_far * math.sin(t)
        bx0 = min(bx0, ex)
        bx1 = max(bx1, ex)
        by0 = min(by0, ey)
        by1 = max(by1, ey)
    i0 = max(0, int((bx0 - x0) / res) - 1)
    i1 = min(nx, int((bx1 - x0) / res) + 2)
    j0 = max(0, int((by0 - y0) / res) - 1)
    j1 = min(ny, int((by1 - y0) / res) + 2)
    return i0, i1, j0, j1


@njit(cache=True, error_model="numpy")
def _row_bearings(k0, n, x0, res, pxf, dy, c, s, r_free, aa):
    """Series bearing offset [rad] of the row's cells k0..k0+n-1 from the axis (c, s)
    of an EMAT at ``pxf`` [m] (``dy`` [m] below the row): inf where |cross/along| is
    beyond SMALL (the exact route), NaN outside the free region (r >= r_free, or
    behind the EMAT). Branch-free, one output, no division check: it vectorises."""
    dys, dyc, dy2 = dy * s, dy * c, dy * dy
    for q in range(n):
        dx = x0 + (k0 + q + 0.5) * res - pxf
        r = math.sqrt(dx * dx + dy2)
        along = dx * c + dys
        cross = -dx * s + dyc
        a = _atan_small(cross / along)
        v = math.inf if abs(cross) > SMALL * along else a
        aa[q] = v if (r < r_free) & (along > 0.0) else math.nan


@njit(cache=True)
def _cell_steps(i, j, x0, y0, res, pxf, pyf, c, s, cidx, nb):
    """Bearing offset [rad], table index and orientation bin of cell (j, i) for an EMAT
    at (pxf, pyf) with axis (c, s), by the operations of the earlier fastmath loop:
    offsets fma(i + 0.5, res, x0 - px), fused products, index fma(|a|, ntab / pi, 0.5)
    and bin fma(fma(atan2, 1 / 2 pi, 0.5), nb, 0.5) (``cidx`` = ntab * INV_PI)."""
    dx = _fma(i + 0.5, res, x0 - pxf)
    dy = _fma(j + 0.5, res, y0 - pyf)
    a = math.atan2(_fma(-dx, s, dy * c), _fma(dx, c, dy * s))
    k = int(_fma(abs(a), cidx, 0.5))
    b = int(_fma(_fma(math.atan2(-dy, -dx), INV_2PI, 0.5), float(nb), 0.5)) % nb
    return a, k, b


@njit(cache=True)
def free_space(acc, x0, y0, res, px, py, ang, rng, nech, r_empty, dtab, dmin, amax, tau, l_free, free_empty, wf):
    """Add the free-space evidence of every (frame, side) to ``acc`` (n_bins, ny, nx):
    the beam's cells closer than the first echo (or, with ``free_empty``, up to
    ``r_empty`` on a side without echoes).

    Evidence goes to the orientation bin of the direction from the cell to the
    EMAT (the normal a specular reflector there must have); with one bin this
    is the plain occupancy grid. rng : (n, 2, m) echo ranges (ascending);
    nech : (n, 2) echo counts; dtab : D(|a|) at |a| = i pi / (len-1);
    wf : (n,) evidence weight of each frame. The rows are visited over
    :func:`sector_row`'s span of the sector of half angle ``amax``. The whole grid
    as one tile of :func:`free_space_tile`.
    """
    frames = np.arange(px.shape[0])
    free_space_tile(acc, x0, y0, res, 0, 0, frames, px, py, ang, rng, nech, r_empty, dtab, dmin, amax, tau, l_free,
                    free_empty, wf)  # fmt: skip


@njit(cache=True)
def _free_side(f, sd, ang, rng, nech, r_empty, tau, free_empty):
    """What :func:`free_space` marks for frame f's side sd: (live, phi, r_far, r_free):
    whether the side says anything (an echo, or ``free_empty``), its axis direction
    [rad], the far radius of its sector and the radius free space ends at [m]."""
    phi = ang[f] + (math.pi if sd == 0 else 0.0)
    ne = nech[f, sd]
    if ne == 0:
        return free_empty, phi, r_empty, r_empty
    return True, phi, rng[f, sd, ne - 1] + tau, rng[f, sd, 0] - tau


@njit(cache=True, nogil=True)
def free_space_tile(acc, x0, y0, res, gi0, gj0, frames, px, py, ang, rng, nech, r_empty, dtab, dmin, amax, tau, l_free,
                    free_empty, wf):  # fmt: skip
    """:func:`free_space` of the frames ``frames`` (ascending indices) on the tile ``acc``
    (n_bins, th, tw) whose cell [0, 0] is the grid's cell [gj0, gi0].

    (x0, y0) is the whole grid's origin: every cell centre is computed from its grid
    index as in the whole-grid loop, so a tile's cells get the same bits.
    """
    nb, th, tw = acc.shape
    gi1, gj1 = gi0 + tw, gj0 + th
    ntab = dtab.shape[0] - 1
    cidx, cbin, twopi = ntab * INV_PI, nb / (2 * math.pi), 2 * math.pi
    # the last index up to 90 deg that the table keeps: a wider cell ahead of the EMAT
    # rounds to a rejected one
    keep = -1
    for k in range(ntab // 2 + 1):
        if dtab[k] >= dmin:
            keep = k
    wide_out = math.atan(SMALL) > (keep + 1) / cidx
    aa = np.empty(tw)
    for f in frames:
        for sd in range(2):
            live, phi, r_far, r_free = _free_side(f, sd, ang, rng, nech, r_empty, tau, free_empty)
            if not live:
                continue
            i0, i1, j0, j1 = _sector_box(px[f], py[f], phi, amax, r_far, x0, y0, res, gi1, gj1)
            i0, j0 = max(i0, gi0), max(j0, gj0)  # the box clipped to the tile
            if i0 >= i1 or j0 >= j1:
                continue
            c, s = math.cos(phi), math.sin(phi)
            base = (phi - twopi * math.floor(phi / twopi)) * cbin + 0.5  # bin step of the axis direction
            for j in range(j0, j1):
                dy = y0 + (j + 0.5) * res - py[f]
                k0, k1 = sector_row(dy, px[f] - x0, res, phi, amax, r_far, i0, i1)
                _row_bearings(k0, k1 - k0, x0, res, px[f], dy, c, s, min(r_free, r_far), aa)
                for q in range(k1 - k0):
                    a_s = aa[q]
                    if a_s != a_s:  # not free: beyond the first echo, or behind the EMAT
                        continue
                    u = abs(a_s) * cidx + 0.5
                    k = int(u) if u < ntab else 0
                    exact = u - k < GUARD or u - k > 1.0 - GUARD
                    if exact:
                        if a_s == math.inf and wide_out:
                            continue  # |a| > atan(SMALL): past every index the table keeps
                        a_s, k, b = _cell_steps(k0 + q, j, x0, y0, res, px[f], py[f], c, s, cidx, nb)
                    d = dtab[k]
                    if d < dmin:
                        continue
                    if nb == 1:
                        b = 0
                    elif not exact:
                        u = base + a_s * cbin
                        b = int(math.floor(u))
                        if u - b < GUARD or u - b > 1.0 - GUARD:
                            b = _cell_steps(k0 + q, j, x0, y0, res, px[f], py[f], c, s, cidx, nb)[2]
                        # b % nb for b in [-nb, 2 nb) (|a| <= pi), without a division
                        b = b - nb if b >= nb else (b + nb if b < 0 else b)
                    acc[b, j - gj0, k0 + q - gi0] = _fma(d * l_free, wf[f], acc[b, j - gj0, k0 + q - gi0])


@njit(cache=True)
def free_boxes(x0, y0, res, nx, ny, px, py, ang, rng, nech, r_empty, amax, tau, free_empty):
    """(n, 2, 4) cells [i0, i1, j0, j1) each (frame, side) of :func:`free_space` visits on
    a grid of (ny, nx) cells (its sector box, by the same arithmetic; empty: 0, 0, 0, 0)."""
    out = np.zeros((px.shape[0], 2, 4), np.int64)
    for f in range(px.shape[0]):
        for sd in range(2):
            live, phi, r_far, _ = _free_side(f, sd, ang, rng, nech, r_empty, tau, free_empty)
            if not live:
                continue
            i0, i1, j0, j1 = _sector_box(px[f], py[f], phi, amax, r_far, x0, y0, res, nx, ny)
            if i0 < i1 and j0 < j1:
                out[f, sd, 0], out[f, sd, 1], out[f, sd, 2], out[f, sd, 3] = i0, i1, j0, j1
    return out


@njit(cache=True, fastmath=True)
def arcs(acc, stamp, x0, y0, res, px, py, ang, rng, nech, win, dtab, dmin, amax, tau, l_occ, wf, block, margin, sat, spread):
    """Add the occupied evidence of every echo's arc to ``acc`` (n_bins, ny, nx).

    The arc |r - R| < tau inside the echo's bearing windows (win : (n, 2, m, 4),
    two windows (lo1, hi1, lo2, hi2) of the signed bearing offset [rad]) is walked
    in polar steps of 0.4 cells; each cell is tested at its centre and counted once
    per (frame, side) (``stamp`` (ny, nx)), the first echo whose arc holds it taking it.
    A cell with a blocking cell (``block`` (ny, nx)) on the line to the EMAT, up to
    ``margin`` [m] short of it, gets nothing: a single-bounce echo travelled inside
    the plate. ``sat`` (ny + 1, nx + 1) is the summed-area table of ``block``.
    With ``spread`` > 0 [m], an echo whose windows span more arc than that at its range
    gives each cell the share spread / span of the evidence (see
    :func:`gwmap.mapping.sensor_model.arc_evidence`). The whole grid as one tile of
    :func:`arcs_tile`.
    """
    dropped = np.zeros(stamp.shape, np.uint8)
    arcs_tile(acc, stamp, x0, y0, res, 0, 0, np.arange(px.shape[0]), px, py, ang, rng, nech, win, dtab, dmin, amax, tau,
              l_occ, wf, block, margin, sat, spread, dropped)  # fmt: skip


@njit(cache=True, fastmath=True)
def _share(w, amax, R, spread):
    """Share of an echo's evidence each cell of its arc gets: spread / span where the
    windows ``w`` (4,) [rad] span more arc than ``spread`` [m] at range ``R`` [m], else 1."""
    share = 1.0
    if spread > 0.0:
        span = 0.0
        for piece in range(2):
            lo = max(w[2 * piece], -amax)
            hi = min(w[2 * piece + 1], amax)
            if lo <= hi:
                span += (hi - lo) * R
        if span > spread:
            share = spread / span
    return share


@njit(cache=True, fastmath=True)
def _ray_meets(px, py, ca, sa, r0, r1, x0, y0, res, gi0, gi1, gj0, gj1):
    """Whether the cells of the ray's points at radii [r0, r1] [m] from (px, py) along
    (ca, sa) can meet the tile [gi0, gi1) x [gj0, gj1): the cell index is monotone
    along the ray, so its ends bound it (one cell wider for the last bits of rounding)."""
    ia, ib = int((px + r0 * ca - x0) / res), int((px + r1 * ca - x0) / res)
    ja, jb = int((py + r0 * sa - y0) / res), int((py + r1 * sa - y0) / res)
    return min(ia, ib) - 1 < gi1 and max(ia, ib) + 1 >= gi0 and min(ja, jb) - 1 < gj1 and max(ja, jb) + 1 >= gj0


@njit(cache=True, nogil=True, fastmath=True)
def arcs_tile(acc, stamp, x0, y0, res, gi0, gj0, frames, px, py, ang, rng, nech, win, dtab, dmin, amax, tau, l_occ, wf,
              block, margin, sat, spread, dropped):  # fmt: skip
    """:func:`arcs` of the frames ``frames`` (ascending) on the tile ``acc`` (n_bins, th, tw),
    ``stamp`` and ``dropped`` (th, tw) whose cell [0, 0] is the grid's [gj0, gi0].

    (x0, y0) is the whole grid's origin and ``block``, ``sat`` the whole grid's: each
    point and cell centre is computed from grid indices as in the whole-grid walk.
    An arc piece or ray that cannot meet the tile is skipped (a cell outside the grid
    is skipped in the whole-grid walk the same way). ``dropped`` is set where an
    occluded look left a cell's evidence out.
    """
    nb, th, tw = acc.shape
    gi1, gj1 = gi0 + tw, gj0 + th
    ntab = dtab.shape[0] - 1
    step = 0.4 * res
    pad = int(tau / res) + 2  # cells: the walk's radii reach tau inside the apex
    for f in frames:
        for sd in range(2):
            phi = ang[f] + (math.pi if sd == 0 else 0.0)
            c, s = math.cos(phi), math.sin(phi)
            token = 2 * f + sd
            for e in range(nech[f, sd]):
                R = rng[f, sd, e]
                w = win[f, sd, e]
                share = _share(w, amax, R, spread)
                for piece in range(2):
                    lo = max(w[2 * piece], -amax)
                    hi = min(w[2 * piece + 1], amax)
                    if not (lo <= hi) or R <= 0.0:
                        continue
                    i0, i1, j0, j1 = _sector_box(px[f], py[f], phi + 0.5 * (lo + hi), 0.5 * (hi - lo), R + tau, x0, y0,
                                                 res, gi1 + pad, gj1 + pad)  # fmt: skip
                    if i0 - pad >= gi1 or i1 + pad <= gi0 or j0 - pad >= gj1 or j1 + pad <= gj0:
                        continue  # the piece's box misses the tile
                    na = int((hi - lo) * (R + tau) / step) + 2
                    nr = int(2 * tau / step) + 2
                    for ka in range(na):
                        a = lo + (hi - lo) * ka / (na - 1)
                        ca, sa = math.cos(phi + a), math.sin(phi + a)
                        if not _ray_meets(px[f], py[f], ca, sa, R - tau, R + tau, x0, y0, res, gi0, gi1, gj0, gj1):
                            continue
                        for kr in range(nr):
                            rr = R - tau + 2 * tau * kr / (nr - 1)
                            i = int((px[f] + rr * ca - x0) / res)
                            j = int((py[f] + rr * sa - y0) / res)
                            if i < gi0 or j < gj0 or i >= gi1 or j >= gj1 or stamp[j - gj0, i - gi0] == token:
                                continue
                            dx = x0 + (i + 0.5) * res - px[f]
                            dy = y0 + (j + 0.5) * res - py[f]
                            r = math.sqrt(dx * dx + dy * dy)
                            along = dx * c + dy * s
                            if r == 0.0 or along <= 0.0:
                                continue
                            owner = -1
                            for e2 in range(nech[f, sd]):
                                if abs(r - rng[f, sd, e2]) < tau:
                                    owner = e2
                                    break
                            if owner != e:
                                continue
                            a_s = math.atan2(-dx * s + dy * c, along)
                            if not ((w[0] <= a_s <= w[1]) or (w[2] <= a_s <= w[3])):
                                continue
                            d = dtab[int(abs(a_s) / math.pi * ntab + 0.5)]
                            if d < dmin:
                                continue
                            stamp[j - gj0, i - gi0] = token
                            if occluded(block, sat, x0, y0, res, px[f], py[f], dx, dy, r - margin):
                                dropped[j - gj0, i - gi0] = 1
                                continue
                            b = 0
                            if nb > 1:
                                normal = math.atan2(-dy, -dx) + math.pi
                                b = int(normal / (2 * math.pi) * nb + 0.5) % nb
                            acc[b, j - gj0, i - gi0] += d * l_occ * wf[f] * share


@njit(cache=True)
def occluded(block, sat, x0, y0, res, px, py, dx, dy, reach):
    """True when a blocking cell lies on the line from (px, py) along (dx, dy) within ``reach`` [m].

    The line is walked in steps of half a cell. A run of ``RUN`` steps is walked only
    where the box of the cells at its two ends (one cell wider) holds a blocking cell
    (``sat`` (ny + 1, nx + 1): the summed-area table of ``block``): every point of
    the run lies between its ends and the cell index is monotone along the line, so a
    run skipped holds none (the answer is the full walk's).
    """
    r = math.sqrt(dx * dx + dy * dy)
    if reach <= 0.0 or r == 0.0 or sat[-1, -1] == 0:
        return False
    ny, nx = block.shape
    n = int(reach / (0.5 * res)) + 1
    k = 1
    while k < n:
        ke = min(n, k + RUN)
        ta, tb = k * 0.5 * res / r, (ke - 1) * 0.5 * res / r
        ia, ib = int((px + ta * dx - x0) / res), int((px + tb * dx - x0) / res)
        ja, jb = int((py + ta * dy - y0) / res), int((py + tb * dy - y0) / res)
        lo_i, hi_i = max(0, min(ia, ib) - 1), min(nx, max(ia, ib) + 2)
        lo_j, hi_j = max(0, min(ja, jb) - 1), min(ny, max(ja, jb) + 2)
        if lo_i < hi_i and lo_j < hi_j and sat[hi_j, hi_i] - sat[lo_j, hi_i] - sat[hi_j, lo_i] + sat[lo_j, lo_i] > 0:
            for kk in range(k, ke):
                t = kk * 0.5 * res / r
                i = int((px + t * dx - x0) / res)
                j = int((py + t * dy - y0) / res)
                if 0 <= i < nx and 0 <= j < ny and block[j, i]:
                    return True
        k = ke
    return False


@njit(cache=True, nogil=True)
def combine_bins(acc, clamp, pair, keep):
    """Per-cell log-odds (ny, nx) from the orientation bins (n_bins, ny, nx), and where
    ``keep`` > 0 at least the arcs' ``pair`` (ny, nx) (:func:`arc_pairs`) where it exceeds
    ``keep``: see :func:`gwmap.mapping.sensor_model.combine`."""
    nb, ny, nx = acc.shape
    out = np.empty((ny, nx))
    for j in range(ny):
        for i in range(nx):
            top = -np.inf
            tot = 0.0
            for b in range(nb):
                v = min(max(acc[b, j, i], -clamp), clamp)
                top = max(top, v)
                tot += v
            out[j, i] = top if (top > 0 or nb == 1) else min(max(tot, -clamp), clamp)
            if keep > 0.0 and pair[j, i] > keep:
                out[j, i] = max(out[j, i], min(pair[j, i], clamp))
    return out


@njit(cache=True, nogil=True)
def arc_pairs(arcs, out):
    """Into ``out`` (ny, nx): each cell's largest positive arc evidence in two adjacent
    orientation bins (circularly), from the arcs alone (n_bins, ny, nx); one bin's own
    with a single bin."""
    nb, ny, nx = arcs.shape
    for j in range(ny):
        for i in range(nx):
            best = 0.0
            for b in range(nb):
                v = max(arcs[b, j, i], 0.0)
                if nb > 1:
                    v += max(arcs[(b + 1) % nb, j, i], 0.0)
                best = max(best, v)
            out[j, i] = best


@njit(cache=True)
def summed_area(block, sat):
    """Fill ``sat`` (ny + 1, nx + 1) of an integer dtype with the summed-area table of
    ``block`` (ny, nx): sat[j, i] = block[:j, :i].sum(), in place, without the
    temporaries of two cumulative sums (integers: the same numbers)."""
    ny, nx = block.shape
    sat[0, :] = 0
    for j in range(ny):
        sat[j + 1, 0] = 0
        run = 0
        for i in range(nx):
            run += block[j, i]
            sat[j + 1, i + 1] = sat[j, i + 1] + run
