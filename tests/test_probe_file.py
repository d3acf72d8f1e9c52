"""Probe files (issue 14): a scenario without robot and simulation, the mount offset,
and `gwmap map DIR` of scans that carry a probe file (truth only when it has an outline)."""

import dataclasses
import json

import numpy as np
import pytest

from gwmap.cli import main
from gwmap.errors import ScenarioError
from gwmap.pipeline import map_directory, run
from gwmap.probe_file import load_probe, parse_probe, parse_stored
from gwmap.scans import read_scans, write_scans
from gwmap.scenario import Scenario, parse_scenario

OUTLINE = "[[0, 0], [400, 0], [400, 300], [0, 300]]"
SCENARIO = f"""
name: probe-file
plate: {{thickness_mm: 10, outline_mm: {OUTLINE}}}
transducer: {{frequency_khz: 227, directions_deg: [0, 90]}}
robot: {{path_mm: [[100, 100], [300, 100]], step_mm: 10}}
simulation: {{model: ray}}
mapping: {{resolution_mm: 2.5}}
"""
PROBE = """
name: probe-file
plate: {thickness_mm: 10%s}
transducer: {frequency_khz: 227, mount_mm: [25, -10]}
mapping: {resolution_mm: 2.5}
"""


def test_a_probe_file_is_a_scenario_without_robot():
    p = parse_probe(PROBE % "")
    assert p.plate is None and p.truth_scenario() is None
    assert p.mount == pytest.approx((0.025, -0.010), abs=1e-15)
    assert p.mapping.resolution == pytest.approx(2.5e-3)
    # SH1 group velocity of 10 mm steel at 227 kHz: c_T sqrt(1 - (fc/f)^2), fc = c_T / 2d = 160 kHz
    assert p.group_velocity == pytest.approx(3200 * np.sqrt(1 - (160 / 227) ** 2), rel=1e-12)
    assert p.header_metadata()["thickness_m"] == 0.01
    truth = parse_probe(PROBE % f", outline_mm: {OUTLINE}").truth_scenario()
    assert isinstance(truth, Scenario) and truth.robot is None
    assert truth.plate.bounds == pytest.approx((0, 0, 0.4, 0.3))


@pytest.mark.parametrize("text, field", [
    ("plate: {thickness_mm: 5}\ntransducer: {frequency_khz: 227}", "transducer.frequency_khz"),
    ("plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, directions_deg: [0]}", "transducer.directions_deg"),
    ("plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, mount_mm: [1]}", "transducer.mount_mm"),
    ("plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227}\nrobot: {}", "robot"),
    ("plate: {thickness_mm: 10, holes_mm: [[[1, 1], [2, 1], [2, 2]]]}\ntransducer: {frequency_khz: 227}", "holes_mm"),
    ("plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227}\nmapping: {sensor_model: nope}", "mapping.sensor_model"),
    ("transducer: {frequency_khz: 227}", "plate"),
    ("[1, 2]", "YAML mapping"),
])
def test_bad_probe_files_name_the_field(text, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")) as err:
        parse_probe(text, "p.yaml: ")
    assert "\n" not in str(err.value) and str(err.value).startswith("p.yaml: ")


def test_stored_text_is_told_apart():
    assert isinstance(parse_stored(SCENARIO), Scenario)
    assert parse_stored(PROBE % "").mount == pytest.approx((0.025, -0.010))


def _restore(tmp_path, scans, text, name):
    d = tmp_path / name
    d.mkdir()
    header = dataclasses.replace(scans.header, scenario_yaml=text, metadata={**scans.header.metadata, "source": "measured"})
    write_scans(d / "scans.h5", dataclasses.replace(scans, header=header))
    return d


def test_map_of_scans_with_a_probe_file(tmp_path):
    sim = tmp_path / "sim"
    direct = run(parse_scenario(SCENARIO), sim, figures=False)[0]
    scans = read_scans(sim / "scans.h5")
    blind = map_directory(_restore(tmp_path, scans, PROBE % "", "blind"), figures=False)
    truth = map_directory(_restore(tmp_path, scans, PROBE % f", outline_mm: {OUTLINE}", "truth"), figures=False)
    assert blind["edge_f1"] is None and blind["resolution_mm"] == pytest.approx(2.5)
    # the probe file holds the same transducer and mapping settings as the scenario, so the map
    # and every truth measure are the direct run's
    for key in ("edge_f1", "edge_precision", "range_fit_nmse", "n_echoes"):
        assert truth[key] == direct[key]
    for d in ("blind", "truth"):
        with np.load(sim / "map.npz") as fa, np.load(tmp_path / d / "map.npz") as fb:
            assert np.array_equal(fa["log_odds"], fb["log_odds"])
    assert not any(truth["frames_skipped"].values()) and json.loads((tmp_path / "truth" / "metrics.json").read_text())["edge_f1"]


def test_map_config_overrides_the_stored_settings(tmp_path, capsys):
    sim = tmp_path / "sim"
    run(parse_scenario(SCENARIO), sim, figures=False)
    d = _restore(tmp_path, read_scans(sim / "scans.h5"), PROBE % "", "m")
    cfg = tmp_path / "mapping.yaml"
    cfg.write_text("mapping: {resolution_mm: 4}\n")
    assert main(["map", str(d), "--config", str(cfg), "--no-figures"]) == 0
    assert json.loads((d / "metrics.json").read_text())["resolution_mm"] == pytest.approx(4)
    cfg.write_text("mapping: {resolution_mm: -1}\n")
    capsys.readouterr()
    assert main(["map", str(d), "--config", str(cfg), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "resolution_mm" in err and "\n" not in err


def test_load_probe_errors_name_the_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such probe file"):
        load_probe(tmp_path / "nope.yaml")
    (tmp_path / "empty.yaml").write_text("  \n")
    with pytest.raises(ScenarioError, match="empty"):
        load_probe(tmp_path / "empty.yaml")
