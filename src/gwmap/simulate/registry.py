"""Forward-model registry: ``simulation.model`` name -> model class.

The names live in :mod:`gwmap.names` (no numba); models are imported lazily here.
"""

from importlib import import_module

from ..errors import ScenarioError
from ..names import MODELS

__all__ = ["MODELS", "get_model"]


def get_model(name):
    """The model class registered as ``name``."""
    if name not in MODELS:
        raise ScenarioError(f"simulation.model={name!r} is not one of {sorted(MODELS)}")
    module, cls = MODELS[name].split(":")
    return getattr(import_module(module), cls)
