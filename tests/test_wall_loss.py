"""The wall-loss layer (issue 12): classification of reflectors by their SH1 and SH0
echoes, the layer, its metrics and outputs.

Physics reference: the scalar plate model's step coefficients (DESIGN.md section 3,
:mod:`gwmap.physics.steps`): an edge reflects both modes fully, a region below SH1's
cutoff reflects SH1 fully and SH0 by R0 = (d1 - d2) / (d1 + d2), a shallow one both partly.
"""

import numpy as np
import pytest
import yaml

from gwmap.export import read_nav2
from gwmap.pipeline import run
from gwmap.ranging import Echoes
from gwmap.scenario import parse_scenario
from gwmap.wall_loss import EDGE, PARTIAL, WALL_LOSS, classify_echoes, fill_regions, sh0_thickness

D1, DC = 10e-3, 7.05e-3


def _echoes(r1, ranges):
    """Synthetic SH1 echoes, amplitude |R1| times a straight edge's 0.25 / sqrt(2 R)."""
    ranges = np.asarray(ranges, float)
    a = np.asarray(r1, float) * 0.25 / np.sqrt(2 * ranges)
    k = len(a)
    return Echoes(np.arange(k), np.ones(k, np.int8), ranges, a, np.zeros(k, np.int64), k)


def test_classification_on_synthetic_echoes():
    # ten edges (both modes fully), wall loss 10 -> 5 mm (SH1 1, SH0 1/3), shallow 10 -> 8.5 mm
    # (SH1 0.198, SH0 0.081: steps.step_reflection), the SH0 channel 0.9 times as sensitive
    rng = np.random.default_rng(0)
    R = rng.uniform(0.1, 0.5, 16)
    r1 = np.r_[np.ones(10), np.ones(3), np.full(3, 0.198)]
    r0 = np.r_[np.ones(10), np.full(3, 1 / 3), np.full(3, 0.081)]
    e = _echoes(r1, R)
    c = classify_echoes(e, 0.9 * r0 * 0.25 / np.sqrt(2 * R), D1, DC)
    assert list(c.label) == [EDGE] * 10 + [WALL_LOSS] * 3 + [PARTIAL] * 3
    # kappa, the edges' ratio, within 1 %; the thickness from R0 within 0.1 mm
    assert c.kappa == pytest.approx(0.9, rel=0.01)
    assert np.allclose(c.thickness[10:13], 5e-3, atol=1e-4)


def test_attachment_is_a_feature_not_wall_loss():
    # a welded attachment 10 -> 20 mm: SH1 R -0.45, SH0 R -0.333 (steps.step_reflection);
    # its echoes, among a plate's edges, are features (edge class), never wall loss
    R = np.linspace(0.15, 0.45, 14)
    r1 = np.r_[np.ones(10), np.full(4, 0.450)]
    r0 = np.r_[np.ones(10), np.full(4, 0.333)]
    c = classify_echoes(_echoes(r1, R), r0 * 0.25 / np.sqrt(2 * R), D1, DC)
    assert WALL_LOSS not in c.label[10:]
    assert np.all(c.ratio[10:] == pytest.approx(0.333 / 0.450, rel=0.01))


def test_sh0_thickness_inverts_the_step():
    d2 = np.array([1e-3, 3e-3, 5e-3, 7e-3])
    assert np.allclose(sh0_thickness((D1 - d2) / (D1 + d2), D1), d2, rtol=1e-12)


def test_fill_regions_closed_contour_and_stray_cells():
    b = np.zeros((60, 60), bool)
    b[10, 10:41] = b[40, 10:41] = b[10:41, 10] = b[10:41, 40] = True  # a 60 mm square at 2 mm
    b[55, 55] = True  # one stray cell: dropped (shorter than lambda / 2)
    reg = fill_regions(b, 2e-3, 20e-3)
    assert reg.max() == 1 and reg[25, 25] == 1 and reg[55, 55] == 0
    assert abs((reg > 0).sum() - 31 * 31) <= 31


BASE = """
name: wl-test
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [460, 0], [460, 420], [0, 420]]
{extra}
transducer: {{excitations: [{{mode: SH1, frequency_khz: 227}}, {{mode: SH0, frequency_khz: auto}}], directions_deg: [0, 90]}}
robot: {{path_mm: [[130, 140], [330, 140]], step_mm: 10, heading: along_path}}
simulation: {{model: ray, ray_order: 1}}
mapping: {{resolution_mm: 2}}
"""
DEEP = "  wall_loss: [{polygon_mm: [[150, 250], [310, 250], [310, 320], [150, 320]], thickness_mm: 5}]"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, extra in (("clean", ""), ("deep", DEEP)):
        d = tmp_path_factory.mktemp(name)
        sc = parse_scenario(BASE.format(extra=extra))
        out[name] = (d, run(sc, d, figures=name == "deep")[0])
    return out


def test_plate_without_wall_loss_flags_nothing(runs):
    d, m = runs["clean"]
    assert m["wall_loss_regions"] == 0 and m["wall_loss_false_regions"] == 0
    assert m["wall_loss_flagged"] == []
    assert not np.load(d / "map.npz")["wall_loss_regions"].any()


def test_deep_region_is_flagged_and_ignored_by_the_edge_metrics(runs):
    _, m = runs["deep"]
    _, clean = runs["clean"]
    assert m["wall_loss_regions"] == 1 and m["wall_loss_detection_rate"] == 1.0
    assert m["wall_loss_false_regions"] == 0
    # thickness from the SH0 ratio within the issue's +-1 mm
    assert m["wall_loss_thickness_error_mm"] is not None and m["wall_loss_thickness_error_mm"] <= 1.0
    # a regression floor for the edge layer beside a deep region: measured 0.889 on
    # 2026-12-15 (0.907 before the echoes' evidence was shared over their arcs: the top
    # edge, seen past the region by few looks, no longer reaches occupied), minus 0.08
    assert m["edge_precision"] >= 0.80 and clean["edge_precision"] >= 0.85


def test_edge_metrics_ignore_a_wall_loss_boundary():
    """Occupied cells on a wall-loss region's boundary are neither hits nor false
    positives of the edge measures (``gwmap.metrics.ignore_near``); cells on the
    plate's edge count, and a stray cell far from both is a false positive."""
    import shapely.geometry as sg

    from gwmap.evaluate import edge_metrics
    from gwmap.geometry import GridSpec
    from gwmap.mapping.grid import OccupancyMap
    from gwmap.metrics import ignore_near

    res = 2e-3
    grid = GridSpec((0.0, 0.0), res, (100, 100))  # 0.2 m square
    lo = np.zeros(grid.shape)
    lo[1, 10:90] = 3.0  # on the plate's edge y = 0 (cell centres at y = 3 mm)
    lo[50, 30:70] = 3.0  # on the region's lower face y = 0.1 m
    lo[80, 80] = 3.0  # a stray cell
    occ = OccupancyMap(lo, grid)
    plate = sg.box(0.0, 0.0, 0.2, 0.2).boundary
    region = [[(0.05, 0.1), (0.15, 0.1), (0.15, 0.14), (0.05, 0.14)]]
    kept = edge_metrics(ignore_near(occ, region, plate, 5e-3), plate)
    naive = edge_metrics(occ, plate)
    assert kept["n_occupied"] == 81 and kept["edge_precision"] == pytest.approx(80 / 81)
    assert naive["n_occupied"] == 121 and naive["edge_precision"] == pytest.approx(80 / 121)


def test_outputs_exist_and_load(runs):
    d, _ = runs["deep"]
    grid = read_nav2(d / "wall_loss.yaml")
    z = np.load(d / "map.npz")
    flagged = z["wall_loss_regions"] > 0
    assert flagged.any() and z["wall_loss_probability"].shape == flagged.shape
    occ = grid[0] if isinstance(grid, tuple) else grid
    assert np.asarray(getattr(occ, "probability", occ)).shape == flagged.shape
    assert (d / "map.png").is_file() and "## Wall loss" in (d / "report.md").read_text()
    assert yaml.safe_load((d / "wall_loss.yaml").read_text())["image"] == "wall_loss.pgm"
