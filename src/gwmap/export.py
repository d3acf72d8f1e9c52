"""Map files for other tools (DESIGN.md section 5).

- :func:`write_nav2` / :func:`read_nav2`: the ROS map_server / nav2 pair
  ``map.yaml`` + ``map.pgm`` (trinary: 0 occupied, 254 free, 205 unknown).
- :func:`write_npz` / :func:`read_npz`: the full map (log-odds and probabilities).

Everything is SI: origins and resolutions in metres.
"""

import io
import math
from pathlib import Path
import zipfile
import zlib

import numpy as np
import yaml

from .errors import GwmapError
from .io import atomic_write_bytes, atomic_write_text
from .geometry import GridSpec
from .mapping.grid import FREE_P, OccupancyMap

__all__ = [
    "write_nav2",
    "read_nav2",
    "write_npz",
    "read_npz",
    "PGM_OCCUPIED",
    "PGM_FREE",
    "PGM_UNKNOWN",
    "NAV2_YAML_OCCUPIED_THRESH",
    "NAV2_YAML_FREE_THRESH",
]

# Pixel values of a trinary map, as nav2's and ROS 1's map_saver write them.
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 205

# Thresholds written into the YAML of a trinary map. They are not the thresholds
# used to classify the probabilities: map_server re-derives p = (255 - pixel) / 255
# from the three fixed pixel values, and with the nav2 default free_thresh 0.25 the
# unknown grey 205 (p = 0.196) would load as *free*, so a planner would drive into
# unmapped space. ROS 1's map_saver, and nav2's since ros-navigation/navigation2#5278,
# write these fixed values, which put 0 / 205 / 254 in the right classes.
NAV2_YAML_OCCUPIED_THRESH = 0.65
NAV2_YAML_FREE_THRESH = 0.196

# map_server's OccupancyGrid cell values.
_GRID_OCCUPIED, _GRID_FREE, _GRID_UNKNOWN = 100, 0, -1

_NPZ_KEYS = ("probability", "log_odds", "origin", "resolution", "shape")


def _check_thresholds(occupied_thresh, free_thresh):
    for name, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        is_number = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
        if not (is_number and math.isfinite(value)):
            raise GwmapError(f"{name}={value!r} must be a finite number in [0, 1]")
        if not 0.0 <= value <= 1.0:
            raise GwmapError(f"{name}={value!r} must lie in [0, 1]")
    if not free_thresh < occupied_thresh:
        raise GwmapError(
            f"free_thresh={free_thresh!r} must be smaller than occupied_thresh={occupied_thresh!r}"
        )


def _yaml_float(value):
    """A float as YAML text that both yaml-cpp and PyYAML read back exactly."""
    text = repr(float(value))
    # PyYAML (YAML 1.1) reads '1e-05' as a string: its float pattern needs a dot.
    mantissa, sep, exponent = text.partition("e")
    if sep and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def write_nav2(occupancy, directory, stem="map", occupied_thresh=0.65, free_thresh=FREE_P):
    """Write a map as a ROS map_server / nav2 trinary map pair ``stem.yaml`` + ``stem.pgm``.

    Cells with ``p > occupied_thresh`` become occupied (pixel 0), cells with
    ``p < free_thresh`` free (254), the rest unknown (205), NaN included. The image is
    a binary PGM (P5, maxval 255), rows top-down, so the grid ``[iy, ix]`` (y up) is
    flipped vertically. The YAML's ``origin`` is the pose of the lower-left pixel,
    ``[x0, y0, 0.0]`` [m]. Its ``occupied_thresh`` / ``free_thresh`` are the fixed
    :data:`NAV2_YAML_OCCUPIED_THRESH` / :data:`NAV2_YAML_FREE_THRESH`, which make
    map_server load the three pixel values back into the right classes (nav2's default
    0.25 would load unknown as free); the thresholds used here are recorded in a YAML
    comment. Both files are written atomically, the image first, so an existing YAML
    never points at a missing image.

    Parameters
    ----------
    occupancy : OccupancyMap
        Map on an (ny, nx) grid.
    directory : str or os.PathLike
        Output folder, created if missing.
    stem : str
        File name without extension.
    occupied_thresh, free_thresh : float
        Classification thresholds on the probability, ``0 <= free < occupied <= 1``.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        Paths of the YAML and of the PGM.
    """
    if not isinstance(occupancy, OccupancyMap):
        raise GwmapError(f"write_nav2 needs an OccupancyMap, got {type(occupancy).__name__}")
    _check_thresholds(occupied_thresh, free_thresh)
    if not isinstance(stem, str) or not stem or stem != Path(stem).name or stem in (".", ".."):
        raise GwmapError(f"stem={stem!r} must be a plain file name without folders")
    grid = occupancy.grid
    if not all(math.isfinite(v) for v in grid.origin):
        raise GwmapError(f"grid origin={grid.origin!r} must be finite to be written to a nav2 map")

    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GwmapError(f"cannot create map folder {directory}: {exc.strerror or exc}") from exc

    p = occupancy.probability
    pixels = np.full(p.shape, PGM_UNKNOWN, dtype=np.uint8)
    pixels[p < free_thresh] = PGM_FREE
    pixels[p > occupied_thresh] = PGM_OCCUPIED
    ny, nx = grid.shape
    header = f"P5\n{nx} {ny}\n255\n".encode("ascii")
    # Image row 0 is the top of the map: the grid's last row (largest y).
    pgm = header + np.ascontiguousarray(pixels[::-1]).tobytes()

    pgm_path = directory / f"{stem}.pgm"
    yaml_path = directory / f"{stem}.yaml"
    text = (
        f"# gwmap occupancy map: p > {_yaml_float(occupied_thresh)} occupied (pixel 0), "
        f"p < {_yaml_float(free_thresh)} free (254), otherwise unknown (205)\n"
        f"image: {pgm_path.name}\n"
        "mode: trinary\n"
        f"resolution: {_yaml_float(grid.resolution)}\n"
        f"origin: [{_yaml_float(grid.origin[0])}, {_yaml_float(grid.origin[1])}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {_yaml_float(NAV2_YAML_OCCUPIED_THRESH)}\n"
        f"free_thresh: {_yaml_float(NAV2_YAML_FREE_THRESH)}\n"
    )
    atomic_write_bytes(pgm_path, pgm)
    atomic_write_text(yaml_path, text)
    return yaml_path, pgm_path


def _pgm_tokens(data, count):
    """The first ``count`` whitespace-separated header tokens of a PGM, and the offset
    just after the single whitespace byte that ends the last one."""
    tokens, i, n = [], 0, len(data)
    whitespace = b" \t\r\n\v\f"
    while len(tokens) < count:
        while i < n and (data[i] in whitespace or data[i] == ord("#")):
            if data[i] == ord("#"):  # a comment runs to the end of its line
                while i < n and data[i] not in b"\r\n":
                    i += 1
            else:
                i += 1
        start = i
        while i < n and data[i] not in whitespace and data[i] != ord("#"):
            i += 1
        if start == i:
            raise ValueError("header is truncated")
        tokens.append(data[start:i].decode("ascii", errors="replace"))
    if i >= n or data[i] not in whitespace:
        raise ValueError("header does not end in a whitespace byte")
    return tokens, i + 1


def _read_pgm(path):
    """Gray levels of a PGM (P5 or P2) as an (height, width) float array in [0, 1], rows top-down."""
    data = Path(path).read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise ValueError("not a PGM image (magic P5 or P2); only PGM map images are supported")
    (_, width, height, maxval), offset = _pgm_tokens(data, 4)
    width, height, maxval = int(width), int(height), int(maxval)
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise ValueError(f"bad size {width}x{height} or maxval {maxval}")
    n = width * height
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")  # 16-bit PGM is big-endian
        raw = data[offset:offset + n * dtype.itemsize]
        if len(raw) < n * dtype.itemsize:
            raise ValueError(f"pixel data truncated: {len(raw)} of {n * dtype.itemsize} bytes")
        levels = np.frombuffer(raw, dtype=dtype)
    else:
        levels = np.array(data[offset:].split()[:n], dtype=np.int64)
        if levels.size < n:
            raise ValueError(f"pixel data truncated: {levels.size} of {n} values")
    if np.any(levels > maxval):
        raise ValueError(f"pixel values exceed maxval {maxval}")
    return levels.reshape(height, width).astype(float) / maxval


def _yaml_number(doc, key, yaml_path):
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GwmapError(f"{yaml_path}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def read_nav2(yaml_path):
    """Load a ROS map_server / nav2 map pair as map_server does.

    Follows ``loadMapYaml`` / ``loadMapFromFile`` of nav2_map_server's map_io.cpp,
    written from its rules rather than from :func:`write_nav2`, so a round trip tests
    the format: ``image`` relative to the YAML's folder unless absolute;
    ``shade = pixel / maxval``; ``occ = shade`` if ``negate`` else ``1 - shade``; in
    trinary mode (the default) ``occ > occupied_thresh`` -> 100,
    ``occ < free_thresh`` -> 0, otherwise -1; scale mode maps the values between
    the thresholds linearly to 0..100 (a PGM has no alpha channel); raw mode keeps
    ``round(shade * 255)`` where it is 0..100, else -1. The image's top row is the
    map's last row.

    Parameters
    ----------
    yaml_path : str or os.PathLike
        The map's YAML file.

    Returns
    -------
    values : (ny, nx) ndarray of int8
        OccupancyGrid values (100 occupied, 0 free, -1 unknown) indexed ``[iy, ix]``,
        y up, as in gwmap.
    grid : GridSpec
        ``origin`` from the YAML's first two origin entries [m], ``resolution`` [m].

    Raises
    ------
    GwmapError
        For a missing or malformed YAML or image, or a rotated origin (gwmap grids are
        axis-aligned); one line naming the file and the problem.
    """
    yaml_path = Path(yaml_path)
    doc = _load_map_yaml(yaml_path)
    image, resolution, origin, negate, mode, occupied_thresh, free_thresh = _nav2_fields(doc, yaml_path)
    shade = _load_map_image(yaml_path, image)
    values = _grid_values(shade, negate, mode, occupied_thresh, free_thresh)
    grid = GridSpec((float(origin[0]), float(origin[1])), resolution, values.shape)
    return values, grid


def _load_map_yaml(yaml_path):
    """The parsed map YAML: a dict holding every key map_server requires."""
    try:
        doc = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GwmapError(f"cannot read map YAML {yaml_path}: {exc.strerror or exc}") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        reason = " ".join(str(exc).split())
        raise GwmapError(f"map YAML {yaml_path} is not valid YAML: {reason}") from exc
    if not isinstance(doc, dict):
        raise GwmapError(f"map YAML {yaml_path} must be a mapping with keys image, resolution, origin, ...")
    # map_server requires all of these (negate included); mode defaults to trinary.
    missing = [k for k in ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
               if k not in doc]
    if missing:
        raise GwmapError(f"map YAML {yaml_path} lacks {', '.join(missing)}")
    return doc


def _nav2_fields(doc, yaml_path):
    """The checked entries of a map YAML.

    Returns
    -------
    image : str
        Image file name as written (relative to the YAML's folder unless absolute).
    resolution : float
        Cell size [m], > 0.
    origin : list of 3 numbers
        ``[x, y, yaw]`` [m, m, rad], yaw 0.
    negate : int or bool
        0 or 1.
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"``.
    occupied_thresh, free_thresh : float
        Finite thresholds on the occupancy ``occ`` (``1 - shade``, or ``shade`` if negated).
    """
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise GwmapError(f"{yaml_path}: 'image' must be a non-empty file name, got {image!r}")
    resolution = _yaml_number(doc, "resolution", yaml_path)
    if resolution <= 0.0:
        raise GwmapError(f"{yaml_path}: 'resolution' must be a positive cell size in metres, got {resolution!r}")
    occupied_thresh = _yaml_number(doc, "occupied_thresh", yaml_path)
    free_thresh = _yaml_number(doc, "free_thresh", yaml_path)
    origin = doc["origin"]
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise GwmapError(f"{yaml_path}: 'origin' must be [x, y, yaw] (3 numbers), got {origin!r}")
    if origin[2] != 0:
        raise GwmapError(f"{yaml_path}: origin yaw={origin[2]!r} rad is not supported; gwmap grids are axis-aligned")
    negate = doc["negate"]
    if negate not in (0, 1) or not isinstance(negate, (int, bool)):
        raise GwmapError(f"{yaml_path}: 'negate' must be 0 or 1, got {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise GwmapError(f"{yaml_path}: 'mode' must be trinary, scale or raw, got {mode!r}")
    return image, resolution, origin, negate, mode, occupied_thresh, free_thresh


def _load_map_image(yaml_path, image):
    """Shades ``pixel / maxval`` of the map image: (height, width) float64 in [0, 1], rows top-down."""
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    try:
        return _read_pgm(image_path)
    except OSError as exc:
        raise GwmapError(f"cannot read map image {image_path}: {exc.strerror or exc}") from exc
    except ValueError as exc:
        raise GwmapError(f"map image {image_path} is malformed: {exc}") from exc


def _grid_values(shade, negate, mode, occupied_thresh, free_thresh):
    """OccupancyGrid values of image shades, as map_server's loadMapFromFile computes them.

    Parameters
    ----------
    shade : (ny, nx) ndarray of float
        ``pixel / maxval`` in [0, 1], image rows top-down.
    negate : int or bool
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"``.
    occupied_thresh, free_thresh : float

    Returns
    -------
    (ny, nx) ndarray of int8
        100 occupied, 0 free, -1 unknown (scale mode: 0..100 between), rows
        flipped so that ``[iy, ix]`` has y up.
    """
    occ = shade if negate else 1.0 - shade
    if mode == "raw":
        level = np.floor(shade * 255.0 + 0.5)  # std::round: halves away from zero
        values = np.where((level >= _GRID_FREE) & (level <= _GRID_OCCUPIED), level, _GRID_UNKNOWN)
    else:
        if mode == "trinary":
            values = np.full(occ.shape, _GRID_UNKNOWN, dtype=float)
        else:  # scale; std::rint rounds halves to even, as np.rint does
            values = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        values[occ < free_thresh] = _GRID_FREE
        values[occupied_thresh < occ] = _GRID_OCCUPIED
    return values.astype(np.int8)[::-1].copy()


# ------------------------------------------------------------------------------- npz


def write_npz(occupancy, path, **extra):
    """Write the full map to an ``.npz`` file, atomically.

    Arrays: ``probability`` (ny, nx) float64, ``log_odds`` (ny, nx) float64,
    ``origin`` (2,) float64 [m], ``resolution`` () float64 [m], ``shape`` (2,) int64,
    plus every ``extra`` array under its keyword. Compressed; readable with
    ``np.load(path)`` without pickles.

    Parameters
    ----------
    occupancy : OccupancyMap
    path : str or os.PathLike
        Destination file, written as given (no ``.npz`` appended).
    **extra : array_like
        More arrays to store (e.g. ``poses``); numeric, boolean or string, not objects.

    Returns
    -------
    pathlib.Path
    """
    if not isinstance(occupancy, OccupancyMap):
        raise GwmapError(f"write_npz needs an OccupancyMap, got {type(occupancy).__name__}")
    clash = sorted(set(extra) & set(_NPZ_KEYS))
    if clash:
        raise GwmapError(f"write_npz: extra array names {clash} are reserved for the map itself")
    arrays = {}
    for name, value in extra.items():
        arr = np.asarray(value)
        if arr.dtype == object:
            raise GwmapError(f"write_npz: extra array '{name}' has dtype object; give a numeric array")
        arrays[name] = arr
    grid = occupancy.grid
    arrays.update(
        probability=np.asarray(occupancy.probability, dtype=np.float64),
        log_odds=np.asarray(occupancy.log_odds, dtype=np.float64),
        origin=np.asarray(grid.origin, dtype=np.float64),
        resolution=np.float64(grid.resolution),
        shape=np.asarray(grid.shape, dtype=np.int64),
    )
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return atomic_write_bytes(path, buffer.getvalue())


def read_npz(path):
    """Read a map written by :func:`write_npz`.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    OccupancyMap
        Rebuilt from ``log_odds`` (the probabilities are derived from it), ``origin``,
        ``resolution`` and ``shape``; extra arrays are left in the file.
    """
    path = Path(path)
    # The file is opened here, not by np.load, which leaks its handle when the zip
    # directory is damaged.
    try:
        with open(path, "rb") as fh:
            try:
                npz = np.load(fh, allow_pickle=False)
            except (ValueError, EOFError, zipfile.BadZipFile) as exc:
                raise GwmapError(f"map file {path} is not a readable .npz: {exc}") from exc
            if not isinstance(npz, np.lib.npyio.NpzFile):
                raise GwmapError(f"map file {path} holds a single array, not a map written by write_npz")
            with npz:
                missing = [k for k in ("log_odds", "origin", "resolution", "shape") if k not in npz.files]
                if missing:
                    raise GwmapError(f"map file {path} lacks {', '.join(missing)}; was it written by write_npz?")
                try:
                    log_odds = np.array(npz["log_odds"], dtype=np.float64)
                    origin, resolution, shape = npz["origin"], npz["resolution"], npz["shape"]
                except (ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
                    raise GwmapError(f"map file {path} is damaged: {exc}") from exc
    except OSError as exc:
        raise GwmapError(f"cannot read map file {path}: {exc.strerror or exc}") from exc
    if origin.shape != (2,) or resolution.shape != () or shape.shape != (2,):
        raise GwmapError(f"map file {path} has malformed origin/resolution/shape arrays")
    grid = GridSpec((float(origin[0]), float(origin[1])), float(resolution), tuple(int(v) for v in shape))
    return OccupancyMap(log_odds, grid)
