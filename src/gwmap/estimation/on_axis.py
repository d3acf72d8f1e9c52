"""The on-axis range estimate: each side's first echo, kept only where the data
place its reflector on the wave axis (the estimator of ``range_fit_nmse``)."""

import math

import numpy as np

from .bearing import bearing_windows

__all__ = ["on_axis_ranges", "axis_confirmed", "ON_AXIS_TOLERANCE", "RANGE_RATE_SENSITIVE"]


#: largest bearing offset [rad] still taken as on the axis (see :func:`on_axis_ranges`)
ON_AXIS_TOLERANCE = math.radians(8.0)
#: smallest axis-to-motion angle [rad] at which the range rate resolves the bearing to first order
RANGE_RATE_SENSITIVE = math.radians(20.0)


def on_axis_ranges(echoes, delays, scans, half_beam, tolerance=ON_AXIS_TOLERANCE, sensitive=RANGE_RATE_SENSITIVE, tracks=None):
    """The on-axis range estimate: each side's first echo, kept only where the
    data place its reflector on the wave axis (NaN elsewhere: abstain).

    ``ref`` of ``range_fit_nmse`` is the distance along the axis to the first
    boundary; an echo is an estimate of it only when its reflector lies on the
    axis. Where the axis meets an edge obliquely no specular echo comes from
    that point and the first echo is a corner or a farther feature off the
    axis (DESIGN.md section 3, "Wide beam"). Two independent measures of the
    reflector's bearing theta from the axis are used:

    * the inter-receiver delay Delta = 2 s cos(theta) (:func:`gwmap.estimation.delays.pair_delays`;
      exactly 2 s on the axis): on-axis when 2 s - Delta <= 2 s (1 - cos(tolerance));
    * the range rate along a straight run, dR/ds = -cos(beta) with beta the
      angle between the motion and the reflector
      (:func:`gwmap.estimation.bearing.bearing_windows`): on-axis when the
      fitted window of the bearing offset holds 0.

    Both are second order in theta where the axis points along the motion
    (cos is flat at 0), the range rate is first order where the axis is at
    ``sensitive`` or more from the motion, the delay never is. So: where the
    axis is within ``sensitive`` of the motion the delay decides alone; else
    the echo is kept when the range rate puts it on the axis and the delay
    does not put it off, or the delay puts it on and the range rate agrees.
    Only the first echo of a side is a candidate: a later echo that passes the
    test may be a multiple along the axis (on the axis too, but not the first
    boundary), so a side whose first echo fails abstains.

    Parameters
    ----------
    echoes : Echoes  (k echoes)
    delays : (k,) ndarray of float  inter-receiver delay of each echo [m], NaN: unmeasured
    scans : ScanSet  poses, axis angles and receiver offset s
    half_beam : float  half-angle of the beam [rad]
    tolerance : float  largest bearing offset [rad] still taken as on the axis;
        8 deg is 0.8 mm of delay at s = 40 mm, about 4 times the delay's scatter
        on clean on-axis echoes in the full-wave scans
    sensitive : float  smallest angle [rad] between the axis and the motion at
        which the range rate resolves the bearing to first order

    Returns
    -------
    (n_frames, 2) ndarray of float  range [m], columns [minus, plus] side
    """
    s = scans.header.receiver_offset
    first = echoes.first_ranges()
    delay = np.full(first.shape, np.nan)
    m = echoes.order == 0
    delay[echoes.frame[m], (echoes.side[m] > 0).astype(int)] = np.asarray(delays, dtype=float)[m]
    measured = np.isfinite(delay)
    near = np.abs(np.where(measured, delay, 0.0) - 2 * s) <= 2 * s * (1 - math.cos(tolerance))
    dl_on = measured & near
    dl_off = measured & ~near
    rr_on = np.isfinite(axis_confirmed(first, scans, half_beam, tracks))
    offset = np.abs(np.sin(np.asarray(scans.probe_angles) - np.asarray(scans.poses)[:, 2]))
    steer = (offset >= math.sin(sensitive))[:, None]
    keep = (dl_on & ~steer) | (steer & rr_on & ~dl_off)
    return np.where(keep & np.isfinite(first), first, np.nan)


def axis_confirmed(first, scans, half_beam, tracks=None):
    """First-echo ranges kept only where the range rate along the path puts the
    reflector on the wave axis (NaN elsewhere): the on-axis range estimate.

    Parameters
    ----------
    first : (n, 2) ndarray  first-echo range per frame, [minus, plus] side [m]
    scans : ScanSet
    half_beam : float  half-angle of the beam [rad]
    """
    cnt = np.isfinite(first).astype(np.int64)
    win = bearing_windows(np.nan_to_num(first)[:, :, None], cnt, scans.poses, scans.probe_angles, half_beam, unconfirmed=False,
                         positions=getattr(scans, "probe_positions", None), tracks=tracks)[:, :, 0]
    on = ((win[..., 0] <= 0) & (win[..., 1] >= 0)) | ((win[..., 2] <= 0) & (win[..., 3] >= 0))
    return np.where(on & np.isfinite(first), first, np.nan)
