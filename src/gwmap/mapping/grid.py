"""Regular 2-D grids and the log-odds occupancy map on them.

Grids are indexed ``[iy, ix]``; cell ``[0, 0]`` has its lower-left corner at
``origin``; x to the right, y up (DESIGN.md section 2).
"""

from dataclasses import dataclass
import math

import numpy as np

from ..errors import GwmapError

__all__ = ["GridSpec", "OccupancyMap", "logit", "expit"]


def logit(p):
    """log(p / (1 - p))."""
    p = np.asarray(p, dtype=float)
    return np.log(p / (1.0 - p))


def expit(x):
    """1 / (1 + exp(-x)), the inverse of :func:`logit`."""
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=float)))


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a regular grid.

    Parameters
    ----------
    origin : (float, float)
        Lower-left corner (x0, y0) of cell [0, 0] [m].
    resolution : float
        Cell size [m].
    shape : (int, int)
        (ny, nx).
    """

    origin: tuple
    resolution: float
    shape: tuple

    def __post_init__(self):
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise GwmapError(f"grid resolution={self.resolution!r} must be positive")
        ny, nx = self.shape
        if ny < 1 or nx < 1:
            raise GwmapError(f"grid shape={self.shape!r} must have at least one cell")
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "shape", (int(ny), int(nx)))

    @classmethod
    def covering(cls, xmin, ymin, xmax, ymax, resolution, margin=0.0):
        """Smallest grid of the given resolution covering a box [m], grown by ``margin``."""
        x0, y0 = xmin - margin, ymin - margin
        nx = max(1, int(math.ceil((xmax + margin - x0) / resolution - 1e-9)))
        ny = max(1, int(math.ceil((ymax + margin - y0) / resolution - 1e-9)))
        return cls((x0, y0), resolution, (ny, nx))

    @property
    def extent(self):
        """(xmin, xmax, ymin, ymax) [m], as matplotlib's ``imshow(extent=...)`` wants."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.resolution, y0, y0 + ny * self.resolution)

    def x_centres(self):
        """(nx,) cell-centre x [m]."""
        return self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution

    def y_centres(self):
        """(ny,) cell-centre y [m]."""
        return self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution

    def cell_centres(self):
        """(ny, nx, 2) cell-centre coordinates [m]."""
        xx, yy = np.meshgrid(self.x_centres(), self.y_centres())
        return np.stack([xx, yy], axis=-1)

    def index_of(self, points):
        """Integer cell index ``(iy, ix)`` of points [m], shape (..., 2) -> two (...,) arrays.

        Points outside the grid get indices outside [0, n).
        """
        p = np.asarray(points, dtype=float)
        ix = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return iy, ix


@dataclass(frozen=True)
class OccupancyMap:
    """Log-odds occupancy grid.

    Parameters
    ----------
    log_odds : (ny, nx) ndarray of float
        l(m_i); 0 is the unknown prior p = 0.5.
    grid : GridSpec
    """

    log_odds: np.ndarray
    grid: GridSpec

    def __post_init__(self):
        if self.log_odds.shape != self.grid.shape:
            raise GwmapError(f"log_odds shape {self.log_odds.shape} does not match grid {self.grid.shape}")

    @property
    def probability(self):
        """(ny, nx) occupancy probability p(m_i)."""
        return expit(self.log_odds)
