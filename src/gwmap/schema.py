"""The strict pydantic base of every file schema (scenario, probe file, mapping settings),
and the reading of such a file into one-line errors.

Unknown keys are refused, values are frozen, NaN and infinity are refused, and
``true``/``false`` are never read as numbers.
"""

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator
import yaml

from .errors import GwmapError, ScenarioError

__all__ = ["Strict", "yaml_document", "validate_and_build", "pydantic_message"]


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


_TYPE_TAGS = {"float", "int", "str", "bool", "list", "dict", "tuple", "none", "list[float]"}


def _fmt_loc(loc) -> str:
    out = ""
    for part in loc:
        # pydantic names the union member it tried (e.g. "literal['auto']"); users want the key
        if isinstance(part, str) and ("[" in part or part in _TYPE_TAGS or part.startswith("function-")):
            continue
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def pydantic_message(err: ValidationError, where: str) -> str:
    e = err.errors()[0]
    loc = _fmt_loc(e["loc"]) or "scenario"
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key; remove it or check its spelling against the README's scenario format"
    elif e["type"] == "missing":
        msg = "is required"
    val = e.get("input")
    shown = "" if e["type"] in ("missing", "extra_forbidden") or isinstance(val, (dict, list)) else f" (got {val!r})"
    return f"{where}{loc}: {msg}{shown}"


def yaml_document(text: str, where: str = ""):
    """``text`` parsed as YAML, or one ScenarioError line (with the line and column of a syntax error)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(f"{where}not valid YAML{at}: {problem}") from None
    except Exception as exc:  # e.g. recursion on pathological input
        raise ScenarioError(f"{where}could not be read as YAML ({type(exc).__name__})") from None


def validate_and_build(schema, data: dict, build, text: str, where: str):
    """``build(schema.model_validate(data), text, where)``, every failure one ScenarioError line
    prefixed with ``where`` (a scenario, a probe file)."""
    try:
        raw = schema.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(pydantic_message(exc, where)) from None
    except RecursionError:
        raise ScenarioError(f"{where}a value refers to itself (a recursive YAML alias); write the values out") from None
    try:
        return build(raw, text, where)
    except ScenarioError:
        raise
    except GwmapError as exc:
        raise ScenarioError(f"{where}{exc}") from None
