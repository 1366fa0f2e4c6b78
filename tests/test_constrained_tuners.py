"""Gain searches subject to the margin requirements (``constraint=True``, agents.constraint): each
library's own mechanism, Deb's rules in the harness, exact resume, clear refusals."""

import numpy as np
import pytest

from agents import make_tuner
from agents.constraint import DEB_OFFSET, TunerConstraint, deb_keys
from stewart_env.constraint import MarginConstraint, signed_values, violation
from stewart_env.envs.task import TaskConfig
from stewart_env.gains import action_to_gains

REAL = {"preset": "realistic"}


def _feasible(kp, kd) -> bool:
    t = TaskConfig.build(**REAL)
    c = MarginConstraint(t.machine_spec, t.requirements, actuator=t.actuator, sensor=t.sensor, control_period=t.control_period)
    return c.evaluate(kp, kd)["feasible"]


def test_deb_keys_put_every_feasible_candidate_first():
    keys = deb_keys([5.0, 0.1, 0.2, 900.0], [0.0, 0.3, 0.05, 0.0])
    assert list(np.argsort(keys)) == [0, 3, 2, 1]  # feasible by cost, then infeasible by violation
    assert keys[0] == 5.0 and keys[2] == DEB_OFFSET + 0.05


def test_signed_values_are_the_violation_with_a_sign():
    limits = {"gain_margin_min_db": 6.0, "phase_margin_min_deg": 30.0, "disk_margin_min": 0.3}
    measured = [{"gain_margin_min_db": 9.0, "phase_margin_min_deg": 20.0, "disk_margin": np.inf},
                {"gain_margin_min_db": 3.0, "phase_margin_min_deg": 45.0, "disk_margin": 0.6}]  # fmt: skip
    g = signed_values(limits, measured)
    assert g == pytest.approx({"gain_margin_min_db": 0.5, "phase_margin_min_deg": 1 / 3, "disk_margin_min": -1.0})
    total, per = violation(limits, measured)
    assert total == pytest.approx(sum(max(0.0, v) for v in g.values()))
    assert per["disk_margin_min"] == 0.0


# About 0.7 % of the box is feasible on Table I's realistic task (2 of 300 uniform draws): the
# library mechanisms find it within these budgets, seed 0 (measured: every one delivers a
# violation of 0; the GA, below, needs more than 600 episodes)
@pytest.mark.parametrize("agent, budget, cfg", [
    ("cmaes", 66, {}), ("scipy-de", 400, {"popsize": 5}), ("optuna-tpe", 60, {}), ("optuna-cmaes", 66, {}), ("nevergrad", 60, {}),
])  # fmt: skip
def test_a_constrained_search_delivers_feasible_gains(agent, budget, cfg):
    r = make_tuner(agent, {**cfg, "constraint": True}).run(budget, seed=0, env_kwargs=REAL)
    assert r.config["constraint"] is True
    assert _feasible(r.kp, r.kd), (agent, r.kp, r.kd)
    assert r.episodes_used <= budget


def test_random_search_delivers_the_deb_best_of_its_draws():
    """Its draws rebuilt from the seed: the delivered gains are the feasible draw of lowest cost
    (300 draws hold feasible ones), not the cheapest draw, which is infeasible."""
    r = make_tuner("random", {"constraint": True}).run(300, seed=0, env_kwargs=REAL)
    t = TaskConfig.build(**REAL)
    A = np.random.default_rng(np.random.SeedSequence([0, 3])).uniform(-1.0, 1.0, (300, 12))  # agents/random_search.py's draws
    v = TunerConstraint(REAL, t.gain_box).violations(A)
    assert (v == 0).sum() >= 1
    from agents.evaluator import Evaluator

    costs, _ = Evaluator("StewartPD-v1", {**REAL, "requirements": False}, seed=0).evaluate(A)
    j = int(np.argmin(deb_keys(costs, v)))
    kp, kd = action_to_gains(A[j], t.gain_box)
    # (the sensor noise makes the task noisy: the selection step compares the best candidates on
    # common draws, by Deb's rules, so the delivered set is the feasible one)
    np.testing.assert_allclose(r.kp, kp, rtol=1e-12)
    assert v[int(np.argmin(costs))] > 0  # the cheapest draw is infeasible: the constraint chose another


def test_the_ga_ranks_its_population_by_deb_keys():
    seen = []
    make_tuner("ga", {"population": 20, "constraint": True}).run(60, seed=0, env_kwargs=REAL, on_iteration=lambda s: seen.append(s.algo.costs.copy()))
    keys = seen[-1]
    assert np.all(np.diff(keys) >= 0)  # survivors sorted by their keys
    assert np.all((keys < DEB_OFFSET) | (keys >= DEB_OFFSET))
    assert keys.max() > DEB_OFFSET  # the infeasible members ranked by violation above any cost


def test_the_unconstrained_search_is_unchanged_and_records_no_option():
    a = make_tuner("cmaes").run(33, seed=1, env_kwargs=REAL)
    b = make_tuner("cmaes", {"constraint": False}).run(33, seed=1, env_kwargs=REAL)
    assert a.kp == b.kp and a.cost == b.cost and "constraint" not in a.config and "constraint" not in b.config


def test_each_library_is_told_the_constraint_its_own_way():
    import optuna

    from agents.cmaes import cma_ask_tell
    from agents.external import nevergrad_ngopt, optuna_cmaes, optuna_tpe

    t = TaskConfig.build(**REAL)
    con = TunerConstraint(REAL, t.gain_box)
    # pycma: ConstrainedFitnessAL ranks the generation and adapts its multipliers
    es = cma_ask_tell(0)
    X = es.ask()
    G = con.values(X)
    es.tell_constrained(X, np.arange(len(X), dtype=float), G)
    assert es.es.countiter == 1 and es.al.count_updates == 1 and es.al.count_calls == len(X)
    # Optuna TPE: the values set on each trial (Trial.set_constraint), which the sampler reads
    o = optuna_tpe(0, batch=4, constraint=con)
    X = o.ask()
    o.tell_constrained(X, np.ones(4), con.values(X))
    trials = o.study.get_trials()
    assert all(tr.constraints == pytest.approx(dict(zip(con.keys, g))) for tr, g in zip(trials, con.values(X)))
    assert all(tr.state == optuna.trial.TrialState.COMPLETE for tr in trials)
    # CmaEsSampler takes no constraints: it is told the Deb keys
    oc = optuna_cmaes(0, batch=3)
    X = oc.ask()
    oc.tell_constrained(X, np.ones(3), np.array([[-0.5], [0.2], [-0.1]]))
    assert [tr.value for tr in oc.study.get_trials()] == [1.0, DEB_OFFSET + 0.2, 1.0]
    # Nevergrad: tell(..., constraint_violation=...), replayed on unpickling
    import pickle

    ng = nevergrad_ngopt(0, budget=40, batch=4)
    X = ng.ask()
    ng.tell_constrained(X, np.ones(4), con.values(X))
    again = pickle.loads(pickle.dumps(ng))
    assert np.array_equal(again.ask(), ng.ask())


def test_the_constraint_values_are_the_margins_of_the_gains():
    t = TaskConfig.build(**REAL)
    con = TunerConstraint(REAL, t.gain_box)
    A = np.random.default_rng(0).uniform(-1, 1, (3, 12))
    mc = t.margin_constraint()
    for a, v in zip(A, con.violations(A)):
        kp, kd = action_to_gains(a, t.gain_box)
        assert v == mc.evaluate(kp, kd)["constraint_violation"]


def test_a_constrained_run_resumes_to_the_uninterrupted_numbers(tmp_path, monkeypatch):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    full = make_tuner("cmaes", {"constraint": True}).run(55, seed=2, env_kwargs=REAL)
    assert list(cwd.iterdir()) == []  # pycma's augmented Lagrangian once logged into outcmaes/ here
    ck = str(tmp_path / "ck.pkl")
    make_tuner("cmaes", {"constraint": True}).run(55, seed=2, env_kwargs=REAL, checkpoint=ck, stop_after=2)
    res = make_tuner("cmaes", {"constraint": True}).run(55, seed=2, env_kwargs=REAL, checkpoint=ck, resume=True)
    assert res.kp == full.kp and res.kd == full.kd and res.cost == full.cost


def test_the_constraint_option_is_refused_where_it_cannot_apply():
    with pytest.raises(ValueError, match="constraint=True needs margin requirements"):
        make_tuner("cmaes", {"constraint": True}).run(11, seed=0)  # the paper track has none
    with pytest.raises(ValueError, match="constraint=True is not supported"):
        make_tuner("ars", {"constraint": True})
    with pytest.raises(ValueError, match="constraint_weight is the weight of the penalty of constraint=True"):
        make_tuner("ppo", {"constraint_weight": 5.0})
    for bad in (0.0, -1.0, float("nan"), True, "10"):
        with pytest.raises(ValueError, match="constraint_weight must be a finite positive number"):
            make_tuner("ppo", {"constraint": True, "constraint_weight": bad})
    with pytest.raises(ValueError, match="constraint must be True or False"):
        make_tuner("ga", {"constraint": "yes"})


# ---------------------------------------------------------------- the RL learners: a reward penalty


def test_the_penalty_wrapper_subtracts_the_weighted_violation_of_the_episodes_gains():
    import gymnasium as gym

    import stewart_env  # noqa: F401
    from agents.fixed import paper_gains
    from stewart_env.gains import gains_to_action
    from stewart_env.wrappers import ConstraintPenalty

    t = TaskConfig.build(**REAL)
    con = t.margin_constraint()
    kp, kd = paper_gains(t.machine_spec.gains)  # infeasible on the realistic track (PM about 6 deg)
    a = gains_to_action(kp, kd, t.gain_box).astype(np.float64)
    plain, wrapped = gym.make("StewartPD-v1", **REAL), ConstraintPenalty(gym.make("StewartPD-v1", **REAL), weight=7.0)
    plain.reset(seed=3)
    wrapped.reset(seed=3)
    _, r0, _, _, i0 = plain.step(a)
    _, r1, _, _, i1 = wrapped.step(a)
    v = i0["constraint_violation"]
    assert v > 0 and i1["constraint_violation"] == v and i1["cost"] == i0["cost"]
    assert r1 == r0 - 7.0 * v and i1["constraint_penalty"] == 7.0 * v
    # the gain schedule: the worst violation over (up to `checks` of) the distinct gain sets commanded
    env = ConstraintPenalty(gym.make("StewartGainSchedule-v1", **REAL), weight=2.0, checks=3)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    acts = [rng.uniform(-0.5, 0.5, 12) for _ in range(5)]
    done, k, seen = False, 0, []
    while not done:
        _, r, term, trunc, info = env.step(acts[min(k // 20, 4)])
        seen.append((np.asarray(info["kp"]), np.asarray(info["kd"])))
        done, k = term or trunc, k + 1
    distinct = list({np.concatenate(g).tobytes(): g for g in seen}.values())
    assert len(distinct) >= 4  # (an episode that fails early commands fewer)
    pick = np.unique(np.linspace(0, len(distinct) - 1, 3).round().astype(int))  # 3 of them, evenly spaced, the last included
    want = max(con.evaluate(*distinct[i])["constraint_violation"] for i in pick)
    assert info["constraint_violation"] == want and info["constraint_penalty"] == 2.0 * want
    with pytest.raises(ValueError, match="has no margin requirement"):
        ConstraintPenalty(gym.make("StewartPD-v1"))


def test_ppo_under_the_constraint_learns_from_the_penalised_reward():
    """PPO with constraint=True trains on the wrapped environments: the episodes it recorded
    carry the penalty; the config records the option; the reported costs are the unpenalised ones."""
    small = {"overrides": {"n_steps": 16, "batch_size": 16, "n_epochs": 1}}
    r = make_tuner("ppo", {**small, "constraint": True, "constraint_weight": 3.0}).run(140, seed=0, env_kwargs=REAL)
    assert r.config["constraint"] is True and r.config["constraint_weight"] == 3.0
    plain = make_tuner("ppo", small).run(140, seed=0, env_kwargs=REAL)
    assert "constraint" not in plain.config and "constraint_weight" not in plain.config
    # the first update's episodes are the same draws and actions: the same unpenalised costs
    assert r.history[0]["best_cost"] == plain.history[0]["best_cost"]
    assert r.kp != plain.kp  # the penalty changed what was learnt
