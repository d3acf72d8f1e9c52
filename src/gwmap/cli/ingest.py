"""``gwmap import``: measured A-scans and a pose log into DIR/scans.h5.

The command parses its options and prints; the work is
:func:`gwmap.importers.assemble.import_scans`.
"""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from ._common import _err, _interruptible, _out, app

SourceArg = Annotated[str, typer.Argument(
    help="A-scans: an .npz, a .mat (v5 or v7.3), an MFMC file, or a folder of CSV files.", metavar="SOURCE")]  # fmt: skip
ProbeOpt = Annotated[str, typer.Option(
    "--probe", help="PROBE.yaml: material, plate (thickness_mm), transducer (mount_mm), mapping.")]  # fmt: skip
OutOpt = Annotated[str, typer.Option("--out", help="Output folder for scans.h5 (created if needed).")]
PosesOpt = Annotated[Optional[str], typer.Option(
    "--poses", help="Pose log POSES.csv with header time_s,x_mm,y_mm,heading_deg.")]  # fmt: skip
BagOpt = Annotated[Optional[str], typer.Option(
    "--bag", help="ROS 2 bag (folder) with the poses; needs pip install -e '.[ros]'.")]  # fmt: skip
TopicOpt = Annotated[Optional[str], typer.Option(
    "--pose-topic", help="Topic of nav_msgs/msg/Odometry or geometry_msgs/msg/PoseStamped in --bag "
    "(default: the bag's only such topic).")]  # fmt: skip
DropOpt = Annotated[bool, typer.Option(
    "--drop-outside", help="Skip frames outside the pose log's time span (counted as no_pose) instead of refusing.")]  # fmt: skip
SequenceOpt = Annotated[Optional[str], typer.Option(
    "--sequence", help="MFMC only: the sequence to read when the file holds several.")]  # fmt: skip
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace an existing DIR/scans.h5.")]


@app.command("import")
def import_(
    source: SourceArg,
    probe: ProbeOpt,
    out: OutOpt,
    poses: PosesOpt = None,
    bag: BagOpt = None,
    pose_topic: TopicOpt = None,
    drop_outside: DropOpt = False,
    overwrite: OverwriteOpt = False,
    sequence: SequenceOpt = None,
):
    """Import measured A-scans with a pose log into DIR/scans.h5 (then: gwmap map DIR)."""
    from ..importers.assemble import import_scans

    with _interruptible("interrupted; nothing was written"):
        res = import_scans(source, probe, out, poses=poses, bag=bag, pose_topic=pose_topic,
                           drop_outside=drop_outside, overwrite=overwrite, sequence=sequence)  # fmt: skip
    skipped = ", ".join(f"{k} {v}" for k, v in res.skipped.items() if v) or "none"
    _out(f"{res.n_frames} of {res.n_source} frames kept from {res.source} (poses: {res.poses})")
    _out(f"skipped: {skipped}")
    _out(f"scans: {res.path}")
    d = res.path.parent
    if res.removed:
        _out(f"removed the replaced scans' map outputs: {', '.join(res.removed)}")
    for name in res.not_removed:
        _err(f"warning: {d / name} is an output of the replaced scans.h5 and could not be removed; delete it")
    for name in res.stale_exports:
        _err(f"warning: {d / name} is an export of the replaced scans.h5 (kept); export the new scans with "
             f"gwmap export-mfmc {d} --overwrite")  # fmt: skip
    _out(f"next: gwmap map {res.path.parent}")
