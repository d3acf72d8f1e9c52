"""The wall-loss layer (issue 12): tell corrosion from edges with a second excitation.

:func:`map_wall_loss` takes the primary (SH1) map result and the scans of the
second excitation (SH0 at the same EMAT period) and returns

* the class of every SH1 echo (:mod:`gwmap.wall_loss.classify`): edge (both
  modes reflect fully: edges, holes, attachments), wall loss (SH1 fully, SH0
  partly: thinner than SH1's cutoff thickness) or partial (SH1 partly: shallow
  loss or a weak attachment);
* the edge map without what the wall-loss and partial echoes painted, so
  wall-loss boundaries and shallow partial reflectors are not edges;
* the ``wall_loss`` layer (:mod:`gwmap.wall_loss.layer`): regions filled from
  their mapped boundaries, each with a remaining-thickness estimate.
"""

from dataclasses import dataclass
from functools import partial
import math

import numpy as np

from ..errors import GwmapError
from ..estimation import ranging_config
from ..physics import cutoff_thickness as physics_cutoff_thickness
from ..probe import ProbePhysics
from .classify import (CLASS_NAMES, DEEP_STRENGTH, EDGE, EDGE_RATIO, PARTIAL, UNCLASSIFIED, WALL_LOSS, EchoClasses,
                       classify_echoes, mode_amplitudes, sh0_thickness)  # fmt: skip
from .spectrum import Spectrum, spectral_ratios
from .layer import OCCUPIED_P, WallLossLayer, WallLossRegion, edge_map, fill_regions, wall_loss_layer

__all__ = ["WallLossResult", "map_wall_loss", "cutoff_thickness", "EchoClasses", "WallLossLayer", "WallLossRegion",
           "classify_echoes", "mode_amplitudes", "sh0_thickness", "fill_regions", "wall_loss_layer", "edge_map", "EDGE", "WALL_LOSS",
           "PARTIAL", "UNCLASSIFIED", "CLASS_NAMES", "EDGE_RATIO", "DEEP_STRENGTH", "OCCUPIED_P"]  # fmt: skip


@dataclass(frozen=True)
class WallLossResult:
    """The wall-loss step's output.

    Attributes
    ----------
    edges : OccupancyMap  the edge map: the primary map less what wall-loss and partial
        echoes put there (:func:`edge_map`)
    layer : WallLossLayer
    excitation : str  the second excitation's name
    """

    edges: object
    layer: WallLossLayer
    excitation: str


def cutoff_thickness(mode_order, frequency, shear_velocity) -> float:
    """d_c = n c_T / (2 f) [m]: below it SH_n cannot propagate at f [Hz]
    (:func:`gwmap.physics.cutoff_thickness` for the mode order ``n``)."""
    return float(physics_cutoff_thickness(f"SH{int(mode_order)}", frequency, shear_velocity))


def map_wall_loss(result, scans0, config, excitation="SH0", scans1=None) -> WallLossResult:
    """Classify the primary echoes by the second excitation and build the wall-loss layer.

    Parameters
    ----------
    result : gwmap.pipeline.MapResult  of the primary (SH1) excitation (``estimates``,
        ``probe``, ``occupancy`` set)
    scans0 : ScanSet  the second excitation's scans, the same frames in the same order
    config : MappingConfig
    excitation : str  its name (for the outputs)
    scans1 : ScanSet or None  the primary scans ``result`` mapped: their sub-bands tell
        deep from shallow (:mod:`gwmap.wall_loss.spectrum`); None: the strength alone

    Returns
    -------
    WallLossResult
    """
    est, probe = result.estimates, result.probe
    if est is None or probe is None:
        raise GwmapError("map_wall_loss needs a MapResult with estimates and probe (from gwmap.pipeline.map_scans)")
    if probe.thickness is None or probe.shear_velocity is None or probe.mode_order is None or probe.mode_order < 1:
        raise GwmapError("the wall-loss layer needs the primary scans' metadata thickness_m, shear_velocity_m_s and an SH_n mode, n >= 1")
    probe0 = ProbePhysics.from_header(scans0.header)
    d1 = probe.thickness
    dc = cutoff_thickness(probe.mode_order, probe.frequency, probe.shear_velocity)
    lam = 2 * math.pi / probe.carrier_wavenumber if probe.carrier_wavenumber else probe.shear_velocity / probe.frequency
    a0, width = mode_amplitudes(est.echoes, scans0, probe0, config, 0.25 * lam)
    # a pulse closer than half its length to the end of the SH1 window is cut off there
    h0 = scans0.header
    half_pulse = 0.25 * lam * len(h0.excitation) * h0.dt * h0.frequency  # N lambda / 4 in range
    spectrum = None
    # the sub-bands' echoes keep their range only where ranging undoes the dispersion (the
    # envelope method would move them by their group velocities, tens of mm)
    if scans1 is not None and ranging_config(probe, config).method == "dispersion":
        h, bands = spectral_ratios(est.echoes, scans1, probe, config, 0.25 * lam)
        if bands is not None:
            spectrum = Spectrum(h, bands, d1, probe.frequency, probe.shear_velocity, lam, probe.mode_order)
    classes = classify_echoes(est.echoes, a0, d1, dc, max_range=result.max_range - half_pulse, spectrum=spectrum)
    grid = result.occupancy.grid
    pos, ang = result_positions(result, scans0)
    bound = None if spectrum is None else partial(spectrum.bound, edge=classes.label == EDGE)
    layer = wall_loss_layer(est, classes, pos, ang, config, grid, dc, lam, width, bound=bound, occupancy=result.occupancy)
    return WallLossResult(layer.edges, layer, excitation)


def result_positions(result, scans0):
    """EMAT positions (n, 2) [m] and wave-axis angles (n,) [rad] of the frames (the
    second excitation's scans hold the same poses)."""
    return np.asarray(scans0.probe_positions, float), np.asarray(scans0.probe_angles, float)
