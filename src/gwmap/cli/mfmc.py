"""``gwmap export-mfmc``: a scan folder's ``scans.h5`` as an MFMC file for the NDE community's tools.

The layout (which gwmap field goes where in MFMC) is documented in
:mod:`gwmap.importers.mfmc`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import GwmapError
from ._common import _out, app


@app.command("export-mfmc")
def export_mfmc(
    directory: Annotated[str, typer.Argument(help="Folder holding scans.h5.", metavar="DIR")],
    out: Annotated[
        Optional[str], typer.Option("--out", help="MFMC file to write (default: DIR/scans.mfmc).")
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing MFMC file.")] = False,
):
    """Write DIR/scans.h5 as an MFMC 2.0.0 file (one sequence; gwmap's extras keep the round trip exact)."""
    from ..importers.mfmc import write_mfmc
    from ..scans import read_scans

    d = Path(directory)
    if not d.is_dir():
        raise GwmapError(f"{d}: no such directory; give the folder that holds scans.h5")
    target = d / "scans.mfmc" if out is None else Path(out)
    if str(out).strip() == "":
        raise GwmapError("--out is empty; give the MFMC file to write")
    source = d / "scans.h5"
    if target.is_dir():
        raise GwmapError(f"--out {target}: is a directory; give a file name such as {target / 'scans.mfmc'}")
    if target.resolve() == source.resolve() or (target.exists() and source.exists() and os.path.samefile(target, source)):
        raise GwmapError(f"--out {target}: is {source}, the scans file being exported (writing it would destroy "
                         f"the scans); give another file such as {d / 'scans.mfmc'}")
    if target.exists() and not overwrite:
        raise GwmapError(f"{target} already exists; pass --overwrite to replace it, or choose another --out")
    if not target.parent.is_dir():
        raise GwmapError(f"--out {target}: the folder {target.parent} does not exist; create it first")
    scans = read_scans(source)
    write_mfmc(scans, target, overwrite=overwrite)
    _out(f"{scans.n_frames} frames of {source} written to {target} (MFMC 2.0.0)")
