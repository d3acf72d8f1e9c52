"""simulate -> range -> map -> evaluate -> export, composed once.

``gwmap run``, ``gwmap map`` and ``gwmap demo`` call these functions; the CLI
holds no logic of its own.
"""

from dataclasses import dataclass
import json
from pathlib import Path
import time
import warnings


from . import __version__
from .errors import GwmapError, GwmapWarning, ScenarioError
from .export import write_nav2, write_npz
from .io import atomic_write_text
from .estimation import estimate_echoes
from .mapping.sensor_model import build_map
from .metrics import METRIC_KEYS, measure
from .probe import ProbePhysics
from .scans import read_scans
from .scans.checks import check_scans
from .probe_file import ProbeFile, parse_stored
from .settings import mapping_config

__all__ = ["MapResult", "map_scans", "evaluate", "write_map_outputs", "run", "map_directory", "checked_frames", "METRIC_KEYS"]



@dataclass(frozen=True)
class MapResult:
    """Echoes, their estimates and the occupancy map of a scan set.

    ``delays`` (k,) is each echo's inter-receiver delay [m] (NaN: unmeasured);
    ``on_axis`` (n_frames, 2) the on-axis range estimate [m] per frame and side
    [minus, plus] (NaN: abstained); ``mapping_time`` [s]. ``wall_loss``: the
    :class:`gwmap.wall_loss.WallLossResult` where the scan file has a second
    excitation (``occupancy`` is then its edge map), else None.
    """

    echoes: object
    occupancy: object
    mapping_time: float
    directivity: object
    max_range: float
    half_beam: float
    delays: object = None
    on_axis: object = None
    estimates: object = None
    probe: object = None
    wall_loss: object = None


def map_scans(scans, scenario=None, *, mapping=None, transducer=None) -> MapResult:
    """Range every frame, estimate the echoes and build the occupancy map (the true
    plate is never used).

    Parameters
    ----------
    scans : ScanSet
    scenario : Scenario or None  supplies mapping parameters and the EMAT; defaults otherwise
    mapping : MappingConfig or None  overrides the scenario's mapping settings
    transducer : Transducer or None  overrides the scenario's transducer (a probe file's)
    """
    t0 = time.perf_counter()
    mp = mapping if mapping is not None else (scenario.mapping if scenario is not None else mapping_config())
    if transducer is None and scenario is not None:
        transducer = scenario.transducer
    probe = ProbePhysics.from_header(scans.header, transducer)
    est = estimate_echoes(scans, probe, mp)
    occ = build_map(est, scans.probe_positions, scans.probe_angles, probe.directivity, mp, probe.max_range)
    return MapResult(est.echoes, occ, time.perf_counter() - t0, probe.directivity, probe.max_range, est.half_beam,
                     est.delay, est.on_axis, est, probe)  # fmt: skip


def second_excitation(path):
    """Name of the scan file's excitation that tells wall loss from edges: the first
    further SH0 excitation, else the first further one; None with one excitation."""
    from .scans.store import excitation_names

    names = excitation_names(path)
    sh0 = [n for n in names if n.upper().startswith("SH0")]
    return (sh0 or names or [None])[0]


def add_wall_loss(result: MapResult, path, raw, scans, mapping) -> MapResult:
    """The wall-loss step after :func:`map_scans` (a scan file with a second
    excitation): the echoes classified, the edge map rebuilt from the edge echoes and
    the ``wall_loss`` layer (:func:`gwmap.wall_loss.map_wall_loss`); ``result``
    unchanged otherwise.

    Parameters
    ----------
    result : MapResult  of ``scans``
    path : path  the scan file
    raw : ScanSet  its primary scans before the data checks
    scans : ScanSet  the frames ``result`` mapped (a subset of ``raw``)
    mapping : MappingConfig
    """
    from dataclasses import replace

    import numpy as np

    from .wall_loss import map_wall_loss

    name = second_excitation(path) if Path(path).is_file() else None
    if name is None or result.estimates is None or result.probe is None or result.probe.mode_order in (None, 0):
        return result
    other = read_scans(path, excitation=name)
    if other.n_frames != raw.n_frames:
        raise GwmapError(f"{path}: excitation {name} has {other.n_frames} frames, the primary {raw.n_frames}; "
                         "re-run the acquisition (--resume) so every excitation has every frame")  # fmt: skip
    if scans.n_frames != raw.n_frames:
        pos = {int(f): i for i, f in enumerate(np.asarray(raw.frame_index))}
        other = other.frames(np.array([pos[int(f)] for f in np.asarray(scans.frame_index)], dtype=np.int64))
    wl = map_wall_loss(result, other, mapping, excitation=name, scans1=scans)
    return replace(result, occupancy=wl.edges, wall_loss=wl)


def evaluate(scenario, scans, result: MapResult, tolerance=5e-3) -> dict:
    """The measures of DESIGN.md section 4 (see :func:`gwmap.metrics.measure`)."""
    return measure(scenario, scans, result, tolerance)


class StoredScenarioWarning(GwmapWarning):
    """The scenario stored in a scan file no longer validates; defaults were used instead."""


@dataclass(frozen=True)
class _Setup:
    """What ``map_directory`` maps with: the truth (or None), mapping settings and transducer."""

    truth: object
    mapping: object
    transducer: object


def _setup_of(scans, scenario, config):
    """The truth, mapping settings and transducer of a scan file: from ``scenario`` when
    given, else from the scenario or probe file stored in it; ``config`` (mapping
    settings) overrides either's mapping section."""
    stored = scenario
    text = scans.header.scenario_yaml
    if stored is None and text:
        try:
            stored = parse_stored(text, "scans.h5 scenario: ")
        except ScenarioError as exc:
            # a file written before a rule it breaks (e.g. a duplicate key, refused since):
            # its scans still map, but not with its own settings, and nothing says so
            # unless this does
            warnings.warn(f"{exc}; mapped with the default mapping settings and no truth: give the scenario "
                          "(gwmap map DIR --scenario FILE) or --config to use your own", StoredScenarioWarning,
                          stacklevel=2)  # fmt: skip
            stored = None
    if isinstance(stored, ProbeFile):
        truth, mapping, transducer = stored.truth_scenario(), stored.mapping, stored.transducer
    elif stored is not None:
        truth, mapping, transducer = stored, stored.mapping, stored.transducer
    else:
        truth, mapping, transducer = None, mapping_config(), None
    return _Setup(truth, config if config is not None else mapping, transducer)


def write_map_outputs(out_dir, scans, scenario, result: MapResult, metrics: dict, figures=True):
    """map.npz, map.yaml + map.pgm, metrics.json, figures and report.md into ``out_dir``
    (and wall_loss.yaml + wall_loss.pgm where ``result.wall_loss`` is set)."""
    out = Path(out_dir)
    occ = result.occupancy
    wl = result.wall_loss
    layers = {}
    if wl is not None:
        layers = {"wall_loss_probability": wl.layer.probability, "wall_loss_regions": wl.layer.regions,
                  "wall_loss_boundary_probability": wl.layer.boundary.probability,
                  "echo_class": wl.layer.classes.label}  # fmt: skip
    write_npz(occ, out / "map.npz", **layers)
    write_nav2(occ, out, stem="map")
    if wl is not None:  # occupied = flagged: a second map for a planner or a costmap
        write_nav2(wl.layer.as_occupancy(), out, stem="wall_loss")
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
    setup = _Setup(scenario, scenario.mapping, scenario.transducer)
    extra = {}
    if len(scenario.transducer.excitations) > 1:  # the map is the primary excitation's; the others are kept
        extra = {"excitations": [e.name for e in scenario.transducer.excitations],
                 "simulation_time_by_excitation_s": dict(acq.excitation_times)}  # fmt: skip
    metrics = _map_evaluate_write(out, read_scans(out / "scans.h5"), setup, t_start, figures,
                                  model=scenario.simulation.model, simulation_time_s=acq.wall_time, scenario=scenario.name,
                                  **extra)  # fmt: skip
    return metrics, acq


def _imported_skips(scans) -> dict:
    """Frames the import skipped, by reason (the scan file's ``frames_skipped`` JSON, else none)."""
    text = scans.header.metadata.get("frames_skipped")
    try:
        counts = json.loads(text) if isinstance(text, str) else {}
    except ValueError:
        counts = {}
    return {str(k): int(v) for k, v in counts.items() if isinstance(v, int)} if isinstance(counts, dict) else {}


def checked_frames(scans):
    """The frames fit to map and the frames skipped by reason, the import's and the map
    time checks' (:func:`gwmap.scans.checks.check_scans`) added up.

    Returns
    -------
    (ScanSet, dict of str -> int)
    """
    checks = check_scans(scans)
    counts = _imported_skips(scans)
    for k, v in checks.counts.items():
        counts[k] = counts.get(k, 0) + v
    kept = scans if checks.n_skipped == 0 else scans.frames(checks.keep)
    if kept.n_frames == 0:
        raise GwmapError(f"every frame failed the data checks ({', '.join(f'{k} {v}' for k, v in counts.items() if v)}); "
                         "nothing to map")  # fmt: skip
    return kept, counts


def _map_evaluate_write(out, scans, setup: _Setup, t_start, figures, **extra):
    """The part of ``run`` and ``map_directory`` after the scans exist: map, measure,
    export. ``setup.truth`` is the Scenario (None for measured scans without a truth
    plate); ``extra`` adds metrics."""
    sc, mp = setup.truth, setup.mapping
    raw = scans
    scans, skipped = checked_frames(scans)
    result = map_scans(scans, sc, mapping=mp, transducer=setup.transducer)
    result = add_wall_loss(result, out / "scans.h5", raw, scans, mp if mp is not None else mapping_config())
    metrics = evaluate(sc, scans, result)
    metrics.update(
        n_scans=int(scans.n_frames),
        n_echoes=int(len(result.echoes)),
        resolution_mm=result.occupancy.grid.resolution * 1e3,
        sensor_model=mp.sensor_model,
        ranging_method=mp.ranging,
        mapping_time_s=result.mapping_time,
        gwmap_version=__version__,
        frames_skipped=skipped,
    )
    metrics.update(extra)
    metrics["wall_time_s"] = time.perf_counter() - t_start
    write_map_outputs(out, scans, sc, result, metrics, figures=figures)
    return metrics


def map_directory(directory, scenario=None, figures=True, config=None):
    """Map DIR/scans.h5 (simulated or measured) and write the map files into DIR.

    Parameters
    ----------
    directory : path  the folder holding scans.h5
    scenario : Scenario or None  mapping settings and truth; default: the scenario or
        probe file stored in scans.h5
    figures : bool  write the PNG figures and report.md
    config : MappingConfig or None  mapping settings that override the others
    """
    d = Path(directory)
    if not d.is_dir():
        raise GwmapError(f"{d}: not a directory; give the folder that holds scans.h5")
    t_start = time.perf_counter()
    scans = read_scans(d / "scans.h5")
    return _map_evaluate_write(d, scans, _setup_of(scans, scenario, config), t_start, figures,
                               model=str(scans.header.metadata.get("model", "measured")))  # fmt: skip
