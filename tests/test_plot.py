"""Tests of gwmap.plot: every figure renders, is labelled in engineer's units, and
importing/using the module leaves matplotlib's global state alone."""

from dataclasses import dataclass
import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from gwmap import plot as gp
from gwmap.errors import GwmapError, PhysicsError
from gwmap.physics import MILD_STEEL, PPMEmat, wavenumber

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _saved_png(fig, tmp_path, name):
    """Save through gp.save_figure and check that a real PNG came out."""
    path = gp.save_figure(fig, tmp_path / f"{name}.png")
    data = path.read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_SIGNATURE)
    return path


# -- synthetic data -----------------------------------------------------------------------

OUTLINE = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.3], [0.0, 0.3]])
HOLE = np.array([[0.2, 0.1], [0.28, 0.1], [0.28, 0.18], [0.2, 0.18]])
WALL_LOSS = (np.array([[0.35, 0.05], [0.45, 0.05], [0.45, 0.12], [0.35, 0.12]]), 0.004)
PATH = np.array([[0.05, 0.05], [0.15, 0.05], [0.15, 0.25], [0.4, 0.25]])


def _ring(a):
    return np.vstack([a, a[:1]])


# -- figures and files --------------------------------------------------------------------


def test_new_figure_shapes_and_no_pyplot():
    fig, ax = gp.new_figure()
    assert ax.figure is fig
    fig, axes = gp.new_figure(2, 3, figsize=(9, 5))
    assert axes.shape == (2, 3)
    fig, ax = gp.new_figure(subplot_kw={"projection": "polar"})
    assert ax.name == "polar"
    assert fig.get_layout_engine() is not None  # constrained by default


def test_save_figure_writes_png_atomically(tmp_path):
    fig, ax = gp.new_figure(figsize=(4, 3))
    ax.plot([0, 1], [0, 1])
    target = tmp_path / "sub" / "fig.png"  # parent created
    target.parent.mkdir()
    target.write_bytes(b"old contents")
    path = gp.save_figure(fig, target, dpi=80)
    assert path == target
    data = target.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 100
    # no temporary file left behind next to the target
    assert sorted(p.name for p in target.parent.iterdir()) == ["fig.png"]
    # dpi reaches the renderer: twice the dpi, about twice the width in pixels
    small = int.from_bytes(data[16:20], "big")
    gp.save_figure(fig, target, dpi=160)
    big = int.from_bytes(target.read_bytes()[16:20], "big")
    assert small == 4 * 80 and big == 4 * 160


def test_save_figure_creates_parent_and_rejects_other_suffix(tmp_path):
    fig, ax = gp.new_figure(figsize=(3, 2))
    assert gp.save_figure(fig, tmp_path / "a" / "b" / "x.png").is_file()
    with pytest.raises(GwmapError, match=r"\.png"):
        gp.save_figure(fig, tmp_path / "x.pdf")
    assert not (tmp_path / "x.pdf").exists()


_IMPORT_CHECK = """
import sys, matplotlib
backend_raw = dict.__getitem__(matplotlib.rcParams, "backend")
import gwmap.plot
assert "matplotlib.pyplot" not in sys.modules, "gwmap.plot imported pyplot"
assert dict.__getitem__(matplotlib.rcParams, "backend") == backend_raw, "backend rcParam changed"
print(matplotlib.get_backend())
import matplotlib.pyplot as plt
print(plt.get_fignums())
"""

_BASELINE = """
import matplotlib
print(matplotlib.get_backend())
"""


def test_import_leaves_backend_and_pyplot_alone():
    env = dict(os.environ)
    run = lambda code: subprocess.run([sys.executable, "-c", code], capture_output=True,
                                      text=True, env=env, check=False)
    base = run(_BASELINE)
    got = run(_IMPORT_CHECK)
    assert base.returncode == 0, base.stderr
    assert got.returncode == 0, got.stderr
    backend, fignums = got.stdout.split("\n")[:2]
    assert backend == base.stdout.strip()
    assert fignums == "[]"


def test_using_every_function_creates_no_pyplot_figure(tmp_path):
    import matplotlib
    import matplotlib.pyplot as plt

    backend = matplotlib.get_backend()
    before = plt.get_fignums()
    fig, axes = gp.new_figure(2, 3, figsize=(14, 8))
    gp.plot_dispersion(axes[0, 0], axes[0, 1], MILD_STEEL, 0.01, operating=("SH1", 227e3))
    gp.plot_scenario(axes[0, 2], OUTLINE, [HOLE], [WALL_LOSS], PATH)
    t = np.linspace(0, 1e-4, 200)
    gp.plot_ascan(axes[1, 0], t, np.vstack([np.sin(t * 1e5), np.cos(t * 1e5)]))
    gp.plot_range_fit(axes[1, 1], np.linspace(0.1, 0.2, 10), np.linspace(0.1, 0.2, 10))
    gp.plot_map(axes[1, 2], np.full((10, 20), 0.5), (0, 0.2, 0, 0.1))
    _saved_png(fig, tmp_path, "all")
    assert plt.get_fignums() == before == []
    assert matplotlib.get_backend() == backend


# -- dispersion (Fig. 6) ------------------------------------------------------------------


def _lines_by_label(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_dispersion_curves_start_above_cutoff(tmp_path):
    fig, (a, b) = gp.new_figure(1, 2, figsize=(11, 4.5))
    out = gp.plot_dispersion(a, b, MILD_STEEL, 0.010, operating=("SH1", 227e3))
    _saved_png(fig, tmp_path, "dispersion")
    for ax in (a, b):
        assert "[kHz]" in ax.get_xlabel()
    assert "[mm]" in a.get_ylabel()
    assert "[m/s]" in b.get_ylabel()
    assert [ln.get_label() for ln in out["wavelength"]] == ["SH0", "SH1", "SH2", "SH3"]
    # SH1 cutoff of a 10 mm plate with cT = 3200 m/s is 160 kHz (DESIGN.md §3)
    for ax in (a, b):
        sh1 = _lines_by_label(ax)["SH1"]
        f = np.asarray(sh1.get_xdata())
        assert f.min() > 160.0
        assert f.min() < 161.0  # and the curve does start just above it
        sh3 = _lines_by_label(ax)["SH3"]
        assert np.asarray(sh3.get_xdata()).min() > 480.0
        y = np.asarray(sh1.get_ydata())
        assert np.all(np.isfinite(y)) and np.all(y > 0)
    # the group velocity is the exact one, c_g -> 0 at cutoff, c_g < cT above it
    cg = np.asarray(_lines_by_label(b)["SH1"].get_ydata())
    assert cg.min() < 100 and cg.max() < 3200
    # dashed cutoffs at 160, 320, 480 kHz on both axes
    xs = sorted(round(float(v.get_xdata()[0]), 6) for v in out["cutoffs"])
    assert xs == [160.0, 160.0, 320.0, 320.0, 480.0, 480.0]
    assert all(v.get_linestyle() == "--" for v in out["cutoffs"])
    # operating point: 19.9 mm, 2270 m/s (exact), with values in the legends
    p_lam, p_cg = out["operating"]
    assert p_lam.get_xdata()[0] == pytest.approx(227.0)
    assert p_lam.get_ydata()[0] == pytest.approx(19.9, abs=0.05)
    assert p_cg.get_ydata()[0] == pytest.approx(2270, abs=1)
    assert "19.9 mm" in p_lam.get_label()
    assert "2270 m/s" in p_cg.get_label()
    legend_texts = [t.get_text() for ax in (a, b) for t in ax.get_legend().get_texts()]
    assert any("19.9 mm" in t for t in legend_texts)
    assert any("2270 m/s" in t for t in legend_texts)


def test_dispersion_thin_plate_and_errors():
    fig, (a, b) = gp.new_figure(1, 2, figsize=(10, 4))
    # 5 mm plate: SH1 cutoff 320 kHz; with f_max 300 kHz SH1 is not drawn at all
    out = gp.plot_dispersion(a, b, MILD_STEEL, 0.005, modes=("SH0", "SH1"), f_max=300e3)
    assert [ln.get_label() for ln in out["wavelength"]] == ["SH0"]
    assert out["cutoffs"] == [] and out["operating"] == []
    # an operating point below its mode's cutoff is a PhysicsError naming the cutoff
    fig, (a, b) = gp.new_figure(1, 2, figsize=(10, 4))
    with pytest.raises(PhysicsError, match="cutoff"):
        gp.plot_dispersion(a, b, MILD_STEEL, 0.005, operating=("SH1", 227e3))
    with pytest.raises(GwmapError):
        gp.plot_dispersion(a, b, MILD_STEEL, 0.01, modes=())


# -- directivity (Figs. 7, 9) -------------------------------------------------------------


def test_directivity_polar_overlay_and_hpbw(tmp_path):
    emat = PPMEmat(rows=6, period=0.02, aperture=0.03, receiver_offset=0.03)
    k = wavenumber("SH1", 227e3, 0.01, MILD_STEEL.shear_velocity)
    th = np.linspace(-np.pi, np.pi, 721)
    hpbw = emat.half_power_beamwidth(k)
    fig, ax = gp.new_figure(figsize=(6, 5), subplot_kw={"projection": "polar"})
    first = gp.plot_directivity(ax, th, 5.0 * emat.directivity(th, k), hpbw=hpbw, label="analytic")
    second = gp.plot_directivity(ax, th, 0.3 * emat.directivity(th, k) ** 2, label="simulated")
    _saved_png(fig, tmp_path, "directivity")
    assert len(ax.get_lines()) == 2
    for out in (first, second):  # each curve normalised to 1
        assert np.nanmax(out["line"].get_ydata()) == pytest.approx(1.0)
    # both lobes shaded (bidirectional), symmetric about 0 and 180 deg
    assert len(first["hpbw"]) == 2 and second["hpbw"] == []
    front = first["hpbw"][0].get_xy()[:, 0]
    assert front.max() == pytest.approx(hpbw / 2) and front.min() == pytest.approx(-hpbw / 2)
    back = first["hpbw"][1].get_xy()[1:-1, 0]
    assert back.mean() == pytest.approx(np.pi)
    texts = [t.get_text() for t in second["legend"].get_texts()]
    assert "analytic" in texts and "simulated" in texts
    assert f"HPBW {np.degrees(hpbw):.1f} deg" in texts
    assert "[deg]" in ax.get_xlabel()


def test_directivity_needs_polar_axes_and_matching_shapes():
    fig, ax = gp.new_figure()
    with pytest.raises(GwmapError, match="polar"):
        gp.plot_directivity(ax, [0, 1], [1, 1])
    fig, pax = gp.new_figure(subplot_kw={"projection": "polar"})
    with pytest.raises(GwmapError, match="shape"):
        gp.plot_directivity(pax, [0, 1, 2], [1, 1])
    with pytest.raises(GwmapError, match="zero"):
        gp.plot_directivity(pax, [0, 1], [0, 0])


# -- scenario (Figs. 4, 10) ---------------------------------------------------------------


def test_scenario_geometry_in_mm_and_poses(tmp_path):
    s = np.linspace(0, 1, 30)
    pos = np.column_stack([0.05 + 0.1 * s, np.full_like(s, 0.05)])
    poses = np.repeat(pos, 3, axis=0)
    angles = np.tile(np.radians([0.0, 45.0, 90.0]), len(pos))
    fig, ax = gp.new_figure(figsize=(8, 5))
    out = gp.plot_scenario(ax, OUTLINE, [HOLE], [WALL_LOSS], PATH, poses, angles,
                           receiver_offset=0.01, every=4)
    _saved_png(fig, tmp_path, "scenario")
    assert ax.get_xlabel() == "x [mm]" and ax.get_ylabel() == "y [mm]"
    assert ax.get_aspect() == 1.0
    assert out["plate"].get_xy()[:, 0].max() == pytest.approx(500.0)
    assert to_rgba(out["holes"][0].get_facecolor()) == to_rgba("white")
    assert out["wall_loss"][0].get_hatch() == "//"
    assert out["wall_loss_labels"][0].get_text() == "4.0 mm"
    assert out["wall_loss_labels"][0].get_position() == pytest.approx((400.0, 85.0))
    np.testing.assert_allclose(out["path"].get_xydata(), PATH * 1e3)
    # every 4th of 90 poses, arrows both ways along the wave axis
    sel = np.arange(0, 90, 4)
    plus, minus = out["probes"]
    assert plus.N == minus.N == sel.size
    np.testing.assert_allclose(plus.U, -minus.U)
    np.testing.assert_allclose(np.arctan2(plus.V, plus.U), angles[sel], atol=1e-12)
    # receivers at +-s along the axis, in mm
    rm, rp = out["receivers"]
    u = np.column_stack([np.cos(angles[sel]), np.sin(angles[sel])])
    np.testing.assert_allclose(rp.get_xydata(), (poses[sel] + 0.01 * u) * 1e3)
    np.testing.assert_allclose(rm.get_xydata(), (poses[sel] - 0.01 * u) * 1e3)
    labels = [t.get_text() for t in out["legend"].get_texts()]
    assert {"plate", "hole", "wall loss", "robot path"} <= set(labels)


def test_scenario_poses_with_angle_column_and_bad_input():
    fig, ax = gp.new_figure()
    poses = np.array([[0.1, 0.1, 0.0], [0.2, 0.1, np.pi / 2]])
    out = gp.plot_scenario(ax, OUTLINE, probe_positions=poses)
    assert out["probes"][0].N == 2 and out["receivers"] == []
    np.testing.assert_allclose(np.arctan2(out["probes"][0].V, out["probes"][0].U), [0, np.pi / 2],
                               atol=1e-12)
    with pytest.raises(GwmapError, match="probe_angles"):
        gp.plot_scenario(ax, OUTLINE, probe_positions=poses[:, :2], receiver_offset=0.01)
    with pytest.raises(GwmapError, match="receiver_offset"):
        gp.plot_scenario(ax, OUTLINE, probe_positions=poses, receiver_offset=-0.01)
    with pytest.raises(GwmapError, match="every"):
        gp.plot_scenario(ax, OUTLINE, probe_positions=poses, every=0)
    with pytest.raises(GwmapError, match="outline"):
        gp.plot_scenario(ax, OUTLINE[:, :1])
    with pytest.raises(GwmapError, match="wall_loss"):
        gp.plot_scenario(ax, OUTLINE, wall_loss=[HOLE])


# -- signals (Fig. 8) ---------------------------------------------------------------------


def _bump(t, t0, w=8e-6):
    return np.exp(-(((t - t0) / w) ** 2))


def test_ascan_in_microseconds(tmp_path):
    t = np.arange(0, 300e-6, 1e-7)
    x = np.vstack([_bump(t, 20e-6), -_bump(t, 120e-6)]) * np.sin(2 * np.pi * 227e3 * t)
    fig, ax = gp.new_figure(figsize=(8, 4))
    out = gp.plot_ascan(ax, t, x)
    _saved_png(fig, tmp_path, "ascan")
    assert "[us]" in ax.get_xlabel()
    assert "[a.u.]" in ax.get_ylabel()
    assert [ln.get_label() for ln in out["lines"]] == ["receiver -", "receiver +"]
    assert out["lines"][0].get_xdata()[-1] == pytest.approx(t[-1] * 1e6)
    with pytest.raises(GwmapError, match="shape"):
        gp.plot_ascan(ax, t, x[:, :-1])
    with pytest.raises(GwmapError, match="labels"):
        gp.plot_ascan(ax, t, x, labels=("only one",))


@dataclass(frozen=True)
class _Echo:
    time: float
    side: int
    amplitude: float
    range: float


def test_echo_envelopes_markers_by_side(tmp_path):
    t = np.arange(0, 400e-6, 1e-7)
    env = np.vstack([_bump(t, 20e-6) + 0.5 * _bump(t, 150e-6) + 0.3 * _bump(t, 250e-6),
                     _bump(t, 20e-6) + 0.6 * _bump(t, 180e-6)])
    echoes = [(150e-6, -1, 0.5, 0.170), _Echo(180e-6, +1, 0.6, 0.200),
              (250e-6, -1, None, 0.283)]
    fig, ax = gp.new_figure(figsize=(8, 4))
    out = gp.plot_echo_envelopes(ax, t, env, echoes, direct_end=45e-6)
    _saved_png(fig, tmp_path, "envelopes")
    assert "[us]" in ax.get_xlabel()
    assert sorted(out["echoes"]) == [-1, 1]
    minus, plus = out["echoes"][-1], out["echoes"][1]
    np.testing.assert_allclose(minus.get_xdata(), [150.0, 250.0])
    # a missing amplitude is read off that side's envelope
    assert minus.get_ydata()[1] == pytest.approx(0.3, abs=1e-3)
    assert plus.get_xdata()[0] == pytest.approx(180.0)
    # markers take the colour of their receiver's envelope
    assert to_rgba(minus.get_markerfacecolor()) == to_rgba(out["lines"][0].get_color())
    assert to_rgba(plus.get_markerfacecolor()) == to_rgba(out["lines"][1].get_color())
    assert to_rgba(minus.get_markerfacecolor()) != to_rgba(plus.get_markerfacecolor())
    assert sorted(tx.get_text() for tx in out["labels"]) == ["170 mm", "200 mm", "283 mm"]
    zone = out["dead_zone"]  # a Rectangle (matplotlib >= 3.9) or Polygon
    xs = zone.get_patch_transform().transform(zone.get_path().vertices)[:, 0]
    assert xs.min() == pytest.approx(0.0) and xs.max() == pytest.approx(45.0)
    with pytest.raises(GwmapError, match="side"):
        gp.plot_echo_envelopes(ax, t, env, [(150e-6, 0, 0.5, 0.17)])
    with pytest.raises(GwmapError, match="shape"):
        gp.plot_echo_envelopes(ax, t, env[:1])


# -- evaluation ---------------------------------------------------------------------------


def test_range_fit_title_and_missing(tmp_path):
    rng = np.random.default_rng(0)
    ref = np.linspace(0.1, 0.3, 40)
    est = ref + rng.normal(0, 0.01, ref.size)
    est[::7] = np.nan
    fig, ax = gp.new_figure(figsize=(8, 4))
    out = gp.plot_range_fit(ax, ref, est, nmse=0.8123)
    _saved_png(fig, tmp_path, "range_fit")
    title = ax.get_title()
    assert "0.81" in title and "reference work: 0.78" in title
    assert "[mm]" in ax.get_ylabel()
    np.testing.assert_allclose(out["reference"].get_ydata(), ref * 1e3)
    assert "34 of 40" in out["estimate"].get_label()
    # without nmse, the DESIGN.md §4 fit is computed over the pairs with an estimate
    fig, ax = gp.new_figure(figsize=(8, 4))
    gp.plot_range_fit(ax, ref, est)
    ok = np.isfinite(est)
    want = 1 - np.sum((ref[ok] - est[ok]) ** 2) / np.sum((ref[ok] - ref[ok].mean()) ** 2)
    assert f"NMSE = {want:.2f}" in ax.get_title()
    fig, ax = gp.new_figure(figsize=(8, 4))
    gp.plot_range_fit(ax, ref, np.full_like(ref, np.nan))
    assert "n/a" in ax.get_title() and "reference work: 0.78" in ax.get_title()
    # with the on-axis estimate: both fits in the title, both series drawn
    axis = np.where(np.arange(ref.size) % 2 == 0, ref, np.nan)
    fig, ax = gp.new_figure(figsize=(8, 4))
    out = gp.plot_range_fit(ax, ref, est, on_axis=axis)
    assert "1.00 on-axis" in ax.get_title() and f"{want:.2f} first echo" in ax.get_title()
    assert "20 of 40" in out["on_axis"].get_label() and "34 of 40" in out["estimate"].get_label()


# -- occupancy map (Fig. 11) --------------------------------------------------------------


def test_map_image_overlay_path_boundary(tmp_path):
    p = np.full((30, 50), 0.5)
    p[0, :] = 0.9  # bottom row occupied
    p[5:10, 10:20] = 0.1
    p[12, 12] = 0.65  # at the threshold: not occupied
    p[20, 30] = np.nan
    extent = (0.0, 0.5, 0.0, 0.3)
    fig, ax = gp.new_figure(figsize=(7, 5))
    out = gp.plot_map(ax, p, extent, path=PATH, true_boundary=[_ring(OUTLINE), _ring(HOLE)])
    cbar = fig.colorbar(out["image"], ax=ax, label="Occupancy probability [-]")
    _saved_png(fig, tmp_path, "map")
    assert ax.get_xlabel() == "x [mm]" and ax.get_ylabel() == "y [mm]"
    assert out["image"].get_extent() == pytest.approx([0.0, 500.0, 0.0, 300.0])
    assert out["image"].origin == "lower"
    assert out["image"].get_clim() == (0.0, 1.0)
    assert out["image"].get_cmap().name == "gray_r"
    assert cbar.mappable is out["image"]
    rgba = out["occupied"].get_array()
    occupied = rgba[..., 3] > 0
    np.testing.assert_array_equal(occupied, np.nan_to_num(p) > 0.65)
    assert to_rgba(tuple(rgba[0, 0])) == pytest.approx(to_rgba((1.0, 0.9, 0.0)))
    assert out["path"].get_color() == "red"
    np.testing.assert_allclose(out["path"].get_xydata(), PATH * 1e3)
    segs = out["boundary"].get_segments()
    assert len(segs) == 2
    np.testing.assert_allclose(segs[1], _ring(HOLE) * 1e3)
    assert to_rgba(out["boundary"].get_colors()[0]) == to_rgba("cyan")
    assert ax.get_xlim() == pytest.approx((0.0, 500.0))


def test_map_bad_input():
    fig, ax = gp.new_figure()
    with pytest.raises(GwmapError, match="extent"):
        gp.plot_map(ax, np.zeros((3, 3)), (0.1, 0.0, 0.0, 0.1))
    with pytest.raises(GwmapError, match="probability"):
        gp.plot_map(ax, np.zeros(3), (0.0, 0.1, 0.0, 0.1))
    with pytest.raises(GwmapError, match="occupied_threshold"):
        gp.plot_map(ax, np.zeros((3, 3)), (0.0, 0.1, 0.0, 0.1), occupied_threshold=2.0)
