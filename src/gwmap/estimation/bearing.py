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

import numpy as np

__all__ = ["bearing_windows", "delay_windows", "corrected_range", "cut_windows", "beam_half_angle", "straight_runs"]


def straight_runs(poses, angles, tol=1e-6):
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
    for run, s in straight_runs(poses, angles):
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


def cut_windows(win, lo, hi):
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
