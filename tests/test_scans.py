"""Tests of the HDF5 scan store (gwmap.scans)."""

import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from gwmap.errors import ScanFileError
from gwmap.scans import ScanHeader, ScanSet, ScanWriter, read_header, read_scans, write_scans

N_SAMPLES = 64


def make_header(**changes):
    rng = np.random.default_rng(1)
    values = dict(
        n_samples=N_SAMPLES, dt=1e-7, t0=-2e-6,
        excitation=np.hanning(31) * np.sin(np.arange(31)),
        receiver_offset=0.012, frequency=227e3, group_velocity=2270.0,
        references=rng.standard_normal((2, 2, N_SAMPLES)).astype(np.float32),
        scenario_yaml="plate:\n  thickness_mm: 10  # größe\n",
        metadata={"model": "ray", "mode": "SH1", "scenario_hash": "abc123", "source": "simulated",
                  "n_modes": 1, "gain": 0.5, "calibrated": True})
    values.update(changes)
    return ScanHeader(**values)


def make_frames(n, seed=0, n_samples=N_SAMPLES):
    rng = np.random.default_rng(seed)
    return [dict(samples=rng.standard_normal((2, n_samples)).astype(np.float32),
                 pose=rng.uniform(-1, 1, 3), probe_position=rng.uniform(-1, 1, 2),
                 probe_angle=float(rng.uniform(-np.pi, np.pi)), frame_index=seed * 100 + i,
                 reference_index=int(rng.integers(-1, 2)))
            for i in range(n)]


def write_frames(path, header, frames):
    with ScanWriter.create(path, header) as writer:
        for frame in frames:
            writer.append(**frame)
        assert writer.n_frames == len(frames)


def assert_frames(scans, frames):
    assert scans.n_frames == len(frames)
    assert np.array_equal(scans.samples, np.stack([f["samples"] for f in frames]))
    assert np.array_equal(scans.poses, np.stack([f["pose"] for f in frames]))
    assert np.array_equal(scans.probe_positions, np.stack([f["probe_position"] for f in frames]))
    assert np.array_equal(scans.probe_angles, [f["probe_angle"] for f in frames])
    assert np.array_equal(scans.frame_index, [f["frame_index"] for f in frames])
    assert np.array_equal(scans.reference_index, [f["reference_index"] for f in frames])


def make_set(header, frames):
    return ScanSet(header, np.stack([f["samples"] for f in frames]), np.stack([f["pose"] for f in frames]),
                   np.stack([f["probe_position"] for f in frames]), [f["probe_angle"] for f in frames],
                   [f["reference_index"] for f in frames], [f["frame_index"] for f in frames])


def test_write_then_read_gives_identical_arrays_and_header(tmp_path):
    path, header, frames = tmp_path / "scans.h5", make_header(), make_frames(7)
    write_frames(path, header, frames)
    scans = read_scans(path)
    assert_frames(scans, frames)
    assert scans.samples.dtype == np.float32 and scans.poses.dtype == np.float64
    assert scans.frame_index.dtype == np.int64 and scans.reference_index.dtype == np.int32
    assert scans.header == header
    assert read_header(path) == header
    # types survive, not only values: True == 1 in Python but a bool must stay a bool
    assert {k: type(v) for k, v in scans.header.metadata.items()} == {k: type(v) for k, v in header.metadata.items()}
    assert np.array_equal(scans.header.references, header.references)
    assert np.array_equal(scans.times(), -2e-6 + 1e-7 * np.arange(N_SAMPLES))


def test_header_equality_sees_changes():
    assert make_header() == make_header()
    assert make_header() != make_header(dt=2e-7)
    assert make_header() != make_header(excitation=np.ones(31))
    assert make_header() != make_header(metadata={**make_header().metadata, "calibrated": 1})


def test_layout_matches_the_documented_format(tmp_path):
    path = tmp_path / "scans.h5"
    write_frames(path, make_header(), make_frames(3))
    with h5py.File(path, "r") as f:
        assert f.attrs["TYPE"] == "gwmap-scans" and f.attrs["VERSION"] == "1.0" and f.attrs["units"] == "SI"
        assert f.attrs["n_frames_committed"] == 3
        assert f["metadata"].attrs["scenario_hash"] == "abc123"
        assert f["probe"].attrs["frequency"] == 227e3
        samples = f["sequence/samples"]
        assert samples.shape == (3, 2, N_SAMPLES) and samples.dtype == np.float32
        assert samples.chunks == (1, 2, N_SAMPLES) and samples.maxshape == (None, 2, N_SAMPLES)
        assert list(samples.attrs["channel_names"]) == ["minus", "plus"]
        assert samples.attrs["dt"] == 1e-7 and samples.attrs["t0"] == -2e-6
        for name, tail in [("pose", (3,)), ("probe_position", (2,)), ("probe_angle", ()),
                           ("frame_index", ()), ("reference_index", ())]:
            assert f["sequence"][name].shape == (3, *tail)
            assert f["sequence"][name].maxshape == (None, *tail)
        assert f["sequence/excitation"].shape == (31,)
        assert f["references"].shape == (2, 2, N_SAMPLES)


def test_scenario_yaml_round_trip_including_large_text(tmp_path):
    text = "name: ünïcode\nholes:\n" + "".join(f"  - {{x_mm: {i}, y_mm: 2, r_mm: 3}}\n" for i in range(5000))
    path = tmp_path / "scans.h5"
    write_frames(path, make_header(scenario_yaml=text), make_frames(1))
    assert read_header(path).scenario_yaml == text
    write_frames(path.with_name("none.h5"), make_header(scenario_yaml=None), [])
    assert read_header(path.with_name("none.h5")).scenario_yaml is None


def test_empty_scan_set_round_trip(tmp_path):
    path = tmp_path / "scans.h5"
    write_frames(path, make_header(references=np.zeros((0, 2, N_SAMPLES), np.float32)), [])
    scans = read_scans(path)
    assert scans.n_frames == 0 and scans.samples.shape == (0, 2, N_SAMPLES)
    assert scans.header.references.shape == (0, 2, N_SAMPLES)


def test_append_after_reopen_continues(tmp_path):
    path, header = tmp_path / "scans.h5", make_header()
    first, second = make_frames(3, seed=1), make_frames(4, seed=2)
    write_frames(path, header, first)
    with ScanWriter.open_append(path, header) as writer:
        assert writer.n_frames == 3
        for frame in second:
            writer.append(**frame)
        assert writer.n_frames == 7
    assert_frames(read_scans(path), first + second)


def test_create_refuses_existing_file_unless_overwrite(tmp_path):
    path = tmp_path / "scans.h5"
    write_frames(path, make_header(), make_frames(2))
    with pytest.raises(ScanFileError, match="already exists") as info:
        ScanWriter.create(path, make_header())
    assert str(path) in str(info.value)
    assert read_scans(path).n_frames == 2  # the refused create left the file alone
    with ScanWriter.create(path, make_header(), overwrite=True) as writer:
        assert writer.n_frames == 0
    assert read_scans(path).n_frames == 0


@pytest.mark.parametrize("change, field", [
    (dict(dt=2e-7), "dt"), (dict(t0=0.0), "t0"), (dict(receiver_offset=0.02), "receiver_offset"),
    (dict(frequency=200e3), "frequency"),
    (dict(n_samples=N_SAMPLES + 1, references=np.zeros((0, 2, N_SAMPLES + 1))), "n_samples"),
    (dict(metadata={"scenario_hash": "other"}), "scenario_hash"),
    (dict(metadata={}), "scenario_hash"),
])
def test_open_append_refuses_changed_header(tmp_path, change, field):
    path = tmp_path / "scans.h5"
    write_frames(path, make_header(), make_frames(2))
    with pytest.raises(ScanFileError) as info:
        ScanWriter.open_append(path, make_header(**change))
    message = str(info.value)
    assert str(path) in message and field in message and "--resume" in message and "\n" not in message
    assert read_scans(path).n_frames == 2
    with ScanWriter.open_append(path, make_header(group_velocity=2000.0)) as writer:  # not compared
        assert writer.n_frames == 2


def extend_by_hand(path, garbage_frames=1):
    """Simulate a crash mid-append: rows written, n_frames_committed not raised."""
    with h5py.File(path, "r+") as f:
        for name in ["samples", "pose", "probe_position", "probe_angle", "frame_index", "reference_index"]:
            ds = f["sequence"][name]
            n = ds.shape[0]
            ds.resize(n + garbage_frames, axis=0)
            ds[n:] = 7


def test_uncommitted_rows_are_trimmed_on_read_and_on_resume(tmp_path):
    path, header = tmp_path / "scans.h5", make_header()
    frames = make_frames(3)
    write_frames(path, header, frames)
    extend_by_hand(path, garbage_frames=2)
    with h5py.File(path, "r") as f:
        assert f["sequence/samples"].shape[0] == 5 and f.attrs["n_frames_committed"] == 3
    assert_frames(read_scans(path), frames)
    with ScanWriter.open_append(path, header) as writer:  # resuming drops the uncommitted rows
        assert writer.n_frames == 3
    with h5py.File(path, "r") as f:
        assert {f["sequence"][name].shape[0] for name in f["sequence"] if name != "excitation"} == {3}
    more = make_frames(1, seed=5)
    with ScanWriter.open_append(path, header) as writer:
        assert writer.n_frames == 3
        writer.append(**more[0])
    assert_frames(read_scans(path), frames + more)
    with h5py.File(path, "r") as f:
        assert f["sequence/pose"].shape[0] == 4


def test_kill_during_append_keeps_committed_frames(tmp_path):
    path = tmp_path / "scans.h5"
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_scans import make_frames, make_header
        from gwmap.scans import ScanWriter
        writer = ScanWriter.create({str(path)!r}, make_header())
        for frame in make_frames(3):
            writer.append(**frame)
        # half of frame 3: rows grown and partly written, never committed
        for name, ds in writer._ds.items():
            ds.resize(4, axis=0)
            ds[3] = 1
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == -signal.SIGKILL, result.stderr
    assert_frames(read_scans(path), make_frames(3))
    with ScanWriter.open_append(path, make_header()) as writer:
        assert writer.n_frames == 3


def test_write_scans_round_trip_and_atomic_replace(tmp_path):
    header = make_header()
    scans = make_set(header, make_frames(5))
    path = tmp_path / "measured.h5"
    write_scans(path, scans)
    back = read_scans(path)
    assert back == scans
    assert_frames(back, make_frames(5))
    write_scans(path, scans.frames(slice(1, 3)))  # replaces the existing file
    assert read_scans(path) == scans.frames([1, 2])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["measured.h5"]  # no temp file left
    with ScanWriter.open_append(path, header) as writer:  # a written set can be continued
        writer.append(**make_frames(1, seed=9)[0])
    assert read_scans(path).n_frames == 3


def test_float32_samples_preserved_bit_for_bit(tmp_path):
    rng = np.random.default_rng(3)
    bits = rng.integers(0, 2**32, size=(4, 2, N_SAMPLES), dtype=np.uint64).astype(np.uint32)
    samples = bits.view(np.float32).copy()
    samples[~np.isfinite(samples)] = 1.0
    fi = np.finfo(np.float32)
    samples[0, 0, :5] = [-0.0, fi.smallest_subnormal, fi.max, -fi.tiny, np.float32(1) / 3]
    header = make_header()
    frames = [dict(samples=s, pose=[0.0, 0.0, 0.0], probe_position=[0.0, 0.0], probe_angle=0.0,
                   frame_index=i) for i, s in enumerate(samples)]
    write_frames(tmp_path / "a.h5", header, frames)
    write_scans(tmp_path / "b.h5", make_set(header, [dict(f, reference_index=-1) for f in frames]))
    for name in ["a.h5", "b.h5"]:
        back = read_scans(tmp_path / name).samples
        assert np.array_equal(back.view(np.uint32), samples.view(np.uint32))


@pytest.mark.parametrize("bad, match", [
    (dict(samples=np.zeros((2, N_SAMPLES - 1))), "shape"),
    (dict(samples=np.zeros((1, 2, N_SAMPLES))), "shape"),
    (dict(pose=[0.0, np.nan, 0.0]), "pose"),
    (dict(pose=[0.0, 0.0]), "pose"),
    (dict(probe_position=[np.inf, 0.0]), "probe_position"),
    (dict(probe_angle=np.nan), "probe_angle"),
    (dict(samples=np.full((2, N_SAMPLES), np.nan)), "samples"),
    (dict(reference_index=2), "reference_index"),
    (dict(frame_index=1.5), "frame_index"),
    (dict(frame_index=-1), "frame_index"),
    (dict(samples=np.full((2, N_SAMPLES), 1e300)), "too large for float32"),
    (dict(samples=np.zeros((2, N_SAMPLES), complex)), "real"),
    (dict(pose=["a", "b", "c"]), "pose"),
])
def test_append_validates_and_leaves_file_unchanged(tmp_path, bad, match):
    path = tmp_path / "scans.h5"
    frames = make_frames(2)
    with ScanWriter.create(path, make_header()) as writer:
        writer.append(**frames[0])
        with pytest.raises(ScanFileError, match=match) as info:
            writer.append(**{**frames[1], **bad})
        assert str(path) in str(info.value)
        assert writer.n_frames == 1
        writer.append(**frames[1])
    assert_frames(read_scans(path), frames)


def test_closed_writer_refuses_append(tmp_path):
    writer = ScanWriter.create(tmp_path / "scans.h5", make_header())
    writer.close()
    writer.close()
    with pytest.raises(ScanFileError, match="closed"):
        writer.append(**make_frames(1)[0])


@pytest.mark.parametrize("change, match", [
    (dict(dt=float("nan")), "dt"), (dict(dt=0.0), "dt"), (dict(frequency=-1.0), "frequency"),
    (dict(n_samples=0), "n_samples"), (dict(references=np.zeros((1, 2, 3))), "references"),
    (dict(excitation=[]), "excitation"), (dict(metadata={"a": [1, 2]}), "metadata"),
    (dict(t0=float("inf")), "t0"),
])
def test_header_validation(change, match):
    with pytest.raises(ScanFileError, match=match):
        make_header(**change)


def test_scanset_values_are_read_only_without_touching_callers_arrays(tmp_path):
    frames = make_frames(2)
    samples = np.stack([f["samples"] for f in frames])
    scans = ScanSet(make_header(), samples, np.zeros((2, 3)), np.zeros((2, 2)), np.zeros(2),
                    np.full(2, -1), np.arange(2))
    with pytest.raises(ValueError):
        scans.samples[0, 0, 0] = 1.0
    samples[0, 0, 0] = 1.0  # the caller's array stays writeable
    assert scans.frames(1).n_frames == 1 and scans.frames(np.array([True, False])).n_frames == 1


# --- files a user can get wrong --------------------------------------------------------------

def _good(path):
    write_frames(path, make_header(), make_frames(2))
    return path


def _edit(fn):
    def make(path):
        _good(path)
        with h5py.File(path, "r+") as f:
            fn(f)
        return path
    return make


def _write_bytes(data):
    def make(path):
        path.write_bytes(data)
        return path
    return make


def _make_dir(path):
    path.mkdir()
    return path


def _set_attr(obj, name, value):
    def fn(f):
        f[obj].attrs[name] = value
    return fn


def _resize(name, n):
    def fn(f):
        f[name].resize(n, axis=0)
    return fn


def _replace(name, data):
    def fn(f):
        del f[name]
        f[name] = data
    return fn


BAD_FILES = {
    "missing": (lambda path: path, "no such file"),
    "directory": (_make_dir, "directory"),
    "empty": (_write_bytes(b""), "not an HDF5 file"),
    "garbage": (_write_bytes(b"\x00garbage" * 100), "not an HDF5 file"),
    "truncated": (lambda path: _write_bytes(_good(path).read_bytes()[:1000])(path), "truncated"),
    "wrong TYPE": (_edit(_set_attr("/", "TYPE", "MFMC")), "TYPE"),
    "missing TYPE": (_edit(lambda f: f.attrs.__delitem__("TYPE")), "TYPE"),
    "newer VERSION": (_edit(_set_attr("/", "VERSION", "2.0")), "VERSION"),
    "missing dataset": (_edit(lambda f: f.__delitem__("sequence/pose")), "/sequence/pose"),
    "missing excitation": (_edit(lambda f: f.__delitem__("sequence/excitation")), "excitation"),
    "missing group": (_edit(lambda f: f.__delitem__("probe")), "/probe"),
    "missing attribute": (_edit(lambda f: f["probe"].attrs.__delitem__("frequency")), "frequency"),
    "missing dt": (_edit(lambda f: f["sequence/samples"].attrs.__delitem__("dt")), "dt"),
    "nan dt": (_edit(_set_attr("sequence/samples", "dt", float("nan"))), "dt"),
    "inf dt": (_edit(_set_attr("sequence/samples", "dt", float("inf"))), "dt"),
    "non-SI units": (_edit(_set_attr("/", "units", "mm")), "units"),
    "swapped channels": (_edit(_set_attr("sequence/samples", "channel_names",
                                         np.array(["plus", "minus"], dtype=h5py.string_dtype()))),
                         "channel_names"),
    "pose with 4 columns": (_edit(_replace("sequence/pose", np.zeros((2, 4)))), "pose"),
    "scalar probe_angle": (_edit(_replace("sequence/probe_angle", 0.0)), "probe_angle"),
    "samples with 3 channels": (_edit(_replace("sequence/samples", np.zeros((2, 3, N_SAMPLES), np.float32))),
                                "samples"),
    "short per-frame dataset": (_edit(_resize("sequence/probe_angle", 1)), "n_frames_committed"),
    "references of wrong length": (_edit(_replace("references", np.zeros((1, 2, 5), np.float32))),
                                   "references"),
    "reference_index out of range": (_edit(_replace("sequence/reference_index", np.array([5, 5], np.int32))),
                                     "reference_index"),
    "non-finite pose": (_edit(_replace("sequence/pose", np.full((2, 3), np.nan))), "poses"),
}


READERS = {"read_scans": read_scans, "read_header": read_header,
           "open_append": lambda path: ScanWriter.open_append(path, make_header())}
PER_FRAME_CASES = ("reference_index out of range", "non-finite pose")


# only read_scans reads the per-frame values themselves
@pytest.mark.parametrize("reader, case", [(r, c) for r in READERS for c in BAD_FILES
                                          if r == "read_scans" or c not in PER_FRAME_CASES])
def test_bad_files_raise_one_line_scan_file_error(tmp_path, case, reader):
    make, match = BAD_FILES[case]
    path = make(tmp_path / "scans.h5")
    with pytest.raises(ScanFileError, match=match) as info:
        READERS[reader](path)
    message = str(info.value)
    assert message.startswith(str(path) + ":")
    assert "\n" not in message and ";" in message  # one line: the problem; the fix


def test_measured_file_without_commit_counter_reads_whole(tmp_path):
    path = _edit(lambda f: f.attrs.__delitem__("n_frames_committed"))(tmp_path / "scans.h5")
    assert_frames(read_scans(path), make_frames(2))
    _edit(lambda f: (f.attrs.__delitem__("n_frames_committed"), _resize("sequence/pose", 3)(f)))(
        tmp_path / "uneven.h5")
    with pytest.raises(ScanFileError, match="different lengths"):
        read_scans(tmp_path / "uneven.h5")


def test_failed_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    import gwmap.scans.store as scans_module

    path = _good(tmp_path / "scans.h5")
    before = read_scans(path)

    def disk_full(f, header, scans):
        f.attrs["TYPE"] = "gwmap-scans"
        raise OSError("No space left on device")

    monkeypatch.setattr(scans_module, "_write_layout", disk_full)
    with pytest.raises(ScanFileError, match="No space left") as info:
        write_scans(path, before)
    assert str(path) in str(info.value)
    with pytest.raises(ScanFileError, match="No space left"):
        ScanWriter.create(path, make_header(), overwrite=True)
    assert read_scans(path) == before
    assert [p.name for p in tmp_path.iterdir()] == ["scans.h5"]
