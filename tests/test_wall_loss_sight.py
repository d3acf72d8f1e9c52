"""A wall-loss region lies on the plate (``gwmap.wall_loss.sight``).

Physics reference: a free edge reflects an SH wave fully (the zero-traction face of
DESIGN.md section 3; |R| = 1 in tests/test_fdtd.py), so nothing beyond it sends an
echo back to the robot: a region's cells behind a mapped edge, as the poses that
heard the region look, are not plate. Geometry only here, exact on the cell lattice.
"""

import numpy as np

from gwmap.geometry import GridSpec
from gwmap.wall_loss.layer import _on_plate
from gwmap.wall_loss.sight import blocking_walls, visible_cells

RES = 2e-3
GRID = GridSpec((0.0, 0.0), RES, (100, 100))  # 0.2 m square


def _wall_at_row(row):
    w = np.zeros(GRID.shape, bool)
    w[row, :] = True
    return w


def test_cells_behind_a_wall_are_hidden_and_cells_before_it_seen():
    block = _wall_at_row(60)  # a wall along y = 121 mm
    pose = np.array([[0.1, 0.02]])
    cells = np.array([[40, 50], [58, 50], [62, 50], [80, 50], [90, 10]])
    seen = visible_cells(cells, pose, block, GRID)
    # rows 40 and 58 lie before the wall; 62, 80 and 90 behind it (row 62 is two cells
    # past the wall: only the cell and its eight neighbours never block)
    assert seen.tolist() == [True, True, False, False, False]


def test_a_second_pose_past_the_wall_sees_what_the_first_cannot():
    block = _wall_at_row(60)
    poses = np.array([[0.1, 0.02], [0.1, 0.19]])
    cells = np.array([[80, 50], [40, 50]])
    assert visible_cells(cells, poses, block, GRID).all()
    assert not visible_cells(cells[:1], poses[:1], block, GRID).any()


def test_a_diagonal_wall_of_corner_touching_cells_is_not_slipped_through():
    # 8-connected: each wall cell touches the next only at a corner (a line drawn
    # with one cell per column); a line may pass exactly through those corners
    for slope in (1.0, 0.5):
        block = np.zeros(GRID.shape, bool)
        for k in range(100):
            block[int(k * slope), k] = True
        pose = np.array([[0.19, 0.01]])  # below the wall
        iy, ix = np.mgrid[0:100, 0:100]
        cells = np.stack([iy.ravel(), ix.ravel()], 1)
        seen = visible_cells(cells, pose, block, GRID)
        above = cells[:, 0] > slope * cells[:, 1] + 3
        assert not seen[above].any(), slope


def test_a_diagonal_wall_one_cell_thick_is_not_slipped_through():
    # a 4-connected staircase wall (what rasterising a line gives) along the diagonal
    block = np.zeros(GRID.shape, bool)
    for k in range(99):
        block[k, k] = block[k + 1, k] = True
    pose = np.array([[0.15, 0.05]])  # below the diagonal (x > y)
    iy, ix = np.mgrid[0:100:3, 0:100:3]
    cells = np.stack([iy.ravel(), ix.ravel()], 1)
    seen = visible_cells(cells, pose, block, GRID)
    above = cells[:, 0] > cells[:, 1] + 3  # beyond the wall and clear of its cells' neighbours
    assert not seen[above].any()
    assert seen[cells[:, 1] > cells[:, 0] + 2].all()


def test_the_regions_own_face_does_not_block_its_interior():
    # the face (boundary) at row 50 was also mapped occupied by echoes called edges:
    # within lambda / 2 of the boundary it is the face, not a wall
    walls = _wall_at_row(50) | _wall_at_row(80)
    boundary = np.zeros(GRID.shape, bool)
    boundary[50, 40:60] = True
    block = blocking_walls(walls, boundary, 20e-3, RES)
    assert not block[50, 35:65].any() and block[50, :35].all() and block[50, 65:].all() and block[80].all()


def test_on_plate_clips_a_region_at_the_edge_behind_it_and_keeps_the_rest():
    regions = np.zeros(GRID.shape, np.int32)
    regions[50:90, 40:60] = 1  # grown away from the robot through the edge at row 70
    boundary = np.zeros(GRID.shape, bool)
    boundary[50, 40:60] = True
    walls = _wall_at_row(70)
    positions = np.array([[0.1, 0.02], [0.11, 0.02]])
    frames = np.array([0, 1, 1])
    lab = np.array([1, 1, 0])  # echoes on region 1: frames 0 and 1
    out = _on_plate(regions, lab, boundary, walls, positions, frames, GRID, 20e-3)
    # the plate side, the edge's own row 70 and row 71 (a line reaching it through row
    # 70 meets the wall only as the cell's neighbour): one cell of tolerance
    assert out[50:72, 40:60].all()
    assert not out[72:90, 40:60].any()  # beyond the edge
    assert out.sum() == 22 * 20


def test_face_core_keeps_the_face_and_drops_an_arcs_tail():
    """Half the face's peak marks its ends (``gwmap.wall_loss.layer.face_cores``): a
    face of 20 cells heard by 6 looks, its end cells by 3 (one side's looks only), and
    an arc's tail running on 15 cells past it with 1-2 looks."""
    from gwmap.wall_loss.layer import face_cores

    v = np.zeros((40, 60))
    v[20, 10:30] = 6.0
    v[20, 10] = v[20, 29] = 3.0
    v[20, 30:45] = np.r_[2.0, 2.0, np.ones(13)]
    faces = (v > 0).astype(np.int32)  # one face, region 1
    core = face_cores(faces, v)
    assert core[20, 10:30].all() and not core[20, 30:45].any() and core.sum() == 20


def test_fill_regions_reports_each_regions_own_face():
    """``faces`` marks each region's own boundary cells, not those of another piece its
    hull takes in (an open corner's hull round a second, shorter face)."""
    from gwmap.wall_loss.layer import fill_regions

    b = np.zeros((80, 80), bool)
    b[10, 10:61] = b[10:61, 10] = True  # an open contour: two 100 mm faces at a corner
    b[25, 20:28] = True  # a 16 mm face inside its hull, 20 mm from it (not joined)
    faces = np.zeros(b.shape, np.int32)
    reg = fill_regions(b, RES, 20e-3, set(), faces)
    assert reg[25, 24] == 1 and reg[30, 30] == 1  # inside the corner's hull
    assert (faces[10, 10:61] == 1).all() and (faces[10:61, 10] == 1).all() and (faces[25, 20:28] == 2).all()
    assert ((faces > 0) == b).all()


def test_on_plate_drops_a_region_whose_face_lies_behind_an_edge():
    """A multiple's arc placed beyond the wall it bounced off: its face and its hull lie
    past the mapped edge, so the region goes, and its echoes with it."""
    regions = np.zeros(GRID.shape, np.int32)
    regions[80:95, 40:60] = 1
    faces = np.zeros(GRID.shape, np.int32)
    faces[80, 40:60] = 1  # 20 mm past the edge: more than lambda / 2, so not its own face
    lab = np.array([1, 1, 1])
    out = _on_plate(regions, lab, faces, _wall_at_row(70), np.array([[0.1, 0.02]]), np.zeros(3, np.int64), GRID, 20e-3)
    assert not out.any() and not lab.any()


def test_shape_open_keeps_a_region_whose_core_lies_inside_an_earlier_one():
    """Re-hulling from the core never leaves a region that passed MIN_ECHOES empty."""
    from gwmap.wall_loss.layer import _shape_open

    regions = np.zeros(GRID.shape, np.int32)
    regions[10:63, 10:61] = 1
    regions[40:50, 70:90] = 2  # the part of region 2 outside region 1
    faces = np.zeros(GRID.shape, np.int32)
    faces[12, 10:60] = faces[12:62, 10] = 1  # an open corner: its core's hull covers row 30, cols 10-42
    faces[30, 20:30] = 2  # region 2's own face (its core), inside region 1's hull
    out = _shape_open(regions, {1, 2}, faces, faces > 0, GRID)
    assert (out == 2).sum() == (regions == 2).sum()  # kept whole, not emptied
    assert (out == 1).any()
