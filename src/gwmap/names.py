"""The names a scenario file may choose, importable at no cost (no numba, no NumPy).

The scenario validates ``simulation.model``, ``mapping.sensor_model`` and
``mapping.ranging`` against these without importing the stages that implement them;
each stage's own registry (``simulate.registry.get_model``,
``mapping.sensor_model.SENSOR_MODELS``, ``ranging.RANGERS``) is checked against the
names here by the tests, so the two cannot drift apart.
"""

__all__ = ["MODELS", "SENSOR_MODEL_NAMES", "RANGING_METHODS", "FREE_SPACE_RULES"]

#: forward model name -> "module:Class" (imported lazily by ``simulate.registry.get_model``)
MODELS = {
    "fdtd": "gwmap.simulate.fdtd_model:FdtdModel",
    "ray": "gwmap.simulate.rays:RayModel",
}

#: inverse sensor models of ``mapping.sensor_model``
SENSOR_MODEL_NAMES = ("paper", "tangent", "delay")

#: ranging methods of ``ranging``
RANGING_METHODS = ("envelope", "dispersion")

#: which cells the map may call free (``mapping.free_space``; gwmap.mapping.sight)
FREE_SPACE_RULES = ("sight", "beam")
