"""More than one excitation per pose and direction (issue 12, part 1): the scenario key
``transducer.excitations``, SH0 at the EMAT's matched frequency, one scan set per
excitation in scans.h5 (the primary where a 1.0 reader looks)."""

import math

import h5py
import numpy as np
import pytest

from gwmap.cli import main
from gwmap.errors import ScenarioError
from gwmap.excitations import matched_frequency
from gwmap.physics import SHMode, group_velocity, wavelength
from gwmap.pipeline import run
from gwmap.scans import excitation_names, read_header, read_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire

BASE = """
name: two-excitations
plate: {thickness_mm: 10, outline_mm: [[0, 0], [400, 0], [400, 300], [0, 300]]}
robot: {path_mm: [[100, 100], [200, 100]], step_mm: 25}
simulation: {model: ray, ray_order: 1}
"""
TWO = "transducer: {excitations: [{mode: SH1, frequency_khz: 227}, {mode: SH0, frequency_khz: auto}], directions_deg: [0, 90]}\n"


def test_sh0_auto_is_c_t_over_the_period():
    sc = parse_scenario(BASE + TWO)
    sh1, sh0 = sc.transducer.excitations
    p = sc.transducer.emat.period
    # the period is SH1's wavelength at 227 kHz (the default); SH0 matched to it is c_T / p
    assert p == wavelength(SHMode(1), 227e3, 0.01, 3200.0)
    assert sh0.frequency == pytest.approx(3200.0 / p, rel=1e-12)
    assert sh0.frequency == pytest.approx(161.0e3, rel=2e-3)  # the 161 kHz for p = 19.87 mm
    # the matched frequency of SH1 for that period gives back 227 kHz (the dispersion relation inverted)
    assert matched_frequency(SHMode(1), p, 0.01, 3200.0) == pytest.approx(227e3, rel=1e-12)
    assert (sc.transducer.mode, sc.transducer.frequency) == (sh1.mode, sh1.frequency)


def test_one_entry_is_todays_behaviour():
    one = parse_scenario(BASE + "transducer: {excitations: [{mode: SH1, frequency_khz: 227}], directions_deg: [0, 90]}\n")
    old = parse_scenario(BASE + "transducer: {mode: SH1, frequency_khz: 227, directions_deg: [0, 90]}\n")
    assert one.transducer == old.transducer
    assert old.hash == parse_scenario(BASE + "transducer: {frequency_khz: 227, directions_deg: [0, 90]}\n").hash


@pytest.mark.parametrize("transducer, field", [
    ("{frequency_khz: 227, excitations: [{mode: SH1, frequency_khz: 227}]}", "transducer.frequency_khz"),
    ("{mode: SH1, excitations: [{mode: SH1, frequency_khz: 227}]}", "transducer.mode"),
    ("{excitations: [{mode: SH1, frequency_khz: auto}, {mode: SH0, frequency_khz: auto}]}", "transducer.period_mm"),
    ("{excitations: [{mode: SH1, frequency_khz: 227}, {mode: SH2, frequency_khz: 250}]}", "transducer.excitations[1].frequency_khz"),
    ("{excitations: [{mode: SH1, frequency_khz: 227}, {mode: A0, frequency_khz: 100}]}", "transducer.excitations[1].mode"),
    ("{excitations: [{mode: SH1, frequency_khz: 227}, {mode: SH1, frequency_khz: 227}]}", "transducer.excitations"),
    ("{excitations: []}", "transducer.excitations"),
    ("{mode: SH1}", "transducer.frequency_khz"),
])
def test_bad_excitations_name_the_field(transducer, field, tmp_path, capsys):
    text = BASE + f"transducer: {transducer}\n"
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(text, "s.yaml: ")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err


def test_scans_h5_holds_one_scan_set_per_excitation(tmp_path):
    sc = parse_scenario(BASE + TWO)
    res = acquire(sc, tmp_path / "scans.h5")
    assert excitation_names(tmp_path / "scans.h5") == ["SH0_161kHz"]
    sh1, sh0 = read_scans(tmp_path / "scans.h5"), read_scans(tmp_path / "scans.h5", "SH0_161kHz")
    n = len(sc.frames())
    assert set(res.excitation_times) == {"SH1_227kHz", "SH0_161kHz"} and res.n_done == 2 * n == res.n_frames
    assert sh1.n_frames == sh0.n_frames == n
    assert sh1.header.metadata["mode"] == "SH1" and sh0.header.metadata["mode"] == "SH0"
    assert sh1.header.metadata["excitation"] == "SH1_227kHz" and sh0.header.metadata["excitation"] == "SH0_161kHz"
    # SH0 is not dispersive: c_g = c_T exactly
    assert sh0.header.group_velocity == group_velocity(SHMode(0), sh0.header.frequency, 0.01, 3200.0) == 3200.0
    # the same frames (poses, directions, plan order) for both
    for name in ("poses", "probe_positions", "probe_angles", "frame_index"):
        assert np.array_equal(getattr(sh1, name), getattr(sh0, name))
    # each excitation has its own references and calibration
    assert not np.array_equal(sh1.header.references, sh0.header.references)
    with h5py.File(tmp_path / "scans.h5") as f:
        assert f.attrs["VERSION"] == "1.1" and f["excitations/SH0_161kHz"].attrs["TYPE"] == "gwmap-scans"
    assert read_header(tmp_path / "scans.h5", "SH0_161kHz").frequency == sh0.header.frequency
    with pytest.raises(Exception, match="no excitation 'SH2'"):
        read_scans(tmp_path / "scans.h5", "SH2")
    # a resumed acquisition finds every excitation done
    again = acquire(sc, tmp_path / "scans.h5", resume=True)
    assert again.n_done == 0 and again.n_skipped == 2 * n
    assert read_scans(tmp_path / "scans.h5", "SH0_161kHz") == sh0


def test_run_reports_what_each_excitation_costs(tmp_path):
    metrics, _ = run(parse_scenario(BASE + TWO), tmp_path / "r", figures=False)
    assert metrics["excitations"] == ["SH1_227kHz", "SH0_161kHz"]
    times = metrics["simulation_time_by_excitation_s"]
    assert set(times) == set(metrics["excitations"]) and all(t > 0 for t in times.values())
    assert math.isclose(sum(times.values()), metrics["simulation_time_s"], rel_tol=1e-9)
