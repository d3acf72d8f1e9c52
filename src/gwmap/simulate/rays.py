"""The ray (image-source) forward model (``simulation.model: ray``).

A fast alternative to the full-wave model (:mod:`gwmap.simulate.fdtd_model`)
with the same header, references, calibration delay and amplitude scale, so
acquisition, the scan store, ranging, mapping and evaluation run unchanged.

Model
-----
Per frequency, the scalar SH_n plate equation at constant thickness is the
Helmholtz equation ``(lap + k^2) u = -f / (mu d)`` with the exact wavenumber
``k(w) = sqrt(w^2 / cT^2 - (n pi / d)^2)`` (evanescent below cutoff), and a
free edge is a Neumann boundary (unit reflection, R = +1). A frame's A-scan
pair is ``irfft(S(w) H(w))``, S the spectrum of the sampled tone burst (the
dispersion enters exactly as the phase ``k(w) L``), H the sum of:

* **The direct wave**, exact: the EMAT's line sources
  (:meth:`PPMEmat.source_lines`, the full-wave model's source) integrated
  against each receiver line with the exact Green's function ``-i/4 H0^(2)(k r)``
  (``K0(kappa r) / 2 pi`` below cutoff). Two parallel lines of length W reduce to
  ``int_{-W}^{W} (W - |v|) G(sqrt(D^2 + v^2)) dv`` (Gauss-Legendre). It depends
  on neither the EMAT's position nor its direction, so every reference row is
  the same pair and equals the frame's direct wave: reference subtraction is
  exact and needs no taper.
* **Specular echoes** from every plate and hole edge by the image-source
  method (Allen & Berkley 1979; Borish 1984) up to ``simulation.ray_order``
  reflections (default 2). Images are built per frame, order by order, over a
  static wall adjacency (a wall may follow another only if each has a point
  strictly in front of the other); an image is kept when its parent lies in
  front of the mirror wall and that wall is within the window's longest path.
  Each candidate is traced back from the receiver: every reflection point must
  lie on its segment and no leg may cross a wall (holes and below-cutoff
  regions occlude, legs cannot leave a non-convex plate). A visible path
  contributes, with ``R = +1`` per reflection,
  ``sum_j w_j W G_far(k L_j) * sinc(k W sin(theta_t)/2) * sinc(k W sin(theta_r)/2)``:
  each source line j (axial offset xi_j, weight w_j) is mirrored with the
  path's image map and propagated over its own unfolded length L_j with the
  large-argument 2-D Green's function ``G_far = 1/4 sqrt(2/(pi k L))
  exp(-i(k L + pi/4)) (1 + i/(8 k L))`` (cylindrical spreading 1/sqrt(L), the
  1/sqrt(k) and pi/4 factors); the lines' length W across the axis enters as the
  far-field aperture factors of the source and the receiver line at the
  departure and arrival angles plus their mean Fresnel delay
  ``W^2 (cos^2 theta_t + cos^2 theta_r) / (24 L)``. Far from the EMAT the sum
  over lines tends to the far-field pattern
  ``A(theta) = W sinc(k W sin(theta)/2) sum_j w_j exp(i k xi_j cos(theta))``
  (:func:`transmit_pattern`), whose modulus is ``PPMEmat.directivity`` and
  whose sign is the source's front/back parity (even for an even number of
  rows; no extra sign(cos theta) is needed). Resolving the lines along the axis
  matters: the 60 mm array is in its far field only beyond ``2 D^2 / lambda ~
  0.36 m``; a single point source at the centre with the far-field pattern
  delays on-axis echoes by ~0.9 us at 0.1 m of path (0.13 us at 0.4 m) against
  the exact line-to-line solution, line by line the error is 0.05 us at 0.1 m
  and below 0.01 us from 0.2 m on (0.23 us at 0.06 m; tests/test_rays.py).
* **Corner diffraction** (``simulation.ray_diffraction: true``): first-order
  diffraction at every reflex vertex (field angle alpha > pi: hole corners,
  re-entrant corners) by the uniform theory of diffraction for a hard wedge
  (Kouyoumjian & Pathak, Proc. IEEE 62 (1974) 1448; e^{+jwt}, ``L = rho rho' /
  (rho + rho')`` for a line source): ``u_inc(V) D(phi, phi'; k) exp(-i k rho) /
  sqrt(rho)``, with the EMAT as a point source of pattern A. Approximate:
  inside corners (alpha < pi; 90 deg is exact by images) do not diffract, and
  no reflected-diffracted paths are traced.

Thickness regions (``plate.wall_loss`` and ``plate.attachments``; later
regions override earlier ones, as in :meth:`Plate.thickness_at`) enter through
the closed forms of the scalar model's step (:mod:`gwmap.physics.steps`),
evaluated per frequency bin and at each path's angle of incidence:

* A region thinner than the cutoff thickness ``n cT / (2 f0)`` (at the centre
  frequency) is cut out of the propagating domain: its edges are full walls that
  occlude, and each reflection on them gets the evanescent step's
  ``R = exp(i phi(f, theta))``, |R| = 1 (about 2 us of group delay for SH1
  10 -> 5 mm at 227 kHz: the full-wave model shows the same, tests/test_steps.py).
  Tunnelling through a narrow such region is ignored.
* Every boundary between two thicknesses that both carry the mode at f0 (shallow
  wall loss, attachments) is a partial reflector (:func:`images.thickness_steps`,
  each segment a wall facing either side, :func:`images.with_steps`). Paths with
  exactly one partial reflection are added, up to ``ray_order`` reflections in
  all, with ``R(f, theta)`` of the step from the side the wave is in; every leg
  that crosses a step is weighted by ``T(f, theta) = 1 + R``, and every stretch of
  a leg at another thickness gets that thickness's wavenumber,
  ``exp(-i (k(d) - k(d0)) l)`` (``exp(-kappa l)`` at bins where it is
  evanescent). So the near face (R), the far face through the near one
  (T R' T'), and edges behind a region (T T' per crossing) are modelled; paths
  whose group delay through a slow (near-cutoff) stretch falls beyond the window
  are tapered off (:meth:`RayModel._late_taper`), so that they do not wrap round
  the FFT. Not modelled: two or more partial reflections on one path (multiple
  bounces inside a region, a partial echo of a partial echo: |R|^2 of an edge
  echo, 0.04 for SH1 10 -> 8.5 mm, 0.2 for a 20 mm attachment), refraction (legs stay straight
  across a step: the tangential wavenumber is conserved in the factors and the
  spreading gets the paraxial correction of :meth:`RayModel.step_factors`, but
  the geometry is not bent), diffraction at a region's corners, and a change of the
  direct wave or of the EMAT's own wavenumber when it stands on a region (it
  is taken at the plate's nominal thickness).
* A plate with no thickness region traces exactly as before (no factors).

Known limits (approximations):

* Near field: along the axis the source lines are imaged one by one (above);
  across it (the aperture W of rows and receivers) the far-field factors plus
  a mean Fresnel delay are used, and each path's visibility is decided for the
  centre-to-centre ray only. Diffracted paths see the EMAT as a point source at
  its centre with the far-field pattern A.
* Geometric optics: an edge reflects as an infinite mirror wherever the
  specular point lies on it, and not at all beyond its ends. Edges shorter than
  the Fresnel zone ``sqrt(lambda L)`` (e.g. the 10 mm facets of a polygon
  standing for a round hole) are therefore too strong inside their slab and
  missing outside it; corner diffraction at their vertices restores part of
  the transition. No curvature, creeping waves or evanescent coupling between
  close edges; specular orders above ``ray_order`` are missing (they fill the
  late part of long windows).
* No mode conversion (SH <-> S0/Lamb at oblique edges, SH1 -> SH0 at thickness
  steps; the scalar full-wave model has none either). A thickness step is a
  jump (no taper, no weld toe).
* The asymptotic Green's function is used for every echo bin; ``k L < 3`` only
  within a few kHz of cutoff, where the burst times the EMAT response is
  < 2e-3 of its peak. Evanescent bins are dropped for echoes.
* The EMAT must lie on propagating plate (not on a below-cutoff region).
* The longest path kept is set by the fastest thickness on the plate (an
  attachment carries SH1 faster than the plate).

Sampling: ``dt = 1 / (16 f0)`` (0.275 us at 227 kHz); the burst spectrum above
-80 dB ends below 3 f0, far under Nyquist (8 f0). The FFT is at least
twice the window, so packets starting inside it do not wrap round. The phases
are evaluated in float32 (|k L| < ~1e3 rad, error < 1e-4 rad) for speed. The
model holds plain arrays and the scenario, so it pickles to worker processes.
"""

from dataclasses import dataclass, fields
import math

import numpy as np
from scipy.fft import next_fast_len
from scipy.special import hankel2, k0
import shapely

from ..errors import SimulationError
from .base import ForwardModel, unique_angles
from .calibration import CALIBRATION_DISTANCE, dispersion_delay, envelope_delay, scenario_fix, with_envelope_delay
from .diffraction import diffracted_paths, utd_hard
from ..physics import normal_wavenumber, step_impedances
from .images import (ImageLevel, Walls, image_sources, plate_walls, propagating_domain, specular_paths, thickness_steps,
                     with_steps)  # fmt: skip

__all__ = ["RayModel", "Walls", "ImageLevel", "Paths", "CALIBRATION_DISTANCE", "propagating_domain",
           "plate_walls", "image_sources", "trace_paths", "transmit_pattern"]  # fmt: skip

# --- paths ----------------------------------------------------------------------


@dataclass(frozen=True)
class Paths:
    """Echo paths from a source to receivers (columnar; the direct wave is not included).

    Attributes
    ----------
    receiver : (p,) int64  receiver the path ends at
    length : (p,) float64  unfolded length [m]
    departure, arrival : (p, 2) float64  unit directions of the first and the last leg
    order : (p,) int64  reflections (0 for a diffracted path)
    image : (p, 2) float64  image of the source (the source itself for a diffracted path) [m]
    linear : (p, 2, 2) float64  linear part of the image map (identity if diffracted)
    vertex : (p,) int64  reflex vertex of a diffracted path, -1 for a specular one
    rho_in, rho_out, phi_in, phi_out : (p,) float64
        source->vertex and vertex->receiver distances [m] and their angles from
        the wedge's 0-face [rad] (NaN for specular paths)
    steps : dict or None
        Thickness-step factors of the paths (:func:`gwmap.simulate.images.step_records`,
        rows into these paths); None on a plate without thickness regions
    """

    receiver: np.ndarray
    length: np.ndarray
    departure: np.ndarray
    arrival: np.ndarray
    order: np.ndarray
    image: np.ndarray
    linear: np.ndarray
    vertex: np.ndarray
    rho_in: np.ndarray
    rho_out: np.ndarray
    phi_in: np.ndarray
    phi_out: np.ndarray
    steps: dict = None

    def __len__(self):
        return len(self.length)

    @property
    def diffracted(self):
        """(p,) bool: the path is diffracted at a vertex (not specular)."""
        return self.vertex >= 0


def trace_paths(walls, source, receivers, max_order, max_length=math.inf, diffraction=False, adjacency=None,
                steps=None, step_walls=None, step_adjacency=None) -> Paths:  # fmt: skip
    """Every visible echo path from a point source to each receiver.

    Specular paths come from :func:`gwmap.simulate.images.specular_paths`,
    diffracted ones from :func:`gwmap.simulate.diffraction.diffracted_paths`.
    With ``step_walls`` (:func:`gwmap.simulate.images.with_steps`), the paths
    with exactly one partial reflection at a thickness step are added.

    Parameters
    ----------
    walls : Walls
    source : (2,) array_like of float [m]
    receivers : (r, 2) array_like of float [m]
    max_order : int  most specular reflections per path
    max_length : float  longest unfolded path kept [m]
    diffraction : bool  add first-order diffraction at reflex vertices
    adjacency : (n, n) bool or None  ``walls.adjacency()``, precomputed
    steps : Steps or None  the plate's thickness steps: the paths get their step factors
    step_walls : Walls or None  ``with_steps(walls, steps)``: add the partially reflected paths
    step_adjacency : (n', n') bool or None  ``step_walls.adjacency()``, precomputed

    Returns
    -------
    Paths
    """
    src = np.asarray(source, dtype=float)
    levels = image_sources(walls, src, max_order, max_length, adjacency)
    rec = np.atleast_2d(np.asarray(receivers, dtype=float))
    cols = specular_paths(walls, levels, src, rec, max_length, steps)
    if step_walls is not None:  # first order in partial reflections: the image count stays that of the full walls'
        part = image_sources(step_walls, src, max_order, max_length, step_adjacency, max_partial=1)
        cols += specular_paths(step_walls, part, src, rec, max_length, steps, min_partial=1)
    for i, r in enumerate(rec if diffraction else []):
        cols += diffracted_paths(walls, src, r, i, max_length)
    names = [f.name for f in fields(Paths) if f.name != "steps"]
    if not cols:
        shapes = {"departure": (0, 2), "arrival": (0, 2), "image": (0, 2), "linear": (0, 2, 2)}
        ints = ("receiver", "order", "vertex")
        return Paths(**{f: np.zeros(shapes.get(f, 0), np.int64 if f in ints else float) for f in names})
    return Paths(**{f: np.concatenate([c[f] for c in cols]) for f in names}, steps=_merge_records(cols, steps))


def _merge_records(cols, steps):
    """The step factors of every column dict, rows offset into the concatenated paths (None without steps)."""
    if steps is None:
        return None
    out, start = {}, 0
    for c in cols:
        rec = c.get("steps")
        if rec is not None:
            for key, v in rec.items():
                out.setdefault(key, []).append(v + start if key in ("row", "piece_row") else v)
        start += len(c["length"])
    keys = ("row", "d_from", "d_to", "cos", "transmit", "piece_row", "piece_thickness", "piece_length")
    ints = ("row", "piece_row")
    return {k: np.concatenate(out[k]) if k in out else np.zeros(0, np.int64 if k in ints else float) for k in keys}


# --- propagation ----------------------------------------------------------------


def _green_exact(k, kappa, r):
    """Exact 2-D Green's function of (lap + k^2), e^{+iwt}: -i/4 H0^(2)(k r), or K0(kappa r) / (2 pi) where k = 0."""
    prop = k > 0
    gp = -0.25j * hankel2(0, np.where(prop, k, 1.0) * r)
    return np.where(prop, gp, k0(np.where(prop, 1.0, kappa) * r) / (2 * math.pi) + 0j)


def _spread(k, L):
    """exp(-i k L) (1 + i / (8 k L)) / sqrt(L): the L-dependent part of the large-argument 2-D Green's function.

    G_far = 1/4 sqrt(2 / (pi k)) exp(-i pi/4) * _spread(k, L) ~ -i/4 H0^(2)(k L), k > 0.
    """
    return np.exp(-1j * k * L) * (1 + 0.125j / (k * L)) / np.sqrt(L)


def _sinc32(x):
    """sin(x) / x in float32 (x in radians; 1 at 0)."""
    x = np.asarray(x, dtype=np.float32)
    safe = np.where(np.abs(x) < 1e-6, np.float32(1.0), x)
    return np.where(np.abs(x) < 1e-6, np.float32(1.0), np.sin(safe) / safe)


def transmit_pattern(emat, cos_theta, sin_theta, k):
    """Exact complex far field of the EMAT's line sources about its centre.

    A = W sinc(k W sin(theta) / 2) sum_j w_j exp(i k xi_j cos(theta)) over
    :meth:`PPMEmat.source_lines`; ``|A(theta)| / |A(0)|`` is ``PPMEmat.directivity``.

    Parameters
    ----------
    emat : PPMEmat
    cos_theta, sin_theta : (p,) array_like of float  direction from the wave axis
    k : (f,) array_like of float  wavenumbers [rad/m]

    Returns
    -------
    (p, f) ndarray of complex
    """
    c = np.asarray(cos_theta, dtype=float)[:, None]
    s = np.asarray(sin_theta, dtype=float)[:, None]
    k = np.asarray(k, dtype=float)[None, :]
    ends, w = emat.source_lines((0.0, 0.0), 0.0)
    z = np.exp(1j * k * c * emat.period / 2)
    acc = np.zeros(np.broadcast_shapes(c.shape, k.shape), dtype=complex)
    for wj in w[::-1]:  # Horner: sum_j w_j z^j
        acc = acc * z + wj
    return acc * np.exp(1j * k * c * ends[0, 0, 0]) * emat.aperture * np.sinc(k * emat.aperture * s / (2 * math.pi))


def line_to_line(k, kappa, D, W, nodes=48):
    """(1/W) int int G dl dl' of parallel lines of length W a distance D apart: (m,) D -> (m, f)."""
    x, wq = np.polynomial.legendre.leggauss(nodes)
    v = 0.5 * W * (x + 1.0)  # (1/W) int_{-W}^{W} (W - |v|) G dv = int_0^W wq (W - v) G, v on [0, W]
    r = np.sqrt(np.asarray(D, dtype=float)[:, None] ** 2 + v[None, :] ** 2)
    return sum(wq[j] * (W - v[j]) * _green_exact(k[None, :], kappa[None, :], r[:, j : j + 1]) for j in range(nodes))


# --- the forward model ----------------------------------------------------------


class RayModel(ForwardModel):
    """Image-source model of SH_n echoes (see the module notes).

    Parameters
    ----------
    scenario : Scenario
    directivity : bool
        False: an isotropic point source at the EMAT centre (the on-axis
        spectrum of the EMAT, the same for every direction) and point
        receivers, for tests of the spreading law.
    """

    name = "ray"

    def __init__(self, scenario, *, directivity=True, threads=1):
        self.use_directivity = bool(directivity)
        super().__init__(scenario, threads=threads)

    def _setup(self):
        sc, tr = self.scenario, self.scenario.transducer
        emat, d, cT = tr.emat, sc.plate.thickness, sc.material.shear_velocity
        self.dt = 1.0 / (16.0 * tr.frequency)
        self.n_samples = int(math.ceil(self.duration / self.dt)) + 1
        nfft = next_fast_len(2 * self.n_samples, real=True)
        self._nfft = nfft
        f = np.fft.rfftfreq(nfft, self.dt)
        exc = self.burst.samples(self.dt)[1]
        spec = np.fft.rfft(exc, nfft)
        mag = np.abs(spec)
        kc = tr.mode.order * math.pi / d
        kk = (2 * math.pi * f / cT) ** 2 - kc**2
        k_all, kappa_all = np.sqrt(np.maximum(kk, 0.0)), np.sqrt(np.maximum(-kk, 0.0))

        # direct wave and calibration pulse, exact (near field included)
        bd = np.nonzero(mag > 1e-7 * mag.max())[0]
        ends, weights = emat.source_lines((0.0, 0.0), 0.0)
        s = emat.receiver_offset
        dist = np.abs(np.array([-s, s, CALIBRATION_DISTANCE])[:, None] - ends[None, :, 0, 0])
        uniq, inv = np.unique(np.round(dist, 12), return_inverse=True)
        ll = line_to_line(k_all[bd], kappa_all[bd], uniq, emat.aperture)[inv.reshape(dist.shape)]
        U = np.zeros((3, len(f)), dtype=complex)
        U[:, bd] = spec[bd] * np.einsum("l,rlf->rf", weights, ll)
        traces = np.fft.irfft(U, nfft, axis=-1)
        direct, cal = traces[:2, : self.n_samples], traces[2]

        # calibration as FdtdModel (calibration.py): the line on the axis at 0.2 m,
        # whose exact trace holds nothing but the one-way pulse
        near = (s + emat.length / 2) / self.group_velocity + self.burst.duration
        t_ref = min(max(3.0 * near, CALIBRATION_DISTANCE / self.group_velocity + 2.5 * self.burst.duration), self.duration)
        self.calibration_delay_envelope = envelope_delay(cal[: int(math.ceil(1.15 * t_ref / self.dt))], exc, self.dt,
                                                         CALIBRATION_DISTANCE, self.group_velocity, int(t_ref / self.dt))
        self.calibration_delay = dispersion_delay(cal, exc, self.dt, CALIBRATION_DISTANCE, self.group_velocity, d, cT,
                                                  tr.mode.order, self.n_samples, source_lines=emat.axial_lines(),
                                                  fix=scenario_fix(self.group_velocity, self.burst.duration))  # fmt: skip

        angles, self._ref_index = unique_angles(self.plan.angles)
        self.scale = 1.0 / float(np.max(np.abs(direct)))
        self._direct = direct * self.scale
        self.references = np.repeat(self._direct[None], len(angles), axis=0)

        # echoes: the propagating band and its per-frequency constants
        band = np.nonzero((kk > 0) & (mag > 1e-4 * mag.max()))[0]
        k = k_all[band]
        self._band, self._k, self._k32 = band, k, k.astype(np.float32)
        # S(w) times the L-independent part of G_far, scaled like the A-scans
        self._pre = spec[band] * self.scale * 0.25 * np.sqrt(2.0 / (math.pi * k)) * np.exp(-0.25j * math.pi)
        self._on_axis = transmit_pattern(emat, [1.0], [0.0], k)[0]
        self._xi, self._w = ends[:, 0, 0].copy(), weights
        self._f = f[band]
        # the fastest thickness on the plate bounds the arrival of a path (an attachment is faster)
        d_max = max([d] + [r.thickness for r in sc.plate.thickness_regions])
        kc_fast = tr.mode.order * math.pi / d_max
        c_fast = cT * math.sqrt(max(1.0 - (kc_fast * cT / (2 * math.pi * f[band[-1]])) ** 2, 0.0))
        self.max_length = c_fast * (self.duration + self.burst.duration)  # longest path with energy in the window

        self.walls = plate_walls(sc.plate, tr.mode, tr.frequency, cT)
        self._adjacency = self.walls.adjacency()
        # thickness steps: factors on every path; partial reflectors where both sides propagate
        self.steps = thickness_steps(sc.plate, tr.mode, tr.frequency, cT)
        self.step_walls = with_steps(self.walls, self.steps) if self.steps is not None and len(self.steps) else None
        self._step_adjacency = self.step_walls.adjacency() if self.step_walls is not None else None
        self.ray_order = int(sc.simulation.ray_order)
        self.diffraction = bool(sc.simulation.ray_diffraction)
        dom = propagating_domain(sc.plate, tr.mode, tr.frequency, cT)
        off = ~shapely.contains_xy(dom, self.plan.positions[:, 0], self.plan.positions[:, 1])
        if off.any():
            j = int(np.nonzero(off)[0][0])
            x, y = self.plan.positions[j] * 1e3
            raise SimulationError(f"the EMAT at ({x:.1f}, {y:.1f}) mm (frame {j}) is on a wall-loss region below the "
                                  f"{tr.mode} cutoff thickness, where the mode cannot propagate; move the robot path")  # fmt: skip

    def header(self):
        """Scan-file header; its metadata also holds the envelope ranger's chain delay."""
        return with_envelope_delay(super().header(), self.calibration_delay_envelope)

    def receivers(self, k):
        """(2, 2) receiver centres [m] of frame k, ``[minus, plus]``."""
        a = float(self.plan.angles[k])
        ax = np.array([math.cos(a), math.sin(a)])
        s = self.scenario.transducer.emat.receiver_offset
        return self.plan.positions[k] + np.array([[-s], [s]]) * ax

    def paths(self, k) -> Paths:
        """Echo paths of frame k (:func:`trace_paths`)."""
        return trace_paths(self.walls, self.plan.positions[k], self.receivers(k), self.ray_order, self.max_length,
                           self.diffraction, self._adjacency, self.steps, self.step_walls, self._step_adjacency)  # fmt: skip

    def step_factors(self, paths):
        """(p, f) complex factors of the thickness steps on each path's way (1 without), on the echo band.

        Each reflection at a thickness step or on a below-cutoff region gets
        R(f, incidence), each crossing of a step T(f, incidence)
        (:func:`gwmap.physics.steps.step_reflection`, the incidence from the
        step's normal; the tangential wavenumber of the side the wave comes from),
        and each stretch of a leg at another thickness the phase and decay of
        its own wavenumber, ``exp(-i (k(d) - k(d0)) l)`` (evanescent: tunnelling),
        and the paraxial spreading ``sqrt(L / L_eff)``, ``L_eff = L + sum l (k0 / k(d) - 1)``
        (exact for a ray normal to parallel steps; legs are not refracted).
        """
        out = np.ones((len(paths), len(self._k)), dtype=complex)
        rec = paths.steps
        if rec is None:
            return out
        tr, cT = self.scenario.transducer, self.scenario.material.shear_velocity
        if len(rec["row"]):
            inc = np.arccos(np.clip(rec["cos"], 0.0, 1.0))[:, None]
            z1, z2 = step_impedances(tr.mode, self._f[None, :], rec["d_from"][:, None], rec["d_to"][:, None], cT, inc)
            den = np.where(np.abs(z1 + z2) > 0, z1 + z2, 1.0)  # both at cutoff: nothing passes, R = 0 / 0 -> 0
            fac = np.where(rec["transmit"][:, None], 2 * z1 / den, (z1 - z2) / den)
            np.multiply.at(out, rec["row"], fac)
        if len(rec["piece_row"]):
            kd = normal_wavenumber(tr.mode, self._f[None, :], rec["piece_thickness"][:, None], cT)
            ell = rec["piece_length"][:, None]
            np.multiply.at(out, rec["piece_row"], np.exp(-1j * (kd - self._k[None, :]) * ell))
            # paraxial spreading across stretches of another wavenumber: the ray tube
            # widens with sum l k0 / k(d) (Snell, k sin(theta) conserved), not with the length
            k_re = np.maximum(kd.real, 1e-12 * self._k[None, :])
            L = paths.length[:, None]
            L_eff = np.repeat(L, len(self._k), axis=1)
            np.add.at(L_eff, rec["piece_row"], ell * (self._k[None, :] / k_re - 1.0))
            out *= np.sqrt(L / np.maximum(L_eff, 1e-12 * L)) * self._late_taper(paths, rec, kd.real, ell)
        return out

    def _late_taper(self, paths, rec, kd, ell):
        """(p, f) weights in [0, 1] that drop what a path brings after the window.

        Near its cutoff a thinner stretch is slow (c_g -> 0): the packet it
        delays would wrap round the FFT into the window. Each path's group delay
        ``sum l / c_g(d, f)`` per bin (infinite where a stretch is evanescent:
        no tunnelling along a stretch) is tapered by a half-cosine from the end of
        the window plus a burst to the FFT length minus a burst, where those
        bins leave nothing inside the window anyway.
        """
        cT = self.scenario.material.shear_velocity
        w = 2 * math.pi * self._f[None, :]
        slow0 = w / (cT**2 * self._k[None, :])  # 1 / c_g = dk / dw at the plate's thickness
        with np.errstate(divide="ignore"):
            slow = np.where(kd > 0, w / (cT**2 * np.maximum(kd, 1e-300)), np.inf)
        delay = paths.length[:, None] * slow0
        np.add.at(delay, rec["piece_row"], ell * (slow - slow0))
        t0 = self.duration + self.burst.duration
        t1 = max(self._nfft * self.dt - self.burst.duration, t0 + self.burst.duration)
        x = np.clip((delay - t0) / (t1 - t0), 0.0, 1.0)
        return 0.5 * (1 + np.cos(math.pi * x))

    def path_spectra(self, paths, centre, angle, receiver_normal=None):
        """(p, f) spectra on the echo band of each path, scaled like the A-scans.

        Parameters
        ----------
        paths : Paths
        centre : (2,) array_like  EMAT centre [m]
        angle : float  wave-axis direction [rad]
        receiver_normal : (p, 2) array_like or None
            Direction of each receiver line (default: across the axis, as on the EMAT).
        """
        k = self._k
        out = np.zeros((len(paths), len(k)), dtype=complex)
        if len(paths) == 0:
            return out
        emat = self.scenario.transducer.emat
        W = emat.aperture
        ax = np.array([math.cos(angle), math.sin(angle)])
        nr = np.array([-ax[1], ax[0]])
        side = np.where(paths.receiver == 0, -1.0, 1.0)[:, None]
        rec = np.asarray(centre, float) + side * emat.receiver_offset * ax
        rn = np.broadcast_to(nr, (len(paths), 2)) if receiver_normal is None else np.asarray(receiver_normal, float)
        sin_r = np.einsum("ij,ij->i", paths.arrival, rn)
        spec, dif = ~paths.diffracted, paths.diffracted
        if spec.any() and self.use_directivity:
            # each source line mirrored by the path's image map, over its own unfolded length
            img_ax, img_nr = paths.linear[spec] @ ax, paths.linear[spec] @ nr
            lines = paths.image[spec, None, :] + self._xi[None, :, None] * img_ax[:, None, :]  # (p, j, 2)
            Lj = np.hypot(*(rec[spec, None, :] - lines).transpose(2, 0, 1))
            u = (rec[spec] - paths.image[spec]) / paths.length[spec, None]
            sin_t = np.einsum("ij,ij->i", u, img_nr)
            Leff = Lj + W**2 * (2.0 - sin_t**2 - sin_r[spec] ** 2)[:, None] / (24.0 * Lj)  # mean Fresnel delay
            ph = self._k32[None, None, :] * Leff.astype(np.float32)[:, :, None]
            amp = (self._w[None, :] * W / np.sqrt(Lj)).astype(np.float32)[:, None, :]  # (p, 1, j)
            acc = (amp @ np.cos(ph))[:, 0] - 1j * (amp @ np.sin(ph))[:, 0]
            sinc_t = _sinc32(self._k32[None, :] * np.float32(W / 2) * sin_t.astype(np.float32)[:, None])
            out[spec] = acc * sinc_t * (1 + 0.125j / (k[None, :] * paths.length[spec, None]))
        elif spec.any():
            out[spec] = self._on_axis * _spread(k[None, :], paths.length[spec, None])
        if dif.any():
            tx = transmit_pattern(emat, paths.departure[dif] @ ax, paths.departure[dif] @ nr, k)
            tx = tx if self.use_directivity else np.broadcast_to(self._on_axis, tx.shape)
            ri, ro = paths.rho_in[dif, None], paths.rho_out[dif, None]
            n = (self.walls.vertex_angle[paths.vertex[dif]] / math.pi)[:, None]
            D = utd_hard(n, paths.phi_out[dif, None], paths.phi_in[dif, None], k[None, :] * ri * ro / (ri + ro), k[None, :])
            out[dif] = tx * _spread(k[None, :], ri) * D * np.exp(-1j * k[None, :] * ro) / np.sqrt(ro)
        if self.use_directivity:
            out *= _sinc32(self._k32[None, :] * np.float32(W / 2) * sin_r.astype(np.float32)[:, None])
        if paths.steps is not None:
            out *= self.step_factors(paths)
        return out * self._pre[None, :]

    def _to_time(self, spectra):
        """(..., f) spectra on the echo band -> (..., n_samples) time signals."""
        full = np.zeros(spectra.shape[:-1] + (self._nfft // 2 + 1,), dtype=complex)
        full[..., self._band] = spectra
        return np.fft.irfft(full, self._nfft, axis=-1)[..., : self.n_samples]

    def echoes(self, k):
        """(2, n_samples) echo part of frame k (A-scan pair minus the direct wave), scaled."""
        p = self.paths(k)
        h = self.path_spectra(p, self.plan.positions[k], float(self.plan.angles[k]))
        return self._to_time(np.stack([h[p.receiver == r].sum(axis=0) for r in (0, 1)]))

    def path_spectrum(self, length, departure_deg=0.0):
        """(f,) spectrum on the echo band of one straight path of ``length`` [m] (studies and tests).

        The EMAT is at the origin with its axis along +x; the path leaves at
        ``departure_deg`` from the axis and ends on a receiver line across the
        path (no receiver aperture loss).
        """
        th = math.radians(departure_deg)
        u = np.array([[math.cos(th), math.sin(th)]])
        one, nan = np.ones(1), np.full(1, np.nan)
        p = Paths(receiver=np.ones(1, np.int64), length=one * float(length), departure=u, arrival=u, order=np.ones(1, np.int64),
                  image=np.zeros((1, 2)), linear=np.eye(2)[None], vertex=-np.ones(1, np.int64), rho_in=nan, rho_out=nan,
                  phi_in=nan, phi_out=nan)  # fmt: skip
        # the plus receiver sits at centre + s x: put the centre where that receiver is at L u
        centre = float(length) * u[0] - np.array([self.scenario.transducer.emat.receiver_offset, 0.0])
        return self.path_spectra(p, centre, 0.0, receiver_normal=[[-u[0, 1], u[0, 0]]])[0]

    def path_response(self, length, departure_deg=0.0):
        """(n_samples,) A-scan of the path of :meth:`path_spectrum`."""
        return self._to_time(self.path_spectrum(length, departure_deg))

    def _simulate(self, k):
        return self._direct + self.echoes(k)
