"""A-scans as a folder of CSV files (the plain-text twin of the NPZ / MAT fields).

Layout of the folder (file names fixed; comma-separated, ``.`` decimal point)::

    ascans_minus.csv   n rows of m values, no header: receiver at -s, one frame a row
    ascans_plus.csv    n rows of m values, no header: receiver at +s
    frames.csv         header time_s,direction_deg; n rows
    sampling.csv       header dt_s,t0_s; one row
    excitation.csv     optional: one value a line, no header (sampled at dt_s from t = 0)
    references_minus.csv, references_plus.csv   optional: r rows of m values, no header
    references.csv     with the two above: header direction_deg; r rows

Values are read as float64; a float32 sample written with 9 significant digits
(``%.9g``) and a float64 value written with 17 (``%.17g``) come back bit for bit,
which :func:`write_csvdir` does. ``nan`` and ``inf`` are read as such (the data
checks count those frames).
"""

from __future__ import annotations

import io
from pathlib import Path
import re
import warnings

import numpy as np

from ..errors import ImportDataError
from .arrays import raw_from_fields
from .raw import RawFrames

__all__ = ["read_csvdir", "write_csvdir", "read_table", "read_matrix", "CSV_FILES"]

CSV_FILES = ("ascans_minus.csv", "ascans_plus.csv", "frames.csv", "sampling.csv")
_REF_FILES = ("references_minus.csv", "references_plus.csv", "references.csv")
_MAX_BYTES = 8 << 30  # a text file larger than this is not an A-scan export


def _text(path: Path) -> str:
    """The file's text (UTF-8, an Excel byte-order mark dropped), refused in one line."""
    if not path.is_file():
        raise ImportDataError(f"{path}: no such file; the CSV folder needs {', '.join(CSV_FILES)}")
    try:
        if path.stat().st_size > _MAX_BYTES:
            raise ImportDataError(f"{path}: larger than {_MAX_BYTES >> 30} GiB; export the A-scans as NPZ or MAT")
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ImportDataError(f"{path}: not UTF-8 text (byte {exc.start}); export it as plain CSV") from None
    except OSError as exc:
        raise ImportDataError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _numbers(path: Path, body: str, first_line: int) -> np.ndarray:
    """Rows of comma-separated numbers as a 2-D float64 array (rows, columns); ``first_line`` is
    the file's line number of the body's first line, for the messages."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty body warns; handled by the callers' shape checks
            a = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64, comments="#")
    except (ValueError, TypeError) as exc:
        problem = _first_bad_line(body, first_line)
        if problem is None:  # numpy's own words, without its row count (blank and comment lines skipped,
            # sometimes from 0) and its `usecols` hint, which is no fix for an A-scan file
            problem = re.sub(r"\s*at row \d+(, column \d+)?\.?|;?\s*use `usecols`.*$", "", " ".join(str(exc).split()))
        raise ImportDataError(f"{path}: not a table of numbers ({problem}); every row needs the same number of "
                              "comma-separated numbers") from None  # fmt: skip
    return a


def _first_bad_line(body: str, first_line: int) -> str | None:
    """The first line of ``body`` with another number of values than the first data line, or
    with a value that is not a number (file line numbers, counting from ``first_line``); None
    if none is found."""
    width = None
    for i, raw in enumerate(re.split(r"\r\n|\n|\r", body)):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells, lineno = line.split(","), first_line + i
        if width is None:
            width, first = len(cells), lineno
        elif len(cells) != width:
            return f"line {lineno} has {len(cells)} values but line {first} has {width}"
        for j, cell in enumerate(cells, 1):
            try:
                float(cell.replace("_", "x"))  # numpy, unlike Python, takes no digit separators
            except ValueError:
                return f"line {lineno}, value {j}: {cell.strip()[:20]!r} is not a number"
    return None


def read_matrix(path) -> np.ndarray:
    """A headerless CSV of numbers: (rows, columns) float64."""
    path = Path(path)
    text = _text(path)
    if not text.strip():
        raise ImportDataError(f"{path}: is empty; it needs one row of values per frame")
    return _numbers(path, text, 1)


def read_table(path, names: tuple) -> dict:
    """A CSV whose first line names its columns: exactly ``names``, in any order (quotes and
    spaces around a name are dropped; lines may end in CRLF; ``#`` starts a comment).

    Returns
    -------
    dict of str -> (rows,) ndarray of float64
    """
    path = Path(path)
    text = _text(path)
    lines = text.splitlines()
    head = next((i for i, line in enumerate(lines) if line.strip()), None)
    want = ",".join(names)
    if head is None:
        raise ImportDataError(f"{path}: is empty; it needs the header line {want}")
    got = [c.strip().strip("\"'") for c in lines[head].split(",")]  # spreadsheets may quote the names
    if sorted(got) != sorted(names) or len(set(got)) != len(got):
        shown = lines[head].strip()[:80]
        raise ImportDataError(f"{path}: header {shown!r} must name the columns {want} (unit in the name, "
                              "comma-separated)")  # fmt: skip
    body = "\n".join(lines[head + 1:])
    if not body.strip():
        raise ImportDataError(f"{path}: has a header but no rows; add one row of {want}")
    a = _numbers(path, body, head + 2)
    if a.shape[1] != len(names):
        raise ImportDataError(f"{path}: rows have {a.shape[1]} values, the header names {len(names)} ({want})")
    return {name: a[:, got.index(name)].copy() for name in names}


def _pair(folder: Path, minus: str, plus: str) -> np.ndarray:
    a, b = read_matrix(folder / minus), read_matrix(folder / plus)
    if a.shape != b.shape:
        raise ImportDataError(f"{folder}: {minus} has {a.shape[0]} rows of {a.shape[1]} values but {plus} has "
                              f"{b.shape[0]} of {b.shape[1]}; both receivers need the same frames and samples")  # fmt: skip
    return np.stack([a, b], axis=1)


def read_csvdir(path) -> RawFrames:
    """Read a CSV folder (layout in the module docstring) into :class:`RawFrames`.

    Raises
    ------
    ImportDataError
        A file is missing, unreadable, has the wrong header or the wrong number of rows or values.
    """
    folder = Path(path)
    ascans = _pair(folder, "ascans_minus.csv", "ascans_plus.csv")
    frames = read_table(folder / "frames.csv", ("time_s", "direction_deg"))
    sampling = read_table(folder / "sampling.csv", ("dt_s", "t0_s"))
    n = len(ascans)
    if len(frames["time_s"]) != n:
        raise ImportDataError(f"{folder / 'frames.csv'}: {len(frames['time_s'])} rows but the A-scan files have {n} "
                              "frames; give one row of time_s,direction_deg per frame")  # fmt: skip
    if len(sampling["dt_s"]) != 1:
        raise ImportDataError(f"{folder / 'sampling.csv'}: {len(sampling['dt_s'])} rows; give exactly one row dt_s,t0_s")
    fields = {"ascans": ascans, "time_s": frames["time_s"], "direction_deg": frames["direction_deg"],
              "dt_s": sampling["dt_s"], "t0_s": sampling["t0_s"]}  # fmt: skip
    if (folder / "excitation.csv").exists():
        exc = read_matrix(folder / "excitation.csv")
        if exc.shape[1] != 1:
            raise ImportDataError(f"{folder / 'excitation.csv'}: {exc.shape[1]} values a line; give one value a line")
        fields["excitation"] = exc[:, 0]
    present = [name for name in _REF_FILES if (folder / name).exists()]
    if present and len(present) != len(_REF_FILES):
        missing = [name for name in _REF_FILES if name not in present]
        raise ImportDataError(f"{folder}: has {', '.join(present)} but not {', '.join(missing)}; references need "
                              "all three files (or none)")  # fmt: skip
    if present:
        fields["references"] = _pair(folder, "references_minus.csv", "references_plus.csv")
        fields["reference_direction_deg"] = read_table(folder / "references.csv", ("direction_deg",))["direction_deg"]
    return raw_from_fields(fields, f"{folder}: ", source=f"csv:{folder.name}", transposed_ok=False)


def _fmt(a: np.ndarray) -> str:
    # the digits that bring every value back bit for bit: 9 for float32, 17 for float64
    return "%.9g" if np.asarray(a).dtype == np.float32 else "%.17g"


def _save(path: Path, rows, fmt: str, header: str | None = None) -> None:
    rows = np.asarray(rows)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        if header:
            fh.write(header + "\n")
        np.savetxt(fh, rows.reshape(len(rows), -1), fmt=fmt, delimiter=",")


def write_csvdir(path, ascans, time_s, direction_deg, dt_s, t0_s, excitation=None, references=None,
                 reference_direction_deg=None) -> Path:  # fmt: skip
    """Write A-scans as a CSV folder that :func:`read_csvdir` reads back bit for bit.

    Parameters
    ----------
    path : str or Path  the folder (created; existing files of the layout are replaced)
    ascans : (n, 2, m) ndarray of float32 or float64  A-scan pairs [minus, plus]
    time_s : (n,) ndarray of float  frame times [s]
    direction_deg : (n,) ndarray of float  wave axis relative to the robot heading [deg]
    dt_s, t0_s : float  sample interval and time of sample 0 [s]
    excitation : (k,) ndarray of float or None  drive signal sampled at dt_s from t = 0
    references : (r, 2, m) ndarray of float or None  direct-wave reference pairs
    reference_direction_deg : (r,) ndarray of float or None  their directions [deg]

    Returns
    -------
    Path  the folder
    """
    folder = Path(path)
    folder.mkdir(parents=True, exist_ok=True)
    ascans = np.asarray(ascans)
    _save(folder / "ascans_minus.csv", ascans[:, 0], _fmt(ascans))
    _save(folder / "ascans_plus.csv", ascans[:, 1], _fmt(ascans))
    _save(folder / "frames.csv", np.column_stack([time_s, direction_deg]), "%.17g", "time_s,direction_deg")
    _save(folder / "sampling.csv", np.array([[dt_s, t0_s]], dtype=np.float64), "%.17g", "dt_s,t0_s")
    if excitation is not None:
        _save(folder / "excitation.csv", np.asarray(excitation)[:, None], _fmt(excitation))
    if references is not None:
        references = np.asarray(references)
        _save(folder / "references_minus.csv", references[:, 0], _fmt(references))
        _save(folder / "references_plus.csv", references[:, 1], _fmt(references))
        _save(folder / "references.csv", np.asarray(reference_direction_deg, dtype=np.float64)[:, None], "%.17g",
              "direction_deg")  # fmt: skip
    return folder
