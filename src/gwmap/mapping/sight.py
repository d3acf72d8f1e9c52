"""Where the map may call a cell free: along the sight lines of the echoes it mapped.

The free-space evidence of :func:`gwmap.mapping.kernels.free_space` is kept per
orientation bin (Konolige 1997): a cell free in bin b holds no reflector facing
the EMAT from that direction. That is what the edge layer needs, but it is not
evidence that the plate is there. A beam that meets an edge obliquely returns
nothing, so a side's beam core up to its first echo, or up to the detectable
range on a side without one, reaches past the plate's edges; summed over the
bins, those cells came out free. On the 30 plates of the suite's tune split
(ray model, 10 mm step, 3 directions) 79 % (median) of the cells the map called
free (p < 0.25, nav2's free_thresh) lay outside the plate: a robot loading the
map would plan off the edge.

A wave is known to have travelled through a cell only on its way to a reflector
that sent an echo back: the sight line from the EMAT centre along the bearing
the echo was mapped at (the centre of each of its bearing windows), up to its
range less the occlusion margin (the wall's own cells and its arc's width lie
beyond); a window the delay cut into two halves that touch at the axis is one
window, with one line. :func:`sight_mask` marks those lines, a cell either side wide, and stops
each one at the first cell the map calls occupied (a line that meets a mapped
wall first was a multiple's, or a misplaced bearing). :func:`unseen_to_unknown`
then sets every cell that is free but off all sight lines to unknown (log-odds 0),
leaving the occupied cells, and so every edge measure, as they were.
"""

import math

from numba import njit
import numpy as np

__all__ = ["sight_mask", "unseen_to_unknown"]


def sight_mask(grid, positions, angles, rng, count, win, occupied, stop, half=None):
    """(ny, nx) uint8: 1 on the sight lines of the packed echoes.

    A frame's line is as wide as the path it stands for (``half`` each side, at
    least a cell), so the lines of consecutive frames of one direction tile the
    strip they swept towards a wall instead of leaving a gap between each two.

    Parameters
    ----------
    grid : GridSpec
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis angle per frame [rad]
    rng : (n, 2, m) ndarray of float  packed echo ranges [m]; count : (n, 2) ndarray of int
    win : (n, 2, m, 4) ndarray of float  their bearing windows (lo1, hi1, lo2, hi2) [rad];
        an empty (lo > hi) or NaN window has no sight line
    occupied : (ny, nx) ndarray of bool  cells that end a sight line
    stop : float  [m] each line ends this much short of its echo's range
    half : (n,) ndarray of float, float or None  [m] half-width of each frame's lines
        (at least one cell; default: one cell)

    Returns
    -------
    (ny, nx) ndarray of uint8
    """
    positions = np.asarray(positions, dtype=float)
    out = np.zeros(grid.shape, np.uint8)
    res = grid.resolution
    h = np.maximum(np.broadcast_to(res if half is None else np.asarray(half, dtype=float), (len(positions),)), res)
    _sight(out, np.ascontiguousarray(occupied, dtype=np.uint8), grid.origin[0], grid.origin[1], res,
           positions[:, 0].copy(), positions[:, 1].copy(), np.asarray(angles, dtype=float),
           np.ascontiguousarray(rng, dtype=float), np.ascontiguousarray(count, dtype=np.int64),
           np.ascontiguousarray(win, dtype=float), float(stop), np.ceil(h / res - 1e-9).astype(np.int64))  # fmt: skip
    return out


@njit(cache=True)
def _sight(out, occ, x0, y0, res, px, py, ang, rng, nech, win, stop, n_off):
    """The loop of :func:`sight_mask`: lines at lateral offsets of one cell (any cell
    between two of them is at least a cell wide across them, so one of them crosses
    it), each walked in half-cell steps from the EMAT until the first occupied cell."""
    ny, nx = out.shape
    step = 0.5 * res
    for f in range(px.shape[0]):
        for sd in range(2):
            phi = ang[f] + (math.pi if sd == 0 else 0.0)
            for e in range(nech[f, sd]):
                length = rng[f, sd, e] - stop
                if not length > 0.0:
                    continue
                w0, w1, w2, w3 = win[f, sd, e, 0], win[f, sd, e, 1], win[f, sd, e, 2], win[f, sd, e, 3]
                joined = w0 <= w1 and w2 <= w3 and w2 <= w1  # one window across the axis, cut in two halves
                for piece in range(1 if joined else 2):
                    lo, hi = (w0, w3) if joined else (win[f, sd, e, 2 * piece], win[f, sd, e, 2 * piece + 1])
                    if not lo <= hi:  # empty or NaN: no arc, so no sight line
                        continue
                    a = phi + 0.5 * (lo + hi)
                    ca, sa = math.cos(a), math.sin(a)
                    for o in range(-n_off[f], n_off[f] + 1):
                        ox, oy = px[f] - o * res * sa, py[f] + o * res * ca
                        for k in range(int(length / step) + 1):
                            i = int(math.floor((ox + k * step * ca - x0) / res))
                            j = int(math.floor((oy + k * step * sa - y0) / res))
                            if i < 0 or j < 0 or i >= nx or j >= ny or occ[j, i]:
                                break
                            out[j, i] = 1


@njit(cache=True)
def unseen_to_unknown(log_odds, seen):
    """In place: a cell with negative log-odds (free) off every sight line
    (``seen`` (ny, nx) 0) becomes unknown (0); the others are kept."""
    ny, nx = log_odds.shape
    for j in range(ny):
        for i in range(nx):
            if log_odds[j, i] < 0.0 and seen[j, i] == 0:
                log_odds[j, i] = 0.0
