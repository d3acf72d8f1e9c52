"""``gwmap calibrate``: chain delay, velocities and receiver balance from a scan file's own shots.

Plant and recover on ray-model scans (gwmap.simulate.rays): the ray model's direct wave
is the EMAT's exact line-to-line field (the rows' boundaries as line sources, the exact
2-D Green's function -i/4 H0^(2)(k r) of the SH_n plate equation), and its own chain
delay is calibrated on a one-way pulse at 0.2 m with the ranger's estimator
(gwmap.simulate.calibration): that delay plus what a test plants is the truth. A chain
delay is planted as a time shift of every A-scan and reference (a phase e^{-i w delta},
between samples), a receiver imbalance as a complex factor b on the plus channel's
positive-frequency spectrum (its analytic signal). SH_n dispersion: Graff, *Wave Motion
in Elastic Solids* (1975) sec. 8.1; pseudo pulse-echo paths 2 D -+ s: DESIGN.md section 3.
"""

from contextlib import redirect_stderr, redirect_stdout
from dataclasses import replace
import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

import gwmap.cli.calibrate  # noqa: F401  (registers the command until gwmap.cli imports it)
from gwmap import cli
from gwmap.calibrate import calibrate_file, calibrate_scans, select_frames
from gwmap.errors import GwmapError, ScanFileError
from gwmap.physics import group_velocity, wavelength
from gwmap.probe import ProbePhysics
from gwmap.probe_file import parse_probe
from gwmap.ranging import RangingConfig, range_scans
from gwmap.scans import ScanSet, read_header, read_scans, update_metadata, write_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.rays import RayModel

DELAY = 0.37e-6  # planted chain delay [s]: 1.34 samples of the ray model's dt
BALANCE = 1.1 * np.exp(1j * math.radians(20.0))  # planted plus-channel factor: 10 % and 20 deg


def _scenario(name, outline, path, directions, duration_us, rows=6, holes=(), model="ray", heading=180):
    data = {
        "name": name,
        "plate": {"thickness_mm": 10, "outline_mm": outline, "holes_mm": list(holes)},
        "transducer": {"frequency_khz": 227, "directions_deg": directions, "magnet_rows": rows},
        "robot": {"path_mm": path, "step_mm": 40, "heading": heading},
        "simulation": {"model": model, "duration_us": duration_us},
    }
    return parse_scenario(json.dumps(data))


def _simulate(scenario):
    model = RayModel(scenario)
    plan = model.plan
    frames = np.stack([model.frame(k) for k in range(model.n_frames)])
    ri = np.array([model.reference_index(k) for k in range(model.n_frames)], np.int32)
    return ScanSet(model.header(), frames, plan.poses, plan.positions, plan.angles, ri, np.arange(model.n_frames))


@pytest.fixture(scope="module")
def edge_scans():
    """1 x 1 m plate; the EMAT at x = 120 mm, heading 180 deg, its plus receiver facing the
    edge x = 0 (D = 120 mm) in all 3 frames; every other edge is out of the window."""
    return _simulate(_scenario("edge", [[0, 0], [1000, 0], [1000, 1000], [0, 1000]], [[120, 420], [120, 500]], [0], 260))


@pytest.fixture(scope="module")
def box_scans():
    """A 400 x 300 mm plate with a square hole, 6 frames in two directions (echoes on both sides)."""
    return _simulate(_scenario("box", [[0, 0], [400, 0], [400, 300], [0, 300]], [[120, 100], [200, 100]], [0, 90],
                               300, holes=[[[250, 180], [300, 180], [300, 230], [250, 230]]]))  # fmt: skip


def _plant(x, dt, delay, balance):
    """A-scans (..., 2, n) sampled every dt [s], delayed by ``delay`` [s], with the plus channel
    times ``balance`` (its positive-frequency spectrum)."""
    x = np.asarray(x, float)
    n = x.shape[-1]
    nfft = 4 * n
    f = np.fft.rfftfreq(nfft, dt)
    X = np.fft.rfft(x, nfft, axis=-1) * np.exp(-2j * np.pi * f * delay)
    X[..., 1, :] *= balance
    return np.fft.irfft(X, nfft, axis=-1)[..., :n].astype(np.float32)


def _planted(scans, delay=DELAY, balance=BALANCE, **meta):
    """``scans`` as a chain with ``delay`` and ``balance`` records them, the metadata changed by ``meta``
    (the calibration delays removed: a measured file has none)."""
    h = scans.header
    metadata = {k: v for k, v in h.metadata.items() if not k.startswith("calibration_delay")}
    gv = meta.pop("group_velocity", h.group_velocity)
    refs = _plant(h.references, h.dt, delay, balance)
    header = replace(h, references=refs, metadata={**metadata, **meta}, group_velocity=gv)
    return replace(scans, header=header, samples=_plant(scans.samples, h.dt, delay, balance))


def _file(tmp_path, scans, name="run"):
    d = tmp_path / name
    d.mkdir()
    write_scans(d / "scans.h5", scans)
    return d


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _invoke(*args):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


# --- the references alone --------------------------------------------------------------------


@pytest.mark.parametrize("claim", [1.0, 1.01])
def test_references_recover_delay_balance_and_shear_velocity(edge_scans, claim):
    """From the references alone: a planted delay of 0.37 us within 0.05 us of the truth
    (the ray model's own delay plus it), the 10 % / 20 deg imbalance within 1 % / 1 deg, and
    c_T within 0.1 % even when the file claims it 1 % high. The model is the ray model's
    own direct wave, so only float32 rounding limits the fit (measured: 1e-9 us, 1e-9,
    1e-6 deg, 1e-5 m/s); a wrong c_T left in the model would bias the delay by ~0.05 us."""
    truth = edge_scans.header.metadata["calibration_delay_s"] + DELAY
    truth_env = edge_scans.header.metadata["calibration_delay_envelope_s"] + DELAY
    scans = _planted(edge_scans, shear_velocity_m_s=3200.0 * claim)
    cal = calibrate_scans(scans.header)
    assert abs(cal.chain_delay - truth) < 0.05e-6, (cal.chain_delay - truth) * 1e6
    assert abs(cal.chain_delay_envelope - truth_env) < 0.05e-6, (cal.chain_delay_envelope - truth_env) * 1e6
    assert abs(cal.channel_gain / abs(BALANCE) - 1) < 0.01, cal.channel_gain
    assert abs(math.degrees(cal.channel_phase) - 20.0) < 1.0, math.degrees(cal.channel_phase)
    assert abs(cal.shear_velocity / 3200.0 - 1) < 1e-3, cal.shear_velocity
    assert cal.shear_velocity_claimed == 3200.0 * claim
    # every stated uncertainty is finite and positive
    for v in (cal.chain_delay_sigma, cal.shear_velocity_sigma, cal.channel_gain_sigma, cal.channel_phase_sigma):
        assert math.isfinite(v) and v > 0


def test_a_one_percent_velocity_error_is_measured_and_warned_about(edge_scans):
    """The file claims c_T 1 % high: the calibration measures the 1 % (within 0.1 %) and
    says so in one warning line when asked to warn beyond 0.5 %; at the default 2 % it
    does not, and a 3 % claim warns at the default."""
    cal = calibrate_scans(_planted(edge_scans, shear_velocity_m_s=3232.0).header, warn_fraction=0.005)
    assert abs((cal.shear_velocity_claimed / cal.shear_velocity - 1) - 0.01) < 1e-3
    lines = [w for w in cal.warnings if "shear velocity" in w]
    # measured against claimed: 3200 / 3232 - 1 = -0.99 %
    assert len(lines) == 1 and "\n" not in lines[0] and "-0.99 %" in lines[0], lines
    assert not calibrate_scans(_planted(edge_scans, shear_velocity_m_s=3232.0).header).warnings
    assert any("shear velocity" in w for w in calibrate_scans(_planted(edge_scans, shear_velocity_m_s=3296.0).header).warnings)


def test_a_one_percent_error_with_the_default_period_is_recovered(edge_scans, tmp_path):
    """A probe file without transducer.period_mm and c_T 1 % high: the import writes the
    wavelength at the guessed c_T as period_m (2 % long) with period_matched. The magnets
    are matched to the plate (the scans were made so), so the fit re-matches the period at
    the c_T it fits: c_T within 0.1 % and the true period written back (a period held at
    the guess gave 3229.95 +- 0.31 m/s). A period the probe file gives is kept."""
    truth_period = edge_scans.header.metadata["period_m"]
    guess = wavelength("SH1", 227e3, 0.01, 3232.0)
    assert abs(guess / truth_period - 1) > 0.015  # the guess is far off
    d = _file(tmp_path, _planted(edge_scans, shear_velocity_m_s=3232.0, period_m=guess, period_matched=True))
    cal = calibrate_file(d / "scans.h5")
    assert abs(cal.shear_velocity / 3200.0 - 1) < 1e-3, cal.shear_velocity
    meta = read_header(d / "scans.h5").metadata
    assert meta["period_m"] == pytest.approx(truth_period, rel=1e-4)
    assert meta["uncalibrated_period_m"] == guess and meta["period_matched"] is True
    # an MFMC round trip carries every key calibrate writes (gwmap.importers.assemble)
    from gwmap.importers.assemble import CALIBRATED_KEYS

    written = {k for k in cal.metadata() if not k.startswith("calibration_")}
    assert written <= set(CALIBRATED_KEYS) | {"period_m", "uncalibrated_period_m"}, written
    kept = calibrate_scans(_planted(edge_scans, period_matched=False).header)
    assert kept.period is None and "period_m" not in kept.metadata()
    # mapping's EMAT follows the re-matched period, not the probe file's guess
    tr = parse_scenario(edge_scans.header.scenario_yaml).transducer
    emat = ProbePhysics.from_header(read_header(d / "scans.h5"), tr).emat
    assert emat.period == meta["period_m"]


def test_a_probe_file_without_period_says_the_period_is_matched():
    text = "plate: {thickness_mm: 10}\ntransducer: {frequency_khz: 227%s}"
    assert parse_probe(text % "").header_metadata()["period_matched"] is True
    assert parse_probe(text % ", period_mm: 20").header_metadata()["period_matched"] is False


def test_a_wrong_group_velocity_claim_is_replaced_and_warned_about(edge_scans):
    """/probe group_velocity 3 % high with the right c_T: the SH1 physics of the measured
    c_T and the thickness replaces it (exact to 1e-4 %), with a warning."""
    cg = group_velocity("SH1", 227e3, 0.01, 3200.0)
    cal = calibrate_scans(_planted(edge_scans, group_velocity=1.03 * cg).header)
    assert abs(cal.group_velocity / cg - 1) < 1e-6
    assert any("group velocity" in w for w in cal.warnings)


def test_odd_rows_mirror_the_direct_wave_and_read_as_balanced():
    """With an odd number of magnet rows the row weights (+1, -2, ..., -1) are odd about the
    centre, so the direct wave at +s is minus the one at -s: balanced receivers still come
    out as gain 1, phase 0 (not 180 deg), within 1e-4 and 0.01 deg."""
    sc = _simulate(_scenario("odd", [[0, 0], [1000, 0], [1000, 1000], [0, 1000]], [[500, 500]], [0], 200, rows=5))
    ref = sc.header.references[0].astype(float)
    assert np.allclose(ref[1], -ref[0], atol=1e-6 * np.abs(ref).max())
    cal = calibrate_scans(sc.header)
    assert abs(cal.channel_gain - 1) < 1e-4 and abs(math.degrees(cal.channel_phase)) < 0.01


# --- the edge shot -----------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [180, 0])
def test_edge_shot_refines_the_delay_and_measures_the_group_velocity(edge_scans, tmp_path, heading):
    """Frames 120 mm from an edge on the axis: the delay on the echo paths 2 D -+ s within
    0.05 us of the truth (the ray model's echo against its 0.2 m calibration pulse differs by
    <= 0.01 us, tests/test_rays.py), c_g from the receivers' 80 mm path difference within
    0.1 % of the exact 2269.95 m/s (0.01 us on 80 mm is 0.03 %); the edge is found on the
    receiver that faces it (plus at heading 180 deg, minus at 0)."""
    scans = edge_scans
    if heading == 0:
        scans = _simulate(_scenario("edge", [[0, 0], [1000, 0], [1000, 1000], [0, 1000]], [[120, 420], [120, 500]],
                                    [0], 260, heading=0))  # fmt: skip
    truth = scans.header.metadata["calibration_delay_s"] + DELAY
    d = _file(tmp_path, _planted(scans))
    cal = calibrate_file(d / "scans.h5", edge_distance=0.120, edge_frames="0:3")
    assert cal.method == "references+edge" and list(cal.edge.frames) == [0, 1, 2]
    assert list(cal.edge.side) == [1 if heading == 180 else -1] * 3
    assert abs(cal.chain_delay - truth) < 0.05e-6, (cal.chain_delay - truth) * 1e6
    cg = group_velocity("SH1", 227e3, 0.01, 3200.0)
    assert abs(cal.group_velocity / cg - 1) < 1e-3, cal.group_velocity
    meta = read_header(d / "scans.h5").metadata
    assert meta["calibration_method"] == "references+edge" and meta["calibration_edge_frames"] == "0:3"
    assert meta["calibration_edge_distance_m"] == 0.120


def test_an_edge_that_is_not_there_is_one_error_and_no_change(edge_scans, tmp_path):
    """--edge-mm 200 where the edge is at 120 mm: one error line naming --edge-mm, exit 2, file unchanged."""
    d = _file(tmp_path, _planted(edge_scans))
    before = _digest(d / "scans.h5")
    rc, out, err = _invoke("calibrate", d, "--edge-mm", 200)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ") and "--edge-mm" in err, err
    assert _digest(d / "scans.h5") == before
    rc, _, err = _invoke("calibrate", d, "--frames", "0:2")
    assert rc == 2 and "--edge-mm" in err and err.count("\n") == 1


# --- ranging after calibration ---------------------------------------------------------------


def _rows(echoes):
    return sorted(zip(echoes.frame.tolist(), echoes.side.tolist(), echoes.order.tolist(), echoes.range.tolist()))


@pytest.mark.parametrize("method", ["dispersion", "envelope"])
def test_ranging_after_calibration_gives_the_clean_ranges(box_scans, tmp_path, method):
    """A delayed, unbalanced chain: uncalibrated, the side separation leaves phantoms (the
    imbalance keeps |1 - b| = 0.38 of every echo on the other side) and the ranges shift by
    c_g delta / 2 = 0.42 mm; after `gwmap calibrate` the same echoes come out on the same
    sides within 0.05 mm (measured 0.015 mm dispersion, 0.03 mm envelope: float32 rounding
    of the planted scans and the samples the shift pushes out of the window)."""
    cfg = RangingConfig(method=method)
    clean = _rows(range_scans(box_scans, cfg))
    d = _file(tmp_path, _planted(box_scans))
    raw = _rows(range_scans(read_scans(d / "scans.h5"), cfg))
    assert [r[:3] for r in raw] != [r[:3] for r in clean]
    rc, out, err = _invoke("calibrate", d, "--json")
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["written"] and doc["n_references"] == 2 and doc["method"] == "references"
    fixed = _rows(range_scans(read_scans(d / "scans.h5"), cfg))
    assert [r[:3] for r in fixed] == [r[:3] for r in clean]
    err_mm = max(abs(a[3] - b[3]) for a, b in zip(fixed, clean)) * 1e3
    assert err_mm < 0.05, err_mm


def test_the_balance_reaches_the_probe_and_defaults_change_nothing(box_scans):
    """ProbePhysics reads the balance (default gain 1, phase 0: balanced, the ranging's path
    untouched); a bad value is one error naming its key."""
    p = ProbePhysics.from_header(box_scans.header)
    assert p.balanced and p.channel_gain == 1.0 and p.channel_phase == 0.0 and p.channel_balance == 1
    h = replace(box_scans.header, metadata={**box_scans.header.metadata, "channel_gain_plus": 1.1,
                                            "channel_phase_plus_rad": 0.3})  # fmt: skip
    q = ProbePhysics.from_header(h)
    assert not q.balanced and abs(q.channel_balance - 1.1 * np.exp(0.3j)) < 1e-12
    bad = replace(box_scans.header, metadata={**box_scans.header.metadata, "channel_gain_plus": -1.0})
    with pytest.raises(ScanFileError, match="channel_gain_plus"):
        ProbePhysics.from_header(bad)


# --- the command and the file ------------------------------------------------------------------


def test_cli_table_json_and_a_repeat_calibration(edge_scans, tmp_path):
    """The table names each quantity with its uncertainty; the metadata carry every key; a
    second calibration gives the same values and keeps the file's first claims."""
    d = _file(tmp_path, _planted(edge_scans, shear_velocity_m_s=3232.0))
    rc, out, err = _invoke("calibrate", d, "--warn-percent", 0.5)
    assert rc == 0, err
    assert err.count("warning:") == 1 and "shear velocity" in err
    for label in ("chain delay", "shear velocity", "group velocity", "plus channel gain", "plus channel phase", "sigma"):
        assert label in out, out
    first = read_header(d / "scans.h5").metadata
    for key in ("calibration_delay_s", "calibration_delay_envelope_s", "calibration_delay_sigma_s", "shear_velocity_m_s",
                "shear_velocity_sigma_m_s", "group_velocity_sigma_m_s", "channel_gain_plus", "channel_gain_plus_sigma",
                "channel_phase_plus_rad", "channel_phase_plus_sigma_rad", "calibration_residual"):  # fmt: skip
        assert key in first and math.isfinite(first[key]), key
    assert first["uncalibrated_shear_velocity_m_s"] == 3232.0
    rc, out, err = _invoke("calibrate", d, "--json")
    assert rc == 0, err
    again = read_header(d / "scans.h5").metadata
    assert again["uncalibrated_shear_velocity_m_s"] == 3232.0
    # the same values within the estimators' tolerances: the 0.2 m calibration stops within 1e-6 m
    # of path (0.44 ns), Brent within 3e-4 m/s of c_T
    tol = {"calibration_delay_s": 1e-9, "shear_velocity_m_s": 1e-2, "channel_gain_plus": 1e-6,
           "channel_phase_plus_rad": 1e-6}  # fmt: skip
    for key, t in tol.items():
        assert abs(again[key] - first[key]) < t, (key, again[key] - first[key])


def test_a_file_without_references_is_one_error_naming_them(edge_scans, tmp_path):
    h = edge_scans.header
    scans = replace(edge_scans, header=replace(h, references=np.zeros((0, 2, h.n_samples), np.float32)),
                    reference_index=np.full(edge_scans.n_frames, -1, np.int32))  # fmt: skip
    d = _file(tmp_path, scans)
    before = _digest(d / "scans.h5")
    rc, out, err = _invoke("calibrate", d)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: "), err
    assert "/references" in err and "import them" in err, err
    assert _digest(d / "scans.h5") == before


def test_missing_emat_metadata_is_one_error_naming_the_key(edge_scans, tmp_path):
    meta = {k: v for k, v in edge_scans.header.metadata.items() if k != "period_m"}
    d = _file(tmp_path, replace(edge_scans, header=replace(edge_scans.header, metadata=meta)))
    rc, _, err = _invoke("calibrate", d)
    assert rc == 2 and "period_m" in err and err.count("\n") == 1, err


def test_a_failed_rewrite_leaves_the_original_whole(edge_scans, tmp_path, monkeypatch):
    """The rename fails (a full disk, a crash): the old file is byte for byte intact, no
    temporary copy is left, and the error is one ScanFileError line."""
    d = _file(tmp_path, _planted(edge_scans))
    before = _digest(d / "scans.h5")
    import gwmap.scans.store as store

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store.os, "replace", boom)
    with pytest.raises(ScanFileError, match="No space left") as exc:
        calibrate_file(d / "scans.h5")
    assert "\n" not in str(exc.value)
    assert _digest(d / "scans.h5") == before
    assert sorted(p.name for p in d.iterdir()) == ["scans.h5"]


def test_update_metadata_checks_before_it_replaces(edge_scans, tmp_path):
    """A refused value changes nothing; an accepted one keeps every frame bit for bit, and
    None removes a key."""
    d = _file(tmp_path, edge_scans)
    path = d / "scans.h5"
    before = _digest(path)
    with pytest.raises(ScanFileError, match="group_velocity"):
        update_metadata(path, probe={"group_velocity": -1.0})
    with pytest.raises(ScanFileError, match="must be a str"):
        update_metadata(path, metadata={"x": [1, 2]})
    assert _digest(path) == before
    update_metadata(path, metadata={"note": "calibrated", "seed": None}, probe={"group_velocity": 2300.0})
    new = read_scans(path)
    assert new.header.metadata["note"] == "calibrated" and "seed" not in new.header.metadata
    assert new.header.group_velocity == 2300.0
    assert np.array_equal(new.samples, edge_scans.samples) and np.array_equal(new.poses, edge_scans.poses)
    assert np.array_equal(new.header.references, edge_scans.header.references)


def test_frame_selection():
    assert list(select_frames("0:3,7", 10)) == [0, 1, 2, 7]
    assert list(select_frames("8:", 10)) == [8, 9]
    for bad in ("a", "5:2", "0:11", "-1"):
        with pytest.raises(GwmapError, match="--frames"):
            select_frames(bad, 10)


# --- a full-wave check -----------------------------------------------------------------------------


@pytest.mark.slow
def test_full_wave_references_and_edge():
    """The full-wave model (its own discretisation, not the exact field): the references give
    c_T within 0.2 % and balanced receivers (1 %, 1 deg); the edge at 110 mm gives c_g within
    0.3 % of the exact value (the 4th-order stencil's group velocity is < 0.15 % slow, README),
    and its delay ranges the edge within 0.2 mm (the edge can sit up to h/2 = 0.76 mm off in the
    grid, so this checks that the edge's estimator and the ranger agree; measured 0.03 mm). The references alone differ from the model's own 0.2 m calibration
    by its numerical velocity (~0.14 % of 88 us, 0.12 us)."""
    from gwmap.simulate.fdtd_model import FdtdModel

    sc = _scenario("fdtd-edge", [[0, 0], [420, 0], [420, 600], [0, 600]], [[110, 300]], [0], 200, model="fdtd")
    model = FdtdModel(sc)
    plan = model.plan
    scans = ScanSet(model.header(), model.frame(0)[None], plan.poses, plan.positions, plan.angles,
                    np.array([model.reference_index(0)], np.int32), np.arange(1))  # fmt: skip
    cal = calibrate_scans(scans, edge_distance=0.110)
    assert abs(cal.shear_velocity / 3200.0 - 1) < 2e-3
    assert abs(cal.channel_gain - 1) < 0.01 and abs(math.degrees(cal.channel_phase)) < 1.0
    cg = group_velocity("SH1", 227e3, 0.01, 3200.0)
    assert abs(cal.edge.group_velocity / cg - 1) < 3e-3, cal.edge.group_velocity
    assert abs(cal.references_delay - scans.header.metadata["calibration_delay_s"]) < 0.2e-6
    h = replace(scans.header, metadata={**scans.header.metadata, "calibration_delay_s": cal.chain_delay})
    plus = range_scans(replace(scans, header=h)).first_ranges()[0, 1]
    assert abs(plus - 0.110) < 2e-4, plus


@pytest.mark.slow
def test_the_stated_uncertainties_match_the_scatter_under_noise(edge_scans):
    """White noise of 3 % of the direct wave's peak (30 dB) on the references, 16 draws: the
    scatter of each estimate agrees with the uncertainty the fit states within a factor 2
    (the sample standard deviation of 16 draws lies in [0.6, 1.4] of the true one with 95 %
    probability, chi-square with 15 degrees of freedom); measured over 60 draws: delay 52 /
    49 ns, c_T 1.43 / 1.50 m/s, gain 0.0066 / 0.0077, phase 0.39 / 0.40 deg."""
    from gwmap.calibrate import DirectWaveModel, fit_references, probe_setup

    h = _planted(edge_scans).header
    model = DirectWaveModel(probe_setup(h))
    rng = np.random.default_rng(7)
    est, sig = [], []
    for _ in range(16):
        refs = h.references + np.float32(10 ** (-30 / 20)) * rng.standard_normal(h.references.shape).astype(np.float32)
        fit = fit_references(model, refs)
        est.append((fit.delay, fit.shear_velocity, abs(fit.balance), np.angle(fit.balance)))
        sig.append((fit.delay_sigma, fit.shear_velocity_sigma, fit.gain_sigma, fit.phase_sigma))
    ratio = np.std(est, axis=0, ddof=1) / np.mean(sig, axis=0)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
