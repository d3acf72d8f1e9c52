"""The ``wall_loss`` map layer: boundary evidence of the wall-loss echoes, regions
filled from it, and each region's remaining thickness.

Steps:

1. Every classified echo votes for the cells on its range arc (width the map's
   arc width, bearings inside its range-rate window: the specular point moves
   with the robot, :mod:`gwmap.estimation.bearing`), one vote per echo and cell,
   by class (:func:`class_votes`). A cell is on a wall-loss boundary where
   wall-loss echoes outnumber the other classes' echoes and it holds at least
   half the wall-loss votes of its lambda neighbourhood (the ridge of the arcs,
   not their smear); a face is a chain of looks, each seeing its own specular
   point, so a region (step 2) needs :data:`MIN_ECHOES` echoes. Only occupied
   evidence: a look that saw no wall loss says nothing about the cells it did
   not reach.
2. Boundary cells closer than half a wavelength are joined (binary closing by
   lambda / 2: the echoes of one straight face arrive as fragments between
   corners), then each connected piece is filled: a closed contour by its
   interior (``binary_fill_holes``), an open one (a region seen from one side)
   by the convex hull of its face's core (the cells with half the face's peak
   votes, :func:`face_cores`: its ends, not an arc's tail past them; whether it is
   a region at all is the whole piece's to say), grown away from the poses that
   saw it by the region's width
   from SH0's far-face echo (:func:`_extrude`): this assumes compact (convex)
   regions of corrosion, no deeper than their face is long.
   Pieces shorter than lambda / 2 are dropped (one stray arc crossing).
   A region's cells behind a mapped edge, as the poses that heard it look, are
   not plate and are dropped (:mod:`gwmap.wall_loss.sight`); so is a region whose
   whole face lies behind one.
3. A region's remaining thickness is the median of its echoes' SH0 estimates
   (:func:`gwmap.wall_loss.classify.sh0_thickness`), bounded above by d_c.

The layer's probability is, on a boundary cell, the share of its looks that say
wall loss, ``v_wl / (v_all + 1)`` (never above 0.5 off the regions), and inside
a region the median of its boundary cells': the probability that the cell's
remaining thickness is below d_c.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import ndimage
import shapely
from shapely.geometry import MultiPoint

from ..mapping.grid import OccupancyMap
from .classify import CLASS_NAMES, EDGE, PARTIAL, WALL_LOSS
from .sight import blocking_walls, visible_cells

__all__ = ["WallLossLayer", "WallLossRegion", "wall_loss_layer", "fill_regions", "edge_map", "OCCUPIED_P"]

#: nav2's occupied threshold: a flagged cell
OCCUPIED_P = 0.65
#: wall-loss echoes a region needs: fitted on the suite-like plates of the tune
#: split (seeds 1000-1005, README "Wall loss"): 3 gave 3 false regions on 12
#: plates, 4 and 5 gave 2, 6 gave 1 with every region found, 8 none but missed one.
#: A face seen at a 10 mm step from one leg gives about one echo per 10 mm per
#: direction that sees it, so a region needs a face of about 2 lambda (40 mm) seen
#: in two directions, or 60 mm in one
MIN_ECHOES = 6
#: quantile of a region's far-face widths taken as its width: a later reflector can
#: stand in for a missed far face, an earlier one cannot (the lower quartile; the
#: median was no better on the suite's tune split, README "Wall loss")
WIDTH_QUANTILE = 0.25


@dataclass(frozen=True)
class WallLossRegion:
    """One flagged region.

    Attributes
    ----------
    label : int  its value in ``WallLossLayer.regions``
    area : float  [m^2]
    centroid : (float, float)  [m]
    thickness : float  estimated remaining thickness [m] (NaN: no estimate)
    thickness_bound : float  upper bound [m]: SH1's cutoff thickness d_c, or lower from the band
        (:func:`gwmap.wall_loss.spectrum.thickness_bound`)
    n_echoes : int  wall-loss echoes whose range falls on its boundary
    probability : float  median boundary probability
    """

    label: int
    area: float
    centroid: tuple
    thickness: float
    thickness_bound: float
    n_echoes: int
    probability: float


@dataclass(frozen=True)
class WallLossLayer:
    """Second map layer: "remaining thickness below d_c".

    Attributes
    ----------
    probability : (ny, nx) ndarray of float  per cell
    regions : (ny, nx) ndarray of int32  region label per cell (0: none)
    boundary : OccupancyMap  boundary evidence: log-odds of the wall-loss share of the votes
    grid : GridSpec  the edge map's grid
    region_info : tuple of WallLossRegion
    classes : EchoClasses  of the primary echoes
    cutoff_thickness : float  d_c [m]
    votes : (n_classes, ny, nx) ndarray of float  echoes per class on each cell
        (:func:`class_votes`)
    edges : OccupancyMap or None  the edge map (:func:`edge_map` of the primary map the
        layer was given; None without one)
    """

    probability: np.ndarray
    regions: np.ndarray
    boundary: OccupancyMap
    grid: object
    region_info: tuple
    classes: object
    cutoff_thickness: float
    votes: np.ndarray = None
    edges: object = None

    @property
    def flagged(self):
        """(ny, nx) ndarray of bool: cells of a flagged region."""
        return self.regions > 0

    def as_occupancy(self) -> OccupancyMap:
        """The layer as an OccupancyMap (for the nav2 writer: occupied = flagged)."""
        p = np.clip(self.probability, 1e-6, 1 - 1e-6)
        return OccupancyMap(np.log(p / (1 - p)), self.grid)


def _disk(radius_cells):
    r = max(1, int(radius_cells))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return xx**2 + yy**2 <= r * r


def _hull_mask(cells, grid):
    """Cells [iy, ix] inside the convex hull of the given cells' centres (the cells included)."""
    h = grid.resolution
    centres = grid.origin + (cells[:, ::-1] + 0.5) * h
    hull = MultiPoint(centres).convex_hull.buffer(0.5 * h)
    ny, nx = grid.shape
    iy0, ix0 = cells.min(axis=0)
    iy1, ix1 = cells.max(axis=0) + 1
    yy, xx = np.mgrid[iy0:iy1, ix0:ix1]
    inside = shapely.contains_xy(hull, grid.origin[0] + (xx + 0.5) * h, grid.origin[1] + (yy + 0.5) * h)
    out = np.zeros((ny, nx), bool)
    out[iy0:iy1, ix0:ix1] = inside
    return out


def fill_regions(boundary, resolution, wavelength, open_pieces=None, faces=None):
    """Regions from boundary cells: join by lambda / 2, fill closed contours, hull open ones.

    Parameters
    ----------
    boundary : (ny, nx) ndarray of bool  boundary cells
    resolution : float  cell size [m]
    wavelength : float  [m]
    open_pieces : set or None  filled with the labels of open contours (hulled)
    faces : (ny, nx) ndarray of int or None  filled with each region's label on its own
        piece's boundary cells (a hull may take in another piece's)

    Returns
    -------
    (ny, nx) ndarray of int32  region labels (0: none), numbered from 1
    """
    from ..geometry import GridSpec

    boundary = np.asarray(boundary, bool)
    out = np.zeros(boundary.shape, np.int32)
    if not boundary.any():
        return out
    grid = GridSpec((0.0, 0.0), resolution, boundary.shape)
    joined = ndimage.binary_closing(boundary, structure=_disk(0.5 * wavelength / resolution), border_value=0) | boundary
    pieces, n = ndimage.label(joined, structure=np.ones((3, 3)))
    k = 0
    for i in range(1, n + 1):
        piece = pieces == i
        cells = np.argwhere(piece)
        span = np.hypot(*(cells.max(axis=0) - cells.min(axis=0))) * resolution
        if span < 0.5 * wavelength:
            continue
        filled = ndimage.binary_fill_holes(piece)
        k += 1
        if filled.sum() < 2 * piece.sum():  # an open contour: its hull
            filled = _hull_mask(cells, grid) | piece
            if open_pieces is not None:
                open_pieces.add(k)
        out[filled & (out == 0)] = k
        if faces is not None:
            faces[piece & boundary] = k
    return out


def _arc_cells(est, q, positions, angles, grid, width):
    """Flat cell indices (unique) on echo ``q``'s range arc inside its bearing window."""
    h = grid.resolution
    ny, nx = grid.shape
    f, sd, R = est.echoes.frame[q], est.echoes.side[q], est.echoes.range[q]
    th = angles[f] + (0.0 if sd > 0 else math.pi)
    w = np.asarray(est.motion_window[q], dtype=float)
    hb = est.half_beam
    if np.all(np.isfinite(w)):
        spans = [(lo, hi) for lo, hi in ((w[0], w[1]), (w[2], w[3])) if hi > lo]
    else:  # no range-rate fit: the whole beam
        spans = [(-hb, hb)]
    out = []
    for lo, hi in spans:
        lo, hi = max(lo, -hb), min(hi, hb)
        if hi <= lo:
            continue
        a = th + np.linspace(lo, hi, max(2, int((hi - lo) * R / (0.5 * h)) + 1))
        for dr in np.linspace(-0.5 * width, 0.5 * width, 3):
            ix = np.floor((positions[f, 0] + (R + dr) * np.cos(a) - grid.origin[0]) / h).astype(np.int64)
            iy = np.floor((positions[f, 1] + (R + dr) * np.sin(a) - grid.origin[1]) / h).astype(np.int64)
            ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            out.append(iy[ok] * nx + ix[ok])
    return np.unique(np.concatenate(out)) if out else np.zeros(0, np.int64)


def class_votes(est, label, positions, angles, grid, width, need_window=(WALL_LOSS,)):
    """Votes per class and cell: each mapped echo once on each cell of its arc.

    Parameters
    ----------
    est : EchoEstimates  (k echoes)
    label : (k,) ndarray of int  echo classes (:mod:`gwmap.wall_loss.classify`)
    positions : (n, 2) ndarray of float [m]; angles : (n,) ndarray of float [rad]
    grid : GridSpec
    width : float  arc width [m]
    need_window : tuple of int  classes whose echoes vote only with a range-rate
        bearing window (a wall-loss boundary is drawn only where its bearing is known;
        an echo without one would smear its arc over the whole beam)

    Returns
    -------
    votes : (n_classes, ny, nx) ndarray of float
    cells : list of (m_q,) ndarray of int  each echo's flat cell indices (empty: unmapped)
    """
    ny, nx = grid.shape
    votes = np.zeros((len(CLASS_NAMES), ny * nx))
    cells = []
    mapped = np.asarray(est.mapped, bool)
    fitted = np.all(np.isfinite(np.asarray(est.motion_window, dtype=float)), axis=1)
    for q in range(len(label)):
        use = mapped[q] and (fitted[q] or int(label[q]) not in need_window)
        c = _arc_cells(est, q, positions, angles, grid, width) if use else np.zeros(0, np.int64)
        cells.append(c)
        votes[int(label[q]), c] += 1.0
    return votes.reshape(len(CLASS_NAMES), ny, nx), cells


def boundary_cells(votes, resolution, wavelength):
    """Wall-loss boundary cells from the class votes (module docstring, step 1).

    Returns
    -------
    boundary : (ny, nx) ndarray of bool;  share : (ny, nx) ndarray of float  v_wl / (v_all + 1)
    """
    v_wl = votes[WALL_LOSS]
    v_all = votes.sum(axis=0)
    size = max(3, int(round(wavelength / resolution)) | 1)
    ridge = v_wl >= 0.5 * ndimage.maximum_filter(v_wl, size=size)
    boundary = (v_wl >= 1) & (v_wl > v_all - v_wl) & ridge
    return boundary, v_wl / (v_all + 1.0)


def face_cores(faces, v_wl):
    """(ny, nx) bool: the boundary cells holding at least half the wall-loss votes
    ``v_wl`` of their face (``faces``: each region's own piece's boundary cells, as
    :func:`fill_regions` marks them; 0 elsewhere).

    Along a face each cell is covered by the bearing windows of the looks round its
    specular point; at the face's end only those on one side remain, about half, and
    past it only an arc's tail (one or two looks whose windows reach beyond the face,
    against the face's many). So half the face's peak marks its ends, as half the
    neighbourhood's marks the arcs' crest in :func:`boundary_cells`.
    """
    faces = np.asarray(faces)
    n = int(faces.max()) if faces.size else 0
    if n == 0:
        return np.zeros(faces.shape, bool)
    peak = np.concatenate([[np.inf], ndimage.maximum(np.where(faces > 0, v_wl, 0.0), faces, index=np.arange(1, n + 1))])
    return (faces > 0) & (v_wl >= 0.5 * peak[faces])


def _shape_open(regions, open_pieces, faces, core, grid):
    """Each open region (hulled from its whole piece) re-hulled from its face's core
    cells (``faces``: its own piece's boundary cells, :func:`fill_regions`; ``core``:
    :func:`face_cores`) where it holds at least two; the region's echoes, and so
    whether it is one, stay those of the whole piece."""
    out = regions.copy()
    for i in sorted(open_pieces):
        mine = regions == i
        cells = np.argwhere((faces == i) & core)
        if len(cells) < 2 or not mine.any():  # too little core, or dropped (MIN_ECHOES)
            continue
        out[mine] = 0
        out[_hull_mask(cells, grid) & (out == 0)] = i
        if not (out == i).any():  # the core lies inside earlier regions: keep the whole piece's
            out[mine] = i
    return out


def _echo_regions(cells, wl, regions):
    """Region each wall-loss echo's arc meets most (0: none), (k,) int."""
    flat = regions.ravel()
    lab = np.zeros(len(cells), np.int64)
    for q in np.nonzero(wl)[0]:
        v = flat[cells[q]]
        v = v[v > 0]
        if len(v):
            lab[q] = np.bincount(v).argmax()
    return lab


def _extrude(regions, i, positions, widths, grid):
    """Region ``i`` (an open contour: its near face) grown away from the poses that saw
    it by the far-face width (lower quartile of its echoes', at most the face's length):
    the convex hull of the face and its shifted copy."""
    cells = np.argwhere(regions == i)
    if not len(cells):
        return regions
    h = grid.resolution
    centre = grid.origin + (cells[:, ::-1].mean(axis=0) + 0.5) * h
    u = centre - positions
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    u = u.mean(axis=0)
    if np.linalg.norm(u) < 0.5:  # seen from all round: no one direction to grow
        return regions
    u = u / np.linalg.norm(u)
    # a later reflector (an edge behind) can stand in for a missed far face, never an
    # earlier one: the lower quartile; and a compact region is no deeper than its face is long
    span = float(np.hypot(*(cells.max(axis=0) - cells.min(axis=0)))) * h
    depth = min(float(np.quantile(widths, WIDTH_QUANTILE)), span)
    shift = np.rint(depth * u[::-1] / h).astype(int)  # (diy, dix)
    moved = cells + shift[None, :]
    ny, nx = grid.shape
    ok = (moved[:, 0] >= 0) & (moved[:, 0] < ny) & (moved[:, 1] >= 0) & (moved[:, 1] < nx)
    grown = _hull_mask(np.vstack([cells, moved[ok]]), grid)
    out = regions.copy()
    out[grown & (out == 0)] = i
    return out


def edge_map(occupancy, votes):
    """The edge layer: the primary map with the cells that wall-loss and partial echoes
    outvote the edge echoes on (and their neighbours, one cell: the arcs' width) set
    back to unknown where they looked occupied. Everything else stays as mapped: a
    map rebuilt without those echoes would let their looks' free space run on past
    them to the next echo and wipe edges behind a region.

    Parameters
    ----------
    occupancy : OccupancyMap  of every primary echo
    votes : (n_classes, ny, nx) ndarray of float  (:func:`class_votes`)

    Returns
    -------
    OccupancyMap
    """
    other = votes[WALL_LOSS] + votes[PARTIAL]
    edge = votes[EDGE]
    clear = ndimage.binary_dilation((other >= 1) & (other > edge)) & ~(edge > other)
    lo = np.array(occupancy.log_odds, dtype=float, copy=True)
    lo[clear] = np.minimum(lo[clear], 0.0)
    return OccupancyMap(lo, occupancy.grid)


def _on_plate(regions, lab, faces, walls, positions, frames, grid, wavelength):
    """Regions less their cells behind a mapped edge (``walls``), as the poses of
    their echoes (``lab``, ``frames``) look (:mod:`gwmap.wall_loss.sight`); a region
    with none of its own face's cells left (``faces``, :func:`fill_regions`: a face
    behind an edge) is dropped, and its echoes' ``lab`` set to 0 (in place)."""
    out = regions.copy()
    for i in (int(v) for v in np.unique(regions) if v > 0):
        if not np.any(lab == i):
            continue
        cells = np.argwhere(regions == i)
        poses = positions[frames[lab == i]]
        face = (faces == i) & (regions == i)
        block = blocking_walls(walls, face, wavelength, grid.resolution)
        hidden = cells[~visible_cells(cells, poses, block, grid)]
        out[hidden[:, 0], hidden[:, 1]] = 0
        if face.any() and not (out[face] == i).any():
            out[out == i] = 0
            lab[lab == i] = 0
    return out


def _drop_thin(regions, lab):
    """Regions with fewer than :data:`MIN_ECHOES` echoes set to 0 (in place, both)."""
    for i in range(1, int(regions.max()) + 1):
        if np.sum(lab == i) < MIN_ECHOES:
            regions[regions == i] = 0
            lab[lab == i] = 0


def wall_loss_layer(est, classes, positions, angles, config, grid, cutoff_thickness, wavelength, widths=None,
                    bound=None, occupancy=None) -> WallLossLayer:  # fmt: skip
    """The wall-loss layer of one scan set.

    Parameters
    ----------
    est : EchoEstimates  of the primary (SH1) excitation
    classes : EchoClasses  of the same echoes
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis angle per frame [rad]
    config : MappingConfig  (its arc width)
    grid : GridSpec  the edge map's grid
    cutoff_thickness, wavelength : float  d_c (the regions' thickness bound), lambda [m]
    widths : (k,) ndarray of float or None  each echo's region width from SH0's far-face
        echo [m] (NaN: none); grows open contours away from the poses that saw them
    bound : callable or None  a region's thickness bound [m] from the mask (k,) of its
        echoes (:meth:`gwmap.wall_loss.spectrum.Spectrum.bound`); None: d_c
    occupancy : OccupancyMap or None  the primary map on ``grid``: its edges
        (:func:`edge_map`) bound the regions (:mod:`gwmap.wall_loss.sight`); None: unbounded

    Returns
    -------
    WallLossLayer
    """
    wl = (classes.label == WALL_LOSS) & np.asarray(est.mapped, bool)
    positions, angles = np.asarray(positions, float), np.asarray(angles, float)
    # the bearing windows of the range rate alone: the inter-receiver delay of an echo
    # off a region below cutoff can come out short (seen at 62 mm for 2 s = 80 mm on a
    # 10 -> 5 mm face at 112 mm), which would cut its arc to nothing
    votes, cells = class_votes(est, classes.label, positions, angles, grid, config.arc)
    edge, share = boundary_cells(votes, grid.resolution, wavelength)
    pb = np.where(edge, np.maximum(share, OCCUPIED_P + 1e-3), np.minimum(share, 0.5))
    pb = np.where(votes.sum(axis=0) > 0, pb, 0.5)
    bmap = OccupancyMap(np.log(np.clip(pb, 1e-6, 1 - 1e-6) / np.clip(1 - pb, 1e-6, 1)), grid)
    open_pieces = set()
    faces = np.zeros(grid.shape, np.int32)
    regions = fill_regions(edge, grid.resolution, wavelength, open_pieces, faces)
    prob = np.minimum(pb, 0.5)
    lab = _echo_regions(cells, wl, regions)
    # a region needs echoes from several looks: one stray arc's crossing is no region
    _drop_thin(regions, lab)
    regions = _shape_open(regions, open_pieces, faces, face_cores(faces, votes[WALL_LOSS]), grid)
    for i in sorted(open_pieces):
        w = np.asarray(widths, float)[lab == i] if widths is not None else np.empty(0)
        w = w[np.isfinite(w)]
        if len(w):
            regions = _extrude(regions, i, positions[est.echoes.frame[lab == i]], w, grid)
    edges = None if occupancy is None else edge_map(occupancy, votes)
    if edges is not None:
        regions = _on_plate(regions, lab, faces, edges.probability > OCCUPIED_P, positions, est.echoes.frame, grid, wavelength)
    info = []
    h = grid.resolution
    keep = [int(v) for v in np.unique(regions) if v > 0]
    lab[~np.isin(lab, keep)] = 0  # the echoes of a region left with no cells belong to none
    renum = np.zeros(int(regions.max()) + 1, np.int32)
    renum[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    regions, lab = renum[regions], renum[lab]
    for i in range(1, len(keep) + 1):
        cells = regions == i
        edge_cells = cells & (pb > OCCUPIED_P)
        p_i = float(np.median(pb[edge_cells])) if edge_cells.any() else OCCUPIED_P
        prob[cells] = max(p_i, OCCUPIED_P + 1e-3)
        t = classes.thickness[lab == i]
        t = t[np.isfinite(t)]
        iy, ix = np.nonzero(cells)
        cen = (grid.origin[0] + (ix.mean() + 0.5) * h, grid.origin[1] + (iy.mean() + 0.5) * h)
        cap = min(cutoff_thickness, bound(lab == i)) if bound is not None else cutoff_thickness
        t = np.minimum(t, cap)
        info.append(WallLossRegion(i, float(cells.sum() * h * h), cen, float(np.median(t)) if len(t) else math.nan,
                                   cap, int(np.sum(lab == i)), p_i))  # fmt: skip
    return WallLossLayer(prob, regions, bmap, grid, tuple(info), classes, cutoff_thickness, votes, edges)
