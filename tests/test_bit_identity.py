"""Maps and metrics of the built-in scenarios, bit for bit (issue: the house).

A restructure must not change what gwmap computes. ``tests/data/map_digests.json``
holds SHA-256 digests of the log-odds grid and of the metrics (timings dropped) of
every built-in scenario simulated with the ray model and mapped with its own
settings, written by ``python benchmarks/map_digests.py --write`` at the last
deliberate change of behaviour. A change that is meant to alter maps regenerates
the file in the same commit and says so. The file also records the numpy, numba
and scipy versions: on another stack the last bits may round differently, and the
test then compares the figures to 1e-6 instead of the bytes.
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
    stored = json.loads((HERE / "data" / "map_digests.json").read_text())
    want = stored[name]
    mod = _digests_module()
    got = mod.digest(name, tmp_path)
    if stored.get("versions") != mod.versions():
        # another numerical stack may round the last bits differently: the figures
        # must still agree to 1e-6 (a change of behaviour moves them by far more)
        assert got["edge_f1"] == pytest.approx(want["edge_f1"], abs=1e-6)
        assert got["range_fit_nmse"] == pytest.approx(want["range_fit_nmse"], abs=1e-6)
        return
    assert got["edge_f1"] == want["edge_f1"]
    assert got["range_fit_nmse"] == want["range_fit_nmse"]
    assert got["map_sha256"] == want["map_sha256"]
    assert got["metrics_sha256"] == want["metrics_sha256"]
