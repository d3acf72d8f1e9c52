"""Side separation of off-axis echoes (ray model): a straight free edge seen at
bearing theta = 0-20 deg off the + axis leaves no phantom on the - side.

Physics. The EMAT transmits from its centre and listens with two receivers at
+-s a (s = ``receiver_offset`` = 40 mm, a the unit wave axis). A straight free
edge at normal distance d (unit normal n towards it, n . a = cos theta) reflects
SH with unit coefficient, so its echo comes from the image source I = 2 d n of
the EMAT centre (Allen & Berkley 1979; Neumann boundary: same sign). The
receivers hear it over the paths

    x0 = |I - s a| = sqrt(4 d^2 + s^2 - 4 d s cos theta)     (+ receiver)
    x1 = |I + s a| = sqrt(4 d^2 + s^2 + 4 d s cos theta)     (- receiver)

so ranging puts the echo at R = (x0 + s) / 2 on the + side, and the - receiver's
copy arrives Delta = x1 - x0 ~ 2 s cos(theta) later (far field). Ranging
(:func:`gwmap.ranging._directional`) cancels that copy with a shift of exactly
2 s; off the axis it misses by 2 s (1 - cos theta), and the residue shows as a
phantom echo on the - side near R + s. The estimation stage
(:mod:`gwmap.estimation.sides`) re-cancels each candidate with the measured
Delta and drops the phantoms. Image-source range correction
(:func:`gwmap.estimation.bearing.corrected_range`): x0^2 + x1^2 = 2 |I|^2 + 2 s^2,
so d = sqrt((x0^2 + x1^2 - 2 s^2) / 8), exact for a wall at any bearing.

Set-up. A 2 m x 2 m plate, one pose 150 mm from the edge x = 0, heading 180 deg,
the EMAT turned by theta (``directions_deg``), so the edge's normal lies theta
off the + axis. The time window (300 us: max range ~325 mm) holds only that
edge's echo: the other edges are >= 1000 mm away (paths >= 2 m, and longer for
corners).

Tolerances.

* Raw range R against (x0 + s) / 2: 1 mm, one cell of the 1 mm path grid
  (:func:`gwmap.ranging._path_grid`; the parabolic peak refinement is far better,
  measured <= 0.14 mm here).
* Corrected range against d: 0.3 mm (the image-source correction is exact for a
  wall; what is left is the error of the measured x0 and Delta: measured <= 0.15 mm
  at 20 deg, growing with theta like the raw range's error).
* Measured Delta against x1 - x0: 0.3 mm (measured <= 0.03 mm).
* Phantom: no - side echo above 0.1 of the + side echo's amplitude (the issue's
  bound). It is checked at the default threshold (0.1 of the direct wave) and at
  a sensitive one, 0.02 of the direct wave, low enough that a wrong-side peak of
  0.1 of the echo would be picked (asserted).
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from gwmap.estimation import estimate_echoes
from gwmap.probe import ProbePhysics
from gwmap.ranging import RangingConfig, path_envelopes, range_scans
from gwmap.scans import read_scans
from gwmap.scenario import parse_scenario
from gwmap.simulate.acquire import acquire

MM = 1e-3
D = 150 * MM  # the edge's normal distance
S = 40 * MM  # receiver offset
THETAS = (0.0, 5.0, 10.0, 15.0, 20.0)
#: inside the gap of the re-cancellation (see test_phantom_gap_below_half_a_millimetre)
GAP_THETA = 6.0
PHANTOM = 0.1  # the bound, relative to the + side echo
SENSITIVE = 0.02  # threshold relative to the direct wave, see the module docstring
RANGE_TOL = 1.0 * MM
CORRECTED_TOL = 0.3 * MM
DELAY_TOL = 0.3 * MM


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    thetas = THETAS + (GAP_THETA,)
    data = {
        "name": "sides",
        "plate": {"thickness_mm": 10, "outline_mm": [[0, 0], [2000, 0], [2000, 2000], [0, 2000]]},
        "transducer": {"frequency_khz": 227, "receiver_offset_mm": S / MM, "directions_deg": list(thetas)},
        "robot": {"path_mm": [[D / MM, 1000]], "heading": 180},
        "simulation": {"model": "ray", "duration_us": 300},
    }
    sc = parse_scenario(json.dumps(data))  # JSON is YAML
    path = tmp_path_factory.mktemp("sides") / "scans.h5"
    acquire(sc, path)
    scans = read_scans(path)
    probe = ProbePhysics.from_header(scans.header, sc.transducer)
    # only the first edge's echo fits in the window
    assert 2 * D < probe.max_path and probe.max_range < 1.0 - 1e-3
    _, _, ref_peak = path_envelopes(scans, "dispersion", directional=True)
    return {"thetas": thetas, "sc": sc, "scans": scans, "probe": probe, "ref_peak": ref_peak}


def _geometry(theta_deg):
    c = math.cos(math.radians(theta_deg))
    x0 = math.sqrt(4 * D**2 + S**2 - 4 * D * S * c)
    x1 = math.sqrt(4 * D**2 + S**2 + 4 * D * S * c)
    return (x0 + S) / 2, x1 - x0


def _frame(survey, theta):
    return survey["thetas"].index(theta)


def _sides(echoes, f):
    plus = (echoes.frame == f) & (echoes.side == 1)
    minus = (echoes.frame == f) & (echoes.side == -1)
    return np.nonzero(plus)[0], np.nonzero(minus)[0]


def _phantom_ratio(echoes, f):
    """Largest - side amplitude over the + side echo's (0: no - side echo)."""
    plus, minus = _sides(echoes, f)
    assert len(plus) == 1, echoes.range[plus]
    return float(echoes.amplitude[minus].max() / echoes.amplitude[plus[0]]) if len(minus) else 0.0


def _estimates(survey, threshold):
    sc = survey["sc"]
    config = sc.mapping if threshold is None else dataclasses.replace(sc.mapping, threshold=threshold)
    return estimate_echoes(survey["scans"], survey["probe"], config)


@pytest.fixture(scope="module")
def estimates(survey):
    return {t: _estimates(survey, t) for t in (None, SENSITIVE)}


@pytest.mark.parametrize("threshold", [None, SENSITIVE], ids=["default", "sensitive"])
@pytest.mark.parametrize("theta", THETAS)
def test_off_axis_edge_on_the_right_side_without_phantom(survey, estimates, theta, threshold):
    """The + side has the edge's echo at R = (x0 + s) / 2 (1 mm), corrected to d
    (0.3 mm), with Delta = x1 - x0 (0.3 mm); the - side has no echo above 0.1 of it."""
    est = estimates[threshold]
    f = _frame(survey, theta)
    e = est.echoes
    plus, minus = _sides(e, f)
    R, delta = _geometry(theta)
    assert len(plus) == 1, (theta, e.range[plus])
    p = plus[0]
    assert abs(e.range[p] - R) < RANGE_TOL, (theta, e.range[p], R)
    assert abs(est.corrected[p] - D) < CORRECTED_TOL, (theta, est.corrected[p])
    assert abs(est.delay[p] - delta) < DELAY_TOL, (theta, est.delay[p], delta)
    if threshold is not None:  # a phantom of 0.1 of the echo would be picked
        assert PHANTOM * e.amplitude[p] > SENSITIVE * survey["ref_peak"][f]
    ratio = _phantom_ratio(e, f)
    assert ratio <= PHANTOM, (theta, ratio, e.range[minus], est.delay[minus])


@pytest.mark.parametrize("theta", [15.0, 20.0])
def test_ranging_alone_leaves_a_phantom(survey, theta):
    """Control (the test above can fail): the 2 s side separation of ranging alone
    leaves a - side echo above 0.1 of the + side echo at 15-20 deg, near R + s
    (measured 0.75 at 15 deg, 1.22 at 20 deg, at R = 191.6 mm)."""
    f = _frame(survey, theta)
    echoes = range_scans(survey["scans"], RangingConfig(method="dispersion", directional=True), probe=survey["probe"])
    ratio = _phantom_ratio(echoes, f)
    assert ratio > PHANTOM, (theta, ratio)
    _, minus = _sides(echoes, f)
    R, _ = _geometry(theta)
    phantom = echoes.range[minus][np.argmax(echoes.amplitude[minus])]
    assert abs(phantom - (R + S)) < 5 * MM, (theta, phantom)


def test_no_phantom_gap_near_the_axis(survey, estimates):
    """At 6 deg the 2 s shift misses the copy by 2 s (1 - cos theta) = 0.44 mm, and the
    residue is ~0.12 of the echo (sensitive threshold): re-cancellation must act on
    any delay more than ON_AXIS_SLACK (0.1 mm) short of 2 s, not only far off axis."""
    ratio = _phantom_ratio(estimates[SENSITIVE].echoes, _frame(survey, GAP_THETA))
    assert ratio <= PHANTOM, ratio
