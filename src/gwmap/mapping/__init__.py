"""Occupancy-grid mapping from ranged echoes."""

from .grid import GridSpec, OccupancyMap

__all__ = ["GridSpec", "OccupancyMap"]
