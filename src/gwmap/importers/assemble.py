"""``gwmap import``: A-scans + pose log + probe file -> a checked ``scans.h5``.

Steps (:func:`import_scans`):

1. read the A-scan source (:func:`read_source` picks the reader by content, then
   by suffix: a folder of CSV files, NPZ, MAT v5 / v7.3, MFMC);
2. place every frame: the robot pose (x, y, heading) is the pose log
   interpolated to the frame's time; the EMAT centre is
   ``probe_position = (x, y) + R(heading) @ mount`` (``mount`` = the probe file's
   ``transducer.mount_mm`` in the robot frame, x forward, y left) and its wave
   axis ``probe_angle = heading + direction``. An MFMC source records the probe
   placement itself and needs no pose log; the robot pose is then the placement
   minus the mount: ``heading = probe_angle - direction`` (direction 0 when the
   file gives none) and ``(x, y) = probe_position - R(heading) @ mount``;
3. match each frame to the reference shot of its direction (within 1e-6 rad, the
   first of several; ``reference_index`` -1 when there is none);
4. check the frames (:func:`gwmap.scans.checks.check_frames`) and skip the bad
   ones, counted by reason; frames outside the pose log's time span refuse the
   import unless ``drop_outside`` (then they count as ``no_pose``);
5. write ``out_dir/scans.h5`` atomically (an existing one only with ``overwrite``,
   and then the map outputs of the replaced one are removed, :mod:`gwmap.derived`):
   the probe file's text as ``scenario_yaml`` (the mapper reads its settings and,
   with an outline, the truth), its ``/metadata`` scalars plus ``source_file``,
   ``gwmap_version``, ``pose_source``, ``mount_x_m`` / ``mount_y_m``,
   ``n_frames_source`` and ``frames_skipped`` (JSON, reason -> count). Scalars the
   source itself carries (MFMC metadata) are kept beneath the probe file's, except
   ``calibration_*`` (a measured chain delay), which wins over its default.

Each kept frame's ``frame_index`` is its row in the source file.

An MFMC file gwmap wrote (``gwmap export-mfmc``) round-trips exactly: its extras
hold the scan file's own ``/metadata``, robot poses and frame numbers, and they win
over what this import would derive. A file ``gwmap calibrate`` measured
(``calibration_method``) keeps its calibration: :data:`CALIBRATED_KEYS`, the
re-matched ``period_m`` (while the probe file still leaves the period to be
matched) and ``/probe group_velocity``; a file from an earlier import keeps that
import's provenance (:data:`PROVENANCE_KEYS`; ``frames_skipped`` adds this import's
skips); every frame keeps its ``frame_index`` (its row in the first source) and
its robot pose where it still agrees with the placement and the mount (1e-9 m /
rad), so a heading of +pi stays +pi. Change the probe file's set-up (thickness,
material, EMAT) and run ``gwmap calibrate`` again: the carried calibration was
measured with the old one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path

import numpy as np

from .. import __version__
from ..derived import remove_map_outputs, stale_exports
from ..errors import ImportDataError
from ..probe_file import ProbeFile, load_probe
from ..scans import ScanHeader, ScanSet, write_scans
from ..scans.checks import FrameChecks, check_frames
from .arrays import read_mat, read_npz
from .csvdir import read_csvdir
from .poses import read_pose_bag, read_pose_csv
from .raw import RawFrames

__all__ = ["ImportResult", "import_scans", "build_scans", "read_source", "read_poses", "place_frames",
           "CALIBRATED_KEYS", "PROVENANCE_KEYS"]  # fmt: skip

_REFERENCE_TOLERANCE = 1e-6  # rad: one EMAT direction
_POSE_TOLERANCE = 1e-9  # m and rad: a recorded robot pose that still fits the placement
#: ``/metadata`` keys ``gwmap calibrate`` writes besides ``calibration_*`` (and ``period_m``),
#: which a gwmap-written source that was calibrated brings back over the probe file's
CALIBRATED_KEYS = ("shear_velocity_m_s", "shear_velocity_sigma_m_s", "group_velocity_sigma_m_s", "channel_gain_plus",
                   "channel_gain_plus_sigma", "channel_phase_plus_rad", "channel_phase_plus_sigma_rad",
                   "uncalibrated_shear_velocity_m_s", "uncalibrated_group_velocity_m_s")  # fmt: skip
#: the first import's record, which a gwmap-written source brings back (with ``frames_skipped``)
PROVENANCE_KEYS = ("source_file", "pose_source", "source_format", "n_frames_source")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_SUFFIXES = ".npz, .mat, .mfmc or a folder of CSV files"


@dataclass(frozen=True)
class ImportResult:
    """What an import did.

    Attributes
    ----------
    path : Path  the scans.h5 written
    n_frames : int  frames kept (written)
    n_source : int  frames in the source
    skipped : dict of str -> int  frames skipped per reason (every reason checked, zeros included)
    source : str  what was read (reader and file name)
    poses : str  the pose source (``csv:...``, ``rosbag:...:topic`` or ``source`` for MFMC)
    removed : tuple of str  map outputs of the replaced scans.h5 removed from the folder
    not_removed : tuple of str  those that could not be removed
    stale_exports : tuple of str  exports of the replaced scans.h5 kept in the folder (scans.mfmc)
    """

    path: Path
    n_frames: int
    n_source: int
    skipped: dict = field(default_factory=dict)
    source: str = ""
    poses: str = ""
    removed: tuple = ()
    not_removed: tuple = ()
    stale_exports: tuple = ()


def _head(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(1024 + 8)
    except OSError as exc:
        raise ImportDataError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _is_hdf5(path: Path, head: bytes) -> bool:
    # the HDF5 superblock sits at 0 or at a power of two >= 512 (MAT v7.3 puts a 512-byte user block first)
    return any(head[o:o + 8] == _HDF5_SIGNATURE for o in (0, 512, 1024)) or path.suffix.lower() in (".h5", ".hdf5", ".mfmc")


def _hdf5_kind(path: Path, head: bytes) -> str:
    """``"mat"`` (v7.3), ``"gwmap"`` (already a scans file) or ``"mfmc"``."""
    if head.startswith(b"MATLAB") or path.suffix.lower() == ".mat":
        return "mat"
    try:
        import h5py

        with h5py.File(path, "r") as f:
            kind = f.attrs.get("TYPE", b"")
    except Exception:  # noqa: BLE001 - a damaged file: the MFMC reader reports it
        return "mfmc"
    kind = kind.decode("utf-8", "replace") if isinstance(kind, bytes) else str(kind)
    return "gwmap" if kind == "gwmap-scans" else "mfmc"


def _read_mfmc(path: Path, sequence=None) -> RawFrames:
    try:
        from .mfmc import read_mfmc
    except ImportError:
        raise ImportDataError(f"{path}: MFMC files need gwmap.importers.mfmc, which this installation lacks") from None
    return read_mfmc(path) if sequence is None else read_mfmc(path, sequence=sequence)


def read_source(source, sequence=None) -> RawFrames:
    """Read A-scans from a CSV folder, an NPZ, a MAT (v5 / v7.3) or an MFMC file.

    The reader is chosen by the file's signature (zip: NPZ; ``MATLAB`` text
    header: MAT; HDF5: MAT v7.3 with a MATLAB user block or ``.mat`` suffix,
    else MFMC), then by the suffix for files whose signature is damaged.
    ``sequence`` picks the sequence of an MFMC file that holds several.
    """
    path = Path(source)
    raw = _read_any(path, sequence)
    if sequence is not None and not raw.source.startswith("mfmc:"):
        raise ImportDataError(f"--sequence {sequence}: only MFMC files have sequences; {path} is not one")
    return raw


def _read_any(path: Path, sequence) -> RawFrames:
    if path.is_dir():
        return read_csvdir(path)
    if not path.exists():
        raise ImportDataError(f"{path}: no such file or folder; give the A-scan file ({_SUFFIXES})")
    head = _head(path)
    if not head:
        raise ImportDataError(f"{path}: is empty; give the A-scan file ({_SUFFIXES})")
    suffix = path.suffix.lower()
    if _is_hdf5(path, head) and head[:8] != b"PK\x03\x04":
        kind = _hdf5_kind(path, head)
        if kind == "gwmap":
            raise ImportDataError(f"{path}: is already a gwmap scans file; map it with gwmap map, or copy it "
                                  "to DIR/scans.h5")  # fmt: skip
        return read_mat(path) if kind == "mat" else _read_mfmc(path, sequence)
    if head.startswith(b"PK") or suffix == ".npz":
        return read_npz(path)
    if head.startswith(b"MATLAB") or suffix == ".mat":
        return read_mat(path)
    raise ImportDataError(f"{path}: not a recognised A-scan file; give {_SUFFIXES} (see the README's 'Your own data')")


def read_poses(poses=None, bag=None, pose_topic=None):
    """The pose log of ``--poses`` (CSV) or ``--bag`` / ``--pose-topic`` (ROS 2), or None."""
    if poses is not None and bag is not None:
        raise ImportDataError("give either --poses POSES.csv or --bag BAG, not both")
    if pose_topic is not None and bag is None:
        raise ImportDataError("--pose-topic goes with --bag BAG; for a CSV pose log give --poses POSES.csv")
    if poses is not None:
        return read_pose_csv(poses)
    if bag is not None:
        return read_pose_bag(bag, pose_topic)
    return None


def _rotate(angle: np.ndarray, vec) -> np.ndarray:
    """(n, 2): the robot-frame vector ``vec`` (x forward, y left) turned by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]])


def _wrap(a: np.ndarray) -> np.ndarray:
    # the fewest turns removed: values already in [-pi, pi] keep every bit
    return a - 2 * math.pi * np.round(a / (2 * math.pi))


@dataclass(frozen=True, eq=False)
class Placement:
    """Each frame's placement: robot ``poses`` (n, 3) [m, m, rad], ``probe_positions`` (n, 2) [m],
    ``probe_angles`` (n,) [rad], ``directions`` (n,) relative to the heading [rad] and
    ``no_pose`` (n,) bool (outside the pose log; its other values are then not meaningful)."""

    poses: np.ndarray
    probe_positions: np.ndarray
    probe_angles: np.ndarray
    directions: np.ndarray
    no_pose: np.ndarray


def place_frames(raw: RawFrames, log, mount) -> Placement:
    """Robot pose and EMAT placement of every frame (module docstring, step 2).

    Parameters
    ----------
    raw : RawFrames
    log : PoseLog or None  needed unless ``raw`` records the probe placement (MFMC)
    mount : (2,) sequence of float  EMAT centre in the robot frame, x forward, y left [m]
    """
    n = raw.n_frames
    if raw.probe_position is not None:
        angle = np.asarray(raw.probe_angle, dtype=np.float64)
        direction = np.zeros(n) if raw.direction is None else np.asarray(raw.direction, dtype=np.float64)
        heading = _wrap(angle - direction)
        xy = np.asarray(raw.probe_position, dtype=np.float64) - _rotate(heading, mount)
        pose = np.column_stack([xy, heading])
        if raw.pose is not None:  # the robot pose the file records, where it still fits placement and mount
            stored = np.asarray(raw.pose, dtype=np.float64)
            with np.errstate(invalid="ignore"):
                fits = ((np.abs(_wrap(stored[:, 2] - heading)) <= _POSE_TOLERANCE)
                        & (np.hypot(*(stored[:, :2] - xy).T) <= _POSE_TOLERANCE))  # fmt: skip
            pose = np.where(fits[:, None], stored, pose)
        return Placement(pose, np.asarray(raw.probe_position, dtype=np.float64), angle, direction,
                         np.zeros(n, bool))  # fmt: skip
    pose = log.at(raw.time)
    probe = pose[:, :2] + _rotate(pose[:, 2], mount)
    # as the simulator does: the wave axis in [-pi, pi)
    angle = np.mod(pose[:, 2] + raw.direction + math.pi, 2 * math.pi) - math.pi
    pose[:, 2] = _wrap(pose[:, 2])
    return Placement(pose, probe, angle, np.asarray(raw.direction, dtype=np.float64), log.outside(raw.time))


def _references(raw: RawFrames, directions: np.ndarray, where: str):
    """(references (r, 2, m) float32, reference_index (n,) int32)."""
    m = raw.ascans.shape[2]
    if raw.references is None or len(raw.references) == 0:
        return np.zeros((0, 2, m), np.float32), np.full(len(directions), -1, np.int32)
    with np.errstate(over="ignore"):
        refs = np.asarray(raw.references).astype(np.float32)
    bad = np.flatnonzero(~np.isfinite(refs).all(axis=(1, 2)))
    if bad.size:
        raise ImportDataError(f"{where}reference {bad[0]} has NaN, infinite or float32-overflowing samples; "
                              "re-record it or leave it out")  # fmt: skip
    rdir = np.asarray(raw.reference_direction, dtype=np.float64)
    # the first of several references with one direction wins (gwmap's own files keep one per
    # plate-frame angle, so an MFMC round trip brings several with the same content)
    match = np.abs(_wrap(directions[:, None] - rdir[None, :])) <= _REFERENCE_TOLERANCE
    index = np.where(match.any(axis=1), match.argmax(axis=1), -1).astype(np.int32)
    return refs, index


def _check_sampling(raw: RawFrames, probe: ProbeFile, where: str) -> None:
    f = probe.transducer.frequency
    if raw.dt >= 1.0 / (2.0 * f):
        raise ImportDataError(f"{where}dt_s={raw.dt!r} s samples slower than twice the probe's {f / 1e3:g} kHz "
                              "(Nyquist); dt_s is in seconds (e.g. 1e-7 for 10 MHz)")  # fmt: skip


def _outside_message(where, checks: FrameChecks, raw: RawFrames, log) -> str:
    i = checks.first("no_pose")
    t0, t1 = log.span
    return (f"{where}{checks.counts['no_pose']} of {raw.n_frames} frames lie outside the pose log's time span "
            f"{t0:.9g}..{t1:.9g} s (first: frame {i} at time_s={raw.time[i]:.9g}); pass --drop-outside to skip "
            "them, or give a pose log that covers them")  # fmt: skip


def build_scans(raw: RawFrames, probe: ProbeFile, log=None, *, drop_outside: bool = False,
                metadata: dict | None = None) -> tuple[ScanSet, FrameChecks]:  # fmt: skip
    """The checked ScanSet of ``raw`` placed by ``log`` (module docstring, steps 2-4).

    Parameters
    ----------
    raw : RawFrames
    probe : ProbeFile
    log : PoseLog or None  None only when ``raw`` records the probe placement (MFMC)
    drop_outside : bool  skip frames outside the pose log (else refuse them)
    metadata : dict or None  extra ``/metadata`` scalars (provenance)

    Returns
    -------
    (ScanSet of the kept frames, FrameChecks of all frames)
    """
    where = f"{raw.source.split(':', 1)[-1]}: " if raw.source else ""  # the file's name, without the reader's tag
    if raw.probe_position is None and log is None:
        raise ImportDataError(f"{where}the frames need a pose log: give --poses POSES.csv or --bag BAG "
                              "--pose-topic TOPIC")  # fmt: skip
    if raw.probe_position is not None and log is not None:
        raise ImportDataError(f"{where}the file records the probe placement itself; drop --poses / --bag")
    _check_sampling(raw, probe, where)
    place = place_frames(raw, log, probe.mount)
    refs, ref_index = _references(raw, place.directions, where)
    with np.errstate(over="ignore"):  # a value beyond float32 becomes inf: counted as nonfinite
        samples = np.ascontiguousarray(raw.ascans, dtype=np.float32)  # contiguous float32 A-scans are used as read
    group = place.directions if raw.direction is not None else place.probe_angles
    # without frame times a duplicate must repeat the placement: the same echo-free window
    # seen from two places is two frames
    stamps = (place.probe_positions, place.probe_angles) if raw.time is None else ()
    checks = check_frames(samples, raw.time, group, no_pose=place.no_pose if log is not None else None,
                          stamps=stamps, samples_per_cycle=1.0 / (probe.transducer.frequency * raw.dt))  # fmt: skip
    if log is not None and checks.counts.get("no_pose", 0) and not drop_outside:
        raise ImportDataError(_outside_message(where, checks, raw, log))
    keep = np.flatnonzero(checks.keep)
    if keep.size == 0:
        shown = ", ".join(f"{k} {v}" for k, v in checks.counts.items() if v)
        raise ImportDataError(f"{where}all {raw.n_frames} frames were skipped ({shown}); nothing to map")
    exc = raw.excitation if raw.excitation is not None else probe.excitation(raw.dt)
    tr = probe.transducer
    cg = raw.group_velocity if _calibrated(raw) and raw.group_velocity is not None else probe.group_velocity
    header = ScanHeader(n_samples=samples.shape[2], dt=raw.dt, t0=raw.t0, excitation=exc,
                        receiver_offset=tr.emat.receiver_offset, frequency=tr.frequency, group_velocity=cg,
                        references=refs, scenario_yaml=probe.source_text,
                        metadata=_metadata(raw, probe, checks, metadata))  # fmt: skip
    kept = samples if keep.size == len(samples) else samples[keep]  # no copy of a clean survey's samples
    number = keep.astype(np.int64) if raw.frame_index is None else np.asarray(raw.frame_index, np.int64)[keep]
    scans = ScanSet(header, kept, place.poses[keep], place.probe_positions[keep], place.probe_angles[keep],
                    ref_index[keep], number)  # fmt: skip
    return scans, checks


def _calibrated(raw: RawFrames) -> bool:
    """True when the source is a scan file gwmap wrote and ``gwmap calibrate`` measured."""
    return bool(raw.gwmap_metadata) and "calibration_method" in raw.gwmap_metadata


def _metadata(raw: RawFrames, probe: ProbeFile, checks: FrameChecks, extra) -> dict:
    """The scan file's ``/metadata`` (module docstring, step 5, and the gwmap-written MFMC rules)."""
    found = {k: v for k, v in raw.metadata.items() if isinstance(v, (str, int, float))}
    # the probe file describes the set-up, but a chain delay the source measured (calibration_*,
    # e.g. an MFMC file gwmap wrote) beats the probe file's default of none
    measured = {k: v for k, v in found.items() if k.startswith("calibration_")}
    meta = {**found, **probe.header_metadata(), **measured, **(extra or {}), "gwmap_version": __version__,
            "frames_skipped": checks.counts_json(), "n_frames_source": int(raw.n_frames),
            "mount_x_m": float(probe.mount[0]), "mount_y_m": float(probe.mount[1])}  # fmt: skip
    own = raw.gwmap_metadata or {}
    if _calibrated(raw):  # what gwmap calibrate measured travels with the data
        meta.update({k: own[k] for k in CALIBRATED_KEYS if k in own})
        if probe.period_matched and "uncalibrated_period_m" in own and "period_m" in own:
            meta.update(period_m=own["period_m"], uncalibrated_period_m=own["uncalibrated_period_m"])
    if "n_frames_source" in own:  # the first import's record
        meta.update({k: own[k] for k in PROVENANCE_KEYS if k in own})
        meta["frames_skipped"] = _skipped(own.get("frames_skipped"), checks)
    if raw.source:
        meta.setdefault("source_format", raw.source.split(":", 1)[0])
    return meta


def _skipped(before, checks: FrameChecks) -> str:
    """``frames_skipped`` of an earlier import plus this one's skips (JSON, reason -> count)."""
    try:
        counts = json.loads(before)
        counts = {str(k): int(v) for k, v in counts.items()}
    except (TypeError, ValueError, AttributeError):
        return checks.counts_json()
    if not any(checks.counts.values()):
        return before
    for k, v in checks.counts.items():
        counts[k] = counts.get(k, 0) + int(v)
    return json.dumps(counts)


def _out_file(out_dir, overwrite: bool) -> Path:
    d = Path(out_dir)
    if str(out_dir).strip() == "":
        raise ImportDataError("--out is empty; give a folder for scans.h5")
    if d.exists() and not d.is_dir():
        raise ImportDataError(f"--out {d}: exists and is not a folder; give a folder")
    target = d / "scans.h5"
    if target.exists() and not overwrite:
        raise ImportDataError(f"{target} already exists; pass --overwrite to replace it, or choose another --out")
    if target.is_dir():
        raise ImportDataError(f"{target} is a folder; remove it or choose another --out")
    return target


def import_scans(source, probe_path, out_dir, *, poses=None, bag=None, pose_topic=None, drop_outside: bool = False,
                 overwrite: bool = False, sequence=None) -> ImportResult:  # fmt: skip
    """Import measured A-scans into ``out_dir/scans.h5`` (module docstring).

    Parameters
    ----------
    source : str or Path  A-scan file or CSV folder
    probe_path : str or Path  PROBE.yaml
    out_dir : str or Path  output folder (created)
    poses : str or Path or None  POSES.csv
    bag, pose_topic : str or Path, str, or None  ROS 2 bag and its pose topic
    drop_outside : bool  skip frames outside the pose log instead of refusing them
    overwrite : bool  replace an existing ``out_dir/scans.h5``
    sequence : str or None  the sequence of an MFMC file that holds several

    Raises
    ------
    GwmapError  (ImportDataError, ScenarioError for the probe file, ScanFileError on writing)
    """
    target = _out_file(out_dir, overwrite)
    probe = load_probe(probe_path)
    log = read_poses(poses, bag, pose_topic)  # small, and its options fail fast
    raw = read_source(source, sequence)
    meta = {"source_file": Path(source).name, "pose_source": log.source if log is not None else "source"}
    scans, checks = build_scans(raw, probe, log, drop_outside=drop_outside, metadata=meta)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ImportDataError(f"--out {target.parent}: cannot create the folder ({exc.strerror or exc})") from None
    replacing = target.exists()
    write_scans(target, scans)  # atomic and durable: only then is the old one's output stale
    removed = failed = stale = ()
    if replacing:
        removed, failed = remove_map_outputs(target.parent, keep=[source])
        stale = tuple(n for n in stale_exports(target.parent) if not _same_file(target.parent / n, source))
    skipped = {k: int(v) for k, v in checks.counts.items()}
    return ImportResult(target, scans.n_frames, raw.n_frames, skipped, raw.source, meta["pose_source"], removed,
                        failed, stale)  # fmt: skip


def _same_file(a: Path, b) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, RuntimeError):
        return False
