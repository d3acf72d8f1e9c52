"""Classify each SH1 echo by the SH0 echo at the same range and bearing.

Physics (scalar plate model, DESIGN.md section 3; :mod:`gwmap.physics.steps`):

* an edge or a hole reflects every mode fully: ``|R1| = |R0| = 1``;
* a region thinner than the SH1 cutoff thickness ``d_c = c_T / (2 f)`` reflects
  SH1 fully (``|R1| = 1``) but SH0 only partly, ``R0 = (d1 - d2) / (d1 + d2)``
  at every angle of incidence;
* a shallow region (``d2 > d_c``) reflects both partly (10 -> 8.5 mm: 0.20, 0.08);
* an attachment (``d2 > d1``) reflects both partly, with the opposite sign
  (10 -> 20 mm: -0.45, -0.33).

The same PPM period p sets the wavelength of both excitations (SH1 at
227 kHz and SH0 at c_T / p), so the beam, the spreading and the diffraction
of a finite reflector are alike for both: the ratio of the two modes' echoes
(each relative to its own direct wave) at the same range and bearing cancels
the geometry and is ``rho = |R0| / |R1|`` up to one constant of the set-up, the
two excitations' relative sensitivity ``kappa`` (an edge's ratio, measured on
the scan set's own edge echoes: :func:`mode_sensitivity`). The SH1 strength
``s1 = |R1| g`` relative to a straight free edge at the same range (``g <= 1``
the reflector's geometry factor) comes from the SH1 echoes' own
``A sqrt(2 R)`` (cylindrical spreading) on the edge class
(:func:`edge_reference`). Constants (derived, not fitted):

* :data:`EDGE_RATIO` 0.65: above it both modes reflect alike: an edge, a hole
  or an attachment (an attachment that reflects SH1 with ``|R1| >= 0.5`` is
  thicker than 25 mm for a 10 mm plate and has ``rho >= 0.78``); below it lie
  deep regions down to ``d1 (1 - 0.65) / 1.65 = 0.21 d1`` remaining. Physics
  leaves it anywhere in (0.67, 0.78) for regions down to 2 mm; the tune split
  (seeds 1000-1005) moved it to 0.65: 0.7 flagged edges whose echoes interfere
  with a shallow region's (rho 0.69, 5 false regions against 3 at 0.6 and 0.65).
* :data:`DEEP_STRENGTH` 0.5: half an edge's echo (-6 dB). Below cutoff
  ``|R1| = 1``; above, ``|R1| < 0.5`` once the region is 0.4 mm thicker than
  d_c (7.45 mm for 10 mm steel at 227 kHz: ``|R1| = 0.47`` at 7.5 mm).
* :data:`MAX_STRENGTH` 1.4 (+3 dB over the median edge): no single step reflects
  more than an edge (``|R1| <= 1``, and ``T12 T21 <= 1`` through a region), so a
  stronger echo is several reflectors within one pulse; its ratio says nothing.
* the lowest ratio of a region below cutoff, ``R0(d_c) = (d1 - d_c) / (d1 + d_c)``
  (0.173 for 10 mm at 227 kHz), times :data:`RATIO_MARGIN` 0.75: an echo that SH1
  sees fully and SH0 (nearly) not at all is no thickness step (a region that thin
  in SH0's eyes is thicker than d_c and passes SH1); it stays unclassified.

Unclassified echoes stay in the edge map as they were mapped.
"""

from dataclasses import dataclass
import math

import numpy as np

from ..estimation import ranging_config
from ..ranging import iter_blocks

__all__ = ["EDGE", "WALL_LOSS", "PARTIAL", "UNCLASSIFIED", "CLASS_NAMES", "EDGE_RATIO", "DEEP_STRENGTH", "MAX_STRENGTH",
           "RATIO_MARGIN",
           "EchoClasses", "compact_factor", "mode_amplitudes", "mode_sensitivity", "edge_reference", "classify_echoes", "sh0_thickness"]

#: echo classes (int8 codes)
UNCLASSIFIED, EDGE, WALL_LOSS, PARTIAL = 0, 1, 2, 3
CLASS_NAMES = {UNCLASSIFIED: "unclassified", EDGE: "edge", WALL_LOSS: "wall_loss", PARTIAL: "partial"}
#: mode ratio rho = |R0| / |R1| above which a reflector is an edge, hole or attachment
EDGE_RATIO = 0.65
#: SH1 strength |R1| relative to a straight edge above which SH1 is reflected fully
DEEP_STRENGTH = 0.5
#: strongest SH1 echo, relative to a straight edge, that one reflector explains
MAX_STRENGTH = 1.4
#: fraction of R0(d_c), the lowest ratio a region below cutoff gives, still accepted
RATIO_MARGIN = 0.75
#: echoes used to measure kappa and the edge reference; fewer: kappa 1 and the
#: strongest echo's reference
MIN_EDGE_ECHOES = 5


@dataclass(frozen=True)
class EchoClasses:
    """Class of every SH1 echo (columnar, aligned with the SH1 ``Echoes``).

    Attributes
    ----------
    label : (k,) ndarray of int8  EDGE, WALL_LOSS, PARTIAL or UNCLASSIFIED
    ratio : (k,) ndarray of float  rho = (A0 / A1) / kappa [-] (NaN: unclassified)
    strength : (k,) ndarray of float  s1 = A1 sqrt(2 R) / C [-]
    thickness : (k,) ndarray of float  remaining thickness from rho,
        ``d1 (1 - rho) / (1 + rho)`` [m], for WALL_LOSS echoes (NaN otherwise)
    kappa : float  the edges' mode ratio A0 / A1
    reference : float  C, a straight edge's A1 sqrt(2 R) [sqrt(m)]
    """

    label: np.ndarray
    ratio: np.ndarray
    strength: np.ndarray
    thickness: np.ndarray
    kappa: float
    reference: float

    def counts(self) -> dict:
        """Echoes per class name."""
        return {name: int(np.sum(self.label == code)) for code, name in CLASS_NAMES.items()}


def mode_amplitudes(echoes, scans0, probe0, config, tolerance, max_width=0.3):
    """The second excitation's envelope at each primary echo's frame, side and range.

    Parameters
    ----------
    echoes : Echoes  (k echoes) of the primary excitation
    scans0 : ScanSet  the second excitation's scans (the same frames in the same order)
    probe0 : ProbePhysics  of ``scans0``
    config : MappingConfig  (its ranging method)
    tolerance : float  half-width [m] of the range window searched
    max_width : float  widest region [m] whose far face is looked for

    Returns
    -------
    a0 : (k,) ndarray of float  peak of the side-separated envelope within
        ``|R' - R| <= tolerance``, relative to the frame's direct wave (NaN: outside
        the second excitation's window)
    width : (k,) ndarray of float  distance [m] from there to the far-face echo
        (:func:`_far_face`; NaN: none)
    """
    rc = ranging_config(probe0, config)
    h0 = scans0.header
    s = h0.receiver_offset
    out = np.full(len(echoes), np.nan)
    width = np.full(len(echoes), np.nan)
    # the compressed SH0 pulse is about its burst long in path, N lambda: a far face closer
    # than half that merges with the near one
    far_gap = 0.5 * h0.group_velocity * len(h0.excitation) * h0.dt
    by_frame = np.argsort(echoes.frame, kind="stable")
    frames_sorted = echoes.frame[by_frame]
    for x, b in iter_blocks(scans0, rc.method, directional=rc.directional, probe=probe0):
        lo, hi = np.searchsorted(frames_sorted, [b.frames[0], b.frames[-1] + 1])
        for q in by_frame[lo:hi]:
            path = 2 * echoes.range[q] - s
            if path + 2 * tolerance > probe0.max_path:
                continue
            sel = np.abs(x - path) <= 2 * tolerance
            j = int(echoes.frame[q] - b.frames[0])
            if np.any(sel):
                row = b.envelope[j, int(echoes.side[q] > 0)]
                near = float(row[sel].max())
                out[q] = near / float(b.ref_peak[j])
                width[q] = _far_face(row, x, path, near, far_gap, max_width)
    return out, width


def _far_face(row, x, path, near, gap, max_width):
    """Width [m] of a region from the SH0 echo of its far face: the first envelope peak
    at least ``gap`` behind the near face's path ``path`` and as strong as half the near
    face's (SH0 crosses the region: T01 R T10 = (1 + R0) R0 (1 - R0), about R0); NaN: none."""
    sel = (x >= path + gap) & (x <= path + 2 * max_width)
    idx = np.nonzero(sel)[0]
    if len(idx) < 3:
        return math.nan
    e = row[idx]
    peak = (e[1:-1] >= e[:-2]) & (e[1:-1] > e[2:]) & (e[1:-1] >= 0.5 * near) & (e[1:-1] <= 2.0 * near)
    k = np.nonzero(peak)[0]
    return float(0.5 * (x[idx[k[0] + 1]] - path)) if len(k) else math.nan


def mode_sensitivity(raw_ratio) -> float:
    """kappa: the two excitations' ratio on a full reflector, from the scan set's own echoes.

    Edges and holes are the strongest cluster of ratios: the median of the ratios
    above ``EDGE_RATIO`` times their 90th percentile (1.0 with fewer than
    :data:`MIN_EDGE_ECHOES` echoes).

    Parameters
    ----------
    raw_ratio : (k,) ndarray of float  A0 / A1 per echo (NaN ignored)
    """
    r = np.asarray(raw_ratio, dtype=float)
    r = r[np.isfinite(r) & (r > 0)]
    if len(r) < MIN_EDGE_ECHOES:
        return 1.0
    top = r[r >= EDGE_RATIO * np.quantile(r, 0.9)]
    return float(np.median(top)) if len(top) >= MIN_EDGE_ECHOES else 1.0


def edge_reference(amplitude, ranges, is_edge) -> float:
    """C: a straight edge's ``A sqrt(2 R)`` (cylindrical spreading), the median over
    the edge-class echoes (the largest over all echoes with too few edges).

    Parameters
    ----------
    amplitude : (k,) ndarray of float  A1 relative to the direct wave
    ranges : (k,) ndarray of float  R [m]
    is_edge : (k,) ndarray of bool
    """
    v = np.asarray(amplitude, dtype=float) * np.sqrt(2 * np.asarray(ranges, dtype=float))
    e = v[np.asarray(is_edge, bool) & np.isfinite(v)]
    if len(e) >= MIN_EDGE_ECHOES:
        return float(np.median(e))
    v = v[np.isfinite(v)]
    return float(v.max()) if len(v) else 1.0


def sh0_thickness(ratio, plate_thickness):
    """Remaining thickness [m] of a region below cutoff from its SH0 ratio rho = |R0|:
    ``d2 = d1 (1 - rho) / (1 + rho)`` (inverting R0 = (d1 - d2) / (d1 + d2)).

    Parameters
    ----------
    ratio : array_like of float  rho [-], clipped to [0, 1]
    plate_thickness : float  d1 [m]
    """
    r = np.clip(np.asarray(ratio, dtype=float), 0.0, 1.0)
    return plate_thickness * (1.0 - r) / (1.0 + r)


def compact_factor(ranges, radius):
    """``g = sqrt(a / (a + R))``: a convex region of radius a returns this share of a
    straight edge's echo at range R (the reflected ray tube of a cylinder at normal
    incidence, ``1 / rho_r = 1 / R + 2 / a``, over the image source's ``1 / (2 R)``).

    Parameters
    ----------
    ranges : array_like of float  R [m];  radius : float  a [m]
    """
    r = np.asarray(ranges, dtype=float)
    return np.sqrt(radius / (radius + np.maximum(r, 0.0)))


def classify_echoes(echoes, a0, plate_thickness, cutoff_thickness, max_range=math.inf, spectrum=None) -> EchoClasses:
    """Edge, wall loss or partial reflector for each primary (SH1) echo.

    Parameters
    ----------
    echoes : Echoes  (k echoes) of SH1
    a0 : (k,) ndarray of float  SH0 amplitude at the same frame, side and range
        (:func:`mode_amplitudes`; NaN: not measured)
    plate_thickness : float  d1 [m]
    cutoff_thickness : float  SH1's d_c at the primary frequency [m] (the bound of
        a flagged region's thickness)
    max_range : float  echoes farther [m] are left unclassified (their pulse
        reaches past the SH1 window)
    spectrum : Spectrum or None  the echoes' sub-band ratios
        (:mod:`gwmap.wall_loss.spectrum`). With it, an echo the mode ratio calls
        thinner than an edge is wall loss where its band says below cutoff
        throughout, and as weak as the smallest region detected (2 lambda across,
        :func:`compact_factor` at radius lambda) allows; partial where the band
        says shallow (unless stronger than MAX_STRENGTH); unclassified where it rises
        with f as no step does. Where the band cannot tell, the strength rule of the
        module notes applies (wall loss from DEEP_STRENGTH to MAX_STRENGTH, partial
        below it).

    Returns
    -------
    EchoClasses
    """
    a1 = np.asarray(echoes.amplitude, dtype=float)
    R = np.asarray(echoes.range, dtype=float)
    a0 = np.asarray(a0, dtype=float)
    ok = np.isfinite(a0) & (a1 > 0) & (R <= max_range)
    raw = np.where(ok, a0 / np.where(a1 > 0, a1, 1.0), np.nan)
    kappa = mode_sensitivity(raw)
    ratio = raw / kappa
    edge = ok & (ratio >= EDGE_RATIO)
    ref = edge_reference(a1, R, edge)
    strength = np.where(ok, a1 * np.sqrt(2 * R) / ref, np.nan)
    label = np.full(len(a1), UNCLASSIFIED, np.int8)
    label[edge] = EDGE
    low = ok & ~edge
    rho_min = RATIO_MARGIN * (plate_thickness - cutoff_thickness) / (plate_thickness + cutoff_thickness)
    by_band = np.full(len(a1), np.nan)
    floor = np.full(len(a1), DEEP_STRENGTH)
    if spectrum is not None:
        by_band[low] = spectrum.deep(ratio, edge)[low]
        floor = np.where(by_band == 1.0, DEEP_STRENGTH * compact_factor(R, spectrum.wavelength), floor)
    strong = (strength >= floor) & (strength <= MAX_STRENGTH) & (ratio >= rho_min)
    label[low & strong & (by_band != 0.0) & (by_band != -1.0)] = WALL_LOSS
    # a shallow verdict never outweighs an echo stronger than one reflector gives
    weak = (strength < floor) | ((by_band == 0.0) & (strength <= MAX_STRENGTH))
    label[low & weak & (by_band != -1.0)] = PARTIAL
    thick = np.where(label == WALL_LOSS, np.minimum(sh0_thickness(ratio, plate_thickness), cutoff_thickness), np.nan)
    return EchoClasses(label, ratio, strength, thick, kappa, ref)
