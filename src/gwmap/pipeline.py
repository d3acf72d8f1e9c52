"""simulate -> range -> map -> evaluate -> export, composed once.

``gwmap run``, ``gwmap map`` and ``gwmap demo`` call these functions; the CLI
holds no logic of its own.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path
import time

import numpy as np

from . import __version__
from .errors import GwmapError, ScenarioError
from .evaluate import edge_metrics, range_detection_rate, range_fit_nmse, reference_ranges
from .export import write_nav2, write_npz
from .io import atomic_write_text
from .mapping.sensor_model import SENSOR_MODELS, beam_half_angle, build_map
from .physics import PPMEmat, wavenumber
from .ranging import RangingConfig, range_scans, receiver_delays
from .scans import read_scans
from .scenario import parse_scenario
from .settings import mapping_config

__all__ = ["MapResult", "map_scans", "evaluate", "write_map_outputs", "run", "map_directory", "METRIC_KEYS", "on_axis_ranges", "axis_confirmed"]

#: keys every metrics.json has (null where they cannot be computed)
METRIC_KEYS = (
    "range_fit_nmse",
    "range_detection_rate",
    "range_fit_nmse_first_echo",
    "range_detection_rate_first_echo",
    "range_fit_nmse_axis",
    "range_detection_rate_axis",
    "edge_precision",
    "edge_recall",
    "edge_f1",
    "edge_tolerance_mm",
    "chamfer_mm",
    "n_scans",
    "n_echoes",
    "resolution_mm",
    "model",
    "wall_time_s",
    "gwmap_version",
)


@dataclass(frozen=True)
class MapResult:
    """Echoes and the occupancy map of a scan set, with the time mapping took [s].

    ``delays`` (k,) is each echo's inter-receiver delay [m] (NaN: unmeasured);
    ``on_axis`` (n_frames, 2) the on-axis range estimate [m] per frame and side
    [minus, plus] (NaN: abstained), see :func:`on_axis_ranges`.
    """

    echoes: object
    occupancy: object
    mapping_time: float
    directivity: object
    max_range: float
    half_beam: float
    delays: object = None
    on_axis: object = None


def _directivity(scans, scenario):
    """Normalised transmit directivity D(a) of the scan set's EMAT."""
    if scenario is not None:
        tr = scenario.transducer
        k = wavenumber(tr.mode, tr.frequency, scenario.plate.thickness, scenario.material.shear_velocity)
        emat = tr.emat
        return lambda a: emat.directivity(a, k)
    meta = scans.header.metadata
    try:
        emat = PPMEmat(int(meta["magnet_rows"]), float(meta["period_m"]), float(meta["aperture_m"]), scans.header.receiver_offset)
        k = 2 * math.pi / float(meta["period_m"])
        return lambda a: emat.directivity(a, k)
    except (KeyError, ValueError, TypeError):
        # no EMAT description: a cosine-squared beam of 45 deg half-power width
        hp = math.radians(45.0) / 2
        q = math.log(0.5) / (2 * math.log(math.cos(hp)))
        return lambda a: np.maximum(np.cos(np.clip(a, 0, math.pi / 2)), 0) ** (2 * q) * (np.asarray(a) <= math.pi / 2)


def map_scans(scans, scenario=None) -> MapResult:
    """Range every frame and build the occupancy map (the true plate is never used).

    Parameters
    ----------
    scans : ScanSet
    scenario : Scenario or None  supplies mapping parameters and the EMAT; defaults otherwise
    """
    t0 = time.perf_counter()
    mp = scenario.mapping if scenario is not None else mapping_config()
    ranging = RangingConfig(method=mp.ranging, threshold=mp.threshold, max_echoes=max(4, mp.max_echoes))
    if ranging.method == "dispersion" and "thickness_m" not in scans.header.metadata:
        ranging = RangingConfig("envelope", ranging.threshold, ranging.max_echoes, directional=False)
    echoes = range_scans(scans, ranging)
    h = scans.header
    max_range = 0.5 * (h.group_velocity * (h.t0 + h.n_samples * h.dt) + h.receiver_offset)
    cls = SENSOR_MODELS[mp.sensor_model]
    arc = mp.arc_width if mp.arc_width else 1.5 * mp.resolution
    model = cls(p_occupied=mp.p_occupied, p_free=mp.p_free, arc_width=arc, min_directivity=mp.min_directivity, clamp=mp.clamp)
    directivity = _directivity(scans, scenario)
    half_beam = beam_half_angle(directivity, mp.min_directivity)
    delays = receiver_delays(scans, echoes)
    occ = build_map(echoes, scans.probe_positions, scans.probe_angles, directivity, model, mp.resolution, max_range,
                    max_echoes=mp.max_echoes, poses=scans.poses, delays=delays, receiver_offset=scans.header.receiver_offset)  # fmt: skip
    on_axis = on_axis_ranges(echoes, delays, scans, half_beam)
    return MapResult(echoes, occ, time.perf_counter() - t0, directivity, max_range, half_beam, delays, on_axis)


#: largest bearing offset [rad] still taken as on the axis (see :func:`on_axis_ranges`)
ON_AXIS_TOLERANCE = math.radians(8.0)
#: smallest axis-to-motion angle [rad] at which the range rate resolves the bearing to first order
RANGE_RATE_SENSITIVE = math.radians(20.0)


def on_axis_ranges(echoes, delays, scans, half_beam, tolerance=ON_AXIS_TOLERANCE, sensitive=RANGE_RATE_SENSITIVE):
    """The on-axis range estimate: each side's first echo, kept only where the
    data place its reflector on the wave axis (NaN elsewhere: abstain).

    ``ref`` of ``range_fit_nmse`` is the distance along the axis to the first
    boundary; an echo is an estimate of it only when its reflector lies on the
    axis. Where the axis meets an edge obliquely no specular echo comes from
    that point and the first echo is a corner or a farther feature off the
    axis (DESIGN.md section 3, "Wide beam"). Two independent measures of the
    reflector's bearing theta from the axis are used:

    * the inter-receiver delay Delta = 2 s cos(theta) (:func:`gwmap.ranging.pair_delays`;
      exactly 2 s on the axis): on-axis when 2 s - Delta <= 2 s (1 - cos(tolerance));
    * the range rate along a straight run, dR/ds = -cos(beta) with beta the
      angle between the motion and the reflector
      (:func:`gwmap.mapping.sensor_model.bearing_windows`): on-axis when the
      fitted window of the bearing offset holds 0.

    Both are second order in theta where the axis points along the motion
    (cos is flat at 0), the range rate is first order where the axis is at
    ``sensitive`` or more from the motion, the delay never is. So: where the
    axis is within ``sensitive`` of the motion the delay decides alone; else
    the echo is kept when the range rate puts it on the axis and the delay
    does not put it off, or the delay puts it on and the range rate agrees.
    Only the first echo of a side is a candidate: a later echo that passes the
    test may be a multiple along the axis (on the axis too, but not the first
    boundary), so a side whose first echo fails abstains.

    Parameters
    ----------
    echoes : Echoes  (k echoes)
    delays : (k,) ndarray of float  inter-receiver delay of each echo [m], NaN: unmeasured
    scans : ScanSet  poses, axis angles and receiver offset s
    half_beam : float  half-angle of the beam [rad]
    tolerance : float  largest bearing offset [rad] still taken as on the axis;
        8 deg is 0.8 mm of delay at s = 40 mm, about 4 times the delay's scatter
        on clean on-axis echoes in the full-wave scans
    sensitive : float  smallest angle [rad] between the axis and the motion at
        which the range rate resolves the bearing to first order

    Returns
    -------
    (n_frames, 2) ndarray of float  range [m], columns [minus, plus] side
    """
    s = scans.header.receiver_offset
    first = echoes.first_ranges()
    delay = np.full(first.shape, np.nan)
    m = echoes.order == 0
    delay[echoes.frame[m], (echoes.side[m] > 0).astype(int)] = np.asarray(delays, dtype=float)[m]
    measured = np.isfinite(delay)
    near = np.abs(np.where(measured, delay, 0.0) - 2 * s) <= 2 * s * (1 - math.cos(tolerance))
    dl_on = measured & near
    dl_off = measured & ~near
    rr_on = np.isfinite(axis_confirmed(first, scans, half_beam))
    offset = np.abs(np.sin(np.asarray(scans.probe_angles) - np.asarray(scans.poses)[:, 2]))
    steer = (offset >= math.sin(sensitive))[:, None]
    keep = (dl_on & ~steer) | (steer & rr_on & ~dl_off)
    return np.where(keep & np.isfinite(first), first, np.nan)


def axis_confirmed(first, scans, half_beam):
    """First-echo ranges kept only where the range rate along the path puts the
    reflector on the wave axis (NaN elsewhere): the on-axis range estimate.

    Parameters
    ----------
    first : (n, 2) ndarray  first-echo range per frame, [minus, plus] side [m]
    scans : ScanSet
    half_beam : float  half-angle of the beam [rad]
    """
    from .mapping.sensor_model import bearing_windows

    cnt = np.isfinite(first).astype(np.int64)
    win = bearing_windows(np.nan_to_num(first)[:, :, None], cnt, scans.poses, scans.probe_angles, half_beam, unconfirmed=False)[:, :, 0]
    on = ((win[..., 0] <= 0) & (win[..., 1] >= 0)) | ((win[..., 2] <= 0) & (win[..., 3] >= 0))
    return np.where(on & np.isfinite(first), first, np.nan)


def evaluate(scenario, scans, result: MapResult, tolerance=5e-3) -> dict:
    """The measures of DESIGN.md section 4 (None where there is no true geometry).

    ``range_fit_nmse`` / ``range_detection_rate`` are those of the on-axis
    estimator (:func:`on_axis_ranges`); ``*_first_echo`` the same measures of
    the raw first echo of each side (the reference work's estimator), and
    ``*_axis`` of the first echo confirmed by the range rate alone.
    """
    first = result.echoes.first_ranges()
    axis = axis_confirmed(first, scans, result.half_beam)
    est = result.on_axis if result.on_axis is not None else on_axis_ranges(
        result.echoes, np.full(len(result.echoes), np.nan), scans, result.half_beam)  # fmt: skip
    out = {k: None for k in ("range_fit_nmse", "range_detection_rate", "edge_precision", "edge_recall", "edge_f1", "chamfer_mm")}
    out["edge_tolerance_mm"] = tolerance * 1e3
    out["range_detection_rate"] = range_detection_rate(est)
    out["range_detection_rate_first_echo"] = range_detection_rate(first)
    out["range_detection_rate_axis"] = range_detection_rate(axis)
    if scenario is None:
        out["range_fit_nmse_first_echo"] = None
        out["range_fit_nmse_axis"] = None
        return out
    ref = reference_ranges(scenario.plate, scans)
    out["range_fit_nmse"] = range_fit_nmse(ref, est)
    out["range_fit_nmse_first_echo"] = range_fit_nmse(ref, first)
    out["range_fit_nmse_axis"] = range_fit_nmse(ref, axis)
    em = edge_metrics(result.occupancy, scenario.plate.boundary, tolerance=tolerance)
    out.update({k: em[k] for k in ("edge_precision", "edge_recall", "edge_f1", "chamfer_mm")})
    out["n_occupied"] = em.get("n_occupied")
    return out


def _scenario_of(scans, scenario):
    if scenario is not None:
        return scenario
    text = scans.header.scenario_yaml
    if text:
        try:
            return parse_scenario(text, "scans.h5 scenario: ")
        except ScenarioError:
            return None
    return None


def write_map_outputs(out_dir, scans, scenario, result: MapResult, metrics: dict, figures=True):
    """map.npz, map.yaml + map.pgm, metrics.json, figures and report.md into ``out_dir``."""
    out = Path(out_dir)
    occ = result.occupancy
    write_npz(occ, out / "map.npz")
    write_nav2(occ, out, stem="map")
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    if figures:
        from .report import write_figures, write_report

        figs = write_figures(out, scans, scenario, result)
        write_report(out, scenario, metrics, figs)


def run(scenario, out_dir, *, executor=None, resume=False, overwrite=False, progress=None, figures=True):
    """Simulate, map, evaluate and export one scenario into ``out_dir``.

    Returns
    -------
    metrics : dict  (also written to out_dir/metrics.json)
    """
    from .simulate.acquire import acquire

    out = Path(out_dir)
    t_start = time.perf_counter()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GwmapError(f"--out {out}: cannot create the directory ({exc.strerror})") from None
    acq = acquire(scenario, out / "scans.h5", executor=executor, resume=resume, overwrite=overwrite, progress=progress,
                  scenario_copy=out / "scenario.yaml")  # fmt: skip
    metrics = _map_evaluate_write(out, read_scans(out / "scans.h5"), scenario, t_start, figures,
                                  model=scenario.simulation.model, simulation_time_s=acq.wall_time, scenario=scenario.name)  # fmt: skip
    return metrics, acq


def _map_evaluate_write(out, scans, sc, t_start, figures, **extra):
    """The part of ``run`` and ``map_directory`` after the scans exist: map, measure,
    export. ``sc`` is the Scenario (None for measured scans); ``extra`` adds metrics."""
    result = map_scans(scans, sc)
    mp = sc.mapping if sc is not None else mapping_config()
    metrics = evaluate(sc, scans, result)
    metrics.update(
        n_scans=int(scans.n_frames),
        n_echoes=int(len(result.echoes)),
        resolution_mm=result.occupancy.grid.resolution * 1e3,
        sensor_model=mp.sensor_model,
        ranging_method=mp.ranging,
        mapping_time_s=result.mapping_time,
        gwmap_version=__version__,
    )
    metrics.update(extra)
    metrics["wall_time_s"] = time.perf_counter() - t_start
    write_map_outputs(out, scans, sc, result, metrics, figures=figures)
    return metrics


def map_directory(directory, scenario=None, figures=True):
    """Map DIR/scans.h5 (simulated or measured) and write the map files into DIR."""
    d = Path(directory)
    if not d.is_dir():
        raise GwmapError(f"{d}: not a directory; give the folder that holds scans.h5")
    t_start = time.perf_counter()
    scans = read_scans(d / "scans.h5")
    return _map_evaluate_write(d, scans, _scenario_of(scans, scenario), t_start, figures,
                               model=str(scans.header.metadata.get("model", "measured")))  # fmt: skip
