"""Dispersion of the full-wave solver's own medium, so ranging can undo it exactly.

The solver (:mod:`gwmap.simulate.fdtd`) discretises u_tt = c_T^2 (lap u - (n pi / d)^2 u)
with 4th-order staggered differences D = (1, -27, 27, -1) / (24 h) and leapfrog in
time; its time dispersion is removed from the recorded traces exactly
(:mod:`gwmap.simulate.time_dispersion`), and the cutoff (mass) term is local, so a
plane wave exp(i (k . x - w t)) on the traces obeys

    w^2 = c_T^2 (K(k_x)^2 + K(k_y)^2 + (n pi / d)^2),
    K(q) = (27 sin(q h / 2) - sin(3 q h / 2)) / (12 h)

(D applied to exp(i q x) is i K(q) exp(i q x); K(q) = q (1 - O((q h)^4))). For a given
frequency the continuous medium has kappa = sqrt(w^2 / c_T^2 - (n pi / d)^2), and the
scheme the wavenumber k solving K(k cos phi)^2 + K(k sin phi)^2 = kappa^2 in the
direction phi from the grid's x axis: k > kappa, so waves travel slow (SH1 in 10 mm
steel at 227 kHz and h = lambda / 13: by this relation the group velocity is 0.13 %
slow along an axis and 0.03 % along a diagonal; echoes simulated on the axis read
1.4 mm long at 1 m of range if ranging assumed kappa, tests/test_stencil.py).

An echo's direction relative to the grid is not known when it is ranged (the beam is
tens of degrees wide and the EMAT turns), so :func:`stencil_wavenumber` returns the
wavenumber averaged over directions: the residual is the anisotropy, within +-0.05 %
of the path for the default cell.
"""

import math

import numpy as np

__all__ = ["stencil_symbol", "stencil_wavenumber", "SCHEME_CELL_KEY"]

#: scan-file metadata key of the solver's cell [m] in the scans it simulated
SCHEME_CELL_KEY = "fdtd_cell_m"

#: directions phi in [0, pi/4] (the rest follow by symmetry) the average runs over
N_DIRECTIONS = 16


def stencil_symbol(q, h):
    """K(q) [rad/m] of the 4th-order staggered difference at wavenumber q [rad/m], cell h [m]."""
    q = np.asarray(q, dtype=float)
    return (27.0 * np.sin(0.5 * q * h) - np.sin(1.5 * q * h)) / (12.0 * h)


def _symbol_slope(q, h):
    return (27.0 * np.cos(0.5 * q * h) - 3.0 * np.cos(1.5 * q * h)) / 24.0


def stencil_wavenumber(kappa, h, angle=None):
    """Wavenumber [rad/m] at which the scheme carries what the continuum carries at ``kappa``.

    Parameters
    ----------
    kappa : (m,) ndarray of float  continuous wavenumbers [rad/m], each with kappa h < 2
        (the default cell has kappa h ~ 0.48)
    h : float  cell [m]
    angle : float or None  propagation direction from the grid's x axis [rad]; None:
        the mean over directions (see the module docstring)

    Returns
    -------
    (m,) ndarray of float  k [rad/m], k >= kappa
    """
    kappa = np.asarray(kappa, dtype=float)
    if angle is None:
        phis = (np.arange(N_DIRECTIONS) + 0.5) * (math.pi / 4) / N_DIRECTIONS
        return np.mean([stencil_wavenumber(kappa, h, p) for p in phis], axis=0)
    c, s = abs(math.cos(angle)), abs(math.sin(angle))
    k = kappa.copy()
    # Newton on F(k) = K(k c)^2 + K(k s)^2 - kappa^2, increasing on the resolved band;
    # from k = kappa it converges to round-off in a few steps ((k - kappa) / kappa ~ 1e-3)
    for _ in range(8):
        kx, ky = stencil_symbol(k * c, h), stencil_symbol(k * s, h)
        f = kx**2 + ky**2 - kappa**2
        df = 2.0 * (kx * c * _symbol_slope(k * c, h) + ky * s * _symbol_slope(k * s, h))
        k = k - f / np.where(df > 0, df, 1.0)
    return k
