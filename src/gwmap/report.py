"""Run-folder figures and the Markdown report (the layer above the pipeline's numbers)."""

from pathlib import Path

import numpy as np

from .io import atomic_write_text
from .probe import ProbePhysics
from .ranging import path_envelopes

__all__ = ["write_figures", "write_report"]


def _frame_to_show(result, n_frames):
    """A frame with echoes on both sides if there is one (for the A-scan figures)."""
    e = result.echoes
    both = [k for k in range(n_frames) if np.any((e.frame == k) & (e.side > 0)) and np.any((e.frame == k) & (e.side < 0))]
    return both[len(both) // 2] if both else n_frames // 2


def write_figures(out_dir, scans, scenario, result):
    """Write the run's PNG figures.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Run folder; the figures are written into it.
    scans : gwmap.scans.ScanSet
        The scans that were mapped.
    scenario : gwmap.scenario.Scenario or None
        The simulated scenario; None for measured scans, which have no truth
        and so get no scenario, range-fit, dispersion or directivity figure.
    result : gwmap.pipeline.MapResult
        Echoes, on-axis ranges and occupancy map of the run.

    Returns
    -------
    dict
        Figure name -> file name, in the order the report shows them.
    """
    out = Path(out_dir)
    k = _frame_to_show(result, scans.n_frames)
    figs = {}
    if scenario is not None:
        figs["scenario"] = _scenario_figure(out, scans, scenario)
    figs["ascan"] = _ascan_figure(out, scans, k)
    figs["envelopes"] = _envelopes_figure(out, scans, result, k)
    figs["map"] = _map_figure(out, scans, scenario, result)
    if scenario is not None:
        figs["range_fit"] = _range_fit_figure(out, scans, scenario, result)
        figs["dispersion"] = _dispersion_figure(out, scenario)
        figs["directivity"] = _directivity_figure(out, result)
    return figs


# Each figure helper imports gwmap.plot itself: matplotlib loads only when figures are written.


def _scenario_figure(out, scans, scenario):
    """scenario.png: plate, path (when the scenario has a robot) and (every 40th of the) EMAT
    poses; returns the file name."""
    from . import plot

    pl = scenario.plate
    h = scans.header
    fig, ax = plot.new_figure(figsize=(6, 6))
    every = max(1, scans.n_frames // 40)
    robot = scenario.robot  # None for measured scans with a truth plate: no planned path to draw
    plot.plot_scenario(
        ax, pl.outline, holes=list(pl.holes), wall_loss=[(w.polygon, w.thickness) for w in pl.wall_loss],
        path=None if robot is None else robot.path, probe_positions=scans.probe_positions, probe_angles=scans.probe_angles,
        receiver_offset=h.receiver_offset, every=every,
    )  # fmt: skip
    ax.set_title(f"{scenario.name}: plate, {'path and ' if robot is not None else ''}EMAT axes")
    plot.save_figure(fig, out / "scenario.png")
    return "scenario.png"


def _ascan_figure(out, scans, k):
    """ascan.png: the raw receiver pair of frame ``k``; returns the file name."""
    from . import plot

    fig, ax = plot.new_figure(figsize=(7, 3.5))
    plot.plot_ascan(ax, scans.times(), scans.samples[k])
    ax.set_title(f"A-scan pair, frame {k}")
    plot.save_figure(fig, out / "ascan.png")
    return "ascan.png"


def _envelopes_figure(out, scans, result, k):
    """envelopes.png: frame ``k``'s envelopes with its echoes marked; returns the file name."""
    from . import plot

    h = scans.header
    x, env, _ = path_envelopes(scans, "envelope", frames=[k])
    tau = result.probe.chain_delay if result.probe is not None else ProbePhysics.from_header(h).chain_delay
    t = x / h.group_velocity + tau
    e = result.echoes
    m = e.frame == k
    # an echo at range R on side c peaks at path 2R - s on its own receiver
    echoes = [((2 * r - h.receiver_offset) / h.group_velocity + tau, int(sd), float("nan"), float(r)) for r, sd in zip(e.range[m], e.side[m])]
    fig, ax = plot.new_figure(figsize=(7, 3.5))
    plot.plot_echo_envelopes(ax, t, env[0], echoes=echoes)
    ax.set_title(f"Frame {k}: time-domain envelopes after direct-wave removal (paper Fig. 8)\nmarkers: dispersion-compensated echo ranges", fontsize=10)
    plot.save_figure(fig, out / "envelopes.png")
    return "envelopes.png"


def _map_figure(out, scans, scenario, result):
    """map.png: the occupancy map with path and true boundary; returns the file name."""
    from . import plot

    occ = result.occupancy
    fig, ax = plot.new_figure(figsize=(6.5, 6))
    boundary = scenario.plate.boundary_rings() if scenario is not None else None
    wl = getattr(result, "wall_loss", None)
    if scenario is not None and wl is not None:  # the wall-loss regions' true outlines too
        boundary = list(boundary) + [np.asarray(w.polygon) for w in scenario.plate.thickness_regions]
    art = plot.plot_map(ax, occ.probability, occ.grid.extent, path=scans.probe_positions, true_boundary=boundary,
                        wall_loss=None if wl is None else wl.layer.flagged)  # fmt: skip
    fig.colorbar(art["image"], ax=ax, label="occupancy probability [-]")
    # show the observed region (the grid itself reaches the scans' full range)
    xmin, ymin, xmax, ymax = scenario.plate.bounds if scenario is not None else _observed_bounds(occ)
    pad = 0.08 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim((xmin - pad) * 1e3, (xmax + pad) * 1e3)
    ax.set_ylim((ymin - pad) * 1e3, (ymax + pad) * 1e3)
    ax.set_title("Occupancy grid map (paper Fig. 11)" if wl is None else "Edges (black/yellow) and wall loss below d_c (orange), paper Fig. 2")
    plot.save_figure(fig, out / "map.png")
    return "map.png"


def _observed_bounds(occ):
    """(xmin, ymin, xmax, ymax) [m] of the cells any scan updated (the grid origin if none)."""
    seen = np.argwhere(occ.log_odds != 0)
    lo = occ.grid.origin + seen.min(axis=0)[::-1] * occ.grid.resolution if len(seen) else np.array(occ.grid.origin)
    hi = occ.grid.origin + (seen.max(axis=0)[::-1] + 1) * occ.grid.resolution if len(seen) else lo + 1e-3
    return lo[0], lo[1], hi[0], hi[1]


def _range_fit_figure(out, scans, scenario, result):
    """range_fit.png: estimated against reference range per scan; returns the file name."""
    from . import plot
    from .evaluate import range_fit_nmse, reference_ranges

    ref = reference_ranges(scenario.plate, scans).ravel()
    est = result.echoes.first_ranges().ravel()
    axis = result.on_axis.ravel() if result.on_axis is not None else None
    fig, ax = plot.new_figure(figsize=(8, 3.5))
    plot.plot_range_fit(ax, ref, est, nmse=range_fit_nmse(ref, est), on_axis=axis)
    plot.save_figure(fig, out / "range_fit.png")
    return "range_fit.png"


def _dispersion_figure(out, scenario):
    """dispersion.png: SH dispersion with the transducer's operating point; returns the file name."""
    from . import plot

    tr = scenario.transducer
    fig, (a1, a2) = plot.new_figure(1, 2, figsize=(10, 4))
    plot.plot_dispersion(a1, a2, scenario.material, scenario.plate.thickness, operating=(tr.mode, tr.frequency))
    plot.save_figure(fig, out / "dispersion.png")
    return "dispersion.png"


def _directivity_figure(out, result):
    """directivity.png: the analytic directivity over the full circle; returns the file name."""
    from . import plot

    fig, ax = plot.new_figure(subplot_kw={"projection": "polar"}, figsize=(5, 5))
    th = np.linspace(-np.pi, np.pi, 721)
    plot.plot_directivity(ax, th, result.directivity(np.abs(th)), label="analytic D(theta)")
    plot.save_figure(fig, out / "directivity.png")
    return "directivity.png"


_ROWS = (
    ("range_fit_nmse", "Range fit (NMSE) of the on-axis estimator: first echo kept where delay / range rate put it on the axis", "{:.3f}"),
    ("range_detection_rate", "Share of (pose, direction, side) with an on-axis estimate", "{:.3f}"),
    ("range_fit_nmse_first_echo", "Range fit (NMSE) of the raw first echo (the reference work's estimator; it reached 0.78)", "{:.3f}"),
    ("range_detection_rate_first_echo", "Share of (pose, direction, side) with a first echo", "{:.3f}"),
    ("range_fit_nmse_axis", "Range fit (NMSE) of the first echo confirmed by the range rate alone", "{:.3f}"),
    ("range_detection_rate_axis", "Share of sides confirmed by the range rate alone", "{:.3f}"),
    ("range_fit_nmse_specular", "Range fit (NMSE) of the first echo against the geometric first specular return in the beam", "{:.3f}"),
    ("range_detection_rate_specular", "Share of sides with a specular return that have an echo", "{:.3f}"),
    ("edge_precision", "Edge precision", "{:.3f}"),
    ("edge_recall", "Edge recall", "{:.3f}"),
    ("edge_f1", "Edge F1", "{:.3f}"),
    ("edge_tolerance_mm", "Edge tolerance [mm]", "{:.1f}"),
    ("observable_fraction", "Share of the boundary the path could show (specular foot points in the beam)", "{:.3f}"),
    ("edge_recall_observable", "Edge recall over the observable boundary", "{:.3f}"),
    ("edge_f1_observable", "Edge F1 over the observable boundary", "{:.3f}"),
    ("corner_recall", "Corner recall (corners <= 120 deg in sight of the path)", "{:.3f}"),
    ("chamfer_mm", "Chamfer distance [mm]", "{:.2f}"),
    ("free_precision", "Share of the free cells (p < 0.25) on the solid plate", "{:.3f}"),
    ("free_recall", "Share of the solid plate in the map that is free", "{:.3f}"),
    ("n_scans", "Scans", "{}"),
    ("n_echoes", "Echoes", "{}"),
    ("resolution_mm", "Map resolution [mm]", "{:.2f}"),
    ("model", "Forward model", "{}"),
    ("simulation_time_s", "Simulation time [s]", "{:.1f}"),
    ("mapping_time_s", "Ranging + mapping time [s]", "{:.2f}"),
    ("wall_time_s", "Wall time [s]", "{:.1f}"),
    ("wall_loss_regions", "Wall-loss regions thinner than SH1's cutoff thickness (truth)", "{:d}"),
    ("wall_loss_detection_rate", "Share of them a flagged wall-loss region overlaps", "{:.2f}"),
    ("wall_loss_false_regions", "Flagged wall-loss regions overlapping none of them", "{:d}"),
    ("wall_loss_iou", "Wall-loss IoU (flagged cells against the true regions below cutoff)", "{:.2f}"),
    ("wall_loss_thickness_error_mm", "Median remaining-thickness error where estimated [mm]", "{:.2f}"),
)


def metrics_rows(metrics):
    """(label, formatted value) rows of the metrics that are present."""
    rows = []
    for key, label, fmt in _ROWS:
        if key in metrics:
            v = metrics[key]
            rows.append((label, "n/a" if v is None else fmt.format(v)))
    skipped = metrics.get("frames_skipped")
    if isinstance(skipped, dict):
        text = ", ".join(f"{k} {v}" for k, v in sorted(skipped.items()) if v) or "none"
        rows.append(("Frames skipped by the data checks (reason count)", text))
    return rows


def _mm(v, fmt="{:.1f}"):
    return "n/a" if v is None else fmt.format(v)


def wall_loss_rows(metrics):
    """Markdown lines of the wall-loss table (per true region: detected, area, thickness
    bound and estimate; else per flagged region), none without a wall-loss layer."""
    table, flagged = metrics.get("wall_loss_table"), metrics.get("wall_loss_flagged")
    if table is None and flagged is None:
        return []
    lines = ["## Wall loss", ""]
    if table is not None:
        lines += ["| true region | remaining [mm] | area [mm^2] | detected | thickness bound [mm] | estimated [mm] |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for i, r in enumerate(table, 1):
            kind = " (shallow, above d_c)" if r.get("shallow") else ""
            lines.append(f"| {i}{kind} | {r['thickness_mm']:.1f} | {r['area_mm2']:.0f} | {'yes' if r['detected'] else 'no'} | "
                         f"{'< ' + _mm(r['bound_mm']) if r['bound_mm'] is not None else 'n/a'} | {_mm(r['estimated_mm'])} |")  # fmt: skip
    else:
        lines += ["| flagged region | centroid [mm] | area [mm^2] | thickness bound [mm] | estimated [mm] |", "|---|---|---|---|---|"]
        for i, r in enumerate(flagged, 1):
            c = r["centroid_mm"]
            lines.append(f"| {i} | ({c[0]:.0f}, {c[1]:.0f}) | {r['area_mm2']:.0f} | < {r['thickness_bound_mm']:.1f} | "
                         f"{_mm(r['thickness_mm'])} |")  # fmt: skip
    return lines + [""]


def write_report(out_dir, scenario, metrics, figures):
    """report.md with the metrics table and the figures."""
    name = scenario.name if scenario is not None else "measured scans"
    lines = [f"# gwmap run: {name}", "", f"gwmap {metrics.get('gwmap_version', '')}", "", "| measure | value |", "|---|---|"]
    lines += [f"| {label} | {value} |" for label, value in metrics_rows(metrics)]
    lines.append("")
    lines += wall_loss_rows(metrics)
    captions = {
        "scenario": "Plate, robot path and EMAT wave axes (paper Figs. 4 and 10)",
        "map": "Occupancy grid map with the true boundary (cyan) and the path (red) (paper Fig. 11)",
        "range_fit": "Range estimates against the on-axis reference range, every (pose, direction, side): the on-axis estimator (`range_fit_nmse`, red) over the raw first echo (the reference work's estimator, `range_fit_nmse_first_echo`, grey)",
        "envelopes": "Receiver envelopes after direct-wave subtraction, picked echoes marked (paper Fig. 8)",
        "ascan": "Raw A-scan pair of the same frame",
        "dispersion": "SH dispersion with the operating point (paper Fig. 6); c_g is the exact value (the paper quotes 2159 m/s from GUIGUW)",
        "directivity": "Analytic PPM EMAT directivity (paper Figs. 7 and 9)",
    }
    for key, fname in figures.items():
        lines += [f"## {captions.get(key, key)}", "", f"![{key}]({fname})", ""]
    atomic_write_text(Path(out_dir) / "report.md", "\n".join(lines))
