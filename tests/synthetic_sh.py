"""Synthetic SH1 signals for the signal-processing and calibration tests.

A burst after a path L with the exact SH_n dispersion k(w) = sqrt(w^2/c_T^2 - (n pi/d)^2)
(Graff, *Wave Motion in Elastic Solids*, 1975), built in the frequency domain; below
cutoff the evanescent part decays as e^{-kappa L}. No spreading unless asked.
"""

import numpy as np


def sh1_response(excitation, n, dt, shear_velocity, thickness, transfer):
    """irfft of the excitation's spectrum times ``transfer(f, k, kappa)`` (first n samples).

    Parameters
    ----------
    excitation : (q,) ndarray of float  sampled every dt [s]
    n : int  samples returned
    dt : float  [s]
    shear_velocity, thickness : float  c_T [m/s], d [m]
    transfer : callable (f (F,) [Hz], k (F,) [rad/m], kappa (F,) [1/m]) -> (F,) complex
    """
    nfft = 8 * n
    spec = np.fft.rfft(excitation, nfft)
    f = np.fft.rfftfreq(nfft, dt)
    fc = shear_velocity / (2 * thickness)
    k = 2 * np.pi * np.sqrt(np.maximum(f**2 - fc**2, 0.0)) / shear_velocity
    kap = 2 * np.pi * np.sqrt(np.maximum(fc**2 - f**2, 0.0)) / shear_velocity
    return np.fft.irfft(spec * transfer(f, k, kap), nfft)[:n]


def sh1_pulse(excitation, L, tau, n, dt, shear_velocity, thickness):
    """The burst after a one-way path L [m] with exact SH1 dispersion, delayed by tau [s]."""
    return sh1_response(excitation, n, dt, shear_velocity, thickness,
                        lambda f, k, kap: np.exp(-1j * k * L - kap * L - 2j * np.pi * f * tau))  # fmt: skip
