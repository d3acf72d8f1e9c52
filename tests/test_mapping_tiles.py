"""Tiled mapping (issue #15, item 3): the map summed tile by tile is the whole-grid map
bit for bit, and a tile is handed only the frames that can reach it."""

import dataclasses
import json

import numpy as np
import pytest

from gwmap.estimation import estimate_echoes
from gwmap.geometry import GridSpec
from gwmap.mapping.sensor_model import build_map
from gwmap.mapping.tiles import frame_reach, tile_frames
from gwmap.probe import ProbePhysics
from gwmap.scans import read_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire

#: a small plate with a hole, looped round by the robot, ray model: walls in every
#: direction, echoes past the hole (multiples) for the occlusion pass to drop
SCENARIO = {
    "name": "tiles",
    "material": {"density_kg_m3": 7900, "longitudinal_velocity_m_s": 5900, "shear_velocity_m_s": 3200},
    "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [400, 0], [400, 360], [0, 360]],
              "holes_mm": [[[170, 150], [230, 150], [230, 210], [170, 210]]]},
    "transducer": {"mode": "SH1", "frequency_khz": 227, "cycles": 7, "magnet_rows": 6, "aperture_mm": 20,
                   "receiver_offset_mm": 40, "directions_deg": [0, 60, 120]},
    "robot": {"path_mm": [[80, 80], [320, 80], [320, 280], [80, 280], [80, 80]], "step_mm": 10, "heading": "along_path"},
    "simulation": {"model": "ray", "duration_us": "auto", "noise_snr_db": None, "seed": 0},
    "mapping": {"resolution_mm": 4},
}  # fmt: skip


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    sc = parse_scenario(json.dumps(SCENARIO))  # JSON is YAML
    path = tmp_path_factory.mktemp("tiles") / "scans.h5"
    acquire(sc, path)
    scans = read_scans(path)
    return sc, scans, ProbePhysics.from_header(scans.header, sc.transducer)


@pytest.mark.parametrize("model", ["paper", "tangent", "delay"])
@pytest.mark.parametrize("passes", [1, 2])
def test_tiled_map_is_the_whole_grid_map_bit_for_bit(survey, model, passes):
    """Tiles of 16 cells (many tiles, every beam crossing seams; 13: ragged edge tiles)
    give the untiled map's bits, with the occlusion passes on, summed on 1, 2 or 3
    threads (each tile writes only its own cells)."""
    sc, scans, probe = survey
    mp = dataclasses.replace(sc.mapping, sensor_model=model, occlusion=True, occlusion_passes=passes)
    est = estimate_echoes(scans, probe, mp)
    args = (est, scans.probe_positions, scans.probe_angles, probe.directivity, mp, probe.max_range)
    whole = build_map(*args, tile=None).log_odds
    assert min(whole.shape) > 4 * 16
    assert np.count_nonzero(whole > 0) > 50 and np.count_nonzero(whole < 0) > 500  # walls and free space
    for tile, threads in ((16, 1), (16, 2), (13, 3)):
        tiled = build_map(*args, tile=tile, threads=threads).log_odds
        assert tiled.dtype == np.float64
        assert np.array_equal(tiled, whole), (tile, threads, np.count_nonzero(tiled != whole))
        assert np.array_equal(np.signbit(tiled), np.signbit(whole))


def test_occlusion_pass_drops_arcs_in_the_tiled_map(survey):
    """The occlusion pass changes the map (so the test above compares the pass, not a no-op)."""
    sc, scans, probe = survey
    maps = {}
    for occ in (True, False):
        mp = dataclasses.replace(sc.mapping, sensor_model="paper", occlusion=occ)
        est = estimate_echoes(scans, probe, mp)
        maps[occ] = build_map(est, scans.probe_positions, scans.probe_angles, probe.directivity, mp, probe.max_range,
                              tile=16).log_odds  # fmt: skip
    assert np.count_nonzero(maps[True] != maps[False]) > 10


def test_a_tile_lists_only_the_frames_that_reach_it():
    """64 x 64 cells of 1 cm in 4 x 4 tiles of 16: a frame near the lower-left corner with
    5 cm reach is listed in the four tiles its box (grown by BOX_PAD cells) meets, one at
    the upper-right corner in that tile alone, one of unknown reach in every tile, and
    each tile keeps its frames in acquisition order."""
    grid = GridSpec((0.0, 0.0), 0.01, (64, 64))
    px = np.array([0.56, 0.08, 0.30, 0.57])
    py = np.array([0.56, 0.08, 0.30, 0.58])
    reach = np.array([0.03, 0.05, np.inf, 0.02])
    starts, order = tile_frames(grid, 16, px, py, reach)
    lists = {(t // 4, t % 4): order[starts[t]:starts[t + 1]].tolist() for t in range(16)}
    assert lists[0, 0] == lists[0, 1] == lists[1, 0] == lists[1, 1] == [1, 2]
    assert lists[3, 3] == [0, 2, 3]
    for t in set(lists) - {(0, 0), (0, 1), (1, 0), (1, 1), (3, 3)}:
        assert lists[t] == [2]


def test_frame_reach_covers_every_echo_and_the_empty_side():
    rng = np.array([[[0.1, 0.3], [0.2, 0.0]], [[0.0, 0.0], [0.0, 0.0]], [[np.nan, 0.0], [0.1, 0.0]]])
    count = np.array([[2, 1], [0, 0], [1, 1]])
    np.testing.assert_allclose(frame_reach(rng, count, 0.002, 0.5, False), [0.302, 0.0, np.inf])
    np.testing.assert_allclose(frame_reach(rng, count, 0.002, 0.5, True), [0.302, 0.5, np.inf])
