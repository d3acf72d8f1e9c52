"""The acquisition chain's fixed delay, calibrated with the ranging's own estimators.

A forward model records, besides the A-scans, the trace of a calibration
receiver line on the EMAT axis at ``CALIBRATION_DISTANCE`` from the EMAT centre
in its reference run (a plate with nothing that reflects inside the window):
a one-way path of known length D. The chain delay tau is the delay at which a
ranging estimator puts that pulse exactly at path length D, so calibration and
ranging agree by construction. Each estimator gets its own delay:

* ``dispersion`` (the default ranger, ``metadata.calibration_delay_s``): the
  dispersion-compensated envelope |G(x; tau)| (:func:`gwmap.signal.compensate`)
  must peak at x = D. tau enters G as the pure phase e^{i w tau}, so start from
  tau = 0, find the peak x_p on a fine path grid around D (parabolic
  refinement), and iterate tau <- tau + (x_p - D) / c_g until |x_p - D| < 1e-6 m.
  The update is a Newton step with the slope dx_p/dtau ~ -c_g (an advance by
  tau shifts the re-compressed packet back by about c_g tau), so the error
  shrinks by the small mismatch of c_g and the packet's energy velocity at
  each step (2-4 steps).
* ``envelope`` (:class:`gwmap.ranging.EnvelopeRanger`, x = c_g (t - tau)):
  tau = t_p - D / c_g, t_p the refined peak time of the correlation envelope.

Near cutoff the two differ (SH1 at 227 kHz in 10 mm steel: the time-domain
envelope peak of a dispersed burst is not at D / c_g(f0)), which is why the
dispersion ranger must not use the envelope calibration.

A constant delay is exact at the path D only. The EMAT's own near field (its
60 mm line array) puts the far-field compensated pulse ~0.23 mm m / x ahead of
its path x, so with D = 0.2 m an echo path of 0.1 m still comes out ~1.2 mm
short (0.6 mm of range). :func:`gwmap.signal.near_field_phase` removes that
term; ``source_lines`` here must then be what the ranger passes.
"""

from dataclasses import replace
import math

import numpy as np

from ..errors import SimulationError
from ..signal import compensate, correlation_envelope, dispersion_compensation, refine_peaks

__all__ = ["CALIBRATION_DISTANCE", "ENVELOPE_DELAY_KEY", "envelope_delay", "dispersion_delay", "compensated_peak",
           "with_envelope_delay", "scenario_fix"]

#: on-axis distance [m] of the calibration receiver line from the EMAT centre (both models)
CALIBRATION_DISTANCE = 0.2

#: scan-file metadata key of the envelope ranger's chain delay [s] (``calibration_delay_s``
#: holds the default, dispersion ranger's)
ENVELOPE_DELAY_KEY = "calibration_delay_envelope_s"

#: path-grid step [m] of the dispersion calibration: with the ~40 mm wide compressed
#: envelope, parabolic refinement has a model bias ~1e-9 m and a complex64 rounding
#: noise ~1e-7 m at this step (both well under the 1e-6 m tolerance)
CALIBRATION_STEP = 2e-4


def envelope_delay(trace, excitation, dt, distance, group_velocity, n_peak=None):
    """Chain delay [s] of the envelope method: refined correlation-envelope peak time minus D / c_g.

    Parameters
    ----------
    trace : (n,) ndarray of float  calibration receiver signal, first sample at t = 0
    excitation : (q,) ndarray of float  excitation sampled every dt
    dt : float  [s]
    distance : float  D, path length from the EMAT centre to the receiver line [m]
    group_velocity : float  exact c_g at the centre frequency [m/s]
    n_peak : int or None  search the peak in the first n_peak samples (default all)
    """
    env = correlation_envelope(trace, excitation)
    i = int(np.argmax(env[:n_peak]))
    a3 = env[max(i - 1, 0) : i + 2]
    frac = 0.5 * (a3[0] - a3[2]) / (a3[0] - 2 * a3[1] + a3[2]) if len(a3) == 3 else 0.0
    return (i + frac) * dt - distance / group_velocity


def compensated_peak(trace, x, excitation, dt, n_samples, chain_delay, thickness, shear_velocity, mode_order,
                     source_lines=None, cell=None):  # fmt: skip
    """Refined path length [m] of the highest peak of the compensated envelope on the grid x.

    Parameters
    ----------
    trace : (n,) ndarray of float  signal, first sample at t = 0
    x : (m,) ndarray of float  uniform path grid [m]
    excitation, dt, n_samples, chain_delay, thickness, shear_velocity, mode_order, source_lines, cell :
        as :func:`gwmap.signal.dispersion_compensation` (t0 = 0)

    Returns
    -------
    x_peak : float [m]
    on_edge : bool  the maximum is at an end of the grid (not a local peak)
    """
    op = dispersion_compensation(excitation, dt, n_samples, 0.0, chain_delay, thickness, shear_velocity, mode_order, x,
                                 source_lines, cell)  # fmt: skip
    env = np.abs(compensate(trace, *op))
    i = int(np.argmax(env))
    pos, _ = refine_peaks(env, np.array([i]))
    return float(x[0] + pos[0] * (x[1] - x[0])), i in (0, len(x) - 1)


def dispersion_delay(trace, excitation, dt, distance, group_velocity, thickness, shear_velocity, mode_order,
                     n_samples=None, source_lines=None, tol=1e-6, step=CALIBRATION_STEP, max_iter=12, cell=None,
                     fix=None):  # fmt: skip
    """Chain delay [s] at which the dispersion-compensated envelope of ``trace`` peaks at ``distance``.

    Parameters
    ----------
    trace : (n,) ndarray of float  calibration receiver signal, first sample at t = 0
        (nothing but the calibration pulse in it)
    excitation : (q,) ndarray of float  excitation sampled every dt
    dt : float  [s]
    distance : float  D, path length from the EMAT centre to the receiver line [m]
    group_velocity : float  exact c_g at the centre frequency [m/s] (the Newton slope)
    thickness, shear_velocity, mode_order : the plate's SH_n dispersion (d [m], c_T [m/s], n)
    n_samples : int or None  samples per A-scan of the scan file, so that the
        operator (FFT length, band) is the ranger's; default len(trace). The trace
        may be longer than n_samples (an exact or longer reference run), up to the
        operator's FFT length
    source_lines : (xi, weights, aperture) or None  the transducer's near field, as
        :func:`gwmap.signal.dispersion_compensation` (must be what the ranger uses)
    tol : float  on |x_peak - D| [m]
    step : float  path-grid step [m]
    max_iter : int
    cell : float or None  the full-wave solver's cell [m], as the ranger's (see
        :func:`gwmap.signal.dispersion_compensation`)
    fix : str or None  what the user should check when it does not converge (the end of
        the message; a simulation names its scenario fields, :func:`scenario_fix`)

    Returns
    -------
    float  tau [s]

    Raises
    ------
    SimulationError  when the iteration does not converge
    """
    trace = np.asarray(trace, dtype=float)
    n = int(n_samples) if n_samples else len(trace)
    if len(trace) > 1 << int(math.ceil(math.log2(2 * n))):
        raise SimulationError(f"calibration trace of {len(trace)} samples is longer than the ranging FFT")
    # a coarse pass over every path the trace can hold finds the pulse whatever tau is
    coarse = np.arange(0.0, group_velocity * len(trace) * dt, 1e-3)
    op = (excitation, dt, n)
    x_c, _ = compensated_peak(trace, coarse, *op, 0.0, thickness, shear_velocity, mode_order, source_lines, cell)
    tau = (x_c - distance) / group_velocity
    half = 50 * 1e-3  # the compressed envelope is ~40 mm wide: the peak is well inside
    grid = distance + np.arange(-round(half / step), round(half / step) + 1) * step
    x_p = math.nan
    for _ in range(max_iter):
        x_p, on_edge = compensated_peak(trace, grid, *op, tau, thickness, shear_velocity, mode_order, source_lines, cell)
        if not on_edge and abs(x_p - distance) < tol:
            return float(tau)
        tau += (x_p - distance) / group_velocity
    fix = fix or (f"the time window must hold the one-way pulse over {distance * 1e3:g} mm and the whole burst "
                  "(a longer window, or a shorter burst)")  # fmt: skip
    raise SimulationError(f"the chain-delay calibration did not converge: the compensated calibration pulse peaks at "
                          f"{x_p * 1e3:.4f} mm, not {distance * 1e3:.4f} mm; {fix}")  # fmt: skip


def scenario_fix(group_velocity, burst_duration, distance=CALIBRATION_DISTANCE) -> str:
    """The scenario fields to check when a simulation's chain-delay calibration fails.

    Parameters
    ----------
    group_velocity : float  c_g [m/s]
    burst_duration : float  length of the tone burst [s]
    distance : float  the calibration path D [m]

    Returns
    -------
    str  the end of the :func:`dispersion_delay` message
    """
    return (f"check simulation.duration_us (too short for the {distance:g} m calibration pulse, which arrives after "
            f"{distance / group_velocity * 1e6:.0f} us plus the {burst_duration * 1e6:.0f} us burst) and "
            "transducer.cycles (too long a burst)")


def with_envelope_delay(header, delay):
    """``header`` (a ScanHeader) with the envelope ranger's chain delay [s] added to its metadata."""
    return replace(header, metadata={**header.metadata, ENVELOPE_DELAY_KEY: float(delay)})
