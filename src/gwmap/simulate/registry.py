"""Forward-model registry: ``simulation.model`` name -> model class.

Models are imported lazily so that validating a scenario does not load numba.
"""

from importlib import import_module

__all__ = ["MODELS", "get_model"]

#: name -> "module:Class" of every forward model a scenario may name
MODELS = {
    "fdtd": "gwmap.simulate.fdtd_model:FdtdModel",
    "ray": "gwmap.simulate.rays:RayModel",
}


def get_model(name):
    """The model class registered as ``name``."""
    from ..errors import ScenarioError

    if name not in MODELS:
        raise ScenarioError(f"simulation.model={name!r} is not one of {sorted(MODELS)}")
    module, cls = MODELS[name].split(":")
    return getattr(import_module(module), cls)
