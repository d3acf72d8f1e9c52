"""Scale and durability (issue 6): a run killed with SIGKILL resumes without losing or
duplicating a scan and gives the same map as an uninterrupted run; the Dask and the
process-pool executors give the same bits as the serial one."""

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from gwmap.export import read_npz
from gwmap.scans import read_scans
from gwmap.scenario import parse_scenario

SCENARIO = """
name: durability
plate: {thickness_mm: 10, outline_mm: [[0, 0], [260, 0], [260, 200], [0, 200]]}
transducer: {frequency_khz: 227, directions_deg: [0, 90]}
robot: {path_mm: [[90, 90], [170, 90]], step_mm: 4}
simulation: {duration_us: 120, cell_mm: 2}
"""


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    from gwmap.pipeline import run

    out = tmp_path_factory.mktemp("uninterrupted")
    run(parse_scenario(SCENARIO), out, figures=False)
    return out


def _same_run(a, b):
    sa, sb = read_scans(a / "scans.h5"), read_scans(b / "scans.h5")
    assert np.array_equal(sa.frame_index, np.arange(sa.n_frames))
    assert np.array_equal(sa.frame_index, sb.frame_index)
    assert np.array_equal(sa.samples, sb.samples)
    ma, mb = read_npz(a / "map.npz"), read_npz(b / "map.npz")
    assert np.array_equal(ma.log_odds, mb.log_odds)


@pytest.mark.slow
def test_kill_9_then_resume_loses_and_duplicates_nothing(tmp_path, reference_run):
    (tmp_path / "s.yaml").write_text(SCENARIO)
    child = textwrap.dedent(f"""
        import sys
        from gwmap.scenario import load_scenario
        from gwmap.simulate.acquire import acquire
        def progress(done, total):
            print(done, flush=True)
        acquire(load_scenario({str(tmp_path / 's.yaml')!r}), {str(tmp_path / 'scans.h5')!r}, progress=progress)
    """)
    killed_at = None
    with subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True) as proc:
        for line in proc.stdout:
            if int(line) >= 5:
                proc.send_signal(signal.SIGKILL)
                killed_at = int(line)
                break
        proc.wait(timeout=60)
    assert killed_at is not None and proc.returncode == -signal.SIGKILL
    partial = read_scans(tmp_path / "scans.h5")
    assert killed_at <= partial.n_frames < 42
    from gwmap.pipeline import run

    metrics, acq = run(parse_scenario(SCENARIO), tmp_path, resume=True, figures=False)
    assert acq.n_skipped == partial.n_frames and acq.n_skipped + acq.n_done == acq.n_frames
    _same_run(tmp_path, reference_run)


@pytest.mark.slow
@pytest.mark.parametrize("workers, threads", [(2, 1), (1, 2), (2, 2), ("here", 2)])
def test_process_pool_and_threads_give_the_same_bits(tmp_path, reference_run, workers, threads):
    """Worker processes x frames at once on threads (and the set-up's reference shots
    split over all those cores) change where the work runs, not the bits."""
    from gwmap.pipeline import run
    from gwmap.simulate.executors import ProcessExecutor, SerialExecutor

    ex = SerialExecutor(threads) if workers == "here" else ProcessExecutor(workers, threads)
    run(parse_scenario(SCENARIO), tmp_path, executor=ex, figures=False)
    _same_run(tmp_path, reference_run)


def test_default_layout_is_the_faster_one_per_model():
    """make_executor's default (benchmarks/bench_executors.py on 2 cores): full-wave
    frames as threads of one process, ray frames (GIL-bound NumPy) in processes."""
    from gwmap.simulate.executors import ProcessExecutor, SerialExecutor, default_workers, make_executor

    fd = make_executor(model="fdtd")
    assert isinstance(fd, SerialExecutor) and fd.threads == default_workers()
    ray = make_executor(model="ray")
    assert ray.threads == 1 and ray.workers == default_workers()
    assert isinstance(ray, ProcessExecutor if default_workers() > 1 else SerialExecutor)
    explicit = make_executor(workers=2, threads=1, model="fdtd")
    assert isinstance(explicit, ProcessExecutor) and (explicit.workers, explicit.threads) == (2, 1)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_bits(tmp_path, reference_run):
    distributed = pytest.importorskip("distributed")
    from gwmap.pipeline import run
    from gwmap.simulate.executors import DaskExecutor

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        try:
            run(parse_scenario(SCENARIO), tmp_path, executor=ex, figures=False)
        finally:
            ex.close()
    _same_run(tmp_path, reference_run)


def test_resume_refuses_a_changed_scenario(tmp_path):
    from gwmap.errors import GwmapError
    from gwmap.simulate.acquire import acquire

    sc = parse_scenario(SCENARIO.replace("step_mm: 4", "step_mm: 40"))
    acquire(sc, tmp_path / "scans.h5")
    changed = parse_scenario(SCENARIO.replace("step_mm: 4", "step_mm: 40").replace("seed", "seed").replace("cell_mm: 2", "cell_mm: 2, seed: 5"))
    with pytest.raises(GwmapError, match="resume"):
        acquire(changed, tmp_path / "scans.h5", resume=True)
    assert os.path.exists(tmp_path / "run.json")


def test_resume_accepts_new_mapping_settings(tmp_path):
    """The scans do not depend on the mapping section, so resuming with other mapping
    settings (or a changed default) continues the file; the acquisition hash says so."""
    from gwmap.simulate.acquire import acquire

    base = SCENARIO.replace("step_mm: 4", "step_mm: 40")
    sc = parse_scenario(base)
    acquire(sc, tmp_path / "scans.h5")
    other = parse_scenario(base + "mapping: {resolution_mm: 3, sensor_model: paper}\n")
    assert other.hash != sc.hash and other.acquisition_hash == sc.acquisition_hash
    res = acquire(other, tmp_path / "scans.h5", resume=True)
    assert res.n_skipped == res.n_frames and res.n_done == 0


RAY = """
name: outputs
plate: {thickness_mm: 10, outline_mm: [[0, 0], [260, 0], [260, 200], [0, 200]]}
transducer: {frequency_khz: 227, directions_deg: [0, 90]}
robot: {path_mm: [[90, 90], [170, 90]], step_mm: 20}
simulation: {model: ray, duration_us: 120}
"""


class _StopAfter:
    """A serial executor that is interrupted (Ctrl-C) after ``n`` frames."""

    name, workers, threads, local_cores = "serial", 1, 1, 1

    def __init__(self, n):
        self.n = n

    def map_frames(self, model, frames):
        for i, k in enumerate(frames):
            if i == self.n:
                raise KeyboardInterrupt
            yield k, model.frame(k)

    def close(self):
        pass


def test_an_interrupted_overwrite_leaves_no_map_of_the_replaced_scans(tmp_path):
    """`gwmap run --overwrite` on a finished folder, interrupted after 2 frames: the old map,
    metrics and report are gone as soon as the new scans.h5 replaced the old one (they
    described it), the user's notes.txt stays; an excitation's partial file that is
    replaced clears nothing, and a resume leaves what it finds."""
    from gwmap.derived import MAP_OUTPUTS
    from gwmap.pipeline import run
    from gwmap.simulate.acquire import acquire_excitation

    sc = parse_scenario(RAY)
    run(sc, tmp_path, figures=False)
    made = {n for n in MAP_OUTPUTS if (tmp_path / n).exists()}
    assert {"map.npz", "metrics.json", "map.yaml", "map.pgm"} <= made
    (tmp_path / "notes.txt").write_text("mine")
    # an explore run's extras describe those scans too; a pose log of the same name is the user's
    from gwmap.explore.outputs import path_csv

    (tmp_path / "path.csv").write_text(path_csv([[0.1, 0.2, 0.0]], [0.0]))
    (tmp_path / "explore.png").write_bytes(b"png")
    partial = tmp_path / ".scans.SH0.partial.h5"
    for _ in range(2):  # created, then replaced: a partial file is not the folder's scans
        acquire_excitation(sc, partial, overwrite=True)
    assert all((tmp_path / n).exists() for n in made)
    with pytest.raises(KeyboardInterrupt):
        run(sc, tmp_path, executor=_StopAfter(2), overwrite=True, figures=False)
    assert [n for n in MAP_OUTPUTS if (tmp_path / n).exists()] == []
    assert not (tmp_path / "path.csv").exists() and not (tmp_path / "explore.png").exists()
    assert read_scans(tmp_path / "scans.h5").n_frames == 2
    assert (tmp_path / "notes.txt").read_text() == "mine" and (tmp_path / "run.json").is_file()
    (tmp_path / "map.npz").write_bytes(b"not gwmap's")  # whatever a resume finds, it does not remove
    with pytest.raises(KeyboardInterrupt):
        run(sc, tmp_path, executor=_StopAfter(1), resume=True, figures=False)
    assert (tmp_path / "map.npz").read_bytes() == b"not gwmap's"


def test_a_user_file_named_like_an_explore_output_is_kept(tmp_path):
    """A pose log the user named path.csv is not gwmap's ``path.csv``: a replacement of the
    folder's scans leaves it; gwmap's own one goes."""
    from gwmap.derived import remove_map_outputs
    from gwmap.explore.outputs import path_csv

    (tmp_path / "path.csv").write_text("time_s,x_mm,y_mm,heading_deg\n0,1,2,3\n")
    assert remove_map_outputs(tmp_path) == ((), ())
    assert (tmp_path / "path.csv").is_file()
    (tmp_path / "path.csv").write_text(path_csv([[0.1, 0.2, 0.0]], [0.0]))
    assert remove_map_outputs(tmp_path) == (("path.csv",), ())
