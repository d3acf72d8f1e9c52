"""Inverse sensor models for the wide bidirectional SH beam, and the mapper.

An echo at range R on one side of the EMAT axis says: some reflector lies on
the arc |r - R| < tau inside the beam, and (for the first echo) nothing
reflects closer. Evidence is weighted by the normalised transmit directivity
D(a) at the cell's bearing offset a from the side's axis, and only cells with
D >= ``min_directivity`` (the beam) are touched. Log-odds are summed over all
measurements and clamped once at the end, so the map does not depend on the
order of the measurements (Thrun, Burgard, Fox 2006, ch. 9, with l_0 = 0).

Models (``mapping.sensor_model``):

* ``paper`` - the reference work's model: occupied arc at every echo, free
  space inside the first echo, a side without an echo says nothing.
* ``tangent`` - two facts of specular reflection. (1) A reflector
  only returns an echo when its normal points at the EMAT, so "no echo before
  R" says nothing about a wall seen obliquely: evidence is kept per
  orientation bin (24 bins of 15 deg), each cell's evidence going to the bin
  of the direction from the cell to the EMAT; a cell is occupied if any
  orientation is, else it takes the sum of its free evidence (after
  Konolige, "Improved occupancy grids for map building", Autonomous Robots 4
  (1997) 351-367). A side without any echo is then free space (for the facing
  orientation) out to the window's range. (2) The range rate along the path
  gives the reflector's bearing, which cuts each arc down to a short window
  (see :class:`TangentModel`).
* ``delay`` (default) - ``tangent`` plus each echo's bearing magnitude from
  the path difference between the two receivers, which corrects its range and
  narrows its arc (see :class:`DelayModel`).
"""

from dataclasses import dataclass
import math

import numpy as np
from numba import njit

from ..geometry import GridSpec
from .grid import OccupancyMap, logit

__all__ = ["SENSOR_MODELS", "SensorModel", "PaperModel", "TangentModel", "DelayModel", "build_map", "bearing_windows",
           "delay_windows", "corrected_range", "beam_half_angle"]


@njit(cache=True, fastmath=True)
def _integrate(acc, x0, y0, res, px, py, ang, rng, nech, win, r_empty, dtab, dmin, amax, tau, l_occ, l_free, free_empty):
    """Add the evidence of every (frame, side) to ``acc`` (n_bins, ny, nx).

    Evidence goes to the orientation bin of the direction from the cell to the
    EMAT (the normal a specular reflector there must have); with one bin this
    is the plain occupancy grid. rng : (n, 2, m) echo ranges (ascending);
    nech : (n, 2) echo counts; win : (n, 2, m, 4) two windows
    (lo1, hi1, lo2, hi2) of the signed bearing offset [rad] that may hold each
    echo's reflector;
    dtab : D(|a|) at |a| = i pi / (len-1).
    """
    nb, ny, nx = acc.shape
    ntab = dtab.shape[0] - 1
    for f in range(px.shape[0]):
        for sd in range(2):
            phi = ang[f] + (math.pi if sd == 0 else 0.0)
            ne = nech[f, sd]
            if ne == 0 and not free_empty:
                continue
            r_far = (rng[f, sd, ne - 1] + tau) if ne > 0 else r_empty
            r_free = (rng[f, sd, 0] - tau) if ne > 0 else r_empty
            # bounding box of the beam's sector: apex, arc ends, and the arc's
            # extreme points where it crosses a multiple of 90 deg
            bx0 = bx1 = px[f]
            by0 = by1 = py[f]
            for q in range(-1, 6):
                t = phi - amax if q == -1 else (phi + amax if q == 0 else (math.floor((phi - amax) / (0.5 * math.pi)) + q) * 0.5 * math.pi)
                if q > 0 and not (phi - amax <= t <= phi + amax):
                    continue
                ex = px[f] + r_far * math.cos(t)
                ey = py[f] + r_far * math.sin(t)
                bx0 = min(bx0, ex)
                bx1 = max(bx1, ex)
                by0 = min(by0, ey)
                by1 = max(by1, ey)
            i0 = max(0, int((bx0 - x0) / res) - 1)
            i1 = min(nx, int((bx1 - x0) / res) + 2)
            j0 = max(0, int((by0 - y0) / res) - 1)
            j1 = min(ny, int((by1 - y0) / res) + 2)
            c = math.cos(phi)
            s = math.sin(phi)
            for j in range(j0, j1):
                dy = y0 + (j + 0.5) * res - py[f]
                for i in range(i0, i1):
                    dx = x0 + (i + 0.5) * res - px[f]
                    r = math.sqrt(dx * dx + dy * dy)
                    if r > r_far or r == 0.0:
                        continue
                    along = dx * c + dy * s
                    if along <= 0.0:
                        continue
                    a_s = math.atan2(-dx * s + dy * c, along)
                    a = abs(a_s)
                    d = dtab[int(a / math.pi * ntab + 0.5)]
                    if d < dmin:
                        continue
                    b = 0
                    if nb > 1:
                        normal = math.atan2(-dy, -dx) + math.pi  # in [0, 2 pi]
                        b = int(normal / (2 * math.pi) * nb + 0.5) % nb
                    if r < r_free:
                        acc[b, j, i] += d * l_free
                        continue
                    for e in range(ne):
                        if abs(r - rng[f, sd, e]) < tau:
                            w = win[f, sd, e]
                            if (w[0] <= a_s <= w[1]) or (w[2] <= a_s <= w[3]):
                                acc[b, j, i] += d * l_occ
                            break


def _combine(acc, clamp):
    """Per-cell log-odds from the orientation bins: the most occupied orientation
    if any is occupied, else the sum of the free evidence (each clamped)."""
    acc = np.clip(acc, -clamp, clamp)
    if acc.shape[0] == 1:
        return acc[0]
    top = acc.max(axis=0)
    return np.where(top > 0, top, np.clip(acc.sum(axis=0), -clamp, clamp))


@dataclass(frozen=True)
class SensorModel:
    """Parameters shared by the inverse sensor models.

    Parameters
    ----------
    p_occupied, p_free : float  probabilities of one full-weight occupied / free observation
    arc_width : float  full width 2 tau of the occupied arc [m]
    min_directivity : float  cells with D(a) below this are outside the beam
    clamp : float  |log-odds| bound
    """

    p_occupied: float = 0.75
    p_free: float = 0.35
    arc_width: float = 8e-3
    min_directivity: float = 0.3
    clamp: float = 6.0

    name = "base"
    uses_delays = False
    free_when_empty = False
    orientation_bins = 1
    bearing_from_motion = False
    unconfirmed_arcs = True


class PaperModel(SensorModel):
    """The reference work's inverse sensor model (see the module docstring)."""

    name = "paper"


class TangentModel(SensorModel):
    """Orientation-aware evidence with the reflector's bearing from the range rate along the path.

    For a reflector at q and the EMAT at p moving along t, dR/ds = -t . (q - p)/R
    for a point (corner) and for the foot point on a wall alike, so the slope of
    the first-echo range over a few consecutive poses gives the angle beta
    between the motion and the reflector, cos(beta) = -dR/ds (the "regions of
    constant depth" idea of Leonard and Durrant-Whyte, *Directed Sonar Sensing
    for Mobile Robot Navigation*, 1992). The occupied arc is then cut down to
    the bearing window beta +- its uncertainty (from the fit, at least 3 deg)
    instead of the whole beam; an echo whose bearing cannot be fitted (too few
    consistent neighbours) gives free space but no arc.
    """

    name = "tangent"
    free_when_empty = True
    orientation_bins = 24
    bearing_from_motion = True
    unconfirmed_arcs = False


class DelayModel(TangentModel):
    """:class:`TangentModel` with each echo's bearing magnitude from the two receivers.

    An echo from a reflector at bearing theta off the axis reaches the
    receivers (at +-s along the axis) with path difference Delta = 2 s cos(theta)
    (:func:`gwmap.ranging.pair_delays`), so |theta| = acos(Delta / 2 s) within
    the delay's uncertainty ``delay_sigma``. Two things follow, where Delta is
    measured:

    * the range: the near receiver's path is x0 = R + |q - s a| for a
      reflector at range R and bearing theta, not 2 R - s, so
      R = (x0^2 - s^2) / (2 (x0 - s cos(theta))) instead of (x0 + s) / 2, which
      ranges an echo from 20 deg off the axis 1.2 mm long (at s = 40 mm);
    * the arc: the range-rate windows are cut to |a| in [theta_lo, theta_hi];
      an echo without a range-rate fit gets the two delay windows +-theta
      (left or right of the axis is not known from the delay).

    Without delays it is :class:`TangentModel`.
    """

    name = "delay"
    uses_delays = True
    # [m] the delay's scatter is 0.1-0.2 mm on clean on-axis echoes, but echoes on a
    # map overlap; swept 1-3 mm on the four built-in full-wave scan sets (paper,
    # l-shape, round-holes, oblique): mean edge F1 0.730/0.744/0.741/0.724 at
    # 1/1.5/2/3 mm, a plateau from 1.5 to 2 mm
    delay_sigma = 1.5e-3


#: name -> inverse sensor model class (``mapping.sensor_model``)
SENSOR_MODELS = {"paper": PaperModel, "tangent": TangentModel, "delay": DelayModel}


def _runs(poses, angles, tol=1e-6):
    """Frames grouped into straight runs: same direction offset, same heading,
    consecutive poses a small step apart. Returns a list of (frames, s) with s
    the distance along the run [m]."""
    poses = np.asarray(poses, dtype=float)
    offset = np.round(np.mod(np.asarray(angles) - poses[:, 2], 2 * np.pi), 6)
    out = []
    for off in np.unique(offset):
        idx = np.nonzero(offset == off)[0]
        if len(idx) < 2:
            continue
        steps = np.hypot(*np.diff(poses[idx, :2], axis=0).T)
        step = np.median(steps[steps > 0]) if np.any(steps > 0) else 0.0
        start = 0
        for k in range(1, len(idx) + 1):
            brk = k == len(idx)
            if not brk:
                a, b = poses[idx[k - 1]], poses[idx[k]]
                same_heading = abs(math.remainder(a[2] - b[2], 2 * math.pi)) < tol
                d = math.hypot(b[0] - a[0], b[1] - a[1])
                along = (b[0] - a[0]) * math.cos(a[2]) + (b[1] - a[1]) * math.sin(a[2])
                brk = not (same_heading and 0 < d <= 3 * step and along > 0.99 * d)
            if brk:
                run = idx[start:k]
                if len(run) >= 3:
                    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[run, :2], axis=0).T))])
                    out.append((run, s))
                start = k
    return out


def bearing_windows(ranges, counts, poses, angles, half_beam, window=3, floor=math.radians(3.0), unconfirmed=True):
    """Signed bearing-offset windows of every echo from its range rate along the path.

    An echo is followed to the neighbouring poses of its straight run by the
    echo of closest range that a single reflector allows (|dR| <= |ds|); a line
    fitted to R(s) over the +-``window`` poses gives dR/ds = -cos(beta).

    Parameters
    ----------
    ranges : (n, 2, m) ndarray of float  echo ranges per frame and side, ascending [m]
    counts : (n, 2) ndarray of int  echoes per frame and side
    poses : (n, 3) ndarray of float  robot pose x, y [m], heading [rad]
    angles : (n,) ndarray of float  wave-axis angle [rad]
    half_beam : float  half-angle of the beam [rad]
    window : int  poses on each side of a frame used in the range-rate fit
    floor : float  smallest half-width of a window [rad]
    unconfirmed : bool  keep the whole beam where no slope can be fitted (else NaN
        windows: no arc, and marked as unfitted, unlike an echo whose fitted
        bearing lies outside the beam, which gets the empty window (pi, -pi))

    Returns
    -------
    (n, 2, m, 4) ndarray of float [rad]: two windows (lo1, hi1, lo2, hi2) per
    echo; the two candidate bearings +-beta about the motion both stay when
    both fall in the beam.
    """
    n, _, m = ranges.shape
    full = [-math.pi, math.pi, math.pi, -math.pi] if unconfirmed else [math.nan] * 4
    win = np.tile(np.array(full), (n, 2, m, 1))
    for run, s in _runs(poses, angles):
        heading = poses[run[0], 2]
        for col in range(2):
            for i in range(len(run)):
                f = run[i]
                phi = angles[f] + (math.pi if col == 0 else 0.0)
                for e in range(counts[f, col]):
                    R = ranges[f, col, e]
                    ss, rr = [0.0], [R]
                    for j in range(max(0, i - window), min(len(run), i + window + 1)):
                        if j == i:
                            continue
                        g = run[j]
                        cand = ranges[g, col, : counts[g, col]]
                        if cand.size == 0:
                            continue
                        best = int(np.argmin(np.abs(cand - R)))
                        if abs(cand[best] - R) <= abs(s[j] - s[i]) * 1.05 + 2e-3:
                            ss.append(s[j] - s[i])
                            rr.append(cand[best])
                    if len(ss) < 3:
                        continue
                    ss_a = np.asarray(ss)
                    rr_a = np.asarray(rr)
                    A = np.stack([ss_a, np.ones(len(ss_a))], axis=1)
                    coef = np.linalg.lstsq(A, rr_a, rcond=None)[0]
                    resid = rr_a - A @ coef
                    sxx = float(np.sum((ss_a - ss_a.mean()) ** 2))
                    dof = len(ss_a) - 2
                    sm = math.sqrt(float(resid @ resid) / dof / sxx) if dof > 0 and sxx > 0 else 0.0
                    beta = math.acos(max(-1.0, min(1.0, -float(coef[0]))))
                    dbeta = max(floor, sm / max(math.sin(beta), 1e-3))
                    cands = []
                    for sign in (1.0, -1.0):
                        a = math.remainder(heading + sign * beta - phi, 2 * math.pi)
                        if abs(a) <= half_beam + dbeta:
                            cands.append(a)
                    if not cands:
                        win[f, col, e] = (math.pi, -math.pi, math.pi, -math.pi)  # nothing in the beam fits
                        continue
                    a1, a2 = cands[0], cands[-1]
                    win[f, col, e] = (a1 - dbeta, a1 + dbeta, a2 - dbeta, a2 + dbeta)
    return win


def delay_windows(delay, receiver_offset, sigma):
    """Bearing-magnitude window [theta_lo, theta_hi] [rad] of each echo from its
    inter-receiver delay Delta = 2 s cos(theta) +- sigma (NaN stays NaN).

    A measured Delta above 2 s (noise, or an overlapping echo) means "on the
    axis": it is clipped to 2 s, so the window is [0, acos(1 - sigma / 2 s)],
    never narrower.

    Parameters
    ----------
    delay : ndarray of float  Delta [m]
    receiver_offset : float  s [m]
    sigma : float  uncertainty of Delta [m]

    Returns
    -------
    (lo, hi) : two ndarrays like ``delay`` [rad]
    """
    two_s = 2.0 * receiver_offset
    d = np.minimum(np.asarray(delay, dtype=float), two_s)
    lo = np.arccos(np.clip((d + sigma) / two_s, -1.0, 1.0))
    hi = np.arccos(np.clip((d - sigma) / two_s, -1.0, 1.0))
    return lo, hi


def corrected_range(R, delay, receiver_offset):
    """Range [m] of an echo ranged as R = (x0 + s) / 2 (on the axis), given its
    inter-receiver delay: R' = (x0^2 - s^2) / (2 (x0 - s cos(theta))) with
    cos(theta) = Delta / 2 s (NaN delay: R unchanged). Exact for a point
    reflector or a wall's foot point (its image source) at bearing theta."""
    s = receiver_offset
    R = np.asarray(R, dtype=float)
    c = np.clip(np.asarray(delay, dtype=float) / (2 * s), -1.0, 1.0)
    x0 = 2 * R - s
    out = (x0**2 - s**2) / (2 * (x0 - s * np.nan_to_num(c, nan=1.0)))
    return np.where(np.isfinite(delay) & (x0 > s), out, R)


def _cut_windows(win, lo, hi):
    """Intersect bearing windows (n, 2, m, 4) with the delay's |a| in [lo, hi] (n, 2, m).

    Each window is cut against both -[hi, lo] and [lo, hi] (a window across the
    axis keeps its pieces on both sides); an unfitted echo (NaN windows) gets
    the two delay windows; an empty window (bearing fitted outside the beam)
    stays empty. The pieces are returned as (hull of the pieces on the - side,
    hull on the + side); NaN ``lo`` leaves the windows as they are.
    """
    out = win.copy()
    for idx in zip(*np.nonzero(np.isfinite(lo))):
        w = win[idx]
        lo_, hi_ = float(lo[idx]), float(hi[idx])
        if np.all(np.isnan(w)):
            out[idx] = (-hi_, -lo_, lo_, hi_)
            continue
        neg = [math.inf, -math.inf]
        pos = [math.inf, -math.inf]
        for a, b in ((w[0], w[1]), (w[2], w[3])):
            if not (a <= b):  # empty or NaN
                continue
            for side, (p, q) in ((neg, (-hi_, -lo_)), (pos, (lo_, hi_))):
                x, y = max(a, p), min(b, q)
                if x <= y:
                    side[0] = min(side[0], x)
                    side[1] = max(side[1], y)
        out[idx] = (neg[0], neg[1], pos[0], pos[1]) if (neg[0] <= neg[1] or pos[0] <= pos[1]) else (math.pi, -math.pi, math.pi, -math.pi)
    return out


def beam_half_angle(directivity, min_directivity):
    """Half-angle [rad] of the main lobe where D >= ``min_directivity``.

    Searched over [0, pi/2] only: the PPM EMAT is bidirectional, D(pi - a) =
    D(a), so a search to pi would return pi (the back lobe of the same side).
    """
    th = np.linspace(0, np.pi / 2, 901)
    d = np.asarray(directivity(th)) >= min_directivity
    if not d[0]:
        return math.pi / 2
    below = np.nonzero(~d)[0]
    return float(th[below[0] - 1]) if len(below) else math.pi / 2


def build_map(echoes, positions, angles, directivity, model: SensorModel, resolution, max_range, grid=None, max_echoes=4, poses=None,
              delays=None, receiver_offset=None):  # fmt: skip
    """Occupancy map from echoes and poses; never looks at the true geometry.

    Parameters
    ----------
    echoes : gwmap.ranging.Echoes
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis direction per frame [rad]
    directivity : callable  normalised D(a) of the bearing offset a [rad]
    model : SensorModel
    resolution : float  cell size [m]
    max_range : float  the longest range the scans can see [m] (extent, empty sides)
    grid : GridSpec or None  default: the poses' box grown by ``max_range``
    max_echoes : int  echoes per side used
    poses : (n, 3) ndarray of float or None  robot poses, for models that use the motion
    delays : (k,) ndarray of float or None  inter-receiver delay of each echo [m]
        (NaN: unmeasured), for models that use it
    receiver_offset : float or None  s [m], with ``delays``

    Returns
    -------
    OccupancyMap
    """
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    if grid is None:
        lo = positions.min(axis=0)
        hi = positions.max(axis=0)
        grid = GridSpec.covering(lo[0], lo[1], hi[0], hi[1], resolution, margin=max_range)
    m = max(1, max_echoes)
    rng = np.zeros((n, 2, m))
    dl = np.full((n, 2, m), np.nan)
    nech = np.zeros((n, 2), np.int64)
    use_delays = model.uses_delays and delays is not None and receiver_offset is not None
    ranges = np.asarray(echoes.range, dtype=float)
    if use_delays:
        delays = np.asarray(delays, dtype=float)
        ranges = corrected_range(ranges, delays, receiver_offset)
    for q, (f, sd, r) in enumerate(zip(echoes.frame, echoes.side, ranges)):
        col = 1 if sd > 0 else 0
        k = nech[f, col]
        if k < m:
            rng[f, col, k] = r
            if use_delays:
                dl[f, col, k] = delays[q]
            nech[f, col] = k + 1
    for f in range(n):
        for col in range(2):
            k = nech[f, col]
            if k:
                o = np.argsort(rng[f, col, :k])
                rng[f, col, :k] = rng[f, col, :k][o]
                dl[f, col, :k] = dl[f, col, :k][o]
    table = np.asarray(directivity(np.linspace(0, np.pi, 1801)), dtype=float)
    half_beam = beam_half_angle(directivity, model.min_directivity)
    if model.bearing_from_motion and poses is not None:
        win = bearing_windows(rng, nech, poses, np.asarray(angles, dtype=float), half_beam,
                              unconfirmed=model.unconfirmed_arcs)  # fmt: skip
    else:
        win = np.tile(np.array([-math.pi, math.pi, math.pi, -math.pi]), (n, 2, m, 1))
    if use_delays:
        lo, hi = delay_windows(dl, receiver_offset, model.delay_sigma)
        win = _cut_windows(win, lo, hi)
    acc = np.zeros((model.orientation_bins,) + grid.shape)
    _integrate(
        acc, grid.origin[0], grid.origin[1], grid.resolution,
        positions[:, 0].copy(), positions[:, 1].copy(), np.asarray(angles, dtype=float),
        rng, nech, win, float(max_range), table, model.min_directivity, min(half_beam + 1e-3, math.pi), model.arc_width / 2,
        float(logit(model.p_occupied)), float(logit(model.p_free)), model.free_when_empty,
    )  # fmt: skip
    return OccupancyMap(_combine(acc, model.clamp), grid)
