"""The ray (image-source) forward model (``simulation.model: ray``).

A fast alternative to the full-wave model (:mod:`gwmap.simulate.fdtd_model`)
that produces the same A-scan pairs, header, references, calibration and
amplitude scale, so acquisition, the scan store, ranging, mapping and
evaluation run unchanged.

Model
-----
Per frequency the scalar SH_n plate equation with constant thickness is the
Helmholtz equation ``(lap + k(w)^2) u = -f / (mu d)`` with the exact SH_n
wavenumber ``k(w) = sqrt(w^2 / cT^2 - (n pi / d)^2)`` (imaginary below
cutoff: evanescent), and free edges are Neumann (zero-traction) boundaries.
A frame's A-scan pair is ``u = irfft(S(w) H(w))`` with ``S`` the spectrum of
the sampled tone burst and ``H`` the sum of the transfer functions of:

* **the direct wave** (EMAT -> receiver), computed *exactly* for the free
  plate: the EMAT's line sources (:meth:`PPMEmat.source_lines`, the same
  source as the full-wave model) are integrated against each receiver line
  with the exact 2-D Green's function ``G = -i/4 H0^(2)(k r)`` (``K0(kappa r)
  / 2 pi`` below cutoff). Two parallel lines of length W reduce to one
  integral, ``int_{-W}^{W} (W - |v|) G(sqrt(D^2 + v^2)) dv``, done by
  Gauss-Legendre quadrature. The direct wave does not depend on where the
  EMAT is or which way it points (the plate is homogeneous and isotropic), so
  every reference row holds the same pair and a frame's direct wave equals its
  reference: subtraction in ranging is exact, no taper is needed (unlike the
  finite reference plate of the full-wave model).
* **specular reflections** from every plate edge and hole edge by the
  image-source method (Allen & Berkley 1979; Borish 1984 for arbitrary
  polygons) up to ``simulation.ray_order`` reflections (default 2). Images
  are built per frame, level by level, over a static adjacency of walls (a
  wall can follow another only when each has a point strictly in front of the
  other); an image is kept when its parent lies in front of the reflecting
  wall and the wall segment is within the window's longest path. Each path is
  then traced back from the receiver: every reflection point must lie on its
  wall segment, and no leg may cross any wall (holes and below-cutoff regions
  occlude; legs may not leave a non-convex plate). Each path contributes
  ``R * A(theta_d, k) * G_far(k L) * B(theta_r, k)`` with
    - ``L`` the unfolded path length (centre of the EMAT -> receiver centre),
    - ``G_far = 1/4 sqrt(2 / (pi k L)) exp(-i (k L + pi/4)) (1 + i / (8 k L))``
      the large-argument form of the 2-D Green's function (cylindrical
      spreading 1/sqrt(L), the 1/sqrt(k) factor, the pi/4 phase and its first
      correction; the exact Hankel function is used where ``k L < 5``);
      propagating bins only (evanescent bins are dropped: they have decayed by
      ``exp(-kappa L)`` over any echo path),
    - ``A`` the transmitter's exact far field, ``sum_j w_j exp(i k xi_j cos
      theta) * W sinc(k W sin(theta) / 2)`` over the source lines at axial
      positions ``xi_j`` with weights ``w_j``, evaluated per frequency. Its
      modulus is ``PPMEmat.directivity`` (times a constant per frequency,
      checked in the tests); its sign is the front/back parity of the source
      (even for an even number of rows, odd for an odd number), so no extra
      ``sign(cos theta)`` is applied,
    - ``B = sinc(k W sin(theta_r) / 2)`` the line-average of the receiver at
      the arrival angle (no side lobes inside +-90 deg at the design k),
    - ``R = +1`` per reflection (SH at a free edge).
* **corner diffraction** (optional, ``simulation.ray_diffraction: true``):
  first-order diffraction at every reflex vertex of the plate (field angle
  ``alpha > pi``: hole corners, re-entrant corners), with the uniform theory
  of diffraction for a hard (Neumann) wedge (Kouyoumjian & Pathak, Proc. IEEE
  62 (1974) 1448, with their e^{+jwt} convention and ``L = rho rho' / (rho +
  rho')`` for a line source). The diffracted wave is ``u_inc(V) D(phi, phi';
  k) exp(-i k rho) / sqrt(rho)``. Approximate: the EMAT is still a point
  source with its far-field pattern, vertices with ``alpha < pi`` (inside
  corners) are not diffracting (90 deg corners are exact by images), and no
  reflected-diffracted combinations are traced.

Wall-loss regions: a region whose thickness is below the mode's cutoff
thickness ``d_c = n cT / (2 f0)`` (at the centre frequency) is cut out of the
propagating domain: its polygon edges reflect with ``R = +1`` and it occludes.
The exact reflection from such a step has ``|R| = 1`` with a
frequency-dependent phase and some evanescent tunnelling through narrow
regions; both are ignored. Regions above cutoff are ignored altogether: no
partial reflection or transmission, no change of group velocity inside them
(the full-wave model has both). Later regions override earlier ones, as in
:meth:`Plate.thickness_at`.

Known limits
------------
* No near field for echoes: the EMAT is a point source at its centre with
  the analytic far-field pattern, and each receiver a line seen in the far
  field. The 60 mm array is in its far field beyond ~2 D^2 / lambda ~ 0.36 m,
  so off-axis echoes at shorter range (wide beam) get approximate amplitudes;
  on-axis arrival times are exact (the array's axial phase is exact).
* No mode conversion (SH <-> S0/Lamb at oblique edges, SH1 -> SH0 at thickness
  steps) - the scalar full-wave model has none either.
* Specular reflections only up to ``ray_order``; no creeping waves, no
  evanescent coupling between nearby edges.
* The EMAT must lie on the propagating domain (not on a below-cutoff region).

Time step: ``dt = 1 / (16 f0)`` (0.275 us at 227 kHz). The burst's spectrum
above -80 dB ends below ~2.5 f0, far under the Nyquist frequency 8 f0, and the
envelopes are smooth over many samples, so peak interpolation is unaffected.
The FFT length is the next power of two of at least twice the window, so
packets that start inside the window do not wrap round.

The model object is picklable (plain arrays and the scenario): it is sent to
worker processes once.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.special import fresnel, hankel2, k0
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from ..errors import SimulationError
from ..physics import cutoff_thickness
from ..signal import correlation_envelope
from .base import ForwardModel, unique_angles

__all__ = [
    "RayModel",
    "Walls",
    "Paths",
    "CALIBRATION_DISTANCE",
    "propagating_domain",
    "plate_walls",
    "image_sources",
    "trace_paths",
    "transmit_pattern",
]

#: on-axis distance [m] of the calibration receiver; the same value as
#: :data:`gwmap.simulate.fdtd_model.CALIBRATION_DISTANCE` (not imported, so
#: the ray model does not load numba; the tests check they agree)
CALIBRATION_DISTANCE = 0.2

_EPS_LEN = 1e-9  # [m] geometric tolerance
_EPS_PAR = 1e-9  # tolerance on segment parameters
_MAX_IMAGES = 200_000  # per frame and order: beyond this ask for a lower ray_order


# --- geometry -------------------------------------------------------------------


def propagating_domain(plate, mode, frequency, shear_velocity):
    """The plate minus its below-cutoff wall-loss regions (shapely Polygon or MultiPolygon).

    A region thinner than the cutoff thickness ``n cT / (2 f)`` at ``frequency``
    [Hz] reflects the mode; regions are applied in order, a later one
    overriding earlier ones where they overlap.
    """
    d_c = cutoff_thickness(mode, frequency, shear_velocity)
    blocked = Polygon()
    for region in plate.wall_loss:
        poly = Polygon(np.asarray(region.polygon, dtype=float))
        if region.thickness <= d_c:
            blocked = blocked.union(poly)
        elif not blocked.is_empty:
            blocked = blocked.difference(poly)
    dom = plate.polygon
    if not blocked.is_empty:
        dom = dom.difference(blocked)
    return dom


@dataclass(frozen=True)
class Walls:
    """Straight reflecting segments with the propagating domain on their left.

    Attributes
    ----------
    a, b : (n, 2) float64  start and end points [m]
    normal : (n, 2) float64  unit normal pointing into the domain
    offset : (n,) float64  ``normal . a``: the domain side is ``normal . x > offset``
    vertices : (v, 2) float64  reflex vertices (field angle > pi) [m]
    vertex_angle : (v,) float64  field angle alpha at each reflex vertex [rad]
    vertex_face : (v,) float64  direction of the wedge's 0-face (outgoing wall) [rad]
    vertex_walls : (v, 2) int64  the incoming and outgoing wall at each reflex vertex
    """

    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    vertices: np.ndarray
    vertex_angle: np.ndarray
    vertex_face: np.ndarray
    vertex_walls: np.ndarray

    def __len__(self):
        return len(self.a)

    @property
    def length(self):
        return np.hypot(*(self.b - self.a).T)

    @classmethod
    def from_geometry(cls, geom) -> "Walls":
        """Walls of a shapely Polygon or MultiPolygon (collinear points are merged)."""
        parts = list(getattr(geom, "geoms", [geom]))
        a, b, verts, vang, vface, vwalls = [], [], [], [], [], []
        for part in parts:
            if part.is_empty:
                continue
            part = orient(part.simplify(0.0), 1.0)  # exterior CCW, holes CW: domain on the left
            for ring in [part.exterior, *part.interiors]:
                p = np.asarray(ring.coords, dtype=float)[:-1]
                m = len(p)
                base = len(a)
                for i in range(m):
                    a.append(p[i])
                    b.append(p[(i + 1) % m])
                for i in range(m):  # vertex i joins wall i-1 (in) and wall i (out)
                    d_in = p[i] - p[i - 1]
                    d_out = p[(i + 1) % m] - p[i]
                    turn = math.atan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], float(np.dot(d_in, d_out)))
                    alpha = math.pi - turn
                    if alpha > math.pi + 1e-9:
                        verts.append(p[i])
                        vang.append(alpha)
                        vface.append(math.atan2(d_out[1], d_out[0]))
                        vwalls.append((base + (i - 1) % m, base + i))
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        t = b - a
        t = t / np.hypot(t[:, 0], t[:, 1])[:, None]
        nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
        off = np.einsum("ij,ij->i", nrm, a)
        return cls(a, b, nrm, off, np.asarray(verts, dtype=float).reshape(-1, 2), np.asarray(vang, dtype=float),
                   np.asarray(vface, dtype=float), np.asarray(vwalls, dtype=np.int64).reshape(-1, 2))  # fmt: skip

    def adjacency(self) -> np.ndarray:
        """(n, n) bool: wall j may follow wall i in a reflection sequence.

        Each must have a point strictly in front of the other (otherwise no ray
        can leave one towards the other's reflecting side).
        """
        ends = np.stack([self.a, self.b], axis=1)  # (n, 2 ends, 2)
        h = np.einsum("jek,ik->ije", ends, self.normal) - self.offset[:, None, None]  # wall j's ends vs wall i
        front = h.max(axis=2) > _EPS_LEN  # front[i, j]: wall j has a point in front of wall i
        adj = front & front.T
        np.fill_diagonal(adj, False)
        return adj


def plate_walls(plate, mode="SH1", frequency=None, shear_velocity=None) -> Walls:
    """Reflecting walls of a plate: outline, holes and (when ``frequency`` is given) below-cutoff regions."""
    if frequency is None or shear_velocity is None:
        return Walls.from_geometry(plate.polygon)
    return Walls.from_geometry(propagating_domain(plate, mode, frequency, shear_velocity))


def _reflect(points, walls, idx):
    """Mirror points (m, 2) across the lines of walls ``idx`` (m,); also their heights in front."""
    nrm = walls.normal[idx]
    h = np.einsum("ij,ij->i", points, nrm) - walls.offset[idx]
    return points - 2.0 * h[:, None] * nrm, h


def _segment_distance(points, walls, idx):
    """Distance from points (m, 2) to wall segments ``idx`` (m,)."""
    a = walls.a[idx]
    d = walls.b[idx] - a
    t = np.clip(np.einsum("ij,ij->i", points - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    q = a + t[:, None] * d
    return np.hypot(*(points - q).T)


@dataclass(frozen=True)
class ImageLevel:
    """Image sources of one reflection order.

    Attributes
    ----------
    position : (m, 2) float64  image positions [m]
    wall : (m,) int64  the last wall reflected on
    parent : (m,) int64  row of the previous order's level (-1 at order 1)
    """

    position: np.ndarray
    wall: np.ndarray
    parent: np.ndarray

    def __len__(self):
        return len(self.wall)

    def sequences(self, levels, order):
        """(m, order) wall indices of each image's reflection sequence, first wall first."""
        out = np.empty((len(self), order), dtype=np.int64)
        idx = np.arange(len(self))
        for lv in range(order - 1, -1, -1):
            out[:, lv] = levels[lv].wall[idx]
            idx = levels[lv].parent[idx]
        return out


def image_sources(walls, source, max_order, max_length=math.inf, adjacency=None):
    """Image sources of a point source up to ``max_order`` reflections.

    An image of order k is the mirror of its parent across the k-th wall's
    line; it is kept when the parent lies strictly in front of that wall (the
    reflection is from the domain side) and the wall segment is within
    ``max_length`` of the image (no longer path could reach the receiver).
    Visibility from a receiver is decided by :func:`trace_paths`.

    Parameters
    ----------
    walls : Walls
    source : (2,) array_like of float [m]
    max_order : int
    max_length : float  longest path length of interest [m]
    adjacency : (n, n) bool or None  ``walls.adjacency()`` (computed when None)

    Returns
    -------
    list of ImageLevel, one per order 1..max_order (possibly empty)
    """
    s = np.asarray(source, dtype=float).reshape(1, 2)
    adj = walls.adjacency() if adjacency is None else adjacency
    levels = []
    n = len(walls)
    if max_order < 1 or n == 0:
        return levels
    idx = np.arange(n)
    pos, h = _reflect(np.repeat(s, n, axis=0), walls, idx)
    keep = h > _EPS_LEN
    keep &= _segment_distance(pos, walls, idx) <= max_length
    levels.append(ImageLevel(pos[keep], idx[keep], np.full(int(keep.sum()), -1, dtype=np.int64)))
    for _ in range(2, max_order + 1):
        prev = levels[-1]
        if len(prev) == 0:
            levels.append(ImageLevel(np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0, np.int64)))
            continue
        rows, cols = np.nonzero(adj[prev.wall])
        if len(rows) > _MAX_IMAGES:
            raise SimulationError(
                f"the ray model would trace {len(rows):,} image sources of order {len(levels) + 1}; "
                "lower simulation.ray_order or simplify the plate outline"
            )
        pos, h = _reflect(prev.position[rows], walls, cols)
        keep = h > _EPS_LEN
        keep &= _segment_distance(pos, walls, cols) <= max_length
        levels.append(ImageLevel(pos[keep], cols[keep].astype(np.int64), rows[keep].astype(np.int64)))
    return levels


def _crossings(p, q, walls, exclude):
    """Whether each segment p->q (m, 2) properly crosses any wall not in ``exclude`` (m, j)."""
    if len(p) == 0 or len(walls) == 0:
        return np.zeros(len(p), dtype=bool)
    r = q - p
    s = walls.b - walls.a
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    ok = np.abs(den) > 1e-15
    den = np.where(ok, den, 1.0)
    ap = walls.a[None, :, :] - p[:, None, :]
    t = (ap[..., 0] * s[None, :, 1] - ap[..., 1] * s[None, :, 0]) / den
    u = (ap[..., 0] * r[:, None, 1] - ap[..., 1] * r[:, None, 0]) / den
    hit = ok & (t > _EPS_PAR) & (t < 1 - _EPS_PAR) & (u >= -_EPS_PAR) & (u <= 1 + _EPS_PAR)
    rows = np.arange(len(p))
    for j in range(exclude.shape[1]):
        e = exclude[:, j]
        m = e >= 0
        hit[rows[m], e[m]] = False
    return hit.any(axis=1)


@dataclass(frozen=True)
class Paths:
    """Ray paths from a source to receivers.

    Attributes
    ----------
    receiver : (p,) int64  which receiver the path ends at
    length : (p,) float64  unfolded path length [m]
    departure : (p, 2) float64  unit direction of the first leg
    arrival : (p, 2) float64  unit direction of travel of the last leg
    order : (p,) int64  number of reflections (0 for a diffracted path)
    amplitude : (p,) float64  product of reflection coefficients
    diffracted : (p,) bool  first-order corner diffraction
    vertex : (p,) int64  reflex vertex of a diffracted path (-1 otherwise)
    rho_in, rho_out : (p,) float64  source->vertex and vertex->receiver distances (NaN if not diffracted)
    phi_in, phi_out : (p,) float64  wedge angles of the source and receiver from the 0-face (NaN if not)
    walls : tuple of (p, order) arrays  reflection sequence, one array per specular order
    """

    receiver: np.ndarray
    length: np.ndarray
    departure: np.ndarray
    arrival: np.ndarray
    order: np.ndarray
    amplitude: np.ndarray
    diffracted: np.ndarray
    vertex: np.ndarray
    rho_in: np.ndarray
    rho_out: np.ndarray
    phi_in: np.ndarray
    phi_out: np.ndarray

    def __len__(self):
        return len(self.length)


def _unit(v):
    n = np.hypot(v[:, 0], v[:, 1])
    return v / np.where(n > 0, n, 1.0)[:, None], n


def _specular(walls, levels, source, receiver, rec_id, max_length):
    """Visible specular paths to one receiver: list of column dicts."""
    s = np.asarray(source, dtype=float)
    r = np.asarray(receiver, dtype=float)
    out = []
    for order, lev in enumerate(levels, start=1):
        m = len(lev)
        if m == 0:
            continue
        seq_idx = np.arange(m)
        L = np.hypot(*(lev.position - r).T)
        alive = L <= max_length
        q = np.repeat(r[None, :], m, axis=0)
        pts = [None] * order
        wl = [None] * order
        idx = seq_idx
        for lv in range(order - 1, -1, -1):
            level = levels[lv]
            img = level.position[idx]
            w = level.wall[idx]
            nrm = walls.normal[w]
            d = q - img
            den = np.einsum("ij,ij->i", nrm, d)
            good = den > _EPS_LEN * 1e-3
            den = np.where(good, den, 1.0)
            tpar = (walls.offset[w] - np.einsum("ij,ij->i", nrm, img)) / den
            p = img + tpar[:, None] * d
            seg = walls.b[w] - walls.a[w]
            u = np.einsum("ij,ij->i", p - walls.a[w], seg) / np.einsum("ij,ij->i", seg, seg)
            alive &= good & (tpar > 0) & (tpar < 1) & (u >= -_EPS_PAR) & (u <= 1 + _EPS_PAR)
            pts[lv] = p
            wl[lv] = w
            q = p
            idx = level.parent[idx]
        if not alive.any():
            continue
        keep = np.nonzero(alive)[0]
        chain = [np.repeat(s[None, :], len(keep), axis=0)] + [pp[keep] for pp in pts] + [np.repeat(r[None, :], len(keep), axis=0)]
        ws = [wlv[keep] for wlv in wl]
        legs_p, legs_q, excl = [], [], []
        none = np.full(len(keep), -1, dtype=np.int64)
        for j in range(order + 1):
            legs_p.append(chain[j])
            legs_q.append(chain[j + 1])
            e0 = ws[j - 1] if j >= 1 else none
            e1 = ws[j] if j < order else none
            excl.append(np.stack([e0, e1], axis=1))
        blocked = _crossings(np.concatenate(legs_p), np.concatenate(legs_q), walls, np.concatenate(excl))
        blocked = blocked.reshape(order + 1, len(keep)).any(axis=0)
        vis = keep[~blocked]
        if len(vis) == 0:
            continue
        sel = ~blocked
        dep, _ = _unit(chain[1][sel] - chain[0][sel])
        arr, _ = _unit(chain[-1][sel] - chain[-2][sel])
        nv = len(vis)
        nan = np.full(nv, np.nan)
        out.append(dict(receiver=np.full(nv, rec_id, np.int64), length=L[vis], departure=dep, arrival=arr,
                        order=np.full(nv, order, np.int64), amplitude=np.ones(nv), diffracted=np.zeros(nv, bool),
                        vertex=np.full(nv, -1, np.int64), rho_in=nan, rho_out=nan, phi_in=nan, phi_out=nan))  # fmt: skip
    return out


def _wedge_angle(vec, face):
    """Angle of direction vectors (m, 2) counter-clockwise from the 0-face direction ``face`` (m,) in [0, 2 pi)."""
    return np.mod(np.arctan2(vec[:, 1], vec[:, 0]) - face, 2 * math.pi)


def _diffracted(walls, source, receiver, rec_id, max_length):
    """Visible first-order corner-diffraction paths to one receiver."""
    nv = len(walls.vertices)
    if nv == 0:
        return []
    s = np.asarray(source, dtype=float)
    r = np.asarray(receiver, dtype=float)
    v = walls.vertices
    to_s, rho_in = _unit(s[None, :] - v)
    to_r, rho_out = _unit(r[None, :] - v)
    phi_in = _wedge_angle(to_s, walls.vertex_face)
    phi_out = _wedge_angle(to_r, walls.vertex_face)
    margin = 1e-6
    ok = (phi_in > margin) & (phi_in < walls.vertex_angle - margin)
    ok &= (phi_out > margin) & (phi_out < walls.vertex_angle - margin)
    ok &= rho_in + rho_out <= max_length
    ok &= (rho_in > _EPS_LEN) & (rho_out > _EPS_LEN)
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return []
    m = len(idx)
    sp = np.repeat(s[None, :], m, axis=0)
    rp = np.repeat(r[None, :], m, axis=0)
    excl = walls.vertex_walls[idx]
    blocked = _crossings(np.concatenate([sp, v[idx]]), np.concatenate([v[idx], rp]), walls, np.concatenate([excl, excl]))
    blocked = blocked.reshape(2, m).any(axis=0)
    idx = idx[~blocked]
    if len(idx) == 0:
        return []
    m = len(idx)
    return [dict(receiver=np.full(m, rec_id, np.int64), length=rho_in[idx] + rho_out[idx], departure=-to_s[idx],
                 arrival=to_r[idx], order=np.zeros(m, np.int64), amplitude=np.ones(m), diffracted=np.ones(m, bool),
                 vertex=idx.astype(np.int64), rho_in=rho_in[idx], rho_out=rho_out[idx], phi_in=phi_in[idx],
                 phi_out=phi_out[idx])]  # fmt: skip


_PATH_FIELDS = ("receiver", "length", "departure", "arrival", "order", "amplitude", "diffracted", "vertex",
                "rho_in", "rho_out", "phi_in", "phi_out")  # fmt: skip


def trace_paths(walls, source, receivers, max_order, max_length=math.inf, diffraction=False, adjacency=None) -> Paths:
    """Every visible echo path from a point source to each receiver.

    Parameters
    ----------
    walls : Walls
    source : (2,) array_like of float [m]
    receivers : (r, 2) array_like of float [m]
    max_order : int  most specular reflections per path
    max_length : float  longest path kept [m]
    diffraction : bool  add first-order corner diffraction at reflex vertices
    adjacency : (n, n) bool or None  ``walls.adjacency()``, precomputed

    Returns
    -------
    Paths  (the direct wave is not included)
    """
    rec = np.atleast_2d(np.asarray(receivers, dtype=float))
    levels = image_sources(walls, source, max_order, max_length, adjacency)
    cols = []
    for i, rp in enumerate(rec):
        cols += _specular(walls, levels, source, rp, i, max_length)
        if diffraction:
            cols += _diffracted(walls, source, rp, i, max_length)
    if not cols:
        empty = {f: np.zeros((0, 2) if f in ("departure", "arrival") else 0,
                             dtype=np.int64 if f in ("receiver", "order", "vertex") else (bool if f == "diffracted" else float))
                 for f in _PATH_FIELDS}  # fmt: skip
        return Paths(**empty)
    return Paths(**{f: np.concatenate([c[f] for c in cols]) for f in _PATH_FIELDS})


# --- propagation ------------------------------------------------------------------


def _green_exact(k, kappa, r):
    """Exact 2-D Green's function of (lap + k^2) (e^{+iwt}): -i/4 H0^(2)(k r), or K0(kappa r)/(2 pi) below cutoff.

    ``k``, ``kappa`` broadcast against ``r``; one of them is zero in each bin.
    """
    prop = k > 0
    with np.errstate(all="ignore"):
        gp = -0.25j * hankel2(0, np.where(prop, k, 1.0) * r)
        ge = k0(np.where(prop, 1.0, kappa) * r) / (2 * math.pi)
    return np.where(prop, gp, ge + 0j)


def _green_far(k, L):
    """Large-argument 2-D Green's function (k > 0): 1/4 sqrt(2/(pi k L)) e^{-i(kL + pi/4)} (1 + i/(8kL))."""
    x = k * L
    g = 0.25 * np.sqrt(2.0 / (math.pi * x)) * np.exp(-1j * (x + 0.25 * math.pi)) * (1 + 0.125j / x)
    small = x < 5.0
    if np.any(small):
        g = np.where(small, -0.25j * hankel2(0, np.where(small, x, 5.0)), g)
    return g


def transmit_pattern(emat, cos_theta, sin_theta, k):
    """Exact complex far field of the EMAT's line sources (about its centre).

    A(theta, k) = W sinc(k W sin(theta) / 2) sum_j w_j exp(i k xi_j cos(theta)),
    the sum over :meth:`PPMEmat.source_lines` (axial positions xi_j, weights w_j).
    ``|A| / |A(0)|`` is ``PPMEmat.directivity``.

    Parameters
    ----------
    emat : PPMEmat
    cos_theta, sin_theta : (p,) ndarray of float  direction relative to the wave axis
    k : (f,) ndarray of float  wavenumbers [rad/m]

    Returns
    -------
    (p, f) ndarray of complex
    """
    c = np.asarray(cos_theta, dtype=float)[:, None]
    s = np.asarray(sin_theta, dtype=float)[:, None]
    k = np.asarray(k, dtype=float)[None, :]
    _, w = emat.source_lines((0.0, 0.0), 0.0)
    half = emat.period / 2
    xi0 = -emat.length / 2
    z = np.exp(1j * k * c * half)
    acc = np.zeros(np.broadcast_shapes(c.shape, k.shape), dtype=complex)
    for wj in w[::-1]:  # Horner: sum_j w_j z^j
        acc = acc * z + wj
    acc *= np.exp(1j * k * c * xi0)
    return acc * (emat.aperture * np.sinc(k * emat.aperture * s / (2 * math.pi)))


def _utd_hard(n, phi, phi_in, kL, k):
    """UTD diffraction coefficient of a hard (Neumann) wedge, Kouyoumjian & Pathak (1974), e^{+jwt}.

    Parameters
    ----------
    n : (p, 1)  field angle / pi (1 < n <= 2)
    phi, phi_in : (p, 1)  observation and incidence angles from the 0-face [rad]
    kL : (p, f)  k times the distance parameter L
    k : (1, f)  wavenumber [rad/m]

    Returns
    -------
    (p, f) complex  D [sqrt(m)]
    """
    total = np.zeros(np.broadcast_shapes(kL.shape, n.shape), dtype=complex)
    for beta in (phi - phi_in, phi + phi_in):
        for sgn in (1.0, -1.0):
            # N integer nearest to solving 2 pi n N - beta = sgn * pi
            N = np.round((beta + sgn * math.pi) / (2 * math.pi * n))
            a = 2.0 * np.cos((2 * math.pi * n * N - beta) / 2) ** 2
            arg = (math.pi + sgn * beta) / (2 * n)
            sin_arg = np.sin(arg)
            near = np.abs(sin_arg) < 1e-9
            sin_arg = np.where(near, 1e-9, sin_arg)
            cot = np.cos(arg) / sin_arg
            total = total + cot * _transition(kL * a)
    return -np.exp(-0.25j * math.pi) / (2 * n * np.sqrt(2 * math.pi * k)) * total


def _transition(X):
    """UTD transition function F(X) = 2 j sqrt(X) e^{jX} int_{sqrt X}^inf e^{-j t^2} dt (X >= 0)."""
    X = np.maximum(X, 0.0)
    sx = np.sqrt(X)
    S, C = fresnel(sx * math.sqrt(2 / math.pi))
    tail = math.sqrt(math.pi / 2) * ((0.5 - C) - 1j * (0.5 - S))
    return 2j * sx * np.exp(1j * X) * tail


# --- the forward model -------------------------------------------------------------


def _line_to_line(k, kappa, D, W, nodes=48):
    """(1/W) int int G(|r - r'|) dl dl' of two parallel lines of length W, distance D apart.

    = (1/W) int_{-W}^{W} (W - |v|) G(sqrt(D^2 + v^2)) dv: the line source of unit
    density received by a line-average receiver.

    Parameters
    ----------
    k, kappa : (f,) ndarray  propagating / evanescent wavenumbers (one is 0 per bin)
    D : (m,) ndarray of float  distances [m]
    W : float  line length [m]

    Returns
    -------
    (m, f) ndarray of complex
    """
    x, wq = np.polynomial.legendre.leggauss(nodes)
    v = 0.5 * W * (x + 1.0)  # nodes on [0, W]
    wv = 0.5 * W * wq * (W - v) * 2.0 / W  # symmetric in v: twice the half
    r = np.sqrt(np.asarray(D, dtype=float)[:, None] ** 2 + v[None, :] ** 2)  # (m, q)
    out = np.zeros((len(D), len(k)), dtype=complex)
    for j in range(nodes):
        out += wv[j] * _green_exact(k[None, :], kappa[None, :], r[:, j : j + 1])
    return out


class RayModel(ForwardModel):
    """Image-source model of the SH_n echoes (see the module notes).

    Parameters
    ----------
    scenario : Scenario
    directivity : bool
        False replaces the transmit pattern by its on-axis value and the receiver
        line factor by 1 (isotropic point source and receivers; for tests of the
        spreading law).
    """

    name = "ray"

    def __init__(self, scenario, *, directivity=True):
        self.use_directivity = bool(directivity)
        super().__init__(scenario)

    # -- set-up --------------------------------------------------------------------

    def _setup(self):
        sc = self.scenario
        tr = sc.transducer
        emat = tr.emat
        d = sc.plate.thickness
        cT = sc.material.shear_velocity
        n_mode = tr.mode.order
        f0 = tr.frequency
        self.dt = 1.0 / (16.0 * f0)
        self.n_samples = int(math.ceil(self.duration / self.dt)) + 1
        nfft = 1 << int(math.ceil(math.log2(2 * self.n_samples)))
        self._nfft = nfft
        f = np.fft.rfftfreq(nfft, self.dt)
        exc = self.burst.samples(self.dt)[1]
        spec = np.fft.rfft(exc, nfft)
        mag = np.abs(spec)
        kc = n_mode * math.pi / d
        kk = (2 * math.pi * f / cT) ** 2 - kc**2
        k_all = np.sqrt(np.maximum(kk, 0.0))
        kappa_all = np.sqrt(np.maximum(-kk, 0.0))

        # -- the direct wave and the calibration pulse (exact, near field included)
        band_dir = np.nonzero(mag > 1e-7 * mag.max())[0]
        kd, kap = k_all[band_dir], kappa_all[band_dir]
        # fmt: off
        ends, weights = emat.source_lines((0.0, 0.0), 0.0)
        xi = ends[:, 0, 0]
        s = emat.receiver_offset
        rx = np.array([-s, s, CALIBRATION_DISTANCE])
        # fmt: on
        dist = np.abs(rx[:, None] - xi[None, :])  # (3 receivers, lines)
        uniq, inv = np.unique(np.round(dist, 12), return_inverse=True)
        ll = _line_to_line(kd, kap, uniq, emat.aperture)  # (u, f)
        T = np.einsum("rl,rlf->rf", np.broadcast_to(weights, dist.shape), ll[inv.reshape(dist.shape)])
        U = np.zeros((3, len(f)), dtype=complex)
        U[:, band_dir] = spec[band_dir] * T
        traces = np.fft.irfft(U, nfft, axis=-1)
        direct = traces[:2, : self.n_samples]
        cal = traces[2]

        # calibration, exactly as FdtdModel: envelope peak at the calibration line
        near = (s + emat.length / 2) / self.group_velocity + self.burst.duration
        t_ref = max(3.0 * near, CALIBRATION_DISTANCE / self.group_velocity + 2.5 * self.burst.duration)
        t_ref = min(t_ref, self.duration)
        env = correlation_envelope(cal[: int(math.ceil(1.15 * t_ref / self.dt))], exc)
        i = int(np.argmax(env[: int(t_ref / self.dt)]))
        a3 = env[max(i - 1, 0) : i + 2]
        frac = 0.5 * (a3[0] - a3[2]) / (a3[0] - 2 * a3[1] + a3[2]) if len(a3) == 3 else 0.0
        self.calibration_delay = (i + frac) * self.dt - CALIBRATION_DISTANCE / self.group_velocity

        angles, self._ref_index = unique_angles(self.plan.angles)
        self.scale = 1.0 / float(np.max(np.abs(direct)))
        self._direct = direct * self.scale
        self.references = np.broadcast_to(self._direct, (len(angles), 2, self.n_samples)).copy()

        # -- echoes: propagating band, pattern factors per frequency
        band = np.nonzero((kk > 0) & (mag > 1e-4 * mag.max()))[0]
        self._band = band
        self._k = k_all[band]
        self._spec = spec[band] * self.scale
        self._on_axis = transmit_pattern(emat, np.ones(1), np.zeros(1), self._k)[0]
        # longest path with energy inside the window: the fastest group velocity of the band
        c_fast = cT * math.sqrt(max(1.0 - (kc / (2 * math.pi * f[band[-1]] / cT)) ** 2, 0.0)) if len(band) else cT
        self.max_length = c_fast * (self.duration + self.burst.duration)

        # -- geometry (static)
        self.walls = plate_walls(sc.plate, tr.mode, f0, cT)
        self._adjacency = self.walls.adjacency()
        self.ray_order = int(sc.simulation.ray_order)
        self.diffraction = bool(sc.simulation.ray_diffraction)
        dom = propagating_domain(sc.plate, tr.mode, f0, cT)
        inside = shapely.contains_xy(dom, self.plan.positions[:, 0], self.plan.positions[:, 1])
        if not np.all(inside):
            k = int(np.nonzero(~inside)[0][0])
            x, y = self.plan.positions[k] * 1e3
            raise SimulationError(
                f"the EMAT at ({x:.1f}, {y:.1f}) mm (frame {k}) sits on a wall-loss region below the "
                f"{tr.mode} cutoff thickness; the ray model needs it on propagating plate (move the path)"
            )

    # -- per frame -------------------------------------------------------------------

    def receivers(self, k):
        """(2, 2) receiver centres [m] of frame k, ``[minus, plus]``."""
        c = self.plan.positions[k]
        a = float(self.plan.angles[k])
        ax = np.array([math.cos(a), math.sin(a)])
        s = self.scenario.transducer.emat.receiver_offset
        return np.stack([c - s * ax, c + s * ax])

    def paths(self, k) -> Paths:
        """The echo paths of frame k (see :func:`trace_paths`)."""
        return trace_paths(self.walls, self.plan.positions[k], self.receivers(k), self.ray_order, self.max_length,
                           self.diffraction, self._adjacency)  # fmt: skip

    def path_spectra(self, paths, angle):
        """(p, f) transfer functions S(w) H_p(w) of each path on the echo band (scaled like the A-scans).

        Parameters
        ----------
        paths : Paths
        angle : float  wave-axis direction of the EMAT [rad]
        """
        k = self._k
        if len(paths) == 0:
            return np.zeros((0, len(k)), dtype=complex)
        emat = self.scenario.transducer.emat
        ax = np.array([math.cos(angle), math.sin(angle)])
        nr = np.array([-ax[1], ax[0]])
        L = paths.length
        if self.use_directivity:
            tx = transmit_pattern(emat, paths.departure @ ax, paths.departure @ nr, k)
            rx = np.sinc(k[None, :] * emat.aperture * (paths.arrival @ nr)[:, None] / (2 * math.pi))
        else:
            tx = np.broadcast_to(self._on_axis, (len(L), len(k)))
            rx = 1.0
        dif = paths.diffracted
        g = np.empty((len(L), len(k)), dtype=complex)
        spec_ = ~dif
        if spec_.any():
            g[spec_] = _green_far(k[None, :], L[spec_, None])
        if dif.any():
            rho_i = paths.rho_in[dif, None]
            rho_o = paths.rho_out[dif, None]
            n = (self.walls.vertex_angle[paths.vertex[dif]] / math.pi)[:, None]
            kL = k[None, :] * (rho_i * rho_o / (rho_i + rho_o))
            D = _utd_hard(n, paths.phi_out[dif, None], paths.phi_in[dif, None], kL, k[None, :])
            g[dif] = _green_far(k[None, :], rho_i) * D * np.exp(-1j * k[None, :] * rho_o) / np.sqrt(rho_o)
        return (paths.amplitude[:, None] * self._spec[None, :]) * tx * rx * g

    def echoes(self, k):
        """(2, n_samples) echo part of frame k (the A-scan minus its direct wave), scaled."""
        p = self.paths(k)
        out = np.zeros((2, self._nfft // 2 + 1), dtype=complex)
        if len(p):
            h = self.path_spectra(p, float(self.plan.angles[k]))
            for r in (0, 1):
                m = p.receiver == r
                if m.any():
                    out[r, self._band] = h[m].sum(axis=0)
        return np.fft.irfft(out, self._nfft, axis=-1)[:, : self.n_samples]

    def path_response(self, length, cos_departure=1.0, sin_arrival=0.0, angle=0.0):
        """(n_samples,) A-scan of one specular path of ``length`` [m] (for tests and studies).

        ``cos_departure`` is the cosine of the departure angle from the wave axis
        (its sine is taken positive), ``sin_arrival`` the sine of the arrival
        angle from the axis.
        """
        ax = np.array([math.cos(angle), math.sin(angle)])
        nr = np.array([-ax[1], ax[0]])
        c = float(cos_departure)
        sd = math.sqrt(max(1.0 - c * c, 0.0))
        sa = float(sin_arrival)
        ca = math.sqrt(max(1.0 - sa * sa, 0.0))
        one = np.ones(1)
        p = Paths(receiver=np.zeros(1, np.int64), length=np.array([float(length)]),
                  departure=(c * ax + sd * nr)[None, :], arrival=(ca * ax + sa * nr)[None, :],
                  order=one.astype(np.int64), amplitude=one, diffracted=np.zeros(1, bool),
                  vertex=-one.astype(np.int64), rho_in=one * np.nan, rho_out=one * np.nan,
                  phi_in=one * np.nan, phi_out=one * np.nan)  # fmt: skip
        out = np.zeros(self._nfft // 2 + 1, dtype=complex)
        out[self._band] = self.path_spectra(p, angle)[0]
        return np.fft.irfft(out, self._nfft)[: self.n_samples]

    def _simulate(self, k):
        return self._direct + self.echoes(k)
