"""Echo estimation: from the scans, in one pass over the frames, every echo's
range and side, inter-receiver delay, corrected range, bearing windows and the
on-axis range estimate, in one columnar :class:`EchoEstimates`.

Mapping and evaluation only consume it. The stage between ranging (echoes from
each frame's envelopes, :mod:`gwmap.ranging`) and mapping:

* delays: :func:`gwmap.estimation.delays.pair_delays` on the same path-domain
  signals ranging picked its peaks from (one FFT per frame);
* corrected range and the delay's bearing window: :mod:`gwmap.estimation.bearing`;
* the range rate along the path: :func:`gwmap.estimation.bearing.bearing_windows`,
  fitted on the ranges the map uses (the first ``max_echoes`` of a side,
  corrected where a delay is measured);
* on-axis ranges: :mod:`gwmap.estimation.on_axis`.

The pass ranges the frames a block at a time (:class:`gwmap.ranging.BlockSignals`);
the blocks are independent, so they run on a pool of threads (the FFT, the BLAS and
the compiled loops release the GIL) and are taken in block order: the estimates are
the bits of one loop whatever the number of threads.
"""

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
import math
import os

from numba import njit
import numpy as np
from threadpoolctl import threadpool_limits

from ..ranging import BlockSignals, EchoPicker, Echoes, RangingConfig, echoes_from_columns
from .bearing import beam_half_angle, bearing_windows, corrected_range, cut_windows, delay_windows, direction_shares, frame_steps, local_tracks
from .delays import pair_delays
from .on_axis import axis_confirmed, on_axis_ranges
from .sides import phantom_mask

__all__ = ["EchoEstimates", "estimate_echoes", "estimates_from_echoes", "ranging_config", "pack", "beam_half_angle", "axis_confirmed", "on_axis_ranges"]

#: the window of an echo whose bearing the range rate put outside the beam: no arc
EMPTY_WINDOW = (math.pi, -math.pi, math.pi, -math.pi)
#: the whole beam (both halves)
FULL_WINDOW = (-math.pi, math.pi, math.pi, -math.pi)


@dataclass(frozen=True)
class EchoEstimates:
    """Everything estimated about the echoes of a scan set (columnar, one row per echo).

    Attributes
    ----------
    echoes : Echoes  (k echoes) frame, side, range R = (x + s)/2 [m], amplitude, order
    delay : (k,) ndarray of float  inter-receiver delay Delta [m] (NaN: unmeasured)
    corrected : (k,) ndarray of float  range corrected for the bearing from Delta [m]
        (R where Delta is unmeasured)
    motion_window : (k, 4) ndarray of float  signed bearing-offset windows
        (lo1, hi1, lo2, hi2) [rad] from the range rate; NaN: no fit; (pi, -pi, pi, -pi):
        fitted outside the beam. Only echoes with ``mapped`` have one.
    window : (k, 4) ndarray of float  ``motion_window`` cut to the delay's |a| in
        [theta_lo, theta_hi] (where Delta is measured)
    mapped : (k,) ndarray of bool  among the first ``max_echoes`` of its side
    on_axis : (n_frames, 2) ndarray of float  on-axis range estimate [m] per frame and
        side [minus, plus] (NaN: abstained)
    half_beam : float  half-angle [rad] of the beam's main lobe (D >= min_directivity)
    weight : (n_frames,) ndarray of float  evidence weight of each frame's look: the path
        length it stands for over ``look_length``, times its direction's share of the
        angular coverage (:func:`look_weights`); ones without ``look_length``
    """

    echoes: Echoes
    delay: np.ndarray
    corrected: np.ndarray
    motion_window: np.ndarray
    window: np.ndarray
    mapped: np.ndarray
    on_axis: np.ndarray
    half_beam: float
    weight: np.ndarray = None

    def __len__(self):
        return len(self.echoes)


def ranging_config(probe, config) -> RangingConfig:
    """The ranging settings for a scan set: the configured method where the probe's
    dispersion is known, else ``envelope`` without side separation (the one fallback,
    :class:`gwmap.probe.ProbePhysics`)."""
    method = probe.ranging_method(config.ranging)
    return RangingConfig(method, config.threshold, config.ranging_echoes, directional=method == config.ranging)


def _echoes_and_delays(scans, probe, rc, lag_low, lag_high, threads=1):
    """One pass over the frames: pick each block's echoes, measure their delays on
    the same block's dispersion-compensated signals, and drop the wrong-side residue
    of off-axis echoes (:mod:`gwmap.estimation.sides`); the blocks on ``threads``
    threads (None: one per CPU), their results taken in block order."""
    shadow = np.zeros((scans.n_frames, 2), bool)
    signals = BlockSignals(scans, rc.method, directional=rc.directional, probe=probe)
    blocks = signals.blocks()
    if not blocks:
        return echoes_from_columns([], scans.n_frames), np.empty(0), shadow
    k0 = probe.carrier_wavenumber
    measure = k0 is not None and probe.frequency > (probe.cutoff_frequency or 0.0)
    # the delay needs the dispersion path domain; another ranging method gets a
    # second ranger over the same blocks
    twin = BlockSignals(scans, "dispersion", probe=probe, blank=True) if measure and rc.method != "dispersion" else None
    # candidates beyond the kept echoes: a phantom may stand in front of a real one
    wide = RangingConfig(rc.method, rc.threshold, 2 * rc.max_echoes, rc.directional)
    picker = EchoPicker(scans.header, probe, signals.x, wide)
    work = partial(_block_echoes, signals, twin, picker, rc, k0 if measure else None, lag_low, lag_high)
    threads = (os.cpu_count() or 1) if threads is None else int(threads)
    if threads < 1:
        raise ValueError(f"threads must be at least 1, not {threads}")
    parts, delays = [], []
    for cols, d, (lead_frames, lead_sides) in _in_order(work, blocks, min(threads, len(blocks))):
        parts.append(cols)
        delays.append(d)
        shadow[lead_frames, lead_sides] = True
    return echoes_from_columns(parts, scans.n_frames), np.concatenate(delays), shadow


def _block_echoes(signals, twin, picker, rc, k0, lag_low, lag_high, idx):
    """The work of :func:`_echoes_and_delays` on the block of frames ``idx``; it reads
    only its arguments, so blocks can run on several threads at once.

    ``k0``: None where no delay is measured. Returns the kept echoes' columns
    (frame, side, R, amplitude, rank in side), their delays (NaN: unmeasured), and
    (frames, side columns) of the sides whose earliest candidate was the other
    side's residue.
    """
    b, x, s = signals(idx), signals.x, signals.probe.receiver_offset
    frames = np.asarray(b.frames, dtype=np.int64)
    q, side, R, amp, order = picker.pick_block(b.envelope, b.ref_peak, b.has_reference)
    d = np.full(len(q), np.nan)
    shadowed = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if k0 is not None and len(q):
        g = b.analytic if twin is None else twin(idx).analytic
        d = pair_delays(g, x, q, (side > 0).astype(int), 2 * R - s, s, k0, 2 * math.pi / k0, lag_low, lag_high)
        if rc.directional:
            floor = rc.threshold * b.ref_peak[q]
            drop = phantom_mask(q, side.astype(int), R, amp, d, g, x, s, k0, 0.5 * picker.sep * picker.dx, floor)
            # a (frame, side) whose earliest candidate was the other side's residue:
            # its channel was not clean up to there, so its first kept echo is no
            # on-axis estimate
            lead = drop & (order == 0)
            shadowed = (frames[q[lead]], (side[lead] > 0).astype(np.int64))
            q, side, R, amp, d = q[~drop], side[~drop], R[~drop], amp[~drop], d[~drop]
    rank = _rank_in_side(q, side)
    kept = rank < rc.max_echoes
    return (frames[q[kept]], side[kept], R[kept], amp[kept], rank[kept]), d[kept], shadowed


def _in_order(work, items, threads):
    """``work(item)`` for each item, yielded in item order.

    With one thread, the plain loop. Else on a pool of ``threads`` threads, with at
    most ``threads + 1`` items submitted and not yet taken: one result waits ready
    while the others run, so no thread idles, and at most ``threads`` blocks'
    signals (~50 MB each) are alive at once. ``work`` must be a pure function of
    its item: each result is then the loop's, and only the order could differ (it
    is kept).
    """
    if threads <= 1:
        yield from map(work, items)
        return
    # one BLAS thread while the pool runs: OpenBLAS's own threads spin between the
    # blocks' small products and take the cores the pool's threads need (on 2 cores the
    # pool then gained nothing; with one BLAS thread it runs the stage in half the time).
    # The limit is the process's while the pool runs, and restored after.
    with threadpool_limits(limits=1, user_api="blas"), \
            ThreadPoolExecutor(threads, thread_name_prefix="gwmap-blocks") as pool:
        pending = deque()
        try:
            for item in items:
                pending.append(pool.submit(work, item))
                if len(pending) > threads:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:  # an error, or a consumer that stops early: do not run the rest
            for f in pending:
                f.cancel()


def _rank_in_side(q, side):
    """(k,) int64 position of each echo among those of its (frame, side); the echoes
    come in (frame, side, range) order, so each (frame, side) is one run."""
    n = len(q)
    if n == 0:
        return np.zeros(0, np.int64)
    key = 2 * np.asarray(q, dtype=np.int64) + (np.asarray(side) > 0)
    start = np.r_[True, key[1:] != key[:-1]]
    first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
    return np.arange(n, dtype=np.int64) - first


def pack(frame, side, ranges, n_frames, m, select=None):
    """Echoes into per-(frame, side) slots sorted by range.

    Parameters
    ----------
    frame, side : (k,) ndarray  frame and side (+1/-1) of each echo
    ranges : (k,) ndarray of float  range of each echo [m]
    n_frames, m : int  frames, slots per side
    select : (k,) ndarray of bool or None  echoes to pack (default: the first m of a side)

    Returns
    -------
    rng : (n, 2, m) ndarray of float  ranges, ascending per slot row
    count : (n, 2) ndarray of int  echoes per (frame, side)
    slot : (n, 2, m) ndarray of int  echo index in each slot (-1: empty)
    """
    rng = np.zeros((n_frames, 2, m))
    slot = np.full((n_frames, 2, m), -1, np.int64)
    count = np.zeros((n_frames, 2), np.int64)
    sel = np.ones(len(frame), bool) if select is None else np.asarray(select, dtype=bool)
    _pack(np.asarray(frame, dtype=np.int64), np.asarray(side, dtype=np.int64), np.asarray(ranges, dtype=float), sel,
          rng, count, slot)  # fmt: skip
    return rng, count, slot


@njit(cache=True)
def _pack(frame, side, ranges, select, rng, count, slot):
    """The loop of :func:`pack`: fill the slots in echo order, then sort each by range
    (a stable insertion sort: the order a sort of distinct ranges gives)."""
    m = rng.shape[2]
    for q in range(frame.shape[0]):
        if not select[q]:
            continue
        f, col = frame[q], 1 if side[q] > 0 else 0
        k = count[f, col]
        if k < m:
            rng[f, col, k] = ranges[q]
            slot[f, col, k] = q
            count[f, col] = k + 1
    for f in range(rng.shape[0]):
        for col in range(2):
            for a in range(1, count[f, col]):
                r, s = rng[f, col, a], slot[f, col, a]
                b = a - 1
                while b >= 0 and rng[f, col, b] > r:
                    rng[f, col, b + 1], slot[f, col, b + 1] = rng[f, col, b], slot[f, col, b]
                    b -= 1
                rng[f, col, b + 1], slot[f, col, b + 1] = r, s


def _unpack(values, slot, k, fill):
    """Per-slot values (n, 2, m, ...) back to per-echo rows (k, ...)."""
    out = np.full((k,) + values.shape[3:], fill, dtype=float)
    used = slot >= 0
    out[slot[used]] = values[used]
    return out


def estimate_echoes(scans, probe, config, directivity=None, threads=None) -> EchoEstimates:
    """Echoes and everything estimated about them, in one pass over the frames.

    Parameters
    ----------
    scans : ScanSet
    probe : ProbePhysics
    config : MappingConfig  thresholds, windows and tolerances (gwmap.settings)
    directivity : callable or None  D(a) [rad] -> normalised directivity
        (default: the probe's)
    threads : int or None  threads the blocks of frames (:data:`gwmap.ranging.BLOCK`)
        are ranged on; None: ``os.cpu_count()``; never more than there are blocks;
        1: one loop in this thread. The estimates are the same bits whatever the count.

    Returns
    -------
    EchoEstimates
    """
    directivity = probe.directivity if directivity is None else directivity
    rc = ranging_config(probe, config)
    echoes, delay, shadow = _echoes_and_delays(scans, probe, rc, config.lag_low, config.lag_high, threads)
    return estimates_from_echoes(echoes, delay, scans, directivity, config, shadow)


def estimates_from_echoes(echoes, delay, scans, directivity, config, shadow=None) -> EchoEstimates:
    """The estimates of echoes already ranged (see :func:`estimate_echoes`).

    Parameters
    ----------
    echoes : Echoes  (k echoes)
    delay : (k,) ndarray of float  inter-receiver delay [m], NaN: unmeasured
    scans : ScanSet, or any value with ``poses`` (n, 3), ``probe_positions`` (n, 2) [m],
        ``probe_angles`` (n,) [rad] and ``header.receiver_offset`` [m]
    directivity : callable  D(a) [rad] -> normalised directivity
    config : MappingConfig
    shadow : (n_frames, 2) ndarray of bool or None  sides whose first candidate was
        the other side's residue (they abstain from the on-axis estimate)
    """
    s = scans.header.receiver_offset
    delay = np.asarray(delay, dtype=float)
    corrected = corrected_range(echoes.range, delay, s)
    half_beam = beam_half_angle(directivity, config.min_directivity)
    m = max(1, config.max_echoes)
    positions = np.asarray(scans.probe_positions, dtype=float)
    angles = np.asarray(scans.probe_angles, dtype=float)
    poses = np.asarray(scans.poses, dtype=float)
    steps = frame_steps(positions, angles, poses)
    tracks = local_tracks(positions, angles, poses, config.range_rate_window)
    rng, count, slot = pack(echoes.frame, echoes.side, corrected, echoes.n_frames, m)
    mapped = np.zeros(len(echoes), bool)
    mapped[slot[slot >= 0]] = True
    win = bearing_windows(rng, count, poses, angles, half_beam, window=config.range_rate_window, floor=config.bearing_floor,
                          unconfirmed=False, positions=positions, steps=steps if config.look_length else None, tracks=tracks,
                          arc_floor=config.window_length, reject_contradicted=config.reject_contradicted)  # fmt: skip
    motion = _unpack(win, slot, len(echoes), np.nan)
    dl = np.where(slot >= 0, np.append(delay, np.nan)[slot], np.nan)
    lo, hi = delay_windows(dl, s, config.delay_sigma)
    window = _unpack(cut_windows(win, lo, hi, config.delay_only_arcs), slot, len(echoes), np.nan)
    on_axis = on_axis_ranges(echoes, delay, scans, half_beam, config.on_axis_tolerance, config.range_rate_sensitive, tracks)
    if shadow is not None:
        on_axis = np.where(shadow, np.nan, on_axis)
    weight = look_weights(steps, angles, poses, half_beam, config.look_length, config.share_directions)
    return EchoEstimates(echoes, delay, corrected, motion, window, mapped, on_axis, half_beam, weight)


def look_weights(steps, angles, poses, half_beam, look_length, share_directions=True):
    """Evidence weight of each frame, so that the map does not depend on the sampling.

    A survey with half the step, or four times the directions, looks at each wall
    more often but learns no more about it. Each frame's evidence is therefore
    weighted by the path length it stands for over ``look_length`` (the path
    length that makes one full-weight look, fitted on the suite's tune split)
    and by its direction's share of the angular coverage
    (:func:`gwmap.estimation.bearing.direction_shares`).

    Parameters
    ----------
    steps : (n,) ndarray of float  path length each frame stands for [m]
    angles : (n,) ndarray of float  wave-axis angle [rad]
    poses : (n, 3) ndarray of float  robot poses
    half_beam : float  [rad]
    look_length : float or None  [m]; None: every frame weighs 1
    share_directions : bool  divide by the directions' overlap

    Returns
    -------
    (n,) ndarray of float
    """
    if not look_length:
        return np.ones(len(steps))
    share = direction_shares(angles, poses, half_beam) if share_directions else 1.0
    return steps / look_length * share
