"""Top view of the plate, robot path and EMAT poses (paper Figs. 4 and 10)."""

import numpy as np
from matplotlib.patches import Polygon

from ..errors import GwmapError
from ..units import to_mm
from ._common import _array, _legend, _points, _positive

__all__ = ["plot_scenario"]


def plot_scenario(
    ax,
    outline,
    holes=(),
    wall_loss=(),
    path=None,
    probe_positions=None,
    probe_angles=None,
    receiver_offset=None,
    every=1,
    *,
    arrow_length=None,
):
    """Plate geometry, robot path and EMAT poses, top view (paper Figs. 4 and 10).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    outline : (n, 2) array_like of float
        Plate outline [m] (closed implicitly); filled light grey.
    holes : sequence of (k, 2) array_like of float
        Through holes [m]; white with a black edge.
    wall_loss : sequence of ((k, 2) array_like, float)
        Wall-loss regions: polygon [m] and remaining thickness [m]; hatched
        orange, labelled with the thickness in mm.
    path : (m, 2) array_like of float, optional
        Robot path polyline [m].
    probe_positions : (p, 2) or (p, 3) array_like of float, optional
        EMAT centres [m]; a third column is taken as the wave-axis angle
        [rad] when ``probe_angles`` is not given.
    probe_angles : float or (p,) array_like of float, optional
        Wave-axis angle of each pose, counter-clockwise from +x [rad]. Each
        drawn pose is a pair of arrows along the axis: filled towards the
        + receiver side, hollow towards the - side (the EMAT is bidirectional).
    receiver_offset : float, optional
        Receiver distance s from the EMAT centre along the axis [m]; the two
        receivers are drawn as dots (filled: + side, hollow: - side).
    every : int
        Draw every ``every``-th pose (and receiver pair).
    arrow_length : float, optional
        Length of each arrow [m]; default 4 % of the outline's larger extent.

    Returns
    -------
    dict
        ``"plate"``: Polygon; ``"holes"``: list of Polygon; ``"wall_loss"``:
        list of Polygon; ``"wall_loss_labels"``: list of Text; ``"path"``:
        Line2D or None; ``"probes"``: list of Quiver (+ side, - side) or of one
        Line2D of centres without angles; ``"receivers"``: list of Line2D
        (- side, + side); ``"legend"``: Legend.
    """
    plate = _points("outline", outline, min_points=3)
    out = {"holes": [], "wall_loss": [], "wall_loss_labels": [], "path": None,
           "probes": [], "receivers": []}
    _draw_plate(ax, plate, holes, wall_loss, out)
    if path is not None:
        p = to_mm(_points("path", path))
        (out["path"],) = ax.plot(p[:, 0], p[:, 1], color="tab:blue", linewidth=1.2,
                                 label="robot path", zorder=3)
    if probe_positions is not None:
        _draw_poses(ax, plate, probe_positions, probe_angles, receiver_offset, every, arrow_length, out)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    out["legend"] = _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small")
    return out


def _draw_plate(ax, plate, holes, wall_loss, out):
    """Plate, holes and labelled wall-loss regions, stored in ``out`` under their keys.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    plate : (n, 2) ndarray of float
        Checked plate outline [m].
    holes, wall_loss
        As in :func:`plot_scenario`.
    out : dict
        The result of :func:`plot_scenario`, filled in place.
    """
    out["plate"] = ax.add_patch(Polygon(to_mm(plate), closed=True, facecolor="0.85",
                                        edgecolor="black", linewidth=1.0, label="plate", zorder=1))
    for i, h in enumerate(holes):
        hole = _points(f"holes[{i}]", h, min_points=3)
        out["holes"].append(ax.add_patch(Polygon(
            to_mm(hole), closed=True, facecolor="white", edgecolor="black", linewidth=1.0,
            label="hole" if i == 0 else "_nolegend_", zorder=2)))
    for i, item in enumerate(wall_loss):
        try:
            poly, t = item
        except (TypeError, ValueError):
            raise GwmapError(f"wall_loss[{i}] must be (polygon (k, 2) [m], thickness [m])") from None
        poly = _points(f"wall_loss[{i}] polygon", poly, min_points=3)
        t = _positive(f"wall_loss[{i}] thickness [m]", t, allow_zero=True)
        out["wall_loss"].append(ax.add_patch(Polygon(
            to_mm(poly), closed=True, facecolor="orange", alpha=0.6, edgecolor="darkorange",
            hatch="//", linewidth=1.0, label="wall loss" if i == 0 else "_nolegend_", zorder=2)))
        cx, cy = to_mm(_centroid(poly))
        out["wall_loss_labels"].append(ax.text(cx, cy, f"{to_mm(t):.1f} mm", ha="center",
                                               va="center", fontsize="small", zorder=5))


def _draw_poses(ax, plate, probe_positions, probe_angles, receiver_offset, every, arrow_length, out):
    """EMAT centres (dots), or wave-axis arrows and receivers where the angles are known.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    plate : (n, 2) ndarray of float
        Checked plate outline [m]; its extent sets the default arrow length.
    probe_positions, probe_angles, receiver_offset, every, arrow_length
        As in :func:`plot_scenario`.
    out : dict
        The result of :func:`plot_scenario`; ``"probes"`` and ``"receivers"``
        are filled in place.
    """
    pos = _array("probe_positions", probe_positions, ndim=2)
    if pos.shape[1] not in (2, 3):
        raise GwmapError(f"probe_positions has shape {pos.shape}; use (p, 2) or (p, 3) [m, m, rad]")
    if probe_angles is None and pos.shape[1] == 3:
        probe_angles = pos[:, 2]
    pos = pos[:, :2]
    if not np.all(np.isfinite(pos)):
        raise GwmapError("probe_positions contains NaN or infinite coordinates")
    if not (isinstance(every, (int, np.integer)) and every >= 1):
        raise GwmapError(f"every={every!r} must be an integer >= 1")
    sel = np.arange(0, pos.shape[0], int(every))
    c = pos[sel]
    if probe_angles is None:
        if receiver_offset is not None:
            raise GwmapError("receiver_offset needs the wave-axis angles: give probe_angles "
                             "or (p, 3) probe_positions")
        (dots,) = ax.plot(*to_mm(c).T, "r.", linestyle="none", label="EMAT position", zorder=4)
        out["probes"].append(dots)
        return
    ang = np.broadcast_to(_array("probe_angles", probe_angles), (pos.shape[0],))
    if not np.all(np.isfinite(ang)):
        raise GwmapError("probe_angles contains NaN or infinite values")
    u = np.column_stack([np.cos(ang[sel]), np.sin(ang[sel])])
    if arrow_length is None:
        arrow_length = 0.04 * float(np.ptp(plate, axis=0).max())
    L = to_mm(float(arrow_length))
    cm = to_mm(c)
    q_kw = dict(angles="xy", scale_units="xy", scale=1.0, width=0.004, zorder=4)
    qp = ax.quiver(cm[:, 0], cm[:, 1], L * u[:, 0], L * u[:, 1], color="red",
                   label="EMAT wave axis (+ side)", **q_kw)
    qm = ax.quiver(cm[:, 0], cm[:, 1], -L * u[:, 0], -L * u[:, 1], color="white",
                   edgecolor="red", linewidth=0.6, label="EMAT wave axis (- side)", **q_kw)
    out["probes"] = [qp, qm]
    if receiver_offset is not None:
        s = _positive("receiver_offset [m]", receiver_offset)
        for side, face in ((-1, "white"), (1, "black")):
            r = to_mm(c + side * s * u)
            (dots,) = ax.plot(r[:, 0], r[:, 1], "o", markersize=3, markerfacecolor=face,
                              markeredgecolor="black", markeredgewidth=0.6,
                              linestyle="none", zorder=5,
                              label=f"receiver {'+' if side > 0 else '-'}")
            out["receivers"].append(dots)


def _centroid(poly):
    """Area centroid of a simple polygon (n, 2); the vertex mean if degenerate."""
    x, y = poly[:, 0], poly[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-30:
        return poly.mean(axis=0)
    return np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6.0 * area)
