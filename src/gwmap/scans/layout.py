"""Values of the scan store: the header and the frames of a scan set, validated.

:class:`ScanHeader` and :class:`ScanSet` check shapes, dtypes and finiteness when
they are made and hold read-only arrays, so a value that exists is one the HDF5
layout of :mod:`gwmap.scans` can store. All values SI (m, s, Hz, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import ScanFileError

__all__ = ["ScanHeader", "ScanSet", "FILE_TYPE", "FORMAT_VERSION", "CHANNEL_NAMES"]

FILE_TYPE = "gwmap-scans"
FORMAT_VERSION = "1.0"
CHANNEL_NAMES = ("minus", "plus")
# file dataset name -> (trailing shape, dtype, ScanSet field, units attribute)
_PER_FRAME = {
    "pose": ((3,), np.float64, "poses", "m, m, rad"),
    "probe_position": ((2,), np.float64, "probe_positions", "m"),
    "probe_angle": ((), np.float64, "probe_angles", "rad"),
    "frame_index": ((), np.int64, "frame_index", ""),
    "reference_index": ((), np.int32, "reference_index", ""),
}


def _tail(tail: tuple) -> str:
    """Trailing dimensions as they follow ``n_frames`` in a shape message: (3,) -> ", 3"."""
    return "".join(f", {t}" for t in tail)


def _frozen(a: np.ndarray) -> np.ndarray:
    # A read-only view keeps the frozen values frozen without touching the caller's array.
    a = a.view()
    a.flags.writeable = False
    return a


def _array(value, dtype, name: str, shape: tuple | None = None, desc: str = "") -> np.ndarray:
    """``value`` as an ndarray of ``dtype``, refused with a ScanFileError naming ``name``.

    Parameters
    ----------
    value : array_like
    dtype : numpy dtype  integer targets accept only integer input, real ones any real
    name : str  field name for the message
    shape : tuple of int or None, optional  expected shape, None entries match any length
    desc : str  the expected shape as the message spells it

    Returns
    -------
    ndarray of ``dtype``, shape ``shape``; finite when ``dtype`` is real
    """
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
    """``value`` as a finite float [``unit``], with ``bound`` ``">0"``, ``">=0"`` or None."""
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
    """A metadata value as a plain str, int, float or bool scalar (HDF5 attributes hold no more)."""
    value = _item(value)
    if not isinstance(value, (str, int, float)):  # bool is an int
        raise ScanFileError(f"metadata[{key!r}]={value!r} must be a str, int, float or bool scalar")
    return value


def _same(a, b) -> bool:
    """Equality of field values: arrays by dtype and content, dicts key by key, scalars by type and value."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    # type check so that True and 1 (equal in Python) count as different metadata
    return type(a) is type(b) and a == b


def _eq(self, other):
    """``__eq__`` of the value classes: every field :func:`_same` (arrays make the default ambiguous)."""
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
