"""`gwmap import` on malformed inputs (issue 14): >= 1,000 generated cases through the CLI entry
point, in process. None may end in a traceback or an internal error: every failure is exactly
one line `error: ...` on stderr with exit code 2; a file that is merely unusual but valid may
import (exit 0), and then its scans.h5 must read back.

Cases are drawn from a seeded generator (numpy default_rng(seed), one seed per case), so a run
is reproducible and a failure names its category and seed: 1,060 cases (1,000 without the
optional rosbags). The generators reach both outcomes (exit 0 and exit 2) in every format. Categories: array files (NPZ, MAT v5,
MAT v7.3) with fields dropped, mis-shaped, mistyped, non-finite or inconsistent, and files
truncated, bit-flipped or replaced by garbage; CSV folders with missing files, bad headers,
ragged or non-numeric rows, non-UTF-8 bytes; pose logs (CSV) with bad headers, NaNs,
conflicting or too few rows, or not covering the frames; ROS 2 bags that are empty, garbage,
truncated, on the wrong topic or of the wrong type; bad probe files; and option misuse.
"""

from __future__ import annotations

import math
import sys

import h5py
import numpy as np
import pytest

from gwmap.cli import main
import gwmap.cli.ingest  # noqa: F401  (registers `gwmap import`)
from gwmap.scans import read_scans

PROBE = "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, mount_mm: [10, 0]}\n"
FIELDS = ("ascans", "time_s", "direction_deg", "dt_s", "t0_s", "excitation", "references", "reference_direction_deg")


def base_fields(rng, n=6, m=48) -> dict:
    """A small valid survey: n frames, m samples, two directions with a reference each."""
    return {"ascans": rng.standard_normal((n, 2, m)).astype(np.float32),
            "time_s": 10.0 + 0.1 * np.arange(n), "direction_deg": np.tile([0.0, 90.0], n)[:n],
            "dt_s": 1e-7, "t0_s": 0.0, "excitation": np.hanning(20),
            "references": rng.standard_normal((2, 2, m)).astype(np.float32),
            "reference_direction_deg": np.array([0.0, 90.0])}  # fmt: skip


def pose_rows(t0=9.0, t1=11.0, k=9):
    t = np.linspace(t0, t1, k)
    return np.column_stack([t, 100 + 10 * t, 50 + 0 * t, 5 * t])


def write_poses(path, rows=None, header="time_s,x_mm,y_mm,heading_deg"):
    rows = pose_rows() if rows is None else rows
    body = "\n".join(",".join(f"{v:.17g}" for v in r) for r in rows)
    path.write_text(f"{header}\n{body}\n")


def random_array(rng):
    """An array of a random shape (0-4 dims, 0-5 long) and kind."""
    shape = tuple(int(v) for v in rng.integers(0, 6, rng.integers(0, 5)))
    kind = rng.integers(0, 6)
    a = rng.standard_normal(shape)
    return [a, a.astype(np.complex128), a > 0, a.astype(np.int8), a.astype(np.float32),
            np.full(shape, np.nan)][kind]


def _floats(value):
    """``value`` as a float64 array of >= 1 dim, or None when it is empty or not real numbers."""
    if value is None:
        return None
    try:
        a = np.array(value, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError, Warning):  # text, complex (ComplexWarning is raised under the test's filter)
        return None
    return a if a.size else None


def mutate_fields(f: dict, rng) -> dict:
    """One to three random structural or value faults."""
    f = dict(f)
    for _ in range(int(rng.integers(1, 4))):
        key = FIELDS[int(rng.integers(len(FIELDS)))]
        op = int(rng.integers(0, 11))
        if op == 0:
            f.pop(key, None)
        elif op == 1:
            f[key] = random_array(rng)
        elif op == 2 and _floats(f.get(key)) is not None:  # non-finite values somewhere in the field
            a = _floats(f[key])
            a.flat[int(rng.integers(a.size))] = [np.nan, np.inf, -np.inf][int(rng.integers(3))]
            f[key] = a
        elif op == 3 and key in f:  # one value short or long
            a = np.atleast_1d(np.asarray(f[key]))
            f[key] = a[:-1] if rng.random() < 0.5 else np.concatenate([a, a[:1]])
        elif op == 4:
            f["ascans"] = np.asarray(f.get("ascans", np.zeros((1, 2, 3)))).T
        elif op == 5:
            f["dt_s"] = [0.0, -1e-7, 1.0, np.nan, 1e-300, 5e-6][int(rng.integers(6))]
        elif op == 6:  # wild amplitudes: float32 overflow, zeros, a constant
            scale = [1e300, 0.0, 1e-30][int(rng.integers(3))]
            a = _floats(f.get("ascans"))
            f["ascans"] = (np.zeros((1, 2, 3)) if a is None else a) * scale
        elif op == 7 and _floats(f.get("time_s")) is not None:  # time stamps out of order, or non-finite
            t = _floats(f["time_s"])
            f["time_s"] = rng.permutation(t) if rng.random() < 0.5 else np.where(rng.random(t.shape) < 0.3, np.nan, t)
        elif op == 8:
            f["reference_direction_deg"] = np.zeros(len(np.atleast_1d(f.get("reference_direction_deg", [0]))))
        elif op == 9:
            f[key] = np.array(["text"]) if rng.random() < 0.5 else np.array([])
        elif _floats(f.get("time_s")) is not None:  # frames outside the pose log
            f["time_s"] = _floats(f["time_s"]) + rng.choice([-5.0, 5.0, 1e9])
    return f


def write_mat73(path, fields: dict, rng) -> None:
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in fields.items():
            a = np.asarray(value)
            if a.dtype.kind in "US":
                f.create_dataset(name, data=np.frombuffer(a.tobytes(), np.uint16)).attrs["MATLAB_class"] = np.bytes_("char")
                continue
            a = a.reshape(1, 1) if a.ndim == 0 else (a[:, None] if a.ndim == 1 else a)
            if rng.random() < 0.5 and a.ndim == 3:
                a = a.transpose(2, 1, 0)  # the README's MATLAB convention [m, 2, n]
            ds = f.create_dataset(name, data=a.T)
            ds.attrs["MATLAB_class"] = np.bytes_({"f": "double", "c": "double", "b": "logical"}.get(a.dtype.kind, "int8"))
        if rng.random() < 0.1:
            f.create_group("ascans_group").attrs["MATLAB_class"] = np.bytes_("struct")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(124, b" ") + b"\x00\x02IM")


def write_array_file(directory, fields: dict, fmt: str, rng):
    from scipy.io import savemat

    path = directory / ("scan.npz" if fmt == "npz" else "scan.mat")
    try:
        if fmt == "npz":
            np.savez(path, **fields)
        elif fmt == "mat5":
            savemat(path, fields)
        else:
            write_mat73(path, fields, rng)
    except Exception:  # noqa: BLE001 - a field the writer itself refuses: a garbage file instead
        path.write_bytes(rng.bytes(int(rng.integers(0, 600))))
    return path


def damage_bytes(path, rng) -> None:
    """Truncate, flip bytes, or replace the file (a third of the cases each), or leave it."""
    data = bytearray(path.read_bytes())
    op = int(rng.integers(0, 4))
    if op == 0 and data:
        del data[int(rng.integers(0, len(data))):]
    elif op == 1 and data:
        for i in rng.integers(0, len(data), int(rng.integers(1, 20))):
            data[int(i)] ^= int(rng.integers(1, 256))
    elif op == 2:
        data = bytearray(rng.bytes(int(rng.integers(0, 2000))))
    path.write_bytes(bytes(data))


def run_cli(capsys, case: str, args) -> int:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err + out, f"{case}: traceback\n{err}"
    assert rc in (0, 2), f"{case}: exit {rc}: {err}"
    if rc == 2:
        assert err.startswith("error: ") and err.count("\n") == 1 and err.endswith("\n"), f"{case}: {err!r}"
    return rc


def import_args(source, directory, poses=None, extra=()):
    probe = directory / "probe.yaml"
    if not probe.exists():
        probe.write_text(PROBE)
    args = ["import", source, "--probe", probe, "--out", directory / "out"]
    if poses is not False:
        p = directory / "POSES.csv" if poses is None else poses
        if poses is None:
            write_poses(p)
        args += ["--poses", p]
    return args + list(extra)


def check_success(case, directory, rc):
    if rc == 0:
        scans = read_scans(directory / "out" / "scans.h5")
        assert scans.n_frames >= 1, case


def _cases(tmp_path, name, count):
    for seed in range(count):
        d = tmp_path / f"{name}{seed}"
        d.mkdir()
        yield f"{name} seed {seed}", d, np.random.default_rng([seed, len(name)])


@pytest.mark.parametrize("fmt", ["npz", "mat5", "mat73"])
def test_array_files_with_bad_fields(tmp_path, capsys, fmt):
    outcomes = set()
    for case, d, rng in _cases(tmp_path, fmt, 140):
        fields = mutate_fields(base_fields(rng), rng)
        path = write_array_file(d, fields, fmt, rng)
        rc = run_cli(capsys, case, import_args(path, d, extra=["--drop-outside"] if rng.random() < 0.3 else []))
        check_success(case, d, rc)
        outcomes.add(rc)
    assert outcomes == {0, 2}  # the generator reaches both: it is not all garbage, nor all harmless


@pytest.mark.parametrize("fmt", ["npz", "mat5", "mat73"])
def test_damaged_array_files(tmp_path, capsys, fmt):
    for case, d, rng in _cases(tmp_path, f"bytes-{fmt}", 70):
        path = write_array_file(d, base_fields(rng), fmt, rng)
        damage_bytes(path, rng)
        check_success(case, d, run_cli(capsys, case, import_args(path, d)))


def _csv_folder(d, rng):
    from gwmap.importers.csvdir import write_csvdir

    f = base_fields(rng)
    return write_csvdir(d / "scan", f["ascans"], f["time_s"], f["direction_deg"], f["dt_s"], f["t0_s"],
                        f["excitation"], f["references"], f["reference_direction_deg"])  # fmt: skip


CSV_NAMES = ("ascans_minus.csv", "ascans_plus.csv", "frames.csv", "sampling.csv", "excitation.csv",
             "references_minus.csv", "references_plus.csv", "references.csv")  # fmt: skip


def mutate_csv(folder, rng) -> None:
    name = CSV_NAMES[int(rng.integers(len(CSV_NAMES)))]
    p = folder / name
    try:
        lines = p.read_text().splitlines()
    except (OSError, UnicodeDecodeError):  # removed or garbled by an earlier mutation
        return
    op = int(rng.integers(0, 9))
    if op == 0:
        p.unlink()
    elif op == 1 and lines:  # a header renamed, reordered, cut or doubled
        cols = lines[0].split(",")
        lines[0] = rng.choice([",".join(cols[::-1]), ",".join(cols[:-1]), lines[0] + "," + cols[0], "time,dir",
                               "\ufeff" + lines[0], " " + lines[0].upper(), ""])  # fmt: skip
    elif op == 2 and lines:  # a ragged row
        i = int(rng.integers(len(lines)))
        lines[i] = lines[i] + ",1" if rng.random() < 0.5 else lines[i].rsplit(",", 1)[0]
    elif op == 3 and lines:  # a token that is not a number
        i = int(rng.integers(len(lines)))
        lines[i] = lines[i].replace(",", ",x", 1) if "," in lines[i] else "abc"
    elif op == 4:
        lines = []
    elif op == 5 and lines:
        lines = lines[: int(rng.integers(len(lines)))]
    elif op == 6:
        p.write_bytes(rng.bytes(int(rng.integers(1, 300))))
        return
    elif op == 7 and lines:  # nan / inf values
        i = int(rng.integers(len(lines)))
        lines[i] = ",".join(rng.choice(["nan", "inf", "-inf", v]) for v in lines[i].split(","))
    else:
        lines += lines[-1:]
    p.write_text("\n".join(lines) + ("\n" if lines else ""))


def test_csv_folders(tmp_path, capsys):
    for case, d, rng in _cases(tmp_path, "csv", 160):
        folder = _csv_folder(d, rng)
        for _ in range(int(rng.integers(1, 3))):
            mutate_csv(folder, rng)
        check_success(case, d, run_cli(capsys, case, import_args(folder, d)))


def test_pose_logs(tmp_path, capsys):
    headers = ["time_s,x_mm,y_mm,heading_deg", "time_s,x_mm,y_mm", "t,x,y,h", "time_s,x_mm,y_mm,heading_deg,extra",
               "heading_deg,y_mm,x_mm,time_s", "", "time_s;x_mm;y_mm;heading_deg"]  # fmt: skip
    for case, d, rng in _cases(tmp_path, "poses", 110):
        source = write_array_file(d, base_fields(rng), "npz", rng)
        rows = pose_rows(*rng.choice([[9.0, 11.0], [10.2, 11.0], [9.0, 10.3], [20.0, 30.0]]), int(rng.integers(0, 6)))
        op = int(rng.integers(0, 5))
        if op == 0 and rows.size:
            rows.flat[int(rng.integers(rows.size))] = np.nan
        elif op == 1 and len(rows) > 1:  # a time repeated with another pose
            rows[1, 0] = rows[0, 0]
        elif op == 2:
            rows = rng.permutation(rows)
        p = d / "POSES.csv"
        write_poses(p, rows, headers[int(rng.integers(len(headers)))] if rng.random() < 0.5 else headers[0])
        if rng.random() < 0.1:
            p.write_bytes(b"\xff\xfe" + rng.bytes(50))
        extra = ["--drop-outside"] if rng.random() < 0.5 else []
        check_success(case, d, run_cli(capsys, case, import_args(source, d, p if rng.random() > 0.05 else d / "nope.csv",
                                                                 extra)))  # fmt: skip


def write_bag(path, rows, topic="/odom", msgtype="geometry_msgs/msg/PoseStamped"):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    try:
        writer = Writer(path, version=9)
    except TypeError:  # rosbags < 0.10
        writer = Writer(path)
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        for t, x, y, h in rows:
            ns = int(round(t * 1e9))
            if msgtype == "std_msgs/msg/String":
                msg = T[msgtype](data="hello")
            else:
                stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
                q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(math.radians(h) / 2),
                                                      w=math.cos(math.radians(h) / 2))  # fmt: skip
                pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x / 1e3, y=y / 1e3, z=0.0),
                                                   orientation=q)  # fmt: skip
                msg = T[msgtype](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), pose=pose)
            writer.write(conn, max(ns, 0), ts.serialize_cdr(msg, msgtype))
    return path


def test_ros2_bags(tmp_path, capsys):
    pytest.importorskip("rosbags")
    import shutil

    # bags are slow to write (sqlite): a few templates, copied and damaged per case
    templates = {("pose", k): write_bag(tmp_path / f"pose{k}", pose_rows(9.0, 11.0, k)) for k in range(5)}
    nan = pose_rows(9.0, 11.0, 4)
    nan[:, 3] = np.nan
    templates[("nan", 4)] = write_bag(tmp_path / "nan", nan)
    templates[("string", 3)] = write_bag(tmp_path / "string", pose_rows(9.0, 11.0, 3), msgtype="std_msgs/msg/String")
    for case, d, rng in _cases(tmp_path, "bag", 60):
        source = write_array_file(d, base_fields(rng), "npz", rng)
        bag = d / "bag"
        op = int(rng.integers(0, 8))
        topic = "/odom"
        if op == 0:
            bag.mkdir()  # an empty folder
        elif op == 1:
            bag.mkdir()
            (bag / "metadata.yaml").write_bytes(rng.bytes(int(rng.integers(0, 200))))
        elif op == 2:
            bag.write_bytes(rng.bytes(100))
        else:
            key = ("nan", 4) if op == 3 else ("string", 3) if op == 4 else ("pose", int(rng.integers(0, 5)))
            shutil.copytree(templates[key], bag)
            if op == 5:  # the storage file truncated or overwritten
                damage_bytes(next(bag.glob("*.db3"), None) or next(bag.glob("*.mcap")), rng)
            topic = "/wrong" if op == 6 else topic
        args = import_args(source, d, poses=False) + ["--bag", bag]
        if rng.random() < 0.8:
            args += ["--pose-topic", topic]
        check_success(case, d, run_cli(capsys, case, args))


PROBES = ["", "[1, 2]", "plate: {thickness_mm: 5}\ntransducer: {frequency_khz: 227}",
          "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, mount_mm: [1]}",
          "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, mount_mm: [.nan, 0]}",
          "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227, directions_deg: [0]}",
          "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227}\nrobot: {}", "plate: [",
          "transducer: {frequency_khz: 227}", "a: &a [*a]", "plate: {thickness_mm: -1}\ntransducer: {}",
          "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 1e9}"]  # fmt: skip


def test_bad_probe_files_and_options(tmp_path, capsys):
    for case, d, rng in _cases(tmp_path, "probe", 100):
        source = write_array_file(d, base_fields(rng), "npz", rng)
        probe = d / "probe.yaml"
        op = int(rng.integers(0, 6))
        if op == 0:
            probe.write_text(PROBES[int(rng.integers(len(PROBES)))])
        elif op == 1:
            probe.write_bytes(rng.bytes(int(rng.integers(0, 100))))
        elif op == 2:
            probe.mkdir()
        else:
            probe.write_text(PROBE)
        args = import_args(source, d)
        if op == 3:  # options that exclude or need each other
            args += [["--bag", d / "bag"], ["--pose-topic", "/odom"], ["--probe"], ["--frobnicate"]][int(rng.integers(4))]
        elif op == 4:
            args[args.index("--out") + 1] = source  # --out is a file
        elif op == 5:
            args = [a for a in args if a != "--probe" and a != probe]
        if rng.random() < 0.2:
            args[1] = d / rng.choice(["missing.npz", "scan.txt", ""])
        check_success(case, d, run_cli(capsys, case, args))


def test_rosbags_missing_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    source = write_array_file(tmp_path, base_fields(np.random.default_rng(0)), "npz", np.random.default_rng(0))
    args = import_args(source, tmp_path, poses=False) + ["--bag", tmp_path, "--pose-topic", "/odom"]
    assert run_cli(capsys, "no rosbags", args) == 2
