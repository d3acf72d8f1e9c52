"""Ranging and estimation on a thread pool: the blocks of frames run concurrently, and the
estimates are those of the serial loop bit for bit whatever the number of threads."""

import dataclasses
import json
import threading

import numpy as np
import pytest

import gwmap.ranging
from gwmap.estimation import _in_order, delays, estimate_echoes, sides
from gwmap.probe import ProbePhysics
from gwmap.scans import read_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire

#: a small plate with a hole, looped round by the robot (ray model): echoes on both
#: sides, off the axis (delays, phantoms) and past the hole
SCENARIO = {
    "name": "parallel",
    "material": {"density_kg_m3": 7900, "longitudinal_velocity_m_s": 5900, "shear_velocity_m_s": 3200},
    "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [400, 0], [400, 360], [0, 360]],
              "holes_mm": [[[170, 150], [230, 150], [230, 210], [170, 210]]]},
    "transducer": {"mode": "SH1", "frequency_khz": 227, "cycles": 7, "magnet_rows": 6, "aperture_mm": 20,
                   "receiver_offset_mm": 40, "directions_deg": [0, 60, 120]},
    "robot": {"path_mm": [[80, 80], [320, 80], [320, 280], [80, 280]], "step_mm": 20, "heading": "along_path"},
    "simulation": {"model": "ray", "duration_us": "auto", "noise_snr_db": None, "seed": 0},
    "mapping": {"resolution_mm": 4},
}  # fmt: skip
#: frames per block here: many blocks, several in flight on every thread
SMALL_BLOCK = 16


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    sc = parse_scenario(json.dumps(SCENARIO))  # JSON is YAML
    path = tmp_path_factory.mktemp("parallel") / "scans.h5"
    acquire(sc, path)
    scans = read_scans(path)
    return sc, scans, ProbePhysics.from_header(scans.header, sc.transducer)


def _arrays(est):
    e = est.echoes
    return {"frame": e.frame, "side": e.side, "range": e.range, "amplitude": e.amplitude, "order": e.order,
            "delay": est.delay, "corrected": est.corrected, "motion_window": est.motion_window, "window": est.window,
            "mapped": est.mapped, "on_axis": est.on_axis, "weight": est.weight}  # fmt: skip


def _same(a, b):
    for key in a:
        assert a[key].dtype == b[key].dtype, key
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key


def _without_some_references(scans):
    """Every third frame without its reference: the other subtraction path, the dead-zone
    blanking and the direct wave's own peak as the scale."""
    ri = np.array(scans.reference_index, copy=True)
    ri[::3] = -1
    return dataclasses.replace(scans, reference_index=ri)


@pytest.mark.parametrize("ranging", ["dispersion", "envelope"])
@pytest.mark.parametrize("references", ["all", "some"])
def test_estimates_are_the_serial_bits_on_any_number_of_threads(survey, monkeypatch, ranging, references):
    """threads=1 (the loop), 2 and 3 (blocks in flight on each) give the same arrays, bit
    for bit; ``envelope`` also ranges a second (dispersion) block for the delays."""
    sc, scans, probe = survey
    if references == "some":
        scans = _without_some_references(scans)
    monkeypatch.setattr(gwmap.ranging, "BLOCK", SMALL_BLOCK)
    mp = dataclasses.replace(sc.mapping, ranging=ranging)
    serial = estimate_echoes(scans, probe, mp, threads=1)
    assert scans.n_frames > 5 * SMALL_BLOCK
    a = _arrays(serial)
    assert len(serial) > 100 and np.any(np.isfinite(serial.delay)) and np.any(np.isfinite(serial.on_axis))
    assert np.all(np.diff(serial.echoes.frame) >= 0)  # in frame order, blocks in order
    for threads in (2, 3):
        _same(a, _arrays(estimate_echoes(scans, probe, mp, threads=threads)))


def test_default_threads_and_more_threads_than_blocks(survey, monkeypatch):
    """None (one per CPU) and more threads than blocks (capped) give the serial bits too."""
    sc, scans, probe = survey
    monkeypatch.setattr(gwmap.ranging, "BLOCK", 4 * SMALL_BLOCK)
    serial = _arrays(estimate_echoes(scans, probe, sc.mapping, threads=1))
    _same(serial, _arrays(estimate_echoes(scans, probe, sc.mapping)))
    _same(serial, _arrays(estimate_echoes(scans, probe, sc.mapping, threads=64)))
    with pytest.raises(ValueError):
        estimate_echoes(scans, probe, sc.mapping, threads=0)


def test_no_frames(survey):
    sc, scans, probe = survey
    est = estimate_echoes(scans.frames(np.zeros(0, np.int64)), probe, sc.mapping, threads=2)
    assert len(est) == 0 and est.on_axis.shape == (0, 2)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_in_order_keeps_the_order_and_at_most_threads_plus_one_ahead(threads):
    """Results come in item order; when item k is taken, at most k + threads + 1 items
    have started (a block's signals are not held for many blocks ahead)."""
    started, lock = [], threading.Lock()

    def work(i):
        with lock:
            started.append(i)
        return i * i

    out = []
    for k, v in enumerate(_in_order(work, range(40), threads)):
        with lock:
            assert len(started) <= k + threads + 1
        out.append(v)
    assert out == [i * i for i in range(40)]


def test_in_order_raises_the_work_error():
    def work(i):
        if i == 5:
            raise RuntimeError("block 5")
        return i

    with pytest.raises(RuntimeError, match="block 5"):
        list(_in_order(work, range(20), 2))


def test_the_compiled_loops_of_a_block_release_the_gil():
    """The blocks run concurrently only if every compiled loop of the per-block work
    releases the GIL (numpy's FFT and BLAS already do)."""
    kernels = [gwmap.ranging._minus_references, gwmap.ranging._cancel, gwmap.ranging._pick_block,
               gwmap.ranging._pick_channel, gwmap.ranging._find_peaks, gwmap.ranging._interp_index,
               delays._lag_search, sides._phantoms, sides._shifted]  # fmt: skip
    for k in kernels:
        assert k.targetoptions.get("nogil") is True, k.py_func.__name__
