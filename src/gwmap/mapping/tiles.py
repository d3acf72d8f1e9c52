"""Tiled mapping: the compiled loops of :mod:`gwmap.mapping.kernels` run tile by tile.

The map is cut into square tiles of ``tile`` cells a side. Each tile sums the
evidence of the frames whose reach (:func:`frame_reach`) meets it, in their
acquisition order, into small per-tile accumulators; only the combined log-odds
(float64, 8 B per cell) is kept for the whole map, with the occlusion passes'
``block`` (uint8, 1 B) and its summed-area table (int32 while the map has fewer
than 2**31 cells, 4 B). The kernels take the whole grid's origin and the tile's
integer offsets, so each cell's centre, each arc point and each occlusion walk is
the same arithmetic as on the whole grid, and the map is the untiled one bit for bit.

Frames are listed per tile from their bounding boxes (:func:`tile_frames`), so the
work per scan is the cells within its range and does not grow with the map.

Tiles are independent: each writes only its own cells of the map, and within a tile
the frames are summed in acquisition order, so tiles summed on ``threads`` threads at
once (the kernels release the GIL) give the same bits as one after the other.
"""

from concurrent.futures import ThreadPoolExecutor
from functools import partial
import os
from typing import NamedTuple

import numpy as np

from .kernels import arc_pairs, arcs_tile, combine_bins, free_boxes, free_space_tile, summed_area

__all__ = ["DEFAULT_TILE", "Looks", "confirmed_arcs", "frame_reach", "tile_frames", "tiled_log_odds"]

#: cells a side of a tile. On the 10,000-frame ``paper`` survey of
#: benchmarks/bench_map_scale.py (605 x 605 cells, every frame reaching most of the
#: map) build_map took 1.72 / 1.40 / 1.28 / 1.03 / 1.37 / 1.33 CPU s with tiles of
#: 64 / 128 / 192 / 256 / 384 / 512 (untiled: 1.11; best of 3, a loaded 2-core
#: machine): small tiles pay every frame's sector box and arc walk once per tile,
#: large ones gain nothing more and hold more: the per-tile accumulators are
#: 2 x 48 bins x 8 B = 768 B per tile cell, 50 MB at 256 (those timings were at 24 bins).
DEFAULT_TILE = 256
#: cells added to each side of a frame's box before it is binned into tiles: the
#: kernels' own boxes reach 1-2 cells past the beam's radius (and rounding)
BOX_PAD = 4
#: cells a side of the sub-blocks whose free evidence an occlusion pass recomputes
SUB = 32


class Looks(NamedTuple):
    """What the kernels read of every frame, with the model's constants.

    px, py : (n,) ndarray of float  EMAT centre [m]; ang : (n,) wave-axis angle [rad]
    rng : (n, 2, m) packed echo ranges [m]; count : (n, 2) echoes per side;
    win : (n, 2, m, 4) bearing windows [rad]; table : D(|a|) table; wf : (n,) look weights.
    free : the scalar arguments of :func:`~gwmap.mapping.kernels.free_space` after ``rng``
    (r_empty, dtab, dmin, amax, tau, l_free, free_empty, wf); arc : those of
    :func:`~gwmap.mapping.kernels.arcs` after ``win`` up to ``wf`` (dtab, dmin, amax, tau,
    l_occ, wf); margin [m], spread [m] (0: none), bins, clamp as the untiled mapper's.
    """

    px: np.ndarray
    py: np.ndarray
    ang: np.ndarray
    rng: np.ndarray
    count: np.ndarray
    win: np.ndarray
    free: tuple
    arc: tuple
    margin: float
    spread: float
    bins: int
    clamp: float
    keep: float = 0.0


def frame_reach(rng, count, tau, r_empty, free_when_empty):
    """(n,) radius [m] around each EMAT that holds every cell its looks touch.

    Parameters
    ----------
    rng : (n, 2, m) ndarray of float  packed echo ranges [m]
    count : (n, 2) ndarray of int  echoes per side
    tau : float  arc half-width [m]
    r_empty : float  free-space range of a side without echoes [m]
    free_when_empty : bool

    Returns
    -------
    (n,) ndarray of float  [m]; inf where a range is not finite (the frame then meets every tile)
    """
    used = np.arange(rng.shape[2])[None, None, :] < count[:, :, None]
    far = np.where(used, rng, -np.inf).max(axis=2) + tau
    empty = r_empty if free_when_empty else 0.0
    far = np.where(count > 0, far, empty).max(axis=1)
    bad = ~np.isfinite(far) | np.any(used & ~np.isfinite(rng), axis=(1, 2))
    return np.where(bad, np.inf, np.maximum(far, 0.0))


def tile_frames(grid, tile, px, py, reach):
    """Frames whose reach meets each tile, in acquisition order (a spatial index).

    Parameters
    ----------
    grid : GridSpec
    tile : int  cells a side
    px, py : (n,) ndarray of float  EMAT centre [m]
    reach : (n,) ndarray of float  [m] (:func:`frame_reach`)

    Returns
    -------
    starts : (n_ty * n_tx + 1,) ndarray of int  tile t (row-major) holds order[starts[t]:starts[t + 1]]
    order : (k,) ndarray of int  frame indices, ascending within a tile
    """
    ny, nx = grid.shape
    nty, ntx = -(-ny // tile), -(-nx // tile)
    (x0, y0), res = grid.origin, grid.resolution
    big = np.where(np.isfinite(reach), reach, 2.0 * (nx + ny) * res)  # inf: the whole grid
    lo_i = np.maximum(_tile_index((px - big - x0) / res - BOX_PAD, tile, ntx), 0)
    hi_i = np.minimum(_tile_index((px + big - x0) / res + BOX_PAD, tile, ntx), ntx - 1)
    lo_j = np.maximum(_tile_index((py - big - y0) / res - BOX_PAD, tile, nty), 0)
    hi_j = np.minimum(_tile_index((py + big - y0) / res + BOX_PAD, tile, nty), nty - 1)
    wi = np.maximum(hi_i - lo_i + 1, 0)
    wj = np.maximum(hi_j - lo_j + 1, 0)
    per = wi * wj
    frame = np.repeat(np.arange(len(px)), per)
    k = np.arange(len(frame)) - np.repeat(np.cumsum(per) - per, per)  # pair's index within its frame
    ti = lo_i[frame] + k % np.maximum(wi[frame], 1)
    tj = lo_j[frame] + k // np.maximum(wi[frame], 1)
    tid = tj * ntx + ti
    order = frame[np.argsort(tid, kind="stable")]  # stable: frames stay ascending within a tile
    starts = np.zeros(nty * ntx + 1, np.int64)
    starts[1:] = np.cumsum(np.bincount(tid, minlength=nty * ntx))
    return starts, order.astype(np.int64)


def _tile_index(cell, tile, n_tiles):
    """Tile of a (fractional) cell coordinate, within [-1, n_tiles] (-1, n_tiles: off the grid)."""
    t = np.floor(np.clip(cell, -tile, n_tiles * tile) / tile).astype(np.int64)
    return np.clip(t, -1, n_tiles)


def _free(looks, grid, i0, j0, ni, nj, frames, boxes):
    """(bins, nj, ni) free evidence of the frames on the block at grid cell (j0, i0).

    Only the frames with a side whose sector box (``boxes`` (n, 2, 4), :func:`free_boxes`)
    meets the block are passed: the others add nothing to it, and the occlusion pass's
    small blocks would otherwise pay each listed frame's box again."""
    b = boxes[frames]
    meets = (b[..., 0] < i0 + ni) & (b[..., 1] > i0) & (b[..., 2] < j0 + nj) & (b[..., 3] > j0)
    frames = frames[meets.any(axis=1)]  # a mask keeps the acquisition order
    acc = np.zeros((looks.bins, nj, ni))
    (x0, y0), res = grid.origin, grid.resolution
    free_space_tile(acc, x0, y0, res, i0, j0, frames, looks.px, looks.py, looks.ang, looks.rng, looks.count, *looks.free)
    return acc


def _arcs(looks, grid, i0, j0, ni, nj, frames, block, sat):
    """(bins, nj, ni) arc evidence of the frames on the block, and where occlusion dropped some."""
    acc = np.zeros((looks.bins, nj, ni))
    stamp = np.full((nj, ni), -1, np.int64)
    dropped = np.zeros((nj, ni), np.uint8)
    (x0, y0), res = grid.origin, grid.resolution
    arcs_tile(acc, stamp, x0, y0, res, i0, j0, frames, looks.px, looks.py, looks.ang, looks.rng, looks.count, looks.win,
              *looks.arc, block, looks.margin, sat, looks.spread, dropped)  # fmt: skip
    return acc, dropped


def tiled_log_odds(grid, looks, reach, passes, threshold, tile=DEFAULT_TILE, threads=None):
    """Combined log-odds (ny, nx) of every look, tile by tile, with ``passes`` occlusion passes.

    A tile's first pass sums its free and arc evidence per orientation bin and combines
    them. An occlusion pass needs the previous pass's whole-map ``block`` (combined >
    ``threshold``) and its summed-area table; it walks the tile's arcs again and, where
    no look was occluded at a cell, the cell's arcs (and so its log-odds) are those of
    the first pass. The free evidence is recomputed, not stored (48 bins x 8 B per
    cell would be the memory the tiles save), and only on the sub-blocks (``SUB``
    cells) that hold a cell with a dropped look (on the 10,000-frame ``paper`` survey
    0.23 CPU s, against 0.59 s for the first pass's free evidence of the whole map).
    After a second occlusion pass a cell's first value is gone, so later passes
    recompute the whole tile.

    Parameters
    ----------
    grid : GridSpec
    looks : Looks
    reach : (n,) ndarray of float  [m] (:func:`frame_reach`)
    passes : int  occlusion passes (0: none)
    threshold : float  log-odds above which a cell blocks
    tile : int  cells a side
    threads : int or None  tiles summed at once (None: one per core); the map does not
        depend on it

    Returns
    -------
    (ny, nx) ndarray of float
    """
    ny, nx = grid.shape
    starts, order = tile_frames(grid, tile, looks.px, looks.py, reach)
    (x0, y0), res = grid.origin, grid.resolution
    r_empty, amax, tau, free_empty = looks.free[0], looks.free[3], looks.free[4], looks.free[6]
    boxes = free_boxes(x0, y0, res, nx, ny, looks.px, looks.py, looks.ang, looks.rng, looks.count, r_empty, amax, tau,
                       free_empty)  # fmt: skip
    out = np.zeros((ny, nx))  # a tile no frame reaches combines to +0.0: it is skipped
    none_blk, none_sat = np.zeros((1, 1), np.uint8), np.zeros((2, 2), np.int64)  # sat[-1, -1] == 0: nothing occludes
    blocks = [(j0, i0, min(tile, ny - j0), min(tile, nx - i0)) for j0 in range(0, ny, tile) for i0 in range(0, nx, tile)]
    live = [(t, b) for t, b in enumerate(blocks) if starts[t + 1] > starts[t]]  # a tile no frame reaches stays +0.0
    n_threads = max(1, min(int(threads or os.cpu_count() or 1), len(live)))

    def first(item):
        t, (j0, i0, nj, ni) = item
        frames = order[starts[t]:starts[t + 1]]
        acc, _ = _arcs(looks, grid, i0, j0, ni, nj, frames, none_blk, none_sat)
        pair = confirmed_arcs(acc, looks.keep)
        acc += _free(looks, grid, i0, j0, ni, nj, frames, boxes)
        out[j0:j0 + nj, i0:i0 + ni] = combine_bins(acc, looks.clamp, pair, looks.keep)

    with ThreadPoolExecutor(n_threads) as pool:
        list(pool.map(first, live))
        if passes <= 0:
            return out
        block = np.zeros((ny, nx), np.bool_)  # a tile no frame reaches never blocks
        sat = np.empty((ny + 1, nx + 1), np.int32 if ny * nx < 2**31 else np.int64)
        for p in range(passes):
            for _, (j0, i0, nj, ni) in live:
                np.greater(out[j0:j0 + nj, i0:i0 + ni], threshold, out=block[j0:j0 + nj, i0:i0 + ni])
            blk = block.view(np.uint8)
            summed_area(blk, sat)
            list(pool.map(partial(_occlusion_tile, looks, grid, order, starts, boxes, blk, sat, p == 0, out), live))
    return out


def _occlusion_tile(looks, grid, order, starts, boxes, blk, sat, first_pass, out, item):
    """One tile of an occlusion pass of :func:`tiled_log_odds`, into its cells of ``out``."""
    t, (j0, i0, nj, ni) = item
    frames = order[starts[t]:starts[t + 1]]
    arc, dropped = _arcs(looks, grid, i0, j0, ni, nj, frames, blk, sat)
    subs = _dropped_blocks(dropped, SUB) if first_pass else [(0, 0, nj, ni)]
    for sj, si, mj, mi in subs:
        acc = _free(looks, grid, i0 + si, j0 + sj, mi, mj, frames, boxes)
        part = arc[:, sj:sj + mj, si:si + mi]
        pair = confirmed_arcs(part, looks.keep)
        np.add(part, acc, out=acc)
        out[j0 + sj:j0 + sj + mj, i0 + si:i0 + si + mi] = combine_bins(acc, looks.clamp, pair, looks.keep)


def confirmed_arcs(arcs, keep):
    """(ny, nx) each cell's largest positive arc evidence in two adjacent orientation bins
    (:func:`~gwmap.mapping.kernels.arc_pairs`) of the arcs alone (n_bins, ny, nx); zeros
    where ``keep`` <= 0 (``p_confirmed`` off: nothing reads them)."""
    pair = np.zeros(arcs.shape[1:])
    if keep > 0.0:
        arc_pairs(np.ascontiguousarray(arcs, dtype=float), pair)
    return pair


def _dropped_blocks(dropped, sub):
    """(j, i, nj, ni) of the sub-blocks of ``dropped`` (nj, ni) holding a set cell, each cut
    to the box of its set cells."""
    nj, ni = dropped.shape
    out = []
    for j in range(0, nj, sub):
        for i in range(0, ni, sub):
            part = dropped[j:j + sub, i:i + sub]
            rows = np.flatnonzero(part.any(axis=1))
            if rows.size:
                cols = np.flatnonzero(part.any(axis=0))
                out.append((j + rows[0], i + cols[0], rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1))
    return out
