"""Regular 2-D grids and the log-odds occupancy map on them.

Grids are indexed ``[iy, ix]``; cell ``[0, 0]`` has its lower-left corner at
``origin``; x to the right, y up (DESIGN.md section 2).
"""

from dataclasses import dataclass

import numpy as np

from ..errors import GwmapError
from ..geometry import GridSpec

__all__ = ["GridSpec", "OccupancyMap", "logit", "expit", "FREE_P"]

#: probability below which a cell counts as free: nav2's default free_thresh, by which
#: ``map.pgm`` is classified and ``free_precision`` / ``free_recall`` are measured
FREE_P = 0.25


def logit(p):
    """log(p / (1 - p))."""
    p = np.asarray(p, dtype=float)
    return np.log(p / (1.0 - p))


def expit(x):
    """1 / (1 + exp(-x)), the inverse of :func:`logit`."""
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=float)))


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
