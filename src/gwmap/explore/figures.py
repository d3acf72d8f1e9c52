"""The explore run's figures: the two curves, and the map growing (an animated GIF).

Plotting sits beside the loop, imported only when figures are asked for.
"""

from __future__ import annotations

import numpy as np

__all__ = ["write_explore_figure", "write_explore_gif", "plot_curves"]


def plot_curves(axes, ex_curve, fx_curve):
    """Edge F1 (``axes[0]``) and map entropy (``axes[1]``) against driven length, the
    explored path and the fixed path; returns the lines."""
    lines = []
    for curve, label, style in ((ex_curve, "explore", "C3-"), (fx_curve, "fixed path", "C0--")):
        x = [p["length_mm"] for p in curve]
        f1 = [np.nan if p["edge_f1"] is None else p["edge_f1"] for p in curve]
        lines += axes[0].plot(x, f1, style, marker=".", label=label)
        lines += axes[1].plot(x, [p["entropy_bits"] for p in curve], style, marker=".", label=label)
    axes[0].set_ylabel("edge F1")
    axes[1].set_ylabel("map entropy [bits/cell]")
    for ax in axes:
        ax.set_xlabel("path length [mm]")
        ax.grid(True, alpha=0.3)
        ax.legend()
    return lines


def write_explore_figure(path, ex_curve, fx_curve):
    """explore.png: both curves side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plot import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    plot_curves(axes, ex_curve, fx_curve)
    fig.suptitle("explored path against the scenario's fixed path")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def _rings(plate):
    for ring in [plate.outline, *plate.holes]:
        r = np.vstack([ring, ring[:1]]) * 1e3
        yield r[:, 0], r[:, 1]


def write_explore_gif(path, scenario, res, fixed_poses, n_frames):
    """explore.gif: the map after each round (at most ``n_frames`` of them), the path
    driven so far in red, the true plate in green, the fixed path dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter

    cks = list(res.checkpoints)
    pick = np.unique(np.linspace(0, len(cks) - 1, min(n_frames, len(cks))).round().astype(int))
    fig, ax = plt.subplots(figsize=(5, 5))
    writer = PillowWriter(fps=3)
    tmp = path.with_name(f".{path.name}.tmp.gif")
    with writer.saving(fig, str(tmp), dpi=72):
        for i in pick:
            c = cks[i]
            ax.clear()
            occ = c.result.occupancy
            ext = np.asarray(occ.grid.extent) * 1e3
            ax.imshow(occ.probability, origin="lower", extent=ext, cmap="gray_r", vmin=0, vmax=1)
            for x, y in _rings(scenario.plate):
                ax.plot(x, y, "g-", lw=1)
            ax.plot(fixed_poses[:, 0] * 1e3, fixed_poses[:, 1] * 1e3, "b:", lw=1)
            n_pose = c.n_frames // len(scenario.transducer.directions)
            ax.plot(res.poses[:n_pose, 0] * 1e3, res.poses[:n_pose, 1] * 1e3, "r-", lw=1.5)
            ax.set_title(f"{c.length * 1e3:.0f} mm driven")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            writer.grab_frame()
    plt.close(fig)
    tmp.replace(path)
    return path
