"""Figures without pyplot, atomic PNG writing, and the argument checks every plot shares."""

from io import BytesIO
import math
import os
from pathlib import Path
import tempfile

import numpy as np
from matplotlib.figure import Figure

from ..errors import GwmapError

__all__ = ["new_figure", "save_figure"]


def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8), subplot_kw=None, *, layout="constrained"):
    """Make a figure and its axes without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        Grid of subplots.
    figsize : (2,) tuple of float
        Figure size [inch].
    subplot_kw : dict, optional
        Passed to ``Figure.subplots``; ``{"projection": "polar"}`` for
        :func:`plot_directivity`.
    layout : str or None
        Figure layout engine; ``"constrained"`` (default) also handles polar
        axes and colorbars without warnings.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : Axes or ndarray of Axes
        A single Axes for a 1 x 1 grid, else as ``Figure.subplots`` with
        ``squeeze=True``.
    """
    fig = Figure(figsize=figsize, layout=layout)
    axes = fig.subplots(nrows, ncols, subplot_kw=subplot_kw, squeeze=True)
    return fig, axes


def save_figure(fig, path, dpi=150):
    """Write ``fig`` as a PNG, atomically.

    The image is rendered to memory first, then written to a temporary file in
    the target directory and moved over ``path`` with :func:`os.replace`, so
    a reader never sees a half-written file. Missing parent directories are
    created.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Target file; its suffix must be ``.png``.
    dpi : float
        Resolution [dots per inch].

    Returns
    -------
    pathlib.Path
        The written file.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise GwmapError(f"figure path {str(path)!r} must end in .png (save_figure writes PNG)")
    dpi = _positive("dpi", dpi)
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    data = buf.getvalue()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


# -- validation helpers -------------------------------------------------------------------


def _array(name, value, ndim=None, shape=None):
    """``value`` as a float array, checked against ``ndim`` and ``shape`` (None: any length)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GwmapError(f"{name} must be an array of numbers ({exc})") from None
    if ndim is not None and a.ndim != ndim:
        raise GwmapError(f"{name} must have {ndim} dimension(s), got shape {a.shape}")
    if shape is not None:
        for i, n in enumerate(shape):
            if n is not None and a.shape[i] != n:
                raise GwmapError(f"{name} has shape {a.shape}; axis {i} must have length {n}")
    return a


def _points(name, value, min_points=1):
    """(n, 2) float array of finite points [m]."""
    a = _array(name, value, ndim=2, shape=(None, 2))
    if a.shape[0] < min_points:
        raise GwmapError(f"{name} needs at least {min_points} points, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        raise GwmapError(f"{name} contains NaN or infinite coordinates")
    return a


def _positive(name, value, allow_zero=False):
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``)."""
    v = float(value)
    if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise GwmapError(f"{name}={value!r} must be a finite number {'>=' if allow_zero else '>'} 0")
    return v


def _legend(ax, **kw):
    """Legend at a fixed place (``loc="best"`` can warn on large data)."""
    kw.setdefault("loc", "upper right")
    kw.setdefault("fontsize", "small")
    return ax.legend(**kw)
