"""Tests of gwmap.export: nav2 map pair and NPZ."""


import numpy as np
import pytest
import yaml

from gwmap import io
from gwmap.errors import GwmapError
from gwmap.export import (
    read_npz,
    read_nav2,
    write_npz,
    write_nav2,
)
from gwmap.mapping.grid import GridSpec, OccupancyMap, logit


def _pattern_map():
    """Non-square (ny=5, nx=7) map with an asymmetric pattern of the three classes.

    Row iy = 0 (bottom, y smallest) is all occupied except its last cell; the top row
    is all free; an L of unknown cells marks one corner, so a missing vertical or
    horizontal flip, or a transpose, changes the classification.
    """
    p = np.full((5, 7), 0.1)  # free
    p[0, :6] = 0.9  # occupied along the bottom, not the right-most cell
    p[1:4, 0] = 0.5  # unknown column on the left
    p[3, 1:3] = 0.5  # unknown arm of the L
    p[2, 5] = 0.99  # lone occupied cell, off-centre
    p[4, :] = 0.01
    grid = GridSpec((-0.123456789, 0.0421), 0.0025, (5, 7))
    return OccupancyMap(logit(p), grid), p


def _expected_classes(p, occupied=0.65, free=0.25):
    return np.where(p > occupied, 100, np.where(p < free, 0, -1)).astype(np.int8)


# ----------------------------------------------------------------------------- nav2


def test_nav2_round_trip_recovers_classes_and_grid(tmp_path):
    occ, p = _pattern_map()
    yaml_path, pgm_path = write_nav2(occ, tmp_path)
    assert yaml_path == tmp_path / "map.yaml" and pgm_path == tmp_path / "map.pgm"
    values, grid = read_nav2(yaml_path)
    assert values.dtype == np.int8
    np.testing.assert_array_equal(values, _expected_classes(p))
    assert grid == occ.grid  # origin and resolution exactly (frozen dataclass equality)
    assert grid.origin == (-0.123456789, 0.0421) and grid.resolution == 0.0025


def test_nav2_pgm_bytes(tmp_path):
    occ, p = _pattern_map()
    _, pgm_path = write_nav2(occ, tmp_path, stem="plate")
    data = pgm_path.read_bytes()
    header = b"P5\n7 5\n255\n"
    assert data.startswith(header)
    pixels = np.frombuffer(data[len(header):], dtype=np.uint8)
    assert pixels.size == 35
    img = pixels.reshape(5, 7)
    # First image row is the top of the map (grid row 4, all free); last is the bottom row.
    np.testing.assert_array_equal(img[0], np.full(7, 254))
    np.testing.assert_array_equal(img[-1], [0, 0, 0, 0, 0, 0, 254])
    assert img[4 - 2, 5] == 0 and img[4 - 3, 1] == 205
    assert set(np.unique(img)) == {0, 205, 254}


def test_nav2_yaml_content(tmp_path):
    occ, _ = _pattern_map()
    yaml_path, _ = write_nav2(occ, tmp_path, stem="plate", occupied_thresh=0.7, free_thresh=0.2)
    doc = yaml.safe_load(yaml_path.read_text())
    assert doc["image"] == "plate.pgm"
    assert doc["mode"] == "trinary"
    assert doc["resolution"] == 0.0025
    assert doc["origin"] == [-0.123456789, 0.0421, 0.0]
    assert doc["negate"] == 0
    # The file's thresholds are the fixed ones that separate the pixel values 0/205/254
    # (205 -> p = 50/255 = 0.196078 must not fall below free_thresh).
    assert doc["occupied_thresh"] == 0.65 and doc["free_thresh"] == 0.196
    assert 1 / 255 < doc["free_thresh"] < 50 / 255 < doc["occupied_thresh"] < 1.0
    # The classification thresholds actually used are recorded as a comment.
    assert "p > 0.7 occupied" in yaml_path.read_text() and "p < 0.2 free" in yaml_path.read_text()


def test_nav2_classification_uses_given_thresholds(tmp_path):
    p = np.array([[0.05, 0.2, 0.3, 0.69, 0.71, 0.95]])
    occ = OccupancyMap(logit(p), GridSpec((0.0, 0.0), 0.01, (1, 6)))
    yaml_path, _ = write_nav2(occ, tmp_path, occupied_thresh=0.7, free_thresh=0.25)
    values, _ = read_nav2(yaml_path)
    np.testing.assert_array_equal(values, [[0, 0, -1, -1, 100, 100]])


def test_nav2_default_free_thresh_would_turn_unknown_free(tmp_path):
    # map_server's own rule, which read_nav2 follows: with free_thresh 0.25 the unknown
    # grey 205 (p = 0.196) loads as free. This is why write_nav2 writes 0.196.
    occ, p = _pattern_map()
    yaml_path, _ = write_nav2(occ, tmp_path)
    text = yaml_path.read_text().replace("free_thresh: 0.196", "free_thresh: 0.25")
    yaml_path.write_text(text)
    values, _ = read_nav2(yaml_path)
    expected = _expected_classes(p)
    expected[expected == -1] = 0
    np.testing.assert_array_equal(values, expected)


@pytest.mark.parametrize(
    "occupied, free, name",
    [
        (0.65, 0.65, "free_thresh"),  # not strictly below
        (0.3, 0.6, "free_thresh"),
        (1.2, 0.25, "occupied_thresh"),
        (0.65, -0.1, "free_thresh"),
        (float("nan"), 0.25, "occupied_thresh"),
        (0.65, None, "free_thresh"),
        (True, 0.25, "occupied_thresh"),
    ],
)
def test_nav2_bad_thresholds(tmp_path, occupied, free, name):
    occ, _ = _pattern_map()
    with pytest.raises(GwmapError, match=name):
        write_nav2(occ, tmp_path, occupied_thresh=occupied, free_thresh=free)
    assert list(tmp_path.iterdir()) == []


def test_nav2_extreme_valid_thresholds(tmp_path):
    # free = 0 and occupied = 1 are allowed: nothing is free or occupied, all unknown.
    occ, _ = _pattern_map()
    values, _ = read_nav2(write_nav2(occ, tmp_path, occupied_thresh=1.0, free_thresh=0.0)[0])
    assert np.all(values == -1)


def test_nav2_nan_cells_are_unknown(tmp_path):
    lo = np.array([[np.nan, 5.0], [-5.0, 0.0]])
    values, _ = read_nav2(write_nav2(OccupancyMap(lo, GridSpec((0, 0), 0.01, (2, 2))), tmp_path)[0])
    np.testing.assert_array_equal(values, [[-1, 100], [0, -1]])


def test_nav2_bad_stem(tmp_path):
    occ, _ = _pattern_map()
    with pytest.raises(GwmapError, match="stem"):
        write_nav2(occ, tmp_path, stem="sub/map")


def test_nav2_creates_directory(tmp_path):
    occ, _ = _pattern_map()
    yaml_path, _ = write_nav2(occ, tmp_path / "run" / "maps")
    assert yaml_path.is_file()


# --------------------------------------------------------------- read_nav2 by the rules


def _write_pair(tmp_path, pixels_top_down, header=None, **yaml_overrides):
    pixels = np.asarray(pixels_top_down, dtype=np.uint8)
    h, w = pixels.shape
    head = header if header is not None else f"P5\n{w} {h}\n255\n".encode()
    (tmp_path / "m.pgm").write_bytes(head + pixels.tobytes())
    doc = {"image": "m.pgm", "resolution": 0.05, "origin": [1.0, -2.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(yaml_overrides)
    doc = {k: v for k, v in doc.items() if v is not None}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    return tmp_path / "m.yaml"


def test_read_nav2_foreign_file_with_comment_and_flip(tmp_path):
    # A PGM as another tool may write it: header comment, two image rows.
    header = b"P5\n# CREATOR: GIMP PNM Filter Version 1.1\n3 2\n255\n"
    path = _write_pair(tmp_path, [[0, 254, 205], [254, 254, 0]], header=header)
    values, grid = read_nav2(path)
    np.testing.assert_array_equal(values, [[0, 0, 100], [100, 0, -1]])  # bottom row first
    assert grid.origin == (1.0, -2.0) and grid.resolution == 0.05 and grid.shape == (2, 3)


def test_read_nav2_negate(tmp_path):
    path = _write_pair(tmp_path, [[0, 254, 205]], negate=1)
    values, _ = read_nav2(path)
    np.testing.assert_array_equal(values, [[0, 100, 100]])  # occ = shade: black free


def test_read_nav2_scale_and_raw_modes(tmp_path):
    # occ = (255 - px) / 255; scale: rint((occ - 0.2) / (0.7 - 0.2) * 100) between.
    px = [[255, 153, 0]]  # occ 0, 0.4, 1
    values, _ = read_nav2(_write_pair(tmp_path, px, mode="scale", free_thresh=0.2, occupied_thresh=0.7))
    np.testing.assert_array_equal(values, [[0, 40, 100]])
    values, _ = read_nav2(_write_pair(tmp_path, [[0, 50, 100, 101, 255]], mode="raw"))
    np.testing.assert_array_equal(values, [[0, 50, 100, -1, -1]])


def test_read_nav2_ascii_and_16_bit(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P2\n2 1\n15\n0 15\n")
    doc = {"image": "m.pgm", "resolution": 0.1, "origin": [0, 0, 0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    np.testing.assert_array_equal(read_nav2(tmp_path / "m.yaml")[0], [[100, 0]])
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 1\n65535\n" + np.array([0, 65535], ">u2").tobytes())
    np.testing.assert_array_equal(read_nav2(tmp_path / "m.yaml")[0], [[100, 0]])


def test_read_nav2_absolute_image_path(tmp_path):
    path = _write_pair(tmp_path, [[0]])
    other = tmp_path / "elsewhere"
    other.mkdir()
    doc = yaml.safe_load(path.read_text())
    doc["image"] = str(tmp_path / "m.pgm")
    (other / "m.yaml").write_text(yaml.safe_dump(doc))
    np.testing.assert_array_equal(read_nav2(other / "m.yaml")[0], [[100]])


@pytest.mark.parametrize(
    "setup, match",
    [
        ("missing_yaml", "cannot read map YAML"),
        ("bad_yaml", "not valid YAML"),
        ("not_mapping", "must be a mapping"),
        ("no_resolution", "lacks resolution"),
        ("bad_origin", "origin"),
        ("yaw", "yaw"),
        ("missing_image", "cannot read map image"),
        ("png", "only PGM"),
        ("truncated", "truncated"),
        ("bad_mode", "mode"),
        ("negative_resolution", "resolution"),
    ],
)
def test_read_nav2_errors_are_one_line(tmp_path, setup, match):
    path = _write_pair(tmp_path, [[0, 254], [205, 0]])
    if setup == "missing_yaml":
        path = tmp_path / "nope.yaml"
    elif setup == "bad_yaml":
        path.write_text("image: [unclosed\nresolution: 0.1\n")
    elif setup == "not_mapping":
        path.write_text("- 1\n- 2\n")
    elif setup == "no_resolution":
        path = _write_pair(tmp_path, [[0]], resolution=None)
    elif setup == "bad_origin":
        path = _write_pair(tmp_path, [[0]], origin=[0.0, 0.0])
    elif setup == "yaw":
        path = _write_pair(tmp_path, [[0]], origin=[0.0, 0.0, 0.5])
    elif setup == "missing_image":
        (tmp_path / "m.pgm").unlink()
    elif setup == "png":
        (tmp_path / "m.pgm").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(20))
    elif setup == "truncated":
        (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n\x00\x00")
    elif setup == "bad_mode":
        path = _write_pair(tmp_path, [[0]], mode="quaternary")
    elif setup == "negative_resolution":
        path = _write_pair(tmp_path, [[0]], resolution=-0.05)
    with pytest.raises(GwmapError, match=match) as info:
        read_nav2(path)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------------ npz


def test_npz_round_trip_identical(tmp_path):
    occ, _ = _pattern_map()
    lo = occ.log_odds.copy()
    lo[0, 0] = 40.0  # saturates p to 1.0: the log-odds must survive, not be rebuilt from p
    occ = OccupancyMap(lo, occ.grid)
    poses = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    path = write_npz(occ, tmp_path / "map.npz", poses=poses)
    back = read_npz(path)
    assert back.grid == occ.grid
    np.testing.assert_array_equal(back.log_odds, occ.log_odds)
    assert back.log_odds.dtype == np.float64
    with np.load(path, allow_pickle=False) as raw:
        assert set(raw.files) == {"probability", "log_odds", "origin", "resolution", "shape", "poses"}
        np.testing.assert_array_equal(raw["probability"], occ.probability)
        np.testing.assert_array_equal(raw["poses"], poses)
        np.testing.assert_array_equal(raw["shape"], [5, 7])


def test_npz_rejects_reserved_and_object_extras(tmp_path):
    occ, _ = _pattern_map()
    with pytest.raises(GwmapError, match="reserved"):
        write_npz(occ, tmp_path / "m.npz", origin=np.zeros(2))
    with pytest.raises(GwmapError, match="object"):
        write_npz(occ, tmp_path / "m.npz", junk=np.array([{}, 1], dtype=object))


@pytest.mark.parametrize("content", [b"", b"not a zip at all", b"PK\x03\x04broken"])
def test_read_npz_bad_file(tmp_path, content):
    path = tmp_path / "m.npz"
    path.write_bytes(content)
    with pytest.raises(GwmapError, match="m.npz"):
        read_npz(path)


def test_read_npz_missing_keys_and_file(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(GwmapError, match="lacks"):
        read_npz(tmp_path / "other.npz")
    with pytest.raises(GwmapError, match="cannot read"):
        read_npz(tmp_path / "absent.npz")


def test_write_nav2_failure_keeps_previous_pair(tmp_path, monkeypatch):
    occ, p = _pattern_map()
    yaml_path, pgm_path = write_nav2(occ, tmp_path)
    before = (yaml_path.read_bytes(), pgm_path.read_bytes())
    monkeypatch.setattr(io.os, "replace", lambda *a: (_ for _ in ()).throw(OSError(5, "I/O error")))
    with pytest.raises(GwmapError, match="I/O error"):
        write_nav2(OccupancyMap(-occ.log_odds, occ.grid), tmp_path)
    monkeypatch.undo()
    assert (yaml_path.read_bytes(), pgm_path.read_bytes()) == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["map.pgm", "map.yaml"]


def test_read_npz_single_array_file(tmp_path):
    path = tmp_path / "m.npz"
    with open(path, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(GwmapError, match="single array"):
        read_npz(path)
