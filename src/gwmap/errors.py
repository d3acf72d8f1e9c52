"""Exceptions raised by gwmap.

Every error a user can cause is a :class:`GwmapError`; its message names the
offending field and how to fix it, so the CLI can print it as one line.
"""

__all__ = ["GwmapError", "ScenarioError", "PhysicsError", "ScanFileError", "SimulationError", "ImportDataError",
           "GwmapWarning"]


class GwmapError(Exception):
    """Base class of every error caused by user input or data."""


class ScenarioError(GwmapError):
    """A scenario file or value is invalid."""


class PhysicsError(GwmapError):
    """A physical request cannot be met (e.g. a mode below its cutoff)."""


class ScanFileError(GwmapError):
    """A scans.h5 file is missing, truncated or has the wrong layout."""


class SimulationError(GwmapError):
    """A simulation cannot run or became unstable."""


class ImportDataError(GwmapError):
    """A measured-data file (A-scans, pose log, probe file) cannot be read as documented."""


class GwmapWarning(UserWarning):
    """A result computed, but not quite as asked (e.g. a capped time window); the CLI prints it as one line."""
