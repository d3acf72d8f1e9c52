"""Frame-by-frame data checks: which frames of a survey are fit to map, and why not.

A measured survey holds frames that must not reach the map: samples that are
not numbers, saturated or dead receivers, frames with no pose, time stamps out
of order and frames recorded twice. :func:`check_frames` finds them on the raw
frames at import (``gwmap import``); :func:`check_scans` runs the checks that
still apply to a stored :class:`~gwmap.scans.ScanSet` at map time. Each skipped
frame is counted under exactly one reason, the first of :data:`REASONS` that
applies, so the counts add up to the frames skipped. The counts are stored in
the scan file's ``/metadata`` as the JSON string ``frames_skipped``.

Everything is vectorised over frames (NumPy, the per-sample statistics in one
compiled pass); the samples are visited in blocks of frames so that the
temporaries stay small.
"""

from __future__ import annotations

from bisect import bisect_right
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import json
import math
import os

from numba import njit
import numpy as np

__all__ = ["FrameChecks", "check_frames", "check_scans", "clip_run", "REASONS", "MAP_REASONS", "CLIP_RUN",
           "CLIP_OVERDRIVE", "DEAD_FRACTION"]

#: every reason a frame is skipped, in order of precedence (a frame counts under the first that applies)
REASONS = ("nonfinite", "clipped", "dead_channel", "duplicate", "time_order", "no_pose")
#: the reasons that apply to a stored scan set (finite samples, no frame times, every frame placed)
MAP_REASONS = ("clipped", "dead_channel", "duplicate")

#: consecutive samples at a channel's extreme that make a saturated (clipped) channel
#: when the samples per cycle are unknown (see :func:`clip_run`; 4 is its value at 20).
CLIP_RUN = 4
#: smallest overdrive (burst peak / ADC rail) that :func:`clip_run` is sized to find
CLIP_OVERDRIVE = 1.25
#: a channel whose RMS about its mean is below this fraction of the file's median
#: channel RMS is dead. A working receiver beside the transmitter always records the
#: direct wave, whose level varies little from frame to frame (same EMAT, same plate,
#: fixed receiver offset), so the median is that level; a receiver 40 dB below it
#: carries no direct wave (an open cable or a dead preamplifier: the noise floor).
#: Channel imbalance (10-20 %) and lift-off changes of a few dB are far above it.
DEAD_FRACTION = 0.01
_BLOCK = 1024  # frames per block of sample work
_ANGLE_DECIMALS = 6  # directions equal to 1e-6 rad are one EMAT direction (as the mapper groups them)


@dataclass(frozen=True, eq=False)
class FrameChecks:
    """Result of the data checks.

    Attributes
    ----------
    keep : (n,) ndarray of bool  frames fit to map (read-only)
    reason : (n,) ndarray of int8  index into :data:`REASONS` of each skipped frame, -1 for kept
    counts : dict of str -> int  frames skipped per reason checked (zeros included)
    """

    keep: np.ndarray
    reason: np.ndarray
    counts: dict

    @property
    def n_kept(self) -> int:
        """Frames kept."""
        return int(self.keep.sum())

    @property
    def n_skipped(self) -> int:
        """Frames skipped (the sum of ``counts``)."""
        return int(self.keep.size - self.keep.sum())

    def counts_json(self) -> str:
        """``counts`` as the JSON string stored in ``/metadata`` ``frames_skipped``."""
        return json.dumps({k: int(v) for k, v in self.counts.items()})

    def first(self, reason: str) -> int | None:
        """Index of the first frame skipped for ``reason``, or None (for messages)."""
        hit = np.flatnonzero(self.reason == REASONS.index(reason))
        return int(hit[0]) if hit.size else None


def clip_run(samples_per_cycle=None) -> int:
    """Consecutive samples at the rail that make a clipped channel, for a sampling of
    ``samples_per_cycle`` samples per cycle of the centre frequency (``1 / (f dt)``).

    An ADC saturates at its full-scale code: every sample beyond the rail reads that one
    code, so a clipped burst has flat tops of identical consecutive values at the file's
    extreme. A burst of peak ``g`` times the rail holds it for ``acos(1 / g) / pi * spc``
    samples per half cycle; the run is sized to find ``g >= CLIP_OVERDRIVE`` (25 % past
    full scale, ``0.205 spc`` samples). An unclipped crest ``A cos(w t)`` quantised with
    step ``q`` stays within half a code of its peak for ``sqrt(q / A) / pi * spc``
    samples, as long only when ``A < 2.4 q``: a crest of two codes, noise. At least 3
    samples, since two equal neighbours are a crest sampled symmetrically. Milder
    clipping distorts the burst little and is kept.
    """
    if samples_per_cycle is None or not math.isfinite(samples_per_cycle) or samples_per_cycle <= 0:
        return CLIP_RUN
    return max(3, int(samples_per_cycle * math.acos(1.0 / CLIP_OVERDRIVE) / math.pi))


def _blocks(n: int):
    return (slice(i, min(i + _BLOCK, n)) for i in range(0, n, _BLOCK))


def _channel_stats(samples: np.ndarray):
    """Per-frame finiteness and per-channel max, min and RMS about the mean.

    One compiled pass per block of frames on the samples as stored (float32 stays
    float32; sums in float64), instead of a float64 copy and four NumPy reductions:
    the same extremes, and the RMS to round-off.

    Returns
    -------
    finite : (n,) bool; cmax, cmin, rms : (n, c) float64 (NaN where a frame is not finite)
    """
    n, c = samples.shape[:2]
    finite = np.empty(n, bool)
    cmax, cmin, rms = (np.full((n, c), np.nan) for _ in range(3))

    def block(b):
        x = np.asarray(samples[b])
        if x.dtype not in (np.float32, np.float64):
            x = x.astype(np.float64)
        _stats_block(np.ascontiguousarray(x), finite[b], cmax[b], cmin[b], rms[b])

    # blocks write disjoint rows, and the compiled loop releases the GIL: the same
    # statistics on any number of threads
    blocks = list(_blocks(n))
    with ThreadPoolExecutor(max(1, min(len(blocks), os.cpu_count() or 1))) as pool:
        list(pool.map(block, blocks))
    return finite, cmax, cmin, rms


@njit(cache=True, nogil=True)
def _stats_block(x, finite, cmax, cmin, rms):
    """:func:`_channel_stats` of one block x (b, c, m) into its rows of the outputs
    (a frame with a non-finite sample keeps NaN statistics on every channel)."""
    b, c, m = x.shape
    for f in range(b):
        ok = _all_finite(x[f])
        finite[f] = ok
        if not ok or m == 0:
            continue
        for ch in range(c):
            cmax[f, ch], cmin[f, ch], rms[f, ch] = _finite_stats(x[f, ch])


@njit(cache=True)
def _all_finite(rows):
    """Whether every sample of one frame (c, m) is finite: x - x == 0 holds for a finite
    x only, and an and over booleans, taken without branches, vectorises (a float sum
    would need reassociation, under which the compiler may fold x - x to 0)."""
    c, m = rows.shape
    ok = True
    for ch in range(c):
        for i in range(m):
            v = rows[ch, i]
            ok &= v - v == 0
    return ok


@njit(cache=True, fastmath={"nnan", "ninf", "nsz", "reassoc", "contract"})
def _finite_stats(row):
    """Max, min and RMS about the mean of one finite channel (m,), m > 0. Only called on
    finite samples, so the no-NaN / no-infinity flags hold (the extremes start from the
    first sample, not from +-inf, which those flags would make undefined); reassociation
    lets the sums and extremes vectorise (the extremes are exact, the RMS equal to
    round-off)."""
    m = row.shape[0]
    hi = lo = float(row[0])
    total = 0.0
    for i in range(m):
        v = float(row[i])
        hi = v if v > hi else hi  # a select, not max(): it vectorises
        lo = v if v < lo else lo
        total += v
    mean, ss = total / m, 0.0
    for i in range(m):
        d = float(row[i]) - mean
        ss += d * d
    return hi, lo, math.sqrt(ss / m)


def _has_run(rows: np.ndarray, values: np.ndarray, run: int) -> np.ndarray:
    """(k,) bool: row i holds ``run`` or more consecutive samples equal to ``values[i]``."""
    if rows.shape[-1] < run:
        return np.zeros(len(rows), bool)
    eq = rows == values[:, None]
    c = np.concatenate([np.zeros((len(rows), 1), np.int64), np.cumsum(eq, axis=1)], axis=1)
    return ((c[:, run:] - c[:, :-run]) == run).any(axis=1)


def _clipped(samples, finite, cmax, cmin, run) -> np.ndarray:
    """(n,) bool: a channel holds a run of ``run`` samples at the file's top or bottom rail."""
    n = len(finite)
    out = np.zeros(n, bool)
    if not finite.any():
        return out
    for ext, rail, ok in ((cmax, np.max(cmax[finite]), lambda r: r > 0), (cmin, np.min(cmin[finite]), lambda r: r < 0)):
        if not ok(rail):  # a flat stretch at zero is silence, not saturation
            continue
        f, ch = np.nonzero(finite[:, None] & (ext == rail))
        for b in _blocks(len(f)):  # candidates only: channels that reach the rail
            rows = np.asarray(samples[f[b], ch[b]], dtype=np.float64)
            out[f[b][_has_run(rows, np.full(len(rows), rail), run)]] = True
    return out


def _dead(finite, rms, fraction) -> np.ndarray:
    """(n,) bool: a channel is constant (all zeros included) or far below the file's median RMS."""
    if not finite.any():
        return np.zeros(len(finite), bool)
    level = float(np.median(rms[finite]))
    return finite & ((rms == 0) | (rms < fraction * level)).any(axis=1)


def _previous_same(directions, n) -> np.ndarray:
    """(n,) int: index of the previous frame of the same direction (all frames one direction
    when ``directions`` is None), -1 for the first of each."""
    prev = np.full(n, -1, np.int64)
    if n < 2:
        return prev
    if directions is None:
        prev[1:] = np.arange(n - 1)
        return prev
    key = np.round(np.mod(np.asarray(directions, dtype=np.float64), 2 * math.pi), _ANGLE_DECIMALS)
    key[key == round(2 * math.pi, _ANGLE_DECIMALS)] = 0.0  # 2 pi - 1e-9 rounds up: the same direction as 0
    order = np.lexsort((np.arange(n), key))
    same = key[order[1:]] == key[order[:-1]]
    prev[order[1:][same]] = order[:-1][same]
    return prev


def _duplicates(samples, prev, stamps, bad) -> np.ndarray:
    """(n,) bool: equal to its previous same-direction frame in every stamp and every sample."""
    cand = np.flatnonzero((prev >= 0) & ~bad)
    for s in stamps:
        cand = cand[np.all(np.asarray(s)[cand] == np.asarray(s)[prev[cand]], axis=tuple(range(1, np.ndim(s))))]
    out = np.zeros(len(prev), bool)
    for b in _blocks(len(cand)):
        c = cand[b]
        same = (np.asarray(samples[c]) == np.asarray(samples[prev[c]])).all(axis=(1, 2))
        out[c[same]] = True
    return out


def _longest_ordered(t: np.ndarray) -> np.ndarray:
    """(k,) bool: a longest non-decreasing subsequence of ``t`` (patience sorting, O(k log k))."""
    tails, tail_idx = [], []
    parent = np.full(len(t), -1, np.int64)
    for i, v in enumerate(t.tolist()):
        j = bisect_right(tails, v)
        if j:
            parent[i] = tail_idx[j - 1]
        if j == len(tails):
            tails.append(v)
            tail_idx.append(i)
        else:
            tails[j], tail_idx[j] = v, i
    keep = np.zeros(len(t), bool)
    i = tail_idx[-1] if tail_idx else -1
    while i >= 0:
        keep[i] = True
        i = parent[i]
    return keep


def _time_order(times, directions, bad) -> np.ndarray:
    """(n,) bool: frames out of time order.

    The fewest frames are dropped so that the kept times never decrease (a longest
    non-decreasing subsequence): one frame with a wild time stamp costs that frame,
    not every frame after it. Equal times are in order (the directions of one stop
    may share a stamp), except a frame of the same direction as the previous kept
    one at the same time, which cannot be a new shot. Non-finite times are out of order.
    """
    t = np.asarray(times, dtype=np.float64)
    out = ~np.isfinite(t) & ~bad
    cand = np.flatnonzero(np.isfinite(t) & ~bad)
    out[cand[~_longest_ordered(t[cand])]] = True
    kept = np.flatnonzero(~bad & ~out)
    if kept.size > 1:
        prev = _previous_same(None if directions is None else np.asarray(directions)[kept], kept.size)
        has = prev >= 0
        out[kept[has][t[kept[has]] == t[kept[prev[has]]]]] = True
    return out


def check_frames(samples, times=None, directions=None, *, no_pose=None, stamps=(), samples_per_cycle=None,
                 dead_fraction: float = DEAD_FRACTION) -> FrameChecks:  # fmt: skip
    """Check frames one by one; each bad frame is skipped under the first reason that applies.

    Reasons, in order of precedence (:data:`REASONS`):

    - ``nonfinite``: a sample is NaN or infinite.
    - ``clipped``: a channel holds ``clip_run(samples_per_cycle)`` or more consecutive
      samples at its own maximum (minimum) that is also the file's maximum (minimum)
      over all finite frames: the ADC's rail (see :func:`clip_run`).
    - ``dead_channel``: a channel is constant (all zeros included) or its RMS about
      its mean is below ``dead_fraction`` of the median channel RMS of the file.
    - ``duplicate``: a frame equal, in every sample, in its time (when ``times`` is
      given) and in every array of ``stamps``, to the previous frame of the same
      direction (directions equal to 1e-6 rad).
    - ``time_order`` (only with ``times``): see :func:`_time_order`; the kept frames'
      times never decrease.
    - ``no_pose`` (only with ``no_pose``): the frame has no pose (e.g. outside the pose log).

    Parameters
    ----------
    samples : (n, c, m) array_like of float
        A-scans (any amplitude unit), float32 or float64.
    times : (n,) array_like of float or None
        Each frame's time [s].
    directions : (n,) array_like of float or None
        Each frame's EMAT direction [rad] (relative to the robot, or in the plate frame);
        None: all frames one direction.
    no_pose : (n,) array_like of bool or None
        Frames without a pose.
    stamps : sequence of (n, ...) arrays
        Further per-frame values a duplicate must repeat (e.g. the probe placement).
    samples_per_cycle : float or None
        ``1 / (f dt)`` of the centre frequency f [Hz] and sample interval dt [s], which
        sizes the clipping run (:func:`clip_run`); None: :data:`CLIP_RUN`.
    dead_fraction : float
        RMS fraction of the file's median below which a channel is dead.

    Returns
    -------
    FrameChecks
        ``counts`` holds every reason checked: the first four always, ``time_order``
        with ``times``, ``no_pose`` with ``no_pose``.
    """
    n = len(samples)
    finite, cmax, cmin, rms = _channel_stats(samples)
    masks = {"nonfinite": ~finite}
    masks["clipped"] = _clipped(samples, finite, cmax, cmin, clip_run(samples_per_cycle)) & finite
    masks["dead_channel"] = _dead(finite, rms, float(dead_fraction))
    bad = masks["nonfinite"] | masks["clipped"] | masks["dead_channel"]
    dup_stamps = list(stamps) + ([np.asarray(times, dtype=np.float64)] if times is not None else [])
    masks["duplicate"] = _duplicates(samples, _previous_same(directions, n), dup_stamps, bad)
    bad |= masks["duplicate"]
    if times is not None:
        masks["time_order"] = _time_order(times, directions, bad)
    if no_pose is not None:
        masks["no_pose"] = np.asarray(no_pose, dtype=bool)
    return _combine(masks, n)


def _combine(masks: dict, n: int) -> FrameChecks:
    reason = np.full(n, -1, np.int8)
    counts = {}
    for name in REASONS:  # precedence: a frame takes the first reason that applies
        if name in masks:
            hit = masks[name] & (reason < 0)
            reason[hit] = REASONS.index(name)
            counts[name] = int(hit.sum())
    keep = reason < 0
    keep.flags.writeable = False
    reason.flags.writeable = False
    return FrameChecks(keep, reason, counts)


def check_scans(scans, **options) -> FrameChecks:
    """The checks that apply to a stored scan set, at map time: :data:`MAP_REASONS`.

    A :class:`~gwmap.scans.ScanSet` holds finite samples and no frame times, so only
    ``clipped``, ``dead_channel`` and ``duplicate`` apply; a duplicate must also repeat
    the previous same-direction frame's probe position and angle.

    Parameters
    ----------
    scans : ScanSet
    **options : ``dead_fraction`` of :func:`check_frames`; the clipping run comes from
        the header's frequency and dt

    Returns
    -------
    FrameChecks  with ``counts`` of :data:`MAP_REASONS`
    """
    poses = np.asarray(scans.poses)
    angles = np.asarray(scans.probe_angles)
    spc = 1.0 / (scans.header.frequency * scans.header.dt)
    res = check_frames(scans.samples, None, angles - poses[:, 2], stamps=(scans.probe_positions, angles),
                       samples_per_cycle=spc, **options)  # fmt: skip
    return FrameChecks(res.keep, res.reason, {k: res.counts[k] for k in MAP_REASONS})
