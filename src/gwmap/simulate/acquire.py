"""Acquisition: every frame of a scenario through a forward model into scans.h5.

Frames are written in frame order as they finish, each durable before it is
reported, so a killed run loses at most the frames in flight, and ``resume``
continues from the last committed frame (refusing when the scenario changed).

The forward model simulates the true poses; the scan file records what the robot
believes (true pose plus ``robot.pose_noise``, one error per pose, drawn for the
whole plan from its seed). Under pose noise the true poses are kept beside them as
the optional dataset ``/sequence/true_pose`` (n_frames, 3) for evaluation.
"""

from contextlib import closing
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
import json
from pathlib import Path
import socket
import time

import h5py
import numpy as np

from .. import __version__
from ..derived import remove_map_outputs
from ..errors import ScanFileError
from ..io import atomic_write_text
from ..scans import ScanWriter, add_excitation, excitation_names
from .base import recorded_plan
from .executors import SerialExecutor, default_workers
from .registry import get_model

__all__ = ["acquire", "acquire_excitation", "AcquisitionResult", "build_model"]


@dataclass(frozen=True)
class AcquisitionResult:
    """What an acquisition did."""

    path: Path
    n_frames: int
    n_done: int
    n_skipped: int
    wall_time: float
    model: str
    executor: str
    excitation_times: dict = field(default_factory=dict)


def build_model(scenario, threads=1):
    """The scenario's forward model, set up (grids, references, calibration).

    ``threads`` may speed up the set-up (the full-wave reference shots); the
    model does not depend on it.
    """
    return get_model(scenario.simulation.model)(scenario, threads=threads)


def acquire(scenario, path, *, executor=None, resume=False, overwrite=False, progress=None, model=None,
            scenario_copy=None) -> AcquisitionResult:  # fmt: skip
    """Simulate every frame of ``scenario`` into the scan file ``path``, once per excitation.

    The primary excitation (``transducer.excitations[0]``) is the file's own scan set;
    each further one is simulated into a partial file beside it (resumable like the
    primary) and then stored as ``/excitations/<name>`` (:func:`gwmap.scans.add_excitation`).
    The frames of every excitation are the same poses and directions in the same
    order (``frame_index``). Parameters as :func:`acquire_excitation`; ``model`` is
    the primary excitation's model.

    Returns
    -------
    AcquisitionResult  over every excitation; ``excitation_times`` [s] per excitation name
    """
    path = Path(path)
    excitations = scenario.transducer.excitations or (None,)
    if len(excitations) == 1:
        return acquire_excitation(scenario, path, executor=executor, resume=resume, overwrite=overwrite,
                                  progress=progress, model=model, scenario_copy=scenario_copy,
                                  clear_outputs=True)  # fmt: skip
    names = [e.name for e in excitations]
    extra = {"excitation": names[0], "excitations": json.dumps(names)}
    first = acquire_excitation(scenario.for_excitation(0), path, executor=executor, resume=resume, overwrite=overwrite,
                               progress=progress, model=model, scenario_copy=scenario_copy, extra_metadata=extra,
                               clear_outputs=True)  # fmt: skip
    times, done, skipped = {names[0]: first.wall_time}, first.n_done, first.n_skipped
    stored = set(excitation_names(path))
    for k in range(1, len(excitations)):
        name = names[k]
        if resume and name in stored:
            skipped += first.n_frames
            continue
        partial = path.with_name(f".{path.stem}.{name}.partial{path.suffix}")
        res = acquire_excitation(scenario.for_excitation(k), partial, executor=executor,
                                 resume=resume and partial.exists(), overwrite=True, progress=progress,
                                 extra_metadata={"excitation": name, "excitations": json.dumps(names)})  # fmt: skip
        add_excitation(path, name, partial)
        partial.unlink()
        times[name] = res.wall_time
        done, skipped = done + res.n_done, skipped + res.n_skipped
    return AcquisitionResult(path, first.n_frames * len(excitations), done, skipped, sum(times.values()), first.model,
                             first.executor, times)  # fmt: skip


def acquire_excitation(scenario, path, *, executor=None, resume=False, overwrite=False, progress=None, model=None,
                       scenario_copy=None, extra_metadata=None, clear_outputs=False) -> AcquisitionResult:  # fmt: skip
    """Simulate every frame of ``scenario``'s primary excitation into the scan file ``path``.

    Parameters
    ----------
    scenario : Scenario
    path : path of scans.h5
    executor : SerialExecutor, ProcessExecutor or DaskExecutor (default serial)
    resume : bool  continue an interrupted file
    overwrite : bool  replace an existing file (otherwise refuse)
    progress : callable(done, total) or None
    model : a prepared forward model (built from the scenario when None)
    scenario_copy : path or None
        Where to write the scenario text, once the scan file is known to accept it
        (so a refused resume leaves the folder's scenario.yaml untouched).
    extra_metadata : dict or None  added to the header's ``/metadata`` (the excitation's name)
    clear_outputs : bool  when this replaces an existing ``path`` (``overwrite``), remove the map
        outputs beside it, which describe the replaced scans (:mod:`gwmap.derived`; the
        folder's own scan file only, not an excitation's partial one)
    """
    path = Path(path)
    executor = executor or SerialExecutor()
    t_start = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    # the set-up shots' row-block threads spin at a barrier: never more than the cores
    model = model or build_model(scenario, threads=min(getattr(executor, "local_cores", 1), default_workers()))
    header = model.header()
    if extra_metadata:
        header = replace(header, metadata={**header.metadata, **extra_metadata})
    if resume and path.exists():
        writer = ScanWriter.open_append(path, header)
    else:
        if path.exists() and not overwrite:
            raise ScanFileError(f"{path} already exists; pass --resume to continue it, --overwrite to replace it, or choose another --out")
        replacing = path.exists()
        writer = ScanWriter.create(path, header, overwrite=overwrite)  # replaced atomically and durably
        if replacing and clear_outputs:  # an interrupted run must not leave the old map beside new scans
            remove_map_outputs(path.parent)
    if scenario_copy is not None:
        try:
            atomic_write_text(scenario_copy, scenario.source_text)
        except Exception:
            writer.close()
            raise
    n = model.n_frames
    start = writer.n_frames
    if start > n:
        writer.close()
        raise ScanFileError(f"{path} holds {start} frames but the scenario has {n}; start a new --out")
    done = 0
    try:
        if progress:
            progress(start, n)
        buffer = {}
        nxt = start
        plan = recorded_plan(model.scenario, model.plan)  # what the robot believes
        # closing: a failed write stops the executor's queued frames at once
        with closing(executor.map_frames(model, range(start, n))) as frames:
            for k, samples in frames:
                buffer[k] = samples
                while nxt in buffer:
                    writer.append(
                        buffer.pop(nxt),
                        plan.poses[nxt],
                        plan.positions[nxt],
                        plan.angles[nxt],
                        frame_index=nxt,
                        reference_index=model.reference_index(nxt),
                    )
                    nxt += 1
                    done += 1
                    if progress:
                        progress(start + done, n)
    finally:
        writer.close()
        if model.scenario.robot.pose_noise is not None:
            _record_true_poses(path, model.plan.poses, writer.n_frames)
        _write_provenance(path.parent / "run.json", scenario, model, executor, started, start, done, n)
    return AcquisitionResult(path, n, done, start, time.perf_counter() - t_start, model.name, executor.name)


TRUE_POSE = "sequence/true_pose"


def _record_true_poses(path, poses, n):
    """Keep the true poses of frames 0..n-1 as ``/sequence/true_pose`` (n, 3) [m, m, rad].

    Written after the writer closed (the scans layout does not know the dataset;
    readers ignore it), and rewritten to the committed length on every run, so a
    resumed file ends with one row per committed frame.
    """
    rows = np.asarray(poses, dtype=np.float64)[: int(n)]
    try:
        with h5py.File(path, "r+") as f:
            ds = f.get(TRUE_POSE)
            if ds is None:
                ds = f.create_dataset(TRUE_POSE, shape=(0, 3), maxshape=(None, 3), chunks=(256, 3), dtype=np.float64)
                ds.attrs["units"] = "m, m, rad"
                ds.attrs["description"] = "true robot pose of each frame (simulated); /sequence/pose is the believed one"
            ds.resize(len(rows), axis=0)
            ds[...] = rows
    except OSError as exc:
        raise ScanFileError(f"{path}: could not record the true poses ({exc}); "
                            "the committed frames are kept; run again with --resume to record them") from None


def _write_provenance(path, scenario, model, executor, started, skipped, done, total):
    """run.json: what produced the scans in this folder (written even when interrupted)."""
    record = {
        "gwmap_version": __version__,
        "scenario": scenario.name,
        "scenario_hash": scenario.hash,
        "seed": int(scenario.simulation.seed),
        "model": model.name,
        "executor": executor.name,
        "workers": getattr(executor, "workers", 1),
        "threads_per_worker": getattr(executor, "threads", 1),
        "host": socket.gethostname(),
        "started": started,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "n_frames": int(total),
        "n_done": int(done),
        "n_skipped": int(skipped),
        "complete": bool(skipped + done == total),
    }
    noise = scenario.robot.pose_noise
    if noise is not None:
        record["pose_noise"] = {"position_m": noise.position, "heading_rad": noise.heading, "seed": int(noise.seed),
                                "true_poses": "/" + TRUE_POSE}
    atomic_write_text(path, json.dumps(record, indent=2) + "\n")
