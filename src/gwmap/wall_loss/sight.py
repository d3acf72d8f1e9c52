"""Wall loss lies on the plate: a region's cells behind a mapped edge are not.

An SH wave does not cross a free edge (it reflects fully there), so whatever
reflected an echo the robot heard lies on the robot's side of every edge
between them. A region filled from its boundary (a closed contour's interior,
an open one's hull grown away from the poses that saw it,
:func:`gwmap.wall_loss.layer.fill_regions`) can reach past the plate's edge:
its hull spans a bent arc, or its growth runs through the edge behind it. Such
cells are not plate, and a region whose face itself lies behind an edge (a
multiple's arc placed beyond the wall it bounced off) is no region.

:func:`visible_cells` keeps a region's cell where the straight line from at
least one pose that heard the region reaches it without crossing an occupied
cell of the edge map. The region's own face does not count as an edge: the
edge map's occupied cells within ``lambda / 2`` of the region's face (the
distance :func:`~gwmap.wall_loss.layer.fill_regions` joins a face's fragments
over) are the face itself, seen by echoes the classifier called edges, and its
interior lies behind it.
"""

import math

from numba import njit
import numpy as np
from scipy import ndimage

__all__ = ["visible_cells", "blocking_walls"]


def blocking_walls(walls, face, wavelength, resolution):
    """(ny, nx) bool: the edge map's occupied cells ``walls`` less those within
    lambda / 2 [m] of the region's ``face`` cells (its own face).

    The dilation runs on the face's bounding box grown by lambda / 2 only, so its
    cost does not grow with the map.
    """
    out = np.asarray(walls, bool).copy()
    face = np.asarray(face, bool)
    if not face.any():
        return out
    r = max(1, int(math.ceil(0.5 * wavelength / resolution)))
    (y0, y1), (x0, x1) = ((max(0, int(a.min()) - r), int(a.max()) + r + 1) for a in np.nonzero(face))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    near = ndimage.binary_dilation(face[y0:y1, x0:x1], structure=xx**2 + yy**2 <= r * r)
    out[y0:y1, x0:x1] &= ~near
    return out


def visible_cells(cells, poses, block, grid):
    """Which cells a straight line from some pose reaches without crossing a blocking cell.

    Parameters
    ----------
    cells : (m, 2) ndarray of int  [iy, ix] of the cells to test
    poses : (p, 2) ndarray of float  EMAT centres [m] that heard the region (non-finite
        ones are ignored; poses in one grid cell are one)
    block : (ny, nx) ndarray of bool  cells a wave does not cross
    grid : GridSpec

    Returns
    -------
    (m,) ndarray of bool
    """
    cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 2)
    poses = np.asarray(poses, dtype=float).reshape(-1, 2)
    poses = poses[np.all(np.isfinite(poses), axis=1)]
    # one pose per grid cell: poses closer than a cell see the same cells
    key = np.floor((poses - np.asarray(grid.origin, float)) / grid.resolution).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    poses = np.ascontiguousarray(poses[np.sort(first)])
    return _visible(np.ascontiguousarray(block, dtype=np.uint8), float(grid.origin[0]), float(grid.origin[1]),
                    float(grid.resolution), cells, poses)  # fmt: skip


@njit(cache=True)
def _visible(block, x0, y0, res, cells, poses):
    """Each line walked in half-cell steps from the cell's centre towards the pose (a
    hidden cell meets its wall near it, so most lines stop early). A step into a
    diagonal neighbour crosses the corner between two side cells: it is blocked if
    either is, so a wall of diagonally touching cells (8-connected) is no gap. The
    cell itself and its eight neighbours do not block (a region may touch an edge),
    nor do the pose's (the robot stands on the plate)."""
    ny, nx = block.shape
    out = np.zeros(cells.shape[0], np.bool_)
    step = 0.5 * res
    for c in range(cells.shape[0]):
        iy, ix = cells[c, 0], cells[c, 1]
        cx, cy = x0 + (ix + 0.5) * res, y0 + (iy + 0.5) * res
        for p in range(poses.shape[0]):
            dx, dy = poses[p, 0] - cx, poses[p, 1] - cy
            length = math.hypot(dx, dy)
            n = int(length / step)
            clear = True
            px, py = ix, iy
            qx = int(math.floor((poses[p, 0] - x0) / res))
            qy = int(math.floor((poses[p, 1] - y0) / res))
            for k in range(1, n + 1):
                t = k * step / length
                jx = int(math.floor((cx + t * dx - x0) / res))
                jy = int(math.floor((cy + t * dy - y0) / res))
                if jx == px and jy == py:
                    continue
                near = (abs(jx - ix) <= 1 and abs(jy - iy) <= 1) or (abs(jx - qx) <= 1 and abs(jy - qy) <= 1)
                if not near:
                    if _wall(block, jx, jy, ny, nx) or (
                        jx != px and jy != py and (_wall(block, jx, py, ny, nx) or _wall(block, px, jy, ny, nx))
                    ):
                        clear = False
                        break
                px, py = jx, jy
            if clear:
                out[c] = True
                break
    return out


@njit(cache=True, inline="always")
def _wall(block, jx, jy, ny, nx):
    return 0 <= jx < nx and 0 <= jy < ny and block[jy, jx] != 0
