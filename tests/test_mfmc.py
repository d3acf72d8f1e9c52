"""MFMC in and out (issue 14): gwmap's scans as MFMC and back, and foreign MFMC files read.

Reference for the layout checks: MFMC file structure 2.0.0, specification document
2.0.0b (P. Wilcox, University of Bristol; github.com/ndtatbristol/mfmc), Table 2 (the
datafields, mandatory or optional, their class and dimensions) and section 3.3
(dimensions column-major, so h5py shows them reversed; indices start at 1).
"""

from contextlib import redirect_stderr, redirect_stdout
import io
import math

import h5py
import numpy as np
import pytest

from gwmap import cli
import gwmap.cli.mfmc  # noqa: F401  (registers `gwmap export-mfmc` until gwmap.cli imports it)
from gwmap.errors import GwmapError, ImportDataError
from gwmap.importers.mfmc import EXTRAS_GROUP, read_mfmc, read_mfmc_scans, write_mfmc
from gwmap.scans import ScanHeader, ScanSet, read_scans, write_scans

N, M = 5, 48


def make_scans(n=N, m=M, seed=0, metadata=None) -> ScanSet:
    """A scan set from arrays: random float32 samples, angles beyond +-pi, two references."""
    rng = np.random.default_rng(seed)
    header = ScanHeader(
        n_samples=m, dt=1.0e-7 / 3, t0=-2.5e-6, excitation=np.hanning(17) * np.sin(np.arange(17.0)),
        receiver_offset=0.04, frequency=227e3, group_velocity=2270.123,
        references=rng.standard_normal((2, 2, m)).astype(np.float32),
        scenario_yaml="name: größe\nplate: {thickness_mm: 10}\n",
        metadata={"source": "measured", "mode": "SH1", "magnet_rows": 6, "period_m": 0.0198727,
                  "aperture_m": 0.02, "calibrated": True, "shear_velocity_m_s": 3200.0}
        if metadata is None else metadata)
    angles = rng.uniform(-7.0, 7.0, n)
    return ScanSet(header, rng.standard_normal((n, 2, m)).astype(np.float32) * 1e-3,
                   rng.uniform(-1, 1, (n, 3)), rng.uniform(-0.5, 0.5, (n, 2)) / 3, angles,
                   rng.integers(-1, 2, n), np.arange(n) * 7 + 3)


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


# -- gwmap -> MFMC -> gwmap -------------------------------------------------------------------


def test_write_then_read_scans_gives_the_equal_scan_set(tmp_path):
    scans = make_scans()
    write_mfmc(scans, tmp_path / "s.mfmc")
    back = read_mfmc_scans(tmp_path / "s.mfmc")
    assert back == scans  # every array by dtype and content, header and metadata by type and value
    assert np.array_equal(back.samples.view(np.uint32), scans.samples.view(np.uint32))  # bit for bit
    assert back.header.scenario_yaml == scans.header.scenario_yaml


def test_simulated_ray_scans_round_trip_and_read_as_raw_frames(tmp_path):
    from gwmap.scenario import parse_scenario
    from gwmap.simulate.acquire import acquire

    scenario = parse_scenario(
        "name: mfmc-tiny\n"
        "plate: {thickness_mm: 10, outline_mm: [[0, 0], [300, 0], [300, 200], [0, 200]]}\n"
        "transducer: {frequency_khz: 227, directions_deg: [0, 90]}\n"
        "robot: {path_mm: [[120, 100], [180, 100]], step_mm: 20}\n"
        "simulation: {model: ray, duration_us: 150}\n")
    acquire(scenario, tmp_path / "scans.h5")
    scans = read_scans(tmp_path / "scans.h5")
    write_mfmc(scans, tmp_path / "scans.mfmc")
    assert read_mfmc_scans(tmp_path / "scans.mfmc") == scans

    raw = read_mfmc(tmp_path / "scans.mfmc")
    assert np.array_equal(raw.ascans, scans.samples.astype(np.float64))  # float32 -> float64 is exact
    assert raw.ascans.dtype == np.float64
    assert np.abs(raw.probe_position - scans.probe_positions).max() <= 1e-9
    assert np.abs(wrap(raw.probe_angle - scans.probe_angles)).max() <= 1e-12
    assert (raw.dt, raw.t0) == (scans.header.dt, scans.header.t0)
    assert raw.time is None
    # gwmap's extras hold the robot pose: each frame's direction relative to the heading comes back
    assert np.abs(wrap(raw.direction - (scans.probe_angles - scans.poses[:, 2]))).max() <= 1e-12
    assert np.array_equal(raw.excitation, scans.header.excitation)
    assert np.array_equal(raw.references, scans.header.references.astype(np.float64))
    # the scenario's directions 0 and 90 deg relative to the heading (along +x) name the references
    expected = [wrap(scans.probe_angles[scans.reference_index == j][0] - scans.poses[scans.reference_index == j][0, 2])
                for j in range(scans.header.n_refs)]
    assert np.allclose(raw.reference_direction, expected, atol=1e-12)
    assert sorted(np.round(np.degrees(raw.reference_direction), 9)) == [0.0, 90.0]
    assert raw.metadata["mfmc_receiver_offset_plus_m"] == scans.header.receiver_offset
    assert raw.metadata["scenario_hash"] == scans.header.metadata["scenario_hash"]


def _ascii(obj, name):
    """An MFMC string attribute: decoded, and refused when not ASCII (specification 3.2)."""
    value = obj.attrs[name]
    text = value.decode("ascii") if isinstance(value, bytes) else str(value)
    text.encode("ascii")
    return text


def _deref(f, ds, kind):
    assert h5py.check_ref_dtype(ds.dtype) is h5py.Reference
    groups = [f[ref] for ref in ds[()]]
    assert all(_ascii(g, "TYPE") == kind for g in groups)
    return groups


def test_written_file_has_every_mandatory_mfmc_field(tmp_path):
    scans = make_scans()
    write_mfmc(scans, tmp_path / "s.mfmc")
    with h5py.File(tmp_path / "s.mfmc", "r") as f:
        assert (_ascii(f, "TYPE"), _ascii(f, "VERSION")) == ("MFMC", "2.0.0")
        by_type = {}
        f.visititems(lambda name, obj: by_type.setdefault(_ascii(obj, "TYPE"), []).append(obj)
                     if isinstance(obj, h5py.Group) and "TYPE" in obj.attrs else None)
        assert sorted((k, len(v)) for k, v in by_type.items()) == [("LAW", 3), ("PROBE", 1), ("SEQUENCE", 1)]
        seq, probe = by_type["SEQUENCE"][0], by_type["PROBE"][0]
        # {sequence}: MFMC_DATA [N_T, N_A, N_F] -> (N_F, N_A, N_T), expandable along the frames
        data = seq["MFMC_DATA"]
        assert data.shape == (N, 2, M) and data.dtype.kind == "f" and data.maxshape[0] is None
        n_b = seq["PROBE_POSITION"].shape[0]
        for name in ("PROBE_POSITION", "PROBE_X_DIRECTION", "PROBE_Y_DIRECTION"):
            assert seq[name].shape == (n_b, 1, 3) and seq[name].dtype.kind == "f"
        index = seq["PROBE_PLACEMENT_INDEX"]
        assert index.shape == (N, 2) and index.dtype.kind in "iu"
        assert index[()].min() >= 1 and index[()].max() <= n_b
        tx, rx = _deref(f, seq["TRANSMIT_LAW"], "LAW"), _deref(f, seq["RECEIVE_LAW"], "LAW")
        assert len(tx) == len(rx) == 2
        assert [p.name for p in _deref(f, seq["PROBE_LIST"], "PROBE")] == [probe.name]
        for attr, size in (("TIME_STEP", 1), ("START_TIME", 1), ("SPECIMEN_VELOCITY", 2)):
            assert np.asarray(seq.attrs[attr]).shape == (size,) and np.asarray(seq.attrs[attr]).dtype.kind == "f"
        assert seq.attrs["TIME_STEP"][0] == scans.header.dt and seq.attrs["START_TIME"][0] == scans.header.t0
        # {probe}: ELEMENT_* [3, N_E] -> (N_E, 3); ELEMENT_SHAPE 1 (rectangular) or 2 (elliptical)
        for name in ("ELEMENT_POSITION", "ELEMENT_MINOR", "ELEMENT_MAJOR"):
            assert probe[name].shape == (3, 3) and probe[name].dtype.kind == "f"
        assert probe["ELEMENT_SHAPE"].dtype.kind in "iu" and set(probe["ELEMENT_SHAPE"][()]) <= {1, 2}
        assert np.asarray(probe.attrs["CENTRE_FREQUENCY"]).dtype.kind == "f"
        # {law}: one probe element each, 1-based; the EMAT transmits, receivers at -s then +s
        pecs = []
        for law in tx + rx:
            assert [p.name for p in _deref(f, law["PROBE"], "PROBE")] == [probe.name]
            element = law["ELEMENT"][()]
            assert law["ELEMENT"].dtype.kind in "iu" and element.shape == (1,) and 1 <= element[0] <= 3
            pecs.append(int(element[0]) - 1)
        x = probe["ELEMENT_POSITION"][:, 0]
        assert pecs[0] == pecs[1] and x[pecs[0]] == 0.0
        assert (x[pecs[2]], x[pecs[3]]) == (-scans.header.receiver_offset, scans.header.receiver_offset)
        # the EMAT element is N p / 2 = 6 x 19.87 / 2 mm along the axis, major x minor along +z
        major, minor = probe["ELEMENT_MAJOR"][pecs[0]], probe["ELEMENT_MINOR"][pecs[0]]
        assert 2 * np.linalg.norm(major) == pytest.approx(6 * 0.0198727 / 2, rel=1e-12)
        assert np.cross(major, minor)[2] > 0
        # placements: unit x along the wave axis, y orthogonal, z = x cross y into the plate
        ex, ey = seq["PROBE_X_DIRECTION"][:, 0], seq["PROBE_Y_DIRECTION"][:, 0]
        assert np.allclose(ex[:, :2], np.column_stack([np.cos(scans.probe_angles), np.sin(scans.probe_angles)]),
                           atol=1e-15)
        assert np.allclose(np.sum(ex * ey, axis=1), 0, atol=1e-15)
        assert np.allclose(np.cross(ex, ey), [0, 0, -1], atol=1e-15)
        assert np.array_equal(seq["PROBE_POSITION"][:, 0, :2], scans.probe_positions)
        assert np.all(seq["PROBE_POSITION"][:, 0, 2] == 0)
        # gwmap's extras are a user group: no TYPE, so no MFMC reader takes it for an MFMC group
        assert "TYPE" not in seq[EXTRAS_GROUP].attrs and seq[EXTRAS_GROUP].attrs["format"] == "gwmap-mfmc-extras"


def test_write_refuses_an_existing_file_and_replaces_it_only_when_asked(tmp_path):
    path = tmp_path / "s.mfmc"
    path.write_bytes(b"mine")
    with pytest.raises(GwmapError, match="already exists") as err:
        write_mfmc(make_scans(), path)
    assert "\n" not in str(err.value) and path.read_bytes() == b"mine"
    write_mfmc(make_scans(seed=1), path, overwrite=True)
    assert read_mfmc_scans(path) == make_scans(seed=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mfmc"]  # no temporary file left
    with pytest.raises(GwmapError, match="writing the MFMC file failed"):
        write_mfmc(make_scans(), tmp_path / "no-such-folder" / "s.mfmc")


def test_a_placement_changed_by_another_tool_wins_over_the_extras(tmp_path):
    scans = make_scans()
    write_mfmc(scans, tmp_path / "s.mfmc")
    with h5py.File(tmp_path / "s.mfmc", "r+") as f:
        f["SEQUENCE<1>/PROBE_X_DIRECTION"][2] = [[0.0, -1.0, 0.0]]
    raw = read_mfmc(tmp_path / "s.mfmc")
    assert raw.probe_angle[2] == pytest.approx(-math.pi / 2, abs=1e-15)
    assert np.array_equal(np.delete(raw.probe_angle, 2), np.delete(scans.probe_angles, 2))  # exact elsewhere


# -- foreign MFMC files -------------------------------------------------------------------------

# the EMAT is element 2 at (50, 10) mm in the probe's own frame, receivers 40 mm either side
EMAT_PCS = (0.05, 0.01)


def write_foreign(path, n=4, m=40, edit=None):
    """A minimal MFMC file as the specification describes it, written with the MATLAB
    toolbox's habits: float placement indices, scalar law ELEMENT, [1]-sized attributes,
    laws inside the sequence, the receive laws in [plus, minus] order."""
    rng = np.random.default_rng(3)
    with h5py.File(path, "w") as f:
        f.attrs.update({"TYPE": "MFMC", "VERSION": "2.0.0"})
        probe = f.create_group("PROBE<1>")
        probe.attrs.update({"TYPE": "PROBE", "CENTRE_FREQUENCY": np.array([227e3])})
        x0, y0 = EMAT_PCS
        probe["ELEMENT_POSITION"] = [[x0 + 0.04, y0, 0.0], [x0, y0, 0.0], [x0 - 0.04, y0, 0.0]]
        probe["ELEMENT_MAJOR"] = [[0.0, 0.01, 0.0]] * 3
        probe["ELEMENT_MINOR"] = [[-0.002, 0.0, 0.0]] * 3
        probe["ELEMENT_SHAPE"] = np.ones(3)
        seq = f.create_group("SEQUENCE<1>")
        seq.attrs.update({"TYPE": "SEQUENCE", "TIME_STEP": np.array([1e-7]), "START_TIME": np.array([2e-6]),
                          "SPECIMEN_VELOCITY": np.array([3200.0, 5900.0]), "OPERATOR": "someone"})
        laws = []
        for k, element in enumerate((2, 1, 3), start=1):
            law = seq.create_group(f"LAW<{k}>")
            law.attrs["TYPE"] = "LAW"
            law["PROBE"] = np.array([probe.ref], dtype=h5py.ref_dtype)
            law["ELEMENT"] = np.int32(element)
            laws.append(law.ref)
        seq["TRANSMIT_LAW"] = np.array([laws[0], laws[0]], dtype=h5py.ref_dtype)
        seq["RECEIVE_LAW"] = np.array([laws[1], laws[2]], dtype=h5py.ref_dtype)  # plus, then minus
        seq["PROBE_LIST"] = np.array([probe.ref], dtype=h5py.ref_dtype)
        seq["MFMC_DATA"] = rng.integers(-2000, 2000, (n, 2, m)).astype(np.int16)
        seq["PROBE_PLACEMENT_INDEX"] = np.repeat(np.arange(1.0, n + 1)[:, None], 2, axis=1)
        a = np.linspace(-3.0, 3.0, n)
        origin = np.column_stack([np.linspace(0.1, 0.4, n), np.full(n, 0.2), np.zeros(n)])
        seq["PROBE_POSITION"] = origin[:, None, :]
        seq["PROBE_X_DIRECTION"] = 2.0 * np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])[:, None, :]
        seq["PROBE_Y_DIRECTION"] = np.column_stack([-np.sin(a), np.cos(a), np.zeros(n)])[:, None, :]
        if edit is not None:
            edit(f)
        data = f["SEQUENCE<1>/MFMC_DATA"][()] if "SEQUENCE<1>/MFMC_DATA" in f else None
    # the EMAT centre in the plate: origin + x0 * (cos a, sin a) + y0 * (-sin a, cos a)
    centre = origin[:, :2] + np.column_stack([x0 * np.cos(a) - y0 * np.sin(a), x0 * np.sin(a) + y0 * np.cos(a)])
    return dict(data=data, centre=centre, angle=a)


def test_a_foreign_minimal_file_reads_into_raw_frames(tmp_path):
    want = write_foreign(tmp_path / "f.mfmc")
    raw = read_mfmc(tmp_path / "f.mfmc")
    # channel 0 is the receiver at -s: the file's second A-scan
    assert np.array_equal(raw.ascans, want["data"][:, [1, 0], :].astype(np.float64))
    assert np.abs(raw.probe_position - want["centre"]).max() <= 1e-12
    assert np.abs(wrap(raw.probe_angle - want["angle"])).max() <= 1e-12
    assert (raw.dt, raw.t0) == (1e-7, 2e-6)
    assert raw.time is raw.direction is raw.excitation is raw.references is None
    assert raw.metadata["mfmc_receiver_offset_minus_m"] == pytest.approx(0.04, abs=1e-15)
    assert raw.metadata["mfmc_specimen_shear_velocity_m_s"] == 3200.0
    assert raw.metadata["mfmc_operator"] == "someone" and raw.source == "mfmc:f.mfmc"
    with pytest.raises(ImportDataError, match="gwmap import FILE --probe PROBE.yaml") as err:
        read_mfmc_scans(tmp_path / "f.mfmc")
    assert "\n" not in str(err.value)


def test_bad_values_are_kept_for_the_data_checks(tmp_path):
    def spoil(f):
        seq = f["SEQUENCE<1>"]
        data = seq["MFMC_DATA"][()].astype(np.float32)
        data[1, 0, 5] = np.nan
        del seq["MFMC_DATA"]
        seq["MFMC_DATA"] = data
        seq["PROBE_POSITION"][2] = [[np.nan, np.nan, 0.0]]

    write_foreign(tmp_path / "f.mfmc", edit=spoil)
    raw = read_mfmc(tmp_path / "f.mfmc")
    assert np.isnan(raw.ascans[1, 1, 5]) and np.isnan(raw.ascans).sum() == 1
    assert np.isnan(raw.probe_position[2]).all() and np.isfinite(np.delete(raw.probe_position, 2, 0)).all()


def test_two_firings_per_frame_place_the_frame_between_them(tmp_path):
    def two_firings(f):
        seq = f["SEQUENCE<1>"]
        pos = seq["PROBE_POSITION"][()]
        moved = pos + [0.002, 0.0, 0.0]
        for name, extra in (("PROBE_POSITION", moved), ("PROBE_X_DIRECTION", None), ("PROBE_Y_DIRECTION", None)):
            v = seq[name][()]
            del seq[name]
            seq[name] = np.concatenate([v, v if extra is None else extra])
        del seq["PROBE_PLACEMENT_INDEX"]
        seq["PROBE_PLACEMENT_INDEX"] = np.column_stack([np.arange(1, 5), np.arange(5, 9)])

    want = write_foreign(tmp_path / "f.mfmc", edit=two_firings)
    raw = read_mfmc(tmp_path / "f.mfmc")
    assert np.abs(raw.probe_position - (want["centre"] + [0.001, 0.0])).max() <= 1e-12


def _replace(name, value):
    def edit(f):
        del f[name]
        f[name] = value
    return edit


def _laws(transmit=(1, 1), receive=(2, 3)):
    """Point the sequence's laws at LAW<k> groups: LAW<1> element 2 (EMAT), <2> element 1, <3> element 3."""
    def edit(f):
        seq = f["SEQUENCE<1>"]
        for name, ks in (("TRANSMIT_LAW", transmit), ("RECEIVE_LAW", receive)):
            del seq[name]
            seq[name] = np.array([seq[f"LAW<{k}>"].ref for k in ks], dtype=h5py.ref_dtype)
    return edit


def _second_sequence(f):
    f.copy(f["SEQUENCE<1>"], "SEQUENCE<2>")


BROKEN = {
    "empty HDF5": (lambda f: [f.attrs.__delitem__("TYPE"), f.__delitem__("SEQUENCE<1>")], "not an MFMC file"),
    "no sequence": (lambda f: f.__delitem__("SEQUENCE<1>"), "no MFMC sequence"),
    "two sequences": (_second_sequence, "2 MFMC sequences"),
    "three A-scans": (_replace("SEQUENCE<1>/MFMC_DATA", np.zeros((4, 3, 40))), "MFMC_DATA has shape"),
    "complex data": (lambda f: f["SEQUENCE<1>"].create_dataset("MFMC_DATA_IM", data=np.zeros((4, 2, 40))),
                     "MFMC_DATA_IM"),
    "no time step": (lambda f: f["SEQUENCE<1>"].attrs.__delitem__("TIME_STEP"), "TIME_STEP"),
    "zero time step": (lambda f: f["SEQUENCE<1>"].attrs.__setitem__("TIME_STEP", [0.0]), "TIME_STEP"),
    "placement index 0": (_replace("SEQUENCE<1>/PROBE_PLACEMENT_INDEX", np.zeros((4, 2))), "PROBE_PLACEMENT_INDEX"),
    "placement index too big": (_replace("SEQUENCE<1>/PROBE_PLACEMENT_INDEX", np.full((4, 2), 5)),
                                "PROBE_PLACEMENT_INDEX"),
    "placements of another shape": (_replace("SEQUENCE<1>/PROBE_X_DIRECTION", np.zeros((4, 3))),
                                    "PROBE_X_DIRECTION has shape"),
    "laws not references": (_replace("SEQUENCE<1>/TRANSMIT_LAW", np.array([1, 1])), "TRANSMIT_LAW"),
    "law pointing at a probe": (lambda f: f["SEQUENCE<1>/RECEIVE_LAW"].__setitem__(0, f["PROBE<1>"].ref),
                                "TYPE='LAW'"),
    "one receiver twice": (_laws(receive=(2, 2)), "one transmitter and two"),
    "receiver transmits": (_laws(transmit=(1, 2)), "one transmitter and two"),
    "receivers on one side": (_replace("PROBE<1>/ELEMENT_POSITION", [[0.09, 0, 0], [0.05, 0, 0], [0.07, 0, 0]]),
                              "each side of the EMAT"),
    "law of two elements": (_replace("SEQUENCE<1>/LAW<1>/ELEMENT", np.array([2, 1], np.int32)),
                            "uses 2 probe elements"),
    "element beyond the probe": (_replace("SEQUENCE<1>/LAW<2>/ELEMENT", np.int32(9)), "element 9"),
    "no probe list": (lambda f: f["SEQUENCE<1>"].__delitem__("PROBE_LIST"), "PROBE_LIST"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_structural_problems_are_one_line_import_errors(tmp_path, case):
    edit, match = BROKEN[case]
    write_foreign(tmp_path / "f.mfmc", edit=edit)
    with pytest.raises(ImportDataError, match=match) as err:
        read_mfmc(tmp_path / "f.mfmc")
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(tmp_path / "f.mfmc"))


def test_a_chosen_sequence_is_read_and_files_that_are_not_mfmc_are_refused(tmp_path):
    # 2.0.0b made the root TYPE/VERSION optional: a sequence alone is an MFMC file
    write_foreign(tmp_path / "bare.mfmc", edit=lambda f: [f.attrs.__delitem__(k) for k in ("TYPE", "VERSION")])
    assert "mfmc_version" not in read_mfmc(tmp_path / "bare.mfmc").metadata
    write_foreign(tmp_path / "two.mfmc", edit=_second_sequence)
    assert read_mfmc(tmp_path / "two.mfmc", sequence="SEQUENCE<2>").metadata["mfmc_sequence"] == "/SEQUENCE<2>"
    with pytest.raises(ImportDataError, match="not in the file"):
        read_mfmc(tmp_path / "two.mfmc", sequence="SEQUENCE<3>")
    (tmp_path / "text.mfmc").write_text("not hdf5")
    write_scans(tmp_path / "scans.h5", make_scans())
    for name, match in (("text.mfmc", "not an HDF5 file"), ("missing.mfmc", "no such file"),
                        ("scans.h5", "gwmap scans file")):
        with pytest.raises(ImportDataError, match=match) as err:
            read_mfmc(tmp_path / name)
        assert "\n" not in str(err.value)


# -- gwmap export-mfmc ------------------------------------------------------------------------


def invoke(*args):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def test_cli_export_writes_beside_the_scans_and_refuses_to_overwrite(tmp_path):
    scans = make_scans()
    write_scans(tmp_path / "scans.h5", scans)
    rc, out, err = invoke("export-mfmc", tmp_path)
    assert rc == 0, err
    assert f"{scans.n_frames} frames" in out
    assert read_mfmc_scans(tmp_path / "scans.mfmc") == scans
    before = (tmp_path / "scans.mfmc").read_bytes()
    rc, _, err = invoke("export-mfmc", tmp_path)
    assert rc == 2 and err.startswith("error: ") and "already exists" in err and err.count("\n") == 1
    assert (tmp_path / "scans.mfmc").read_bytes() == before
    assert invoke("export-mfmc", tmp_path, "--overwrite")[0] == 0
    rc, _, err = invoke("export-mfmc", tmp_path, "--out", tmp_path / "other.mfmc")
    assert rc == 0 and read_mfmc_scans(tmp_path / "other.mfmc") == scans


def test_cli_export_of_a_folder_without_scans_is_one_line(tmp_path):
    rc, _, err = invoke("export-mfmc", tmp_path)
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1 and "scans.h5" in err
    rc, _, err = invoke("export-mfmc", tmp_path / "nowhere")
    assert rc == 2 and "no such directory" in err and err.count("\n") == 1


def test_cli_export_refuses_the_scans_file_itself_and_a_folder_as_out(tmp_path):
    """--out naming the scans.h5 being read (by any spelling, or a hard link to it) would
    replace the scans with the MFMC file: refused even with --overwrite, the scans untouched;
    a folder as --out is refused up front with one message, with or without --overwrite."""
    scans = make_scans()
    write_scans(tmp_path / "scans.h5", scans)
    before = (tmp_path / "scans.h5").read_bytes()
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.h5").hardlink_to(tmp_path / "scans.h5")
    for out in (tmp_path / "scans.h5", tmp_path / "sub" / ".." / "scans.h5", tmp_path / "link.h5"):
        for extra in ((), ("--overwrite",)):
            rc, _, err = invoke("export-mfmc", tmp_path, "--out", out, *extra)
            assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1, err
            assert "the scans file being exported" in err
    assert (tmp_path / "scans.h5").read_bytes() == before and read_scans(tmp_path / "scans.h5") == scans
    for extra in ((), ("--overwrite",)):
        rc, _, err = invoke("export-mfmc", tmp_path, "--out", tmp_path / "sub", *extra)
        assert rc == 2 and err.count("\n") == 1 and "is a directory" in err and "already exists" not in err
    assert list((tmp_path / "sub").iterdir()) == []
