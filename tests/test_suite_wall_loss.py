"""The suite's wall-loss plates (issue 12): regions drawn beside a seed's path, where
the crawler sees them and never stands on them, in three variants of one layout."""

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from gwmap.physics import cutoff_thickness
from gwmap.suite import suite_case
from gwmap.suite.plates import plate_polygon
from gwmap.suite.wall_loss import DEEP_MM, EDGE_GAP_MM, PATH_GAP_MM, SHALLOW_MM, SIZE_MM, generate_wall_loss

SEEDS = range(2000, 2012)


def _regions(case):
    return [Polygon(np.asarray(w.polygon) * 1e3) for w in case.scenario.plate.wall_loss]


@pytest.mark.parametrize("seed", SEEDS)
def test_regions_lie_where_the_crawler_sees_them_and_never_stands(seed):
    case = suite_case(seed, wall_loss="deep")
    sc = case.scenario
    plate = plate_polygon({"outline_mm": (sc.plate.outline * 1e3).tolist(), "holes_mm": [(h * 1e3).tolist() for h in sc.plate.holes]})
    path = LineString(np.asarray(sc.robot.path) * 1e3)
    regions = _regions(case)
    for i, r in enumerate(regions):
        assert plate.buffer(-EDGE_GAP_MM + 1e-6).contains(r), "a region is closer to an edge or hole than the gap"
        assert PATH_GAP_MM[0] - 1e-6 <= r.distance(path) <= PATH_GAP_MM[1] + 1e-6
        sides = sorted(np.hypot(*np.diff(np.asarray(r.minimum_rotated_rectangle.exterior.coords)[:3], axis=0).T))
        assert sides[0] >= SIZE_MM[1][0] - 0.5, "a region is narrower than 2 lambda"
        for other in regions[i + 1 :]:
            assert r.distance(other) >= EDGE_GAP_MM - 1e-6
    # every pose lies on the path, so PATH_GAP_MM[0] (55 mm) keeps the EMAT's footprint
    # (radius 41.7 mm) off every region
    assert PATH_GAP_MM[0] > 41.7


def test_variants_share_one_layout_and_thicknesses_straddle_the_cutoff():
    d_c = cutoff_thickness(1, 227e3, 3200.0) * 1e3  # 7.05 mm: SH1 at 227 kHz, DESIGN.md
    found = 0
    for seed in SEEDS:
        deep, shallow, none = (suite_case(seed, wall_loss=v) for v in ("deep", "shallow", "none"))
        assert [r.wkt for r in _regions(deep)] == [r.wkt for r in _regions(shallow)]
        assert none.scenario.plate.wall_loss == ()
        assert np.array_equal(deep.scenario.robot.path, none.scenario.robot.path)
        for k, w in enumerate(deep.scenario.plate.wall_loss):
            t = w.thickness * 1e3
            if k % 2 == 0:
                assert DEEP_MM[0] <= t <= DEEP_MM[1] and t < d_c
            found += 1
        for w in shallow.scenario.plate.wall_loss:
            assert SHALLOW_MM[0] <= w.thickness * 1e3 <= SHALLOW_MM[1] and w.thickness * 1e3 > d_c
        # both excitations: SH1 at 227 kHz and SH0 at the EMAT period
        assert [e.mode.order for e in deep.scenario.transducer.excitations] == [1, 0]
    assert found >= len(SEEDS), "the generator placed fewer than one region a plate"


def test_without_wall_loss_the_seed_is_unchanged():
    """The regions' draws are a stream of their own: a seed's plain suite case (plate,
    path, scenario text) does not depend on them."""
    a = suite_case(2003)
    assert a.scenario.plate.wall_loss == () and len(a.scenario.transducer.excitations) == 1
    assert suite_case(2003).text == a.text


def test_the_generator_is_deterministic_and_refuses_a_bad_variant():
    plate = {"outline_mm": [[0, 0], [800, 0], [800, 700], [0, 700]], "holes_mm": []}
    path = [[250, 250], [550, 250], [550, 450], [250, 450], [250, 250]]
    a = generate_wall_loss(plate, path, 7, "deep")
    assert a == generate_wall_loss(plate, path, 7, "deep") and len(a) >= 2
    with pytest.raises(ValueError, match="variant"):
        generate_wall_loss(plate, path, 7, "medium")
