"""The pipeline on measured-style data: a scan file with no scenario (no truth) still maps,
and the measures that need the true geometry are null (issue 4)."""

import dataclasses
import json

import numpy as np

from gwmap.pipeline import METRIC_KEYS, map_directory, run
from gwmap.scans import read_scans, write_scans
from gwmap.scenario import parse_scenario

SCENARIO = """
name: measured-like
plate: {thickness_mm: 10, outline_mm: [[0, 0], [400, 0], [400, 300], [0, 300]]}
transducer: {frequency_khz: 227, directions_deg: [0, 90]}
robot: {path_mm: [[100, 100], [300, 100]], step_mm: 10}
simulation: {model: ray}
"""


def test_scans_without_a_scenario_map_with_null_truth_metrics(tmp_path):
    sim = tmp_path / "sim"
    run(parse_scenario(SCENARIO), sim, figures=False)
    scans = read_scans(sim / "scans.h5")
    header = dataclasses.replace(scans.header, scenario_yaml=None, metadata={**scans.header.metadata, "source": "measured"})
    measured = tmp_path / "measured"
    measured.mkdir()
    write_scans(measured / "scans.h5", dataclasses.replace(scans, header=header))
    metrics = map_directory(measured, figures=True)
    for key in ("range_fit_nmse", "edge_precision", "edge_recall", "edge_f1", "chamfer_mm"):
        assert metrics[key] is None
    assert metrics["range_detection_rate"] is not None
    on_disk = json.loads((measured / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(on_disk)
    for name in ("map.npz", "map.yaml", "map.pgm", "map.png", "report.md"):
        assert (measured / name).stat().st_size > 0
    # the mapper never read the truth: the same scans give the same map with or without it
    with np.load(sim / "map.npz") as fa, np.load(measured / "map.npz") as fb:
        assert np.array_equal(fa["log_odds"], fb["log_odds"])


def test_a_stored_scenario_that_no_longer_validates_maps_with_a_warning(tmp_path):
    """A scan file written before a rule its stored scenario breaks (here a duplicate
    key, refused since) still maps, but says it used the defaults, and how to give
    the settings instead; with the scenario given it maps as the original did."""
    import pytest

    from gwmap.pipeline import StoredScenarioWarning

    sim = tmp_path / "sim"
    run(parse_scenario(SCENARIO), sim, figures=False)
    scans = read_scans(sim / "scans.h5")
    broken = scans.header.scenario_yaml + "\nname: twice\n"  # `name` a second time
    old = tmp_path / "old"
    old.mkdir()
    write_scans(old / "scans.h5", dataclasses.replace(scans, header=dataclasses.replace(scans.header, scenario_yaml=broken)))
    with pytest.warns(StoredScenarioWarning, match="--scenario"):
        metrics = map_directory(old, figures=False)
    assert metrics["edge_f1"] is None  # no truth
    again = map_directory(old, parse_scenario(SCENARIO), figures=False)
    assert again["edge_f1"] is not None
