"""Removal of the leapfrog scheme's time dispersion (Koene et al. 2018).

The second-order time step replaces w^2 by psi(w)^2 = (2/dt)^2 sin^2(w dt/2) in
the dispersion relation of the spatially discretised equation. That error is
the same for every medium and every spatial operator, so it is removed exactly
by two 1-D transforms: the source time function is warped *forward* before the
run, S_lf(w) = S(psi(w)), and each recorded trace is warped back,
U(W) = U_lf(psi^-1(W)). What remains is the (small, 4th-order) spatial error.

Reference: E. F. M. Koene, J. O. A. Robertsson, F. Broggini, F. Andersson,
"Eliminating time dispersion from seismic wave modeling", Geophys. J. Int. 213
(2018) 169-180.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["TimeDispersion"]


@dataclass(frozen=True)
class TimeDispersion:
    """Forward and inverse time-dispersion transforms for traces of ``n`` samples.

    Parameters
    ----------
    n : int
        Samples per trace.
    dt : float
        Time step [s].
    f_max : float
        Highest frequency kept [Hz]; the transforms are band-limited to it
        (it must be well below 1/(pi dt), where psi stops being invertible).
    """

    n: int
    dt: float
    f_max: float

    def __post_init__(self):
        nfft = 1
        while nfft < 2 * self.n:
            nfft *= 2
        f = np.fft.rfftfreq(nfft, self.dt)
        keep = f <= min(self.f_max, 0.95 / (np.pi * self.dt))
        w = 2 * np.pi * f[keep]
        t = np.arange(self.n) * self.dt
        psi = (2 / self.dt) * np.sin(w * self.dt / 2)
        inv = (2 / self.dt) * np.arcsin(np.clip(w * self.dt / 2, -1, 1))
        object.__setattr__(self, "_nfft", nfft)
        object.__setattr__(self, "_nkeep", int(keep.sum()))
        object.__setattr__(self, "_fwd", np.exp(-1j * np.outer(t, psi)))
        object.__setattr__(self, "_inv", np.exp(-1j * np.outer(t, inv)))

    def _apply(self, x, kernel):
        x = np.asarray(x, dtype=float)
        spec = np.zeros(x.shape[:-1] + (self._nfft // 2 + 1,), dtype=complex)
        spec[..., : self._nkeep] = x @ kernel
        return np.fft.irfft(spec, self._nfft, axis=-1)[..., : self.n]

    def warp_source(self, s):
        """Source samples for the leapfrog run; (..., n) -> (..., n)."""
        return self._apply(s, self._fwd)

    def unwarp_trace(self, u):
        """Recorded leapfrog traces -> traces free of time dispersion; (..., n) -> (..., n)."""
        return self._apply(u, self._inv)
