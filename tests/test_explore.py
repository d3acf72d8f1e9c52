"""``gwmap explore`` (issue 13): the closed loop sees only its scans, keeps the
footprint on the plate, is deterministic, goes where the unseen wall is, honours
the budget, and refuses bad input in one line.

Small plates, 4 mm map cells, first-order images and 10 mm steps keep every case
to a few seconds on the ray model.
"""

import ast
from contextlib import redirect_stderr, redirect_stdout
import dataclasses
import inspect
import io
import json
import math
from pathlib import Path
import textwrap

import numpy as np
import pytest

from gwmap import cli
import gwmap.cli.explore  # noqa: F401  (registers the command until cli/__init__ imports it)
from gwmap.explore import ExploreSettings, SimulatedCrawler, explore, footprint_of
from gwmap.explore import loop as loop_module
from gwmap.explore import planner as planner_module
from gwmap.explore import safety as safety_module
from gwmap.explore.outputs import collisions, explore_headings
from gwmap.scenario import parse_scenario


def _yaml(outline, holes=(), start=(60, 60), second=(80, 60), duration_us=None, model="ray"):
    sim = f"model: {model}, ray_order: 1" + (f", duration_us: {duration_us}" if duration_us else "")
    return textwrap.dedent(
        f"""\
        name: toy
        plate:
          thickness_mm: 10
          outline_mm: {[list(p) for p in outline]}
          holes_mm: {[[list(p) for p in h] for h in holes]}
        transducer: {{mode: SH1, frequency_khz: 227, directions_deg: [0, 45, 90]}}
        robot: {{path_mm: [{list(start)}, {list(second)}], step_mm: 10, heading: along_path}}
        simulation: {{{sim}}}
        mapping: {{resolution_mm: 4}}
        """
    )


def _run(sc, budget, crawler=None, **kw):
    crawler = crawler or SimulatedCrawler(sc, explore_headings(sc))
    settings = ExploreSettings(budget=budget, step=sc.robot.step, **kw)
    return explore(crawler, sc.robot.poses()[0], sc.transducer, sc.mapping, settings, sc.robot.heading), crawler


def _rect(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


PLATE = _rect(0, 0, 300, 240)
HOLE = _rect(170, 120, 210, 160)


@pytest.fixture(scope="module")
def toy():
    return parse_scenario(_yaml(PLATE, [HOLE]))


# --- separation of knowledge ----------------------------------------------------------


def test_the_loop_takes_no_truth():
    """Structure: the loop's arguments name no scenario or plate, and the loop, planner
    and safety modules neither touch a ``.plate`` nor import the scenario or the
    forward models (the world is reached through the crawler only)."""
    assert not {"scenario", "plate"} & set(inspect.signature(explore).parameters)
    for mod in (loop_module, planner_module, safety_module):
        tree = ast.parse(Path(mod.__file__).read_text())
        attrs = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        assert "plate" not in attrs, mod.__name__
        imported = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not any(m.endswith(("scenario", "simulate", "forward")) or ".simulate" in m for m in imported), mod.__name__


class _Swapping:
    """A crawler whose world changes after the first scan (the truth plate is swapped)."""

    def __init__(self, first, then):
        self.first, self.then = first, then
        self.header = first.header
        self.calls = 0

    def scan(self, poses):
        self.calls += 1
        later = self.then.scan(poses)  # both worlds see every pose, so frames number alike
        if self.calls == 1:
            return self.first.scan(poses)
        return later


class _Replay:
    """A crawler that answers with recorded scans, pose by pose (and checks the poses)."""

    def __init__(self, result):
        self.header = result.scans.header
        self.scans, self.n = result.scans, 0

    def scan(self, poses):
        k = len(np.asarray(poses).reshape(-1, 3)) * 3
        part = self.scans.frames(slice(self.n, self.n + k))
        assert np.array_equal(part.poses[::3], np.asarray(poses).reshape(-1, 3)), "the replayed plan asked for other poses"
        self.n += k
        return part


@pytest.mark.slow
def test_plan_changes_only_through_the_scans(toy):
    """Swapping the plate after the start changes the path only where the scans change:
    a replay of the swapped world's scans, with no world behind it, gives that path bit
    for bit, and the original world gives another one."""
    other = parse_scenario(_yaml(PLATE, [_rect(90, 150, 130, 190)]))
    budget = 0.25
    base, _ = _run(toy, budget)
    swapped, _ = _run(toy, budget, _Swapping(SimulatedCrawler(toy, explore_headings(toy)),
                                              SimulatedCrawler(other, explore_headings(other))))  # fmt: skip
    replay, _ = _run(toy, budget, _Replay(swapped))
    assert np.array_equal(replay.poses, swapped.poses)
    assert not np.array_equal(base.poses[: len(swapped.poses)], swapped.poses[: len(base.poses)])
    # the first decision is taken on the first scan alone, which both worlds share
    assert np.array_equal(base.poses[:2], swapped.poses[:2])


# --- safety, determinism, budget ------------------------------------------------------


def _random_plate(seed):
    rng = np.random.default_rng(seed)
    w, h = rng.uniform(260, 340), rng.uniform(220, 300)
    holes = []
    for _ in range(int(rng.integers(1, 3))):
        for _try in range(50):
            s = rng.uniform(20, 50)
            cx, cy = rng.uniform(s, w - s), rng.uniform(s, h - s)
            if math.hypot(cx - 60, cy - 60) < 90 + s or any(abs(cx - a) < (s + b) and abs(cy - c) < (s + b) for a, c, b in holes):
                continue
            if rng.uniform() < 0.5:
                holes.append((cx, cy, s / 2))
            else:  # a triangle: corners the beams see only obliquely
                holes.append((cx, cy, -s / 2))
            break
    polys = []
    for cx, cy, r in holes:
        if r > 0:
            polys.append(_rect(cx - r, cy - r, cx + r, cy + r))
        else:
            polys.append([(cx - r * math.cos(a), cy - r * math.sin(a)) for a in (0.3, 2.4, 4.5)])
    return parse_scenario(_yaml(_rect(0, 0, w, h), polys))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_no_collisions_on_plates_with_holes(seed):
    """0 poses whose true footprint leaves the plate or enters a hole."""
    sc = _random_plate(seed)
    res, _ = _run(sc, 0.3)
    assert len(res.poses) >= 1
    assert collisions(sc.plate, res.poses, sc.transducer) == 0


@pytest.mark.slow
def test_deterministic_bit_for_bit(toy):
    a, _ = _run(toy, 0.12)
    b, _ = _run(toy, 0.12)
    assert np.array_equal(a.poses, b.poses)
    assert np.array_equal(a.scans.samples, b.scans.samples)
    assert a.length == b.length


@pytest.mark.parametrize("budget", [0.037, 0.09])
def test_budget_honoured(toy, budget):
    res, _ = _run(toy, budget)
    assert res.length <= budget + 1e-9
    assert np.all(res.arc <= budget + 1e-9)
    steps = np.hypot(*np.diff(res.path, axis=0).T).sum()
    assert steps == pytest.approx(res.length, abs=1e-9)


def test_a_first_edge_longer_than_the_budget_left_is_cut():
    """A diagonal edge (14.1 mm) with 11 mm of budget left is driven to exactly 11 mm."""
    from types import SimpleNamespace

    plan = planner_module.Plan(np.array([0, 1, 2]), np.array([[0.0, 0.0], [0.01, 0.01], [0.02, 0.02]]),
                               np.full(3, math.pi / 4), 1.0, 0.028)  # fmt: skip
    settings = ExploreSettings(budget=0.3, step=0.01)
    xy, _, states = loop_module._leg(plan, settings, SimpleNamespace(length=0.289), None)
    assert np.hypot(*np.diff(xy, axis=0).T).sum() == pytest.approx(0.011, abs=1e-12)
    assert states[-1] == -1


@pytest.mark.slow
def test_known_best_move_goes_to_see_the_unseen_wall():
    """A strip 600 mm long and 120 mm wide: the window (300 us, ~320 mm of range) does
    not reach the far end wall from the start (530 mm away), every other wall echoes
    at once. The loop drives towards it and maps it (within 10 mm)."""
    sc = parse_scenario(_yaml(_rect(0, 0, 600, 120), start=(70, 60), second=(90, 60), duration_us=300))
    res, _ = _run(sc, 0.4)
    assert res.poses[-1, 0] > 0.28, "did not drive towards the unseen wall"
    occ = res.checkpoints[-1].result.occupancy
    cells = occ.grid.cell_centres()[occ.probability > 0.65]
    assert np.any(np.abs(cells[:, 0] - 0.6) < 0.01), "the far wall is not in the map"


@pytest.mark.slow
@pytest.mark.parametrize("start", [(54, 54), (54, 120)])
def test_leaves_a_tight_start(start):
    """Put down 54 mm from two walls (a corner) or one, the footprint's corner radius
    grown by the margin (47.9 mm) leaves no room to turn in place until the scans have
    certified more: the first plans that turn fail their check. The robot must still
    leave the start (the state it believes it is in changes only with a verified turn;
    a plan that cannot be verified falls back to one through certified states) and
    never leave the plate."""
    sc = parse_scenario(_yaml(PLATE, start=start, second=(start[0] + 20, start[1])))
    res, _ = _run(sc, 0.15)
    assert res.length >= 0.1, f"drove {res.length * 1e3:.0f} mm of 150 ({res.stop_reason})"
    assert collisions(sc.plate, res.poses, sc.transducer) == 0


def test_own_track_holds_no_wall_and_stays_trusted(toy):
    """A phantom wall mapped across the robot's own footprint is impossible (it stood
    there): it is dropped. A real wall 3 mm beside the footprint takes the cells within
    the margin of it, except the footprint the robot stood on with its margin, which
    it was verified with: the way back stays open."""
    from types import SimpleNamespace
    from gwmap.geometry import GridSpec

    grid = GridSpec((0.0, 0.0), 1e-3, (200, 200))
    fp = footprint_of(toy.transducer)
    pose = np.array([[0.1, 0.1, 0.0]])
    prob = np.full(grid.shape, 0.5)
    prob[100, 80:120] = 0.9  # across the footprint: a phantom
    wall_x = int(round((0.1 + fp.radius + 3e-3) * 1e3))
    prob[:, wall_x] = 0.9  # beside it: a wall the robot may not approach
    result = SimpleNamespace(occupancy=SimpleNamespace(grid=grid, probability=prob))
    stood = safety_module.stood_on(grid, pose, fp)
    walls = safety_module.near_walls(result, 5e-3, stood)
    assert not walls[95:106, 85:116].any(), "the phantom across the footprint was kept"
    assert walls[:, wall_x].all() and walls[10, wall_x - 5]
    assert safety_module.near_walls(result, 5e-3)[100, 100], "without the track the phantom is a wall"
    kn = safety_module.Knowledge(grid, fp, 5e-3, math.radians(35), 1.5e-3, 0.06, 0.06, walls)
    trusted = np.zeros(grid.shape, bool)
    safety_module.add_pose(trusted, kn, pose[0], np.array(fp.directions), np.full((3, 2), np.nan))
    assert (trusted & walls).any(), "the case is vacuous: no trusted cell near the wall"
    assert safety_module.pose_is_safe(trusted, grid, pose[0], fp.grown(5e-3)), "the pose stood on is no longer safe"


# --- the command --------------------------------------------------------------------


def invoke(*args):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def _one_line_error(rc, err):
    assert rc == 2, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "Traceback" not in err


@pytest.mark.parametrize("budget", ["0", "-5", "nan"])
def test_bad_budget_is_one_line(tmp_path, budget):
    p = tmp_path / "s.yaml"
    p.write_text(_yaml(PLATE, [HOLE]))
    rc, _, err = invoke("explore", p, "--out", tmp_path / "o", "--budget-mm", budget)
    _one_line_error(rc, err)
    assert "--budget-mm" in err


@pytest.mark.parametrize("start", [(190, 140), (-20, 60)], ids=["in a hole", "off the plate"])
def test_bad_start_is_one_line(tmp_path, start):
    p = tmp_path / "s.yaml"
    p.write_text(_yaml(PLATE, [HOLE], start=start, second=(start[0] + 20, start[1])))
    rc, _, err = invoke("explore", p, "--out", tmp_path / "o", "--budget-mm", "50")
    _one_line_error(rc, err)
    assert "robot.path_mm" in err


@pytest.mark.slow
def test_command_writes_the_run_and_explore_files(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(_yaml(PLATE, [HOLE]))
    out = tmp_path / "o"
    rc, stdout, err = invoke("explore", p, "--out", out, "--budget-mm", "60")
    assert rc == 0, err
    for name in ("scans.h5", "map.npz", "map.yaml", "map.pgm", "metrics.json", "report.md", "path.csv", "explore.png",
                 "explore.gif", "explore.json", "scenario.yaml"):  # fmt: skip
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["path_length_mm"] <= 60 + 1e-6
    assert m["collisions"] == 0
    assert set(m["fixed_path"]) >= {"edge_f1", "edge_f1_observable", "path_length_mm"}
    assert set(m["edge_f1_at_equal_length"]) >= {"explore", "fixed_path", "length_mm"}
    rows = (out / "path.csv").read_text().splitlines()
    # a pose driven over twice repeats its frames bit for bit (no noise): the data
    # checks drop the repeats as duplicates, path.csv lists every scanned pose
    scanned = m["n_scans"] + m["frames_skipped"].get("duplicate", 0)
    assert rows[0] == "pose,x_mm,y_mm,heading_deg,arc_mm" and len(rows) - 1 == scanned // 3
    # nothing the user made is overwritten without --overwrite
    rc, _, err = invoke("explore", p, "--out", out, "--budget-mm", "60")
    _one_line_error(rc, err)


def test_footprint_matches_the_scenario_validation(toy):
    """The footprint is the one scenario validation checks: half-length max(N p/2, s) +
    0.5 mm, half-width aperture / 2 (gwmap.scenario._check_footprints)."""
    fp = footprint_of(toy.transducer)
    emat = toy.transducer.emat
    assert fp.half_length == pytest.approx(max(emat.length / 2, emat.receiver_offset) + 0.5e-3)
    assert fp.half_width == pytest.approx(emat.aperture / 2)
    assert dataclasses.replace(fp).directions == toy.transducer.directions
