"""Maps and metrics of the built-in scenarios, bit for bit (issue: the house).

A restructure must not change what gwmap computes. ``tests/data/map_digests.json``
holds SHA-256 digests of the log-odds grid and of the metrics (timings dropped) of
every built-in scenario simulated with the ray model and mapped with its own
settings, written by ``python benchmarks/map_digests.py --write`` at the last
deliberate change of behaviour. A change that is meant to alter maps regenerates
the file in the same commit and says so.
"""

import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).parent


def _digests_module():
    spec = importlib.util.spec_from_file_location("map_digests", HERE.parent / "benchmarks" / "map_digests.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["paper", "l-shape", "round-holes", "oblique"])
def test_builtin_maps_and_metrics_unchanged(name, tmp_path):
    want = json.loads((HERE / "data" / "map_digests.json").read_text())[name]
    got = _digests_module().digest(name, tmp_path)
    assert got["edge_f1"] == want["edge_f1"]
    assert got["range_fit_nmse"] == want["range_fit_nmse"]
    assert got["map_sha256"] == want["map_sha256"]
    assert got["metrics_sha256"] == want["metrics_sha256"]
