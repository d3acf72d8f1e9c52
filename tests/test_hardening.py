"""No input a person can type produces a traceback: the scenario loader turns every
bad input into a ScenarioError (hypothesis fuzzing over >= 1,000 generated inputs)."""

import copy

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gwmap.errors import GwmapError
from gwmap.scenario import builtin_scenarios, load_scenario, parse_scenario

BASE = yaml.safe_load(builtin_scenarios()["paper"].read_text())
# a small valid scenario keeps each example fast (few poses to check)
BASE["robot"] = {"path_mm": [[130, 130], [370, 130]], "step_mm": 40, "heading": "along_path"}

JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), max_size=4),
    st.lists(st.lists(st.integers(-(10**6), 10**6), max_size=3), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
    st.just(float("nan")),
    st.just(-1),
    st.just(0),
    st.just(1e300),
)


def _leaves(d, prefix=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, prefix + (k,))
    elif isinstance(d, list) and d and not all(isinstance(x, (int, float)) for x in d):
        for i, v in enumerate(d):
            yield from _leaves(v, prefix + (i,))
    yield prefix


LEAVES = [p for p in _leaves(BASE) if p]


def _set(d, path, value):
    for key in path[:-1]:
        d = d[key]
    d[path[-1]] = value


def _check(text):
    try:
        parse_scenario(text)
    except GwmapError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)


@settings(max_examples=700, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(LEAVES), value=JUNK, extra=st.booleans())
def test_mutated_scenarios_never_crash(path, value, extra):
    data = copy.deepcopy(BASE)
    _set(data, path, value)
    if extra:
        data["unexpected_key"] = 1
    _check(yaml.safe_dump(data, allow_unicode=True))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_binary_garbage_never_crashes(blob):
    _check(blob.decode("latin-1"))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_random_text_never_crashes(text):
    _check(text)


def test_file_level_errors(tmp_path):
    cases = {"empty.yaml": b"", "binary.yaml": b"\x00\xff\xfe garbage", "bad.yaml": b"name: [unclosed"}
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        try:
            load_scenario(p)
        except GwmapError as exc:
            assert name in str(exc)
        else:  # pragma: no cover - the check itself
            raise AssertionError(f"{name} was accepted")
    for p in (tmp_path, tmp_path / "missing.yaml"):
        try:
            load_scenario(p)
        except GwmapError:
            pass
        else:  # pragma: no cover
            raise AssertionError(f"{p} was accepted")
