"""Wall loss lies on the plate: a region's cells behind a mapped edge are not.

An SH wave does not cross a free edge (it reflects fully there), so whatever
reflected an echo the robot heard lies on the robot's side of every edge
between them. A region filled from its boundary (a closed contour's interior,
an open one's hull grown away from the poses that saw it,
:func:`gwmap.wall_loss.layer.fill_regions`) can reach past the plate's edge:
its hull spans a bent arc, or its growth runs through the edge behind it. Such
cells are not plate, and a region whose boundary itself lies behind an edge
(a multiple's arc placed beyond the wall it bounced off) is no region.

:func:`visible_cells` keeps a region's cell where the straight line from at
least one pose that heard the region reaches it without crossing an occupied
cell of the edge map. The region's own face does not count as an edge: the
edge map's occupied cells within ``lambda / 2`` of the region's boundary (the
distance :func:`~gwmap.wall_loss.layer.fill_regions` joins a face's fragments
over) are the face itself, seen by echoes the classifier called edges, and its
interior lies behind it.
"""

import math

from numba import njit
import numpy as np
from scipy import ndimage

__all__ = ["visible_cells", "blocking_walls"]


def blocking_walls(walls, boundary, wavelength, resolution):
    """(ny, nx) bool: the edge map's occupied cells ``walls`` less those within
    lambda / 2 [m] of the region's ``boundary`` cells (its own face)."""
    r = max(1, int(math.ceil(0.5 * wavelength / resolution)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    near = ndimage.binary_dilation(boundary, structure=xx**2 + yy**2 <= r * r)
    return np.asarray(walls, bool) & ~near


def visible_cells(cells, poses, block, grid):
    """Which cells a straight line from some pose reaches without crossing a blocking cell.

    Parameters
    ----------
    cells : (m, 2) ndarray of int  [iy, ix] of the cells to test
    poses : (p, 2) ndarray of float  EMAT centres [m] that heard the region
    block : (ny, nx) ndarray of bool  cells a wave does not cross
    grid : GridSpec

    Returns
    -------
    (m,) ndarray of bool
    """
    cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 2)
    poses = np.ascontiguousarray(poses, dtype=float).reshape(-1, 2)
    return _visible(np.ascontiguousarray(block, dtype=np.uint8), float(grid.origin[0]), float(grid.origin[1]),
                    float(grid.resolution), cells, poses)  # fmt: skip


@njit(cache=True)
def _visible(block, x0, y0, res, cells, poses):
    """Each line walked in half-cell steps from the pose to the cell's centre; the
    cell itself and its neighbours do not block (a region may touch an edge)."""
    ny, nx = block.shape
    out = np.zeros(cells.shape[0], np.bool_)
    step = 0.5 * res
    for c in range(cells.shape[0]):
        iy, ix = cells[c, 0], cells[c, 1]
        cx, cy = x0 + (ix + 0.5) * res, y0 + (iy + 0.5) * res
        for p in range(poses.shape[0]):
            dx, dy = cx - poses[p, 0], cy - poses[p, 1]
            length = math.hypot(dx, dy)
            n = int(length / step)
            clear = True
            for k in range(n):
                t = k * step / length
                jx = int(math.floor((poses[p, 0] + t * dx - x0) / res))
                jy = int(math.floor((poses[p, 1] + t * dy - y0) / res))
                if abs(jx - ix) <= 1 and abs(jy - iy) <= 1:
                    break
                if 0 <= jx < nx and 0 <= jy < ny and block[jy, jx]:
                    clear = False
                    break
            if clear:
                out[c] = True
                break
    return out
