"""Mapping settings: one frozen value, the file form in engineer's units, loadable
without a plate (measured data have none)."""

import dataclasses

import pytest

from gwmap.errors import ScenarioError
from gwmap.settings import MappingConfig, load_mapping_settings, mapping_config


def test_file_defaults_are_the_config_defaults():
    # two places that could drift apart: the schema's defaults (mm, deg) and the SI config's
    a, b = mapping_config(), MappingConfig()
    assert {f.name: getattr(a, f.name) for f in dataclasses.fields(a)} == {f.name: getattr(b, f.name) for f in dataclasses.fields(b)}


def test_mapping_section_loads_without_a_plate(tmp_path):
    f = tmp_path / "mapping.yaml"
    f.write_text("mapping: {resolution_mm: 4, look_length_mm: 10, delay_sigma_mm: 2, free_directivity: 0.9}\n")
    cfg = load_mapping_settings(f)
    assert cfg.resolution == pytest.approx(4e-3) and cfg.look_length == pytest.approx(1e-2)
    assert cfg.delay_sigma == pytest.approx(2e-3) and cfg.free_directivity == 0.9


@pytest.mark.parametrize("text, field", [
    ("mapping: {resolution_mm: -1}\n", "mapping.resolution_mm"),
    ("mapping: {sensor_modle: delay}\n", "mapping.sensor_modle"),
    ("mapping: {sensor_model: magic}\n", "mapping.sensor_model"),
    ("mapping: {free_space: everywhere}\n", "mapping.free_space"),
    ("plate: {}\n", None),
])
def test_bad_settings_name_the_field(tmp_path, text, field):
    f = tmp_path / "mapping.yaml"
    f.write_text(text)
    if field is None:  # no mapping section: defaults
        assert load_mapping_settings(f) == MappingConfig()
        return
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_mapping_settings(f)


@pytest.mark.parametrize("text, match", [
    ("maping:\n  resolution_mm: 4\n", "'maping': unknown section"),
    ("mapping:\n  1: 2\n", "key 1 is not a name"),
    ("mapping: {occlusion_passes: 2}\n", r"mapping\.occlusion_passes: unknown key"),
    ("mapping: [1\n", "not valid YAML at line 2"),
    ("- 1\n- 2\n", "needs a 'mapping:' section"),
])
def test_settings_file_mistakes_are_one_line_errors(tmp_path, text, match):
    # review: a misspelt section was ignored (the stored settings stayed), a non-string key
    # was an internal error, and two keys were accepted and then never used
    f = tmp_path / "mapping.yaml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=match) as exc:
        load_mapping_settings(f)
    assert "\n" not in str(exc.value) and str(exc.value).startswith(str(f))


def test_settings_sections_are_the_scenario_and_probe_file_sections():
    from gwmap.probe_file import ProbeFileIn
    from gwmap.scenario import ScenarioIn
    from gwmap.settings import FILE_SECTIONS

    assert set(FILE_SECTIONS) == set(ScenarioIn.model_fields) | set(ProbeFileIn.model_fields)
