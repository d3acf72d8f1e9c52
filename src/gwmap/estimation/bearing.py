"""Bearing of each echo's reflector: from the range rate along the path, and from
the two receivers' path difference.

* Range rate (:func:`bearing_windows`): for a reflector at q and the EMAT at p
  moving along t, dR/ds = -t . (q - p)/R for a point (corner) and for the foot
  point on a wall alike, so the slope of the first-echo range over a few
  consecutive poses gives the angle beta between the motion and the reflector,
  cos(beta) = -dR/ds (the "regions of constant depth" idea of Leonard and
  Durrant-Whyte, *Directed Sonar Sensing for Mobile Robot Navigation*, 1992).
* Path difference (:func:`delay_windows`): Delta = 2 s cos(theta), theta the
  bearing off the axis (:func:`gwmap.estimation.delays.pair_delays`); it also
  corrects the range (:func:`corrected_range`).
"""

import math

from numba import njit
import numpy as np

from .numerics import fma as _fma, py_max, py_min, remainder

__all__ = ["bearing_windows", "delay_windows", "corrected_range", "cut_windows", "beam_half_angle", "local_tracks", "frame_steps", "direction_shares", "track_arrays"]


#: largest ratio of the across- to the along-track spread of a neighbourhood still
#: taken as straight (0.3: a turn of ~17 deg inside the window, far more than odometry
#: jitter of a few mm over a window of 6 steps, far less than a path corner)
MAX_ACROSS = 0.3


def local_tracks(positions, angles, poses, window=3, max_across=MAX_ACROSS):
    """Each frame's neighbourhood along the path, for the range-rate fit.

    Frames of the same EMAT direction (relative to the heading) are taken in
    acquisition order; a frame's neighbours are up to ``window`` frames either
    side, up to a gap of more than 3 median steps (or a repeated position). The
    motion there is the principal direction of the neighbours' EMAT centres, and
    each neighbour's distance along it is its projection: no exact headings or
    step lengths are assumed, so noisy odometry (jitter in position and heading)
    keeps its neighbourhoods, and a fixed-heading robot moving sideways has them
    too. A neighbourhood that is not straight (a path corner: across-track
    spread above ``max_across`` of the along-track spread) gives none.

    Parameters
    ----------
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis angle [rad]
    poses : (n, 3) ndarray of float  robot pose x, y [m], heading [rad]
    window : int  neighbours each side
    max_across : float  straightness bound (see above)

    Returns
    -------
    list of (n,) entries: None, or (neighbours (j,) int, s (j,) float [m] along the
    motion from the frame, motion direction [rad])
    """
    positions = np.asarray(positions, dtype=float)
    offset = np.round(np.mod(np.asarray(angles) - np.asarray(poses)[:, 2], 2 * np.pi), 6)
    out = [None] * len(positions)
    for off in np.unique(offset):
        idx = np.nonzero(offset == off)[0]
        if len(idx) < 3:
            continue
        gaps = np.hypot(*np.diff(positions[idx], axis=0).T)
        step = np.median(gaps[gaps > 0]) if np.any(gaps > 0) else 0.0
        ok = (gaps > 0) & (gaps <= 3 * step)  # link k joins idx[k] and idx[k + 1]
        lo, hi, cov = _neighbourhoods(positions, idx, ok, int(window))
        fit = np.nonzero(hi - lo >= 2)[0]
        if len(fit) == 0:
            continue
        w, v = np.linalg.eigh(cov[fit])  # the same LAPACK call per matrix as one at a time
        start, nb, along, motion = _track_lines(positions, idx, lo[fit], hi[fit], fit, w, v, max_across**2)
        for q, i in enumerate(fit):
            if start[q + 1] > start[q]:
                out[idx[i]] = (nb[start[q] : start[q + 1]], along[start[q] : start[q + 1]], float(motion[q]))
    return out


@njit(cache=True)
def _neighbourhoods(positions, idx, ok, window):
    """Each frame's run of neighbours lo..hi (indices into ``idx``) and the scatter
    matrix c^T c of their centres about their mean (computed as numpy's mean and
    OpenBLAS's syrk do: a running sum, and one fused multiply-add per point)."""
    n = idx.shape[0]
    lo, hi = np.empty(n, np.int64), np.empty(n, np.int64)
    cov = np.zeros((n, 2, 2))
    for i in range(n):
        a = i
        while a > 0 and i - a < window and ok[a - 1]:
            a -= 1
        b = i
        while b < n - 1 and b - i < window and ok[b]:
            b += 1
        lo[i], hi[i] = a, b
        if b - a < 2:
            continue
        m0, m1 = positions[idx[a], 0], positions[idx[a], 1]
        for j in range(a + 1, b + 1):
            m0 += positions[idx[j], 0]
            m1 += positions[idx[j], 1]
        m0, m1 = m0 / (b - a + 1), m1 / (b - a + 1)
        for j in range(a, b + 1):
            c0, c1 = positions[idx[j], 0] - m0, positions[idx[j], 1] - m1
            cov[i, 0, 0] = _fma(c0, c0, cov[i, 0, 0])
            cov[i, 0, 1] = _fma(c0, c1, cov[i, 0, 1])
            cov[i, 1, 1] = _fma(c1, c1, cov[i, 1, 1])
        cov[i, 1, 0] = cov[i, 0, 1]
    return lo, hi, cov


@njit(cache=True)
def _track_lines(positions, idx, lo, hi, fit, w, v, across2):
    """The straight neighbourhoods among those fitted: neighbours, their distance
    along the motion (as numpy's matrix-vector product gives it) and its direction."""
    k = fit.shape[0]
    start = np.zeros(k + 1, np.int64)
    nb = np.empty(int(np.sum(hi - lo)), np.int64)
    along = np.empty(nb.shape[0])
    motion = np.full(k, np.nan)
    t = 0
    for q in range(k):
        start[q + 1] = t
        if w[q, 0] > across2 * w[q, 1]:
            continue
        i, a, b = fit[q], lo[q], hi[q]
        v0, v1 = v[q, 0, 1], v[q, 1, 1]
        d0 = positions[idx[b], 0] - positions[idx[a], 0]
        d1 = positions[idx[b], 1] - positions[idx[a], 1]
        if not _fma(d0, v0, d1 * v1) >= 0:
            v0, v1 = -v0, -v1
        p = idx[i]
        for j in range(a, b + 1):
            if j != i:
                nb[t] = idx[j]
                along[t] = _fma(positions[idx[j], 0] - positions[p, 0], v0, (positions[idx[j], 1] - positions[p, 1]) * v1)
                t += 1
        start[q + 1] = t
        motion[q] = math.atan2(v1, v0)
    return start, nb, along, motion


def frame_steps(positions, angles, poses):
    """Path length [m] each frame stands for: the mean of the gaps to the previous and
    the next frame of the same EMAT direction (gaps of more than 3 median steps, or
    repeated positions, are not the path). An isolated frame stands for its
    direction's median step.

    Parameters
    ----------
    positions : (n, 2) ndarray of float  EMAT centre per frame [m]
    angles : (n,) ndarray of float  wave-axis angle [rad]
    poses : (n, 3) ndarray of float  robot pose x, y [m], heading [rad]

    Returns
    -------
    (n,) ndarray of float [m]
    """
    positions = np.asarray(positions, dtype=float)
    offset = np.round(np.mod(np.asarray(angles) - np.asarray(poses)[:, 2], 2 * np.pi), 6)
    out = np.zeros(len(positions))
    for off in np.unique(offset):
        idx = np.nonzero(offset == off)[0]
        if len(idx) < 2:
            continue
        gaps = np.hypot(*np.diff(positions[idx], axis=0).T)
        step = float(np.median(gaps[gaps > 0])) if np.any(gaps > 0) else 0.0
        g = np.where((gaps > 0) & (gaps <= 3 * step), gaps, np.nan)
        both = np.vstack([np.r_[np.nan, g], np.r_[g, np.nan]])
        n_ok = np.sum(np.isfinite(both), axis=0)
        mean = np.where(n_ok > 0, np.nansum(both, axis=0) / np.maximum(n_ok, 1), step)
        out[idx] = mean
    return out


def direction_shares(angles, poses, half_beam):
    """Share of the beam's angular width that each frame's direction alone covers.

    The EMAT looks both ways along its axis, so the directions of a survey put
    2 n axes on the circle (offsets from the heading). Where neighbouring axes
    are closer than the beam's full width 2 a they look at the same walls: each
    direction then counts for its part of the circle, (gap left + gap right)/2,
    over 2 a (at most 1). Three directions 45 deg apart with a = 22.6 deg count
    1 each; 12 directions 15 deg apart 0.33 each, so a wall seen by three of them
    gets the evidence of one look, as with three directions.

    Parameters
    ----------
    angles : (n,) ndarray of float  wave-axis angle [rad]
    poses : (n, 3) ndarray of float  robot pose x, y [m], heading [rad]
    half_beam : float  a [rad]

    Returns
    -------
    (n,) ndarray of float in (0, 1]
    """
    offset = np.round(np.mod(np.asarray(angles) - np.asarray(poses)[:, 2], 2 * np.pi), 6)
    uniq = np.unique(offset)
    axes = np.unique(np.round(np.mod(np.r_[uniq, uniq + np.pi], 2 * np.pi), 6))
    if len(axes) < 2:
        return np.ones(len(offset))
    gap = np.diff(np.r_[axes, axes[0] + 2 * np.pi])  # gap after each axis
    cell = 0.5 * (gap + np.roll(gap, 1))
    share_axis = np.minimum(1.0, cell / (2 * half_beam))
    share = {}
    for u in uniq:
        ends = [np.argmin(np.abs(np.angle(np.exp(1j * (axes - v))))) for v in (u, u + np.pi)]
        share[u] = float(np.mean(share_axis[ends]))
    return np.array([share[u] for u in offset])


def track_arrays(tracks):
    """:func:`local_tracks` as flat arrays, for compiled loops.

    Returns
    -------
    start : (n + 1,) int64  neighbours of frame f are entries start[f]:start[f + 1]
    neighbour : (T,) int64; along : (T,) float [m]  distance along the motion
    motion : (n,) float [rad] (NaN: no track); has : (n,) bool
    """
    n = len(tracks)
    has = np.array([t is not None for t in tracks], dtype=bool)
    sizes = np.array([len(t[0]) if t is not None else 0 for t in tracks], dtype=np.int64)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(sizes, out=start[1:])
    kept = [t for t in tracks if t is not None]
    neighbour = np.concatenate([np.asarray(t[0], dtype=np.int64) for t in kept]) if kept else np.zeros(0, np.int64)
    along = np.concatenate([np.asarray(t[1], dtype=float) for t in kept]) if kept else np.zeros(0)
    motion = np.array([t[2] if t is not None else np.nan for t in tracks], dtype=float)
    return start, neighbour, along, motion, has


@njit(cache=True)
def _fit_bearing(R, col, nb, s, ranges, counts, two):
    """Slope dR/ds and its standard error of one echo followed to its neighbours,
    each by the echo of closest range a single reflector allows (|dR| <= |ds|), and
    the count c of neighbours contradicting it: those holding echoes on the side when
    fewer than half of them hold one it allows (fewer than 3 points), else 0. Fewer
    than 3 points, or all of them at one place, give (False, 0, 0, c). ``two`` is 2.0,
    passed at run time so that the squares are ``pow(x, 2)`` as in Python (x * x
    differs in the last bit)."""
    ss = np.empty(nb.shape[0] + 1)
    rr = np.empty(nb.shape[0] + 1)
    ss[0], rr[0] = 0.0, R
    n = 1
    avail = 0
    for k in range(nb.shape[0]):
        g, cnt = nb[k], counts[nb[k], col]
        if cnt == 0:
            continue
        avail += 1
        best = 0
        for e in range(1, cnt):
            if abs(ranges[g, col, e] - R) < abs(ranges[g, col, best] - R):
                best = e
        if abs(ranges[g, col, best] - R) <= abs(s[k]) * 1.05 + 2e-3:
            ss[n], rr[n] = s[k], ranges[g, col, best]
            n += 1
    if n < 3:
        # most of the neighbours that hold echoes contradict one fixed reflector
        return False, 0.0, 0.0, (avail if 2 * (n - 1) < avail else 0)
    # least squares R = a s + b in closed form, each sum in order as Python's sum()
    ms, mr = 0.0, 0.0
    for k in range(n):
        ms += ss[k]
        mr += rr[k]
    ms, mr = ms / n, mr / n
    sxx, sxy, res2 = 0.0, 0.0, 0.0
    for k in range(n):
        sxx += (ss[k] - ms) ** two
    if sxx <= 0:  # the neighbours agree, all at one place: unfitted, not contradicted
        return False, 0.0, 0.0, 0
    for k in range(n):
        sxy += (ss[k] - ms) * (rr[k] - mr)
    slope = sxy / sxx
    for k in range(n):
        res2 += (rr[k] - mr - slope * (ss[k] - ms)) ** two
    return True, slope, math.sqrt(res2 / (n - 2) / sxx), 0


@njit(cache=True)
def _bearing_kernel(win, ranges, counts, angles, half_beam, floor, steps, arc_floor, start, nbr, along, motion, has, two,
                   reject):  # fmt: skip
    """The loop of :func:`bearing_windows` over every echo (``steps`` empty: none)."""
    for f in range(ranges.shape[0]):
        if not has[f]:
            continue
        nb, s = nbr[start[f] : start[f + 1]], along[start[f] : start[f + 1]]
        for col in range(2):
            phi = angles[f] + (math.pi if col == 0 else 0.0)
            for e in range(counts[f, col]):
                ok, slope, sm, avail = _fit_bearing(ranges[f, col, e], col, nb, s, ranges, counts, two)
                if not ok:
                    if reject and avail >= 2:
                        win[f, col, e, :] = (math.pi, -math.pi, math.pi, -math.pi)
                    continue
                beta = math.acos(py_max(-1.0, py_min(1.0, -slope)))
                fl = floor
                if steps.shape[0]:
                    fl = py_max(floor, py_max(steps[f], arc_floor) / (2 * py_max(ranges[f, col, e], 1e-6)))
                dbeta = py_max(fl, sm / py_max(math.sin(beta), 1e-3))
                c1 = remainder(motion[f] + beta - phi, 2 * math.pi)
                c2 = remainder(motion[f] + -1.0 * beta - phi, 2 * math.pi)
                in1, in2 = abs(c1) <= half_beam + dbeta, abs(c2) <= half_beam + dbeta
                if not (in1 or in2):
                    win[f, col, e, :] = (math.pi, -math.pi, math.pi, -math.pi)  # nothing in the beam fits
                    continue
                a1, a2 = (c1 if in1 else c2), (c2 if in2 else c1)
                win[f, col, e, :] = (a1 - dbeta, a1 + dbeta, a2 - dbeta, a2 + dbeta)


def bearing_windows(ranges, counts, poses, angles, half_beam, window=3, floor=math.radians(3.0), unconfirmed=True,
                    positions=None, steps=None, tracks=None, arc_floor=0.0, reject_contradicted=False):  # fmt: skip
    """Signed bearing-offset windows of every echo from its range rate along the path.

    An echo is followed to the neighbouring frames of the same direction
    (:func:`local_tracks`) by the echo of closest range that a single reflector
    allows (|dR| <= |ds|); a line fitted to R(s) over the +-``window`` frames
    gives dR/ds = -cos(beta), beta the angle between the motion and the reflector.

    Parameters
    ----------
    ranges : (n, 2, m) ndarray of float  echo ranges per frame and side, ascending [m]
    counts : (n, 2) ndarray of int  echoes per frame and side
    poses : (n, 3) ndarray of float  robot pose x, y [m], heading [rad]
    angles : (n,) ndarray of float  wave-axis angle [rad]
    half_beam : float  half-angle of the beam [rad]
    window : int  frames on each side of a frame used in the range-rate fit
    floor : float  smallest half-width of a window [rad]
    unconfirmed : bool  keep the whole beam where no slope can be fitted (else NaN
        windows: no arc, and marked as unfitted, unlike an echo whose fitted
        bearing lies outside the beam, which gets the empty window (pi, -pi))
    positions : (n, 2) ndarray of float or None  EMAT centre per frame [m] (default:
        the robot positions)
    steps : (n,) ndarray of float or None  path length each frame stands for [m]
        (:func:`frame_steps`); a window is then at least steps / (2 R) wide each
        side, so that the windows of consecutive frames leave no gap on a wall
        the robot drives along (its foot point moves by up to one step a frame)
    tracks : list or None  :func:`local_tracks` of these frames, when already computed
    arc_floor : float  [m] with ``steps``: a window spans at least this much arc at the
        echo's range, whatever the step, so that a wall cell is covered by the same
        length of path at any sampling (the evidence then does not depend on the step)
    reject_contradicted : bool  an echo that cannot be followed gets the empty window
        (no arc) where at least two neighbouring frames hold echoes on its side and
        fewer than half of them hold one within |ds|. One fixed reflector changes its
        range by at most |ds| between frames |ds| apart (triangle inequality), so such
        neighbours contradict a single reflector. That is the mark of a multiple: a
        double bounce between walls meeting at an angle beta mirrors the EMAT twice,
        i.e. rotates it by 2 beta about their corner, so its apparent reflector turns
        with every pose. A majority, not all, because a reflector that comes into view
        behind an obstacle is seen by few of its neighbours; without neighbours (a
        path's end, a lone pose) nothing is contradicted.

    Returns
    -------
    (n, 2, m, 4) ndarray of float [rad]: two windows (lo1, hi1, lo2, hi2) per
    echo; the two candidate bearings +-beta about the motion both stay when
    both fall in the beam.
    """
    n, _, m = ranges.shape
    poses = np.asarray(poses, dtype=float)
    full = [-math.pi, math.pi, math.pi, -math.pi] if unconfirmed else [math.nan] * 4
    win = np.tile(np.array(full), (n, 2, m, 1))
    if tracks is None:
        tracks = local_tracks(poses[:, :2] if positions is None else positions, angles, poses, window)
    steps = np.zeros(0) if steps is None else np.asarray(steps, dtype=float)
    _bearing_kernel(win, np.ascontiguousarray(ranges, dtype=float), np.ascontiguousarray(counts, dtype=np.int64),
                    np.asarray(angles, dtype=float), float(half_beam), float(floor), steps, float(arc_floor),
                    *track_arrays(tracks), 2.0, bool(reject_contradicted))  # fmt: skip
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
    inter-receiver delay Delta (NaN: R unchanged).

    A specular echo comes from an image source I of the EMAT centre: for a wall at
    normal distance d, I = 2 d n; for the double bounce of a right-angle corner c,
    I = 2 c. The receivers at +-s a hear it over x0 = |I - s a| and
    x1 = x0 + Delta = |I + s a|, so x0^2 + x1^2 = |I|^2 ... = 8 d^2 + 2 s^2 and

        d = sqrt((x0^2 + x1^2 - 2 s^2) / 8)

    exactly, at any bearing (the far-field form (x0^2 - s^2) / (2 (x0 - s cos theta))
    is exact only for a point reflector: 1.6 mm off for a wall at 80 mm and 30 deg).
    For a point reflector (a small scatterer) it is long by 0.35 mm at 150 mm and
    30 deg. Delta is clipped to [0, 2 s] (|x1 - x0| <= 2 s by the triangle inequality).

    Parameters
    ----------
    R : (k,) ndarray of float  on-axis range (x0 + s) / 2 [m]
    delay : (k,) ndarray of float  Delta [m], NaN: unmeasured
    receiver_offset : float  s [m]

    Returns
    -------
    (k,) ndarray of float [m]
    """
    s = receiver_offset
    R = np.asarray(R, dtype=float)
    delay = np.asarray(delay, dtype=float)
    x0 = 2 * R - s
    x1 = x0 + np.clip(np.nan_to_num(delay, nan=2 * s), 0.0, 2 * s)
    out = np.sqrt(np.maximum(x0**2 + x1**2 - 2 * s**2, 0.0) / 8)
    return np.where(np.isfinite(delay) & (x0 > s), out, R)


def cut_windows(win, lo, hi, unfitted=True):
    """Intersect bearing windows (n, 2, m, 4) with the delay's |a| in [lo, hi] (n, 2, m).

    Each window is cut against both -[hi, lo] and [lo, hi] (a window across the
    axis keeps its pieces on both sides); an unfitted echo (NaN windows) gets
    the two delay windows; an empty window (bearing fitted outside the beam)
    stays empty. The pieces are returned as (hull of the pieces on the - side,
    hull on the + side); NaN ``lo`` leaves the windows as they are. With
    ``unfitted=False`` an echo without a range-rate fit keeps its NaN windows (no
    arc): the delay alone cannot tell left from right, so one of its two arcs is
    always a mirror image.
    """
    win = np.asarray(win, dtype=float)
    out = win.copy()
    _cut(out.reshape(-1, 4), np.asarray(lo, dtype=float).reshape(-1), np.asarray(hi, dtype=float).reshape(-1), bool(unfitted))
    return out


@njit(cache=True)
def _cut(out, lo, hi, unfitted):
    """:func:`cut_windows` in place on flat windows (k, 4) and bounds (k,)."""
    for q in range(lo.shape[0]):
        if not np.isfinite(lo[q]):
            continue
        w0, w1, w2, w3 = out[q, 0], out[q, 1], out[q, 2], out[q, 3]
        lo_, hi_ = lo[q], hi[q]
        if np.isnan(w0) and np.isnan(w1) and np.isnan(w2) and np.isnan(w3):
            if unfitted:
                out[q, :] = (-hi_, -lo_, lo_, hi_)
            continue
        n0, n1, p0, p1 = math.inf, -math.inf, math.inf, -math.inf
        for a, b in ((w0, w1), (w2, w3)):
            if not (a <= b):  # empty or NaN
                continue
            x, y = py_max(a, -hi_), py_min(b, -lo_)
            if x <= y:
                n0, n1 = py_min(n0, x), py_max(n1, y)
            x, y = py_max(a, lo_), py_min(b, hi_)
            if x <= y:
                p0, p1 = py_min(p0, x), py_max(p1, y)
        if n0 <= n1 or p0 <= p1:
            out[q, :] = (n0, n1, p0, p1)
        else:
            out[q, :] = (math.pi, -math.pi, math.pi, -math.pi)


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
