"""Calibration of a scan file from its own shots (``gwmap calibrate DIR``).

Simulated scans get their chain delay from a calibration shot of the forward
model (:mod:`gwmap.simulate.calibration`); measured ones have none, so this
package measures, from the file's ``/references`` (direct-wave shots of the same
EMAT on a clear plate) and optionally from frames at a known distance from a
straight edge:

1. the chain delay of each ranger: the references against the EMAT's exact
   direct wave (:mod:`.model`, :mod:`.references`) give the chain's delay delta;
   the same model's calibration pulse gives what a delay-free chain would have,
   so ``calibration_delay_s`` = tau_model + delta (and the envelope ranger's
   likewise). An edge shot (:mod:`.edge`) measures it again on the long paths
   2 D -+ s and replaces it;
2. the shear velocity c_T, from the shape of the direct wave (the EMAT's lines
   10 mm to 70 mm from each receiver interfere with the wavenumber), and the group
   velocity: the SH_n physics of that c_T and the file's thickness, or, with an
   edge, the two receivers' path difference 2 s. Each is checked against the
   file's claims: a difference beyond ``warn_fraction`` (2 %) is a warning;
3. the receivers' balance: the plus channel's complex factor relative to the
   minus one (the direct waves at -s and +s are mirror images), which ranging
   divides out before it combines the receivers (:class:`gwmap.probe.ProbePhysics`).

Keys written into ``/metadata`` (SI; ``*_sigma*``: one standard deviation) and
``/probe``:

==================================  ====================================================
``calibration_delay_s``             the dispersion ranger's chain delay [s]
``calibration_delay_envelope_s``    the envelope ranger's [s]
``calibration_delay_sigma_s``       uncertainty of both [s] (the larger of the two)
``shear_velocity_m_s``              c_T measured [m/s] (``shear_velocity_sigma_m_s``)
``/probe group_velocity``           c_g [m/s] (``group_velocity_sigma_m_s`` in /metadata)
``channel_gain_plus``               |b| of the plus channel (``channel_gain_plus_sigma``)
``channel_phase_plus_rad``          arg b [rad], a lead > 0 (``channel_phase_plus_sigma_rad``)
``period_m``                        the EMAT period matched at the measured c_T [m], only when
                                    ``period_matched`` (the probe file gave no ``period_mm``)
``calibration_method``              ``"references"`` or ``"references+edge"``
``calibration_references``          reference rows fitted
``calibration_residual``            relative misfit of the references against the model
``calibration_edge_distance_m``     D of the edge frames (edge only)
``calibration_edge_frames``         the frames, as given (edge only)
``uncalibrated_shear_velocity_m_s`` the file's c_T before its first calibration
``uncalibrated_group_velocity_m_s`` the file's c_g before its first calibration
``uncalibrated_period_m``           the file's period before its first calibration (matched only)
==================================  ====================================================

The EMAT period: a file whose probe file gave ``transducer.period_mm`` holds the magnets'
period, and the fit keeps it. Without it the import wrote the mode's wavelength at the
guessed c_T and ``period_matched`` = True: the magnets are taken to be matched to the
plate, so the model's period is the wavelength at the c_T being fitted (a period held at
the guess would bias c_T: 1 % of c_T moves the matched period by 2 %) and the matched
period at the measured c_T is written back.
"""

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import GwmapError
from ..scans import ScanSet, read_header, read_scans, update_metadata
from .edge import EdgeFit, fit_edge
from .model import DirectWaveModel, ProbeSetup, probe_setup
from .references import ReferenceFit, check_references, fit_references

__all__ = ["Calibration", "calibrate_scans", "calibrate_file", "select_frames", "DirectWaveModel", "ProbeSetup",
           "probe_setup", "ReferenceFit", "fit_references", "EdgeFit", "fit_edge", "WARN_FRACTION"]  # fmt: skip

#: relative difference between a measured velocity and the file's (or the physics') that warns
WARN_FRACTION = 0.02
#: relative misfit of the references beyond which the EMAT model is doubted
WARN_RESIDUAL = 0.2


@dataclass(frozen=True)
class Calibration:
    """What ``gwmap calibrate`` measured (SI; sigma: one standard deviation).

    Attributes
    ----------
    chain_delay, chain_delay_envelope, chain_delay_sigma, chain_delay_envelope_sigma : float  [s]
    shear_velocity, shear_velocity_sigma, shear_velocity_claimed : float  [m/s]
    group_velocity, group_velocity_sigma, group_velocity_claimed : float  [m/s]
    group_velocity_physics : float  c_g of the measured c_T and the file's thickness [m/s]
    channel_gain, channel_gain_sigma : float
    channel_phase, channel_phase_sigma : float  [rad]
    references_delay, references_delay_envelope : float  the references' own estimates [s]
    references : ReferenceFit
    edge : EdgeFit or None
    edge_frames_text : str or None  the frame selection as the user gave it
    warnings : tuple of str  one line each
    period, period_claimed : float or None  the EMAT period matched at the measured c_T and
        the file's [m]; None when the file's period is the magnets' own (kept)
    """

    chain_delay: float
    chain_delay_envelope: float
    chain_delay_sigma: float
    chain_delay_envelope_sigma: float
    shear_velocity: float
    shear_velocity_sigma: float
    shear_velocity_claimed: float
    group_velocity: float
    group_velocity_sigma: float
    group_velocity_claimed: float
    group_velocity_physics: float
    channel_gain: float
    channel_gain_sigma: float
    channel_phase: float
    channel_phase_sigma: float
    references_delay: float
    references_delay_envelope: float
    references: ReferenceFit
    edge: Optional[EdgeFit] = None
    edge_frames_text: Optional[str] = None
    warnings: tuple = field(default_factory=tuple)
    period: Optional[float] = None
    period_claimed: Optional[float] = None

    @property
    def method(self) -> str:
        return "references+edge" if self.edge is not None else "references"

    def metadata(self, before=None) -> dict:
        """The ``/metadata`` updates (None: remove a stale key), given the metadata ``before``."""
        before = before or {}
        out = {
            "calibration_delay_s": self.chain_delay,
            "calibration_delay_envelope_s": self.chain_delay_envelope,
            "calibration_delay_sigma_s": max(self.chain_delay_sigma, self.chain_delay_envelope_sigma),
            "shear_velocity_m_s": self.shear_velocity,
            "shear_velocity_sigma_m_s": self.shear_velocity_sigma,
            "group_velocity_sigma_m_s": self.group_velocity_sigma,
            "channel_gain_plus": self.channel_gain,
            "channel_gain_plus_sigma": self.channel_gain_sigma,
            "channel_phase_plus_rad": self.channel_phase,
            "channel_phase_plus_sigma_rad": self.channel_phase_sigma,
            "calibration_method": self.method,
            "calibration_references": int(self.references.n_rows),
            "calibration_residual": self.references.residual,
            "calibration_edge_distance_m": None if self.edge is None else self.edge.distance,
            "calibration_edge_frames": None if self.edge is None else (self.edge_frames_text or "all"),
        }
        claims = [("uncalibrated_shear_velocity_m_s", self.shear_velocity_claimed),
                  ("uncalibrated_group_velocity_m_s", self.group_velocity_claimed)]  # fmt: skip
        if self.period is not None:
            out["period_m"] = self.period
            claims.append(("uncalibrated_period_m", self.period_claimed))
        # the claims the file came with are kept once, so a recalibration can be judged against them
        for key, value in claims:
            if key not in before:
                out[key] = value
        return out

    def probe(self) -> dict:
        """The ``/probe`` updates."""
        return {"group_velocity": self.group_velocity}


def select_frames(spec, n_frames) -> np.ndarray:
    """Frame numbers from a selection such as ``"0:10"``, ``"3"``, ``"0:4,9,12:"`` (0-based, stop exclusive).

    Raises
    ------
    GwmapError  naming --frames and the fix
    """
    fix = f"write e.g. 0:10 or 0,3,7 (0-based, stop exclusive; the file has frames 0..{n_frames - 1})"
    out = []
    for part in str(spec).split(","):
        part = part.strip()
        try:
            if ":" in part:
                a, b = part.split(":")
                lo, hi = int(a) if a.strip() else 0, int(b) if b.strip() else n_frames
            else:
                lo = int(part)
                hi = lo + 1
        except ValueError:
            raise GwmapError(f"--frames {spec!r}: {part!r} is not a frame number or range; {fix}") from None
        if lo < 0 or hi > n_frames or lo >= hi:
            raise GwmapError(f"--frames {spec!r}: {part!r} selects no frame of this file; {fix}")
        out.extend(range(lo, hi))
    return np.unique(np.array(out, dtype=np.int64))


def _relative(a, b):
    return abs(a / b - 1.0) if b else math.inf


def _warnings(cal_values, setup, residual, edge_c, warn_fraction):
    """One line per measured quantity that differs from the file's claim by more than warn_fraction."""
    cT, cT0, cg, cg0, cg_phys = cal_values
    pct = 100 * warn_fraction
    out = []
    if _relative(cT, cT0) > warn_fraction:
        out.append(f"measured shear velocity {cT:.1f} m/s differs from the file's shear_velocity_m_s {cT0:.1f} m/s "
                   f"by {100 * (cT / cT0 - 1):+.2f} % (more than {pct:g} %); check the material (the measured "
                   "value is written)")  # fmt: skip
    if _relative(cg, cg0) > warn_fraction:
        out.append(f"measured group velocity {cg:.1f} m/s differs from the file's /probe group_velocity {cg0:.1f} "
                   f"m/s by {100 * (cg / cg0 - 1):+.2f} % (more than {pct:g} %); the measured value is written")
    if edge_c is not None and _relative(edge_c, cg_phys) > warn_fraction:
        out.append(f"the edge shot's group velocity {edge_c:.1f} m/s differs from the SH{setup.mode_order} physics "
                   f"of the measured c_T and thickness_m {setup.thickness * 1e3:g} mm ({cg_phys:.1f} m/s) by "
                   f"{100 * (edge_c / cg_phys - 1):+.2f} %; near cutoff c_g follows the thickness almost 1:1, so "
                   "check thickness_m, the /probe frequency and --edge-mm")  # fmt: skip
    if residual > WARN_RESIDUAL:
        out.append(f"the references fit the EMAT model poorly (relative misfit {residual:.2f}); check magnet_rows, "
                   "period_m, aperture_m and receiver_offset, and that the references are direct-wave shots")
    return tuple(out)


def calibrate_scans(scans, edge_distance=None, edge_frames=None, warn_fraction=WARN_FRACTION, where="scans",
                    edge_frames_text=None) -> Calibration:  # fmt: skip
    """Measure chain delay, velocities and channel balance of a scan set (see the module docstring).

    Parameters
    ----------
    scans : ScanSet or ScanHeader  a header suffices without an edge
    edge_distance : float or None  D [m] of the edge frames
    edge_frames : (k,) array of int or None  frames with the edge at D (default: every frame)
    warn_fraction : float  relative velocity difference that warns
    where : str  the file, for messages
    edge_frames_text : str or None  the selection as given, kept in the metadata

    Returns
    -------
    Calibration
    """
    header = scans.header if isinstance(scans, ScanSet) else scans
    check_references(header.references, where)
    setup = probe_setup(header, where)
    model = DirectWaveModel(setup)
    ref = fit_references(model, header.references, where)
    cT = ref.shear_velocity
    cg_phys = setup.group_velocity(cT)
    tau_m, tau_env_m = model.chain_delays(cT, cg_phys)
    # tau_model depends on c_T too: its uncertainty and covariance with delta carried over
    h = 1e-3 * cT
    slope = (model.chain_delays(cT + h, cg_phys)[0] - tau_m) / h
    var = ref.delay_sigma**2 + (slope * ref.shear_velocity_sigma) ** 2 + 2 * slope * ref.shear_velocity_delay_covariance
    ref_sigma = math.sqrt(max(var, ref.delay_sigma**2))
    hc = 1e-3 * cT
    dcg = (setup.group_velocity(cT + hc) - setup.group_velocity(cT - hc)) / (2 * hc)
    delay, delay_env = tau_m + ref.delay, tau_env_m + ref.delay
    delay_sig = delay_env_sig = ref_sigma
    cg, cg_sig = cg_phys, abs(dcg) * ref.shear_velocity_sigma
    edge = None
    if edge_distance is not None:
        if not isinstance(scans, ScanSet):
            raise GwmapError("an edge calibration needs the frames: pass the ScanSet, not its header")
        frames = np.arange(scans.n_frames) if edge_frames is None else np.asarray(edge_frames, np.int64)
        if len(frames) == 0:
            raise GwmapError(f"{where}: no frames to calibrate on the edge; give --frames with the edge in view")
        edge = fit_edge(scans, edge_distance, frames, replace(setup, emat=setup.emat_at(cT)), cT, delay, delay_env,
                        ref_sigma)  # fmt: skip
        delay, delay_sig = edge.delay, edge.delay_sigma
        delay_env, delay_env_sig = edge.delay_envelope, edge.delay_envelope_sigma
        cg, cg_sig = edge.group_velocity, edge.group_velocity_sigma
    b = ref.balance
    warns = _warnings((cT, setup.shear_velocity, cg, header.group_velocity, cg_phys), setup, ref.residual,
                      None if edge is None else edge.group_velocity, warn_fraction)  # fmt: skip
    return Calibration(
        chain_delay=float(delay), chain_delay_envelope=float(delay_env), chain_delay_sigma=float(delay_sig),
        chain_delay_envelope_sigma=float(delay_env_sig), shear_velocity=cT,
        shear_velocity_sigma=ref.shear_velocity_sigma, shear_velocity_claimed=setup.shear_velocity,
        group_velocity=float(cg), group_velocity_sigma=float(cg_sig), group_velocity_claimed=header.group_velocity,
        group_velocity_physics=cg_phys, channel_gain=abs(b), channel_gain_sigma=ref.gain_sigma,
        channel_phase=float(np.angle(b)), channel_phase_sigma=ref.phase_sigma, references_delay=tau_m + ref.delay,
        references_delay_envelope=tau_env_m + ref.delay, references=ref, edge=edge, edge_frames_text=edge_frames_text,
        warnings=warns, period=setup.emat_at(cT).period if setup.period_matched else None,
        period_claimed=setup.emat.period if setup.period_matched else None,
    )  # fmt: skip


def calibrate_file(path, edge_distance=None, edge_frames=None, warn_fraction=WARN_FRACTION, write=True):
    """Calibrate a scans file and write the results into its metadata (atomically).

    Parameters
    ----------
    path : str or Path  the scans file
    edge_distance : float or None  D [m] of the edge frames
    edge_frames : str or None  frame selection (:func:`select_frames`; default with an edge: every frame)
    warn_fraction : float
    write : bool  False: measure only

    Returns
    -------
    Calibration

    Raises
    ------
    GwmapError  the file cannot be read or calibrated (it is then unchanged)
    """
    path = Path(path)
    if edge_frames is not None and edge_distance is None:
        raise GwmapError("--frames selects the edge frames; give --edge-mm too (the references need no frames)")
    where = str(path)
    if edge_distance is None:
        header = read_header(path)
        cal = calibrate_scans(header, warn_fraction=warn_fraction, where=where)
    else:
        scans = read_scans(path)
        header = scans.header
        frames = None if edge_frames is None else select_frames(edge_frames, scans.n_frames)
        cal = calibrate_scans(scans, edge_distance, frames, warn_fraction, where, edge_frames)
    if write:
        update_metadata(path, cal.metadata(header.metadata), cal.probe())
    return cal
