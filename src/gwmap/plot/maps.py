"""Evaluation and map figures: range fit per scan and the occupancy map (paper Fig. 11)."""

import math

import numpy as np
from matplotlib.collections import LineCollection

from ..errors import GwmapError
from ..units import to_mm
from ._common import _array, _legend, _points

__all__ = ["REFERENCE_NMSE", "plot_range_fit", "plot_map"]

#: NMSE goodness of fit of the reference work (its Sec. IV).
REFERENCE_NMSE = 0.78


# -- range fit ----------------------------------------------------------------------------


def plot_range_fit(ax, reference, estimate, nmse=None, on_axis=None, on_axis_nmse=None):
    """Estimated versus reference range per scan, with the NMSE fit in the title.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    reference : (n,) array_like of float
        Reference range [m] (EMAT centre to the first boundary along the
        axis); NaN where there is none.
    estimate : (n,) array_like of float
        Estimated range [m] (the first echo); NaN where no echo was found (not
        drawn, counted in the legend).
    nmse : float, optional
        Goodness of fit of ``estimate``; if None it is computed here with the
        same formula over the pairs that have both values.
    on_axis : (n,) array_like of float, optional
        A second estimate [m], the on-axis estimator (NaN where it abstains):
        drawn over the first echo, and its fit leads the title.
    on_axis_nmse : float, optional
        Its goodness of fit (computed here if None).

    Returns
    -------
    dict
        ``"reference"``, ``"estimate"`` (and ``"on_axis"``): Line2D; ``"title"``:
        Text; ``"legend"``: Legend.
    """
    from ..evaluate import range_fit_nmse  # the one definition (DESIGN.md section 4)

    ref = _array("reference", reference, ndim=1)
    est = _array("estimate", estimate, ndim=1)
    if ref.shape != est.shape:
        raise GwmapError(f"reference {ref.shape} and estimate {est.shape} must have the same shape")
    if nmse is None:
        nmse = range_fit_nmse(ref, est)

    def fmt(v):
        return "n/a" if v is None or not math.isfinite(float(v)) else f"{float(v):.2f}"

    idx = np.arange(ref.size)
    found = int(np.isfinite(est).sum())
    # markers, not a line: consecutive entries alternate sides and directions
    (lr,) = ax.plot(idx, to_mm(ref), linestyle="none", marker="_", markersize=5, color="black", label="reference")
    out = {"reference": lr}
    if on_axis is None:
        (le,) = ax.plot(idx, to_mm(est), linestyle="none", marker=".", color="tab:red",
                        label=f"estimate ({found} of {ref.size})")  # fmt: skip
        title = f"Range fit NMSE = {fmt(nmse)} (reference work: {REFERENCE_NMSE:.2f})"
    else:
        axis = _array("on_axis", on_axis, ndim=1)
        if axis.shape != ref.shape:
            raise GwmapError(f"reference {ref.shape} and on_axis {axis.shape} must have the same shape")
        if on_axis_nmse is None:
            on_axis_nmse = range_fit_nmse(ref, axis)
        (le,) = ax.plot(idx, to_mm(est), linestyle="none", marker="o", markersize=3, markerfacecolor="none",
                        color="0.6", label=f"first echo ({found} of {ref.size})")  # fmt: skip
        (la,) = ax.plot(idx, to_mm(axis), linestyle="none", marker=".", color="tab:red",
                        label=f"on-axis estimate ({int(np.isfinite(axis).sum())} of {ref.size})")  # fmt: skip
        out["on_axis"] = la
        title = (f"Range fit NMSE = {fmt(on_axis_nmse)} on-axis, {fmt(nmse)} first echo "
                 f"(reference work: {REFERENCE_NMSE:.2f})")  # fmt: skip
    out["estimate"] = le
    out["title"] = ax.set_title(title, fontsize="medium")
    ax.set_xlabel("Scan index [-]")
    ax.set_ylabel("Range [mm]")
    ax.grid(True, linewidth=0.3)
    out["legend"] = _legend(ax, loc="best")
    return out


# -- occupancy map (Fig. 11) --------------------------------------------------------------


def plot_map(ax, probability, extent, occupied_threshold=0.65, path=None, true_boundary=None, wall_loss=None):
    """Occupancy-probability map with occupied cells, path and true boundary (paper Fig. 11).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    probability : (ny, nx) array_like of float
        Occupancy probability in [0, 1], indexed ``[iy, ix]`` with cell
        ``[0, 0]`` at the lower left; NaN is drawn transparent. Grey scale:
        free white, unknown (0.5) grey, occupied black.
    extent : (4,) array_like of float
        ``(xmin, xmax, ymin, ymax)`` of the grid's outer cell edges [m].
    occupied_threshold : float
        Cells with p > threshold are overlaid in yellow (nav2's
        ``occupied_thresh`` 0.65 by default).
    path : (m, 2) array_like of float, optional
        Robot path [m], drawn red.
    true_boundary : sequence of (k, 2) array_like of float, optional
        True boundary rings or polylines [m], drawn as thin cyan lines.
    wall_loss : (ny, nx) array_like of bool, optional
        Flagged wall-loss cells on the same grid, drawn orange over the edge map
        (the reference work's Fig. 2).

    Returns
    -------
    dict
        ``"image"``: AxesImage of the probability (pass to
        ``fig.colorbar``); ``"occupied"``: AxesImage of the overlay;
        ``"path"``: Line2D or None; ``"boundary"``: LineCollection or None.
    """
    p = _array("probability", probability, ndim=2)
    ext = _array("extent", extent, ndim=1, shape=(4,))
    if not (np.all(np.isfinite(ext)) and ext[0] < ext[1] and ext[2] < ext[3]):
        raise GwmapError(f"extent={tuple(ext)} must be finite (xmin, xmax, ymin, ymax) with min < max [m]")
    if not 0.0 <= occupied_threshold <= 1.0:
        raise GwmapError(f"occupied_threshold={occupied_threshold!r} must be in [0, 1]")
    ext_mm = tuple(float(v) for v in to_mm(ext))
    im = ax.imshow(p, origin="lower", extent=ext_mm, cmap="gray_r", vmin=0.0, vmax=1.0,
                   interpolation="nearest", zorder=1)
    rgba = np.zeros(p.shape + (4,))
    occ = np.nan_to_num(p, nan=0.0) > occupied_threshold
    rgba[occ] = (1.0, 0.9, 0.0, 1.0)
    occ_im = ax.imshow(rgba, origin="lower", extent=ext_mm, interpolation="nearest", zorder=2)
    out = {"image": im, "occupied": occ_im, "path": None, "boundary": None, "wall_loss": None}
    if wall_loss is not None:
        wl = _array("wall_loss", wall_loss, ndim=2)
        if wl.shape != p.shape:
            raise GwmapError(f"wall_loss shape {wl.shape} must match probability {p.shape}")
        wl_rgba = np.zeros(p.shape + (4,))
        wl_rgba[wl.astype(bool)] = (1.0, 0.5, 0.0, 0.85)
        out["wall_loss"] = ax.imshow(wl_rgba, origin="lower", extent=ext_mm, interpolation="nearest", zorder=2.5)
    if true_boundary is not None:
        segs = [to_mm(_points(f"true_boundary[{i}]", b, min_points=2))
                for i, b in enumerate(true_boundary)]
        if segs:
            lc = LineCollection(segs, colors="cyan", linewidths=0.8, zorder=3, label="true boundary")
            out["boundary"] = ax.add_collection(lc, autolim=False)
    if path is not None:
        pm = to_mm(_points("path", path))
        (out["path"],) = ax.plot(pm[:, 0], pm[:, 1], color="red", linewidth=1.0,
                                 label="robot path", zorder=4)
    ax.set_xlim(ext_mm[0], ext_mm[1])
    ax.set_ylim(ext_mm[2], ext_mm[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Occupancy map (yellow: p > {occupied_threshold:g})", fontsize="medium")
    return out
