"""HDF5 reading and writing of the scan store (layout in :mod:`gwmap.scans`).

Whole files are written atomically (beside the target, then renamed);
:class:`ScanWriter` appends frame by frame and raises ``n_frames_committed``
last, so readers trim what a killed run left half-written. Every h5py failure
reaches the user as one :class:`~gwmap.errors.ScanFileError` line naming the file.
"""

from __future__ import annotations

import math
import os
import secrets
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from ..errors import ScanFileError
from .layout import (_PER_FRAME, CHANNEL_NAMES, FILE_TYPE, FORMAT_VERSION, ScanHeader, ScanSet, _array, _item,
                     _meta_value, _tail)  # fmt: skip

__all__ = ["ScanWriter", "read_scans", "read_header", "write_scans", "update_metadata"]

_ROW_CHUNK = 256  # per-frame rows are tiny; one-row chunks would bloat the B-tree
_RESUME_FIELDS = (("n_samples", ""), ("dt", " s"), ("t0", " s"), ("receiver_offset", " m"),
                  ("frequency", " Hz"))


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (h5py's span several), or its type name."""
    return " ".join(str(exc).split()) or type(exc).__name__


@contextmanager
def _h5_errors(path: Path, action: str, fix: str):
    # h5py raises OSError/KeyError/ValueError/RuntimeError for corrupt or unreadable
    # content; users get one line naming the file instead of a traceback.
    try:
        yield
    except ScanFileError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise ScanFileError(f"{path}: {action} failed ({_one_line(exc)}); {fix}") from exc


def _open_h5(path, mode: str) -> tuple[Path, h5py.File]:
    """Open an existing HDF5 file (``mode`` ``"r"`` or ``"r+"``), refusing non-HDF5 paths in one line."""
    path = Path(path)
    if not path.exists():
        raise ScanFileError(f"{path}: no such file; check the path, or write it: `gwmap simulate` or "
                            "`gwmap run` for a scenario, `gwmap import` for measured data")
    if path.is_dir():
        raise ScanFileError(f"{path}: is a directory, not a scans file; give the path of the .h5 file")
    with _h5_errors(path, "checking the HDF5 signature", "give a scans file in HDF5 format"):
        is_h5 = h5py.is_hdf5(path)
    if not is_h5:
        raise ScanFileError(f"{path}: not an HDF5 file (empty, truncated or another format); "
                            "give a scans.h5 written by gwmap or converted to its layout")
    with _h5_errors(path, "opening", "the file may be truncated or held open by another writer; "
                                     "close that writer or re-create the file"):
        return path, h5py.File(path, mode)


def _validate(path: Path, f: h5py.File) -> tuple[ScanHeader, int]:
    """Check the layout of an open file; return its header and committed frame count."""

    def fail(problem, fix="convert the file to the gwmap-scans layout (see gwmap.scans)"):
        raise ScanFileError(f"{path}: {problem}; {fix}")

    def attr(obj, name, where):
        if name not in obj.attrs:
            fail(f"missing attribute {name!r} on {where}")
        return _item(obj.attrs[name])

    def dataset(name, required=True):
        obj = f.get(name)
        if not isinstance(obj, h5py.Dataset) and (required or obj is not None):
            fail(f"missing dataset /{name}")
        return obj

    kind = attr(f, "TYPE", "/")
    if kind != FILE_TYPE:
        fail(f"TYPE={kind!r} is not {FILE_TYPE!r}", "give a gwmap scans file")
    version = str(attr(f, "VERSION", "/"))
    if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
        fail(f"VERSION={version!r} cannot be read by this gwmap (it reads 1.x)",
             "upgrade gwmap, or convert the file to VERSION 1.0")
    if "units" in f.attrs and attr(f, "units", "/") != "SI":
        fail(f"units={attr(f, 'units', '/')!r}, gwmap files are SI", "convert to m, s, Hz and rad")
    probe = f.get("probe")
    if not isinstance(probe, h5py.Group):
        fail("missing group /probe")
    samples = dataset("sequence/samples")
    if samples.ndim != 3 or samples.shape[1] != 2 or samples.shape[2] < 1:
        fail(f"/sequence/samples has shape {samples.shape}, expected (n_frames, 2, n_samples)")
    if samples.dtype.kind not in "fiu":
        fail(f"/sequence/samples has dtype {samples.dtype}", "store the samples as float32")
    dt = attr(samples, "dt", "/sequence/samples")
    if not isinstance(dt, (int, float, np.number)) or not (math.isfinite(dt) and dt > 0):
        fail(f"dt={dt!r} on /sequence/samples is not a finite positive number",
             "set dt to the sample interval in seconds")
    if "channel_names" in samples.attrs:
        names = [_item(x) for x in np.atleast_1d(samples.attrs["channel_names"])]
        if tuple(names) != CHANNEL_NAMES:
            fail(f"channel_names={names} but gwmap needs {list(CHANNEL_NAMES)}",
                 "reorder channels so that 0 is the receiver at -s and 1 the one at +s")
    stored, ns = samples.shape[0], samples.shape[2]
    lengths = {"samples": stored}
    for name, (tail, _, _, _) in _PER_FRAME.items():
        shape = dataset(f"sequence/{name}").shape
        if len(shape) != 1 + len(tail) or shape[1:] != tail:
            fail(f"/sequence/{name} has shape {shape}, expected (n_frames{_tail(tail)})")
        lengths[name] = shape[0]
    if "n_frames_committed" in f.attrs:
        n = attr(f, "n_frames_committed", "/")
        if not isinstance(n, (int, np.integer)) or n < 0 or n > min(lengths.values()):
            fail(f"n_frames_committed={n!r} does not fit the per-frame datasets {lengths}")
    elif len(set(lengths.values())) != 1:
        fail(f"per-frame datasets have different lengths {lengths}", "give every one n_frames rows")
    else:
        n = stored
    meta_group = f.get("metadata")
    metadata = {} if meta_group is None else {k: _item(v) for k, v in meta_group.attrs.items()}
    refs = dataset("references", required=False)
    header = dict(
        n_samples=ns, dt=dt, t0=attr(samples, "t0", "/sequence/samples"),
        excitation=dataset("sequence/excitation")[()],
        receiver_offset=attr(probe, "receiver_offset", "/probe"),
        frequency=attr(probe, "frequency", "/probe"),
        group_velocity=attr(probe, "group_velocity", "/probe"),
        references=np.zeros((0, 2, ns), np.float32) if refs is None else refs[()],
        scenario_yaml=attr(f, "scenario_yaml", "/") if "scenario_yaml" in f.attrs else None,
        metadata=metadata)
    try:
        return ScanHeader(**header), int(n)
    except ScanFileError as exc:
        fail(str(exc), "fix that value in the file")


def _root(path: Path, f: h5py.File, excitation):
    """The group holding the scan set of ``excitation`` (None: the primary, the file's root)."""
    if excitation is None:
        return f
    g = f.get(f"{EXCITATIONS_GROUP}/{excitation}")
    if not isinstance(g, h5py.Group):
        have = sorted(f[EXCITATIONS_GROUP]) if isinstance(f.get(EXCITATIONS_GROUP), h5py.Group) else []
        raise ScanFileError(f"{path}: no excitation {excitation!r} (the file holds the primary"
                            f"{' and ' + ', '.join(have) if have else ' only'}); give one of those names")  # fmt: skip
    return g


def read_header(path, excitation=None) -> ScanHeader:
    """Read the header of a scans file without loading its samples.

    ``excitation`` names a further excitation's scan set (:func:`excitation_names`);
    None reads the primary one.

    Raises
    ------
    ScanFileError
        The file is missing, not HDF5 or not in the gwmap-scans layout.
    """
    path, f = _open_h5(path, "r")
    with f, _h5_errors(path, "reading the header", "the file may be corrupt; re-create it"):
        return _validate(path, _root(path, f, excitation))[0]


def excitation_names(path) -> list:
    """Names of the further excitations stored beside the primary one (``/excitations/<name>``)."""
    path, f = _open_h5(path, "r")
    with f, _h5_errors(path, "listing the excitations", "the file may be corrupt; re-create it"):
        g = f.get(EXCITATIONS_GROUP)
        return sorted(g) if isinstance(g, h5py.Group) else []


def read_scans(path, excitation=None) -> ScanSet:
    """Read a whole scans file, trimmed to its committed frames.

    ``excitation`` names a further excitation's scan set (:func:`excitation_names`);
    None reads the primary one, which is all a file of one excitation holds.

    Raises
    ------
    ScanFileError
        The file is missing, not HDF5, not in the gwmap-scans layout or inconsistent.
    """
    path, f = _open_h5(path, "r")
    with f, _h5_errors(path, "reading the scans", "the file may be corrupt; re-create it"):
        f = _root(path, f, excitation)
        header, n = _validate(path, f)
        seq = f["sequence"]
        arrays = {attr: seq[name][:n] for name, (_, _, attr, _) in _PER_FRAME.items()}
        try:
            return ScanSet(header, seq["samples"][:n], **arrays)
        except ScanFileError as exc:
            raise ScanFileError(f"{path}: {exc}; fix the per-frame data in the file") from None


def _write_layout(f: h5py.File, header: ScanHeader, scans: ScanSet | None) -> None:
    """Write the whole layout of :mod:`gwmap.scans` into an empty file; no frames when ``scans`` is None."""
    n, ns = (0 if scans is None else scans.n_frames), header.n_samples
    f.attrs.update({"TYPE": FILE_TYPE, "VERSION": FORMAT_VERSION, "units": "SI"})
    if header.scenario_yaml is not None:
        f.attrs["scenario_yaml"] = header.scenario_yaml
    f.create_group("metadata").attrs.update(header.metadata)
    probe = f.create_group("probe")
    for name in ("receiver_offset", "frequency", "group_velocity"):
        probe.attrs[name] = getattr(header, name)
    seq = f.create_group("sequence")
    samples = seq.create_dataset("samples", shape=(n, 2, ns), maxshape=(None, 2, ns),
                                 chunks=(1, 2, ns), dtype=np.float32)
    if n:
        samples[...] = scans.samples
    samples.attrs.update({"dt": header.dt, "t0": header.t0})
    samples.attrs["channel_names"] = np.array(CHANNEL_NAMES, dtype=h5py.string_dtype())
    seq.create_dataset("excitation", data=header.excitation)
    for name, (tail, dtype, attr, units) in _PER_FRAME.items():
        ds = seq.create_dataset(name, shape=(n, *tail), maxshape=(None, *tail), dtype=dtype,
                                chunks=(_ROW_CHUNK, *tail),
                                data=None if scans is None else getattr(scans, attr))
        if units:
            ds.attrs["units"] = units
    f.create_dataset("references", data=header.references)
    f.attrs["n_frames_committed"] = np.int64(n)


def _write_atomic(path: Path, header: ScanHeader, scans: ScanSet | None) -> None:
    # Written beside the target and renamed, so `path` is always either the old file
    # or a complete new one, never a half-written header.
    if path.is_dir():
        raise ScanFileError(f"{path}: is a directory; give a file name such as {path / 'scans.h5'}")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with _h5_errors(path, "writing", "check that the folder exists, is writable and has free space"):
            with h5py.File(tmp, "x") as f:
                _write_layout(f, header, scans)
            _replace_durably(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _replace_durably(tmp: Path, path: Path) -> None:
    """Make the finished file ``tmp`` durable and rename it over ``path`` (one atomic step)."""
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _check_type(path, value, cls) -> None:
    """Refuse a ``value`` that is not a ``cls`` before anything on disk is touched."""
    if not isinstance(value, cls):
        raise ScanFileError(f"{path}: expected a {cls.__name__}, not {type(value).__name__}")


def write_scans(path, scans: ScanSet) -> None:
    """Write a whole scan set at once, atomically (replaces an existing file).

    Parameters
    ----------
    path : str or Path
    scans : ScanSet
    """
    _check_type(path, scans, ScanSet)
    _write_atomic(Path(path), scans.header, scans)


#: /probe attributes :func:`update_metadata` may set
_PROBE_ATTRS = ("receiver_offset", "frequency", "group_velocity")


def _attr_updates(path, metadata, probe):
    """The checked (metadata, probe) updates; a value None removes a metadata key."""
    meta = {}
    for key, value in (metadata or {}).items():
        if not isinstance(key, str) or not key or "/" in key:
            raise ScanFileError(f"{path}: metadata key {key!r} must be a non-empty str without '/'")
        try:
            meta[key] = None if value is None else _meta_value(key, value)
        except ScanFileError as exc:
            raise ScanFileError(f"{path}: {exc}") from None
    prb = {}
    for key, value in (probe or {}).items():
        if key not in _PROBE_ATTRS:
            raise ScanFileError(f"{path}: /probe attribute {key!r} is not one of {list(_PROBE_ATTRS)}")
        try:
            prb[key] = float(value)
        except (TypeError, ValueError):
            raise ScanFileError(f"{path}: /probe {key}={value!r} must be a number") from None
    return meta, prb


def update_metadata(path, metadata=None, probe=None) -> ScanHeader:
    """Set attributes of ``/metadata`` (and ``/probe``) of an existing scans file, atomically.

    The whole file is copied beside itself, the attributes are changed in the copy,
    the copy is read back as a scans file (so a bad value is refused), made durable
    and renamed over ``path``: ``path`` is at every moment either the old file or the
    complete new one, and a failure leaves the old one untouched.

    Parameters
    ----------
    path : str or Path  an existing gwmap scans file
    metadata : dict or None  ``/metadata`` key -> str, int, float or bool scalar to set;
        a value None removes the key; keys not named are kept
    probe : dict or None  ``/probe`` attribute (``receiver_offset`` [m], ``frequency``
        [Hz], ``group_velocity`` [m/s]) -> new value

    Returns
    -------
    ScanHeader  the header of the rewritten file

    Raises
    ------
    ScanFileError  the file is missing or not a scans file, a value is refused, or
        the copy cannot be written (the original is then unchanged)
    """
    meta, prb = _attr_updates(path, metadata, probe)
    path, src = _open_h5(path, "r")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fix = "check that the folder is writable and has free space for a full copy of the file"
    try:
        with src, _h5_errors(path, "rewriting the metadata", fix):
            _validate(path, src)
            header = _copy_with(src, tmp, meta, prb, path)
        # the source is closed before the rename (some platforms refuse to replace an open file)
        with _h5_errors(path, "rewriting the metadata", fix):
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.chmod(tmp, path.stat().st_mode & 0o7777)
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return header


def _copy_with(src: h5py.File, tmp: Path, meta: dict, prb: dict, path: Path) -> ScanHeader:
    """Copy ``src`` into the new file ``tmp`` with the attribute updates; the copy's header."""
    with h5py.File(tmp, "x") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name=name)
        group = dst.require_group("metadata")
        for key, value in meta.items():
            if value is None:
                if key in group.attrs:
                    del group.attrs[key]
            else:
                group.attrs[key] = value
        for key, value in prb.items():
            dst["probe"].attrs[key] = value
        try:
            return _validate(path, dst)[0]
        except ScanFileError as exc:
            raise ScanFileError(f"{exc} (nothing was changed)") from None


#: group of the further excitations' scan sets, one complete layout per excitation
EXCITATIONS_GROUP = "excitations"
#: VERSION of a file that holds further excitations (1.0 readers read its primary set)
MULTI_EXCITATION_VERSION = "1.1"


def add_excitation(path, name: str, source) -> None:
    """Store the complete scans file ``source`` as excitation ``name`` of the scans file
    ``path`` (``/excitations/<name>``), atomically: ``path`` is copied beside itself,
    the group added to the copy, the copy checked and renamed over ``path``.

    Parameters
    ----------
    path : str or Path  the scans file of the primary excitation
    name : str  the excitation's name, e.g. ``SH0_161kHz`` (no ``/``)
    source : str or Path  a complete scans file of the same frames fired with that excitation
    """
    if not isinstance(name, str) or not name or "/" in name:
        raise ScanFileError(f"{path}: excitation name {name!r} must be a non-empty str without '/'")
    path, dst_src = _open_h5(path, "r")
    src_path, src = _open_h5(source, "r")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fix = "check that the folder is writable and has free space for a full copy of the file"
    try:
        with dst_src, src, _h5_errors(path, f"adding excitation {name}", fix):
            _validate(path, dst_src)
            _validate(src_path, src)
            with h5py.File(tmp, "x") as dst:
                for key, value in dst_src.attrs.items():
                    dst.attrs[key] = value
                for item in dst_src:
                    if item != EXCITATIONS_GROUP:
                        dst_src.copy(dst_src[item], dst, name=item)
                group = dst.require_group(EXCITATIONS_GROUP)
                before = dst_src.get(EXCITATIONS_GROUP)
                for other in (before if isinstance(before, h5py.Group) else ()):
                    if other != name:  # a stored excitation of the same name is replaced
                        dst_src.copy(before[other], group, name=other)
                src.copy(src["/"], group, name=name)
                dst.attrs["VERSION"] = MULTI_EXCITATION_VERSION
                _validate(path, dst[EXCITATIONS_GROUP][name])
        with _h5_errors(path, f"adding excitation {name}", fix):
            _replace_durably(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class ScanWriter:
    """Append frames to a scans file one at a time; every frame is on disk when
    :meth:`append` returns, so a killed run reads back with its finished frames.

    Make one with :meth:`create` or :meth:`open_append`; use it as a context manager.
    """

    def __init__(self, path: Path, file: h5py.File, header: ScanHeader, n_frames: int, fsync: bool):
        self._path, self._file, self._header, self._n, self._fsync = path, file, header, n_frames, fsync
        seq = file["sequence"]
        self._ds = {"samples": seq["samples"], **{name: seq[name] for name in _PER_FRAME}}

    @classmethod
    def create(cls, path, header: ScanHeader, *, overwrite: bool = False, fsync: bool = False) -> ScanWriter:
        """Start a new scans file holding ``header`` and no frames.

        ``overwrite=True`` replaces an existing file; ``fsync=True`` also forces each frame
        to the disk (survives power loss, not only a killed process).
        """
        path = Path(path)
        _check_type(path, header, ScanHeader)
        if path.exists() and not path.is_dir() and not overwrite:
            raise ScanFileError(f"{path}: file already exists; choose a new --out, pass --resume to "
                                "continue it, or overwrite it")
        _write_atomic(path, header, None)
        path, f = _open_h5(path, "r+")
        return cls(path, f, header, 0, fsync)

    @classmethod
    def open_append(cls, path, header: ScanHeader, *, fsync: bool = False) -> ScanWriter:
        """Reopen a scans file to continue appending after its committed frames.

        Refuses when ``header`` differs from the stored one in n_samples, dt, t0,
        receiver_offset, frequency or ``metadata["scenario_hash"]``. Rows past
        ``n_frames_committed`` (left by a killed run) are dropped.
        """
        _check_type(path, header, ScanHeader)
        path, f = _open_h5(path, "r+")
        try:
            with _h5_errors(path, "reopening for append", "re-create the file with a new --out"):
                stored, n = _validate(path, f)
                fix = "start a new --out or drop --resume"
                for name, unit in _RESUME_FIELDS:
                    a, b = getattr(stored, name), getattr(header, name)
                    if a != b:
                        raise ScanFileError(f"{path}: cannot resume, {name} differs (file {a!r}{unit}, "
                                            f"this run {b!r}{unit}); {fix}")
                # the acquisition hash leaves out the mapping settings, which the scans do
                # not depend on; files written before it existed compare the whole scenario
                key = "acquisition_hash" if "acquisition_hash" in stored.metadata else "scenario_hash"
                a, b = stored.metadata.get(key), header.metadata.get(key)
                if a != b:
                    raise ScanFileError(f"{path}: cannot resume, metadata {key} differs (file {a!r}, "
                                        f"this run {b!r}): the scenario changed; {fix}")
                writer = cls(path, f, stored, n, fsync)
                for ds in writer._ds.values():
                    if ds.shape[0] != n:
                        ds.resize(n, axis=0)
                f.flush()
                return writer
        except BaseException:
            f.close()
            raise

    @property
    def path(self) -> Path:
        """The file being written."""
        return self._path

    @property
    def header(self) -> ScanHeader:
        """The header stored in the file."""
        return self._header

    @property
    def n_frames(self) -> int:
        """Frames committed so far."""
        return self._n

    def append(self, samples, pose, probe_position, probe_angle, frame_index, reference_index=-1) -> None:
        """Append one frame and make it durable.

        Parameters
        ----------
        samples : (2, n_samples) array of float
            A-scan pair (channel 0 at -s, 1 at +s), stored as float32.
        pose : (3,) array of float
            Robot pose x [m], y [m], heading [rad].
        probe_position : (2,) array of float
            EMAT centre [m].
        probe_angle : float
            Wave-axis direction [rad].
        frame_index : int
            Index of the frame in the acquisition plan (>= 0).
        reference_index : int
            Row of ``header.references``, -1 for none.
        """
        if self._file is None:
            raise ScanFileError(f"{self._path}: writer is closed; reopen it with ScanWriter.open_append")
        h, where = self._header, f"{self._path}: frame {self._n}"
        values = dict(pose=pose, probe_position=probe_position, probe_angle=probe_angle,
                      frame_index=frame_index, reference_index=reference_index)
        try:
            row = {"samples": _array(samples, np.float32, "samples", (2, h.n_samples),
                                     f"(2, n_samples={h.n_samples})")}
            row.update({name: _array(values[name], dtype, name, tail, str(tail) if tail else "a scalar")
                        for name, (tail, dtype, _, _) in _PER_FRAME.items()})
        except ScanFileError as exc:
            raise ScanFileError(f"{where}: {exc}") from None
        if row["frame_index"] < 0:
            raise ScanFileError(f"{where}: frame_index={int(row['frame_index'])} must be >= 0")
        if not -1 <= row["reference_index"] < h.n_refs:
            raise ScanFileError(f"{where}: reference_index={int(row['reference_index'])} is out of range; "
                                f"use -1 or a row of references 0..{h.n_refs - 1}")
        n = self._n
        with _h5_errors(self._path, f"writing frame {n}", "free disk space and resume with open_append"):
            for name, value in row.items():
                self._ds[name].resize(n + 1, axis=0)
                self._ds[name][n] = value
            # Raised last: a kill before this line leaves frame n uncommitted, and readers trim it.
            self._file.attrs.modify("n_frames_committed", np.int64(n + 1))
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.id.get_vfd_handle())
        self._n = n + 1

    def close(self) -> None:
        """Flush and close the file; safe to call twice."""
        if self._file is not None:
            with _h5_errors(self._path, "closing", "the committed frames are kept; resume with open_append"):
                self._file.close()
            self._file = None

    def __enter__(self) -> ScanWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
