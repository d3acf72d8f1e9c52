"""MFMC files in and out: the NDE community's HDF5 convention for ultrasonic array data.

MFMC (Multi-frame Full Matrix Capture; file structure 2.0.0, specification document
2.0.0b, P. Wilcox, University of Bristol, github.com/ndtatbristol/mfmc) stores
*sequences* of *frames*: the A-scans of one probe placement, each with a transmit and
a receive *focal law* naming probe elements. Groups are found by their ``TYPE``
(``SEQUENCE``, ``PROBE``, ``LAW``) anywhere in the file and cross-referenced with
HDF5 object references; element and placement indices start at 1; SI units. The
specification writes dimensions column-major, h5py row-major: ``MFMC_DATA``
[N_T, N_A, N_F] reads as (frame, A-scan, sample), ``PROBE_POSITION`` [3, N_Q, N_B]
as (placement, probe, xyz).

gwmap as MFMC. ``PROBE<1>`` has three elements on its x axis (the wave axis):
1 the PPM EMAT at (0, 0, 0), 2 the receiver at (-s, 0, 0) (gwmap channel 0), 3 the
receiver at (+s, 0, 0) (channel 1). ``TRANSMIT_LAW`` = [LAW<1>, LAW<1>] (element 1),
``RECEIVE_LAW`` = [LAW<2>, LAW<3>]. Frame k has placement k: ``PROBE_POSITION`` =
(x, y, 0) of the EMAT centre, ``PROBE_X_DIRECTION`` = (cos a, sin a, 0),
``PROBE_Y_DIRECTION`` = (sin a, -cos a, 0), so that the probe's z axis points into
the plate (the emission direction the specification recommends). Element sizes come
from ``/metadata`` ``magnet_rows``, ``period_m``, ``aperture_m`` (EMAT N p / 2 along
the axis by ``aperture`` across; receivers line coils ``aperture`` long, no width);
a size not recorded is a zero vector. ``TIME_STEP`` = dt, ``START_TIME`` = t0,
``CENTRE_FREQUENCY`` = frequency, ``SPECIMEN_VELOCITY`` = [shear, longitudinal]
(NaN where unknown).

gwmap's extras. The specification lets user groups sit at any level, and MFMC
readers skip names they do not know. The group ``{sequence}/gwmap`` (no ``TYPE``, so
no MFMC group) holds what an exact round trip needs: attributes ``format =
"gwmap-mfmc-extras"``, ``format_version = "1.0"``, ``units = "SI"``,
``receiver_offset`` [m], ``frequency`` [Hz], ``group_velocity`` [m/s], optional
``scenario_yaml``; datasets ``pose`` (n, 3) float64 [m, m, rad], ``probe_angle`` (n,)
float64 [rad] (exact; the x direction's angle is good only to rounding),
``frame_index`` (n,) int64, ``reference_index`` (n,) int32, ``excitation`` (k,)
float64, ``references`` (r, 2, m) float32, and a subgroup ``metadata`` with the scan
file's ``/metadata`` attributes.

A foreign file is read assuming the plate is the GCS x-y plane, one transmitting and
two receiving elements of one probe, and receivers on either side of the transmitter
along the probe's x axis.
"""

from __future__ import annotations

from contextlib import contextmanager
import math
import os
from pathlib import Path
import secrets

import h5py
import numpy as np

from ..errors import GwmapError, ImportDataError, ScanFileError
from ..scans import ScanHeader, ScanSet
from ..scans.layout import _item  # attributes as plain scalars, as the scan store reads them
from .raw import RawFrames

__all__ = ["read_mfmc", "read_mfmc_scans", "write_mfmc", "MFMC_VERSION", "EXTRAS_GROUP", "EXTRAS_FORMAT"]

#: MFMC file-structure version written (and the major version read)
MFMC_VERSION = "2.0.0"
#: name of gwmap's extras group inside the sequence, and its format tag
EXTRAS_GROUP = "gwmap"
EXTRAS_FORMAT = "gwmap-mfmc-extras"
EXTRAS_VERSION = "1.0"
_ASCII = h5py.string_dtype("ascii")
_FIX = "give an MFMC file written to the specification (github.com/ndtatbristol/mfmc)"
_IMPORT_HINT = "import it with `gwmap import FILE --probe PROBE.yaml --out DIR`"
# per-frame extras: dataset -> (trailing shape, dtype, ScanSet field)
_EXTRA_ROWS = {
    "pose": ((3,), np.float64, "poses"),
    "probe_angle": ((), np.float64, "probe_angles"),
    "frame_index": ((), np.int64, "frame_index"),
    "reference_index": ((), np.int32, "reference_index"),
}
# optional sequence / probe attributes kept as RawFrames metadata "mfmc_<name>"
_OPTIONAL_META = ("TAG", "OPERATOR", "DATE_AND_TIME", "RECEIVER_AMPLIFIER_GAIN", "FILTER_DESCRIPTION",
                  "PROBE_MANUFACTURER", "PROBE_SERIAL_NUMBER", "PROBE_TAG")


# -- reading ---------------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _type_of(obj) -> str | None:
    """The MFMC ``TYPE`` of a group, upper case, or None."""
    value = _item(obj.attrs["TYPE"]) if "TYPE" in obj.attrs else None
    return value.strip().upper() if isinstance(value, str) else None


@contextmanager
def _h5_errors(path: Path, action: str):
    # corrupt content surfaces from h5py as OSError/KeyError/ValueError/...: one line instead
    try:
        yield
    except GwmapError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise ImportDataError(f"{path}: {action} failed ({_one_line(exc)}); the file may be truncated "
                              f"or corrupt, {_FIX}") from exc


class _Reader:
    """One open MFMC file, raising one-line ImportDataErrors that name it."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise ImportDataError(f"{self.path}: no such file; check the path of the MFMC file")
        if self.path.is_dir():
            self.fail("is a directory", "give the path of an MFMC (.mfmc, HDF5) file")
        with _h5_errors(self.path, "checking the HDF5 signature"):
            is_h5 = h5py.is_hdf5(self.path)
        if not is_h5:
            self.fail("not an HDF5 file (empty, truncated or another format)")
        with _h5_errors(self.path, "opening"):
            self.f = h5py.File(self.path, "r")

    def fail(self, problem: str, fix: str = _FIX):
        raise ImportDataError(f"{self.path}: {problem}; {fix}")

    def dataset(self, group, name: str) -> h5py.Dataset:
        obj = group.get(name)
        if not isinstance(obj, h5py.Dataset):
            self.fail(f"missing dataset {group.name.rstrip('/')}/{name}")
        return obj

    def number(self, group, name: str) -> float:
        value = _item(group.attrs[name]) if name in group.attrs else None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"{group.name}/{name}={value!r} is missing or not a number", "store it as a float in SI units")
        return float(value)

    def refs(self, group, name: str, kind: str) -> list:
        """The groups of TYPE ``kind`` that dataset ``name`` of ``group`` references, in order."""
        ds, where = self.dataset(group, name), f"{group.name}/{name}"
        if h5py.check_ref_dtype(ds.dtype) is not h5py.Reference:
            self.fail(f"{where} has dtype {ds.dtype}, not HDF5 object references", f"reference the {kind} groups")
        out = []
        for i, ref in enumerate(np.asarray(ds[()]).ravel()):
            try:
                out.append(self.f[ref])
            except (ValueError, KeyError, TypeError):
                out.append(None)
            if not isinstance(out[-1], h5py.Group) or _type_of(out[-1]) != kind:
                self.fail(f"{where}[{i}] does not point to a group with TYPE='{kind}'",
                          f"make every entry a reference to a {kind} group")
        return out

    def array(self, group, name: str, shape: tuple, desc: str, kinds: str = "fi") -> np.ndarray:
        """Dataset ``name`` of ``group``, refused unless its shape matches (None: any length)."""
        ds = self.dataset(group, name)
        if (ds.ndim != len(shape) or any(e not in (None, d) for e, d in zip(shape, ds.shape))
                or ds.dtype.kind not in kinds):
            self.fail(f"{group.name}/{name} has shape {ds.shape} and dtype {ds.dtype}, expected {desc}")
        return ds[()]


def _pick_sequence(r: _Reader, sequence) -> h5py.Group:
    names = []
    r.f.visititems(lambda name, obj: names.append("/" + name)
                   if isinstance(obj, h5py.Group) and _type_of(obj) == "SEQUENCE" else None)
    if not names:
        if _type_of(r.f) == "GWMAP-SCANS":
            r.fail("is a gwmap scans file, not MFMC", "map it directly with `gwmap map DIR`")
        if _type_of(r.f) != "MFMC":
            r.fail("not an MFMC file: no TYPE='MFMC' on / and no group with TYPE='SEQUENCE'")
        r.fail("has no MFMC sequence (no group with TYPE='SEQUENCE')", "add the sequence that holds MFMC_DATA")
    if sequence is None and len(names) > 1:
        r.fail(f"holds {len(names)} MFMC sequences ({', '.join(names)})",
               f"choose one by name, e.g. sequence={names[0]!r} (gwmap import --sequence)")
    want = names[0] if sequence is None else str(sequence)
    picked = [n for n in names if n == "/" + want.lstrip("/") or n.rsplit("/", 1)[-1] == want]
    if len(picked) != 1:
        r.fail(f"sequence {want!r} is {'ambiguous' if picked else 'not in the file'}",
               f"choose one of {', '.join(names)}")
    return r.f[picked[0]]


def _law_pec(r: _Reader, law: h5py.Group) -> tuple[str, int]:
    """(probe group name, 0-based element index) of a single-element focal law."""
    probes = r.refs(law, "PROBE", "PROBE")
    elements = np.asarray(r.dataset(law, "ELEMENT")[()]).ravel()
    if len(probes) != 1 or elements.size != 1:
        r.fail(f"focal law {law.name} uses {max(len(probes), elements.size)} probe elements",
               "gwmap reads laws of one element each: the EMAT transmits, each receiver receives")
    e = elements[0]
    if elements.dtype.kind not in "fiu" or not (math.isfinite(e) and e == int(e) and e >= 1):
        r.fail(f"{law.name}/ELEMENT={e!r} is not a 1-based element index")
    return probes[0].name, int(e) - 1


def _channels(r: _Reader, seq: h5py.Group, trust_order: bool) -> dict:
    """The transmitter and the [minus, plus] receivers of a sequence's focal laws: ``probe``
    (group), ``order`` (A-scan of the minus and the plus receiver), ``tx`` (the transmitter's
    PCS position (3,) [m]) and ``offsets`` (the receivers' PCS x from it, [minus, plus] [m])."""
    tx_laws, rx_laws = r.refs(seq, "TRANSMIT_LAW", "LAW"), r.refs(seq, "RECEIVE_LAW", "LAW")
    if len(tx_laws) != 2 or len(rx_laws) != 2:
        r.fail(f"{seq.name} has {len(tx_laws)} transmit and {len(rx_laws)} receive laws",
               "gwmap needs 2 A-scans per frame: the EMAT transmitting, received at -s and at +s")
    tx = {_law_pec(r, law) for law in tx_laws}
    rx = [_law_pec(r, law) for law in rx_laws]
    (probe_name, tx_el), rx_el = min(tx), [e for _, e in rx]
    if len(tx) != 1 or any(p != probe_name for p, _ in rx) or len({tx_el, *rx_el}) != 3:
        r.fail(f"{seq.name}: TRANSMIT_LAW/RECEIVE_LAW do not describe one transmitter and two other "
               "receiving elements of one probe", "give the EMAT and the two receivers as elements of one PROBE")
    probe = r.f[probe_name]
    elements = np.asarray(r.array(probe, "ELEMENT_POSITION", (None, 3), "(N_E, 3) floats (MFMC [3, N_E])"),
                          np.float64)
    if max(tx_el, *rx_el) >= len(elements):
        r.fail(f"a law uses element {max(tx_el, *rx_el) + 1} of {probe.name}, which has {len(elements)}")
    dx = elements[rx_el, 0] - elements[tx_el, 0]
    if dx[0] < 0 < dx[1] or trust_order and not dx[1] < 0 < dx[0]:
        order = [0, 1]
    elif dx[1] < 0 < dx[0]:
        order = [1, 0]
    else:
        r.fail(f"the receivers of {seq.name} lie at x = {dx[0]:.6g} m and {dx[1]:.6g} m from the transmitter "
               f"in {probe.name}", "put one receiver on each side of the EMAT along the probe's x axis")
    return dict(probe=probe, order=order, tx=elements[tx_el], offsets=dx[order])


def _placements(r: _Reader, seq: h5py.Group, ch: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """EMAT centre (n, 2) [m] and wave-axis angle (n,) [rad] of each frame in the GCS x-y plane."""
    probes = [g.name for g in r.refs(seq, "PROBE_LIST", "PROBE")]
    if ch["probe"].name not in probes:
        r.fail(f"{seq.name}/PROBE_LIST does not list {ch['probe'].name}, the probe its laws use")
    q, n_b, vec = probes.index(ch["probe"].name), None, []
    for name in ("PROBE_POSITION", "PROBE_X_DIRECTION", "PROBE_Y_DIRECTION"):
        a = r.array(seq, name, (n_b, len(probes), 3), f"(N_B{'' if n_b is None else f'={n_b}'}, {len(probes)}, 3)"
                    " floats (placements, probes, xyz; MFMC [3, N_Q, N_B])")
        n_b = len(a)
        vec.append(np.asarray(a[:, q, :], np.float64))
    idx = r.array(seq, "PROBE_PLACEMENT_INDEX", (n, 2), f"({n}, 2) integers (frames, A-scans; MFMC [N_A, N_F])",
                  "fiu")
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(idx) | (idx != np.round(idx)) | (idx < 1) | (idx > n_b)
    if bad.any():
        k = tuple(np.argwhere(bad)[0])
        r.fail(f"{seq.name}/PROBE_PLACEMENT_INDEX[{k[0]}, {k[1]}]={idx[k]!r} is not a placement 1..{n_b}",
               "give every A-scan the 1-based index of its probe placement")
    idx = idx.astype(np.int64) - 1
    origin, ex, ey = vec
    centre = origin[:, :2]
    if np.any(ch["tx"] != 0):  # the EMAT is off the PCS origin: carry its offset into the GCS
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = ex / np.linalg.norm(ex, axis=1, keepdims=True)
            uy = ey - np.sum(ey * ux, axis=1, keepdims=True) * ux
            uy /= np.linalg.norm(uy, axis=1, keepdims=True)
            centre = (origin + ch["tx"] @ np.stack([ux, uy, np.cross(ux, uy)], axis=1))[:, :2]
    with np.errstate(invalid="ignore"):
        angle = np.where(np.hypot(ex[:, 0], ex[:, 1]) > 0, np.arctan2(ex[:, 1], ex[:, 0]), np.nan)
    if np.array_equal(idx[:, 0], idx[:, 1]):
        return centre[idx[:, 0]], angle[idx[:, 0]]
    # the two A-scans of a frame were placed apart (two firings): the frame sits between them
    mid = 0.5 * (centre[idx[:, 0]] + centre[idx[:, 1]])
    return mid, np.angle(np.exp(1j * angle[idx[:, 0]]) + np.exp(1j * angle[idx[:, 1]]))


def _extras(r: _Reader, seq: h5py.Group, n: int) -> dict | None:
    """gwmap's extras group of the sequence (None when absent): attributes and, when they
    still have one row per frame, the per-frame datasets (``rows``)."""
    g = seq.get(EXTRAS_GROUP)
    if not isinstance(g, h5py.Group) or _item(g.attrs.get("format", "")) != EXTRAS_FORMAT:
        return None
    version, major = str(_item(g.attrs.get("format_version", ""))), EXTRAS_VERSION.split(".")[0]
    if version.split(".")[0] != major:
        r.fail(f"{g.name} has format_version={version!r}; this gwmap reads {major}.x", "upgrade gwmap, or "
               + _IMPORT_HINT)
    rows = {name: g[name][()] for name, (tail, _, _) in _EXTRA_ROWS.items()
            if isinstance(g.get(name), h5py.Dataset) and g[name].shape == (n, *tail)}
    meta = g.get("metadata")
    cg = _item(g.attrs.get("group_velocity"))
    ok = isinstance(cg, (int, float)) and not isinstance(cg, bool) and math.isfinite(cg) and cg > 0
    cg = float(cg) if ok else None
    return dict(group=g, rows=rows if len(rows) == len(_EXTRA_ROWS) else None, group_velocity=cg,
                metadata={} if not isinstance(meta, h5py.Group) else {k: _item(v) for k, v in meta.attrs.items()},
                **{k: g[k][()] for k in ("excitation", "references") if isinstance(g.get(k), h5py.Dataset)})


def _metadata(r: _Reader, seq: h5py.Group, ch: dict) -> dict:
    meta = {"mfmc_sequence": seq.name, "mfmc_probe": ch["probe"].name,
            "mfmc_receiver_offset_minus_m": float(-ch["offsets"][0]),
            "mfmc_receiver_offset_plus_m": float(ch["offsets"][1])}
    for obj in (r.f, seq):
        if isinstance(_item(obj.attrs.get("VERSION")), str):
            meta["mfmc_version"] = _item(obj.attrs["VERSION"])
    if "CENTRE_FREQUENCY" in ch["probe"].attrs:
        meta["mfmc_centre_frequency_hz"] = r.number(ch["probe"], "CENTRE_FREQUENCY")
    v = np.asarray(seq.attrs.get("SPECIMEN_VELOCITY", [])).ravel()
    if v.dtype.kind in "fiu" and v.size == 2:
        meta.update({f"mfmc_specimen_{key}_velocity_m_s": float(x)
                     for key, x in zip(("shear", "longitudinal"), v) if math.isfinite(x)})
    for obj in (seq, ch["probe"]):
        for attr in _OPTIONAL_META:
            if isinstance(_item(obj.attrs.get(attr)), (str, int, float)):
                meta[f"mfmc_{attr.lower()}"] = _item(obj.attrs[attr])
    return meta


def _parse(r: _Reader, sequence) -> dict:
    """Everything gwmap reads from one sequence (see :func:`read_mfmc`)."""
    seq = _pick_sequence(r, sequence)
    data = r.dataset(seq, "MFMC_DATA")
    if data.ndim != 3 or data.shape[1] != 2 or data.shape[2] < 1 or data.dtype.kind not in "fiu":
        r.fail(f"{seq.name}/MFMC_DATA has shape {data.shape} and dtype {data.dtype}, expected real numbers "
               "(N_F, 2, N_T) (frames, A-scans, samples; MFMC [N_T, N_A, N_F])",
               "gwmap reads 2 A-scans per frame: the EMAT's shot received at -s and at +s")
    if "MFMC_DATA_IM" in seq:
        r.fail(f"{seq.name} holds complex A-scans (MFMC_DATA_IM)", "store the real RF A-scans only")
    dt, t0 = r.number(seq, "TIME_STEP"), r.number(seq, "START_TIME")
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(t0)):
        r.fail(f"{seq.name} has TIME_STEP={dt!r}, START_TIME={t0!r}",
               "give a positive sample interval and a finite time of the first sample, in seconds")
    extras = _extras(r, seq, data.shape[0])
    ch = _channels(r, seq, trust_order=extras is not None)
    centre, angle = _placements(r, seq, ch, data.shape[0])
    if extras is not None and extras["rows"] is not None:
        # gwmap's exact angles where they still agree with PROBE_X_DIRECTION (1e-9 rad)
        stored = extras["rows"]["probe_angle"]
        with np.errstate(invalid="ignore"):
            angle = np.where(np.abs(np.angle(np.exp(1j * (stored - angle)))) <= 1e-9, stored, angle)
    return dict(seq=seq, data=data, ch=ch, centre=centre, angle=angle, dt=dt, t0=t0, extras=extras,
                meta=_metadata(r, seq, ch))


def _reference_directions(extras: dict, angles: np.ndarray) -> np.ndarray | None:
    """Each reference's wave axis relative to the robot heading [rad], from the first frame that uses it."""
    rows = extras["rows"]
    if rows is None or "references" not in extras:
        return None
    out = np.full(len(extras["references"]), np.nan)
    for j in range(len(out)):
        k = np.flatnonzero(rows["reference_index"] == j)
        if k.size:
            out[j] = float(np.angle(np.exp(1j * (angles[k[0]] - rows["pose"][k[0], 2]))))
    return out if np.isfinite(out).all() else None


def read_mfmc(path, sequence=None) -> RawFrames:
    """Read one sequence of an MFMC file as frames of A-scan pairs with their EMAT placement.

    Parameters
    ----------
    path : str or Path
        MFMC file (HDF5).
    sequence : str, optional
        Name or path of the sequence group; needed when the file holds several.

    Returns
    -------
    RawFrames
        ``ascans`` (n, 2, m) float64 (channel 0 the receiver at -s, 1 at +s, whatever
        the laws' order), ``dt``, ``t0`` [s], ``probe_position`` (n, 2) [m] (the EMAT
        centre) and ``probe_angle`` (n,) [rad] (the probe's x axis) per frame;
        ``time`` None; ``direction`` (relative to the robot heading), ``excitation``,
        ``references``, ``reference_direction``, ``pose``, ``frame_index``, ``group_velocity``
        and ``gwmap_metadata`` only from gwmap's extras. Non-finite values are kept.

    Raises
    ------
    ImportDataError
        Missing, not HDF5 or not MFMC; several sequences and none chosen; shapes or
        focal laws that do not describe one transmitter and two receivers.
    """
    r = _Reader(path)
    with r.f, _h5_errors(r.path, "reading the MFMC sequence"):
        p = _parse(r, sequence)
        ascans = np.asarray(p["data"][()], np.float64)[:, p["ch"]["order"], :]
    x = p["extras"] or {}
    meta = {k: v for k, v in {**x.get("metadata", {}), **p["meta"]}.items() if isinstance(v, (str, int, float))}
    as64 = {k: np.asarray(x[k], np.float64) if k in x else None for k in ("excitation", "references")}
    rows = x.get("rows") or {}
    own = {k: v for k, v in x["metadata"].items() if isinstance(v, (str, int, float))} if x else None
    return RawFrames(ascans=ascans, dt=p["dt"], t0=p["t0"], **as64, probe_position=p["centre"],
                     direction=_frame_directions(x, p["angle"]),
                     reference_direction=None if not x else _reference_directions(x, p["angle"]),
                     probe_angle=p["angle"], source=f"mfmc:{r.path.name}", metadata=meta,
                     pose=np.asarray(rows["pose"], np.float64) if rows else None,
                     frame_index=np.asarray(rows["frame_index"], np.int64) if rows else None,
                     group_velocity=x.get("group_velocity"), gwmap_metadata=own)  # fmt: skip


def _frame_directions(extras: dict, angles: np.ndarray) -> np.ndarray | None:
    """Each frame's wave axis relative to the robot heading [rad] when gwmap's extras hold
    the robot pose (so the import restores the heading and each frame's reference), else None."""
    rows = extras.get("rows") if extras else None
    if rows is None or "pose" not in rows:
        return None
    return np.angle(np.exp(1j * (angles - np.asarray(rows["pose"], np.float64)[:, 2])))


def read_mfmc_scans(path) -> ScanSet:
    """Read an MFMC file that gwmap wrote (:func:`write_mfmc`) back as the exact scan set.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ScanSet
        Samples bit-identical, poses, angles and header as written.

    Raises
    ------
    ImportDataError
        Not MFMC, or without gwmap's extras (a foreign file: import it with ``gwmap
        import FILE --probe PROBE.yaml``), or extras that no longer fit the sequence.
    """
    r = _Reader(path)
    with r.f, _h5_errors(r.path, "reading the gwmap scans"):
        p = _parse(r, None)
        x, seq = p["extras"], p["seq"].name
        if x is None:
            r.fail(f"{seq} has no gwmap extras ({seq}/{EXTRAS_GROUP}): gwmap did not write it", _IMPORT_HINT)
        if x["rows"] is None or not {"excitation", "references"} <= x.keys():
            r.fail(f"{seq}/{EXTRAS_GROUP} lacks datasets or rows for the {p['data'].shape[0]} frames of "
                   "MFMC_DATA: the file was changed by another tool", _IMPORT_HINT)
        samples = p["data"][()][:, p["ch"]["order"], :]
        g = x["group"]
        yaml = _item(g.attrs["scenario_yaml"]) if "scenario_yaml" in g.attrs else None
        header = dict(receiver_offset=r.number(g, "receiver_offset"), frequency=r.number(g, "frequency"),
                      group_velocity=r.number(g, "group_velocity"))
    rows = x["rows"]
    try:
        header = ScanHeader(samples.shape[2], p["dt"], p["t0"], x["excitation"], references=x["references"],
                            scenario_yaml=yaml, metadata=x["metadata"], **header)
        return ScanSet(header, samples, rows["pose"], p["centre"], p["angle"], rows["reference_index"],
                       rows["frame_index"])
    except ScanFileError as exc:
        raise ImportDataError(f"{r.path}: {exc}; {_IMPORT_HINT}") from None


# -- writing ---------------------------------------------------------------------------------


def _ascii(obj, name: str, text: str) -> None:
    # the specification asks for ASCII strings; anything else is replaced, not refused
    obj.attrs.create(name, text.encode("ascii", "replace").decode("ascii"), dtype=_ASCII)


def _positive(meta: dict, key: str) -> float | None:
    v = meta.get(key)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
    return float(v) if ok else None


def _element_vectors(meta: dict) -> tuple[np.ndarray, np.ndarray]:
    """ELEMENT_MAJOR and ELEMENT_MINOR (3, 3) [m] of the EMAT and the two receivers, in the PCS.

    The EMAT's rows span N p / 2 along the wave axis (PCS x) and ``aperture`` across
    it (PCS y); the receivers are line coils ``aperture`` long across the axis with no
    width. Major cross minor points along +z (into the plate), as the specification
    asks of the emission direction. A size that ``meta`` does not record is zero.
    """
    rows, period, width = (_positive(meta, k) for k in ("magnet_rows", "period_m", "aperture_m"))
    length = rows * period / 2 if rows and period else 0.0
    width = width or 0.0
    if length >= width:
        emat_major, emat_minor = (length / 2, 0.0, 0.0), (0.0, width / 2, 0.0)
    else:
        emat_major, emat_minor = (0.0, width / 2, 0.0), (-length / 2, 0.0, 0.0)
    rx_major, rx_minor = (0.0, width / 2, 0.0), (0.0, 0.0, 0.0)
    return (np.array([emat_major, rx_major, rx_major], np.float64),
            np.array([emat_minor, rx_minor, rx_minor], np.float64))


def _specimen_velocity(header: ScanHeader) -> np.ndarray:
    """[shear, longitudinal] velocity [m/s] from the metadata or the scenario; NaN where unknown."""
    cs = _positive(header.metadata, "shear_velocity_m_s")
    cl = _positive(header.metadata, "longitudinal_velocity_m_s")
    if header.scenario_yaml is not None and (cs is None or cl is None):
        from ..scenario import parse_scenario

        try:
            material = parse_scenario(header.scenario_yaml).material
            cs, cl = cs or material.shear_velocity, cl or material.longitudinal_velocity
        except GwmapError:  # a scenario this gwmap cannot read: the velocities stay unknown
            pass
    return np.array([math.nan if v is None else v for v in (cs, cl)], np.float64)


def _expandable(group, name: str, data: np.ndarray, dtype, chunk_rows: int = 1024) -> h5py.Dataset:
    """A dataset that can grow along its first axis (the frames), as MFMC's N_F and N_B dimensions do."""
    data = np.asarray(data, dtype)
    chunks = (max(1, min(len(data), chunk_rows)), *data.shape[1:])
    return group.create_dataset(name, data=data, maxshape=(None, *data.shape[1:]), chunks=chunks)


def _write_probe(f: h5py.File, header: ScanHeader) -> h5py.Group:
    probe = f.create_group("PROBE<1>")
    _ascii(probe, "TYPE", "PROBE")
    s = header.receiver_offset
    major, minor = _element_vectors(header.metadata)
    probe.create_dataset("ELEMENT_POSITION", data=np.array([[0.0, 0.0, 0.0], [-s, 0.0, 0.0], [s, 0.0, 0.0]]))
    probe.create_dataset("ELEMENT_MAJOR", data=major)
    probe.create_dataset("ELEMENT_MINOR", data=minor)
    probe.create_dataset("ELEMENT_SHAPE", data=np.ones(3, np.int32))  # 1 = rectangular
    probe.attrs["CENTRE_FREQUENCY"] = np.array([header.frequency], np.float64)
    _ascii(probe, "PROBE_TAG", "gwmap PPM EMAT: element 1 transmits, 2 receives at -s, 3 at +s")
    return probe


def _write_laws(seq: h5py.Group, probe: h5py.Group) -> list:
    refs = []
    for element in (1, 2, 3):  # the EMAT, the receiver at -s, the receiver at +s
        law = seq.create_group(f"LAW<{element}>")
        _ascii(law, "TYPE", "LAW")
        law.create_dataset("PROBE", data=np.array([probe.ref], dtype=h5py.ref_dtype))
        law.create_dataset("ELEMENT", data=np.array([element], np.int32))
        refs.append(law.ref)
    return refs


def _write_sequence(f: h5py.File, scans: ScanSet, probe: h5py.Group) -> h5py.Group:
    h, n = scans.header, scans.n_frames
    seq = f.create_group("SEQUENCE<1>")
    _ascii(seq, "TYPE", "SEQUENCE")
    _ascii(seq, "VERSION", MFMC_VERSION)
    tx, rx_minus, rx_plus = _write_laws(seq, probe)
    seq.create_dataset("TRANSMIT_LAW", data=np.array([tx, tx], dtype=h5py.ref_dtype))
    seq.create_dataset("RECEIVE_LAW", data=np.array([rx_minus, rx_plus], dtype=h5py.ref_dtype))
    seq.create_dataset("PROBE_LIST", data=np.array([probe.ref], dtype=h5py.ref_dtype))
    # about 1 MiB of frames per chunk: frame-wise reads and appends stay cheap
    _expandable(seq, "MFMC_DATA", scans.samples, np.float32, max(1, 2**20 // (8 * h.n_samples)))
    _expandable(seq, "PROBE_PLACEMENT_INDEX", np.repeat(np.arange(1, n + 1)[:, None], 2, axis=1), np.int32)
    c, s = np.cos(scans.probe_angles), np.sin(scans.probe_angles)
    zero = np.zeros(n)
    position = np.column_stack([scans.probe_positions, zero])
    for name, v in (("PROBE_POSITION", position), ("PROBE_X_DIRECTION", np.column_stack([c, s, zero])),
                    ("PROBE_Y_DIRECTION", np.column_stack([s, -c, zero]))):
        _expandable(seq, name, v.reshape(n, 1, 3), np.float64)
    seq.attrs["TIME_STEP"] = np.array([h.dt], np.float64)
    seq.attrs["START_TIME"] = np.array([h.t0], np.float64)
    seq.attrs["SPECIMEN_VELOCITY"] = _specimen_velocity(h)
    name = h.metadata.get("scenario_name")
    _ascii(seq, "TAG", f"gwmap scans{'' if name is None else f' of {name}'}")
    return seq


def _write_extras(seq: h5py.Group, scans: ScanSet) -> None:
    h = scans.header
    g = seq.create_group(EXTRAS_GROUP)
    g.attrs.update({"format": EXTRAS_FORMAT, "format_version": EXTRAS_VERSION, "units": "SI",
                    "receiver_offset": h.receiver_offset, "frequency": h.frequency,
                    "group_velocity": h.group_velocity})
    if h.scenario_yaml is not None:
        g.attrs["scenario_yaml"] = h.scenario_yaml
    for name, (_, dtype, attr) in _EXTRA_ROWS.items():
        g.create_dataset(name, data=np.asarray(getattr(scans, attr), dtype))
    g.create_dataset("excitation", data=h.excitation)
    g.create_dataset("references", data=h.references)
    g.create_group("metadata").attrs.update(h.metadata)


def write_mfmc(scans: ScanSet, path, *, overwrite: bool = False) -> None:
    """Write a scan set as an MFMC 2.0.0 file, atomically (layout: this module's docstring).

    Parameters
    ----------
    scans : ScanSet
        Samples (n, 2, m) float32, written bit for bit to ``MFMC_DATA``.
    path : str or Path
        Destination; its directory must exist.
    overwrite : bool
        Replace an existing file; without it an existing file is refused.

    Raises
    ------
    ScanFileError
        ``path`` exists (without ``overwrite``), is a directory, or cannot be written.
    """
    path = Path(path)
    if not isinstance(scans, ScanSet):
        raise ScanFileError(f"{path}: expected a ScanSet, not {type(scans).__name__}")
    if path.is_dir():
        raise ScanFileError(f"{path}: is a directory; give a file name such as {path / 'scans.mfmc'}")
    if path.exists() and not overwrite:
        raise ScanFileError(f"{path}: already exists; choose another file or overwrite it (--overwrite)")
    # written beside the target and renamed: `path` is always the old file or a complete new one
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with h5py.File(tmp, "x") as f:
            _ascii(f, "TYPE", "MFMC")
            _ascii(f, "VERSION", MFMC_VERSION)
            seq = _write_sequence(f, scans, _write_probe(f, scans.header))
            _write_extras(seq, scans)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except (OSError, ValueError, TypeError, RuntimeError) as exc:
        raise ScanFileError(f"{path}: writing the MFMC file failed ({_one_line(exc)}); check that the "
                            "folder exists, is writable and has free space") from exc
    finally:
        if tmp.exists():
            tmp.unlink()
