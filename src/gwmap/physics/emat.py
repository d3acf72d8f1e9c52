"""Periodic-Permanent-Magnet (PPM) EMAT: geometry and analytic directivity.

The PPM has ``rows`` magnet rows of width p/2 along the wave axis, alternating
in polarity, each ``aperture`` long across the axis. The Lorentz force under
each row is in-plane and perpendicular to the axis, which excites SH waves.
Two receivers (line coils, ``aperture`` long, across the axis) sit on the axis
at +-``receiver_offset`` from the centre.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.special import diric

from ..errors import PhysicsError

__all__ = ["PPMEmat"]


@dataclass(frozen=True)
class PPMEmat:
    """PPM EMAT transmitter with two receivers on its axis.

    Parameters
    ----------
    rows : int
        Number of magnet rows N (>= 1).
    period : float
        Magnet period p [m]; two rows per period. Matched to the wavelength
        it excites SH_n at ``ppm_frequency``.
    aperture : float
        Row length W across the wave axis [m].
    receiver_offset : float
        Distance s of each receiver from the EMAT centre along the axis [m].
    """

    rows: int
    period: float
    aperture: float
    receiver_offset: float

    def __post_init__(self):
        if not isinstance(self.rows, (int, np.integer)) or self.rows < 1:
            raise PhysicsError(f"magnet_rows={self.rows!r} must be an integer >= 1")
        for name in ("period", "aperture", "receiver_offset"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise PhysicsError(f"{name}={v!r} must be positive")

    @property
    def length(self) -> float:
        """Extent of the magnet rows along the axis, N p / 2 [m]."""
        return self.rows * self.period / 2.0

    @property
    def footprint_radius(self) -> float:
        """Radius [m] of the circle about the centre that holds rows and receivers."""
        half_len = max(self.length / 2.0, self.receiver_offset)
        return math.hypot(half_len, self.aperture / 2.0)

    def directivity(self, theta, wavenumber, *, normalise=True):
        """Far-field amplitude directivity of the transmitter.

        D(theta) = |sinc(k W sin(theta)/2)| |sinc(k p cos(theta)/4)|
                   |sin(N psi/2) / (N sin(psi/2))| |cos(theta)|,
        psi = k (p/2) cos(theta) + pi.

        The factors are the row length (aperture), the row width p/2 (element
        factor), the N alternating rows (array factor) and the projection of
        the row-normal force on the SH polarisation. The element factor is not
        in DESIGN.md's formula; it is part of the exact far field of uniform
        rows and changes the pattern by up to ~1 dB inside the main lobe.

        Parameters
        ----------
        theta : array_like of float
            Angle from the wave axis [rad].
        wavenumber : float
            Wavenumber k of the radiated mode at the operating frequency [rad/m].
        normalise : bool
            Divide by D(0) so that the axis has amplitude 1.

        Returns
        -------
        ndarray of float, same shape as ``theta``
        """
        th = np.asarray(theta, dtype=float)
        k = float(wavenumber)
        c, s = np.cos(th), np.sin(th)
        p = self.period
        aperture = np.abs(np.sinc(k * self.aperture * s / (2 * np.pi)))
        element = np.abs(np.sinc(k * p * c / (4 * np.pi)))
        psi = k * (p / 2) * c + np.pi
        array = np.abs(diric(psi, self.rows))
        d = aperture * element * array * np.abs(c)
        if normalise:
            d0 = self.directivity(0.0, k, normalise=False)
            d = d / d0
        return d

    def half_power_beamwidth(self, wavenumber) -> float:
        """Full width [rad] of the main lobe about the axis where D >= 1/sqrt(2)."""
        th = np.linspace(0.0, np.pi / 2, 90001)
        d = self.directivity(th, wavenumber)
        below = np.nonzero(d < 1 / math.sqrt(2))[0]
        if below.size == 0:
            return math.pi
        i = below[0]
        # linear interpolation of the crossing between samples i-1 and i
        t0, t1, d0, d1 = th[i - 1], th[i], d[i - 1], d[i]
        t = t0 + (1 / math.sqrt(2) - d0) * (t1 - t0) / (d1 - d0)
        return 2.0 * float(t)

    # -- geometry in the plate frame -------------------------------------------------

    def axial_lines(self):
        """The line sources along the axis, for the near-field phase of ranging
        (:func:`gwmap.signal.near_field_phase`): (axial offsets xi (N+1,) [m] from the
        centre, weights (N+1,), line length across the axis [m])."""
        xi = -self.length / 2 + np.arange(self.rows + 1) * self.period / 2
        _, weights = self.source_lines((0.0, 0.0), 0.0)
        return xi, weights, self.aperture

    def source_lines(self, centre, angle):
        """Line sources equivalent to the axial derivative of the row pattern.

        The rows' force pattern P(xi) (+1, -1, +1, ... along the axis xi) enters
        the scalar SH model as (1/k) dP/dxi, which carries the |cos(theta)|
        polarisation factor; its derivative is a set of lines across the axis at
        the row boundaries with weights +1, -2, +2, ..., +-1.

        Parameters
        ----------
        centre : (2,) array_like of float [m]
        angle : float
            Wave-axis direction in the plate frame [rad].

        Returns
        -------
        ends : (N+1, 2, 2) ndarray of float [m]
            End points of each line.
        weights : (N+1,) ndarray of float
        """
        c = np.asarray(centre, dtype=float)
        ax = np.array([math.cos(angle), math.sin(angle)])
        nrm = np.array([-ax[1], ax[0]])
        xi = -self.length / 2 + np.arange(self.rows + 1) * self.period / 2
        polar = (-1.0) ** np.arange(self.rows)
        padded = np.concatenate([[0.0], polar, [0.0]])
        weights = padded[1:] - padded[:-1]
        mid = c + xi[:, None] * ax
        half = 0.5 * self.aperture * nrm
        ends = np.stack([mid - half, mid + half], axis=1)
        return ends, weights

    def receiver_lines(self, centre, angle):
        """End points of the two receiver lines, ``[minus, plus]`` side.

        Returns
        -------
        (2, 2, 2) ndarray of float [m]: receiver, end, coordinate.
        """
        c = np.asarray(centre, dtype=float)
        ax = np.array([math.cos(angle), math.sin(angle)])
        nrm = np.array([-ax[1], ax[0]])
        half = 0.5 * self.aperture * nrm
        out = []
        for side in (-1.0, 1.0):
            m = c + side * self.receiver_offset * ax
            out.append([m - half, m + half])
        return np.array(out)
