"""The strict pydantic base of every file schema (scenario, probe file, mapping settings),
and the reading of such a file into one-line errors.

Unknown keys are refused, values are frozen, NaN and infinity are refused,
``true``/``false`` are never read as numbers, and a key given twice in one mapping is
refused (:class:`UniqueKeyLoader`; PyYAML alone keeps the last one silently).
"""

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator
import yaml

from .errors import GwmapError, ScenarioError

__all__ = ["Strict", "yaml_document", "validate_and_build", "pydantic_message", "UniqueKeyLoader", "DuplicateKeyError"]

_MERGE_TAG = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping key given twice: ``key`` (dotted path, e.g. ``robot.step_mm``), ``first``
    and ``line`` (1-based lines of the first and the repeated key)."""

    def __init__(self, key, first, line, mark):
        super().__init__(None, None, f"{key} is given twice (lines {first} and {line})", mark)
        self.key, self.first, self.line = key, first, line


def _first_duplicate(root):
    """(dotted key, first line, repeated line, mark) of the earliest repeated mapping key, or None.

    Keys merged in with ``<<`` may be overridden (that is what merging is for); aliased
    nodes are visited once, so a recursive alias ends."""
    found, todo, seen = [], [(root, "")], set()
    while todo:
        node, path = todo.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first = {}
            for key, value in node.value:
                if key.tag == _MERGE_TAG:
                    todo.append((value, path))
                    continue
                name = key.value if isinstance(key, yaml.ScalarNode) else "?"
                where = f"{path}.{name}" if path else str(name)
                if isinstance(key, yaml.ScalarNode) and (key.tag, name) in first:
                    found.append((where, first[key.tag, name], key.start_mark.line + 1, key.start_mark))
                first.setdefault((key.tag, name), key.start_mark.line + 1)
                todo.append((value, where))
        elif isinstance(node, yaml.SequenceNode):
            todo.extend((v, f"{path}[{i}]") for i, v in enumerate(node.value))
    return min(found, key=lambda f: f[2]) if found else None


class UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader that refuses a mapping key given twice (:class:`DuplicateKeyError`)
    instead of keeping the last value: ``step_mm: 20`` then ``step_mm: 40`` is a mistake."""

    def construct_document(self, node):
        dup = _first_duplicate(node)
        if dup is not None:
            raise DuplicateKeyError(*dup)
        return super().construct_document(node)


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
    """``text`` parsed as YAML, or one ScenarioError line (with the line and column of a syntax
    error, or the key and lines of a key given twice)."""
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except DuplicateKeyError as exc:
        lines = f"line {exc.line}" if exc.first == exc.line else f"lines {exc.first} and {exc.line}"
        raise ScenarioError(f"{where}{exc.key}: given twice ({lines}); keep one of them (YAML would silently use "
                            "the last)") from None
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
