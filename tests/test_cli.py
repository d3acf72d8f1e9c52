"""Tests of the ``gwmap`` command line: outputs, files, and one-line errors with exit code 2.

Most tests call :func:`gwmap.cli.main` in this process with stdout/stderr captured
(what the console script runs); the ones where the real process matters (exit code of
the installed script, a real SIGINT) run a subprocess.
"""

from contextlib import redirect_stderr, redirect_stdout
import hashlib
import io
import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import textwrap
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from process_group import interrupt_group

from gwmap import __version__, cli
from gwmap.pipeline import METRIC_KEYS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RESUME_LINE = "interrupted; rerun with --resume to continue"

#: a 160 x 120 mm plate, 2 poses, 1 direction, 60 us: the full-wave chain in about a second
TINY = textwrap.dedent(
    """\
    # tiny full-wave plate for the CLI tests
    name: tiny
    plate:
      thickness_mm: 10
      outline_mm: [[0, 0], [160, 0], [160, 120], [0, 120]]
    transducer:
      mode: SH1
      frequency_khz: 227
      directions_deg: [0]
    robot:
      path_mm: [[70, 60], [90, 60]]
      step_mm: 20
    simulation:
      model: fdtd
      duration_us: 60
      cell_mm: 2
    """
)

#: the files issue 4 asks `gwmap run` to write
RUN_FILES = ("scans.h5", "map.npz", "map.yaml", "map.pgm", "map.png", "metrics.json", "report.md")


def invoke(*args):
    """Run ``gwmap ARGS`` in this process; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def _script():
    """The installed console script, or ``python -m gwmap.cli`` where there is none."""
    exe = Path(sys.executable).with_name("gwmap")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "gwmap.cli"]


def run_script(*args, timeout=120, **kw):
    """Run the real ``gwmap`` process; returns CompletedProcess (text)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("GWMAP_DEBUG", None)
    return subprocess.run(_script() + [str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env, **kw)


def assert_one_line_error(rc, err, code=2, contains=()):
    assert rc == code, f"exit code {rc}, stderr: {err!r}"
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    assert lines[0].startswith("error: "), lines[0]
    for c in contains:
        assert c in lines[0], (c, lines[0])
    return lines[0]


@pytest.fixture()
def tiny_yaml(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """`gwmap run tiny.yaml --out DIR --workers 1` once for the module: (dir, rc, stdout, stderr)."""
    base = tmp_path_factory.mktemp("cli_run")
    scenario = base / "tiny.yaml"
    scenario.write_text(TINY)
    out = base / "run"
    rc, so, se = invoke("run", scenario, "--out", out, "--workers", "1")
    return out, rc, so, se


def _copy_run(tiny_run, tmp_path):
    src, rc, _, err = tiny_run
    assert rc == 0, err
    dst = tmp_path / "copy"
    shutil.copytree(src, dst)
    return dst


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# -- global behaviour --------------------------------------------------------------------


def test_version_from_the_installed_script():
    r = run_script("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"gwmap {__version__}"


def test_installed_script_loads_numpy_without_huge_pages_unless_told():
    # main() sets NUMPY_MADVISE_HUGEPAGE=0 before NumPy loads (slow huge-page faults on
    # VMs); numpy reports the setting it read at import. The user's own setting wins.
    probe = "import sys; from gwmap import cli; cli.main(['--version']); import numpy.core.multiarray as m; print(int(m._get_madvise_hugepage()))"
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "0"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env={**env, "NUMPY_MADVISE_HUGEPAGE": "1"},
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "1"


@pytest.mark.parametrize("command", ["", "dispersion", "directivity", "scenarios", "simulate", "run", "map", "demo", "import", "calibrate", "export-mfmc"])
def test_every_command_has_help(command):
    args = ([command] if command else []) + ["--help"]
    rc, out, err = invoke(*args)
    assert rc == 0, err
    assert "Usage:" in out and "--help" in out
    if command in ("simulate", "run"):
        for opt in ("--out", "--workers", "--threads", "--cluster", "--resume", "--overwrite"):
            assert opt in out


def test_no_arguments_shows_the_commands():
    rc, out, err = invoke()
    assert rc == 0, err
    for command in ("dispersion", "directivity", "scenarios", "simulate", "run", "map", "demo", "import", "calibrate", "export-mfmc"):
        assert command in out


def test_unknown_option_is_one_line_exit_2_from_the_script():
    r = run_script("dispersion", "--no-such-option")
    line = assert_one_line_error(r.returncode, r.stderr, contains=("--no-such-option",))
    assert "dispersion --help" in line
    assert r.stdout == ""


@pytest.mark.parametrize(
    "args",
    [
        ["no-such-command"],
        ["simulate"],  # missing SCENARIO
        ["simulate", "paper"],  # missing --out
        ["dispersion", "--thickness-mm", "ten"],
        ["directivity", "--rows", "1.5"],
        ["run", "paper", "--out", "x", "--workers", "two"],
    ],
)
def test_usage_errors_are_one_line_exit_2(args):
    rc, out, err = invoke(*args)
    assert_one_line_error(rc, err)


# -- dispersion ----------------------------------------------------------------------------


def test_dispersion_json_keys_and_reference_values():
    # DESIGN.md section 3 / issue 2: SH1, 10 mm mild steel (c_T 3200 m/s), 227 kHz, closed form
    rc, out, err = invoke("dispersion", "--mode", "SH1", "--thickness-mm", "10", "--frequency-khz", "227", "--json")
    assert rc == 0, err
    doc = json.loads(out)  # stdout is exactly one JSON object
    assert set(doc) == {
        "mode", "thickness_mm", "frequency_khz", "cutoff_khz", "phase_velocity_m_s",
        "group_velocity_m_s", "wavelength_mm", "wavenumber_rad_m",
    }  # fmt: skip
    assert doc["mode"] == "SH1" and doc["thickness_mm"] == 10 and doc["frequency_khz"] == 227
    r = math.sqrt(1 - (160 / 227) ** 2)
    assert doc["cutoff_khz"] == pytest.approx(160.0, rel=1e-12)
    assert doc["group_velocity_m_s"] == pytest.approx(3200 * r, rel=1e-9)
    assert doc["phase_velocity_m_s"] == pytest.approx(3200 / r, rel=1e-9)
    assert doc["group_velocity_m_s"] == pytest.approx(2269.95, abs=0.005)
    assert doc["phase_velocity_m_s"] == pytest.approx(4511.1, abs=0.05)
    assert doc["wavelength_mm"] == pytest.approx(19.87, abs=0.005)
    assert doc["wavenumber_rad_m"] == pytest.approx(2 * math.pi / (doc["wavelength_mm"] * 1e-3), rel=1e-12)


def test_dispersion_table_and_custom_shear_velocity():
    rc, out, err = invoke("dispersion", "--thickness-mm", "10", "--frequency-khz", "227")
    assert rc == 0, err
    assert "160.0000" in out and "2269.95" in out and "4511.11" in out and "19.873" in out
    # SH0 is non-dispersive: c_p = c_g = c_T for any c_T
    rc, out, err = invoke("dispersion", "--mode", "SH0", "--shear-velocity-m-s", "3100", "--json")
    doc = json.loads(out)
    assert doc["cutoff_khz"] == 0
    assert doc["phase_velocity_m_s"] == pytest.approx(3100) and doc["group_velocity_m_s"] == pytest.approx(3100)


def test_dispersion_below_cutoff_one_line_exit_2():
    r = run_script("dispersion", "--mode", "SH1", "--thickness-mm", "5", "--frequency-khz", "227")
    line = assert_one_line_error(r.returncode, r.stderr, contains=("SH1", "320", "5 mm"))
    assert "cut" in line
    assert r.stdout == ""


@pytest.mark.parametrize(
    "args",
    [
        ["--thickness-mm", "0"],
        ["--thickness-mm", "-10"],
        ["--thickness-mm", "nan"],
        ["--frequency-khz", "inf"],
        ["--frequency-khz", "1e300"],
        ["--shear-velocity-m-s", "-3200"],
        ["--mode", "SH"],
        ["--mode", "A0"],
    ],
)
def test_dispersion_bad_values_one_line_exit_2(args):
    rc, out, err = invoke("dispersion", *args, "--json")
    assert_one_line_error(rc, err)
    assert out == ""


# -- directivity ---------------------------------------------------------------------------


def test_directivity_json_symmetric_peak_on_axis():
    rc, out, err = invoke("directivity", "--rows", "6", "--frequency-khz", "227", "--thickness-mm", "10", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    assert {"angles_deg", "amplitude", "half_power_beamwidth_deg"} <= set(doc)
    ang, amp = np.array(doc["angles_deg"]), np.array(doc["amplitude"])
    assert ang.shape == amp.shape and ang[0] == -180 and ang[-1] == 180
    # normalised to 1, peak on the wave axis (both lobes: the PPM EMAT is bidirectional)
    assert amp.max() == pytest.approx(1.0, abs=1e-12)
    assert amp[np.argmin(np.abs(ang))] == pytest.approx(1.0, abs=1e-12)
    assert amp[np.argmin(np.abs(ang - 180))] == pytest.approx(1.0, abs=1e-9)
    assert np.all(amp >= 0)
    # the angle grid is symmetric, so reversal maps theta -> -theta
    np.testing.assert_allclose(ang[::-1], -ang, atol=1e-12)
    np.testing.assert_allclose(amp[::-1], amp, atol=1e-12)  # left/right
    pos = amp[ang >= 0]  # 0 .. 180 deg
    np.testing.assert_allclose(pos[::-1], pos, atol=1e-9)  # front/back: D(180 - a) == D(a)
    # the half-power beam width is where the amplitude crosses 1/sqrt(2)
    hp = doc["half_power_beamwidth_deg"]
    assert 10 < hp < 90
    half = np.interp(hp / 2, ang[ang >= 0], amp[ang >= 0])
    assert half == pytest.approx(1 / math.sqrt(2), abs=0.02)


def test_directivity_more_rows_narrow_the_beam():
    widths = []
    for rows in (4, 12):
        rc, out, err = invoke("directivity", "--rows", rows, "--json")
        assert rc == 0, err
        widths.append(json.loads(out)["half_power_beamwidth_deg"])
    assert widths[1] < widths[0]


@pytest.mark.parametrize("args", [["--rows", "0"], ["--aperture-mm", "-1"], ["--period-mm", "nan"], ["--thickness-mm", "5"]])
def test_directivity_bad_values_one_line_exit_2(args):
    rc, out, err = invoke("directivity", *args)
    assert_one_line_error(rc, err)


# -- figures -------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["dispersion", "directivity"])
def test_plot_writes_a_png(command, tmp_path):
    target = tmp_path / "figs" / f"{command}.png"
    rc, out, err = invoke(command, "--plot", target)
    assert rc == 0, err
    data = target.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000
    assert str(target) in out
    # with --json the figure is announced on stderr and stdout stays pure JSON
    target2 = tmp_path / f"{command}2.png"
    rc, out, err = invoke(command, "--plot", target2, "--json")
    assert rc == 0, err
    json.loads(out)
    assert target2.read_bytes()[:8] == PNG_MAGIC and str(target2) in err


@pytest.mark.parametrize("name", ["figure.jpg", "sub/file/x.png"])
def test_plot_bad_target_one_line_exit_2(name, tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "file").write_text("a file, not a folder")
    rc, out, err = invoke("dispersion", "--plot", tmp_path / name)
    assert_one_line_error(rc, err)


# -- scenarios -----------------------------------------------------------------------------


def test_scenarios_lists_paper():
    rc, out, err = invoke("scenarios")
    assert rc == 0, err
    line = next(ln for ln in out.splitlines() if " paper " in ln)
    assert "reference work" in line  # the description from the file's first comment
    assert "paper.yaml" in out


def _bad_scenarios(tmp_path):
    good = TINY
    cases = {
        "missing": None,
        "directory": "DIR",
        "empty": "",
        "whitespace": "  \n\n",
        "malformed": "name: [unclosed\nplate: {\n",
        "not_a_mapping": "- just\n- a list\n",
        "unknown_key": good.replace("name: tiny\n", "name: tiny\nbogus_key: 1\n"),
        "negative_thickness": good.replace("thickness_mm: 10", "thickness_mm: -10"),
        "nan_thickness": good.replace("thickness_mm: 10", "thickness_mm: .nan"),
        "huge_plate": good.replace("[160, 120]", "[1.0e30, 120]"),
        "below_cutoff": good.replace("frequency_khz: 227", "frequency_khz: 150"),
        "path_off_plate": good.replace("[90, 60]", "[900, 60]"),
        "wrong_type": good.replace("step_mm: 20", "step_mm: twenty"),
        "bad_mapping": good + "mapping: {resolution_mm: -2}\n",
        "binary": bytes(range(256)) * 4,
        "not_utf8": b"name: \xff\xfe tiny\n",
    }
    paths = {}
    for name, content in cases.items():
        p = tmp_path / f"{name}.yaml"
        if content == "DIR":
            p.mkdir()
        elif isinstance(content, bytes):
            p.write_bytes(content)
        elif content is not None:
            p.write_text(content)
        paths[name] = p
    paths["unknown_builtin"] = "no-such-builtin"
    return paths


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_bad_scenario_files_one_line_exit_2(command, tmp_path):
    for name, path in _bad_scenarios(tmp_path).items():
        out_dir = tmp_path / f"out_{command}_{name}"
        rc, out, err = invoke(command, path, "--out", out_dir, "--workers", "1")
        assert_one_line_error(rc, err)
        assert not (out_dir / "scans.h5").exists(), name


def test_bad_scenario_from_the_script_has_no_traceback(tmp_path):
    p = tmp_path / "garbage.yaml"
    p.write_bytes(os.urandom(256) + b"\x00\xff")
    r = run_script("simulate", p, "--out", tmp_path / "out")
    assert_one_line_error(r.returncode, r.stderr, contains=("garbage.yaml",))


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_invalid_out_one_line_exit_2(command, tmp_path, tiny_yaml):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    for out in (a_file, a_file / "sub", ""):
        rc, _, err = invoke(command, tiny_yaml, "--out", out, "--workers", "1")
        assert_one_line_error(rc, err, contains=("--out",))


def test_resume_and_overwrite_exclude_each_other(tmp_path, tiny_yaml):
    rc, _, err = invoke("simulate", tiny_yaml, "--out", tmp_path / "o", "--resume", "--overwrite")
    assert_one_line_error(rc, err, contains=("--resume", "--overwrite"))


def test_bad_workers_and_cluster_one_line_exit_2(tmp_path, tiny_yaml):
    rc, _, err = invoke("simulate", tiny_yaml, "--out", tmp_path / "o", "--workers", "0")
    assert_one_line_error(rc, err, contains=("--workers",))
    rc, _, err = invoke("run", tiny_yaml, "--out", tmp_path / "o", "--threads", "0")
    assert_one_line_error(rc, err, contains=("--threads",))
    rc, _, err = invoke("simulate", tiny_yaml, "--out", tmp_path / "o", "--threads", "2", "--cluster", "tcp://127.0.0.1:1")
    assert_one_line_error(rc, err, contains=("--threads",))


# -- simulate, run, map, demo (full-wave, tiny) ----------------------------------------------


@pytest.mark.slow
def test_simulate_writes_scans_and_scenario_only(tmp_path, tiny_yaml):
    from gwmap.scans import read_scans

    out = tmp_path / "sim"
    rc, so, se = invoke("simulate", tiny_yaml, "--out", out, "--workers", "1")
    assert rc == 0, se
    # the scans, the scenario copy and the run's provenance (issue 6), nothing else
    assert set(p.name for p in out.iterdir()) <= {"scans.h5", "scenario.yaml", "run.json", "scenario.png"}
    assert {"scans.h5", "scenario.yaml"} <= set(p.name for p in out.iterdir())
    assert (out / "scenario.yaml").read_text() == TINY
    assert read_scans(out / "scans.h5").n_frames == 2
    assert "2 scans" in so and str(out / "scans.h5") in so
    # away from a terminal the progress is plain lines on stderr, ending at 100 %
    assert "2/2 scans (100%)" in se.strip().splitlines()[-1]
    assert "\x1b[" not in so + se  # no terminal control codes in logs


@pytest.mark.slow
def test_run_writes_every_file_and_metric(tiny_run):
    out, rc, so, se = tiny_run
    assert rc == 0, se
    for name in RUN_FILES + ("scenario.yaml",):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    assert metrics["n_scans"] == 2 and metrics["model"] == "fdtd" and metrics["gwmap_version"] == __version__
    assert metrics["resolution_mm"] == pytest.approx(2.0)
    # the metrics table and where the files are
    assert "Edge F1" in so and "Scans" in so
    for name in RUN_FILES:
        assert str(out / name) in so, name
    assert "Traceback" not in se


@pytest.mark.slow
def test_run_no_figures(tmp_path, tiny_yaml):
    out = tmp_path / "nofig"
    rc, so, se = invoke("run", tiny_yaml, "--out", out, "--workers", "1", "--no-figures")
    assert rc == 0, se
    assert not list(out.glob("*.png"))
    assert {"scans.h5", "map.npz", "map.yaml", "map.pgm", "metrics.json"} <= {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_map_on_run_output(tiny_run, tmp_path):
    d = _copy_run(tiny_run, tmp_path)
    (d / "metrics.json").unlink()
    (d / "map.npz").unlink()
    scans_before = _digest(d / "scans.h5")
    rc, so, se = invoke("map", d)
    assert rc == 0, se
    metrics = json.loads((d / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics) and metrics["n_scans"] == 2
    assert (d / "map.npz").is_file() and (d / "map.yaml").is_file()
    assert _digest(d / "scans.h5") == scans_before
    assert "Edge F1" in so
    # an explicit scenario (file or built-in name resolution) works too
    rc, so, se = invoke("map", d, "--scenario", d / "scenario.yaml", "--no-figures")
    assert rc == 0, se


def test_map_bad_scans_one_line_exit_2(tmp_path, tiny_run):
    cases = {}
    cases["missing_dir"] = tmp_path / "nowhere"
    (tmp_path / "empty").mkdir()
    cases["no_scans"] = tmp_path / "empty"
    for name, content in {"garbage": os.urandom(4096), "zero": b"", "text": b"hello\n"}.items():
        d = tmp_path / name
        d.mkdir()
        (d / "scans.h5").write_bytes(content)
        cases[name] = d
    src, rc, _, err = tiny_run
    if rc == 0:  # a truncated real file
        d = tmp_path / "truncated"
        d.mkdir()
        data = (src / "scans.h5").read_bytes()
        (d / "scans.h5").write_bytes(data[: len(data) // 3])
        cases["truncated"] = d
    (tmp_path / "dir_as_scans" / "scans.h5").mkdir(parents=True)
    cases["dir_as_scans"] = tmp_path / "dir_as_scans"
    for name, d in cases.items():
        rc, out, err = invoke("map", d)
        assert_one_line_error(rc, err)
    rc, out, err = invoke("map", tmp_path / "empty", "--scenario", tmp_path / "nope.yaml")
    assert_one_line_error(rc, err, contains=("nope.yaml",))


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "run"])
def test_existing_scans_refused_without_resume_or_overwrite(command, tiny_run, tmp_path):
    d = _copy_run(tiny_run, tmp_path)
    scenario = d / "scenario.yaml"
    before = {p.name: _digest(p) for p in d.iterdir()}
    rc, so, se = invoke(command, scenario, "--out", d, "--workers", "1")
    assert_one_line_error(rc, se, contains=("scans.h5", "--resume", "--overwrite"))
    assert {p.name: _digest(p) for p in d.iterdir()} == before  # nothing touched

    rc, so, se = invoke(command, scenario, "--out", d, "--workers", "1", "--resume")
    assert rc == 0, se
    rc, so, se = invoke(command, scenario, "--out", d, "--workers", "1", "--overwrite")
    assert rc == 0, se
    from gwmap.scans import read_scans

    assert read_scans(d / "scans.h5").n_frames == 2


@pytest.mark.slow
def test_resume_refuses_a_changed_scenario(tiny_run, tmp_path):
    d = _copy_run(tiny_run, tmp_path)
    changed = tmp_path / "changed.yaml"
    changed.write_text(TINY.replace("duration_us: 60", "duration_us: 70"))
    before = _digest(d / "scans.h5")
    rc, so, se = invoke("simulate", changed, "--out", d, "--workers", "1", "--resume")
    assert_one_line_error(rc, se)
    assert _digest(d / "scans.h5") == before
    assert (d / "scenario.yaml").read_text() == TINY  # the copy still matches the scans


@pytest.mark.slow
def test_simulate_with_worker_processes_matches_serial(tmp_path, tiny_yaml):
    from gwmap.scans import read_scans

    rc, _, se = invoke("simulate", tiny_yaml, "--out", tmp_path / "serial", "--workers", "1")
    assert rc == 0, se
    rc, so, se = invoke("simulate", tiny_yaml, "--out", tmp_path / "pool", "--workers", "2")
    assert rc == 0, se
    assert "processes" in so
    a, b = read_scans(tmp_path / "serial" / "scans.h5"), read_scans(tmp_path / "pool" / "scans.h5")
    np.testing.assert_array_equal(a.samples, b.samples)


@pytest.mark.slow
def test_demo_runs_and_reuses_its_scans(tmp_path, tiny_yaml, monkeypatch):
    from gwmap.scans import read_scans

    monkeypatch.setattr(cli.run, "DEMO_SCENARIO", str(tiny_yaml))  # the paper scenario takes minutes
    out = tmp_path / "demo"
    rc, so, se = invoke("demo", "--out", out, "--workers", "1")
    assert rc == 0, se
    for name in RUN_FILES:
        assert (out / name).is_file(), name
    assert "Edge F1" in so and str(out / "report.md") in so
    first = read_scans(out / "scans.h5")
    rc, so, se = invoke("demo", "--out", out, "--workers", "1")
    assert rc == 0, se
    assert "reusing" in se and "resum" in se
    again = read_scans(out / "scans.h5")
    assert again.n_frames == first.n_frames
    np.testing.assert_array_equal(again.samples, first.samples)


def test_demo_default_out_is_gwmap_demo():
    assert cli.DEMO_OUT == "gwmap-demo" and cli.DEMO_SCENARIO == "paper"
    rc, out, _ = invoke("demo", "--help")
    assert "gwmap-demo" in out


# -- interruption and internal errors --------------------------------------------------------


def _raiser(exc):
    def f(*a, **k):
        raise exc

    return f


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_keyboard_interrupt_one_line_exit_130(command, tmp_path, tiny_yaml, monkeypatch):
    import gwmap.pipeline
    import gwmap.simulate.acquire

    monkeypatch.setattr(gwmap.pipeline, "run", _raiser(KeyboardInterrupt()))
    monkeypatch.setattr(gwmap.simulate.acquire, "acquire", _raiser(KeyboardInterrupt()))
    rc, out, err = invoke(command, tiny_yaml, "--out", tmp_path / "o", "--workers", "1")
    assert rc == 130
    assert err.strip().splitlines() == [RESUME_LINE]


def test_internal_error_one_line_exit_1_and_debug_reraises(tmp_path, tiny_yaml, monkeypatch):
    import gwmap.pipeline

    monkeypatch.setattr(gwmap.pipeline, "run", _raiser(RuntimeError("boom")))
    monkeypatch.delenv("GWMAP_DEBUG", raising=False)
    rc, out, err = invoke("run", tiny_yaml, "--out", tmp_path / "o", "--workers", "1")
    assert rc == 1
    lines = err.strip().splitlines()
    assert lines == ["internal error: RuntimeError: boom (please report; rerun with GWMAP_DEBUG=1 for the traceback)"]
    monkeypatch.setenv("GWMAP_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        invoke("run", tiny_yaml, "--out", tmp_path / "o2", "--workers", "1")


_SIGINT_DRIVER = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from gwmap.cli import main; sys.exit(main(sys.argv[1:]))"
)


@pytest.mark.slow
def test_real_sigint_during_simulate(tmp_path):
    """A real SIGINT half way: exit 130, one line, no traceback, the committed frames readable."""
    from gwmap.scans import read_scans

    scenario = tmp_path / "long.yaml"
    scenario.write_text(TINY.replace("step_mm: 20", "step_mm: 0.02"))  # 1001 poses
    out = tmp_path / "o"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("GWMAP_DEBUG", None)
    cmd = [sys.executable, "-c", _SIGINT_DRIVER, "simulate", str(scenario), "--out", str(out), "--workers", "1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        first = p.stderr.readline()  # the first progress line: the frame loop has started
        assert "scans" in first, first
        p.send_signal(signal.SIGINT)
        so, se = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, se
    assert "Traceback" not in se
    assert se.strip().splitlines()[-1] == RESUME_LINE
    n = read_scans(out / "scans.h5").n_frames
    assert 0 <= n < 1001


RAY_LONG = """\
name: sigint
plate: {thickness_mm: 10, outline_mm: [[0, 0], [400, 0], [400, 400], [0, 400]]}
transducer: {frequency_khz: 227, directions_deg: [0, 90]}
robot: {path_mm: [[100, 100], [300, 100], [300, 300], [100, 300], [100, 100]], step_mm: 1}
simulation: {model: ray}
"""


@pytest.mark.skipif(os.name != "posix", reason="Ctrl-C to a process group is POSIX")
@pytest.mark.parametrize("when", ["workers starting", "frames running"])
def test_ctrl_c_with_worker_processes_is_one_line(tmp_path, when):
    """Ctrl-C (SIGINT to the whole process group) during `gwmap run --workers 2`: exit 130 and
    the one resume line, no worker traceback, whether the workers are still importing (right
    after the first progress line) or running frames (after one with frames done); the run
    stops at once (the workers are terminated, not waited for) and leaves none behind."""
    scenario = tmp_path / "long.yaml"
    scenario.write_text(RAY_LONG)  # 3200 ray frames: far longer than the test waits
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("GWMAP_DEBUG", None)
    cmd = [sys.executable, "-c", _SIGINT_DRIVER, "run", str(scenario), "--out", str(tmp_path / "o"), "--workers", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         start_new_session=True)  # its own process group, as a terminal gives it
    seen = []
    try:
        while True:
            line = p.stderr.readline()
            seen.append(line)
            assert line, "".join(seen)
            if "scans (" in line and (when == "workers starting" or not line.split(":")[1].strip().startswith("0/")):
                break
        if when == "workers starting":
            time.sleep(0.3)  # the workers are spawning and importing
        t0 = time.monotonic()
        so, se = interrupt_group(p)
        stopped = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, se
    assert "Traceback" not in se and "KeyboardInterrupt" not in se, se
    lines = [x for x in se.strip().splitlines() if "scans (" not in x]
    assert lines == [RESUME_LINE], se
    assert stopped < 30, stopped
    for _ in range(100):  # no process of the group is left (init reaps the last ones soon after)
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("a process of the run's group outlived it by 10 s")


# -- fuzz: no input a person can type gives a traceback ---------------------------------------

#: examples per fuzz test (raise it for a nightly run: GWMAP_FUZZ_EXAMPLES=5000)
_FUZZ_EXAMPLES = int(os.environ.get("GWMAP_FUZZ_EXAMPLES", "300"))
_TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)
_NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(["", " ", "abc", "1e999", "-1e999", "-0", "0x10", "1,5", "nan", "-inf", "1e-320"]),
    _TEXT,
)


def _check_outcome(rc, out, err):
    assert "Traceback" not in err
    assert rc in (0, 2), (rc, err)
    if rc == 0:
        doc = json.loads(out)
        for v in doc.values():
            vals = v if isinstance(v, list) else [v]
            assert all(math.isfinite(x) for x in vals if isinstance(x, float))
    else:
        assert_one_line_error(rc, err)


@settings(max_examples=_FUZZ_EXAMPLES, deadline=None)
@given(mode=st.one_of(st.sampled_from(["SH0", "SH1", "sh2", "SH9", "SH99", "SH", "A0"]), _TEXT), thickness=_NUMBER_TEXT,
       frequency=_NUMBER_TEXT, shear=_NUMBER_TEXT)  # fmt: skip
def test_fuzz_dispersion_never_tracebacks(mode, thickness, frequency, shear):
    args = ["dispersion", "--json", f"--mode={mode}", f"--thickness-mm={thickness}", f"--frequency-khz={frequency}",
            f"--shear-velocity-m-s={shear}"]  # fmt: skip
    _check_outcome(*invoke(*args))


@settings(max_examples=_FUZZ_EXAMPLES, deadline=None)
@given(rows=_NUMBER_TEXT, aperture=_NUMBER_TEXT, period=_NUMBER_TEXT, frequency=st.one_of(st.just("227"), _NUMBER_TEXT))
def test_fuzz_directivity_never_tracebacks(rows, aperture, period, frequency):
    args = ["directivity", "--json", f"--rows={rows}", f"--aperture-mm={aperture}", f"--period-mm={period}",
            f"--frequency-khz={frequency}"]  # fmt: skip
    _check_outcome(*invoke(*args))


_SCENARIO_FIELDS = [
    ("thickness_mm: 10", "thickness_mm: {}"),
    ("frequency_khz: 227", "frequency_khz: {}"),
    ("directions_deg: [0]", "directions_deg: {}"),
    ("step_mm: 20", "step_mm: {}"),
    ("duration_us: 60", "duration_us: {}"),
    ("cell_mm: 2", "cell_mm: {}"),
    ("[160, 120]", "{}"),
    ("name: tiny", "name: {}"),
    ("model: fdtd", "model: {}"),
]
_YAML_VALUE = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(-(10**20), 10**20).map(str),
    st.sampled_from([".nan", ".inf", "-.inf", "null", "~", "[]", "{}", "[1, 2, 3]", "'x'", "[[0, 0]]", "true", "- a",
                     "{a: 1}", "&a [*a]", "!!binary aGVsbG8=", "!!python/object:os.system ls", "1e400", "'", "]["]),  # fmt: skip
    _TEXT,
)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_fuzz")
    (d / "not_a_folder").write_text("a file where --out wants a folder")
    return d


@settings(max_examples=_FUZZ_EXAMPLES, deadline=None)
@given(field=st.sampled_from(_SCENARIO_FIELDS), value=_YAML_VALUE, raw=st.one_of(st.none(), st.binary(max_size=64)))
def test_fuzz_scenario_files_never_traceback(fuzz_dir, field, value, raw):
    """Mutated or garbage scenario files: always exit 2 with one line.

    --out is a file, so a mutation that happens to stay valid still stops (at --out)
    before simulating anything.
    """
    p = fuzz_dir / "fuzz.yaml"
    if raw is not None:
        p.write_bytes(raw)
    else:
        old, new = field
        p.write_text(TINY.replace(old, new.format(value), 1))
    rc, out, err = invoke("simulate", p, "--out", fuzz_dir / "not_a_folder", "--workers", "1")
    assert_one_line_error(rc, err)


def test_tiny_step_is_a_one_line_error(tmp_path):
    p = tmp_path / "tiny_step.yaml"
    p.write_text(TINY.replace("step_mm: 20", "step_mm: 1.0e-12"))
    rc, out, err = invoke("simulate", p, "--out", tmp_path / "o", "--workers", "1")
    assert_one_line_error(rc, err, contains=("step_mm",))


@pytest.mark.parametrize("command", ["calibrate", "map", "export-mfmc"])
def test_a_folder_without_scans_names_import_and_simulate(command, tmp_path):
    """DIR without scans.h5: the fix names both ways to write it, measured data included."""
    rc, out, err = invoke(command, tmp_path)
    assert_one_line_error(rc, err, contains=("scans.h5: no such file", "gwmap import", "gwmap simulate"))


def test_memory_error_is_one_line_exit_2(tmp_path, tiny_yaml, monkeypatch):
    """Running out of memory is the input's size, not a bug: exit 2 and one line saying so."""
    import gwmap.pipeline

    boom = MemoryError("Unable to allocate 1.46 TiB for an array with shape (400000, 500000) and data type float64")
    monkeypatch.setattr(gwmap.pipeline, "run", _raiser(boom))
    monkeypatch.delenv("GWMAP_DEBUG", raising=False)
    rc, out, err = invoke("run", tiny_yaml, "--out", tmp_path / "o", "--workers", "1")
    line = assert_one_line_error(rc, err, contains=("not enough memory for", "1.46 TiB", "mapping.resolution_mm"))
    assert "internal error" not in line
    monkeypatch.setattr(gwmap.pipeline, "run", _raiser(MemoryError()))
    rc, out, err = invoke("run", tiny_yaml, "--out", tmp_path / "o2", "--workers", "1")
    assert "()" not in assert_one_line_error(rc, err, contains=("not enough memory for",))
