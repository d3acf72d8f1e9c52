"""The scan store: A-scan pairs, poses and probe set-up in one HDF5 file.

Simulated and measured data enter the rest of gwmap only through this file, so a
measured crawler data set is converted to the layout below and nothing else changes.
The layout follows the spirit of MFMC (root ``TYPE``/``VERSION``, SI units, one
probe position and direction per frame, samples appendable along frames).

Data layout (format VERSION 1.0, all values SI: m, s, Hz, rad)
-------------------------------------------------------------
``/`` (root) attributes
    ``TYPE = "gwmap-scans"``, ``VERSION = "1.0"``, ``units = "SI"`` (optional, but
    when present it must be ``"SI"``), ``scenario_yaml`` (optional, str: the scenario
    text), ``n_frames_committed`` (optional int: frames 0..n-1 are complete; when
    absent every stored frame counts).
``/metadata`` group (optional)
    One scalar attribute (str, int, float or bool) per key, e.g. ``source =
    "measured"``, ``model``, ``mode = "SH1"``, ``scenario_hash``, ``gwmap_version``.
``/probe`` group attributes
    ``receiver_offset`` [m] distance s of each receiver from the EMAT centre along
    the wave axis; ``frequency`` [Hz] centre frequency; ``group_velocity`` [m/s] of
    the mode used for ranging.
``/sequence`` group
    ``samples`` (n_frames, 2, n_samples) float32 A-scans (amplitude in any consistent
    unit), attributes ``dt`` [s] sample interval, ``t0`` [s] time of sample 0 after
    the start of the excitation, ``channel_names = ["minus", "plus"]``: channel 0 is
    the receiver at -s along the wave axis, channel 1 the one at +s.
    ``excitation`` (n_exc,) float64 drive signal sampled at ``dt`` from t = 0.
    ``pose`` (n_frames, 3) float64 robot pose x [m], y [m], heading [rad].
    ``probe_position`` (n_frames, 2) float64 EMAT centre x, y [m] in the plate frame.
    ``probe_angle`` (n_frames,) float64 wave-axis direction [rad], counter-clockwise
    from +x (the +s receiver looks along it).
    ``frame_index`` (n_frames,) int64 index of the frame in the acquisition plan.
    ``reference_index`` (n_frames,) int32 row of ``/references`` for the frame, -1
    for none.
``/references`` (n_refs, 2, n_samples) float32 (optional)
    Direct-wave reference pairs (same EMAT, no reflector in the window) that ranging
    subtracts; same channel order, ``dt`` and ``t0`` as ``samples``.

MATLAB writes arrays column-major: an array of size [n_samples, 2, n_frames] in
MATLAB appears here as (n_frames, 2, n_samples).  Writers append frame by frame and
raise ``n_frames_committed`` last, so after a crash the datasets may be longer than
``n_frames_committed``; readers trim to it.
"""

from __future__ import annotations

import math
import os
import secrets
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path

import h5py
import numpy as np

from .errors import ScanFileError

__all__ = ["ScanHeader", "ScanSet", "ScanWriter", "read_scans", "read_header", "write_scans",
           "FILE_TYPE", "FORMAT_VERSION", "CHANNEL_NAMES"]

FILE_TYPE = "gwmap-scans"
FORMAT_VERSION = "1.0"
CHANNEL_NAMES = ("minus", "plus")
_ROW_CHUNK = 256  # per-frame rows are tiny; one-row chunks would bloat the B-tree
# file dataset name -> (trailing shape, dtype, ScanSet field, units attribute)
_PER_FRAME = {
    "pose": ((3,), np.float64, "poses", "m, m, rad"),
    "probe_position": ((2,), np.float64, "probe_positions", "m"),
    "probe_angle": ((), np.float64, "probe_angles", "rad"),
    "frame_index": ((), np.int64, "frame_index", ""),
    "reference_index": ((), np.int32, "reference_index", ""),
}
_RESUME_FIELDS = (("n_samples", ""), ("dt", " s"), ("t0", " s"), ("receiver_offset", " m"),
                  ("frequency", " Hz"))


def _tail(tail: tuple) -> str:
    return "".join(f", {t}" for t in tail)


def _frozen(a: np.ndarray) -> np.ndarray:
    # A read-only view keeps the frozen values frozen without touching the caller's array.
    a = a.view()
    a.flags.writeable = False
    return a


def _array(value, dtype, name: str, shape: tuple | None = None, desc: str = "") -> np.ndarray:
    integer = np.dtype(dtype).kind == "i"
    try:
        a = np.asarray(value)
        if a.size and a.dtype.kind not in ("iu" if integer else "fiu"):
            raise TypeError(f"dtype {a.dtype} is not {'integer' if integer else 'real'}")
        with np.errstate(over="ignore"):  # an overflow becomes inf, refused just below
            a = a.astype(dtype, copy=False)
    except (TypeError, ValueError) as exc:
        raise ScanFileError(f"{name} must be a numeric array: {exc}") from None
    # None in `shape` accepts any length along that axis
    if shape is not None and (a.ndim != len(shape)
                              or any(e not in (None, d) for e, d in zip(shape, a.shape))):
        raise ScanFileError(f"{name} has shape {a.shape}, expected {desc}")
    if not integer and not np.isfinite(a).all():
        raise ScanFileError(f"{name} contains NaN or infinite values (or values too large for "
                            f"{np.dtype(dtype).name}); every value must be finite")
    return a


def _scalar(value, name: str, unit: str, bound: str | None) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ScanFileError(f"{name}={value!r} must be a number [{unit}]") from None
    if not math.isfinite(x) or (bound == ">0" and x <= 0) or (bound == ">=0" and x < 0):
        need = {">0": "finite and positive", ">=0": "finite and >= 0"}.get(bound, "finite")
        raise ScanFileError(f"{name}={x!r} {unit} must be {need}")
    return x


def _item(value):
    # Tools such as MATLAB store scalars as 1-element arrays and strings as fixed bytes;
    # numpy scalars become Python ones so metadata compares and prints plainly.
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(())[()]
    if isinstance(value, np.generic):
        value = value.item()
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else value


def _meta_value(key, value):
    value = _item(value)
    if not isinstance(value, (str, int, float)):  # bool is an int
        raise ScanFileError(f"metadata[{key!r}]={value!r} must be a str, int, float or bool scalar")
    return value


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    # type check so that True and 1 (equal in Python) count as different metadata
    return type(a) is type(b) and a == b


def _eq(self, other):
    if type(other) is not type(self):
        return NotImplemented
    return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))


@dataclass(frozen=True, eq=False)
class ScanHeader:
    """Everything that is constant over a scan set.

    Parameters
    ----------
    n_samples : int
        Samples per A-scan.
    dt : float
        Sample interval [s].
    t0 : float
        Time of sample 0 relative to the start of the excitation [s].
    excitation : (n_exc,) ndarray of float64
        Drive signal sampled at ``dt`` from t = 0 (amplitude in any unit).
    receiver_offset : float
        Distance s of each receiver from the EMAT centre along the wave axis [m].
    frequency : float
        Centre frequency [Hz].
    group_velocity : float
        Group velocity of the mode used for ranging [m/s].
    references : (n_refs, 2, n_samples) ndarray of float32
        Direct-wave reference pairs, channels as in :class:`ScanSet`; n_refs may be 0.
    scenario_yaml : str or None
        The scenario text the scans were made from.
    metadata : dict of str -> str | int | float | bool
        Free-form provenance, e.g. ``model``, ``mode``, ``scenario_hash``, ``source``
        (``"simulated"`` or ``"measured"``), ``gwmap_version``.
    """

    n_samples: int
    dt: float
    t0: float
    excitation: np.ndarray
    receiver_offset: float
    frequency: float
    group_velocity: float
    references: np.ndarray
    scenario_yaml: str | None = None
    metadata: dict = field(default_factory=dict)

    __eq__ = _eq
    __hash__ = None  # arrays and a dict inside: not hashable

    def __post_init__(self):
        put = object.__setattr__
        n = self.n_samples
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ScanFileError(f"n_samples={n!r} must be a positive integer")
        put(self, "n_samples", int(n))
        for name, unit, bound in (("dt", "s", ">0"), ("t0", "s", None), ("receiver_offset", "m", ">=0"),
                                  ("frequency", "Hz", ">0"), ("group_velocity", "m/s", ">0")):
            put(self, name, _scalar(getattr(self, name), name, unit, bound))
        exc = _array(self.excitation, np.float64, "excitation")
        if exc.ndim != 1 or exc.size == 0:
            raise ScanFileError(f"excitation has shape {exc.shape}, expected a non-empty (n_exc,) array")
        refs = np.asarray(self.references)
        if refs.size == 0 and refs.ndim < 3:  # accept [] / np.empty(0) for "no references"
            refs = np.zeros((0, 2, n), np.float32)
        refs = _array(refs, np.float32, "references", (None, 2, n), f"(n_refs, 2, n_samples={n})")
        put(self, "excitation", _frozen(exc))
        put(self, "references", _frozen(refs))
        if self.scenario_yaml is not None and not isinstance(self.scenario_yaml, str):
            raise ScanFileError(f"scenario_yaml must be a str or None, "
                                f"not {type(self.scenario_yaml).__name__}")
        if not isinstance(self.metadata, dict) or not all(
                isinstance(k, str) and k and "/" not in k for k in self.metadata):
            raise ScanFileError("metadata must be a dict whose keys are non-empty str without '/'")
        put(self, "metadata", {k: _meta_value(k, v) for k, v in self.metadata.items()})

    @property
    def n_refs(self) -> int:
        """Number of reference pairs in ``references``."""
        return len(self.references)

    def times(self) -> np.ndarray:
        """Sample times ``t0 + dt * arange(n_samples)``: (n_samples,) float64 [s]."""
        return self.t0 + self.dt * np.arange(self.n_samples)


@dataclass(frozen=True, eq=False)
class ScanSet:
    """A set of A-scan pairs with the robot pose and probe placement of each frame.

    Parameters
    ----------
    header : ScanHeader
    samples : (n_frames, 2, n_samples) ndarray of float32
        A-scans sampled at ``header.dt`` from ``header.t0``; channel 0 is the receiver
        at -s along the wave axis, channel 1 the receiver at +s.
    poses : (n_frames, 3) ndarray of float64
        Robot pose x [m], y [m], heading [rad].
    probe_positions : (n_frames, 2) ndarray of float64
        EMAT centre in the plate frame [m].
    probe_angles : (n_frames,) ndarray of float64
        Wave-axis direction in the plate frame [rad], counter-clockwise from +x.
    reference_index : (n_frames,) ndarray of int32
        Row of ``header.references`` for each frame, -1 for none.
    frame_index : (n_frames,) ndarray of int64
        Index of each frame in the acquisition plan.
    """

    header: ScanHeader
    samples: np.ndarray
    poses: np.ndarray
    probe_positions: np.ndarray
    probe_angles: np.ndarray
    reference_index: np.ndarray
    frame_index: np.ndarray

    __eq__ = _eq
    __hash__ = None

    def __post_init__(self):
        h = self.header
        if not isinstance(h, ScanHeader):
            raise ScanFileError(f"header must be a ScanHeader, not {type(h).__name__}")
        s = _array(self.samples, np.float32, "samples", (None, 2, h.n_samples),
                   f"(n_frames, 2, n_samples={h.n_samples})")
        object.__setattr__(self, "samples", _frozen(s))
        for tail, dtype, attr, _ in _PER_FRAME.values():
            a = _array(getattr(self, attr), dtype, attr, (len(s), *tail), f"(n_frames={len(s)}{_tail(tail)})")
            object.__setattr__(self, attr, _frozen(a))
        bad = (self.reference_index < -1) | (self.reference_index >= h.n_refs)
        if bad.any():
            raise ScanFileError(f"reference_index {self.reference_index[bad][0]} is out of range: "
                                f"use -1 or a row of references 0..{h.n_refs - 1}")

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.samples)

    def times(self) -> np.ndarray:
        """Sample times: (n_samples,) float64 [s], see :meth:`ScanHeader.times`."""
        return self.header.times()

    def frames(self, index) -> ScanSet:
        """The frames picked by ``index`` (int, slice, int array or bool mask) as a new ScanSet."""
        idx = np.atleast_1d(np.arange(self.n_frames)[index])
        return ScanSet(self.header, *(getattr(self, f.name)[idx] for f in fields(self)[1:]))


def _one_line(exc: BaseException) -> str:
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
    path = Path(path)
    if not path.exists():
        raise ScanFileError(f"{path}: no such file; check the path, or run the simulation that writes it")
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


def read_header(path) -> ScanHeader:
    """Read the header of a scans file without loading its samples.

    Raises
    ------
    ScanFileError
        The file is missing, not HDF5 or not in the gwmap-scans layout.
    """
    path, f = _open_h5(path, "r")
    with f, _h5_errors(path, "reading the header", "the file may be corrupt; re-create it"):
        return _validate(path, f)[0]


def read_scans(path) -> ScanSet:
    """Read a whole scans file, trimmed to its committed frames.

    Raises
    ------
    ScanFileError
        The file is missing, not HDF5, not in the gwmap-scans layout or inconsistent.
    """
    path, f = _open_h5(path, "r")
    with f, _h5_errors(path, "reading the scans", "the file may be corrupt; re-create it"):
        header, n = _validate(path, f)
        seq = f["sequence"]
        arrays = {attr: seq[name][:n] for name, (_, _, attr, _) in _PER_FRAME.items()}
        try:
            return ScanSet(header, seq["samples"][:n], **arrays)
        except ScanFileError as exc:
            raise ScanFileError(f"{path}: {exc}; fix the per-frame data in the file") from None


def _write_layout(f: h5py.File, header: ScanHeader, scans: ScanSet | None) -> None:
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
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _check_type(path, value, cls) -> None:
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
