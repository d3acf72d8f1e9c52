"""Free space only where a wave is known to have travelled (gwmap.mapping.sight).

A cell is free only on the sight line of a mapped echo: from the EMAT along the
echo's bearing, short of its range by the occlusion margin and of any mapped wall.
The hand-made survey is ``tests/test_mapping.py``'s: poses along y = 0, wave axis +y,
a wall at y = 200 mm seen at normal incidence on the + side, nothing on the - side.
"""

import math

import numpy as np
import shapely

from gwmap.evaluate import free_metrics
from gwmap.mapping.grid import FREE_P, GridSpec, OccupancyMap
from gwmap.mapping.sensor_model import _occlusion_margin
from gwmap.mapping.sight import sight_mask
from gwmap.settings import MappingConfig

from test_mapping import EMAT, _map, _wall_survey

WALL = 0.200


def _wall_map(rule):
    echoes, positions, poses, angles = _wall_survey(WALL)
    cfg = MappingConfig(free_space=rule)
    grid = GridSpec.covering(0.0, -0.45, 0.7, 0.45, cfg.resolution)
    occ = _map(echoes, positions, angles, poses, cfg, delays=np.full(len(echoes.range), 2 * EMAT.receiver_offset),
               grid=grid, max_range=0.4)  # fmt: skip
    return occ, cfg, positions


def test_free_cells_lie_between_the_path_and_the_wall_it_saw():
    """Under ``sight`` every free cell lies on the + side short of the wall by the
    occlusion margin (2 arc widths + 2 cells), within the poses' span widened by each
    line's half-width (half the 5 mm step) and a cell;
    the side that returned nothing is unknown, and the cells beyond the wall too.
    The ``beam`` rule marks the silent side free to the detectable range (0.4 m):
    what ``sight`` removes. The occupied cells are the same under both rules."""
    occ, cfg, positions = _wall_map("sight")
    beam, _, _ = _wall_map("beam")
    c = occ.grid.cell_centres()
    free = occ.probability < FREE_P
    margin = _occlusion_margin(cfg, occ.grid)
    res = cfg.resolution
    assert free.sum() > 1000
    assert np.all(c[free][:, 1] > -1.5 * res)
    assert np.all(c[free][:, 1] < WALL - margin + res)
    x0, x1 = positions[:, 0].min(), positions[:, 0].max()
    half = 0.5 * 0.005
    assert np.all((c[free][:, 0] > x0 - half - 1.5 * res) & (c[free][:, 0] < x1 + half + 1.5 * res))
    # in the strip the path swept towards the wall (away from the lines' ends) the rule
    # takes nothing away: its cells are free exactly where the binned evidence says so
    strip = (c[..., 0] > x0 + 0.01) & (c[..., 0] < x1 - 0.01) & (c[..., 1] > 0.01) & (c[..., 1] < WALL - margin - 0.01)
    np.testing.assert_array_equal(free[strip], beam.probability[strip] < FREE_P)
    assert np.mean(free[strip]) > 0.8
    silent = c[..., 1] < -0.02
    assert np.mean(beam.probability[silent & (c[..., 1] > -0.35)] < FREE_P) > 0.2  # not vacuous
    assert not np.any(free[silent])
    np.testing.assert_array_equal(occ.probability > 0.65, beam.probability > 0.65)


def test_a_sight_line_stops_at_the_first_mapped_wall():
    """A line meeting an occupied cell marks nothing beyond it, on any of its offsets."""
    grid = GridSpec.covering(-0.05, -0.01, 0.05, 0.3, 0.002)
    pos, ang = np.zeros((1, 2)), np.array([math.pi / 2])
    rng, count = np.full((1, 2, 1), 0.25), np.array([[0, 1]])
    win = np.array([-0.01, 0.01, -0.01, 0.01])[None, None, None, :].repeat(2, axis=1)
    c = grid.cell_centres()
    wall = (np.abs(c[..., 1] - 0.1) < 0.002) & (np.abs(c[..., 0]) < 0.02)
    open_ = sight_mask(grid, pos, ang, rng, count, win, np.zeros(grid.shape, bool), stop=0.01)
    shut = sight_mask(grid, pos, ang, rng, count, win, wall, stop=0.01)
    assert open_[c[..., 1] > 0.15].sum() > 0 and open_[c[..., 1] > 0.241].sum() == 0
    assert shut[c[..., 1] > 0.1].sum() == 0 and shut[c[..., 1] < 0.09].sum() > 0
    # an empty window (bearing fitted outside the beam) and a NaN one draw nothing
    for w in ((math.pi, -math.pi, math.pi, -math.pi), (math.nan,) * 4):
        none = np.array(w)[None, None, None, :].repeat(2, axis=1)
        assert sight_mask(grid, pos, ang, rng, count, none, np.zeros(grid.shape, bool), stop=0.01).sum() == 0


def test_free_metrics_count_cells_on_the_solid_plate():
    """A 100 x 100 mm plate with a 20 x 20 mm hole on a grid of 2 mm cells: free on the
    left half of the grid (half of it off the plate, the hole's left half included)."""
    grid = GridSpec.covering(-0.05, 0.0, 0.15, 0.1, 0.002)
    c = grid.cell_centres()
    lo = np.where(c[..., 0] < 0.05, -3.0, 0.0)
    hole = [(0.04, 0.04), (0.06, 0.04), (0.06, 0.06), (0.04, 0.06)]
    solid = shapely.Polygon([(0, 0), (0.1, 0), (0.1, 0.1), (0, 0.1)], [hole])
    m = free_metrics(OccupancyMap(lo, grid), solid)
    free_on = 0.05 * 0.1 - 0.01 * 0.02  # free area on the solid plate [m^2]
    assert abs(m["free_precision"] - free_on / (0.1 * 0.1)) < 1e-9  # the free cells cover 100 x 100 mm
    assert abs(m["free_recall"] - free_on / solid.area) < 1e-9
    assert free_metrics(OccupancyMap(np.zeros(grid.shape), grid), solid)["free_precision"] is None
