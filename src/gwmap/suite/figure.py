"""Figures of a suite run: distributions of edge F1 per step, model and sweep value.

Each plotting function takes a matplotlib ``Axes`` and the suite's rows, draws
box plots with the single plates as points over them (a few plates are a
scatter, not a distribution), and returns a ``dict`` of its artists. No pyplot:
:func:`suite_figure` builds a plain Figure with :func:`gwmap.plot.new_figure`,
written with :func:`gwmap.plot.save_figure` (Agg, atomic).
"""

from __future__ import annotations

import json

import numpy as np

from ..plot import new_figure, save_figure

__all__ = ["plot_metric_by", "suite_figure", "save_suite_figure"]

#: metric a suite figure shows unless told otherwise
DEFAULT_METRIC = "edge_f1"


def _label(key, value):
    if key == "step_mm":
        return f"{value:g} mm"
    if key == "n_directions":
        return f"{value} dir"
    if key == "sweep_value":
        return json.dumps(value)
    return str(value)


def _values(rows, metric):
    return [r.get(metric) for r in rows if "error" not in r and isinstance(r.get(metric), (int, float))]


def plot_metric_by(ax, rows, by=("step_mm",), metric=DEFAULT_METRIC, title=None):
    """Box plot of ``metric`` per group of rows, the single cases as points.

    Parameters
    ----------
    ax : matplotlib Axes
    rows : list of dict  suite rows (:func:`gwmap.suite.run_suite`); rows with
        an ``error`` or without the metric are left out
    by : sequence of str  row keys that form the groups (e.g. ``("model", "step_mm")``)
    metric : str  row key plotted (a value in [0, 1] for the edge measures)
    title : str or None

    Returns
    -------
    dict  ``boxes`` (the boxplot dict or None when no group has a value),
        ``points`` (list of PathCollection), ``labels`` (list of str)
    """
    groups = {}
    for r in rows:
        groups.setdefault(tuple(json.dumps(r.get(k)) for k in by), []).append(r)
    labels, data = [], []
    for key, members in groups.items():
        labels.append(" / ".join(_label(k, json.loads(v)) for k, v in zip(by, key)))
        data.append(np.asarray(_values(members, metric), dtype=float))
    points, boxes = [], None
    pos = np.arange(1, len(data) + 1)
    if any(len(d) for d in data):
        boxes = ax.boxplot([d if len(d) else [np.nan] for d in data], positions=pos, widths=0.5, showfliers=False)
        # a fixed jitter: the same rows draw the same figure
        rng = np.random.default_rng(0)
        for x, d in zip(pos, data):
            points.append(ax.scatter(x + rng.uniform(-0.15, 0.15, len(d)), d, s=10, alpha=0.6, color="tab:blue", zorder=3))
    ax.set_xticks(pos, labels, rotation=30 if len(labels) > 4 else 0)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel(metric)
    ax.grid(axis="y", alpha=0.3)
    if title:
        ax.set_title(title)
    return {"boxes": boxes, "points": points, "labels": labels}


def suite_figure(rows, metric=DEFAULT_METRIC):
    """The suite's summary figure: ``metric`` per (step, directions) and per model,
    and, for a sweep, one panel per swept value and one across the values.

    Parameters
    ----------
    rows : list of dict  suite rows
    metric : str

    Returns
    -------
    fig : matplotlib Figure
    artists : list of dict  what each panel's :func:`plot_metric_by` returned
    """
    sweep_values = []
    for r in rows:
        if r.get("sweep_key") is not None and r.get("sweep_value") not in sweep_values:
            sweep_values.append(r.get("sweep_value"))
    panels = [(rows, ("step_mm", "n_directions"), "per step and directions"), (rows, ("model",), "per model")]
    if sweep_values:
        key = next(r["sweep_key"] for r in rows if r.get("sweep_key") is not None)
        panels.append((rows, ("sweep_value",), f"per {key}"))
        for v in sweep_values:
            sub = [r for r in rows if r.get("sweep_value") == v]
            panels.append((sub, ("step_mm", "n_directions"), f"{key} = {json.dumps(v)}"))
    ncols = min(len(panels), 3)
    nrows = -(-len(panels) // ncols)
    fig, axes = new_figure(nrows, ncols, figsize=(4.2 * ncols, 3.6 * nrows))
    axes = np.atleast_1d(axes).ravel()
    artists = [plot_metric_by(ax, sub, by, metric, title) for ax, (sub, by, title) in zip(axes, panels)]
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    return fig, artists


def save_suite_figure(rows, path, metric=DEFAULT_METRIC):
    """Draw :func:`suite_figure` and write it as a PNG (atomically).

    Returns
    -------
    pathlib.Path  the written file
    """
    fig, _ = suite_figure(rows, metric)
    return save_figure(fig, path)
