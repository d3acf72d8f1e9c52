"""Closed-loop inspection: the crawler chooses where to look next (``gwmap explore``).

The loop (:mod:`.loop`) sees only the map built from its own scans; the world
answers through one interface, poses in, scans out (:mod:`.forward`: a forward
model on the true plate today, a real crawler later). :mod:`.safety` keeps the
footprint on cells the robot believes are plate, :mod:`.planner` scores the
safe states by expected information per metre, :mod:`.outputs` composes a run
(explored path, the scenario's fixed path as baseline, metrics and figures).
"""

from .forward import Crawler, SimulatedCrawler, acquisition_window, frames_of
from .loop import Checkpoint, ExploreResult, ExploreSettings, concat_scans, explore, sample_path
from .safety import Footprint, footprint_of

__all__ = [
    "Checkpoint",
    "Crawler",
    "ExploreResult",
    "ExploreSettings",
    "Footprint",
    "SimulatedCrawler",
    "acquisition_window",
    "concat_scans",
    "explore",
    "footprint_of",
    "frames_of",
    "sample_path",
]
