"""The strict pydantic base of every file schema (scenario, mapping settings).

Unknown keys are refused, values are frozen, NaN and infinity are refused, and
``true``/``false`` are never read as numbers.
"""

from pydantic import BaseModel, ConfigDict, field_validator

__all__ = ["Strict"]


def _has_bool(value, depth=0):
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)) and depth < 8:  # deeper is not a scenario (or a YAML alias loop)
        return any(_has_bool(v, depth + 1) for v in value)
    return False


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans_for_numbers(cls, value, info):
        # pydantic's lax mode reads true/false as 1/0: "thickness_mm: true" is a typo, not 1 mm
        if cls.model_fields[info.field_name].annotation is not bool and _has_bool(value):
            raise ValueError("must be a number, not true/false")
        return value
