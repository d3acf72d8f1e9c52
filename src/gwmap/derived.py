"""The files gwmap derives from a folder's ``scans.h5``, and their removal when it is replaced.

``gwmap map`` (and ``gwmap run`` after its simulation) writes the map, the metrics,
the report and the figures beside ``scans.h5`` (:func:`gwmap.pipeline.write_map_outputs`).
They describe those scans only (and so do ``gwmap explore``'s extras,
:data:`EXPLORE_OUTPUTS`): when ``gwmap import --overwrite`` or ``gwmap run
--overwrite`` (``simulate``) replaces ``scans.h5``, they would stand beside scans
they were not made from. :func:`remove_map_outputs` removes exactly them, by name
(:data:`MAP_OUTPUTS`), once the new ``scans.h5`` is on disk; every other file stays,
``scans.mfmc`` too (an export the user asked for, perhaps the only copy of the old
scans, perhaps the source of the import): :data:`KEPT_EXPORTS`.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["MAP_OUTPUTS", "EXPLORE_OUTPUTS", "KEPT_EXPORTS", "remove_map_outputs", "stale_exports"]

#: what the map step writes into the folder (figures: :func:`gwmap.report.write_figures`)
MAP_OUTPUTS = (
    "map.npz", "map.yaml", "map.pgm", "wall_loss.yaml", "wall_loss.pgm", "metrics.json", "report.md",
    "scenario.png", "ascan.png", "envelopes.png", "map.png", "range_fit.png", "dispersion.png", "directivity.png",
)  # fmt: skip
#: what ``gwmap explore`` adds (:mod:`gwmap.explore.outputs`), each with the start of
#: gwmap's own text where a user could have a file of that name (a pose log named
#: path.csv): only a file that starts so is removed
EXPLORE_OUTPUTS = {"path.csv": "pose,x_mm,y_mm,heading_deg,arc_mm\n", "explore.json": '{\n "explore": ',
                   "explore.png": None, "explore.gif": None}  # fmt: skip
#: exports of the scans that a replacement keeps (named in a note instead)
KEPT_EXPORTS = ("scans.mfmc",)


def remove_map_outputs(directory, keep=()) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Remove the map outputs of a folder whose ``scans.h5`` was just replaced.

    Parameters
    ----------
    directory : str or Path  the folder of ``scans.h5``
    keep : iterable of paths  files never removed (the import's source)

    Returns
    -------
    (removed, failed) : tuple of str, tuple of str  file names; a failed one could not be
        removed (permissions) and is left as it was
    """
    d = Path(directory)
    kept = set()
    for p in keep:
        try:
            kept.add(Path(p).resolve())
        except (OSError, RuntimeError):
            pass
    removed, failed = [], []
    for name in (*MAP_OUTPUTS, *EXPLORE_OUTPUTS):
        p = d / name
        try:
            if p.is_symlink() or not p.is_file() or p.resolve() in kept or not _ours(p, EXPLORE_OUTPUTS.get(name)):
                continue
            p.unlink()
            removed.append(name)
        except OSError:
            failed.append(name)
    return tuple(removed), tuple(failed)


def _ours(path, start) -> bool:
    """True when the file begins with ``start`` (None: any file of that name is gwmap's)."""
    if start is None:
        return True
    with open(path, "rb") as f:
        return f.read(len(start.encode())) == start.encode()


def stale_exports(directory) -> tuple[str, ...]:
    """The names of :data:`KEPT_EXPORTS` present in ``directory`` (exports of replaced scans)."""
    d = Path(directory)
    return tuple(name for name in KEPT_EXPORTS if (d / name).is_file())
