"""Machine files: format, round trips, errors, the physics of every shipped machine, and size
independence (dynamically similar machines get the same task and the same costs)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import reference as ref
import stewart_env  # noqa: F401  (registers the environments)
from agents.fixed import paper_gains
from stewart_env import StewartModel
from stewart_env.machine import Machine, MachineFileError, MachineTask, derived_gain_box, derived_task, load_machine, machine_names

DATA = Path(__file__).parent / "data"
HAND_WRITTEN = str(DATA / "lab-hexapod.toml")
SHIPPED = ["table1", "table1-literal", "mathworks-stewart", "micro-hexapod"]
ALL = SHIPPED + [HAND_WRITTEN]


def _id(spec: str) -> str:
    return os.path.basename(spec).removesuffix(".toml")


def _size(model: StewartModel) -> float:
    return model.stroke[1] - model.stroke[0]


def machine_poses(model: StewartModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` poses around home inside the stroke: translations up to 10 % of the stroke span,
    rotations up to that over the platform-joint radius."""
    S = _size(model)
    r = float(np.linalg.norm(model.platform_joints[:, :2], axis=1).max())
    out: list[np.ndarray] = []
    while len(out) < n:
        d = np.concatenate([rng.uniform(-0.1 * S, 0.1 * S, (4 * n, 3)), rng.uniform(-0.1 * S / r, 0.1 * S / r, (4 * n, 3))], 1)
        q = model.home + d
        out.extend(q[model.in_stroke(q)])
    return np.array(out[:n])


def test_shipped_machines_are_listed_and_cite_their_source():
    assert set(SHIPPED) <= set(machine_names())
    for name in machine_names():
        m = load_machine(name)
        assert m.name == name
        assert len(m.source) > 80, f"{name}: a shipped machine names its source"
    sizes = [_size(load_machine(n).model) for n in ("micro-hexapod", "table1", "mathworks-stewart")]
    assert sizes[0] * 10 < sizes[1] < sizes[2]  # of different size, a factor ~90 from end to end


def test_table1_file_is_table1():
    m = load_machine("table1")
    t1 = StewartModel.table1()
    assert m.model.to_dict() == t1.to_dict()
    assert m.gains.kp_bounds == stewart_env.KP_BOUNDS and m.gains.kd_bounds == stewart_env.KD_BOUNDS
    lit = load_machine("table1-literal").model
    np.testing.assert_array_equal(lit.platform_joints, StewartModel.table1(geometry="table1-literal").platform_joints)
    # the environment on machine="table1" is the default environment, to the last digit
    a = np.linspace(-0.9, 0.8, 12).astype(np.float32)
    r = []
    for kw in ({}, {"machine": "table1"}):
        env = gym.make("StewartPD-v1", **kw)
        env.reset(seed=0)
        r.append(env.step(a)[1])
    assert r[0] == r[1]


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_round_trip_is_exact(spec, tmp_path):
    m = load_machine(spec)
    p = tmp_path / "m.toml"
    m.to_file(p)
    back = Machine.from_file(p)
    assert back.model.to_dict() == m.model.to_dict()
    assert back.to_dict() == m.to_dict()
    for f in ("base_joints", "platform_joints", "lower_inertia", "platform_inertia", "home"):
        np.testing.assert_array_equal(getattr(back.model, f), getattr(m.model, f))
    # the model alone: StewartModel.to_file / from_file / from_dict
    q = tmp_path / "model.toml"
    m.model.to_file(q)
    again = StewartModel.from_file(q)
    assert again.to_dict() == m.model.to_dict()
    assert StewartModel.from_dict(m.model.to_dict()).to_dict() == m.model.to_dict()


def _write(tmp_path, text: str) -> str:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return str(p)


def _table1_text() -> str:
    return (Path(stewart_env.__file__).parent / "machines" / "table1.toml").read_text()


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda s: s.replace("platform_mass = ", "platform_mas = "), ["[machine]", "platform_mas", "valid keys", "platform_mass"]),
        (lambda s: s.replace("platform_mass = 194.71", "platform_mass = -3.0"), ["[machine]", "platform_mass", "-3.0"]),
        (lambda s: s.replace("gravity = 9.81", 'gravity = "9.81"'), ["gravity", "numbers", "9.81"]),
        (lambda s: s.replace("format = 1", "format = 2"), ["format", "2"]),
        (lambda s: s.replace("kp_bounds", "kp_bound"), ["[gains]", "kp_bound", "kp_bounds"]),
        (lambda s: s.replace("kp_bounds = [10000.0, 1000000.0]", "kp_bounds = [1000000.0, 10000.0]"), ["kp_bounds", "low < high"]),
        (lambda s: s + "\n[actuators]\nforce_limit = 1.0\n", ["actuators", "valid top-level keys"]),
        (lambda s: s + "\n[actuator]\nforce_limit = -5.0\n", ["force_limit", "-5"]),
        (lambda s: s.replace("stroke = [0.95, 1.9]", "stroke = [0.95]"), ["stroke"]),
        (lambda s: s.replace("[machine]", "[machine"), ["not valid TOML"]),
    ],
)
def test_bad_files_are_refused_naming_file_key_and_value(tmp_path, change, words):
    text = change(_table1_text())
    assert text != _table1_text() or "[machine" in text
    path = _write(tmp_path, text)
    with pytest.raises(MachineFileError) as e:
        Machine.from_file(path)
    msg = str(e.value)
    assert path in msg
    for w in words:
        assert w in msg, (w, msg)
    with pytest.raises(ValueError, match="bad.toml"):
        gym.make("StewartPD-v1", machine=path)


def test_unknown_machine_name_lists_the_shipped_ones():
    with pytest.raises(ValueError, match="micro-hexapod"):
        load_machine("no-such-machine")
    with pytest.raises(ValueError, match="not both"):
        gym.make("StewartPD-v1", machine="micro-hexapod", geometry="table1-literal")


# ---------------------------------------------------------------------------- physics, every machine


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_ik_fk_round_trip(spec):
    model = load_machine(spec).model
    q = machine_poses(model, np.random.default_rng(1), 300)
    L = model.inverse_kinematics(q)
    q_fk = model.forward_kinematics(L)
    # Newton stops at a leg residual of 1e-12 m; the pose error is that times cond(J) (2-90 here)
    # over the joint radius for the angles
    r = float(np.linalg.norm(model.platform_joints[:, :2], axis=1).max())
    assert np.abs(q_fk[:, :3] - q[:, :3]).max() <= 1e-9
    assert np.abs(q_fk[:, 3:] - q[:, 3:]).max() <= 1e-9 / r
    assert np.abs(model.inverse_kinematics(q_fk) - L).max() <= 1e-12


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_inverse_forward_dynamics_round_trip(spec):
    model = load_machine(spec).model
    rng = np.random.default_rng(2)
    q = machine_poses(model, rng, 100)
    S, ts = _size(model), derived_task(model).time_scale
    qd = rng.normal(0, 0.5, (100, 6)) * np.r_[[S] * 3, [1.0] * 3] / ts
    qdd = rng.normal(0, 3.0, (100, 6)) * np.r_[[S] * 3, [1.0] * 3] / ts**2
    F = model.inverse_dynamics(q, qd, qdd)
    qdd2 = model.forward_dynamics(q, qd, F)
    # direct solves of 6x6 systems with condition numbers up to ~1e4: rounding only
    err = np.linalg.norm(qdd2 - qdd, axis=1) / np.linalg.norm(qdd, axis=1)
    assert err.max() <= 1e-9


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_static_balance_is_the_minimum_of_potential_energy(spec):
    """At rest J^T F = dV/dq (virtual work), V and J from the independent reference geometry."""
    model = load_machine(spec).model
    for q in machine_poses(model, np.random.default_rng(3), 6):
        F = model.static_forces(q)
        dV = ref.cs_jacobian(lambda x: np.array([ref.potential(model, x)]), q).ravel()
        F_static = np.linalg.solve(ref.leg_jacobian(model, q).T, dV)
        np.testing.assert_allclose(F, F_static, rtol=1e-9, atol=1e-9 * np.abs(F_static).max())


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_energy_is_conserved_in_free_motion(spec):
    """No gravity, no actuator force: T is conserved over a mission's horizon (DOP853, tight)."""
    model = load_machine(spec).model.replace(gravity=0.0)
    S, ts = _size(model), derived_task(model).time_scale
    rng = np.random.default_rng(4)
    qd0 = rng.normal(0, 0.05, 6) * np.r_[[S] * 3, [1.0] * 3] / ts

    def rhs(t, x):
        return np.concatenate([x[6:], model.forward_dynamics(x[:6], x[6:], np.zeros(6))])

    sol = solve_ivp(rhs, (0, ts), np.concatenate([model.home, qd0]), method="DOP853", rtol=1e-12, atol=1e-15 * S, t_eval=np.linspace(0, ts, 11))
    assert sol.success
    T, V = model.energy(sol.y[:6].T, sol.y[6:].T)
    assert np.abs(T - T[0]).max() <= 1e-8 * T[0]
    assert np.abs(sol.y[:3, -1] - model.home[:3]).max() > 1e-3 * S  # it really moved


@pytest.mark.parametrize("spec", ALL, ids=_id)
def test_mujoco_agrees(spec):
    """An independent engine (tolerances as in test_mujoco.py: 5 r raw, 100 r^2 extrapolated)."""
    pytest.importorskip("mujoco")
    from test_mujoco import D1, D2, _extrapolate

    from stewart_env.mujoco_model import MujocoStewart

    model = load_machine(spec).model
    rng = np.random.default_rng(5)
    m1, m2 = MujocoStewart(model, impedance=D1), MujocoStewart(model, impedance=D2)
    S, ts = _size(model), derived_task(model).time_scale
    F0 = np.abs(model.static_forces()).max()
    for q in machine_poses(model, rng, 8):
        qd = rng.normal(0, 0.4, 6) * np.r_[[S] * 3, [1.0] * 3] / ts
        F = model.static_forces(q) + rng.normal(0, F0, 6)
        ours = model.forward_dynamics(q, qd, F)
        a1, a2 = m1.accelerations(q, qd, F), m2.accelerations(q, qd, F)
        scale = np.abs(ours).max()
        assert np.abs(a2 - ours).max() <= 5e-4 * scale
        assert np.abs(_extrapolate(a1, a2) - ours).max() <= 1e-6 * scale


# ---------------------------------------------------------------------------- the tasks take any machine


@pytest.mark.parametrize("spec", ALL, ids=_id)
@pytest.mark.parametrize("env_id", ["StewartPD-v1", "StewartGainSchedule-v1"])
def test_check_env_and_a_finite_episode_on_every_machine(spec, env_id):
    env = gym.make(env_id, machine=spec)
    check_env(env.unwrapped, skip_render_check=True)
    task = env.unwrapped.task
    mach = load_machine(spec)
    assert task.step_amplitude == mach.task.step_amplitude and task.circle_radius == mach.task.circle_radius
    assert task.t_end == pytest.approx(mach.task.time_scale)
    obs, _ = env.reset(seed=0)
    a = np.asarray(env.unwrapped.gain_box.to_action(*paper_gains(env.unwrapped.gain_box)))
    while True:
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    assert info["failure"] is None and np.isfinite(info["cost"])
    assert 0 < info["cost"] < 5.0  # the paper's gains carried over: a sane response everywhere


def test_machine_actuator_is_the_default_and_bounds_the_forces():
    env = gym.make("StewartPD-v1", machine=HAND_WRITTEN, payload=20.0)
    assert env.unwrapped.task.actuator.force_limit == 900.0
    env.reset(seed=0)
    info = env.step(np.ones(12, np.float32))[4]
    assert info["peak_force"] <= 900.0 * (1 + 1e-12)
    with pytest.raises(ValueError, match="payload"):
        gym.make("StewartPD-v1", machine=HAND_WRITTEN, payload=40.0)  # above max_payload 2.5 x 14.5 kg


def test_vector_envs_take_the_machine():
    acts = np.random.default_rng(0).uniform(-1, 1, (3, 12)).astype(np.float32)
    for env_id in ("StewartPD-v1", "StewartGainSchedule-v1"):
        venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", machine="micro-hexapod")
        sync = gym.make_vec(env_id, num_envs=3, vectorization_mode="sync", machine="micro-hexapod")
        o1, _ = venv.reset(seed=5)
        o2, _ = sync.reset(seed=5)
        np.testing.assert_array_equal(o1, o2)
        r1, r2 = venv.step(acts)[1], sync.step(acts)[1]
        np.testing.assert_array_equal(r1, r2)


def _scaled_table1(lam: float) -> Machine:
    """Table I scaled by ``lam`` in length at the same density (masses lam^3, inertias lam^5), with
    the nominal step and circle scaled alike; gain box and time scale by the rules."""
    t1 = StewartModel.table1()
    m = t1.replace(
        base_joints=t1.base_joints * lam, platform_joints=t1.platform_joints * lam,
        lower_mass=t1.lower_mass * lam**3, upper_mass=t1.upper_mass * lam**3, lower_com=t1.lower_com * lam,
        upper_com=t1.upper_com * lam, lower_inertia=t1.lower_inertia * lam**5, upper_inertia=t1.upper_inertia * lam**5,
        platform_mass=t1.platform_mass * lam**3, platform_inertia=np.asarray(t1.platform_inertia) * lam**5,
        stroke=(t1.stroke[0] * lam, t1.stroke[1] * lam), home=t1.home * np.r_[[lam] * 3, [1.0] * 3], name=f"table1-x{lam:g}",
    )  # fmt: skip
    return Machine(m, derived_gain_box(m), MachineTask(0.1 * lam, 0.01 * lam, 500.0 * lam**3, 0.5 * lam, derived_task(m).time_scale))


@pytest.mark.parametrize("lam", [0.25, 4.0])
@pytest.mark.parametrize("mission", ["step", "circle"])
def test_dynamically_similar_machines_cost_the_same(lam, mission):
    """The rules of the machine files (gain box, times, cost weights per time scale) make a machine
    scaled by lam (Froude similarity: time sqrt(lam), Kp lam^2, Kd lam^2.5) cost what Table I
    costs for the same action. Measured: circles agree to 1e-12, steps to 2-6e-6 (absolute
    thresholds of the response metrics); a wrong exponent in any rule changes costs by > 10 %."""
    mach = _scaled_table1(lam)
    assert mach.task.time_scale == pytest.approx(np.sqrt(lam))  # 0.5 and 2: exact at two digits
    rng = np.random.default_rng(6)
    for a in [np.asarray(stewart_env.gains_to_action(*stewart_env.PAPER_GAINS), float), *rng.uniform(-0.8, 0.8, (3, 12))]:
        costs = []
        for m in ("table1", mach):
            env = gym.make("StewartPD-v1", machine=m, mission=mission)
            env.reset(seed=0)
            costs.append(env.step(a)[4]["cost"])
        assert costs[1] == pytest.approx(costs[0], rel=1e-4 if mission == "step" else 1e-9)


# ---------------------------------------------------------------------------- end to end


def test_stewart_tune_end_to_end_on_a_hand_written_machine(tmp_path):
    """file -> env -> stewart-tune -> gains.json, gains.toml, report.md with figures; resumable."""
    import json
    import tomllib

    from agents.tune import main as tune_main

    out = tmp_path / "tuned"
    assert tune_main([HAND_WRITTEN, "--agent", "cmaes", "--budget", "40", "--seed", "3", "--out", str(out), "--no-progress"]) == 0
    g = json.loads((out / "gains.json").read_text())
    assert g["machine"] == "lab-hexapod" and g["episodes_used"] == 40 and len(g["kp"]) == 6 and len(g["kd"]) == 6
    box = load_machine(HAND_WRITTEN).gains
    assert all(box.kp_bounds[0] <= v <= box.kp_bounds[1] for v in g["kp"])
    assert all(box.kd_bounds[0] <= v <= box.kd_bounds[1] for v in g["kd"])
    snippet = tomllib.loads((out / "gains.toml").read_text())
    assert [leg["kp"] for leg in snippet["leg"]] == g["kp"] and [leg["kd"] for leg in snippet["leg"]] == g["kd"]
    # the gains score what the tuner said, on the machine's own environment
    env = gym.make("StewartPD-v1", machine=HAND_WRITTEN)
    env.reset(seed=0)
    info = env.step(box.to_action(g["kp"], g["kd"]))[4]
    assert info["cost"] == pytest.approx(g["cost"], rel=1e-5)  # float32 actions
    report = (out / "report.md").read_text()
    for part in ("lab-hexapod", "Step response", "overshoot", "settling time", "steady-state error", "peak force", "900 N",
                 "Circle", "Static leg loads", "Workspace check", "Kp bounds", "stroke"):  # fmt: skip
        assert part in report, part
    for fig in ("step_response", "step_forces", "circle", "static_loads", "workspace"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 5000
        assert f"figures/{fig}.png" in report
    # resume to a larger budget: the numbers of an uninterrupted run of that budget
    assert tune_main([HAND_WRITTEN, "--budget", "70", "--seed", "3", "--out", str(out), "--resume", "--no-progress", "--no-figures", "--no-certificate"]) == 0
    fresh = tmp_path / "fresh"
    assert tune_main([HAND_WRITTEN, "--budget", "70", "--seed", "3", "--out", str(fresh), "--no-progress", "--no-figures", "--no-certificate"]) == 0
    a, b = (json.loads((d / "gains.json").read_text()) for d in (out, fresh))
    assert a["kp"] == b["kp"] and a["cost"] == b["cost"] and a["episodes_used"] == 70
    # refusing to overwrite a run, and a bad machine named
    assert tune_main([HAND_WRITTEN, "--budget", "10", "--out", str(fresh), "--no-progress"]) == 2
    assert tune_main([str(tmp_path / "missing.toml"), "--budget", "10", "--out", str(tmp_path / "x")]) == 2


def test_stewart_tune_robust_tunes_on_the_task_set(tmp_path):
    import json

    from agents.tune import main as tune_main, robust_tasks

    out = tmp_path / "robust"
    assert tune_main(["micro-hexapod", "--robust", "--budget", "16", "--out", str(out), "--no-progress", "--no-figures", "--no-certificate"]) == 0
    g = json.loads((out / "gains.json").read_text())
    assert g["tasks"] == robust_tasks(load_machine("micro-hexapod"))
    res = json.loads((out / "run" / "result.json").read_text())
    costs = res["extra"]["best_info"]["task_costs"]
    assert len(costs) == 4 and g["cost"] == pytest.approx(np.mean(costs), rel=1e-12)
    from agents import run_agent

    with pytest.raises(ValueError, match="set of tasks"):
        run_agent("cmaes-schedule", 10, 0, str(tmp_path / "s"), env_kwargs={"machine": "micro-hexapod"}, tasks=[{}], progress=False)


def test_agents_cli_and_a_profile_take_a_machine(tmp_path):
    import json

    from agents.cli import main as agents_main
    from evaluation.cli import main as eval_main

    assert agents_main(["random", "--budget", "12", "--out", str(tmp_path / "r"), "--machine", HAND_WRITTEN, "--no-progress"]) == 0
    res = json.loads((tmp_path / "r" / "result.json").read_text())
    assert res["env_kwargs"]["machine"] == HAND_WRITTEN
    # a profile next to its machine file, by relative name
    d = tmp_path / "prof"
    d.mkdir()
    (d / "lab.toml").write_text((DATA / "lab-hexapod.toml").read_text())
    (d / "board.toml").write_text(
        'budget = 12\nseeds = [0]\nagents = ["cmaes"]\nfixed = ["paper", "midrange"]\nmachine = "lab.toml"\nbootstrap_reps = 50\n'
    )
    assert eval_main(["--profile", str(d / "board.toml"), "--out", str(tmp_path / "board"), "--no-figures"]) == 0
    md = (tmp_path / "board" / "leaderboard.md").read_text()
    assert "machine lab-hexapod" in md
    board = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    assert board["machine"]["name"] == "lab-hexapod"
    names = [m["name"] for m in board["missions"]]
    assert names[0] == "step 0.016 m (training task)" and "step 8 mm" in names  # the suite at the machine's size
    assert all(r["machine"] == "lab-hexapod" for r in __import__("csv").DictReader((tmp_path / "board" / "leaderboard.csv").open()))


def _micro_source_table() -> dict[str, float]:
    """The source values quoted in docs/machines.md ("The micro-hexapod, from its source")."""
    text = (Path(__file__).parent.parent / "docs" / "machines.md").read_text()
    sec = text.split("### The micro-hexapod, from its source", 1)[1].split("How the file follows", 1)[0]
    rows = re.findall(r"^\| `([A-Za-z.]+)` \| ([0-9.e+-]+) \|", sec, re.M)
    return {k: float(v) for k, v in rows}


def test_the_micro_hexapod_file_matches_the_source_values_quoted_in_the_docs():
    """Each number of the shipped file recomputed from the quoted source values (commit ea06e05
    of stewart-simscape), independently of docs/derive_machines.py: to 1e-9 relative (the file's
    floats are the derivation's, written with repr; the recomputation uses closed forms)."""
    S = _micro_source_table()
    assert len(S) == 19 and S["Leg.stroke"] == 10e-3 and S["BP.leg.rad"] == 175.5
    m = load_machine("micro-hexapod")
    assert "ea06e05f3421479deb6be37e4680369fd48f9598" in m.source and "LEFT OUT" in m.source and "5e7 N/m" in m.source
    mo, rel = m.model, dict(rel=1e-9)
    # joints: radii and pair offsets
    rb = np.linalg.norm(mo.base_joints[:, :2], axis=1)
    rt = np.linalg.norm(mo.platform_joints[:, :2], axis=1)
    assert rb == pytest.approx(S["BP.leg.rad"] * 1e-3, **rel) and rt == pytest.approx(S["TP.leg.rad"] * 1e-3, **rel)
    ang_b = np.degrees(np.arctan2(mo.base_joints[:, 1], mo.base_joints[:, 0]))
    assert abs(ang_b[1] - ang_b[0]) == pytest.approx(2 * S["BP.leg.ang"], **rel)
    # the joint-to-joint height: 350 - 26 - 26 - 25 - 17 - (27 - 25) - (27 - 17) = 244 mm
    height = (S["stewart.h"] - S["BP.thickness"] - S["TP.thickness"] - S["Leg.sphere.bottom"] - S["Leg.sphere.top"]
              - (S["SP.height.bottom"] - S["Leg.sphere.bottom"]) - (S["SP.height.top"] - S["Leg.sphere.top"])) * 1e-3  # fmt: skip
    assert height == pytest.approx(0.244)
    z_joint = mo.home[2] + mo.platform_joints[0, 2]
    assert np.all(mo.platform_joints[:, 2] == mo.platform_joints[0, 2]) and z_joint == pytest.approx(height, **rel)
    # the stroke: +-Leg.stroke around the home length
    L0 = mo.home_leg_lengths
    assert mo.stroke[0] == pytest.approx(L0.mean() - S["Leg.stroke"], **rel) and mo.stroke[1] == pytest.approx(L0.mean() + S["Leg.stroke"], **rel)
    # the moving platform: plate annulus + six supports (0 <= z <= 10 + r mm, r <= 17 mm:
    # V = 2 pi (5 r^2 + r^3 / 3) at r = 17, in mm^3), its centre of mass the platform frame's origin
    rho = S["TP.density"]
    plate = rho * np.pi * ((S["TP.rad.ext"] * 1e-3) ** 2 - (S["TP.rad.int"] * 1e-3) ** 2) * S["TP.thickness"] * 1e-3
    t, r = S["SP.height.top"] - S["Leg.sphere.top"], S["Leg.rad.top"]
    sup = rho * 2 * np.pi * (t / 2 * r**2 + r**3 / 3) * 1e-9
    assert sup == pytest.approx(0.155, abs=5e-4) and mo.platform_mass == pytest.approx(plate + 6 * sup, **rel)
    zc_sup = np.pi * (t**2 / 2 * r**2 + 2 * t * r**3 / 3 + r**4 / 4) / (2 * np.pi * (t / 2 * r**2 + r**3 / 3))  # mm, from the plate side
    z_sup = (S["SP.height.top"] - zc_sup) * 1e-3  # above the joint
    z_com = (plate * (S["SP.height.top"] + S["TP.thickness"] / 2) * 1e-3 + 6 * sup * z_sup) / (plate + 6 * sup)
    assert -mo.platform_joints[0, 2] == pytest.approx(z_com, rel=1e-6)  # the derivation integrates the support numerically
    # the struts carry their joint spheres
    ball = lambda rr: rho * 4 / 3 * np.pi * (rr * 1e-3) ** 3  # noqa: E731
    Ll = L0.mean() / 1.5
    rbo, rto = S["Leg.rad.bottom"] * 1e-3, S["Leg.rad.top"] * 1e-3
    lower = S["Leg.density"] * np.pi * (rbo**2 * 0.2 * Ll + (rbo**2 - rto**2) * 0.8 * Ll) + ball(S["Leg.sphere.bottom"])
    upper = S["Leg.density"] * np.pi * rto**2 * Ll + ball(S["Leg.sphere.top"])
    assert ball(25) == pytest.approx(0.5236, abs=1e-4) and ball(17) == pytest.approx(0.1646, abs=1e-4)
    assert mo.lower_mass == pytest.approx(lower, **rel) and mo.upper_mass == pytest.approx(upper, **rel)
