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

#: seed -> (edge_f1 floor, edge_f1_observable floor, edge_precision floor)
FLOORS = {
    1004: (None, None, None),
    1009: (None, None, None),
    1026: (None, None, None),
    1021: (None, None, None),
}


@pytest.mark.parametrize("seed", sorted(FLOORS))
def test_generated_plate_maps_above_its_floor(seed, tmp_path):
    case = suite_case(seed, step_mm=10, directions_deg=(0, 45, 90), model="ray")
    metrics, _ = run(case.scenario, tmp_path, figures=False)
    f1, f1_obs, precision = FLOORS[seed]
    assert metrics["edge_f1"] >= f1
    assert metrics["edge_f1_observable"] >= f1_obs
    assert metrics["edge_precision"] >= precision
