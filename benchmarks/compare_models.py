"""Ray (image-source) model against the full-wave model on the same scenarios.

For each plate (the built-in ``paper`` scenario or a file, plus two plates
defined here: an L-shaped plate with a re-entrant corner, and a plate with a
round hole - a 24-gon - and an oblique edge), both models simulate the same
frames (every ``--every``-th frame of the acquisition plan, or all with
``--all``), both scan sets are ranged by the same chain, and the script prints
one JSON object with, per plate and per ray-model variant (specular only, with
corner diffraction, and with diffraction and four reflections):

* ``first_echo_dt_us``: |t_ray - t_fdtd| of the first echo on each side, from
  the ranged first-echo distances (dt = 2 dR / c_g), as median / p95 / max over
  the (pose, direction, side) where both models have one, and how often only
  one of them does;
* ``envelope_correlation``: Pearson correlation per frame of the path-domain
  envelopes (``gwmap.ranging.path_envelopes``, both receivers) - median, p5,
  min - over the whole window and over its early half (echoes of order > 2,
  which the default ray model leaves out, fill the late part: hence a third
  variant with ``ray_order: 4``);
* ``speed``: seconds per frame of each model in this process (serial) and
  their ratio;
* a diagnostic variant for axis-aligned plates: the ray model on the plate
  as the full-wave grid rasterises it (edges on the nearest cell faces), which
  separates the full-wave staircase error (up to h/2 = 0.77 mm of range) from
  the ray model's own;
* ``outliers``: the worst frames with the ray path behind the ray model's first
  echo (order, departure angle from the axis, length), for explaining them;

and, with ``--pipeline36``, the wall time of ``gwmap.pipeline.run`` on
``paper`` with ``model: ray`` and 36 directions (every 10 deg) on
``--workers`` processes (simulation part reported separately).

Usage::

    python benchmarks/compare_models.py [--scenario paper] [--every 12 | --all]
                                        [--plates paper,lshape,roundhole] [--pipeline36] [--workers 2]
"""

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time

import numpy as np
import yaml

from gwmap.ranging import RangingConfig, path_envelopes, range_scans
from gwmap.scans import ScanSet
from gwmap.scenario import parse_scenario, resolve_scenario

_COMMON = """
material: {density_kg_m3: 7900, longitudinal_velocity_m_s: 5900, shear_velocity_m_s: 3200}
transducer: {mode: SH1, frequency_khz: 227, cycles: 7, magnet_rows: 6, aperture_mm: 20, receiver_offset_mm: 40,
             directions_deg: [0, 45, 90]}
simulation: {model: fdtd, duration_us: auto}
mapping: {resolution_mm: 2}
"""

PLATES = {
    "lshape": """
name: lshape
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [500, 0], [500, 250], [250, 250], [250, 500], [0, 500]]
robot:
  path_mm: [[110, 110], [390, 110], [390, 150], [150, 150], [150, 390], [110, 390], [110, 110]]
  step_mm: 5
  heading: along_path
""",
    "roundhole": """
name: roundhole
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [550, 0], [480, 420], [0, 420]]
  holes_mm: [HOLE]
robot:
  path_mm: [[150, 100], [400, 100], [380, 340], [150, 340], [150, 100]]
  step_mm: 5
  heading: along_path
""",
}


def _round_hole(cx, cy, r, n=24):
    a = 2 * math.pi * (np.arange(n) + 0.5) / n
    return [[round(cx + r * math.cos(t), 3), round(cy + r * math.sin(t), 3)] for t in a]


def plate_scenario(name):
    if name in PLATES:
        text = PLATES[name].replace("HOLE", json.dumps(_round_hole(280, 220, 45))) + _COMMON
        return parse_scenario(text, f"{name}: ")
    return resolve_scenario(name)


def with_sim(sc, **sim):
    data = yaml.safe_load(sc.source_text)
    data.setdefault("simulation", {}).update(sim)
    return parse_scenario(yaml.safe_dump(data, sort_keys=False))


def snapped_to_grid(sc, grid):
    """The scenario with its plate as the full-wave grid rasterises it, for axis-aligned plates (else None).

    Cells whose centre is on the plate are solid, so an axis-aligned edge moves to
    the nearest cell face (by up to h/2): the ray model on this outline separates
    the full-wave model's staircase error from the ray model's own.
    """
    data = yaml.safe_load(sc.source_text)
    rings = [data["plate"]["outline_mm"], *data["plate"].get("holes_mm", [])]
    for ring in rings:
        p = np.asarray(ring, float)
        d = np.diff(np.vstack([p, p[:1]]), axis=0)
        if np.any((np.abs(d[:, 0]) > 1e-9) & (np.abs(d[:, 1]) > 1e-9)):
            return None
    (x0, y0), h = (c * 1e3 for c in grid.origin), grid.resolution * 1e3

    def snap(ring):
        return [[x0 + h * round((x - x0) / h), y0 + h * round((y - y0) / h)] for x, y in ring]

    data["plate"]["outline_mm"] = snap(data["plate"]["outline_mm"])
    data["plate"]["holes_mm"] = [snap(r) for r in data["plate"].get("holes_mm", [])]
    return parse_scenario(yaml.safe_dump(data, sort_keys=False))


def scan_set(model, frames, samples):
    plan = model.plan
    idx = np.asarray(frames)
    ref = np.array([model.reference_index(k) for k in idx], np.int32)
    return ScanSet(model.header(), samples, plan.poses[idx], plan.positions[idx], plan.angles[idx], ref, idx)


def run_frames(model, frames):
    t0 = time.perf_counter()
    out = np.stack([model.frame(k) for k in frames])
    return out, (time.perf_counter() - t0) / len(frames)


def _stats(a, q):
    a = np.asarray(a, float)
    if a.size == 0:
        return None
    return {k: float(v) for k, v in zip(("median", f"p{q}", "max" if q > 50 else "min"),
                                        (np.median(a), np.percentile(a, q), a.max() if q > 50 else a.min()))}  # fmt: skip


def compare(sc, every, log):
    from gwmap.simulate.fdtd_model import FdtdModel
    from gwmap.simulate.rays import RayModel

    mp = sc.mapping
    cfg = RangingConfig(method=mp.ranging, threshold=mp.threshold, max_echoes=mp.max_echoes)
    t0 = time.perf_counter()
    fdtd = FdtdModel(sc.with_model("fdtd"))
    setup_fdtd = time.perf_counter() - t0
    frames = np.arange(0, fdtd.n_frames, every)
    log(f"{sc.name}: {len(frames)} of {fdtd.n_frames} frames, full-wave ...")
    f_samples, f_per = run_frames(fdtd, frames)
    f_scans = scan_set(fdtd, frames, f_samples)
    f_first = range_scans(f_scans, cfg).first_ranges()
    xf, ef, _ = path_envelopes(f_scans, cfg.method)
    out = {"n_frames_plan": int(fdtd.n_frames), "n_frames_compared": int(len(frames)), "every": int(every),
           "fdtd_setup_s": setup_fdtd, "variants": {}}  # fmt: skip
    cg = fdtd.group_velocity
    order = sc.simulation.ray_order
    variants = [("ray", sc, False, order), ("ray+diffraction", sc, True, order), ("ray+diffraction, order 4", sc, True, 4)]
    snapped = snapped_to_grid(sc, fdtd.grid.grid)
    if snapped is not None:
        variants.append(("ray on the full-wave grid's outline", snapped, False, order))
    for variant, sc_v, diff, order in variants:
        t0 = time.perf_counter()
        ray = RayModel(with_sim(sc_v, model="ray", ray_diffraction=diff, ray_order=order))
        setup_ray = time.perf_counter() - t0
        _, r_per_all = run_frames(ray, np.arange(ray.n_frames))  # timing over the whole plan
        r_samples, _ = run_frames(ray, frames)
        r_scans = scan_set(ray, frames, r_samples)
        r_first = range_scans(r_scans, cfg).first_ranges()
        xr, er, _ = path_envelopes(r_scans, cfg.method)
        n = min(len(xr), len(xf))
        corr = np.array([np.corrcoef(er[i, :, :n].ravel(), ef[i, :, :n].ravel())[0, 1] for i in range(len(frames))])
        h = n // 2  # the early half of the window: the echoes that ranging and mapping use most
        early = np.array([np.corrcoef(er[i, :, :h].ravel(), ef[i, :, :h].ravel())[0, 1] for i in range(len(frames))])
        both = np.isfinite(r_first) & np.isfinite(f_first)
        dt = 2 * np.abs(r_first - f_first) / cg
        dts = dt[both] * 1e6
        worst = np.argsort(np.where(both, dt, -1).ravel())[::-1][:6]
        outliers = []
        for flat in worst:
            i, c = divmod(int(flat), 2)
            if not both[i, c]:
                continue
            k = int(frames[i])
            outliers.append(_explain(ray, k, c, r_first[i, c], f_first[i, c], dt[i, c]))
        only_r = int(np.sum(np.isfinite(r_first) & ~np.isfinite(f_first)))
        only_f = int(np.sum(~np.isfinite(r_first) & np.isfinite(f_first)))
        out["variants"][variant] = {
            "ray_order": int(order),
            "ray_diffraction": diff,
            "first_echo_dt_us": _stats(dts, 95),
            # |dt| > 5 us (> 5.7 mm of range, a quarter of the envelope): the two models picked
            # different reflectors as the first echo (a threshold-level shoulder or a weak echo)
            "first_echo_dt_us_same_echo": _stats(dts[dts <= 5.0], 95),
            "n_sides_different_echo": int(np.sum(dts > 5.0)),
            "within_1us_share": float(np.mean(dts < 1.0)) if dts.size else None,
            "n_sides_compared": int(both.sum()),
            "n_sides_only_ray": only_r,
            "n_sides_only_fdtd": only_f,
            "envelope_correlation": _stats(corr, 5),
            "envelope_correlation_early_half": _stats(early, 5),
            "speed": {"fdtd_s_per_frame": f_per, "ray_s_per_frame": r_per_all, "ratio": f_per / r_per_all,
                      "ray_setup_s": setup_ray},  # fmt: skip
            "outliers": outliers,
        }
        log(f"  {variant}: median {np.median(dts):.3f} us, p95 {np.percentile(dts, 95):.3f} us, "
            f"corr median {np.median(corr):.4f}, speed x{f_per / r_per_all:.0f}")  # fmt: skip
    return out


def _explain(ray, k, c, r_ray, r_fdtd, dt):
    """Frame k, side c: the ray path nearest to the ray model's first echo."""
    s = ray.scenario.transducer.emat.receiver_offset
    pose = ray.plan.poses[k]
    p = ray.paths(k)
    # the ranged echo at R on side c is seen first by receiver c over a path 2R - s
    m = p.receiver == c
    info = {"frame": k, "pose_mm_deg": [round(pose[0] * 1e3, 1), round(pose[1] * 1e3, 1), round(math.degrees(pose[2]), 1)],
            "axis_deg": round(math.degrees(ray.plan.angles[k]), 1), "side": "plus" if c else "minus",
            "range_ray_mm": round(r_ray * 1e3, 2), "range_fdtd_mm": round(r_fdtd * 1e3, 2), "dt_us": round(dt * 1e6, 3)}  # fmt: skip
    if m.any():
        j = np.nonzero(m)[0][np.argmin(np.abs(p.length[m] - (2 * r_ray - s)))]
        ax = np.array([math.cos(ray.plan.angles[k]), math.sin(ray.plan.angles[k])])
        dep = math.degrees(math.acos(np.clip(p.departure[j] @ ax, -1, 1)))
        info["ray_path"] = {"order": int(p.order[j]), "diffracted": bool(p.vertex[j] >= 0),
                            "departure_from_axis_deg": round(dep, 1), "length_mm": round(p.length[j] * 1e3, 1)}  # fmt: skip
    return info


def pipeline36(workers, log):
    from gwmap.pipeline import run
    from gwmap.simulate.executors import ProcessExecutor, SerialExecutor

    sc = resolve_scenario("paper")
    data = yaml.safe_load(sc.source_text)
    data["simulation"]["model"] = "ray"
    data["transducer"]["directions_deg"] = list(range(0, 360, 10))
    sc = parse_scenario(yaml.safe_dump(data, sort_keys=False))
    ex = SerialExecutor() if workers == 1 else ProcessExecutor(workers)
    log(f"pipeline: paper, ray, 36 directions, {workers} worker(s) ...")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        metrics, acq = run(sc, Path(d) / "out", executor=ex, figures=False)
        total = time.perf_counter() - t0
    return {"n_frames": int(acq.n_frames), "workers": workers, "simulation_time_s": acq.wall_time,
            "mapping_time_s": metrics.get("mapping_time_s"), "total_s": total,
            "range_fit_nmse": metrics.get("range_fit_nmse"), "edge_f1": metrics.get("edge_f1")}  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper", help="built-in name or scenario file (default paper)")
    ap.add_argument("--every", type=int, default=12, help="compare every n-th frame (default 12)")
    ap.add_argument("--all", action="store_true", help="compare every frame")
    ap.add_argument("--plates", default=None, help="comma-separated: the scenario, lshape, roundhole (default all three)")
    ap.add_argument("--pipeline36", action="store_true", help="also time gwmap.pipeline.run of paper, 36 directions")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for --pipeline36 (default 2)")
    args = ap.parse_args(argv)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    every = 1 if args.all else max(1, args.every)
    names = args.plates.split(",") if args.plates else [args.scenario, "lshape", "roundhole"]
    result = {"benchmark": "compare_models", "targets": {"median_us": 1.0, "p95_us": 3.0, "speed_ratio": 100},
              "plates": {}}  # fmt: skip
    for name in names:
        result["plates"][name] = compare(plate_scenario(name), every, log)
    if args.pipeline36:
        result["paper_36_directions"] = pipeline36(args.workers, log)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
