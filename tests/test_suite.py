"""The generated benchmark suite (gwmap.suite): seeded plates and paths, scenario
assembly with overrides, the tune/test splits, and a tiny end-to-end run."""

import json

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon
import yaml

from gwmap.errors import GwmapError, ScenarioError
from gwmap.pipeline import METRIC_KEYS
from gwmap.scenario import parse_scenario
from gwmap.suite import (
    HOLE_KINDS,
    OUTLINE_KINDS,
    PATH_KINDS,
    TEST_SEEDS,
    TUNE_SEEDS,
    emat_clearance_mm,
    generate_plate,
    plate_polygon,
    run_suite,
    save_suite_figure,
    split_seeds,
    suite_case,
    suite_cases,
    suite_scenario,
    summarize,
    write_suite,
)
from gwmap.suite.plates import HOLE_GAP_MM

SEEDS = split_seeds("tune", 25) + split_seeds("test", 25)


def test_a_seed_is_always_the_same_plate_and_scenario():
    assert generate_plate(1234) == generate_plate(1234)
    assert suite_scenario(1234) == suite_scenario(1234)
    assert suite_scenario(2345, step_mm=5, directions_deg=(0, 90)) == suite_scenario(2345, step_mm=5, directions_deg=(0, 90))
    # and different seeds are different plates
    assert len({json.dumps(generate_plate(s)["outline_mm"]) for s in range(1000, 1020)}) == 20


@pytest.mark.parametrize("seed", SEEDS)
def test_every_generated_scenario_validates(seed):
    text = suite_scenario(seed)
    sc = parse_scenario(text)
    assert sc.name == f"suite-{seed}"
    assert sc.simulation.model == "ray"
    assert [round(np.degrees(d), 9) for d in sc.transducer.directions] == [0, 45, 90]
    assert sc.robot.step == pytest.approx(0.010)
    # the README's transducer
    tr = sc.transducer
    assert (str(tr.mode), tr.frequency, tr.cycles, tr.emat.rows) == ("SH1", 227e3, 7.0, 6)
    assert (tr.emat.aperture, tr.emat.receiver_offset) == (pytest.approx(0.020), pytest.approx(0.040))


@pytest.mark.parametrize("seed", SEEDS)
def test_plate_geometry(seed):
    p = generate_plate(seed)
    assert p["kind"] in OUTLINE_KINDS
    assert 0 <= len(p["holes_mm"]) <= 3 and len(p["hole_kinds"]) == len(p["holes_mm"])
    shell = Polygon(p["outline_mm"])
    assert shell.is_valid and shell.exterior.is_ccw
    xmin, ymin, _, _ = shell.bounds
    assert (xmin, ymin) == (0.0, 0.0)
    # longest extent 300-800 mm (rounding to 0.1 mm aside)
    c = np.asarray(shell.minimum_rotated_rectangle.exterior.coords)
    assert 299.5 <= np.max(np.hypot(*np.diff(c[:3], axis=0).T)) <= 800.5
    holes = [Polygon(h) for h in p["holes_mm"]]
    for i, h in enumerate(holes):
        assert h.is_valid and shell.contains(h)
        assert h.distance(shell.exterior) >= HOLE_GAP_MM - 0.2
        assert all(h.distance(o) >= HOLE_GAP_MM - 0.2 for o in holes[i + 1:])


@pytest.mark.parametrize("seed", SEEDS[::5])
def test_the_path_keeps_the_emat_clearance_from_every_edge(seed):
    case = suite_case(seed)
    doc = yaml.safe_load(case.text)
    solid = plate_polygon(doc["plate"])
    path = LineString(doc["robot"]["path_mm"])
    # the EMAT's footprint radius (41.7 mm for the README's transducer) plus the margin
    assert emat_clearance_mm(doc) == pytest.approx(np.hypot(40.5, 10.0) + 10.0)
    assert solid.contains(path)
    assert path.distance(solid.boundary) >= emat_clearance_mm(doc) - 1.5  # simplification + rounding
    assert case.path_kind in PATH_KINDS


def test_the_generator_draws_every_kind():
    plates = [generate_plate(s) for s in range(1000, 1200)]
    assert {p["kind"] for p in plates} == set(OUTLINE_KINDS)
    assert {k for p in plates for k in p["hole_kinds"]} == set(HOLE_KINDS)
    assert {len(p["holes_mm"]) for p in plates} == {0, 1, 2, 3}
    circles = [h for p in plates for h, k in zip(p["holes_mm"], p["hole_kinds"]) if k == "circle"]
    assert {len(c) for c in circles} == {48}
    assert {suite_case(s).path_kind for s in range(1000, 1010)} == set(PATH_KINDS)


def test_tune_and_test_splits_never_share_a_seed():
    assert not set(TUNE_SEEDS) & set(TEST_SEEDS)
    assert split_seeds("tune", 3) == [1000, 1001, 1002]
    assert split_seeds("test", 2) == [2000, 2001]
    assert set(split_seeds("test")) == set(TEST_SEEDS)
    with pytest.raises(GwmapError, match="split"):
        split_seeds("train", 3)
    with pytest.raises(GwmapError, match="n="):
        split_seeds("tune", 5000)


def test_overrides_reach_the_parsed_scenario():
    over = {"transducer.receiver_offset_mm": 30, "robot.step_mm": 20, "transducer.directions_deg": [0, 30, 60, 90, 120, 150],
            "simulation.noise_snr_db": 20, "mapping.resolution_mm": 4}  # fmt: skip
    sc = parse_scenario(suite_scenario(1003, overrides=over))
    assert sc.transducer.emat.receiver_offset == pytest.approx(0.030)
    assert sc.robot.step == pytest.approx(0.020)
    assert np.degrees(sc.transducer.directions) == pytest.approx([0, 30, 60, 90, 120, 150])
    assert sc.simulation.noise_snr_db == 20
    assert sc.mapping.resolution == pytest.approx(0.004)
    # the plate is the seed's whatever the overrides
    assert yaml.safe_load(suite_scenario(1003, overrides=over))["plate"]["outline_mm"] == generate_plate(1003)["outline_mm"]


def test_a_larger_emat_gets_a_path_further_from_the_edges():
    small, big = suite_case(1005), suite_case(1005, overrides={"transducer.receiver_offset_mm": 60})
    assert big.clearance_mm > small.clearance_mm + 15
    assert big.scenario.transducer.emat.receiver_offset == pytest.approx(0.060)


def test_a_bad_override_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match="transducer.bogus"):
        suite_scenario(1000, overrides={"transducer.bogus": 1})
    with pytest.raises(ScenarioError, match="robot.step_mm"):
        suite_scenario(1000, overrides={"robot.step_mm.x": 1})


def test_a_sweep_runs_every_value_on_the_same_path():
    cases = suite_cases([1002], steps=(20,), directions=((0, 90),), sweep=("transducer.receiver_offset_mm", [30, 50]))
    assert [c["sweep_value"] for c in cases] == [30, 50]
    texts = [suite_case(c["seed"], c["step_mm"], c["directions_deg"], c["model"], c["overrides"], c["clearance_mm"]).text for c in cases]
    paths = [yaml.safe_load(t)["robot"]["path_mm"] for t in texts]
    assert paths[0] == paths[1]
    assert [yaml.safe_load(t)["transducer"]["receiver_offset_mm"] for t in texts] == [30, 50]


def test_a_tiny_suite_run_returns_rows_with_the_metrics(tmp_path):
    # seed 1001: a small concave plate, 51 scans at a 20 mm step
    rows = run_suite([1001], steps=(20,), directions=((0, 45, 90),), model="ray", out=tmp_path)
    assert len(rows) == 1
    row = rows[0]
    assert "error" not in row
    assert set(METRIC_KEYS) <= set(row)
    assert (row["seed"], row["step_mm"], row["n_directions"], row["model"]) == (1001, 20.0, 3, "ray")
    assert row["plate_kind"] in OUTLINE_KINDS and row["n_holes"] == len(generate_plate(1001)["holes_mm"])
    assert 0 < row["edge_precision"] <= 1 and 0 < row["edge_f1"] <= 1
    assert json.loads((tmp_path / "suite.json").read_text()) == json.loads(json.dumps(rows))
    summary = json.loads((tmp_path / "summary.json").read_text())
    group = summary["groups"][0]
    assert group["edge_f1"]["median"] == pytest.approx(row["edge_f1"])
    assert "edge_f1_observable" not in summary["metrics"] or "edge_f1_observable" in row
    assert save_suite_figure(rows, tmp_path / "suite.png").stat().st_size > 0


def test_a_failing_case_is_a_row_with_an_error():
    rows = run_suite([1001], steps=(20,), directions=((0,),), overrides={"transducer.bogus": 1})
    assert "transducer.bogus" in rows[0]["error"]
    summary = summarize(rows)
    assert summary["n_errors"] == 1 and summary["errors"][0]["seed"] == 1001


def test_summary_statistics_and_new_metrics():
    rows = [{"seed": i, "model": "ray", "step_mm": 10.0, "n_directions": 3, "edge_f1": f, "edge_precision": 1.0,
             "edge_recall": f, "edge_f1_observable": f} for i, f in enumerate(np.linspace(0, 1, 11))]  # fmt: skip
    s = summarize(rows + [{"seed": 99, "model": "ray", "step_mm": 10.0, "n_directions": 3, "error": "x"}])
    g = s["groups"][0]
    assert g["edge_f1"] == {"median": pytest.approx(0.5), "p10": pytest.approx(0.1), "n": 11}
    assert "edge_f1_observable" in s["metrics"] and g["n_errors"] == 1


def test_write_suite_refuses_an_unwritable_folder(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(GwmapError, match="cannot create"):
        write_suite(tmp_path / "file" / "sub", [])


_SUITE_SIGINT_DRIVER = """
import sys
from gwmap.suite import DIRECTIONS_3, run_suite
try:
    run_suite([1000, 1001, 1002, 1003, 1004, 1005], steps=(10,), directions=(DIRECTIONS_3,), workers=2,
              progress=lambda done, total: print(f"case {done}/{total}", file=sys.stderr, flush=True))
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
"""


@pytest.mark.skipif(__import__("os").name != "posix", reason="Ctrl-C to a process group is POSIX")
def test_ctrl_c_during_a_suite_with_workers_prints_no_worker_traceback(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while
    `run_suite(workers=2)` runs: the workers stop at once and print nothing; only the
    caller's own handling is seen."""
    import os
    import subprocess
    import sys

    from process_group import interrupt_group

    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.Popen([sys.executable, "-c", _SUITE_SIGINT_DRIVER], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env, cwd=tmp_path, start_new_session=True)  # fmt: skip
    first = p.stderr.readline()  # one case done: both workers are running cases
    _, err = interrupt_group(p)
    assert first.startswith("case 1/"), first + err
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert [x for x in err.strip().splitlines() if not x.startswith("case ")] == ["interrupted"], err
