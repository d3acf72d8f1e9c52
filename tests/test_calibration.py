"""The chain-delay calibration (gwmap.simulate.calibration): plant and recover, and
calibration and ranging agreeing on a free edge.

The calibration receiver line sits on the EMAT axis at CALIBRATION_DISTANCE D from
the EMAT centre (a one-way path of length D). The default ranger's delay tau is the
one at which the dispersion-compensated envelope (Wilcox 2003) of that pulse peaks at
D; the envelope ranger's is the correlation-envelope peak time minus D / c_g. Synthetic
pulses are propagated with the exact SH1 wavenumber k(w) = sqrt(w^2/cT^2 - (pi/d)^2)
(Graff 1975, sec. 8.1); DESIGN.md section 3.
"""

import json
import math

import numpy as np
import pytest

import synthetic_sh

from gwmap.errors import SimulationError
from gwmap.physics import ToneBurst, group_velocity
from gwmap.ranging import range_scans
from gwmap.scans import ScanSet
from gwmap.scenario import parse_scenario
from gwmap.simulate import calibration
from gwmap.simulate.calibration import CALIBRATION_DISTANCE, ENVELOPE_DELAY_KEY, dispersion_delay, envelope_delay
from gwmap.simulate.rays import RayModel

CT, THICK, F0 = 3200.0, 0.010, 227e3
DT = 1.0 / (16 * F0)
N = 2048
BURST = ToneBurst(F0, 7)
EXC = BURST.samples(DT)[1]
CG = group_velocity("SH1", F0, THICK, CT)


def sh1_pulse(L, tau, n=N):
    """The burst after a one-way path L [m] with exact SH1 dispersion, delayed by tau [s]."""
    return synthetic_sh.sh1_pulse(EXC, L, tau, n, DT, CT, THICK)


@pytest.mark.parametrize("tau", [-0.83e-6, 0.0, 0.1234e-6, 2.37e-6, 11.1e-6])
def test_dispersion_delay_recovers_a_planted_delay(tau):
    """A pulse dispersed over D and delayed by tau (between samples, either sign, up to
    ~25 mm of path): the calibration recovers tau within 1e-9 s. Its tolerance on the
    peak, 1e-6 m, is 4.4e-10 s at c_g = 2270 m/s; the compensated peak of an exact
    pulse lies at its path length to ~1e-7 m (tests/test_signal.py)."""
    trace = 0.37 * sh1_pulse(CALIBRATION_DISTANCE, tau)
    got = dispersion_delay(trace, EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1)
    assert abs(got - tau) < 1e-9, (got - tau)
    # with the scan file's (shorter) sample count the operator is the ranger's: same delay
    got_n = dispersion_delay(trace[:1500], EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1, n_samples=1500)
    assert abs(got_n - tau) < 1e-9, (got_n - tau)


def test_envelope_delay_recovers_a_planted_delay_without_dispersion():
    """A replica of the burst after D at a constant speed c and a delay tau: the
    correlation envelope peaks at D / c + tau; recovered within dt / 100 (parabolic
    refinement of the ~60 us wide envelope)."""
    c, tau = 2500.0, 1.7e-6
    t = np.arange(N) * DT
    trace = BURST(t - CALIBRATION_DISTANCE / c - tau)
    got = envelope_delay(trace, EXC, DT, CALIBRATION_DISTANCE, c)
    assert abs(got - tau) < DT / 100, (got - tau) / DT


def test_the_envelope_estimate_is_biased_near_cutoff():
    """SH1 at 227 kHz in 10 mm steel (f_c = 160 kHz): the time-domain envelope of the
    dispersed burst does not peak at D / c_g(f0), so the envelope method's delay is off
    by > 0.2 us (~0.5 mm of path) where the dispersion method's is exact: the reason
    the default ranger needs its own calibration."""
    tau = 0.5e-6
    trace = sh1_pulse(CALIBRATION_DISTANCE, tau)
    assert abs(envelope_delay(trace, EXC, DT, CALIBRATION_DISTANCE, CG) - tau) > 0.2e-6
    assert abs(dispersion_delay(trace, EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1) - tau) < 1e-9


def test_bad_calibration_inputs_raise():
    trace = sh1_pulse(CALIBRATION_DISTANCE, 0.0)
    with pytest.raises(SimulationError, match="longer than the ranging FFT"):
        dispersion_delay(trace, EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1, n_samples=100)
    with pytest.raises(SimulationError, match="did not converge"):
        # one Newton step from the coarse (1 mm grid) estimate leaves ~1e-5 m
        dispersion_delay(sh1_pulse(CALIBRATION_DISTANCE, 1.234e-6), EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1,
                         max_iter=1)  # fmt: skip


# --- the models -----------------------------------------------------------------


def one_edge(heading, x_mm, duration_us=260):
    """1 x 1 m plate, EMAT at (x_mm, 500) mm facing the edge x = 0 on its + side (heading
    180 deg) or - side (heading 0); the other edges are out of the window."""
    data = {
        "name": "one-edge",
        "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [1000, 0], [1000, 1000], [0, 1000]]},
        "transducer": {"frequency_khz": 227, "directions_deg": [0]},
        "robot": {"path_mm": [[x_mm, 500]], "heading": heading},
        "simulation": {"model": "ray", "duration_us": duration_us},
    }
    return parse_scenario(json.dumps(data))


def scan_set(model):
    plan = model.plan
    frames = np.stack([model.frame(k) for k in range(model.n_frames)])
    ref = np.array([model.reference_index(k) for k in range(model.n_frames)], np.int32)
    return ScanSet(model.header(), frames, plan.poses, plan.positions, plan.angles, ref, np.arange(model.n_frames))


@pytest.mark.parametrize("heading, side", [(180, 1), (0, -1)])
def test_calibration_and_ranging_agree_on_a_free_edge(heading, side):
    """A straight free edge on the EMAT axis at R = (D + s) / 2 = 120 mm, so that the
    echo's path (2R - s) is the calibration path D: the default (dispersion) ranger,
    with the delay calibrated on the ray model's exact calibration pulse, puts it at
    R within 0.1 mm on the side facing it, and nothing on the other. Budget (of the range, half the path): the
    ranging grid (<= 1 mm) with parabolic refinement < 1e-6 m; the far-field echo
    against the exact line-to-line calibration pulse <= 0.01 us (tests/test_rays.py),
    0.01 mm; the edge's R = +1 adds no phase. Measured: 0.006 mm."""
    s = 0.04
    R = (CALIBRATION_DISTANCE + s) / 2
    model = RayModel(one_edge(heading, R * 1e3))
    assert model.scenario.transducer.emat.receiver_offset == s
    echoes = range_scans(scan_set(model))
    first = echoes.first_ranges()[0]
    col = 1 if side > 0 else 0
    assert abs(first[col] - R) < 1e-4, (first[col] - R) * 1e3
    assert np.isnan(first[1 - col]), first


def test_both_models_use_the_one_calibration_and_record_both_delays():
    """FdtdModel and RayModel calibrate with the same routines (no copy) at the same
    distance, and the scan file's metadata carries the dispersion ranger's delay as
    calibration_delay_s and the envelope ranger's under its own key."""
    from gwmap.simulate import fdtd_model, rays

    for mod in (fdtd_model, rays):
        assert mod.dispersion_delay is calibration.dispersion_delay
        assert mod.envelope_delay is calibration.envelope_delay
        assert mod.CALIBRATION_DISTANCE == CALIBRATION_DISTANCE
    m = RayModel(one_edge(180, 120, duration_us=150))
    meta = m.header().metadata
    assert meta["calibration_delay_s"] == m.calibration_delay
    assert meta[ENVELOPE_DELAY_KEY] == m.calibration_delay_envelope
    assert math.isfinite(m.calibration_delay) and m.calibration_delay != m.calibration_delay_envelope


@pytest.mark.parametrize("duration_us, cycles", [(2, 7), ("auto", 1000)])
def test_a_calibration_that_cannot_converge_names_the_scenario_fields(duration_us, cycles):
    """A window too short for the 0.2 m calibration pulse, or a burst too long for it, stops
    the ray model's set-up with one line naming simulation.duration_us and transducer.cycles;
    dispersion_delay alone (gwmap calibrate's measured data) says what the window must hold."""
    data = {"name": "cal", "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [500, 0], [500, 500], [0, 500]]},
            "transducer": {"frequency_khz": 227, "cycles": cycles, "directions_deg": [0]},
            "robot": {"path_mm": [[250, 250]], "heading": 0},
            "simulation": {"model": "ray", "duration_us": duration_us}}  # fmt: skip
    with pytest.raises(SimulationError, match="did not converge") as err:
        RayModel(parse_scenario(json.dumps(data)))
    msg = str(err.value)
    assert "simulation.duration_us" in msg and "transducer.cycles" in msg and "0.2 m" in msg and "\n" not in msg
    with pytest.raises(SimulationError, match="the time window must hold the one-way pulse over 200 mm"):
        dispersion_delay(sh1_pulse(CALIBRATION_DISTANCE, 1.234e-6), EXC, DT, CALIBRATION_DISTANCE, CG, THICK, CT, 1,
                         max_iter=1)  # fmt: skip
