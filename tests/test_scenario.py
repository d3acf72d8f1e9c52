"""Tests of gwmap.scenario: the built-in paper scenario, every validation rule of issue 3,
the normalised hash, and the robot's poses."""

import copy
import math

import numpy as np
import pytest
import yaml

from gwmap.errors import ScenarioError
from gwmap.physics import wavelength
from gwmap.scenario import Robot, builtin_scenarios, load_scenario, parse_scenario, resolve_scenario

PAPER_TEXT = builtin_scenarios()["paper"].read_text()
PAPER = yaml.safe_load(PAPER_TEXT)


def mutated(path, value=None, delete=False):
    """The paper scenario's YAML with one key set (or deleted); path is a list of keys."""
    data = copy.deepcopy(PAPER)
    cur = data
    for key in path[:-1]:
        cur = cur.setdefault(key, {})
    if delete:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value
    return yaml.safe_dump(data, sort_keys=False)


def error_of(text):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    msg = str(info.value)
    assert "\n" not in msg, "the CLI prints one line"
    return msg


# ---------------------------------------------------------------------- the paper scenario


def test_paper_loads_in_si_units():
    sc = resolve_scenario("paper")
    assert sc.name == "paper"
    assert sc.material.shear_velocity == 3200.0 and sc.material.density == 7900.0
    assert sc.plate.thickness == pytest.approx(0.010, rel=1e-15)
    assert sc.plate.polygon.area == pytest.approx(0.5**2 - 0.1**2, rel=1e-12)
    tr = sc.transducer
    assert str(tr.mode) == "SH1" and tr.frequency == pytest.approx(227e3, rel=1e-15) and tr.cycles == 7
    assert tr.emat.rows == 6 and tr.emat.aperture == pytest.approx(0.020) and tr.emat.receiver_offset == pytest.approx(0.040)
    # the magnet period defaults to the SH1 wavelength at 227 kHz (19.87 mm, DESIGN.md sec. 3)
    assert tr.emat.period == pytest.approx(wavelength("SH1", 227e3, 0.01, 3200.0), rel=1e-12)
    np.testing.assert_allclose(tr.directions, np.radians([0, 45, 90]), rtol=1e-15)
    # a 960 mm loop at 5 mm steps: 192 poses (the end point repeats the start), x 3 directions
    poses = sc.robot.poses()
    assert len(poses) == 192
    assert len(sc.frames()) == 576
    assert sc.simulation.model == "fdtd" and sc.simulation.duration is None and sc.simulation.seed == 0
    assert sc.mapping.resolution == pytest.approx(0.002)
    assert sc.hash == load_scenario(builtin_scenarios()["paper"]).hash


def test_builtin_resolution_and_file_paths(tmp_path):
    assert "paper" in builtin_scenarios()
    p = tmp_path / "mine.yaml"
    p.write_text(mutated(["name"], "mine"))
    assert resolve_scenario(str(p)).name == "mine"
    with pytest.raises(ScenarioError, match="built-in"):
        resolve_scenario("no_such_scenario")
    with pytest.raises(ScenarioError, match="no such"):
        resolve_scenario(str(tmp_path / "missing.yaml"))


def test_with_model_changes_only_the_model():
    sc = parse_scenario(PAPER_TEXT)
    ray = sc.with_model("ray")
    assert ray.simulation.model == "ray"
    assert ray.transducer == sc.transducer and ray.name == sc.name
    assert ray.hash != sc.hash


# ---------------------------------------------------------------------- validation rules

BOWTIE = [[0, 0], [500, 500], [500, 0], [0, 500]]
HOLE = [[200, 200], [300, 200], [300, 300], [200, 300]]

RULES = {
    # self-intersecting or empty polygons
    "outline self-intersecting": (["plate", "outline_mm"], BOWTIE, "plate.outline_mm"),
    "outline empty": (["plate", "outline_mm"], [], "plate.outline_mm"),
    "outline two points": (["plate", "outline_mm"], [[0, 0], [500, 0]], "plate.outline_mm"),
    "outline collinear": (["plate", "outline_mm"], [[0, 0], [250, 0], [500, 0]], "plate.outline_mm"),
    "hole self-intersecting": (["plate", "holes_mm"], [[[200, 200], [300, 300], [300, 200], [200, 300]]], "plate.holes_mm[0]"),
    "hole empty": (["plate", "holes_mm"], [[]], "plate.holes_mm[0]"),
    "wall loss self-intersecting": (["plate", "wall_loss"], [{"polygon_mm": [[10, 10], [50, 50], [50, 10], [10, 50]], "thickness_mm": 5}],
                                    "plate.wall_loss[0].polygon_mm"),
    # holes outside the outline, overlapping holes
    "hole outside": (["plate", "holes_mm"], [[[600, 600], [700, 600], [700, 700], [600, 700]]], "plate.holes_mm[0]"),
    "hole across the edge": (["plate", "holes_mm"], [[[450, 200], [550, 200], [550, 300], [450, 300]]], "plate.holes_mm[0]"),
    "holes overlap": (["plate", "holes_mm"], [HOLE, [[250, 250], [320, 250], [320, 320], [250, 320]]], "plate.holes_mm[1]"),
    "wall loss outside": (["plate", "wall_loss"], [{"polygon_mm": [[600, 600], [700, 600], [700, 700]], "thickness_mm": 5}],
                          "plate.wall_loss[0].polygon_mm"),
    "wall loss not thinner": (["plate", "wall_loss"], [{"polygon_mm": [[10, 10], [50, 10], [50, 50]], "thickness_mm": 12}],
                              "plate.wall_loss[0].thickness_mm"),
    # path points off the plate or inside a hole; EMAT that does not fit
    "path point off the plate": (["robot", "path_mm"], [[130, 130], [600, 130]], "robot.path_mm[1]"),
    "path point in the hole": (["robot", "path_mm"], [[130, 130], [250, 250]], "robot.path_mm[1]"),
    "path empty": (["robot", "path_mm"], [], "robot.path_mm"),
    "EMAT off the edge": (["robot", "path_mm"], [[30, 250], [30, 300]], "robot.path_mm"),
    "EMAT over the hole": (["robot", "path_mm"], [[130, 250], [180, 250]], "robot.path_mm"),
    # mode below cutoff
    "SH1 below cutoff": (["transducer", "frequency_khz"], 150, "transducer.frequency_khz"),
    "SH1 at cutoff": (["transducer", "frequency_khz"], 160, "transducer.frequency_khz"),
    "SH2 below cutoff": (["transducer", "mode"], "SH2", "transducer.frequency_khz"),
    "5 mm plate": (["plate", "thickness_mm"], 5, "transducer.frequency_khz"),
    "not an SH mode": (["transducer", "mode"], "A0", "transducer.mode"),
    # non-positive values
    "thickness zero": (["plate", "thickness_mm"], 0, "plate.thickness_mm"),
    "thickness negative": (["plate", "thickness_mm"], -10, "plate.thickness_mm"),
    "frequency negative": (["transducer", "frequency_khz"], -227, "transducer.frequency_khz"),
    "cycles zero": (["transducer", "cycles"], 0, "transducer.cycles"),
    "rows zero": (["transducer", "magnet_rows"], 0, "transducer.magnet_rows"),
    "aperture zero": (["transducer", "aperture_mm"], 0, "transducer.aperture_mm"),
    "receiver offset negative": (["transducer", "receiver_offset_mm"], -40, "transducer.receiver_offset_mm"),
    "step zero": (["robot", "step_mm"], 0, "robot.step_mm"),
    "pose noise negative": (["robot", "pose_noise"], {"position_mm": -1}, "robot.pose_noise.position_mm"),
    "pose noise heading NaN": (["robot", "pose_noise"], {"heading_deg": math.nan}, "robot.pose_noise.heading_deg"),
    # found by the CLI fuzz: path length / step overflowed instead of being refused
    "step denormal": (["robot", "step_mm"], 1.1125369292536007e-308, "robot.step_mm"),
    "step tiny": (["robot", "step_mm"], 1e-6, "robot.step_mm"),
    "duration negative": (["simulation", "duration_us"], -5, "simulation.duration_us"),
    "density negative": (["material", "density_kg_m3"], -7900, "material.density_kg_m3"),
    "resolution zero": (["mapping", "resolution_mm"], 0, "mapping.resolution_mm"),
    "wall loss thickness negative": (["plate", "wall_loss"], [{"polygon_mm": [[10, 10], [50, 10], [50, 50]], "thickness_mm": -1}],
                                     "plate.wall_loss[0].thickness_mm"),
    "shear velocity too high": (["material", "shear_velocity_m_s"], 5000, "shear_velocity"),
    # unknown keys
    "unknown top-level key": (["colour"], "blue", "colour"),
    "unknown transducer key": (["transducer", "frequency_hz"], 227000, "transducer.frequency_hz"),
    "unknown plate key": (["plate", "thickness"], 10, "plate.thickness"),
    "unknown wall-loss key": (["plate", "wall_loss"], [{"polygon_mm": [[10, 10], [50, 10], [50, 50]], "thickness_mm": 5, "depth_mm": 5}],
                              "plate.wall_loss[0].depth_mm"),
    # wrong types
    "thickness a word": (["plate", "thickness_mm"], "ten", "plate.thickness_mm"),
    "thickness a boolean": (["plate", "thickness_mm"], True, "plate.thickness_mm"),
    "rows fractional": (["transducer", "magnet_rows"], 6.5, "transducer.magnet_rows"),
    "rows a boolean": (["transducer", "magnet_rows"], True, "transducer.magnet_rows"),
    "outline a word": (["plate", "outline_mm"], "square", "plate.outline_mm"),
    "outline 3-D points": (["plate", "outline_mm"], [[0, 0, 0], [500, 0, 0], [500, 500, 0]], "plate.outline_mm[0]"),
    "directions a number": (["transducer", "directions_deg"], 0, "transducer.directions_deg"),
    "heading a word": (["robot", "heading"], "north", "robot.heading"),
    "seed fractional": (["simulation", "seed"], 1.5, "simulation.seed"),
    "name a number": (["name"], 5, "name"),
    "plate a list": (["plate"], [1, 2], "plate"),
    "model unknown": (["simulation", "model"], "fem", "simulation.model"),
    # NaN / inf
    "thickness NaN": (["plate", "thickness_mm"], math.nan, "plate.thickness_mm"),
    "thickness inf": (["plate", "thickness_mm"], math.inf, "plate.thickness_mm"),
    "outline NaN": (["plate", "outline_mm"], [[0, 0], [500, 0], [500, math.nan], [0, 500]], "plate.outline_mm[2][1]"),
    "path inf": (["robot", "path_mm"], [[130, 130], [math.inf, 130]], "robot.path_mm[1][0]"),
    "direction NaN": (["transducer", "directions_deg"], [0, math.nan], "transducer.directions_deg[1]"),
    "heading NaN": (["robot", "heading"], math.nan, "robot.heading"),
    "duration inf": (["simulation", "duration_us"], math.inf, "simulation.duration_us"),
    "noise NaN": (["simulation", "noise_snr_db"], math.nan, "simulation.noise_snr_db"),
    # missing required keys
    "missing name": (["name"], None, "name"),
    "missing outline": (["plate", "outline_mm"], None, "plate.outline_mm"),
}


@pytest.mark.parametrize("case", list(RULES))
def test_each_validation_rule_names_the_field(case):
    path, value, field = RULES[case]
    text = mutated(path, delete=True) if case.startswith("missing") else mutated(path, value)
    msg = error_of(text)
    assert field in msg, f"{case}: {field!r} not named in {msg!r}"
    assert "np.float" not in msg and "Traceback" not in msg, f"{case}: raw repr in {msg!r}"


def test_below_cutoff_message_gives_the_numbers():
    msg = error_of(mutated(["transducer", "frequency_khz"], 150))
    assert "150" in msg and "160" in msg and "10 mm" in msg and "SH1" in msg


def test_wall_loss_below_cutoff_is_allowed():
    # inside wall_loss regions cutoff is the point (issue 3): a 5 mm region is accepted
    sc = parse_scenario(mutated(["plate", "wall_loss"], [{"polygon_mm": [[10, 10], [60, 10], [60, 60], [10, 60]], "thickness_mm": 5}]))
    assert sc.plate.thickness_at(np.array([0.03, 0.03])) == pytest.approx(0.005)


@pytest.mark.parametrize("text, words", [
    ("name: [unclosed", "not valid YAML at line 1"),
    ("name: x\nplate: {thickness_mm: 10", "not valid YAML at line 2"),
    ("a: b: c", "not valid YAML"),
    ("[1, 2]", "YAML mapping"),
    ("42", "YAML mapping"),
    ("", "YAML mapping"),
    ("!!python/object/apply:os.system ['true']", "not valid YAML"),  # safe-loaded
])
def test_malformed_yaml(text, words):
    assert words in error_of(text)


def test_a_key_given_twice_is_refused_naming_it_and_its_lines(tmp_path, capsys):
    """PyYAML keeps the last of two equal keys silently (step_mm 20 then 40 would map at
    40 mm): scenario, probe and mapping-settings files refuse it in one line naming the
    key's path and both lines; merge keys (<<) may still be overridden."""
    from gwmap.cli import main
    from gwmap.probe_file import load_probe
    from gwmap.settings import load_mapping_settings

    lines = PAPER_TEXT.splitlines()
    at = next(i for i, line in enumerate(lines) if line.strip().startswith("step_mm:"))
    indent = lines[at][: len(lines[at]) - len(lines[at].lstrip())]
    twice = "\n".join(lines[: at + 1] + [f"{indent}step_mm: 40"] + lines[at + 1 :]) + "\n"
    msg = error_of(twice)
    assert msg == (f"robot.step_mm: given twice (lines {at + 1} and {at + 2}); keep one of them (YAML would "
                   "silently use the last)"), msg  # fmt: skip
    path = tmp_path / "twice.yaml"
    path.write_text(twice)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "twice.yaml: robot.step_mm: given twice" in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out" / "scans.h5").exists()
    probe = tmp_path / "probe.yaml"
    probe.write_text("plate: {thickness_mm: 10}\ntransducer:\n  frequency_khz: 227\n  mount_mm: [0, 0]\n"
                     "  frequency_khz: 200\n")  # fmt: skip
    with pytest.raises(ScenarioError, match=r"^probe.yaml: transducer.frequency_khz: given twice \(lines 3 and 5\)"):
        load_probe(probe)
    settings = tmp_path / "settings.yaml"
    settings.write_text("mapping: {resolution_mm: 2, resolution_mm: 4}\n")
    with pytest.raises(ScenarioError, match=r"mapping.resolution_mm: given twice \(line 1\)"):
        load_mapping_settings(settings)
    from gwmap.schema import yaml_document

    doc = yaml_document("base: &b {resolution_mm: 2, p_occupied: 0.7}\nmapping:\n  <<: *b\n  resolution_mm: 4\n")
    assert doc["mapping"] == {"resolution_mm": 4, "p_occupied": 0.7}


def test_file_errors_name_the_file(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("  \n")
    with pytest.raises(ScenarioError, match="empty.yaml: is empty"):
        load_scenario(empty)
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(binary)
    bad = tmp_path / "bad.yaml"
    bad.write_text(mutated(["plate", "thickness_mm"], -1))
    with pytest.raises(ScenarioError, match=r"^bad.yaml: plate.thickness_mm"):
        load_scenario(bad)


# ---------------------------------------------------------------------- hash


def test_hash_is_stable_under_key_order_style_and_comments():
    h = parse_scenario(PAPER_TEXT).hash
    sorted_block = yaml.safe_dump(PAPER, sort_keys=True, default_flow_style=False)
    flow = "# a comment\n" + yaml.safe_dump(PAPER, sort_keys=True, default_flow_style=True)
    rev = yaml.safe_dump(dict(reversed(list(PAPER.items()))), sort_keys=False)
    for text in (sorted_block, flow, rev):
        assert parse_scenario(text).hash == h
    # writing a default explicitly or leaving it out is the same scenario
    assert parse_scenario(mutated(["transducer", "cycles"], delete=True)).hash == h  # default 7
    assert parse_scenario(mutated(["transducer", "cycles"], 7.0)).hash == h


@pytest.mark.parametrize("path, value", [
    (["transducer", "frequency_khz"], 228), (["name"], "other"), (["robot", "step_mm"], 4),
    (["plate", "holes_mm"], [[[200, 200], [301, 200], [300, 300], [200, 300]]]), (["simulation", "seed"], 1),
    (["robot", "pose_noise"], {"position_mm": 1}),
])
def test_hash_changes_when_a_value_changes(path, value):
    assert parse_scenario(mutated(path, value)).hash != parse_scenario(PAPER_TEXT).hash


# ---------------------------------------------------------------------- robot poses


def test_poses_spacing_and_headings_on_the_paper_loop():
    poses = parse_scenario(PAPER_TEXT).robot.poses()
    xy = np.array([[p.x, p.y] for p in poses])
    th = np.array([p.theta for p in poses])
    steps = np.hypot(*np.diff(np.vstack([xy, xy[:1]]), axis=0).T)
    np.testing.assert_allclose(steps, 0.005, atol=1e-12)  # every 5 mm, the loop closes on itself
    np.testing.assert_allclose(xy[0], [0.13, 0.13], atol=1e-15)
    # 48 poses per side; a pose exactly at a corner takes the heading of the segment it starts
    for side, heading in enumerate([0.0, 90.0, 180.0, -90.0]):
        np.testing.assert_allclose(th[48 * side : 48 * (side + 1)], math.radians(heading), atol=1e-12)
    np.testing.assert_allclose(xy[48], [0.37, 0.13], atol=1e-12)
    np.testing.assert_allclose(xy[96], [0.37, 0.37], atol=1e-12)


def test_poses_fixed_heading_open_path_and_repeated_points():
    r = Robot(np.array([[0.0, 0.0], [0.0, 0.0], [0.1, 0.0], [0.1, 0.023]]), 0.01, math.radians(30))
    poses = r.poses()
    assert len(poses) == 13  # 123 mm of path at 10 mm: s = 0, 10, ..., 120 mm
    assert all(p.theta == pytest.approx(math.radians(30)) for p in poses)
    np.testing.assert_allclose([poses[10].x, poses[10].y], [0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose([poses[12].x, poses[12].y], [0.1, 0.02], atol=1e-12)
    single = Robot(np.array([[0.2, 0.3]]), 0.005, math.radians(-45)).poses()
    assert len(single) == 1 and single[0].theta == pytest.approx(math.radians(-45))


def test_along_path_needs_two_distinct_points():
    msg = error_of(mutated(["robot", "path_mm"], [[130, 130]]))
    assert "robot.heading" in msg
    sc = parse_scenario(yaml.safe_dump({**PAPER, "robot": {"path_mm": [[130, 130]], "heading": 45}}))
    assert len(sc.frames()) == 3 and sc.robot.poses()[0].theta == pytest.approx(math.radians(45))


def test_a_path_of_one_repeated_point_with_a_fixed_heading_is_one_pose():
    """Found in review: repeated points and a fixed heading made the pose builder fail with
    an IndexError (an internal error from the CLI); it is one pose at that point."""
    poses = Robot(np.array([[0.13, 0.13], [0.13, 0.13]]), 0.005, 0.0).poses()
    assert len(poses) == 1 and (poses[0].x, poses[0].y, poses[0].theta) == (0.13, 0.13, 0.0)


# ---------------------------------------------------------------------- review fixes


def test_a_wall_loss_region_in_a_hole_is_refused():
    """The paper's hole is [200, 300]^2 mm: a region inside it (or partly in it) has no wall
    to lose, refused like one off the plate; one beside the hole is accepted."""
    for poly in ([[220, 220], [280, 220], [280, 280], [220, 280]], [[150, 220], [250, 220], [250, 280], [150, 280]]):
        msg = error_of(mutated(["plate", "wall_loss"], [{"polygon_mm": poly, "thickness_mm": 5}]))
        assert "plate.wall_loss[0].polygon_mm lies in plate.holes_mm[0]" in msg, msg
    beside = [[150, 220], [200, 220], [200, 280], [150, 280]]  # shares the hole's edge
    assert len(parse_scenario(mutated(["plate", "wall_loss"], [{"polygon_mm": beside, "thickness_mm": 5}])).plate.wall_loss) == 1


@pytest.mark.parametrize("path, value, words", [
    (["plate", "outline_mm"], [[0, 0], [400, 400], [400, 0], [0, 400]],
     "plate.outline_mm is not a simple polygon (Self-intersection at (200, 200) mm)"),
    (["plate", "outline_mm"], [[0, 0], [400, 400]], "plate.outline_mm needs at least 3 distinct points, got 2"),
    (["plate", "holes_mm"], [[[200, 200], [300, 300], [300, 200], [200, 300]]], "plate.holes_mm[0] is not a simple polygon"),
])  # fmt: skip
def test_polygon_errors_have_the_file_prefix_and_millimetres(tmp_path, path, value, words):
    bad = tmp_path / "bad.yaml"
    bad.write_text(mutated(path, value))
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value).startswith(f"bad.yaml: {words}"), str(info.value)


@pytest.mark.parametrize("value", ["sideways", [90], math.inf])
def test_a_bad_heading_says_along_path_or_degrees(value):
    msg = error_of(mutated(["robot", "heading"], value))
    assert "robot.heading: must be 'along_path' or a finite number in degrees" in msg, msg
    assert parse_scenario(mutated(["robot", "heading"], 90)).robot.heading == pytest.approx(math.pi / 2)


def test_a_map_grid_above_the_cell_cap_is_refused_before_simulating():
    """0.01 mm on the paper plate: the path's 240 mm box grown by the detectable range is
    ~1e5 cells a side, 1e10 in all, far above MAX_MAP_CELLS (it simulated everything and
    then ran out of memory); the message names mapping.resolution_mm and a resolution that
    fits, and that resolution is accepted."""
    import re

    from gwmap.scenario import MAX_MAP_CELLS

    assert MAX_MAP_CELLS == 200_000_000
    msg = error_of(mutated(["mapping", "resolution_mm"], 0.01))
    assert msg.startswith("mapping.resolution_mm=0.01 makes a map grid of") and "2e+08" in msg, msg
    fits = float(re.search(r"mapping.resolution_mm >= ([\d.e+-]+)", msg)[1])
    assert 0.05 < fits < 1.0
    parse_scenario(mutated(["mapping", "resolution_mm"], fits))
    # a shorter window shrinks the detectable range, and with it the grid
    assert "detectable range" in error_of(mutated(["mapping", "resolution_mm"], fits * 0.9))
    parse_scenario(yaml.safe_dump({**PAPER, "simulation": {"model": "ray", "duration_us": 120},
                                   "mapping": {"resolution_mm": fits * 0.9}}))  # fmt: skip
