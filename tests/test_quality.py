"""Mapping quality on generated plates (ray model): a regression guard for CI.

Four small plates of the suite's *tune* split (gwmap.suite), mapped as a user would
(3 EMAT directions, a scan every 10 mm, default settings). The floors are the
figures the suite measured for these plates when the floors were set, minus a
margin of 0.08 in F1 (about the spread between neighbouring settings on the tune
split), so a mapping regression fails CI while a harmless change does not.
Nothing here is timed.
"""

import pytest

from gwmap.pipeline import run
from gwmap.suite.generate import suite_case

#: seed -> (edge_f1, edge_f1_observable, edge_precision) floors: measured on
#: 2026-12-15 (48 orientation bins, spread_length 10 mm, p_occupied 0.8)
#: at (0.803, 0.868, 0.791), (0.824, 0.894, 0.838), (0.840, 0.910, 0.864),
#: (0.672, 0.774, 0.841), minus 0.08 and rounded down; with p_confirmed 0.85 (the same
#: day) they measure (0.794, 0.853, 0.774), (0.831, 0.897, 0.846), (0.828, 0.898, 0.853)
#: and (0.666, 0.764, 0.820): the floors stand (the smallest margin 0.060)
FLOORS = {
    1004: (0.72, 0.78, 0.71),
    1009: (0.74, 0.81, 0.75),
    1026: (0.76, 0.83, 0.78),
    1021: (0.59, 0.69, 0.76),
}


@pytest.mark.parametrize("seed", sorted(FLOORS))
def test_generated_plate_maps_above_its_floor(seed, tmp_path):
    case = suite_case(seed, step_mm=10, directions_deg=(0, 45, 90), model="ray")
    metrics, _ = run(case.scenario, tmp_path, figures=False)
    f1, f1_obs, precision = FLOORS[seed]
    assert metrics["edge_f1"] >= f1
    assert metrics["edge_f1_observable"] >= f1_obs
    assert metrics["edge_precision"] >= precision


@pytest.mark.parametrize("position_mm, heading_deg, floor", [(1.0, 0.5, 0.72), (3.0, 1.0, 0.65)])
def test_pose_noise_degrades_gracefully(position_mm, heading_deg, floor, tmp_path):
    """The mapper uses the poses the robot believes (robot.pose_noise), the truth
    metrics the true ones. On tune plate 1026 (F1 0.825 without noise) the map
    measured F1 0.806 at 1 mm / 0.5 deg and 0.736 at 3 mm / 1 deg; the floors are
    those minus 0.08, rounded down (with p_confirmed 0.85: 0.828, 0.824 and 0.768)."""
    noise = {"position_mm": position_mm, "heading_deg": heading_deg, "seed": 3}
    case = suite_case(1026, step_mm=10, directions_deg=(0, 45, 90), model="ray", overrides={"robot.pose_noise": noise})
    metrics, _ = run(case.scenario, tmp_path, figures=False)
    assert metrics["edge_f1"] >= floor
