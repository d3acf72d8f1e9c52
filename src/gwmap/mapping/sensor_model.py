"""Inverse sensor models for the wide bidirectional SH beam, and the mapper.

An echo at range R on one side of the EMAT axis says: some reflector lies on
the arc |r - R| < tau inside the beam, and (for the first echo) nothing
reflects closer. Evidence is weighted by the normalised transmit directivity
D(a) at the cell's bearing offset a from the side's axis and by the frame's look
weight (the path length and angular share it stands for,
:func:`gwmap.estimation.look_weights`). Arcs touch the beam (D >=
``min_directivity``); free space only its core (D >= ``free_directivity``), where
a wall through the cell surely has its specular foot inside the beam. Log-odds are
summed over all measurements and clamped once at the end, so the map does not
depend on the order of the measurements (Thrun, Burgard, Fox 2006, ch. 9, with
l_0 = 0); a second pass of the arcs drops those behind the walls the first one
maps (a single-bounce echo travelled inside the plate).

An echo is one reflector somewhere on its arc. Where the bearing windows are
narrow, each arc cell takes the full evidence; where they span more arc than
``spread_length``, the models with bearing windows share that evidence over the
arc (each cell gets spread_length / span of it), so a vaguely placed echo (a
corner's retro-reflection ranged from afar, an echo whose range rate is unsure)
needs other looks to agree before it marks cells occupied, as a well placed one
does not. The reference work's ``paper`` model keeps its whole-beam arcs unshared.

Models (``mapping.sensor_model``):

* ``paper`` - the reference work's model: occupied arc at every echo, free
  space inside the first echo, a side without an echo says nothing.
* ``tangent`` - two facts of specular reflection. (1) A reflector
  only returns an echo when its normal points at the EMAT, so "no echo before
  R" says nothing about a wall seen obliquely: evidence is kept per
  orientation bin (48 bins of 7.5 deg), each cell's evidence going to the bin
  of the direction from the cell to the EMAT; a cell is occupied if any
  orientation is, else it takes the sum of its free evidence (after
  Konolige, "Improved occupancy grids for map building", Autonomous Robots 4
  (1997) 351-367). A side without any echo is then free space (for the facing
  orientation) out to the window's range. Free evidence is inferred from an
  absent echo as if the wall were infinite; a look whose specular point falls
  off a finite face hears nothing, so a cell whose arcs alone in two adjacent
  bins reach ``p_confirmed`` stays occupied whatever its free evidence. (2) The range rate along the path
  gives the reflector's bearing, which cuts each arc down to a short window
  (see :class:`TangentModel`).
* ``delay`` (default) - ``tangent`` plus each echo's bearing magnitude from
  the path difference between the two receivers, which corrects its range and
  narrows its arc (see :class:`DelayModel`).

The loops over the cells are compiled in :mod:`gwmap.mapping.kernels`; :func:`build_map`
runs them tile by tile (:mod:`gwmap.mapping.tiles`), keeping 8 B of log-odds per cell.
"""

import math

import numpy as np

from ..estimation import FULL_WINDOW, beam_half_angle, pack
from ..estimation.bearing import frame_steps
from ..geometry import GridSpec
from .grid import OccupancyMap, logit
from .kernels import arcs as arc_loop, combine_bins, free_space as free_loop
from .sight import sight_mask, unseen_to_unknown
from .tiles import DEFAULT_TILE, Looks, confirmed_arcs, frame_reach, tiled_log_odds

__all__ = ["SENSOR_MODELS", "SensorModel", "PaperModel", "TangentModel", "DelayModel", "build_map", "pack_evidence",
           "free_evidence", "arc_evidence", "combine"]


#: occupancy probability of a cell the map calls occupied (nav2's occupied_thresh)
OCCUPIED_P = 0.65


def combine(acc, clamp, arcs=None, keep=0.0):
    """Per-cell log-odds from the orientation bins: the most occupied orientation
    if any is occupied, else the sum of the free evidence (each clamped); and, with
    ``arcs`` and ``keep`` > 0, at least the arcs' own evidence in two adjacent bins
    where that exceeds ``keep`` (free evidence does not erase a confirmed wall).

    Parameters
    ----------
    acc : (n_bins, ny, nx) ndarray of float  summed log-odds evidence per orientation bin
    clamp : float  |log-odds| bound
    arcs : (n_bins, ny, nx) ndarray of float or None  the arcs' share of ``acc``
    keep : float  log-odds of the arcs alone above which a cell stays occupied (0: never)

    Returns
    -------
    (ny, nx) ndarray of float
    """
    acc = np.ascontiguousarray(acc, dtype=float)
    keep = float(keep) if arcs is not None else 0.0
    return combine_bins(acc, float(clamp), confirmed_arcs(acc if arcs is None else arcs, keep), keep)


class SensorModel:
    """An inverse sensor model: a strategy that supplies each echo's evidence.

    A model says which range each echo maps at (:meth:`ranges`), which signed
    bearing-offset windows may hold its reflector (:meth:`windows`), how many
    orientation bins the evidence is kept in, and whether a side without an echo
    is free space. Its numbers (weights, arc width, beam, clamp) come from the
    one :class:`gwmap.settings.MappingConfig`.
    """

    name = "base"
    free_when_empty = False
    #: whether an echo's evidence is shared over arcs longer than ``spread_length``
    spreads = False

    def orientation_bins(self, config):
        """Orientation bins of the evidence (1: the plain occupancy grid)."""
        return 1

    def ranges(self, est):
        """(k,) range [m] at which each echo's arc is drawn."""
        return np.asarray(est.echoes.range, dtype=float)

    def windows(self, est):
        """(k, 4) signed bearing-offset windows [rad] of each echo's arc."""
        return np.tile(np.array(FULL_WINDOW), (len(est), 1))


class PaperModel(SensorModel):
    """The reference work's inverse sensor model (see the module docstring)."""

    name = "paper"


class TangentModel(SensorModel):
    """Orientation-aware evidence with the reflector's bearing from the range rate.

    The occupied arc is cut down to the bearing window beta +- its uncertainty
    (:func:`gwmap.estimation.bearing.bearing_windows`) instead of the whole beam;
    an echo whose bearing cannot be fitted (too few consistent neighbours) gives
    free space but no arc. Evidence is kept per orientation bin (Konolige 1997).
    """

    name = "tangent"
    free_when_empty = True
    spreads = True

    def orientation_bins(self, config):
        return config.orientation_bins

    def windows(self, est):
        return est.motion_window


class DelayModel(TangentModel):
    """:class:`TangentModel` with each echo's bearing magnitude from the two receivers.

    An echo from a reflector at bearing theta off the axis reaches the
    receivers (at +-s along the axis) with path difference Delta = 2 s cos(theta),
    so |theta| = acos(Delta / 2 s) within the delay's uncertainty
    ``delay_sigma``. Where Delta is measured the echo maps at its corrected
    range (:func:`gwmap.estimation.bearing.corrected_range`) and its range-rate
    windows are cut to |a| in [theta_lo, theta_hi]; an echo without a
    range-rate fit gets the two delay windows +-theta. Without delays it is
    :class:`TangentModel`.
    """

    name = "delay"

    def ranges(self, est):
        return np.asarray(est.corrected, dtype=float)

    def windows(self, est):
        return est.window


#: name -> inverse sensor model class (``mapping.sensor_model``; names in gwmap.names)
SENSOR_MODELS = {"paper": PaperModel, "tangent": TangentModel, "delay": DelayModel}


def pack_evidence(est, model, n_frames, max_echoes):
    """Step 1 of :func:`build_map`: the model's ranges and windows in per-(frame, side) slots.

    Returns
    -------
    rng : (n, 2, m) ndarray of float [m], count : (n, 2) ndarray of int,
    win : (n, 2, m, 4) ndarray of float [rad]
    """
    e = est.echoes
    m = max(1, max_echoes)
    rng, count, slot = pack(e.frame, e.side, model.ranges(est), n_frames, m, select=est.mapped)
    w = np.asarray(model.windows(est), dtype=float)
    win = np.tile(np.array(FULL_WINDOW), (n_frames, 2, m, 1))
    used = slot >= 0
    win[used] = w[slot[used]]
    return rng, count, win


def _inputs(positions, angles, directivity, weight):
    table = np.asarray(directivity(np.linspace(0, np.pi, 1801)), dtype=float)
    wf = np.ones(len(positions)) if weight is None else np.asarray(weight, dtype=float)
    return positions[:, 0].copy(), positions[:, 1].copy(), np.asarray(angles, dtype=float), table, wf


def free_evidence(grid, positions, angles, rng, count, directivity, config, half_beam, max_range, bins, free_when_empty,
                  weight=None):  # fmt: skip
    """Step 2a of :func:`build_map`: the free-space evidence per cell and orientation bin.

    Parameters
    ----------
    grid : GridSpec
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis angle per frame [rad]
    rng : (n, 2, m) ndarray of float  packed echo ranges [m]; count : (n, 2) ndarray of int
    directivity : callable  D(a) [rad]
    config : MappingConfig
    half_beam : float  [rad]
    max_range : float  the detectable range [m] (a side without echoes, with ``free_when_empty``)
    bins : int  orientation bins
    free_when_empty : bool
    weight : (n,) ndarray of float or None  each frame's look weight

    Returns
    -------
    (bins, ny, nx) ndarray of float
    """
    px, py, ang, table, wf = _inputs(positions, angles, directivity, weight)
    acc = np.zeros((bins,) + grid.shape)
    free_loop(acc, grid.origin[0], grid.origin[1], grid.resolution, px, py, ang, rng, count,
              *_free_args(directivity, config, half_beam, max_range, free_when_empty, table, wf))  # fmt: skip
    return acc


def arc_evidence(grid, positions, angles, rng, count, win, directivity, config, half_beam, bins, weight=None, block=None,
                 spread=None):  # fmt: skip
    """Step 2b of :func:`build_map`: the occupied evidence of the echoes' arcs.

    Parameters as :func:`free_evidence`, and
    win : (n, 2, m, 4) ndarray of float  bearing windows of the packed echoes [rad]
    block : (ny, nx) ndarray of bool or None  cells hiding what lies behind them
    spread : float or None  [m] an echo whose windows span more arc than this at its
        range gives each cell the share spread / span of its evidence (None: the full
        evidence on every cell)

    Returns
    -------
    (bins, ny, nx) ndarray of float
    """
    px, py, ang, table, wf = _inputs(positions, angles, directivity, weight)
    acc = np.zeros((bins,) + grid.shape)
    blk = np.zeros(grid.shape, np.uint8) if block is None else block.astype(np.uint8)
    sat = np.zeros((grid.shape[0] + 1, grid.shape[1] + 1), np.int64)  # summed-area table of blk
    sat[1:, 1:] = np.cumsum(np.cumsum(blk, axis=0, dtype=np.int64), axis=1)
    stamp = np.full(grid.shape, -1, np.int64)
    arc_loop(acc, stamp, grid.origin[0], grid.origin[1], grid.resolution, px, py, ang, rng, count, win,
             *_arc_args(config, half_beam, table, wf), blk, _occlusion_margin(config, grid), sat,
             float(spread) if spread else 0.0)  # fmt: skip
    return acc


def build_map(est, positions, angles, directivity, config, max_range, grid=None, tile=DEFAULT_TILE,
              threads=None) -> OccupancyMap:  # fmt: skip
    """Occupancy map from estimated echoes and poses; never looks at the true geometry.

    Four steps: pack each echo's range and bearing windows as the sensor model
    supplies them (:func:`pack_evidence`), sum each cell's evidence per
    orientation bin (:func:`free_evidence`, :func:`arc_evidence`; the arcs again
    with the first map's walls as occluders), combine the bins (:func:`combine`),
    and, with ``config.free_space == "sight"``, keep a cell free only on the sight
    line of a mapped echo (:mod:`gwmap.mapping.sight`; elsewhere unknown).

    Parameters
    ----------
    est : gwmap.estimation.EchoEstimates
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis direction per frame [rad]
    directivity : callable  normalised D(a) of the bearing offset a [rad]
    config : gwmap.settings.MappingConfig  (``sensor_model`` picks the strategy)
    max_range : float  the longest range the scans can see [m] (extent, empty sides)
    grid : GridSpec or None  default: the poses' box grown by ``max_range``
    tile : int or None  cells a side of the tiles the map is summed in
        (:mod:`gwmap.mapping.tiles`: 8 B per cell kept, the same bits); None or 0: the
        whole grid at once, per-bin arrays of the whole map (the reference path)
    threads : int or None  tiles summed at once (None: one per core); the same map whatever it is

    Returns
    -------
    OccupancyMap
    """
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    if grid is None:
        lo = positions.min(axis=0)
        hi = positions.max(axis=0)
        grid = GridSpec.covering(lo[0], lo[1], hi[0], hi[1], config.resolution, margin=max_range)
    model = SENSOR_MODELS[config.sensor_model]()
    rng, count, win = pack_evidence(est, model, n, config.max_echoes)
    bins = model.orientation_bins(config)
    spread = config.spread_length if model.spreads else None
    passes = config.occlusion_passes if config.occlusion else 0
    if tile:
        looks = _looks(grid, positions, angles, rng, count, win, directivity, config, est.half_beam, max_range, bins,
                       model.free_when_empty, est.weight, spread)  # fmt: skip
        reach = frame_reach(rng, count, config.arc / 2, float(max_range), model.free_when_empty)
        log_odds = tiled_log_odds(grid, looks, reach, passes, logit(OCCUPIED_P), int(tile), threads)
    else:
        log_odds = _untiled_log_odds(grid, positions, angles, rng, count, win, directivity, config, est, max_range, bins,
                                     model, spread, passes)  # fmt: skip
    if config.free_space == "sight":
        walls = log_odds > logit(OCCUPIED_P)
        # each frame's path length among the frames of its wave-axis direction in the plate
        # (headings zero: grouped by the absolute angle, which on a straight run is each
        # EMAT direction's): its sight lines cover half of it each side
        half = 0.5 * frame_steps(positions, angles, np.zeros((n, 3)))
        unseen_to_unknown(log_odds, sight_mask(grid, positions, angles, rng, count, win, walls, _occlusion_margin(config, grid),
                                               half))  # fmt: skip
    return OccupancyMap(log_odds, grid)


def _untiled_log_odds(grid, positions, angles, rng, count, win, directivity, config, est, max_range, bins, model, spread,
                      passes):  # fmt: skip
    """:func:`build_map`'s combined log-odds (ny, nx) with per-bin arrays of the whole
    grid (the reference path the tiles reproduce bit for bit)."""
    free = free_evidence(grid, positions, angles, rng, count, directivity, config, est.half_beam, max_range, bins,
                         model.free_when_empty, est.weight)  # fmt: skip
    arcs = (grid, positions, angles, rng, count, win, directivity, config, est.half_beam, bins, est.weight)
    keep = _keep(config, model.free_when_empty, bins)
    acc = arc_evidence(*arcs, spread=spread)
    pair = confirmed_arcs(acc, keep)
    np.add(free, acc, out=acc)  # free + arcs, into the arcs' array
    for _ in range(passes):
        # a single-bounce echo travelled inside the plate: no evidence of a reflector
        # behind a wall the previous pass is sure of (a multiple or a stray arc otherwise
        # puts one outside the plate)
        block = combine_bins(acc, float(config.clamp), pair, keep) > logit(OCCUPIED_P)
        acc = arc_evidence(*arcs, block=block, spread=spread)
        pair = confirmed_arcs(acc, keep)
        np.add(free, acc, out=acc)
    return combine_bins(acc, float(config.clamp), pair, keep)


def _keep(config, free_when_empty, bins):
    """Log-odds of one orientation's arcs above which free evidence no longer erases a
    cell (``p_confirmed``; 0: off, and always with one bin or without the binned models'
    free space, ``free_when_empty``)."""
    if config.p_confirmed is None or bins <= 1 or not free_when_empty:
        return 0.0
    return float(logit(config.p_confirmed))


def _looks(grid, positions, angles, rng, count, win, directivity, config, half_beam, max_range, bins, free_when_empty,
           weight, spread):  # fmt: skip
    """The kernels' inputs for :func:`gwmap.mapping.tiles.tiled_log_odds`: the same
    numbers :func:`free_evidence` and :func:`arc_evidence` pass (see their parameters)."""
    px, py, ang, table, wf = _inputs(positions, angles, directivity, weight)
    free = _free_args(directivity, config, half_beam, max_range, free_when_empty, table, wf)
    return Looks(px, py, ang, rng, count, win, free, _arc_args(config, half_beam, table, wf),
                 _occlusion_margin(config, grid), float(spread) if spread else 0.0, bins, float(config.clamp),
                 _keep(config, free_when_empty, bins))  # fmt: skip


def _free_args(directivity, config, half_beam, max_range, free_when_empty, table, wf):
    """The free-space kernel's arguments after ``rng``, ``count`` (see :func:`free_evidence`)."""
    return (float(max_range), table, max(config.min_directivity, config.free_directivity),
            _free_half_angle(directivity, config, half_beam), config.arc / 2, float(logit(config.p_free)),
            free_when_empty, wf)  # fmt: skip


def _arc_args(config, half_beam, table, wf):
    """The arc kernel's arguments after ``win`` up to ``wf`` (see :func:`arc_evidence`)."""
    return table, config.min_directivity, min(half_beam + 1e-3, math.pi), config.arc / 2, float(logit(config.p_occupied)), wf


def _occlusion_margin(config, grid):
    """[m] short of a cell up to which a blocking cell on its line of sight counts."""
    return config.occlusion_margin if config.occlusion_margin is not None else 2.0 * config.arc + 2.0 * grid.resolution


def _free_half_angle(directivity, config, half_beam):
    """Half-angle [rad] of the sector the free-space pass visits: the beam's core
    (D >= free_directivity), a little widened so its bounding box holds every cell."""
    core = beam_half_angle(directivity, max(config.min_directivity, config.free_directivity))
    return min(core, half_beam) + 1e-3
