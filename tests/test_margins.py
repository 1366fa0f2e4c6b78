"""stewart_env.margins against stewart_env.linear and python-control on fine grids.

Tolerances: the per-leg margins are crossings refined to 1e-10 in log-frequency, so they agree
with python-control's on 5000 frequencies to its grid's interpolation error (< 1e-3 dB and deg);
the uniform gain margin agrees with a 60-step bisection on the closed loop's poles to 1e-3 dB;
the disk margin is an upper bound on mu, so the fast estimate may only err low (a smaller
margin) and by at most 3 % on these loops; the accurate one (the best scaling at the peaks, as
python-control's ab13md computes it) within 0.5 % of control.disk_margins on a grid fine where
the worst frequency is.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from stewart_env.envs.task import TaskConfig
from stewart_env.linear import closed_loop, disk_margin, loop_margins, uniform_gain_margin
from stewart_env.machine import load_machine
from stewart_env.margins import DEFAULT_POINTS, margins, plant_response

GAINS = {
    "stiff": (np.full(6, 9e5), np.full(6, 2.7e4)),
    "moderate": (np.full(6, 2e5), np.full(6, 2e4)),
    "asymmetric": (np.array([9e5, 7e5, 5e5, 8e5, 6e5, 9.5e5]), np.array([2e4, 3e4, 2.5e4, 1.5e4, 2.7e4, 2.2e4])),
}


def _loop_kw(name: str) -> dict:
    task = TaskConfig.build(preset="realistic", machine=name)
    return dict(actuator=task.actuator, sensor=task.sensor, control_period=task.control_period)


@pytest.fixture(scope="module")
def table1():
    m = load_machine("table1")
    kw = _loop_kw("table1")
    return m, kw, {p: plant_response(m.model.replace(payload=p), **kw) for p in (0.0, 500.0)}


def _reference(model, kp, kd, kw, near: float | None = None):
    """python-control's margins on 5000 frequencies, the uniform margin by bisection on the poles,
    and the disk margin (slycot's ab13md, 20 ms a frequency) on 200 frequencies and 80 more
    within 5 % of ``near`` (the frequency stewart_env.margins reports: a fine grid where it matters)."""
    cl = closed_loop(model, kp, kd, **kw)
    top = np.log10(0.9999 * np.pi / cl.period)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = loop_margins(cl, np.logspace(-1, top, 5000))
    w = np.logspace(-1, top, 200)
    if near is not None:
        w = np.unique(np.r_[w, np.linspace(0.95 * near, min(1.05 * near, 10**top), 80)])
    return cl, lm, 20 * np.log10(uniform_gain_margin(cl)), disk_margin(cl, w)["disk_margin"]


@pytest.mark.parametrize("gains,payload", [("stiff", 0.0), ("moderate", 500.0), ("asymmetric", 0.0), ("asymmetric", 500.0)])
def test_the_margins_agree_with_python_control_on_a_fine_grid(table1, gains, payload):
    m, kw, plants = table1
    kp, kd = GAINS[gains]
    fast = margins(plants[payload], kp, kd)
    acc = margins(plants[payload], kp, kd, accurate=True)
    cl, lm, U, dm = _reference(m.model.replace(payload=payload), kp, kd, kw, near=acc["disk_frequency"])
    assert fast["stable"] and cl.stable()
    np.testing.assert_allclose(fast["gain_margin_db"], [x["gain_margin_db"] for x in lm], atol=1e-3)
    np.testing.assert_allclose(fast["gain_reduction_margin"], [x["gain_reduction_margin"] for x in lm], atol=1e-4)
    np.testing.assert_allclose(fast["phase_margin_deg"], [x["phase_margin_deg"] for x in lm], atol=1e-3)
    assert fast["gain_margin_min_db"] == min(fast["gain_margin_db"]) and fast["phase_margin_min_deg"] == min(fast["phase_margin_deg"])
    assert fast["uniform_gain_margin_db"] == pytest.approx(U, abs=1e-3)
    assert dm * 0.97 <= fast["disk_margin"] <= dm * (1 + 1e-4)  # an upper bound on mu: errs low only
    assert acc["disk_margin"] == pytest.approx(dm, rel=5e-3)
    assert acc["gain_margin_db"] == fast["gain_margin_db"]


def test_a_coarse_grid_is_refined_where_the_loop_moves_fast(table1):
    """A 24-point grid (DEFAULT_POINTS is 120) steps over the loop's crossings and resonances;
    the adaptive split finds them: the same margins as python-control on 5000 points."""
    m, kw, _ = table1
    pr = plant_response(m.model, points=24, **kw)
    for kp, kd in GAINS.values():
        f = margins(pr, kp, kd, accurate=True)
        cl, lm, U, dm = _reference(m.model, kp, kd, kw, near=f["disk_frequency"])
        np.testing.assert_allclose(f["gain_margin_db"], [x["gain_margin_db"] for x in lm], atol=1e-3)
        np.testing.assert_allclose(f["phase_margin_deg"], [x["phase_margin_deg"] for x in lm], atol=1e-3)
        assert f["uniform_gain_margin_db"] == pytest.approx(U, abs=1e-3)
        assert f["disk_margin"] == pytest.approx(dm, rel=5e-3)


def test_another_machine_and_a_continuous_loop():
    """The micro-hexapod's realistic loop (its own lag, delay and period), and Table I's ideal
    continuous loop (no delay, s = j w): the same agreement."""
    m = load_machine("micro-hexapod")
    kw = _loop_kw("micro-hexapod")
    kp, kd = np.full(6, 0.3 * m.gains.kp_bounds[1]), np.full(6, 0.2 * m.gains.kd_bounds[1])
    f = margins(plant_response(m.model, **kw), kp, kd)
    cl, lm, U, dm = _reference(m.model, kp, kd, kw, near=f["disk_frequency"])
    assert cl.stable()
    assert dm * 0.97 <= f["disk_margin"] <= dm * (1 + 1e-4)
    np.testing.assert_allclose(f["gain_margin_db"], [x["gain_margin_db"] for x in lm], atol=1e-3)
    np.testing.assert_allclose(f["phase_margin_deg"], [x["phase_margin_deg"] for x in lm], atol=1e-3)
    assert f["uniform_gain_margin_db"] == pytest.approx(U, abs=1e-3)
    t = load_machine("table1")
    kc = dict(actuator={"force_limit": None, "time_constant": 0.0064})
    cl = closed_loop(t.model, 2e5, 2e4, **kc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = loop_margins(cl, np.logspace(-1, 5, 5000))
    f = margins(plant_response(t.model, **kc), 2e5, 2e4)
    np.testing.assert_allclose(f["phase_margin_deg"], [x["phase_margin_deg"] for x in lm], atol=1e-3)
    np.testing.assert_allclose(f["gain_margin_db"], [x["gain_margin_db"] for x in lm], atol=1e-3)


def test_an_unstable_loop_has_no_margins(table1):
    m, kw, plants = table1
    kp, kd = np.full(6, 1e6), np.full(6, 1e3)  # stiff and undamped behind a 1 ms delay
    assert not closed_loop(m.model, kp, kd, **kw).stable()
    f = margins(plants[0.0], kp, kd)
    assert f["stable"] is False
    assert f["gain_margin_min_db"] == f["phase_margin_min_deg"] == f["uniform_gain_margin_db"] == f["disk_margin"] == 0.0


def test_results_are_cached_per_gain_set_and_bad_input_is_refused(table1):
    _, _, plants = table1
    pr = plants[0.0]
    kp, kd = GAINS["moderate"]
    a = margins(pr, kp, kd)
    a["gain_margin_min_db"] = -1.0  # a copy: the cache is not changed through it
    assert margins(pr, kp, kd)["gain_margin_min_db"] > 0
    with pytest.raises(ValueError, match="finite"):
        margins(pr, [np.nan] * 6, kd)
    with pytest.raises(ValueError, match="points must be an integer >= 16"):
        plant_response(load_machine("table1").model, points=8)
    assert DEFAULT_POINTS >= 16


def test_two_disk_peaks_closer_than_the_grid_are_told_apart():
    """Table I's mid-range gains at 0 kg: the disk margin's bound has two peaks (133.7 and
    149.4 rad/s) less than one step of the default grid apart; the sweep reads them as one and
    refines to the lower (alpha 3 % too high). The certificate's dense window finds the other:
    within 0.5 % of python-control's balanced disk margin on a fine grid there."""
    control = pytest.importorskip("control")
    pytest.importorskip("slycot")
    from stewart_env.envs.task import TaskConfig
    from stewart_env.linear import closed_loop
    from stewart_env.simulator import hold_equilibrium

    t = TaskConfig.build(preset="realistic")
    model = t.machine_spec.model.replace(payload=0.0)
    kp, kd = np.full(6, 1e5), np.full(6, 1e4)
    q = hold_equilibrium(model, kp, model.home)
    cl = closed_loop(model, kp, kd, q, actuator=t.actuator, sensor=t.sensor, control_period=t.control_period)
    # python-control's on 1000 frequencies over 100-200 rad/s (both peaks; 5000 over the whole band
    # gives the same 0.6726 at 18x the time)
    dm, _, _ = control.disk_margins(cl.loop(), np.logspace(2.0, np.log10(200.0), 1000), skew=0.0)
    pr = plant_response(model, q, actuator=t.actuator, sensor=t.sensor, control_period=t.control_period)
    got = margins(pr, kp, kd, accurate=True)
    assert got["disk_margin"] == pytest.approx(float(dm), rel=5e-3)
    assert got["disk_frequency"] == pytest.approx(133.7, rel=0.02)
