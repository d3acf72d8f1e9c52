"""``gwmap explore`` composed once: the loop, the fixed-path baseline, measures, files.

:func:`run_explore` runs the closed loop on a scenario's true plate (through
:class:`~gwmap.explore.forward.SimulatedCrawler`), simulates the scenario's own
fixed path through the same forward model as the baseline, and writes into the
output folder everything ``gwmap run`` writes (scans.h5 of the explored path,
scenario.yaml, the map files, metrics.json, figures, report.md) plus
``path.csv``, ``explore.json`` (both curves), ``explore.png`` and
``explore.gif``. The truth enters here only: to simulate and to evaluate.
"""

from __future__ import annotations

from dataclasses import replace
import json
import math
from pathlib import Path
import time

import numpy as np

from .. import __version__
from ..errors import GwmapError
from ..io import atomic_write_text
from ..pipeline import checked_frames, evaluate, map_scans, write_map_outputs
from ..scans import write_scans
from .forward import SimulatedCrawler
from .loop import ExploreSettings, explore
from .safety import footprint_of

__all__ = ["run_explore", "collisions", "curve_point", "map_entropy", "explore_headings", "fixed_path_run",
           "equal_length", "EXPLORE_KEYS"]  # fmt: skip

#: keys ``gwmap explore`` adds to metrics.json
EXPLORE_KEYS = ("path_length_mm", "collisions", "fixed_path", "edge_f1_at_equal_length", "stop_reason", "n_rounds",
                "observable_fraction_at_fixed_length", "length_to_fixed_f1_mm")  # fmt: skip
_FIXED_POINTS = 16  # prefixes of the fixed path measured for its curve
_GIF_FRAMES = 24


def explore_headings(scenario):
    """Headings [rad] the planner may use: the start heading plus multiples of 45 deg
    (``along_path``), or the fixed heading."""
    if scenario.robot.heading is not None:
        return [float(scenario.robot.heading)]
    t0 = scenario.robot.poses()[0].theta
    return [t0 + k * math.pi / 4 for k in range(8)]


def collisions(plate, poses, transducer) -> int:
    """Poses (n, 3) [m, m, rad] whose true footprint (every direction) leaves the plate
    or enters a hole."""
    fp = footprint_of(transducer)
    bad = 0
    for x, y, th in np.asarray(poses, float).reshape(-1, 3):
        if not all(plate.footprint_inside((x, y), th + d, fp.half_length, fp.half_width) for d in fp.directions):
            bad += 1
    return bad


def map_entropy(occupancy, plate) -> float:
    """Mean binary entropy [bits per cell] of the map over the plate's bounding box
    (cells outside the map count 1 bit: unknown)."""
    g = occupancy.grid
    lo, hi = np.min(plate.outline, axis=0), np.max(plate.outline, axis=0)
    xs = np.arange(lo[0] + g.resolution / 2, hi[0], g.resolution)
    ys = np.arange(lo[1] + g.resolution / 2, hi[1], g.resolution)
    ix = np.floor((xs - g.origin[0]) / g.resolution).astype(np.int64)
    iy = np.floor((ys - g.origin[1]) / g.resolution).astype(np.int64)
    p = np.full((len(ys), len(xs)), 0.5)
    okx, oky = (ix >= 0) & (ix < g.shape[1]), (iy >= 0) & (iy < g.shape[0])
    p[np.ix_(oky, okx)] = occupancy.probability[np.ix_(iy[oky], ix[okx])]
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return float(np.mean(-(p * np.log2(p) + (1 - p) * np.log2(1 - p))))


def curve_point(scenario, scans, result, length) -> dict:
    """One point of a curve: driven length [mm], edge F1, observable measures, entropy."""
    m = evaluate(scenario, scans, result)
    return {"length_mm": float(length) * 1e3, "edge_f1": m["edge_f1"], "edge_f1_observable": m["edge_f1_observable"],
            "observable_fraction": m["observable_fraction"], "entropy_bits": map_entropy(result.occupancy, scenario.plate),
            "n_scans": int(scans.n_frames)}  # fmt: skip


def _prefix_map(scenario, scans, n_frames):
    part = scans.frames(slice(0, int(n_frames)))
    return part, map_scans(part, scenario)


def fixed_path_run(scenario, model=None, executor=None):
    """The scenario's fixed path through the same forward model: (poses (n, 3), arc (n,)
    [m], length [m], scans)."""
    poses = np.array([(p.x, p.y, p.theta) for p in scenario.robot.poses()], float)
    heads = sorted({round(float(t), 12) for t in poses[:, 2]})
    crawler = SimulatedCrawler(scenario, heads, model=model, executor=executor)
    scans = crawler.scan(poses)
    seg = np.hypot(*np.diff(np.asarray(scenario.robot.path, float), axis=0).T)
    arc = np.arange(len(poses)) * scenario.robot.step
    return poses, arc, float(seg.sum()), scans


def _fixed_curve(scenario, scans, arc, n_dir, lengths):
    """Points of the fixed path's curve at ``lengths`` [m] (frames of poses with arc <= L)."""
    out = []
    for L in lengths:
        n_pose = int(np.searchsorted(arc, L + 1e-9, side="right"))
        if n_pose == 0:
            continue
        part, res = _prefix_map(scenario, scans, n_pose * n_dir)
        driven = float(L) if n_pose == len(arc) else float(arc[n_pose - 1])
        out.append(curve_point(scenario, part, res, driven))
    return out


def equal_length(curve_a, curve_b):
    """(length_mm, F1 of a, F1 of b) at the shorter curve's last length, each curve read at
    its last point not past that length."""
    L = min(curve_a[-1]["length_mm"], curve_b[-1]["length_mm"])

    def at(curve):
        pts = [p for p in curve if p["length_mm"] <= L + 1e-6]
        return pts[-1]["edge_f1"] if pts else None

    return L, at(curve_a), at(curve_b)


def _first_length_reaching(curve, target):
    for p in curve:
        if p["edge_f1"] is not None and target is not None and p["edge_f1"] >= target:
            return p["length_mm"]
    return None


def _explore_curve(scenario, res, n_points=_FIXED_POINTS):
    """Points of the explored path's curve: at most ``n_points`` rounds (the first and
    the last among them), each mapped again with the scenario's own mapping settings."""
    cks = list(res.checkpoints)
    pick = np.unique(np.linspace(0, len(cks) - 1, min(n_points, len(cks))).round().astype(int))
    pts = []
    for i in pick:
        c = cks[i]
        part, result = _prefix_map(scenario, res.scans, c.n_frames)
        pts.append(curve_point(scenario, part, result, c.length))
    return pts


def _summary(scenario, res, ex_curve, fx_curve, fixed_len, explore_at_fixed):
    L, f_ex, f_fx = equal_length(ex_curve, fx_curve)
    final_fx = fx_curve[-1]
    reach = _first_length_reaching(ex_curve, final_fx["edge_f1"])
    return {
        "path_length_mm": res.length * 1e3,
        "collisions": collisions(scenario.plate, res.poses, scenario.transducer),
        "fixed_path": {"edge_f1": final_fx["edge_f1"], "edge_f1_observable": final_fx["edge_f1_observable"],
                       "observable_fraction": final_fx["observable_fraction"], "path_length_mm": fixed_len * 1e3},
        "edge_f1_at_equal_length": {"explore": f_ex, "fixed_path": f_fx, "length_mm": L},
        "observable_fraction_at_fixed_length": explore_at_fixed,
        "length_to_fixed_f1_mm": reach,
        "stop_reason": res.stop_reason,
        "n_rounds": len(res.checkpoints),
    }  # fmt: skip


def _observable_at(curve, length_mm):
    pts = [p for p in curve if p["length_mm"] <= length_mm + 1e-6]
    return pts[-1]["observable_fraction"] if pts else None


def run_explore(scenario, out_dir, budget, *, model=None, executor=None, figures=True, settings=None, progress=None):
    """Explore ``scenario`` with a budget of ``budget`` [m] of path; write DIR's files.

    Parameters
    ----------
    scenario : Scenario  the truth (simulated and evaluated only)
    out_dir : path  the output folder (exists; the CLI checks it)
    budget : float  path length [m] to drive at most
    model : str or None  forward model (default the scenario's)
    executor : executor or None  where frames run
    figures : bool  write the PNG figures, report.md and the GIF
    settings : ExploreSettings or None  (budget and step taken from the arguments)
    progress : callable(str) or None  told what runs

    Returns
    -------
    metrics : dict  (also DIR/metrics.json)
    """
    if not budget > 0 or not math.isfinite(budget):
        raise GwmapError(f"--budget-mm={budget * 1e3:g} must be a positive length; give the path length to drive in mm")
    t0 = time.perf_counter()
    out = Path(out_dir)
    say = progress or (lambda text: None)
    st = replace(settings or ExploreSettings(budget=budget, step=scenario.robot.step), budget=float(budget),
                 step=float(scenario.robot.step))
    model = model or scenario.simulation.model
    start = scenario.robot.poses()[0]
    say(f"explore: {model} model, budget {budget * 1e3:.0f} mm")
    crawler = SimulatedCrawler(scenario, explore_headings(scenario), model=model, executor=executor)
    res = explore(crawler, start, scenario.transducer, scenario.mapping, st, scenario.robot.heading)
    say(f"explored {res.length * 1e3:.0f} mm ({res.stop_reason}); the fixed path as baseline")
    f_poses, f_arc, f_len, f_scans = fixed_path_run(scenario, model, executor)
    n_dir = len(scenario.transducer.directions)
    ex_curve = _explore_curve(scenario, res)
    lengths = sorted(set(np.linspace(f_len / _FIXED_POINTS, f_len, _FIXED_POINTS).tolist() + [min(res.length, f_len)]))
    fx_curve = _fixed_curve(scenario, f_scans, f_arc, n_dir, lengths)
    summary = _summary(scenario, res, ex_curve, fx_curve, f_len, _observable_at(ex_curve, f_len * 1e3))
    metrics = _write_run(out, scenario, res, summary, model, figures, t0)
    _write_extras(out, scenario, res, ex_curve, fx_curve, f_poses, figures)
    return metrics


def _write_run(out, scenario, res, summary, model, figures, t0):
    """What ``gwmap run`` writes, for the explored scans, with the explore keys added."""
    write_scans(out / "scans.h5", res.scans)
    atomic_write_text(out / "scenario.yaml", scenario.source_text)
    scans, skipped = checked_frames(res.scans)
    result = map_scans(scans, scenario)
    metrics = evaluate(scenario, scans, result)
    metrics.update(n_scans=int(scans.n_frames), n_echoes=int(len(result.echoes)),
                   resolution_mm=result.occupancy.grid.resolution * 1e3, sensor_model=scenario.mapping.sensor_model,
                   ranging_method=scenario.mapping.ranging, mapping_time_s=result.mapping_time, gwmap_version=__version__,
                   frames_skipped=skipped, model=model, scenario=scenario.name)  # fmt: skip
    metrics.update(summary)
    metrics["wall_time_s"] = time.perf_counter() - t0
    write_map_outputs(out, scans, scenario, result, metrics, figures=figures)
    return metrics


def path_csv(poses, arc) -> str:
    """``path.csv`` text: one row per scanned pose (mm, deg)."""
    rows = ["pose,x_mm,y_mm,heading_deg,arc_mm"]
    for k, ((x, y, t), s) in enumerate(zip(np.asarray(poses, float), np.asarray(arc, float))):
        rows.append(f"{k},{x * 1e3:.4f},{y * 1e3:.4f},{math.degrees(t):.4f},{s * 1e3:.4f}")
    return "\n".join(rows) + "\n"


def _write_extras(out, scenario, res, ex_curve, fx_curve, f_poses, figures):
    atomic_write_text(out / "path.csv", path_csv(res.poses, res.arc))
    doc = {"explore": ex_curve, "fixed_path": fx_curve, "path_mm": (np.asarray(res.path) * 1e3).tolist()}
    atomic_write_text(out / "explore.json", json.dumps(doc, indent=1) + "\n")
    if figures:
        from .figures import write_explore_figure, write_explore_gif

        write_explore_figure(out / "explore.png", ex_curve, fx_curve)
        write_explore_gif(out / "explore.gif", scenario, res, f_poses, _GIF_FRAMES)
