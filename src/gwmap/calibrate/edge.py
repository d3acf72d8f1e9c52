"""The edge shot: the long paths that refine the chain delay and measure c_g.

A frame whose EMAT centre is a known distance D from a straight free edge on its
axis (the edge normal along the wave axis) sees the edge's echo at the receiver
facing it after a path L_near = 2 D - s, and at the other after L_far = 2 D + s
(pseudo pulse-echo, DESIGN.md section 3; R = +1 at a free edge adds no phase).
Its direct wave is removed with the frame's reference first.

Per receiver, the chain delay tau_c of the default (dispersion) ranger is the one
at which its compensated envelope (Wilcox 2003, with the EMAT's near field;
:func:`gwmap.simulate.calibration.compensated_peak`) peaks exactly at L_c: the
calibration of the simulated scans (a one-way path of 0.2 m) done on the edge's
path. A complex channel factor does not move a compensated peak, so the balance
does not enter. If the plate's group velocity c is not the c_m the compensation
uses (thickness_m or c_T off), a pulse at L compresses at c_m (L / c + tau - tau_m),
so tau_c = tau + L_c (1 / c - 1 / c_m) and the two receivers give

    1 / c = 1 / c_m - (tau_near - tau_far) / (2 s),

a measurement of c_g over a path difference of 2 s that does not depend on the
delay. The delay written is the mean (tau_near + tau_far) / 2, exact at the path
2 D where the edge was; the envelope ranger's is the mean of t_peak,c - L_c / c
with the correlation envelope's refined peak times.

Uncertainty: the spread (std) across the edge frames, with a floor for each
per-frame estimate (one frame has no spread to show): the references' delay
resolution and the compensated estimator's own accuracy on an exact echo
(:data:`ESTIMATOR_FLOOR`), in quadrature.
"""

from dataclasses import dataclass
import math

import numpy as np

from ..errors import GwmapError
from ..signal import compensate, correlation_envelope, dispersion_compensation, refine_peaks
from ..simulate.calibration import compensated_peak

__all__ = ["EdgeFit", "fit_edge"]

#: half-width [m] of the path window searched around each expected echo
HALF_WINDOW = 0.03
#: path-grid step [m] of the delay search (the calibration's, see gwmap.simulate.calibration)
STEP = 2e-4
#: an edge echo must reach this fraction of the direct wave's compensated peak
MIN_ECHO = 0.05
#: floor [s] of one receiver's delay on an edge echo: the far-field compensation (with
#: the rows' near-field phase) against the exact line-to-line field is within 0.01 us
#: from 0.2 m of path on (tests/test_rays.py); half of it is the 1-sigma floor
ESTIMATOR_FLOOR = 5e-9


@dataclass(frozen=True)
class EdgeFit:
    """What the edge frames tell (SI; sigma: one standard deviation).

    Attributes
    ----------
    distance : float  D, EMAT centre to the edge [m]
    frames : (k,) ndarray of int  the frames used
    side : (k,) ndarray of int8  +1: the edge faces the plus receiver, -1 the minus one
    near_delay, far_delay : (k,) ndarray  tau of the dispersion ranger on each receiver [s]
    delay, delay_sigma : float  (tau_near + tau_far) / 2 over the frames [s]
    group_velocity, group_velocity_sigma : float  c_g from the two receivers [m/s]
    delay_envelope, delay_envelope_sigma : float  the envelope ranger's delay [s]
    """

    distance: float
    frames: np.ndarray
    side: np.ndarray
    near_delay: np.ndarray
    far_delay: np.ndarray
    delay: float
    delay_sigma: float
    group_velocity: float
    group_velocity_sigma: float
    delay_envelope: float
    delay_envelope_sigma: float


class _Compensated:
    """The compensated envelope of one trace for a setup, c_T and chain delay."""

    def __init__(self, setup, shear_velocity):
        self.s, self.cT = setup, shear_velocity
        self.lines = setup.emat.axial_lines()

    def op(self, x, tau):
        s = self.s
        return dispersion_compensation(s.excitation, s.dt, s.n_samples, s.t0, tau, s.thickness, self.cT, s.mode_order,
                                       x, self.lines)  # fmt: skip

    def envelope(self, traces, x, tau):
        return np.abs(compensate(traces, *self.op(x, tau)))

    def peak(self, trace, x, tau):
        s = self.s
        # compensated_peak takes traces from t = 0: the chain delay less t0 is the same phase
        return compensated_peak(trace, x, s.excitation, s.dt, s.n_samples, tau - s.t0, s.thickness, self.cT,
                                s.mode_order, self.lines)  # fmt: skip


def _side(comp, pair, D, s, tau):
    """+1 when the edge faces the plus receiver (its echo there first), else -1."""
    x = np.array([2 * D - s, 2 * D + s])
    env = comp.envelope(pair, x, tau)  # (2 receivers, 2 paths)
    return 1 if env[1, 0] + env[0, 1] >= env[0, 0] + env[1, 1] else -1


def _delay_at(comp, trace, L, tau, cg, what, max_iter=12):
    """Chain delay [s] at which the compensated envelope of ``trace`` peaks at path L [m]."""
    half = round(HALF_WINDOW / STEP)
    grid = L + np.arange(-half, half + 1) * STEP
    x_p = math.nan
    for _ in range(max_iter):
        x_p, on_edge = comp.peak(trace, grid, tau)
        if on_edge:
            break
        if abs(x_p - L) < 1e-6:
            return float(tau)
        tau += (x_p - L) / cg
    raise GwmapError(f"{what}: no echo peaks within {HALF_WINDOW * 1e3:.0f} mm of the path {L * 1e3:.1f} mm "
                     f"(last peak {x_p * 1e3:.1f} mm); check --edge-mm and that --frames face a straight edge "
                     "on the EMAT axis")  # fmt: skip


def _envelope_time(setup, trace, t_expect, window):
    """Refined peak time [s] of the correlation envelope within t_expect +- window, or None."""
    env = correlation_envelope(trace, setup.excitation)
    t = setup.t0 + np.arange(len(env)) * setup.dt
    inside = np.nonzero(np.abs(t - t_expect) <= window)[0]
    if len(inside) < 3:
        return None
    i = int(inside[np.argmax(env[inside])])
    if i in (inside[0], inside[-1]):
        return None
    pos, _ = refine_peaks(env, np.array([i]))
    return setup.t0 + float(pos[0]) * setup.dt


def _frame_signal(scans, k):
    """(2, n) frame k with its direct wave removed (its reference subtracted, when it has one)."""
    sig = np.asarray(scans.samples[k], float)
    r = int(scans.reference_index[k])
    return sig - scans.header.references[r] if r >= 0 else sig


def fit_edge(scans, distance, frames, setup, shear_velocity, delay, delay_envelope, floor_sigma):
    """Measure the chain delays and c_g on edge frames (see the module docstring).

    Parameters
    ----------
    scans : ScanSet
    distance : float  D [m], EMAT centre to the edge along the axis in every frame given
    frames : (k,) array of int  frames of ``scans`` with that edge
    setup : ProbeSetup
    shear_velocity : float  c_T the compensation uses (the references') [m/s]
    delay, delay_envelope : float  the references' estimates [s] (starting points)
    floor_sigma : float  the references' delay resolution [s], the floor of a frame's

    Returns
    -------
    EdgeFit

    Raises
    ------
    GwmapError  an echo is not where D puts it, or too weak
    """
    s = setup.receiver_offset
    D = float(distance)
    floor_sigma = math.hypot(floor_sigma, ESTIMATOR_FLOOR)
    if not (math.isfinite(D) and 2 * D - s > s + setup.emat.length / 2):
        raise GwmapError(f"--edge-mm {D * 1e3:g}: the edge must lie beyond the EMAT and its receivers "
                         f"(more than {(s + setup.emat.length / 4) * 1e3:.1f} mm from the centre)")  # fmt: skip
    comp = _Compensated(setup, shear_velocity)
    cm = setup.group_velocity(shear_velocity)
    # the far echo's compressed pulse must lie wholly inside the record (ProbePhysics.max_path)
    t_end = setup.t0 + setup.n_samples * setup.dt - delay - len(setup.excitation) * setup.dt
    if 2 * D + s + HALF_WINDOW > cm * t_end:
        raise GwmapError(f"--edge-mm {D * 1e3:g}: the far receiver's echo (path {(2 * D + s) * 1e3:.0f} mm) is not "
                         f"wholly inside the record (last full pulse at {(cm * t_end - HALF_WINDOW) * 1e3:.0f} mm); "
                         "use frames nearer the edge or a longer record")  # fmt: skip
    frames = np.asarray(frames, dtype=np.int64)
    sides, near, far, pairs = [], [], [], []
    for k in frames:
        pair = _frame_signal(scans, k)
        side = _side(comp, pair, D, s, delay)
        ci_near, ci_far = (1, 0) if side > 0 else (0, 1)
        _check_echo(comp, scans, k, pair[ci_near], 2 * D - s, delay)
        near.append(_delay_at(comp, pair[ci_near], 2 * D - s, delay, cm, f"frame {k}, near receiver"))
        far.append(_delay_at(comp, pair[ci_far], 2 * D + s, delay, cm, f"frame {k}, far receiver"))
        sides.append(side)
        pairs.append((pair[ci_near], pair[ci_far]))
    near, far = np.array(near), np.array(far)
    inv_c = 1 / cm - (near - far) / (2 * s)
    c = 1 / float(np.mean(inv_c))
    spread = (lambda v: float(np.std(v, ddof=1)) if len(v) > 1 else 0.0)
    sig_inv = math.hypot(spread(inv_c), math.sqrt(2) * floor_sigma / (2 * s))
    mid = 0.5 * (near + far)
    env = []
    for k, (pn, pf) in zip(frames, pairs):
        for trace, L in ((pn, 2 * D - s), (pf, 2 * D + s)):
            tp = _envelope_time(setup, trace, L / c + delay_envelope, HALF_WINDOW / c)
            if tp is None:
                raise GwmapError(f"frame {k}: the correlation envelope has no peak within {HALF_WINDOW * 1e3:.0f} mm "
                                 f"of the edge echo's path {L * 1e3:.1f} mm; check --edge-mm and --frames")  # fmt: skip
            env.append(tp - L / c)
    env = np.array(env).reshape(-1, 2).mean(axis=1)
    return EdgeFit(
        distance=D, frames=frames, side=np.array(sides, np.int8), near_delay=near, far_delay=far,
        delay=float(np.mean(mid)), delay_sigma=math.hypot(spread(mid), floor_sigma),
        group_velocity=c, group_velocity_sigma=c * c * sig_inv,
        delay_envelope=float(np.mean(env)), delay_envelope_sigma=math.hypot(spread(env), floor_sigma),
    )  # fmt: skip


def _check_echo(comp, scans, k, trace, L, tau):
    """Refuse a frame whose echo at path L is weaker than MIN_ECHO of the direct wave."""
    x = L + np.arange(-HALF_WINDOW, HALF_WINDOW + STEP / 2, 4 * STEP)
    echo = float(np.max(comp.envelope(trace, x, tau)))
    r = int(scans.reference_index[k])
    direct = np.asarray(scans.header.references[r] if r >= 0 else scans.samples[k], float)
    xd = np.arange(0.0, 2 * HALF_WINDOW + scans.header.receiver_offset + comp.s.emat.length, 1e-3)
    ref = float(np.max(comp.envelope(direct, xd, tau)))
    if not echo >= MIN_ECHO * ref:
        raise GwmapError(f"frame {k}: no edge echo near the path {L * 1e3:.1f} mm (peak {echo / ref:.3f} of the "
                         f"direct wave's, below {MIN_ECHO}); check --edge-mm and that --frames face a straight edge "
                         "on the EMAT axis")  # fmt: skip
