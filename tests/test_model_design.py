"""The ``model`` entry's loop-shaping design (agents.fixed): the closed-form crossover and gains,
the requirements met at every certificate point of the shipped machines, and the lowering step."""

import warnings

import numpy as np
import pytest

from agents import make_tuner
from agents.certificate import certify_margins
from agents.fixed import _leg_masses, _shaped_gains, loop_shaping_gains, requirement_check, shaped_crossover
from stewart_env.envs.task import TaskConfig
from stewart_env.machine import load_machine


def _decoupled_loop(m, kp, kd, w, tau, d):
    """``C(jw) P(jw)`` of one leg: ``(Kp + Kd jw) e^(-jwd) / (m (jw)^2 (1 + jw tau))``."""
    s = 1j * w
    return (kp + kd * s) * np.exp(-s * d) / (m * s**2 * (1 + s * tau))


@pytest.mark.parametrize("tau, delay, period, pm, r", [(6.4e-3, 1e-3, 1e-3, 30.0, 3.0), (2e-3, 0.0, 5e-4, 45.0, 4.0), (0.0, 2e-3, None, 40.0, 2.5)])
def test_shaped_crossover_has_the_phase_margin_and_unit_gain(tau, delay, period, pm, r):
    # the design's own model: at w_c the loop gain is 1 and its phase is -180 deg + PM (to 1e-9 deg:
    # the crossover is bisected to the double)
    wc = shaped_crossover(tau, delay, period, pm, r)
    m = np.array([50.0, 180.0])
    kp, kd = _shaped_gains(m, wc, tau, r)
    np.testing.assert_allclose(kp / kd, wc / r, rtol=1e-12)  # the zero r below the crossover
    L = _decoupled_loop(m, kp, kd, wc, tau, delay + (0.5 * period if period else 0.0))
    np.testing.assert_allclose(np.abs(L), 1.0, rtol=1e-12)
    np.testing.assert_allclose(180.0 + np.degrees(np.angle(L)), pm, atol=1e-9)


def test_shaped_crossover_refuses_a_margin_the_zero_cannot_give():
    with pytest.raises(ValueError, match="zero_ratio"):
        shaped_crossover(6.4e-3, 1e-3, 1e-3, 75.0, 3.0)  # atan 3 = 71.6 deg of lead


def test_ideal_actuators_only_the_box_bounds_the_crossover():
    task = TaskConfig.build()
    model = task.make_model(task.payload)
    kp, kd, d = loop_shaping_gains(model, task.gain_box)
    assert d["bound"] == "gain box" and d["feasible"] is None
    hi = max(float(np.max(kp / task.gain_box.kp_bounds[1])), float(np.max(kd / task.gain_box.kd_bounds[1])))
    assert hi == pytest.approx(1.0, rel=1e-12)  # the heaviest leg at the top of the box


@pytest.mark.parametrize("machine", ["table1", "micro-hexapod", "mathworks-stewart"])
def test_model_meets_the_default_requirements_at_every_certificate_point(machine):
    r = make_tuner("model").run(1, seed=0, env_kwargs={"preset": "realistic", "machine": machine})
    design = r.extra["design"]
    assert design["feasible"] is True
    task = TaskConfig.build(preset="realistic", machine=machine)
    check = certify_margins(task, r.kp, r.kd)  # independently of the design's own check: every pose x payload
    assert check["feasible"], check
    # the largest crossover of the ladder: one step up (w_c / 0.95) misses a requirement somewhere
    if design["lowered"]:
        up_kp, up_kd = _shaped_gains(_leg_masses(task.make_model(task.payload)), design["crossover_rad_s"] / 0.95, task.actuator.time_constant, 3.0)
        up_kp, up_kd = np.clip(up_kp, *task.gain_box.kp_bounds), np.clip(up_kd, *task.gain_box.kd_bounds)
        assert not requirement_check(task)(up_kp, up_kd)["feasible"]


def test_model_margins_agree_with_the_linear_module_at_home():
    # the fast margins the design is checked with against stewart_env.linear (python-control) at home
    from stewart_env.linear import closed_loop, loop_margins
    from stewart_env.simulator import hold_equilibrium

    r = make_tuner("model").run(1, seed=0, env_kwargs={"preset": "realistic"})
    task = TaskConfig.build(preset="realistic")
    model = task.machine_spec.model
    kp, kd = np.array(r.kp), np.array(r.kd)
    q_eq = hold_equilibrium(model, kp, model.home)
    lm = loop_margins(closed_loop(model, kp, kd, q_eq, actuator=task.actuator, sensor=task.sensor, control_period=task.control_period))
    fast = certify_margins(task, kp, kd, poses=[model.home], payloads=[0.0])["margins"]
    assert fast["gain_margin_min_db"] == pytest.approx(min(m["gain_margin_db"] for m in lm), rel=1e-3)
    assert fast["phase_margin_min_deg"] == pytest.approx(min(m["phase_margin_deg"] for m in lm), rel=1e-3)


def test_damping_design_keeps_the_earlier_rule():
    from agents.fixed import model_based_gains

    task = TaskConfig.build(preset="realistic")
    r = make_tuner("model", {"design": "damping"}).run(1, seed=0, env_kwargs={"preset": "realistic"})
    model = task.make_model(task.payload)
    kp, kd = model_based_gains(model, box=task.gain_box, actuator=task.actuator, sensor=task.sensor, control_period=task.control_period,
                               step=task.make_mission(model).step_size(model)[0])  # fmt: skip
    # the delivered gains pass through the float32 action (a relative step of 6e-8 in its log map)
    np.testing.assert_allclose(r.kp, kp, rtol=1e-6)
    np.testing.assert_allclose(r.kd, kd, rtol=1e-6)
    with pytest.raises(ValueError, match="design"):
        make_tuner("model", {"design": "simc"}).run(1, seed=0)


def test_model_says_when_no_crossover_meets_the_requirements():
    # Table I with b_6 as printed: home is next to a singularity (leg masses from 2e2 to 2e5 kg), and
    # under the realistic preset no gain set of the box gives a stable sampled loop there
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = make_tuner("model").run(1, seed=0, env_kwargs={"preset": "realistic", "machine": "table1-literal"})
    assert r.extra["design"]["feasible"] is False
    assert any("no loop-shaping crossover meets the requirements of table1-literal" in str(x.message) for x in w)
    assert load_machine("table1-literal").requirements is not None
