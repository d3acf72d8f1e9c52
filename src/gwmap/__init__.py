"""gwmap: guided-wave (SH) robotic mapping for non-destructive evaluation."""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("gwmap")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

from .errors import GwmapError, PhysicsError, ScanFileError, ScenarioError, SimulationError

__all__ = ["__version__", "GwmapError", "PhysicsError", "ScanFileError", "ScenarioError", "SimulationError"]
