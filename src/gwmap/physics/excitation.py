"""Hann-windowed tone-burst excitation."""

from dataclasses import dataclass
import math

import numpy as np

from ..errors import PhysicsError

__all__ = ["ToneBurst"]


@dataclass(frozen=True)
class ToneBurst:
    """A sine of ``cycles`` cycles at ``frequency`` under a Hann window.

    s(t) = 0.5 (1 - cos(2 pi f t / N)) sin(2 pi f t),  0 <= t <= N / f.

    Parameters
    ----------
    frequency : float
        Centre frequency f0 [Hz].
    cycles : float
        Number of cycles N (> 0).
    """

    frequency: float
    cycles: float

    def __post_init__(self):
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise PhysicsError(f"frequency={self.frequency!r} must be positive")
        if not (math.isfinite(self.cycles) and self.cycles >= 1):
            raise PhysicsError(f"cycles={self.cycles!r} must be at least 1")

    @property
    def duration(self) -> float:
        """Length of the burst N / f0 [s]."""
        return self.cycles / self.frequency

    @property
    def bandwidth(self) -> float:
        """Half-width of the spectrum's main lobe, 2 f0 / N [Hz]."""
        return 2.0 * self.frequency / self.cycles

    def __call__(self, t):
        """Evaluate the burst at times ``t`` [s] (array); zero outside [0, duration]."""
        t = np.asarray(t, dtype=float)
        inside = (t >= 0) & (t <= self.duration)
        w = 0.5 * (1.0 - np.cos(2 * np.pi * self.frequency * t / self.cycles))
        return np.where(inside, w * np.sin(2 * np.pi * self.frequency * t), 0.0)

    def samples(self, dt):
        """The burst sampled every ``dt`` [s] from t = 0 to its end.

        Returns
        -------
        t : (n,) ndarray of float [s]
        s : (n,) ndarray of float, unit peak amplitude
        """
        if not (dt > 0 and math.isfinite(dt)):
            raise PhysicsError(f"dt={dt!r} must be positive")
        n = int(math.floor(self.duration / dt)) + 1
        t = np.arange(n) * dt
        return t, self(t)

    def spectrum(self, frequencies):
        """Continuous Fourier transform S(f) = int s(t) exp(-2 pi i f t) dt [1/Hz], analytic.

        Parameters
        ----------
        frequencies : (m,) array_like of float [Hz]

        Returns
        -------
        (m,) ndarray of complex
        """
        f = np.asarray(frequencies, dtype=float)
        T = self.duration
        f0 = self.frequency
        fw = f0 / self.cycles

        def box(nu):
            # int_0^T exp(2 pi i nu t) dt, written with sinc so nu = 0 is exact
            return T * np.exp(1j * np.pi * nu * T) * np.sinc(nu * T)

        total = np.zeros_like(f, dtype=complex)
        # s = sum_j a_j exp(2 pi i nu_j t) with the window and the carrier expanded
        for sign_c, amp_c in ((1, 1 / (2j)), (-1, -1 / (2j))):
            for sign_w, amp_w in ((0, 0.5), (1, -0.25), (-1, -0.25)):
                nu = sign_c * f0 + sign_w * fw - f
                total += amp_c * amp_w * box(nu)
        return total
