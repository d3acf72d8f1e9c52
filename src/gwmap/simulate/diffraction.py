"""Corner diffraction of the ray model (``simulation.ray_diffraction: true``).

First-order diffraction at every reflex vertex of the walls (field angle
alpha > pi: hole corners, re-entrant corners) by the uniform theory of
diffraction for a hard wedge (Kouyoumjian & Pathak, Proc. IEEE 62 (1974) 1448;
e^{+jwt}). Inside corners do not diffract and no reflected-diffracted paths are
traced; see :mod:`gwmap.simulate.rays` for the model and its limits.
"""

import math

import numpy as np
from scipy.special import fresnel

from .images import EPS_LEN, crossings, unit_rows

__all__ = ["diffracted_paths", "utd_hard"]


def diffracted_paths(walls, source, r, rec_id, max_length):
    """Visible first-order diffracted paths from ``source`` via each reflex vertex to one receiver.

    A vertex diffracts when both legs leave it inside the wedge's field angle
    and neither crosses a wall (the two walls meeting at the vertex excepted).

    Parameters
    ----------
    walls : Walls
    source : (2,) ndarray of float  [m]
    r : (2,) ndarray of float  receiver [m]
    rec_id : int  receiver index stored in the ``receiver`` column
    max_length : float  longest path rho_in + rho_out kept [m]

    Returns
    -------
    list of dict
        Empty, or one dict with the columns of :class:`gwmap.simulate.rays.Paths`
        (same keys), p rows: order 0, the source as its own image, identity maps.
    """
    if len(walls.vertices) == 0:
        return []
    v = walls.vertices
    to_s, rho_in = unit_rows(source[None, :] - v)
    to_r, rho_out = unit_rows(r[None, :] - v)
    phi_in = np.mod(np.arctan2(to_s[:, 1], to_s[:, 0]) - walls.vertex_face, 2 * math.pi)
    phi_out = np.mod(np.arctan2(to_r[:, 1], to_r[:, 0]) - walls.vertex_face, 2 * math.pi)
    lim = walls.vertex_angle - 1e-6
    ok = (phi_in > 1e-6) & (phi_in < lim) & (phi_out > 1e-6) & (phi_out < lim)
    ok &= (rho_in + rho_out <= max_length) & (rho_in > EPS_LEN) & (rho_out > EPS_LEN)
    idx = np.nonzero(ok)[0]
    m = len(idx)
    if m:
        excl = np.concatenate([walls.vertex_walls[idx]] * 2)
        blocked = crossings(np.concatenate([np.repeat(source[None, :], m, 0), v[idx]]),
                            np.concatenate([v[idx], np.repeat(r[None, :], m, 0)]), walls, excl)  # fmt: skip
        idx = idx[~blocked.reshape(2, m).any(axis=0)]
    m = len(idx)
    if m == 0:
        return []
    return [dict(receiver=np.full(m, rec_id, np.int64), length=rho_in[idx] + rho_out[idx], departure=-to_s[idx],
                 arrival=to_r[idx], order=np.zeros(m, np.int64), image=np.repeat(source[None, :], m, 0),
                 linear=np.repeat(np.eye(2)[None], m, 0), vertex=idx.astype(np.int64), rho_in=rho_in[idx],
                 rho_out=rho_out[idx], phi_in=phi_in[idx], phi_out=phi_out[idx])]  # fmt: skip


def utd_hard(n, phi, phi_in, kL, k):
    """UTD coefficient of a hard wedge of field angle n pi (Kouyoumjian & Pathak 1974, e^{+jwt}).

    Parameters
    ----------
    n : array_like of float  field angle / pi (> 1 for a reflex vertex), e.g. (p, 1)
    phi, phi_in : array_like of float  receiver and source angles from the 0-face [rad]
    kL : array_like of float  k rho rho' / (rho + rho'), the distance parameter [rad]
    k : array_like of float  wavenumbers [rad/m], e.g. (1, f)

    Returns
    -------
    ndarray of complex  D [sqrt(m)], broadcast of the inputs, e.g. (p, f)
    """
    total = 0j
    phi = phi + 1e-7  # off the measure-zero shadow boundaries, where cot * F is 0 * inf
    for beta in (phi - phi_in, phi + phi_in):
        for sgn in (1.0, -1.0):
            N = np.round((beta + sgn * math.pi) / (2 * math.pi * n))  # 2 pi n N - beta closest to sgn pi
            a = 2.0 * np.cos((2 * math.pi * n * N - beta) / 2) ** 2
            arg = (math.pi + sgn * beta) / (2 * n)
            cot = 1.0 / np.tan(arg)
            total = total + cot * _transition(np.maximum(kL * a, 0.0))
    return -np.exp(-0.25j * math.pi) / (2 * n * np.sqrt(2 * math.pi * k)) * total


def _transition(X):
    """UTD transition function F(X) = 2j sqrt(X) e^{jX} int_sqrt(X)^inf e^{-j t^2} dt (X >= 0).

    Fresnel integrals where X < 30, beyond it the asymptotic series to 1/X^4
    (error < 2e-6), where the Fresnel form loses digits to the cancellation in 0.5 - C.
    X : ndarray of float, any shape; returns complex of the same shape.
    """
    F = np.empty(X.shape, dtype=complex)
    big = X >= 30.0
    xb = X[big]
    F[big] = 1 + 0.5j / xb - 0.75 / xb**2 - 1.875j / xb**3 + 6.5625 / xb**4
    xs = X[~big]
    S, C = fresnel(np.sqrt(xs) * math.sqrt(2 / math.pi))
    F[~big] = 2j * np.sqrt(xs) * np.exp(1j * xs) * math.sqrt(math.pi / 2) * ((0.5 - C) - 1j * (0.5 - S))
    return F
