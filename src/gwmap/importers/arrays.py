"""A-scans from array files: NPZ, MATLAB .mat v5 (as v6 and v7 write it) and v7.3 (HDF5).

The file holds these arrays (names exact; MATLAB sizes below, then the orientation rules):

==========================  ===========  ==========================================================
name                        shape        content
==========================  ===========  ==========================================================
``ascans``                  (n, 2, m)    frame, receiver [minus, plus], sample (any amplitude unit)
``time_s``                  (n,)         each frame's time on the pose log's clock [s]
``direction_deg``           (n,)         EMAT wave axis relative to the robot heading [deg]
``dt_s``, ``t0_s``          scalars      sample interval; time of sample 0 after the excitation start [s]
``excitation``              (k,)         optional drive signal sampled at ``dt_s`` from t = 0
``references``              (r, 2, m)    optional direct-wave shots on a clear plate
``reference_direction_deg`` (r,)         their wave-axis directions relative to the robot [deg]
==========================  ===========  ==========================================================

Orientation. MATLAB stores arrays column-major, so a MATLAB array of size
``[m, 2, n]`` (one A-scan a column, the README's convention) reads in NumPy and
h5py terms as (n, 2, m). Both orientations, (n, 2, m) and its transpose
(m, 2, n), are accepted in every array file: ``n`` is the length of ``time_s``,
and when ``n == m`` a MAT file is read in the MATLAB convention ``[m, 2, n]``
and an NPZ file as NumPy's (n, 2, m). The references follow the same rule with
``r`` and ``m``. A single frame may be a 2-D ``[m, 2]`` / (2, m) array (MATLAB
drops the trailing singleton of ``[m, 2, 1]``); vectors may be rows or columns.

MAT v7.3 files are HDF5 (with a 512-byte user block): every numeric dataset is
read with h5py and transposed back to its MATLAB size, so both MAT versions take
the same path from there. Samples may be integers (ADC codes) or floats; they
are returned as float64 (float32 samples come back bit for bit when stored as
float32 again). Bad values are kept for the data checks; bad structure (a
missing field, a wrong shape or type) raises :class:`~gwmap.errors.ImportDataError`.
"""

from __future__ import annotations

from contextlib import contextmanager
import math
from pathlib import Path
import numpy as np

from .. import units
from ..errors import GwmapError, ImportDataError
from .raw import RawFrames

__all__ = ["read_npz", "read_mat", "raw_from_fields", "FIELDS", "MAT73_SIGNATURE"]

FIELDS = ("ascans", "time_s", "direction_deg", "dt_s", "t0_s", "excitation", "references", "reference_direction_deg")
_REQUIRED = FIELDS[:5]
MAT73_SIGNATURE = b"MATLAB 7.3 MAT-file"
_DOC = "see the README's 'Your own data' for the fields"


@contextmanager
def _parsing(path: Path, what: str, fix: str):
    """Any failure of a third-party parser (numpy's zip reader, scipy's MAT reader, h5py)
    becomes one ImportDataError line naming the file: on a damaged file they raise a dozen
    exception types (ValueError, zlib.error, struct.error, EOFError, MemoryError, ...) that
    all mean the same to the user."""
    try:
        yield
    except GwmapError:
        raise
    except Exception as exc:  # noqa: BLE001 - see the docstring
        msg = " ".join(str(exc).split())[:200] or "no detail"
        raise ImportDataError(f"{path}: cannot be read as {what} ({type(exc).__name__}: {msg}); {fix}") from None


def _numeric(name: str, value, where: str) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        kind = {"b": "logical", "c": "complex", "U": "text", "S": "text", "O": "cell/struct/object", "V": "struct"}
        raise ImportDataError(f"{where}{name} holds {kind.get(a.dtype.kind, str(a.dtype))} values; it must be a "
                              "real numeric array")  # fmt: skip
    return a


def _vector(name: str, value, where: str, length=None) -> np.ndarray:
    """A 1-D float64 vector; MATLAB's row or column vectors (and 1x1 for one element) accepted."""
    a = _numeric(name, value, where)
    if sum(d != 1 for d in a.shape) > 1:
        raise ImportDataError(f"{where}{name} has shape {a.shape}; it must be a vector"
                              + (f" of {length} values" if length is not None else ""))  # fmt: skip
    a = a.astype(np.float64).ravel()
    if length is not None and a.size != length:
        raise ImportDataError(f"{where}{name} has {a.size} values; it needs {length} (one per frame of ascans)")
    return a


def _scalar(name: str, value, where: str, positive: bool) -> float:
    a = _numeric(name, value, where)
    if a.size != 1:
        raise ImportDataError(f"{where}{name} has shape {a.shape}; it must be a single number [s]")
    x = float(a.reshape(()))
    if not math.isfinite(x) or (positive and x <= 0):
        raise ImportDataError(f"{where}{name}={x!r} must be a finite{' positive' if positive else ''} number [s]")
    return x


def _orient(name: str, value, count: int, count_name: str, where: str, prefer_transposed: bool,
            transposed_ok: bool, m: int | None = None) -> np.ndarray:  # fmt: skip
    """``value`` as (count, 2, m) float64 (float32 if it is float32), from (count, 2, m) or, when allowed, (m, 2, count)."""
    a = _numeric(name, value, where)
    if a.ndim == 2 and count == 1:
        # one frame: (2, m), or MATLAB's [m, 2] (it drops the trailing singleton of [m, 2, 1])
        if a.shape[0] == 2 and not (prefer_transposed and a.shape[1] == 2):
            a = a[None]
        elif a.shape[1] == 2:
            a = a.T[None]
    if a.ndim != 3 or a.shape[1] != 2:
        raise ImportDataError(f"{where}{name} has shape {a.shape}; it must be ({count_name}, 2, m): {count_name}, "
                              "receiver [minus, plus], sample")  # fmt: skip
    def fits(shape):
        return shape[0] == count and (m is None or shape[2] == m)

    plain, flipped = fits(a.shape), transposed_ok and fits(a.shape[::-1])
    if not plain and not flipped:
        want = f"({count_name}={count}, 2, m{'' if m is None else '=' + str(m)})"
        raise ImportDataError(f"{where}{name} has shape {a.shape}; expected {want}"
                              + (" or its transpose" if transposed_ok else ""))  # fmt: skip
    if flipped and (not plain or prefer_transposed):
        a = a.transpose(2, 1, 0)
    if a.shape[2] < 1:
        raise ImportDataError(f"{where}{name} has no samples (shape {a.shape})")
    # float32 samples (what acquisition cards and scans.h5 hold) stay float32: exact, and a
    # float64 copy of a large survey would double its memory for nothing
    return np.ascontiguousarray(a, dtype=np.float32 if a.dtype == np.float32 else np.float64)


def raw_from_fields(fields: dict, where: str, *, source: str, transposed_ok: bool = True,
                    prefer_transposed: bool = False) -> RawFrames:  # fmt: skip
    """RawFrames from the named arrays of the module docstring (degrees to radians here).

    Parameters
    ----------
    fields : dict of str -> array_like  the arrays found (missing optional ones absent or None)
    where : str  prefix of error messages (the file and ': ')
    source : str  what was read (``RawFrames.source``)
    transposed_ok : bool  accept (m, 2, n) beside (n, 2, m)
    prefer_transposed : bool  read an ambiguous (n == m) array as (m, 2, n): the MATLAB convention
    """
    missing = [k for k in _REQUIRED if fields.get(k) is None]
    if missing:
        found = ", ".join(sorted(k for k, v in fields.items() if v is not None)) or "nothing"
        raise ImportDataError(f"{where}missing {', '.join(missing)} (found: {found}); {_DOC}")
    time = _vector("time_s", fields["time_s"], where)
    n = time.size
    if n == 0:
        raise ImportDataError(f"{where}time_s is empty: the file holds no frames")
    _frames_match_times(fields["ascans"], n, where, prefer_transposed, transposed_ok)
    ascans = _orient("ascans", fields["ascans"], n, "n", where, prefer_transposed, transposed_ok)
    direction = _vector("direction_deg", fields["direction_deg"], where, n)
    bad = np.flatnonzero(~np.isfinite(direction))
    if bad.size:
        raise ImportDataError(f"{where}direction_deg of frame {bad[0]} is {direction[bad[0]]}; every frame needs "
                              "a finite direction [deg]")  # fmt: skip
    excitation = None
    if fields.get("excitation") is not None:
        excitation = _vector("excitation", fields["excitation"], where)
        if excitation.size == 0 or not np.isfinite(excitation).all():
            raise ImportDataError(f"{where}excitation must be a non-empty vector of finite values (or leave it out "
                                  "for the probe file's tone burst)")  # fmt: skip
    refs, ref_dir = _references(fields, where, ascans.shape[2], prefer_transposed, transposed_ok)
    return RawFrames(ascans=ascans, dt=_scalar("dt_s", fields["dt_s"], where, True),
                     t0=_scalar("t0_s", fields["t0_s"], where, False), time=time, direction=units.deg(direction),
                     excitation=excitation, references=refs, reference_direction=ref_dir, source=source)  # fmt: skip


def _frames_match_times(ascans, n: int, where: str, prefer_transposed: bool, transposed_ok: bool) -> None:
    """Blame ``time_s`` when a well-formed (frames, 2, m) ``ascans`` has another frame count than
    ``time_s`` has values. Neither end of its shape is ``n``; the frames are taken as the end
    nearer to ``n`` (on a tie, the end the orientation rule reads as frames)."""
    shape = np.shape(ascans)
    if len(shape) != 3 or shape[1] != 2 or n in (shape[0], shape[2] if transposed_ok else shape[0]):
        return
    frames = shape[0]
    if transposed_ok and (abs(shape[2] - n), not prefer_transposed) < (abs(shape[0] - n), prefer_transposed):
        frames = shape[2]
    raise ImportDataError(f"{where}time_s has {n} values but ascans has {frames} frames (shape {shape}); give one "
                          "time_s value per frame of ascans")  # fmt: skip


def _references(fields, where, m, prefer_transposed, transposed_ok):
    """(references (r, 2, m) float64, directions (r,) [rad]) or (None, None)."""
    has_ref, has_dir = fields.get("references") is not None, fields.get("reference_direction_deg") is not None
    if has_ref != has_dir:
        raise ImportDataError(f"{where}references and reference_direction_deg go together; give both or neither")
    if not has_ref:
        return None, None
    ref_dir = _vector("reference_direction_deg", fields["reference_direction_deg"], where)
    if ref_dir.size == 0:
        return None, None
    refs = _orient("references", fields["references"], ref_dir.size, "r", where, prefer_transposed, transposed_ok, m)
    if not np.isfinite(ref_dir).all():
        raise ImportDataError(f"{where}reference_direction_deg must be finite [deg]")
    return refs, units.deg(ref_dir)


def read_npz(path) -> RawFrames:
    """Read an ``.npz`` file (``numpy.savez``) holding the fields of the module docstring."""
    path = Path(path)
    with _parsing(path, "NPZ", "save the fields with numpy.savez(path, ascans=..., time_s=..., ...)"):
        # our own handle: numpy leaves its file open when the zip directory is damaged
        with open(path, "rb") as fh:
            obj = np.load(fh, allow_pickle=False)
            if not isinstance(obj, np.lib.npyio.NpzFile):
                raise ImportDataError(f"{path}: holds one array (.npy), not the named fields; save them with "
                                      "numpy.savez(path, ascans=..., time_s=..., ...)")  # fmt: skip
            with obj:
                fields = {k: obj[k] for k in FIELDS if k in obj.files}
    return raw_from_fields(fields, f"{path}: ", source=f"npz:{path.name}")


def read_mat(path) -> RawFrames:
    """Read a MATLAB ``.mat`` file (v5 / v6 / v7 with :class:`_Mat5`, v7.3 with h5py)."""
    path = Path(path)
    import h5py

    with _parsing(path, "a MAT file", "save it from MATLAB with save(file, 'ascans', 'time_s', ...)"):
        is_h5 = h5py.is_hdf5(path)
    fields = _mat73_fields(path) if is_h5 else _mat5_fields(path)
    return raw_from_fields(fields, f"{path}: ", source=f"mat{'73' if is_h5 else '5'}:{path.name}",
                           prefer_transposed=True)  # fmt: skip


# MAT v5 data types (miXXX) -> NumPy dtype, and numeric MATLAB classes (mxXXX_CLASS) -> dtype
_MI = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 9: "f8", 12: "i8", 13: "u8"}
_MX = {6: "f8", 7: "f4", 8: "i1", 9: "u1", 10: "i2", 11: "u2", 12: "i4", 13: "u4", 14: "i8", 15: "u8"}
_MX_OTHER = {1: "cell", 2: "struct", 3: "object", 4: "char", 5: "sparse", 16: "function handle", 17: "opaque"}
_MI_MATRIX, _MI_COMPRESSED = 14, 15
_MAX_INFLATE = 1 << 33  # bytes one compressed variable may expand to (8 GiB)


class _Mat5:
    """A MAT v5 (v6, v7) file parsed in NumPy (the MathWorks "MAT-File Format" document):
    scipy's compiled reader crashes the process on some damaged files, this one refuses them.
    Only the variables named in FIELDS are decoded, only as real numeric arrays."""

    def __init__(self, path: Path):
        self.where = f"{path}: "
        try:
            self.data = memoryview(path.read_bytes())  # slices of a memoryview copy nothing
        except OSError as exc:
            raise ImportDataError(f"{path}: cannot be read ({exc.strerror or exc})") from None
        head = bytes(self.data[:128])
        if len(head) < 128 or not head.startswith(b"MATLAB"):
            self.fail("no MAT v5 header (a MAT v4 file, or not MAT)", "save it from MATLAB with save(file, ..., '-v7')")
        self.order = {b"IM": "<", b"MI": ">"}.get(head[126:128])
        if self.order is None:
            self.fail("the header's endian indicator is neither IM nor MI")

    def fail(self, problem: str, fix: str = "the file is damaged; save it again from MATLAB"):
        raise ImportDataError(f"{self.where}{problem}; {fix}")

    def elements(self, buf: bytes, start: int = 0):
        """(type, payload) of each data element of ``buf`` from ``start``."""
        pos, n = start, len(buf)
        while pos + 8 <= n:
            kind, size = (int(v) for v in np.frombuffer(buf, self.order + "u4", 2, pos))
            if kind >> 16:  # small data element: size and type in the first 4 bytes, data in the next 4
                kind, size = kind & 0xFFFF, kind >> 16
                if size > 4:
                    self.fail(f"a small data element at byte {pos} declares {size} bytes")
                yield kind, buf[pos + 4:pos + 4 + size]
                pos += 8
                continue
            end = pos + 8 + size
            if end > n:
                self.fail(f"a data element at byte {pos} runs past the end of the file (truncated)")
            yield kind, buf[pos + 8:end]
            pos = end if kind == _MI_COMPRESSED else pos + 8 + (size + 7) // 8 * 8  # compressed ones are not padded

    def inflate(self, payload: bytes) -> bytes:
        import zlib

        try:
            d = zlib.decompressobj()
            out = d.decompress(payload, _MAX_INFLATE)
        except zlib.error as exc:
            self.fail(f"a compressed variable cannot be inflated ({exc})")
        if d.unconsumed_tail:
            self.fail(f"a compressed variable expands beyond {_MAX_INFLATE >> 30} GiB")
        return memoryview(out)

    def matrix(self, payload: bytes):
        """(name, array in its MATLAB size, or a str naming a non-numeric class) of a miMATRIX."""
        sub = list(self.elements(payload))
        if len(sub) < 3 or sub[0][0] != 6 or len(sub[0][1]) < 8 or sub[1][0] != 5:
            return None, None  # an empty matrix (MATLAB writes [] as no sub-elements) or junk we do not need
        flags = int(np.frombuffer(sub[0][1], self.order + "u4", 1)[0])
        dims = [int(v) for v in np.frombuffer(sub[1][1], self.order + "i4", len(sub[1][1]) // 4)]
        name = bytes(sub[2][1]).decode("ascii", "replace")
        if name not in FIELDS:
            return None, None
        cls = flags & 0xFF
        if cls not in _MX or flags & 0x0A00:  # 0x800 complex, 0x200 logical
            kind = "complex" if flags & 0x800 else "logical" if flags & 0x200 else _MX_OTHER.get(cls, f"class {cls}")
            return name, kind
        if len(sub) < 4 or sub[3][0] not in _MI or any(d < 0 for d in dims) or len(dims) < 2:
            self.fail(f"variable {name} has no readable real part")
        values = np.frombuffer(sub[3][1], self.order + _MI[sub[3][0]], len(sub[3][1]) // np.dtype(_MI[sub[3][0]]).itemsize)
        if values.size != math.prod(dims):
            self.fail(f"variable {name} declares size {dims} but holds {values.size} values")
        return name, values.astype(_MX[cls]).reshape(dims, order="F")

    def fields(self) -> dict:
        out = {}
        for kind, payload in self.elements(self.data, 128):
            if kind == _MI_COMPRESSED:
                kind, payload = next(iter(self.elements(self.inflate(payload))), (0, b""))
            if kind == _MI_MATRIX:
                name, value = self.matrix(payload)
                if isinstance(value, str):
                    raise ImportDataError(f"{self.where}{name} is a MATLAB {value} array; store it as double or "
                                          "single (or an integer type)")  # fmt: skip
                if name is not None:
                    out[name] = value
        return out


def _mat5_fields(path: Path) -> dict:
    return _Mat5(path).fields()


def _mat73_fields(path: Path) -> dict:
    import h5py

    fields = {}
    with _parsing(path, "a MAT v7.3 (HDF5) file", "save it from MATLAB with save(file, ..., '-v7.3')"):
        with h5py.File(path, "r") as f:
            for name in FIELDS:
                obj = f.get(name)
                if obj is None:
                    continue
                if not isinstance(obj, h5py.Dataset):
                    raise ImportDataError(f"{path}: {name} is a MATLAB struct or group; store it as a numeric array")
                cls = obj.attrs.get("MATLAB_class", b"")
                cls = cls.decode("ascii", "replace") if isinstance(cls, bytes) else str(cls)
                if cls in ("char", "cell", "struct", "logical", "function_handle") or obj.dtype.kind not in "iuf":
                    # MATLAB stores complex numbers as a compound of real and imag
                    kind = "complex" if obj.dtype.names else cls if cls not in ("", "double", "single") else obj.dtype
                    raise ImportDataError(f"{path}: {name} is a MATLAB {kind} array; store it as double or single "
                                          "(or an integer type)")  # fmt: skip
                if obj.attrs.get("MATLAB_empty", 0):
                    fields[name] = np.zeros((0,))
                    continue
                # MATLAB writes column-major: h5py's shape is the MATLAB size reversed
                fields[name] = np.asarray(obj[()]).T
    return fields
