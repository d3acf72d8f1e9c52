"""Ranging: plant-and-recover on synthetic A-scan pairs with exact SH1 dispersion,
and a full-wave edge ranged to within 1 mm.

Synthetic echoes are propagated in the frequency domain with the exact SH1
wavenumber k(w) = sqrt(w^2/cT^2 - (pi/d)^2) (Graff 1975, sec. 8.1) and 2-D
cylindrical spreading 1/sqrt(L); an echo from side c at range R reaches the
receiver on side c after a path 2R - s and the other after 2R + s (DESIGN.md
section 3, pseudo pulse-echo).
"""

import math

import numpy as np
import pytest

from gwmap.physics import ToneBurst, group_velocity
from gwmap.ranging import RangingConfig, range_scans
from gwmap.scans import ScanHeader, ScanSet

CT, D, F0, S = 3200.0, 0.010, 227e3, 0.040
DT = 2.5e-7
N = 2400


def _propagate(path_lengths, amplitudes):
    """Sum of bursts propagated over the given paths with exact SH1 dispersion."""
    burst = ToneBurst(F0, 7)
    nfft = 4 * N
    t = np.arange(nfft) * DT
    spec = np.fft.rfft(burst(t))
    f = np.fft.rfftfreq(nfft, DT)
    fc = CT / (2 * D)
    k = 2 * np.pi * np.sqrt(np.maximum(f**2 - fc**2, 0.0)) / CT
    kap = 2 * np.pi * np.sqrt(np.maximum(fc**2 - f**2, 0.0)) / CT
    out = np.zeros(N)
    for L, a in zip(path_lengths, amplitudes):
        out += a * np.fft.irfft(spec * np.exp(-1j * k * L - kap * L), nfft)[:N]
    return out


def _frame(echoes, direct=True):
    """(2, N) pair: direct wave over s at both receivers plus echoes [(R, side, amp)]."""
    pair = []
    for rec_side in (-1, 1):
        paths, amps = [], []
        if direct:
            paths.append(S)
            amps.append(1.0)
        for R, side, amp in echoes:
            L = 2 * R - S if side == rec_side else 2 * R + S
            paths.append(L)
            amps.append(amp * math.sqrt(2 * R / L))
        pair.append(_propagate(paths, amps))
    return np.array(pair)


def _scanset(frames, with_reference=True):
    burst = ToneBurst(F0, 7)
    ref = _frame([]) if with_reference else None
    n = len(frames)
    header = ScanHeader(
        n_samples=N, dt=DT, t0=0.0, excitation=burst.samples(DT)[1], receiver_offset=S, frequency=F0,
        group_velocity=group_velocity("SH1", F0, D, CT),
        references=(ref[None] if with_reference else np.zeros((0, 2, N))).astype(np.float32),
        metadata={"thickness_m": D, "shear_velocity_m_s": CT, "mode": "SH1"},
    )  # fmt: skip
    return ScanSet(
        header=header,
        samples=np.array(frames, dtype=np.float32),
        poses=np.zeros((n, 3)),
        probe_positions=np.zeros((n, 2)),
        probe_angles=np.zeros(n),
        reference_index=np.zeros(n, np.int32) if with_reference else -np.ones(n, np.int32),
        frame_index=np.arange(n),
    )


PLANTED = [
    [(0.120, 1, 0.4)],
    [(0.095, -1, 0.5), (0.260, 1, 0.3)],
    [(0.150, 1, 0.35), (0.150, -1, 0.35)],
    [(0.310, -1, 0.3), (0.420, -1, 0.25)],
    [(0.070, 1, 0.5), (0.118, -1, 0.4)],  # overlapping in time at the receivers
]


@pytest.mark.parametrize("directional", [True, False])
def test_plant_and_recover_dispersion(directional):
    """Every planted echo is found on its side within 1 mm; nothing else is reported
    (in particular not the direct wave, which the reference removes)."""
    scans = _scanset([_frame(e) for e in PLANTED])
    echoes = range_scans(scans, RangingConfig(method="dispersion", directional=directional))
    for k, planted in enumerate(PLANTED):
        m = echoes.frame == k
        got = sorted(zip(echoes.side[m].tolist(), echoes.range[m].tolist()))
        want = sorted((side, R) for R, side, _ in planted)
        if not directional and k == 4:
            continue  # pairing by peaks cannot separate echoes 2 s apart; the directional filter can
        assert [g[0] for g in got] == [w[0] for w in want], f"frame {k}: sides {got} vs {want}"
        for (_, r_got), (_, r_want) in zip(got, want):
            assert abs(r_got - r_want) < 1e-3, f"frame {k}: {r_got * 1e3:.2f} mm vs {r_want * 1e3:.2f} mm"


def test_direct_wave_alone_gives_no_echo():
    scans = _scanset([_frame([])])
    assert len(range_scans(scans)) == 0


def test_without_reference_the_direct_wave_is_gated_not_counted():
    """No reference: the direct wave must not be reported as an echo (the reference
    work disregards the first arrival); an echo beyond the dead zone still is."""
    scans = _scanset([_frame([(0.200, 1, 0.4)])], with_reference=False)
    e = range_scans(scans)
    assert len(e) == 1 and e.side[0] == 1 and abs(e.range[0] - 0.200) < 1e-3


def test_dispersion_compensation_removes_the_envelope_bias():
    """Near cutoff SH1 is strongly dispersive: the time-domain envelope peak of a
    7-cycle burst runs ahead of L / c_g(f0) (Wilcox 2003). At R = 400 mm the
    envelope method is off by more than 2 mm, the compensated one by < 0.5 mm."""
    scans = _scanset([_frame([(0.400, 1, 0.3)])])
    r_env = range_scans(scans, RangingConfig(method="envelope", directional=False)).range
    r_disp = range_scans(scans, RangingConfig(method="dispersion")).range
    assert len(r_env) == 1 and len(r_disp) == 1
    assert abs(r_env[0] - 0.400) > 2e-3
    assert abs(r_disp[0] - 0.400) < 0.5e-3


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_noise_does_not_create_echoes(dtype):
    rng = np.random.default_rng(1)
    f = _frame([(0.180, -1, 0.3)]) + 0.01 * rng.standard_normal((2, N))
    scans = _scanset([f.astype(dtype)])
    e = range_scans(scans)
    assert len(e) == 1 and e.side[0] == -1 and abs(e.range[0] - 0.180) < 1e-3


@pytest.mark.slow
def test_full_wave_edge_is_ranged_within_1mm():
    """A straight free edge at a known normal distance, full-wave simulated: the
    chain's fixed delay is calibrated on the reference run, not by a constant."""
    from gwmap.scenario import parse_scenario
    from gwmap.simulate.fdtd_model import FdtdModel

    text = """
name: one-edge
plate: {thickness_mm: 10, outline_mm: [[0, 0], [420, 0], [420, 240], [0, 240]]}
transducer: {frequency_khz: 227, directions_deg: [0]}
robot: {path_mm: [[110, 120]], heading: 180}
simulation: {duration_us: 150}
"""
    sc = parse_scenario(text)
    model = FdtdModel(sc)
    frame = model.frame(0)
    header = model.header()
    scans = ScanSet(
        header=header, samples=frame[None], poses=model.plan.poses, probe_positions=model.plan.positions,
        probe_angles=model.plan.angles, reference_index=np.array([model.reference_index(0)], np.int32),
        frame_index=np.array([0]),
    )  # fmt: skip
    e = range_scans(scans)
    # heading 180 deg, direction 0: the + side looks at the edge x = 0, 110 mm away
    plus = e.range[(e.side > 0) & (e.order == 0)]
    assert len(plus) == 1
    assert abs(plus[0] - 0.110) < 1e-3, f"ranged {plus[0] * 1e3:.2f} mm"
