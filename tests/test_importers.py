"""gwmap import (issue 14): measured A-scans in every format, placed by a pose log at its own
rate with a mount offset, come back bit for bit; the data checks find planted faults.

The survey is a small ray-model scenario on an L path (heading -90 deg, then 180 deg: the
turn crosses +-180 deg). The robot drives at 0.1 m/s and turns in place at the corner in
0.5 s; its pose log is that piecewise-linear motion sampled at its own rate (70 ms for the
CSV, 30 ms for the bag; the frames come every 200 ms) plus the two corner instants, so
linear interpolation reproduces the motion up to rounding (tolerance 1e-9 m / rad).
All times are whole milliseconds, exactly representable as ROS stamps.

:func:`imported_and_original` returns (imported ScanSet, simulated ScanSet) for any
format, for the "map identical to the direct run" check.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import h5py
import numpy as np
import pytest

from gwmap.cli import main
import gwmap.cli.ingest  # noqa: F401  (registers `gwmap import`)
from gwmap.errors import ImportDataError
from gwmap.importers.assemble import build_scans, import_scans, read_source
from gwmap.importers.csvdir import read_table, write_csvdir
from gwmap.importers.poses import read_pose_csv
from gwmap.importers.raw import RawFrames
from gwmap.probe_file import parse_probe
from gwmap.scans import read_scans
from gwmap.scans.checks import CLIP_RUN, REASONS, check_frames, check_scans, clip_run
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire

SCENARIO = """
name: import-survey
plate: {thickness_mm: 10, outline_mm: [[0, 0], [320, 0], [320, 260], [0, 260]]}
transducer: {frequency_khz: 227, directions_deg: [0, 90, -45]}
robot: {path_mm: [[220, 180], [220, 90], [120, 90]], step_mm: 20}
simulation: {model: ray, duration_us: 150, ray_order: 1}
"""
MOUNT_MM = (30.0, -20.0)
PROBE = f"""
name: import-survey
plate: {{thickness_mm: 10}}
transducer: {{frequency_khz: 227, mount_mm: [{MOUNT_MM[0]}, {MOUNT_MM[1]}]}}
"""
SPEED = 0.1  # m/s along the path
T0_MS, STEP_MS, TURN_MS = 100_000, 200, 500  # clock of the first pose, frame step, turn in place
CORNER_MM = 90.0  # arc length of the corner
H1, H2 = -math.pi / 2, -math.pi  # unwrapped headings of the two legs


def _s(ms):
    return np.asarray(ms, dtype=np.int64) / 1000  # whole milliseconds -> seconds, correctly rounded


def _rot(h, v):
    return np.column_stack([np.cos(h) * v[0] - np.sin(h) * v[1], np.sin(h) * v[0] + np.cos(h) * v[1]])


def _emat_path(arc_mm):
    """EMAT centre [m] at arc length ``arc_mm`` along the scenario's path (straight legs)."""
    a = np.asarray(arc_mm, dtype=float)
    x = np.where(a <= CORNER_MM, 220.0, 220.0 - (a - CORNER_MM))
    y = np.where(a <= CORNER_MM, 180.0 - a, 90.0)
    return np.column_stack([x, y]) * 1e-3


def motion(ms):
    """The robot's true motion at clock times ``ms`` [ms]: (n, 3) x [m], y [m], unwrapped heading [rad]."""
    rel = np.asarray(ms, dtype=float) - T0_MS
    arrive = CORNER_MM / (SPEED * 1e3) * 1e3  # ms
    arc = np.where(rel <= arrive, rel, np.where(rel >= arrive + TURN_MS, rel - TURN_MS, arrive)) * SPEED
    frac = np.clip((rel - arrive) / TURN_MS, 0.0, 1.0)
    heading = H1 + frac * (H2 - H1)
    mount = np.array(MOUNT_MM) * 1e-3
    # the robot sits the mount behind the EMAT; during the turn it slides between the two corner placements
    start = _emat_path(np.full(rel.shape, CORNER_MM)) - _rot(np.full(rel.shape, H1), mount)
    end = _emat_path(np.full(rel.shape, CORNER_MM)) - _rot(np.full(rel.shape, H2), mount)
    on_leg = _emat_path(arc) - _rot(np.where(rel <= arrive, H1, H2), mount)
    turning = ((rel > arrive) & (rel < arrive + TURN_MS))[:, None]
    xy = np.where(turning, start + frac[:, None] * (end - start), on_leg)
    return np.column_stack([xy, heading])


def log_times(step_ms, frames_ms):
    """A pose log's clock [ms] at its own rate, covering the frames, with the corner instants."""
    arrive = T0_MS + int(CORNER_MM / SPEED)
    grid = np.arange(frames_ms.min() - 3 * step_ms, frames_ms.max() + 3 * step_ms, step_ms)
    return np.union1d(grid, [arrive, arrive + TURN_MS])


@dataclasses.dataclass(frozen=True)
class Survey:
    """The simulated survey as an acquisition card and an odometry log would record it."""

    scans: object  # the direct run's ScanSet
    time_ms: np.ndarray  # (n,) frame times
    direction_deg: np.ndarray  # (n,) relative to the heading
    references: np.ndarray  # (3, 2, m) one per direction
    reference_direction_deg: np.ndarray  # (3,)


@pytest.fixture(scope="module")
def survey(tmp_path_factory) -> Survey:
    sc = parse_scenario(SCENARIO)
    path = tmp_path_factory.mktemp("survey") / "scans.h5"
    acquire(sc, path)
    scans = read_scans(path)
    plan = sc.frames()
    # arc length [mm] of each pose: down the first leg, then along the second
    arc = np.array([(0.180 - p.y) * 1e3 if p.y > 0.090 + 1e-9 else CORNER_MM + (0.220 - p.x) * 1e3 for p, _ in plan])
    time_ms = T0_MS + np.round(arc / SPEED + np.where(arc > CORNER_MM, TURN_MS, 0)).astype(np.int64)
    direction = np.array([math.degrees(d) for _, d in plan])
    dirs = np.unique(direction)
    first = [int(np.flatnonzero(direction == d)[0]) for d in dirs]
    refs = scans.header.references[scans.reference_index[first]]
    return Survey(scans, time_ms, direction, refs, dirs)


def _fields(sv: Survey) -> dict:
    s = sv.scans
    return {"ascans": s.samples, "time_s": _s(sv.time_ms), "direction_deg": sv.direction_deg,
            "dt_s": s.header.dt, "t0_s": s.header.t0, "excitation": s.header.excitation,
            "references": sv.references, "reference_direction_deg": sv.reference_direction_deg}  # fmt: skip


def write_mat73(path, variables: dict) -> None:
    """A MAT v7.3 file as MATLAB writes it: HDF5 behind a 512-byte user block, MATLAB_class
    attributes, arrays column-major (h5py's shape is the MATLAB size reversed)."""
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in variables.items():
            a = np.asarray(value)
            a = a.reshape(1, 1) if a.ndim == 0 else (a[:, None] if a.ndim == 1 else a)  # MATLAB is >= 2-D
            ds = f.create_dataset(name, data=a.T)
            ds.attrs["MATLAB_class"] = np.bytes_("single" if a.dtype == np.float32 else "double")
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    head = text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(head)


def _matlab(fields: dict, samples_first: bool) -> dict:
    """The fields with MATLAB sizes: ascans [m, 2, n] (the README's convention) or [n, 2, m]."""
    out = dict(fields)
    if samples_first:
        out["ascans"] = fields["ascans"].transpose(2, 1, 0)
        out["references"] = fields["references"].transpose(2, 1, 0)
    return out


def write_source(sv: Survey, directory, fmt: str):
    """Write the survey's frames as ``fmt``: npz, mat5, mat5-nm, mat73, mat73-nm or csv."""
    from scipy.io import savemat

    fields = _fields(sv)
    if fmt == "npz":
        path = directory / "scan.npz"
        np.savez(path, **fields)
    elif fmt.startswith("mat5"):
        path = directory / "scan.mat"
        savemat(path, _matlab(fields, not fmt.endswith("-nm")), do_compression=fmt == "mat5")  # as MATLAB -v7 does
    elif fmt.startswith("mat73"):
        path = directory / "scan.mat"
        write_mat73(path, _matlab(fields, not fmt.endswith("-nm")))
    elif fmt == "csv":
        path = write_csvdir(directory / "scan", **fields)
    else:
        raise ValueError(fmt)
    return path


def write_pose_csv(path, ms) -> None:
    m = motion(ms)
    heading = np.degrees(np.arctan2(np.sin(m[:, 2]), np.cos(m[:, 2])))  # wrapped: the reader unwraps
    rows = np.column_stack([_s(ms), m[:, 0] * 1e3, m[:, 1] * 1e3, heading])
    np.savetxt(path, rows, fmt="%.17g", delimiter=",", header="time_s,x_mm,y_mm,heading_deg", comments="")


def write_pose_bag(path, ms, topic="/odom", kind="odometry") -> None:
    """A ROS 2 bag of Odometry (or PoseStamped) messages stamped at ``ms``, written with rosbags."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    m = motion(ms)
    msgtype = "nav_msgs/msg/Odometry" if kind == "odometry" else "geometry_msgs/msg/PoseStamped"
    try:
        writer = Writer(path, version=9)
    except TypeError:  # rosbags < 0.10 has one version
        writer = Writer(path)
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        for t, (x, y, h) in zip(ms, m):
            ns = int(t) * 1_000_000
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                              frame_id="odom")  # fmt: skip
            pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                               orientation=T["geometry_msgs/msg/Quaternion"](
                                                   x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2)))  # fmt: skip
            if kind == "odometry":
                vec = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
                msg = T[msgtype](header=header, child_frame_id="base_link",
                                 pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                                 twist=T["geometry_msgs/msg/TwistWithCovariance"](
                                     twist=T["geometry_msgs/msg/Twist"](linear=vec, angular=vec),
                                     covariance=np.zeros(36)))  # fmt: skip
            else:
                msg = T[msgtype](header=header, pose=pose)
            # recorded 3 ms after its stamp: the reader must take the header stamp (3 ms is 0.3 mm here)
            writer.write(conn, ns + 3_000_000, ts.serialize_cdr(msg, msgtype))


def _pose_args(sv: Survey, directory, pose_format: str) -> dict:
    if pose_format == "csv":
        path = directory / "POSES.csv"
        write_pose_csv(path, log_times(70, sv.time_ms))
        return {"poses": path}
    pytest.importorskip("rosbags")
    path = directory / "bag"
    kind = "odometry" if pose_format == "bag" else "posestamped"
    write_pose_bag(path, log_times(30, sv.time_ms), "/robot/pose", kind)
    return {"bag": path, "pose_topic": "/robot/pose"}


def imported_and_original(sv: Survey, directory, fmt: str = "npz", pose_format: str = "csv"):
    """Import the survey written as ``fmt`` with a pose log ``pose_format`` (csv, bag, bag-posestamped)
    into ``directory``; returns (imported ScanSet, the direct run's ScanSet)."""
    directory.mkdir(parents=True, exist_ok=True)
    if fmt == "mfmc":  # gwmap export-mfmc: the file holds the placement, no pose log
        from gwmap.importers.mfmc import write_mfmc

        write_mfmc(sv.scans, directory / "scan.mfmc")
        (directory / "probe.yaml").write_text(PROBE)
        res = import_scans(directory / "scan.mfmc", directory / "probe.yaml", directory / "out")
        return read_scans(res.path), sv.scans
    source = write_source(sv, directory, fmt)
    probe = directory / "probe.yaml"
    probe.write_text(PROBE)
    res = import_scans(source, probe, directory / "out", **_pose_args(sv, directory, pose_format))
    assert res.n_frames == sv.scans.n_frames and sum(res.skipped.values()) == 0
    return read_scans(res.path), sv.scans


def _wrapped(a):
    return np.abs(np.angle(np.exp(1j * np.asarray(a))))


def assert_round_trip(imp, orig, sv: Survey):
    # A-scans: bit for bit
    assert imp.samples.dtype == np.float32
    assert np.array_equal(imp.samples.view(np.uint32), orig.samples.view(np.uint32))
    assert np.array_equal(imp.frame_index, np.arange(orig.n_frames))
    # the EMAT where the simulation put it, the robot where it drove (1e-9 m, 1e-9 rad)
    np.testing.assert_allclose(imp.probe_positions, orig.probe_positions, rtol=0, atol=1e-9)
    assert _wrapped(imp.probe_angles - orig.probe_angles).max() < 1e-9
    truth = motion(sv.time_ms)
    np.testing.assert_allclose(imp.poses[:, :2], truth[:, :2], rtol=0, atol=1e-9)
    assert _wrapped(imp.poses[:, 2] - truth[:, 2]).max() < 1e-9
    assert _wrapped(imp.poses[:, 2] - orig.poses[:, 2]).max() < 1e-9
    # each frame's reference is the direct run's, bit for bit
    h, o = imp.header, orig.header
    assert np.array_equal(h.references[imp.reference_index], o.references[orig.reference_index])
    assert (h.dt, h.t0, h.n_samples) == (o.dt, o.t0, o.n_samples)
    assert np.array_equal(h.excitation, o.excitation)
    assert (h.receiver_offset, h.frequency) == (o.receiver_offset, o.frequency)
    assert h.group_velocity == pytest.approx(o.group_velocity, rel=1e-12)


@pytest.mark.parametrize("fmt", ["npz", "mat5", "mat5-nm", "mat73", "mat73-nm", "csv"])
def test_every_format_round_trips_bit_for_bit(survey, tmp_path, fmt):
    imp, orig = imported_and_original(survey, tmp_path, fmt, "csv")
    assert_round_trip(imp, orig, survey)
    h = imp.header
    assert h.scenario_yaml == PROBE  # the mapper recognises a probe file there
    assert json.loads(h.metadata["frames_skipped"]) == {"nonfinite": 0, "clipped": 0, "dead_channel": 0,
                                                        "duplicate": 0, "time_order": 0, "no_pose": 0}  # fmt: skip
    assert h.metadata["source"] == "measured" and h.metadata["source_file"] in ("scan.npz", "scan.mat", "scan")
    assert h.metadata["thickness_m"] == 0.01 and "gwmap_version" in h.metadata


@pytest.mark.parametrize("pose_format", ["bag", "bag-posestamped"])
def test_ros2_bag_poses_match_the_csv_ones(survey, tmp_path, pose_format):
    pytest.importorskip("rosbags")
    imp, orig = imported_and_original(survey, tmp_path, "npz", pose_format)
    assert_round_trip(imp, orig, survey)
    assert imp.header.metadata["pose_source"] == "rosbag:bag:/robot/pose"


def test_the_cli_imports_and_prints_the_next_step(survey, tmp_path, capsys):
    source = write_source(survey, tmp_path, "npz")
    (tmp_path / "probe.yaml").write_text(PROBE)
    write_pose_csv(tmp_path / "POSES.csv", log_times(70, survey.time_ms))
    args = ["import", str(source), "--probe", str(tmp_path / "probe.yaml"), "--out", str(tmp_path / "out"),
            "--poses", str(tmp_path / "POSES.csv")]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    n = survey.scans.n_frames
    assert f"{n} of {n} frames kept" in out and "skipped: none" in out
    assert f"next: gwmap map {tmp_path / 'out'}" in out
    # an existing scans.h5 is never replaced without --overwrite
    before = (tmp_path / "out" / "scans.h5").read_bytes()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--overwrite" in err and err.count("\n") == 1
    assert (tmp_path / "out" / "scans.h5").read_bytes() == before
    assert main(args + ["--overwrite"]) == 0


def test_frames_outside_the_pose_log_are_refused_or_dropped(survey, tmp_path):
    source = write_source(survey, tmp_path, "npz")
    (tmp_path / "probe.yaml").write_text(PROBE)
    ms = log_times(70, survey.time_ms)
    first, last = survey.time_ms.min(), survey.time_ms.max()
    write_pose_csv(tmp_path / "POSES.csv", ms[(ms > first) & (ms < last)])  # misses the first and last pose
    outside = int(np.sum((survey.time_ms == first) | (survey.time_ms == last)))
    assert outside == 6  # two poses x three directions
    with pytest.raises(ImportDataError, match=f"{outside} of {survey.scans.n_frames} frames lie outside") as err:
        import_scans(source, tmp_path / "probe.yaml", tmp_path / "out", poses=tmp_path / "POSES.csv")
    assert "--drop-outside" in str(err.value) and not (tmp_path / "out" / "scans.h5").exists()
    res = import_scans(source, tmp_path / "probe.yaml", tmp_path / "out", poses=tmp_path / "POSES.csv",
                       drop_outside=True)  # fmt: skip
    assert res.skipped["no_pose"] == outside and res.n_frames == survey.scans.n_frames - outside
    kept = read_scans(res.path)
    inside = np.flatnonzero((survey.time_ms != first) & (survey.time_ms != last))
    assert np.array_equal(kept.frame_index, inside)
    assert np.array_equal(kept.samples, survey.scans.samples[inside])


# -- data checks -----------------------------------------------------------------------------


def _planted(sv: Survey):
    """The survey's frames with one planted fault of each kind; returns (fields, expected reason per row)."""
    f = _fields(sv)
    s = np.array(f["ascans"], dtype=np.float32)
    t, d = np.array(f["time_s"]), np.array(f["direction_deg"])
    rail = np.abs(s).max()  # the ADC's full scale: the largest sample of the clean file
    expect = {}
    s[4, 1, 100] = np.nan
    expect[4] = "nonfinite"
    s[7] = np.clip(3.0 * s[7], -rail, rail)  # overdriven three times past full scale
    expect[7] = "clipped"
    s[10, 0] = 0.0
    expect[10] = "dead_channel"
    rng = np.random.default_rng(3)
    s[13, 1] = (1e-4 * np.std(s[13, 1]) * rng.standard_normal(s.shape[2])).astype(np.float32)  # -80 dB: a dead preamp
    expect[13] = "dead_channel"
    t[20] = t[2] - 0.05  # a stamp out of order
    expect[20] = "time_order"
    # frame 16 recorded twice: the copy follows it
    rows = np.insert(np.arange(len(s)), 17, 16)
    f.update(ascans=s[rows], time_s=t[rows], direction_deg=d[rows])
    expected = {int(np.flatnonzero(rows == i)[0]): r for i, r in expect.items()}
    expected[17] = "duplicate"
    return f, expected, rows


def test_each_planted_fault_is_found_counted_and_skipped(survey, tmp_path):
    fields, expected, rows = _planted(survey)
    np.savez(tmp_path / "bad.npz", **fields)
    (tmp_path / "probe.yaml").write_text(PROBE)
    write_pose_csv(tmp_path / "POSES.csv", log_times(70, survey.time_ms))
    res = import_scans(tmp_path / "bad.npz", tmp_path / "probe.yaml", tmp_path / "out", poses=tmp_path / "POSES.csv")
    want = {"nonfinite": 1, "clipped": 1, "dead_channel": 2, "duplicate": 1, "time_order": 1, "no_pose": 0}
    assert res.skipped == want
    kept = read_scans(res.path)
    good = np.array([i for i in range(len(rows)) if i not in expected])
    assert np.array_equal(kept.frame_index, good)
    assert np.array_equal(kept.samples, survey.scans.samples[rows[good]])
    assert json.loads(kept.header.metadata["frames_skipped"]) == want
    h = survey.scans.header
    reasons = check_frames(fields["ascans"], fields["time_s"], np.radians(fields["direction_deg"]),
                           samples_per_cycle=1 / (h.frequency * h.dt)).reason  # fmt: skip
    assert {i: REASONS[r] for i, r in enumerate(reasons) if r >= 0} == expected


def test_clean_simulated_and_adc_quantised_frames_pass_every_check(survey):
    clean = check_scans(survey.scans)
    assert clean.n_skipped == 0 and set(clean.counts) == {"clipped", "dead_channel", "duplicate"}
    # a 12-bit ADC with the strongest frame at 90 % of full scale: crests hold a code for
    # about sqrt(q/A) * spc / pi samples, far below the clipping run (spc = 16 here: 3)
    s, h = survey.scans.samples, survey.scans.header
    spc = 1 / (h.frequency * h.dt)
    assert clip_run(spc) == 3 and clip_run(44.0) == 9  # 0.205 spc: a burst 25 % past the rail
    q = np.abs(s).max() / (0.9 * 2047)
    codes = np.round(s / q).astype(np.int16)
    t = _s(survey.time_ms)
    d = np.radians(survey.direction_deg)
    assert check_frames(codes, t, d, samples_per_cycle=spc).n_skipped == 0
    # the same card overdriven 50 % (peak 1.35 x the rail): every frame that reaches the rail is clipped
    hot = np.clip(np.round(1.5 * s / q), -2048, 2047).astype(np.int16)
    res = check_frames(hot, t, d, samples_per_cycle=spc)
    saturated = (hot == 2047).any(axis=(1, 2)) | (hot == -2048).any(axis=(1, 2))
    assert saturated.sum() >= 3 and np.array_equal(~res.keep, saturated)
    assert res.counts["clipped"] == saturated.sum()


def test_time_order_drops_the_fewest_frames_and_duplicates_need_the_same_direction():
    rng = np.random.default_rng(0)
    s = rng.standard_normal((8, 2, 64)).astype(np.float32)
    t = np.arange(8.0)
    t[3] = 1e6  # one wild stamp costs one frame, not all that follow it
    d = np.zeros(8)
    res = check_frames(s, t, d)
    assert np.flatnonzero(~res.keep).tolist() == [3] and res.counts["time_order"] == 1
    # the directions of one stop may share a stamp; a copy in another direction is no duplicate
    s2, t2, d2 = np.concatenate([s[:2], s[1:2]]), np.array([0.0, 1.0, 1.0]), np.array([0.0, 0.0, 1.0])
    assert check_frames(s2, t2, d2).n_skipped == 0
    d2[2] = 0.0  # same direction, same time, same samples: recorded twice
    assert check_frames(s2, t2, d2).counts["duplicate"] == 1
    s2[2, 0, 0] += 1.0  # same direction and time but another shot: out of order
    assert check_frames(s2, t2, d2).counts["time_order"] == 1


def test_short_flat_crests_are_not_clipping():
    s = np.zeros((2, 2, 200), np.float32)
    s[:, :] = np.sin(np.linspace(0, 20, 200))
    s[0, 0, 50:50 + CLIP_RUN - 1] = 1.5  # a flat top one sample short of CLIP_RUN at the file's maximum
    assert check_frames(s).n_skipped == 0
    s[1, 1, 120:120 + CLIP_RUN] = 1.5
    assert np.flatnonzero(~check_frames(s).keep).tolist() == [1]


# -- pose logs ---------------------------------------------------------------------------------


def test_pose_log_interpolates_x_y_and_unwrapped_heading(tmp_path):
    path = tmp_path / "POSES.csv"
    # out of order, a repeated row, and a turn through +-180 deg (170 -> -170 is +20 deg)
    path.write_text("heading_deg,time_s,x_mm,y_mm\n-170,2,20,10\n170,1,10,0\n170,1,10,0\n-130,4,40,10\n")
    log = read_pose_csv(path)
    assert log.time.tolist() == [1.0, 2.0, 4.0]
    pose = log.at([1.5, 3.0])
    np.testing.assert_allclose(pose[:, :2], [[0.015, 0.005], [0.030, 0.010]], atol=1e-15)
    np.testing.assert_allclose(np.degrees(pose[:, 2]), [180.0, 210.0], atol=1e-12)
    assert log.outside([0.999, 1.0, 4.0, 4.001, np.nan]).tolist() == [True, False, False, True, True]
    path.write_text("time_s,x_mm,y_mm,heading_deg\n1,0,0,0\n1,1,0,0\n")
    with pytest.raises(ImportDataError, match="two different poses at time 1.0"):
        read_pose_csv(path)


def test_mfmc_placement_is_the_robot_pose_plus_the_mount():
    """An MFMC source records the EMAT placement: the robot pose is that minus the mount."""
    probe = parse_probe(PROBE)
    rng = np.random.default_rng(1)
    pos, ang = rng.uniform(0, 0.3, (5, 2)), rng.uniform(-3, 3, 5)
    raw = RawFrames(rng.standard_normal((5, 2, 300)), 1e-7, 0.0, probe_position=pos, probe_angle=ang, source="mfmc:x")
    scans, _ = build_scans(raw, probe, None)
    np.testing.assert_array_equal(scans.probe_positions, pos)
    back = scans.poses[:, :2] + _rot(scans.poses[:, 2], np.array(probe.mount))
    np.testing.assert_allclose(back, pos, atol=1e-15)
    assert _wrapped(scans.poses[:, 2] - ang).max() < 1e-12  # no direction given: the wave axis is the heading


def test_mfmc_files_go_to_the_mfmc_reader(tmp_path, monkeypatch):
    import types

    called = []
    fake = types.ModuleType("gwmap.importers.mfmc")
    fake.read_mfmc = lambda path: called.append(path) or "raw"
    monkeypatch.setitem(sys.modules, "gwmap.importers.mfmc", fake)
    with h5py.File(tmp_path / "scan.mfmc", "w") as f:
        f.create_group("SEQUENCE_1").attrs["TYPE"] = "SEQUENCE"
    assert read_source(tmp_path / "scan.mfmc") == "raw" and called == [tmp_path / "scan.mfmc"]


def test_missing_rosbags_is_one_line_with_the_install_hint(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    from gwmap.importers.poses import read_pose_bag

    with pytest.raises(ImportDataError, match=r"pip install -e '\.\[ros\]'"):
        read_pose_bag(tmp_path / "bag", "/odom")


def test_mfmc_round_trip(survey, tmp_path):
    """Scans written as MFMC (gwmap export-mfmc) import with the EMAT placement they record."""
    mfmc = pytest.importorskip("gwmap.importers.mfmc")
    mfmc.write_mfmc(survey.scans, tmp_path / "scan.mfmc")
    (tmp_path / "probe.yaml").write_text(PROBE)
    res = import_scans(tmp_path / "scan.mfmc", tmp_path / "probe.yaml", tmp_path / "out")
    imp, orig = read_scans(res.path), survey.scans
    assert res.poses == "source" and res.n_frames == orig.n_frames
    assert np.array_equal(imp.samples.view(np.uint32), orig.samples.view(np.uint32))
    np.testing.assert_allclose(imp.probe_positions, orig.probe_positions, rtol=0, atol=1e-9)
    assert _wrapped(imp.probe_angles - orig.probe_angles).max() < 1e-9
    # the robot sits the mount behind the EMAT, turned by its heading
    back = imp.poses[:, :2] + _rot(imp.poses[:, 2], np.array(MOUNT_MM) * 1e-3)
    np.testing.assert_allclose(back, orig.probe_positions, rtol=0, atol=1e-12)
    if read_source(tmp_path / "scan.mfmc").direction is not None:  # the file says where the robot faced
        assert _wrapped(imp.poses[:, 2] - orig.poses[:, 2]).max() < 1e-9
        assert np.array_equal(imp.header.references[imp.reference_index], orig.header.references[orig.reference_index])


def test_an_mfmc_round_trip_of_a_calibrated_import_is_exact(survey, tmp_path):
    """`gwmap export-mfmc DIR` then `gwmap import FILE.mfmc --probe` (the same probe file) gives
    DIR's scan file back: the calibration (velocities, balance, re-matched period, /probe
    group velocity), the first import's provenance and frame_index (frame 3 was skipped), the
    headings of +pi, and so a bit-identical map. The reader adds only its mfmc_* record."""
    pytest.importorskip("gwmap.importers.mfmc")
    from gwmap.pipeline import map_directory
    from gwmap.scans import update_metadata, write_scans

    fields = _fields(survey)
    fields["ascans"] = fields["ascans"].copy()
    fields["ascans"][3, 0, 5] = np.nan  # skipped as nonfinite
    np.savez(tmp_path / "scan.npz", **fields)
    (tmp_path / "probe.yaml").write_text(PROBE)
    write_pose_csv(tmp_path / "POSES.csv", log_times(70, survey.time_ms))
    orig = tmp_path / "orig"
    import_scans(tmp_path / "scan.npz", tmp_path / "probe.yaml", orig, poses=tmp_path / "POSES.csv")
    first = read_scans(orig / "scans.h5")
    assert 3 not in first.frame_index and first.n_frames == survey.scans.n_frames - 1
    # a pose log that starts at 180 deg stores the leg's heading as +pi: the same placement
    poses = first.poses.copy()
    poses[:, 2] = np.where(poses[:, 2] == -math.pi, math.pi, poses[:, 2])
    assert (poses[:, 2] == math.pi).sum() > 2
    write_scans(orig / "scans.h5", dataclasses.replace(first, poses=poses))
    # what gwmap calibrate writes, off the probe file's values so that a lost one moves the map
    period = first.header.metadata["period_m"]
    update_metadata(orig / "scans.h5", {
        "calibration_method": "references", "calibration_delay_s": 1.2e-7, "calibration_delay_envelope_s": 2.5e-7,
        "shear_velocity_m_s": 3180.0, "shear_velocity_sigma_m_s": 0.5, "uncalibrated_shear_velocity_m_s": 3200.0,
        "channel_gain_plus": 1.02, "channel_phase_plus_rad": 0.01, "period_m": 0.99 * period,
        "uncalibrated_period_m": period}, {"group_velocity": 2250.0})  # fmt: skip
    assert main(["export-mfmc", str(orig)]) == 0
    back = tmp_path / "back"
    assert main(["import", str(orig / "scans.mfmc"), "--probe", str(tmp_path / "probe.yaml"), "--out", str(back)]) == 0
    a, b = read_scans(orig / "scans.h5"), read_scans(back / "scans.h5")
    added = {k for k in b.header.metadata if k not in a.header.metadata}
    assert added and all(k.startswith("mfmc_") for k in added), added
    meta = {k: v for k, v in b.header.metadata.items() if k not in added}
    assert meta == a.header.metadata
    assert dataclasses.replace(b, header=dataclasses.replace(b.header, metadata=meta)) == a  # every array, exactly
    map_directory(orig, figures=False)
    map_directory(back, figures=False)
    with np.load(orig / "map.npz") as m0, np.load(back / "map.npz") as m1:
        assert np.array_equal(m0["log_odds"], m1["log_odds"]) and np.array_equal(m0["origin"], m1["origin"])


def test_import_overwrite_removes_the_map_outputs_of_the_replaced_scans(survey, tmp_path, capsys):
    """`gwmap import --overwrite` into a mapped folder: once the new scans.h5 is written, the
    map, metrics, report and figures of the replaced one go (they describe other scans) and
    the import says so in one line; the user's notes.txt stays, and so does the folder's
    scans.mfmc (an export, perhaps the only copy of the old scans), with a one-line warning.
    MAP_OUTPUTS names every file `gwmap map` writes, figures included."""
    import os

    from gwmap.derived import MAP_OUTPUTS
    from gwmap.importers.mfmc import write_mfmc
    from gwmap.pipeline import map_directory

    source = write_source(survey, tmp_path, "npz")
    (tmp_path / "probe.yaml").write_text(PROBE)
    write_pose_csv(tmp_path / "POSES.csv", log_times(70, survey.time_ms))
    out = tmp_path / "out"
    args = ["import", str(source), "--probe", str(tmp_path / "probe.yaml"), "--poses", str(tmp_path / "POSES.csv"),
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    map_directory(out)  # with figures and report
    made = set(os.listdir(out)) - {"scans.h5"}
    assert {"map.npz", "metrics.json", "report.md", "map.png"} <= made <= set(MAP_OUTPUTS), made - set(MAP_OUTPUTS)
    (out / "notes.txt").write_text("mine")
    write_mfmc(read_scans(out / "scans.h5"), out / "scans.mfmc")
    capsys.readouterr()
    assert main(args) == 2  # refused without --overwrite: nothing touched
    assert made <= set(os.listdir(out))
    capsys.readouterr()
    assert main(args + ["--overwrite"]) == 0
    assert sorted(os.listdir(out)) == ["notes.txt", "scans.h5", "scans.mfmc"]
    assert (out / "notes.txt").read_text() == "mine"
    cap = capsys.readouterr()
    line = [x for x in cap.out.splitlines() if x.startswith("removed the replaced scans' map outputs: ")]
    assert len(line) == 1 and set(line[0].split(": ", 1)[1].split(", ")) == made, cap.out
    assert cap.err.count("\n") == 1 and "scans.mfmc is an export of the replaced scans.h5" in cap.err, cap.err
    # the import's own source is never removed, even under a map output's name
    (out / "map.npz").write_bytes(source.read_bytes())
    res = import_scans(out / "map.npz", tmp_path / "probe.yaml", out, poses=tmp_path / "POSES.csv", overwrite=True)
    assert (out / "map.npz").is_file() and "map.npz" not in res.removed


@pytest.mark.parametrize("fmt, pose_format", [("npz", "csv"), ("csv", "bag"), ("mfmc", "csv")])
def test_imported_scans_map_like_the_direct_run(survey, tmp_path, fmt, pose_format):
    """`gwmap import` then `gwmap map` gives the direct run's map (issue 14): the same cells
    occupied and the log-odds equal to round-off (the imported probe positions are the
    pose log interpolated plus R(heading) @ mount, equal to the simulated ones to ~1e-16 m;
    the tolerance 1e-9 is far above that and far below one look's log-odds, ~0.4)."""
    if fmt == "mfmc":
        pytest.importorskip("gwmap.importers.mfmc")
    if pose_format == "bag":
        pytest.importorskip("rosbags")
    from gwmap.pipeline import map_directory, run
    from gwmap.scans import update_metadata

    direct = tmp_path / "direct"
    run(parse_scenario(SCENARIO), direct, figures=False)
    imp, orig = imported_and_original(survey, tmp_path / "imp", fmt, pose_format)
    out = tmp_path / "imp" / "out"
    # the chain delay the simulation's calibration shot measured: what `gwmap calibrate` writes
    # for measured data (a simulated file records it; test_calibrate checks the measurement)
    keys = ("calibration_delay_s", "calibration_delay_envelope_s")
    update_metadata(out / "scans.h5", {k: orig.header.metadata[k] for k in keys if k in orig.header.metadata})
    metrics = map_directory(out, figures=False)
    assert metrics["edge_f1"] is None and not any(metrics["frames_skipped"].values())
    with np.load(direct / "map.npz") as a, np.load(out / "map.npz") as b:
        assert np.array_equal(a["origin"], b["origin"]) or np.allclose(a["origin"], b["origin"], rtol=0, atol=1e-12)
        assert a["log_odds"].shape == b["log_odds"].shape
        assert np.array_equal(a["probability"] > 0.65, b["probability"] > 0.65)
        np.testing.assert_allclose(b["log_odds"], a["log_odds"], rtol=0, atol=1e-9)


def test_measured_scans_with_a_truth_outline_get_figures_and_report(survey, tmp_path):
    """A probe file with plate.outline_mm gives measured scans a truth plate but no robot:
    `gwmap map` writes the scenario figure (EMAT poses, no planned path) and the report
    instead of failing on the missing robot path."""
    probe = PROBE.replace("plate: {thickness_mm: 10}", "plate: {thickness_mm: 10, outline_mm: [[0, 0], [320, 0], [320, 260], [0, 260]]}")
    assert "outline_mm" in probe
    source = write_source(survey, tmp_path, "npz")
    (tmp_path / "probe.yaml").write_text(probe)
    res = import_scans(source, tmp_path / "probe.yaml", tmp_path / "out", **_pose_args(survey, tmp_path, "csv"))
    assert main(["map", str(tmp_path / "out")]) == 0
    out = res.path.parent
    assert (out / "scenario.png").stat().st_size > 0 and (out / "map.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "![scenario](scenario.png)" in report
    assert json.loads((out / "metrics.json").read_text())["edge_f1"] is not None


@pytest.mark.parametrize("orient", ["npz", "npz-transposed", "mat"])
def test_fewer_times_than_frames_is_blamed_on_time_s(tmp_path, orient):
    """time_s shorter than ascans' frames names time_s and both counts, not ascans' shape."""
    from gwmap.importers.arrays import raw_from_fields

    n, m = 288, 100
    a = np.zeros((n, 2, m), np.float32)
    f = {"ascans": a if orient == "npz" else a.transpose(2, 1, 0), "time_s": np.arange(n - 5.0),
         "direction_deg": np.zeros(n - 5), "dt_s": 1e-7, "t0_s": 0.0}  # fmt: skip
    if orient == "npz":
        np.savez(tmp_path / "s.npz", **f)
        with pytest.raises(ImportDataError) as err:
            read_source(tmp_path / "s.npz")
    else:
        with pytest.raises(ImportDataError) as err:
            raw_from_fields(f, "s: ", source="s", prefer_transposed=orient == "mat")
    msg = str(err.value)
    assert "time_s has 283 values but ascans has 288 frames" in msg and "\n" not in msg, msg


@pytest.mark.parametrize("name, text, line", [
    ("ascans_minus.csv", "1,2,3\n4,5,6\n7,8\n9,10,11\n", "line 3 has 2 values but line 1 has 3"),
    ("ascans_minus.csv", "# card 7\r\n1,2,3\r\n\r\n4,5,6,7\r\n", "line 4 has 4 values but line 2 has 3"),
    ("ascans_minus.csv", "1,2,3\n4,x,6\n", "line 2, value 2: 'x' is not a number"),
    ("frames.csv", "time_s,direction_deg\n1,0\n\n2,0,3\n", "line 4 has 3 values but line 2 has 2"),
])  # fmt: skip
def test_a_ragged_csv_row_is_one_line_number_without_numpys_hint(tmp_path, name, text, line):
    from gwmap.importers.csvdir import read_matrix

    path = tmp_path / name
    path.write_text(text, newline="")
    with pytest.raises(ImportDataError) as err:
        read_table(path, ("time_s", "direction_deg")) if name == "frames.csv" else read_matrix(path)
    msg = str(err.value)
    assert line in msg and "usecols" not in msg and "row " not in msg.replace("every row", "") and "\n" not in msg, msg
