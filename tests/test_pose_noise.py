"""Pose noise (issue "maps that hold on any plate", item 5): the simulation sees the
true poses, scans.h5 records what the robot believes (true pose plus a seeded Gaussian
error per pose, shared by that pose's EMAT directions), and keeps the true poses in
``/sequence/true_pose``."""

import math

import h5py
import numpy as np
import pytest
import yaml

from gwmap.errors import ScenarioError
from gwmap.scans import read_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire, build_model
from gwmap.simulate.base import frame_plan, recorded_plan
from gwmap.simulate.executors import SerialExecutor

BASE = {
    "name": "pose-noise",
    "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [300, 0], [300, 200], [0, 200]]},
    "transducer": {"frequency_khz": 227, "directions_deg": [0, 90]},
    "robot": {"path_mm": [[100, 100], [200, 100]], "step_mm": 20},
    "simulation": {"model": "ray", "duration_us": 120, "ray_order": 1},
}
NOISE = {"position_mm": 2.0, "heading_deg": 1.5, "seed": 7}


def scenario(pose_noise=None, **robot):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    data["robot"].update(robot)
    if pose_noise is not None:
        data["robot"]["pose_noise"] = pose_noise
    return parse_scenario(yaml.safe_dump(data, sort_keys=False))


def wrap(a):
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("pose_noise")
    clean, noisy = scenario(), scenario(NOISE)
    acquire(clean, out / "clean.h5")
    acquire(noisy, out / "noisy.h5")
    return clean, noisy, out


def test_the_simulation_uses_the_true_poses_and_the_file_the_believed_ones(runs):
    clean, noisy, out = runs
    a, b = read_scans(out / "clean.h5"), read_scans(out / "noisy.h5")
    assert a.n_frames == b.n_frames == 12  # 6 poses x 2 directions
    # the waves saw the same plate from the same places: identical samples
    assert np.array_equal(a.samples, b.samples)
    # ... but the robot recorded other poses
    assert not np.allclose(a.poses, b.poses)
    true = frame_plan(noisy)
    np.testing.assert_array_equal(a.poses, true.poses)
    believed = np.array([[p.x, p.y, p.theta] for p, _ in noisy.frames(believed=True)])
    np.testing.assert_array_equal(b.poses, believed)
    # probe position and wave axis follow from the believed pose through the mount
    np.testing.assert_array_equal(b.probe_positions, b.poses[:, :2])
    dirs = np.tile(np.radians([0.0, 90.0]), 6)
    np.testing.assert_allclose(wrap(b.probe_angles - b.poses[:, 2] - dirs), 0.0, atol=1e-12)
    # the forward model of a noisy scenario holds the true plan
    model = build_model(noisy)
    np.testing.assert_array_equal(model.plan.poses, true.poses)
    np.testing.assert_array_equal(recorded_plan(noisy, model.plan).poses, believed)


def test_true_poses_are_kept_only_under_pose_noise(runs):
    _, noisy, out = runs
    with h5py.File(out / "noisy.h5", "r") as f:
        np.testing.assert_array_equal(f["sequence/true_pose"][()], frame_plan(noisy).poses)
        assert f["sequence/true_pose"].attrs["units"] == "m, m, rad"
    with h5py.File(out / "clean.h5", "r") as f:
        assert "true_pose" not in f["sequence"]


def test_the_directions_of_one_pose_share_its_error(runs):
    _, _, out = runs
    b = read_scans(out / "noisy.h5")
    with h5py.File(out / "noisy.h5", "r") as f:
        err = b.poses - f["sequence/true_pose"][()]
    np.testing.assert_array_equal(err[0::2], err[1::2])
    assert len({tuple(e) for e in err[0::2]}) == 6  # a fresh error at every pose


def test_the_error_has_the_requested_sigma():
    # 2001 poses: the sample standard deviation is within 4 standard errors
    # (1/sqrt(2 n) = 1.6 %) of sigma, the mean within 4 sigma / sqrt(n)
    sc = scenario({"position_mm": 3.0, "heading_deg": 2.0, "seed": 11}, step_mm=0.05)
    true = np.array([[p.x, p.y, p.theta] for p in sc.robot.poses()])
    believed = np.array([[p.x, p.y, p.theta] for p in sc.robot.believed_poses()])
    n = len(true)
    assert n == 2001
    err = believed - true
    sigma = np.array([3e-3, 3e-3, math.radians(2.0)])
    tol = 4 / math.sqrt(2 * n)
    np.testing.assert_allclose(err.std(axis=0, ddof=1) / sigma, 1.0, atol=tol)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_same_seed_same_poses_other_seed_other_poses():
    def believed(noise):
        return np.array([[p.x, p.y, p.theta] for p in scenario(noise).robot.believed_poses()])

    np.testing.assert_array_equal(believed(NOISE), believed(dict(NOISE)))
    assert not np.allclose(believed(NOISE), believed({**NOISE, "seed": 8}))
    # one sigma only: the other coordinates stay true
    only_heading = believed({"heading_deg": 1.0}) - believed(None)
    assert np.all(only_heading[:, :2] == 0) and np.any(only_heading[:, 2] != 0)


def test_zero_or_absent_noise_is_no_noise_and_hashes_as_before():
    clean = scenario()
    for noise in ({}, {"position_mm": 0, "heading_deg": 0, "seed": 5}):
        sc = scenario(noise)
        assert sc.robot.pose_noise is None
        assert sc.acquisition_hash == clean.acquisition_hash and sc.hash == clean.hash
    assert clean.robot.pose_noise is None


def test_the_acquisition_hash_follows_pose_noise():
    variants = (None, NOISE, {**NOISE, "seed": 8}, {**NOISE, "position_mm": 2.5}, {**NOISE, "heading_deg": 0})
    assert len({scenario(v).acquisition_hash for v in variants}) == len(variants)


def test_resume_and_interruption_keep_the_same_poses(tmp_path, runs):
    """Noise is drawn for the whole plan up front: a run stopped after 5 frames and
    resumed on 2 threads records the same poses as one uninterrupted serial run."""
    _, noisy, out = runs

    class Stop(Exception):
        pass

    def stop_at_5(done, total):
        if done == 5:
            raise Stop

    with pytest.raises(Stop):
        acquire(noisy, tmp_path / "scans.h5", progress=stop_at_5)
    with h5py.File(tmp_path / "scans.h5", "r") as f:
        assert f["sequence/true_pose"].shape == (5, 3)
    acquire(noisy, tmp_path / "scans.h5", resume=True, executor=SerialExecutor(threads=2))
    a, b = read_scans(out / "noisy.h5"), read_scans(tmp_path / "scans.h5")
    for name in ("samples", "poses", "probe_positions", "probe_angles", "frame_index"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    with h5py.File(out / "noisy.h5", "r") as fa, h5py.File(tmp_path / "scans.h5", "r") as fb:
        np.testing.assert_array_equal(fa["sequence/true_pose"][()], fb["sequence/true_pose"][()])


@pytest.mark.parametrize("key, value", [
    ("position_mm", -1), ("heading_deg", -0.5), ("seed", -1), ("position_mm", math.nan),
    ("heading_deg", math.inf), ("seed", 1.5), ("position_mm", True), ("position_m", 1),
])
def test_bad_pose_noise_names_the_field(key, value):
    with pytest.raises(ScenarioError) as info:
        scenario({key: value})
    msg = str(info.value)
    assert f"robot.pose_noise.{key}" in msg and "\n" not in msg


def test_pose_noise_must_be_a_mapping():
    with pytest.raises(ScenarioError, match="robot.pose_noise"):
        scenario(3)
