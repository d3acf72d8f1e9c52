"""Reflection and transmission of one SH_n mode at a straight thickness step.

The scalar plate model of gwmap (DESIGN.md section 3; the full-wave solver
:mod:`gwmap.simulate.fdtd`) carries one SH_n mode with the energy-consistent
plate equation

    rho d u_tt = div(mu d grad u) - mu (n pi)^2 / d u,

d(x, y) the local thickness. Away from a step it is the Klein-Gordon equation
with the exact SH_n dispersion ``k^2 = w^2 / cT^2 - (n pi / d)^2``. Integrating
it across a straight step d1 -> d2 (x = 0, normal along x) gives the two
interface conditions: the field u and the flux ``mu d du/dn`` are continuous.

Derivation (time factor ``exp(+i w t)``, as in the ray model, so a wave
travelling along +x is ``exp(-i k x)``): a plane wave from side 1 at angle
theta from the normal keeps its tangential wavenumber ``k_t = k1 sin(theta)``
(the conditions hold at every point of the step), so on side i its normal
wavenumber is ``k_n,i = sqrt(k_i^2 - k_t^2)``. With
``u1 = exp(-i k_n1 x) + R exp(+i k_n1 x)`` and ``u2 = T exp(-i k_n2 x)``:

    1 + R = T,        Z1 (1 - R) = Z2 T,        Z_i = mu d_i k_n,i

    R = (Z1 - Z2) / (Z1 + Z2),    T = 1 + R = 2 Z1 / (Z1 + Z2).

This is the impedance step of a transmission line (or of a 1-D Klein-Gordon
string whose tension and mass change; Auld, *Acoustic Fields and Waves in
Solids*, vol. II, ch. 9 and 10, for SH modes and their reflection at
discontinuities; Graff, *Wave Motion in Elastic Solids*, sec. 8.1, for the
dispersion). mu cancels for one material. Consequences:

* SH0 (k independent of d): ``R = (d1 - d2) / (d1 + d2)`` at every angle of
  incidence that keeps k_t real.
* Where side 2 is below cutoff, or beyond the critical angle, k_n2 is imaginary.
  The branch that decays away from the step with ``exp(+i w t)`` is
  ``k_n2 = -i kappa``, kappa > 0, so Z2 is imaginary, ``|R| = 1`` and
  ``R = exp(i phi)``, ``phi = 2 atan(d2 kappa / (d1 k_n1))``. phi falls with
  frequency, so the echo is also delayed (group delay ``-dphi/dw``, about 2 us
  for 10 -> 5 mm SH1 at 227 kHz): the evanescent field reaches into the thin
  region. With ``exp(-i w t)`` every coefficient is the complex conjugate.
* Energy: the normal energy flux of a wave is proportional to
  ``Re(Z) |u|^2``, so for propagating waves on both sides
  ``|R|^2 + (Z2 / Z1) |T|^2 = 1``.

Known limits of the scalar model, not of these formulas: no SH1 -> SH0 (or
SH -> Lamb) conversion at the step, the step's 3-D shape (a taper, a weld toe)
is ignored: the thickness jumps.

Worked values (cT = 3200 m/s, 227 kHz, normal incidence): 10 -> 8.5 mm SH1
R = 0.198, SH0 R = 0.081; 10 -> 5 mm SH1 |R| = 1 (phi = 1.22 rad), SH0
R = 0.333; SH1 10 -> 20 mm (a welded attachment) R = -0.450.
"""

import numpy as np

from ..errors import PhysicsError
from .dispersion import SHMode

__all__ = ["normal_wavenumber", "step_impedances", "step_reflection", "step_transmission"]


def _positive(name, value):
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise PhysicsError(f"{name}={value!r} must be positive and finite")
    return v


def normal_wavenumber(mode, frequency, thickness, shear_velocity, tangential=0.0):
    """Complex normal wavenumber ``sqrt(k^2 - k_t^2)`` of SH_n [rad/m], ``-i kappa`` where evanescent.

    Parameters
    ----------
    mode : SH mode or its name, e.g. ``"SH1"``
    frequency : float or ndarray of float  [Hz]
    thickness : float or ndarray of float  local thickness d [m]
    shear_velocity : float  [m/s]
    tangential : float or ndarray of float  tangential wavenumber k_t [rad/m]

    Returns
    -------
    ndarray of complex, the broadcast shape of the arguments  [rad/m]
        Real and >= 0 where the wave propagates across the normal; ``-i kappa``
        (kappa >= 0, decaying away from the step for ``exp(+i w t)``) where not.
    """
    n = SHMode.parse(mode).order
    f = np.asarray(frequency, dtype=float)
    d = _positive("thickness", thickness)
    kk = (2 * np.pi * f / float(shear_velocity)) ** 2 - (n * np.pi / d) ** 2 - np.asarray(tangential, float) ** 2
    return np.where(kk >= 0, np.sqrt(np.abs(kk)) + 0j, -1j * np.sqrt(np.abs(kk)))


def step_impedances(mode, frequency, d1, d2, shear_velocity, incidence=0.0):
    """Normal impedances per unit shear modulus ``Z_i / mu = d_i k_n,i`` of the two sides of a step.

    No validation of the incident side (the ray model evaluates whole spectra,
    some of whose bins are evanescent); use :func:`step_reflection` for a checked value.

    Parameters
    ----------
    mode : SH mode or its name
    frequency : float or ndarray of float  [Hz]
    d1, d2 : float or ndarray of float  thickness of the incident and the far side [m]
    shear_velocity : float  [m/s]
    incidence : float or ndarray of float  angle of incidence from the step normal, on side 1 [rad]

    Returns
    -------
    z1, z2 : ndarray of complex, broadcast shape  [m / m]  (d k, in m times rad/m)
    """
    k1 = normal_wavenumber(mode, frequency, d1, shear_velocity)
    kt = np.real(k1) * np.sin(np.asarray(incidence, dtype=float))
    z1 = np.asarray(d1, float) * normal_wavenumber(mode, frequency, d1, shear_velocity, kt)
    z2 = np.asarray(d2, float) * normal_wavenumber(mode, frequency, d2, shear_velocity, kt)
    return z1, z2


def _checked(mode, frequency, d1, d2, shear_velocity, incidence):
    _positive("frequency", frequency)
    _positive("shear_velocity", shear_velocity)
    _positive("d2", d2)
    inc = np.asarray(incidence, dtype=float)
    if not np.all(np.isfinite(inc)) or np.any(np.abs(inc) >= np.pi / 2):
        raise PhysicsError(f"incidence={incidence!r} must be an angle from the step normal in (-pi/2, pi/2) rad")
    k1 = normal_wavenumber(mode, frequency, d1, shear_velocity)
    if np.any(np.real(k1) <= 0):
        raise PhysicsError(f"{SHMode.parse(mode)} cannot reach the step: it is cut off in the incident thickness "
                           f"d1={np.min(d1) * 1e3:.4g} mm at {np.min(frequency) / 1e3:.4g} kHz; give d1 above "
                           f"its cutoff thickness")  # fmt: skip
    z1, z2 = step_impedances(mode, frequency, d1, d2, shear_velocity, incidence)
    return z1, z2


def step_reflection(mode, frequency, d1, d2, shear_velocity, incidence=0.0):
    """Reflection coefficient R of the field u of SH_n at a straight step d1 -> d2.

    ``R = (Z1 - Z2) / (Z1 + Z2)``, ``Z_i = mu d_i k_n,i`` (module notes);
    ``|R| = 1`` where side 2 is below cutoff or beyond the critical angle.

    Parameters
    ----------
    mode : SH mode or its name, e.g. ``"SH1"``
    frequency : float or ndarray of float  [Hz]
    d1 : float or ndarray of float  thickness on the incident side [m]; the mode must propagate there
    d2 : float or ndarray of float  thickness beyond the step [m]
    shear_velocity : float  [m/s]
    incidence : float or ndarray of float  angle from the step normal [rad], |incidence| < pi/2

    Returns
    -------
    complex or ndarray of complex (broadcast shape), time factor ``exp(+i w t)``

    Examples
    --------
    >>> round(step_reflection("SH1", 227e3, 10e-3, 8.5e-3, 3200.0).real, 3)
    0.198
    """
    z1, z2 = _checked(mode, frequency, d1, d2, shear_velocity, incidence)
    r = (z1 - z2) / (z1 + z2)
    return complex(r) if r.ndim == 0 else r


def step_transmission(mode, frequency, d1, d2, shear_velocity, incidence=0.0):
    """Transmission coefficient ``T = 1 + R = 2 Z1 / (Z1 + Z2)`` of the field u at a step d1 -> d2.

    Same parameters as :func:`step_reflection`. Where side 2 is below cutoff, T
    is the amplitude of the evanescent field at the step (it carries no energy).

    Returns
    -------
    complex or ndarray of complex (broadcast shape), time factor ``exp(+i w t)``
    """
    z1, z2 = _checked(mode, frequency, d1, d2, shear_velocity, incidence)
    t = 2 * z1 / (z1 + z2)
    return complex(t) if t.ndim == 0 else t
