"""Baselines: GA operators, search quality against random search, determinism, resume, CLI, Ray."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from agents import make_tuner, run_agent
from agents.cli import main
from agents.ga import crossover, decode, encode, mutate, select
from stewart_env.gains import KD_BOUNDS, KP_BOUNDS


def test_ga_encode_decode():
    rng = np.random.default_rng(0)
    for decoding in ("linear", "log"):
        c = rng.integers(0, 2, (50, 120), dtype=np.int8)
        g = decode(c, 10, decoding)
        assert g[:, :6].min() >= KP_BOUNDS[0] and g[:, :6].max() <= KP_BOUNDS[1]
        assert g[:, 6:].min() >= KD_BOUNDS[0] and g[:, 6:].max() <= KD_BOUNDS[1]
        np.testing.assert_array_equal(encode(g, 10, decoding), c)
    zeros, ones = np.zeros((1, 120), np.int8), np.ones((1, 120), np.int8)
    np.testing.assert_allclose(decode(zeros, 10)[0], [1e4] * 6 + [1e3] * 6)
    np.testing.assert_allclose(decode(ones, 10)[0], [1e6] * 6 + [1e5] * 6)
    # linear decoding: one step of the last bit is (hi - lo) / 1023
    one = zeros.copy()
    one[0, 9] = 1
    assert decode(one, 10)[0, 0] - 1e4 == pytest.approx((1e6 - 1e4) / 1023)


def test_ga_mutation_statistics():
    rng = np.random.default_rng(1)
    pop = rng.integers(0, 2, (20000, 120), dtype=np.int8)
    m = mutate(pop, rng, 0.10, "chromosome")
    flips = (m != pop).sum(axis=1)
    assert set(np.unique(flips)) <= {0, 1}
    frac = flips.mean()
    assert abs(frac - 0.10) < 4 * np.sqrt(0.1 * 0.9 / 20000)
    mb = mutate(pop, rng, 0.01, "bit")
    rate = (mb != pop).mean()
    assert abs(rate - 0.01) < 4 * np.sqrt(0.01 * 0.99 / pop.size)


def test_ga_selection_and_crossover():
    rng = np.random.default_rng(2)
    costs = np.array([1.0, 2.0, 4.0, 8.0])
    picks = select(costs, 40000, rng, "roulette")
    freq = np.bincount(picks, minlength=4) / 40000
    fit = 1 / costs
    np.testing.assert_allclose(freq, fit / fit.sum(), atol=0.01)
    a = np.zeros((2, 20), np.int8)
    a[1] = 1
    kids = crossover(a, rng, 1.0, "single_point")
    assert np.all(kids.sum(axis=0) == 1)  # each locus kept from exactly one parent
    assert 0 < kids[0].sum() < 20 and np.all(np.diff(kids[0]) >= 0)  # one cut


def test_ga_is_elitist_and_keeps_population_size():
    res = make_tuner("ga", {"population": 20}).run(120, seed=3)
    best = [h["best_cost"] for h in res.history]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:]))
    assert [h["episodes"] for h in res.history] == [20, 40, 60, 80, 100, 120]
    assert res.episodes_used == 120 and res.cost == best[-1]


@pytest.mark.parametrize("agent", ["ga", "cmaes"])
def test_beats_random_search_on_small_budget(agent):
    budget = 300
    r = make_tuner("random").run(budget, seed=0)
    a = make_tuner(agent).run(budget, seed=0)
    assert a.cost < r.cost
    assert a.episodes_used <= budget


def test_fixed_entries_and_model_based():
    model = make_tuner("model").run(1, seed=0)
    mid = make_tuner("midrange").run(1, seed=0)
    paper = make_tuner("paper").run(1, seed=0)
    assert model.episodes_used == mid.episodes_used == paper.episodes_used == 1
    np.testing.assert_allclose(paper.kp, [9.623e5, 8.055e5, 7.939e5, 6.487e5, 7.755e5, 3.323e5], rtol=1e-5)
    assert model.cost < mid.cost  # the model's own numbers beat the centre of the box


@pytest.mark.parametrize("agent", ["ga", "cmaes", "random"])
def test_same_seed_same_result(agent):
    a = make_tuner(agent).run(150, seed=7)
    b = make_tuner(agent).run(150, seed=7)
    c = make_tuner(agent).run(150, seed=8)
    assert a.kp == b.kp and a.cost == b.cost
    assert [h["best_cost"] for h in a.history] == [h["best_cost"] for h in b.history]
    assert a.kp != c.kp


def _numbers(res):
    return res.kp, res.kd, res.cost, res.episodes_used, [(h["episodes"], h["best_cost"]) for h in res.history]


@pytest.mark.parametrize("agent, budget, cfg", [("ga", 400, {}), ("cmaes", 110, {}), ("ppo", 385, {"overrides": {"n_steps": 16, "n_epochs": 2}})])
def test_resume_equals_uninterrupted(tmp_path, agent, budget, cfg):
    full = make_tuner(agent, cfg).run(budget, seed=5)
    ck = str(tmp_path / "ck.pkl")
    part = make_tuner(agent, cfg).run(budget, seed=5, checkpoint=ck, stop_after=2)
    assert part.episodes_used < full.episodes_used
    resumed = make_tuner(agent, cfg).run(budget, seed=5, checkpoint=ck, resume=True)
    assert _numbers(resumed) == _numbers(full)


#: a gain-schedule task whose downward step overshoots into the stroke for most gains: episodes
#: end early (6 of 10 random-action episodes fail within 4-14 of 20 intervals)
SHORT_EPISODES = {"horizon": 0.2, "step_amplitude": -0.3}
SMALL_SB3 = {
    "sac": {"overrides": {"n_envs": 4, "learning_starts": 20, "batch_size": 32, "buffer_size": 5000}, "episodes_per_iteration": 4},
    "ppo-schedule": {"overrides": {"n_envs": 2, "n_steps": 20, "batch_size": 20, "n_epochs": 1}},
}


@pytest.mark.parametrize("agent", ["sac", "ppo-schedule"])
def test_sb3_learners_stop_at_their_budget_and_resume_across_the_stop(tmp_path, agent):
    """Failures make gain-schedule episodes shorter than an update's timesteps assume; the learner
    still stops at its budget of episodes (SAC used 34 of 30 here before), and a run interrupted
    and resumed equals the uninterrupted one."""
    full = make_tuner(agent, SMALL_SB3[agent]).run(30, seed=0, env_kwargs=SHORT_EPISODES)
    assert full.episodes_used == 30
    assert full.history[-1]["episodes"] == 30
    ck = str(tmp_path / "ck.pkl")
    make_tuner(agent, SMALL_SB3[agent]).run(30, seed=0, env_kwargs=SHORT_EPISODES, checkpoint=ck, stop_after=2)
    resumed = make_tuner(agent, SMALL_SB3[agent]).run(30, seed=0, env_kwargs=SHORT_EPISODES, checkpoint=ck, resume=True)
    assert _numbers(resumed) == _numbers(full)


def test_resume_with_larger_budget(tmp_path):
    ck = str(tmp_path / "ck.pkl")
    make_tuner("ga").run(200, seed=9, checkpoint=ck)
    longer = make_tuner("ga").run(400, seed=9, checkpoint=ck, resume=True)
    assert _numbers(longer) == _numbers(make_tuner("ga").run(400, seed=9))


def test_ppo_improves_on_its_first_episodes():
    res = make_tuner("ppo", {"overrides": {"n_epochs": 10}}).run(1500, seed=0)
    first, last = res.history[0]["batch_mean_cost"], res.history[-2]["batch_mean_cost"]
    assert last < first
    assert res.cost < first


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="unknown options"):
        make_tuner("ga", {"populaton": 10})
    with pytest.raises(ValueError, match="unknown agent"):
        make_tuner("hill-climb")
    with pytest.raises(ValueError, match="budget"):
        make_tuner("ga").run(0, seed=0)


REQUIRED = ("agent", "seed", "budget", "episodes_used", "kp", "kd", "cost", "wall_time_s", "history")


@pytest.mark.parametrize(
    "agent, budget, extra",
    [
        ("ga", 40, ["--config", "GA"]),
        ("cmaes", 30, []),
        ("random", 30, []),
        ("model", 1, []),
        ("paper", 1, []),
        ("midrange", 1, []),
        ("ppo", 70, ["--config", "PPO"]),
        ("ppo-schedule", 4, ["--config", "PPO", "--env-kwargs", '{"control_interval": 0.05}']),
        ("ars-residual", 120, []),
    ],
)
def test_cli_end_to_end(tmp_path, agent, budget, extra):
    ga_cfg = tmp_path / "ga.toml"
    ga_cfg.write_text("population = 20\nbits = 8\n")
    ppo_cfg = tmp_path / "ppo.yml"
    ppo_cfg.write_text(
        "StewartPD-v1:\n  policy: 'MlpPolicy'\n  n_envs: 2\n  n_steps: 16\n  batch_size: 16\n  n_epochs: 1\n"
        "StewartGainSchedule-v1:\n  policy: 'MlpPolicy'\n  n_envs: 2\n  n_steps: 20\n  batch_size: 20\n  n_epochs: 1\n"
    )
    extra = [{"GA": str(ga_cfg), "PPO": str(ppo_cfg)}.get(x, x) for x in extra]
    out = tmp_path / "run"
    argv = [agent, "--budget", str(budget), "--seed", "1", "--out", str(out), "--no-progress", *extra]
    assert main(argv) == 0  # in-process: the module entry point is tested by test_cli_reports_bad_arguments
    data = json.loads((out / "result.json").read_text())
    for k in REQUIRED:
        assert k in data
    assert data["agent"] == agent and data["seed"] == 1 and data["budget"] == budget
    assert len(data["kp"]) == len(data["kd"]) == 6 and np.isfinite(data["cost"])
    assert 0 < data["episodes_used"] <= budget + (1 if agent == "ppo" else 0)
    lines = (out / "history.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == data["history"]
    if agent.startswith("ppo"):
        assert (out / "policy.zip").exists()
    assert not [f for f in os.listdir(out) if ".tmp." in f]  # every file was renamed into place
    # resume of a finished run returns the same numbers
    assert main(argv + ["--resume"]) == 0
    again = json.loads((out / "result.json").read_text())
    assert again["kp"] == data["kp"] and again["cost"] == data["cost"]


def test_cli_reports_bad_arguments(tmp_path):
    p = subprocess.run([sys.executable, "-m", "agents", "ga", "--budget", "10", "--out", str(tmp_path), "--env-kwargs", '{"payload": -5}'], capture_output=True, text=True)
    assert p.returncode == 2 and "payload" in p.stderr


def test_ray_backend_gives_the_same_numbers(tmp_path):
    pytest.importorskip("ray", reason="the 'distributed' extra is not installed")
    local = run_agent("ga", 60, 4, str(tmp_path / "local"), config={"population": 20}, env_kwargs={"payload_range": [0.0, 100.0]}, progress=False)
    remote = run_agent("ga", 60, 4, str(tmp_path / "ray"), config={"population": 20}, env_kwargs={"payload_range": [0.0, 100.0]}, backend="ray", progress=False)
    assert local["kp"] == remote["kp"] and local["cost"] == remote["cost"]
    assert [h["best_cost"] for h in local["history"]] == [h["best_cost"] for h in remote["history"]]


def test_cmaes_schedule_scores_what_the_env_scores_and_resumes(tmp_path):
    """A phase schedule's cost is the episode cost of StewartGainSchedule-v1 driven by it (one
    kernel call per phase equals one per interval), and its run resumes exactly."""
    import gymnasium as gym

    from agents.evaluator import episode_seed_base
    from agents.schedule import PhaseSchedule

    cfg = {"phases": 3, "popsize": 6}
    kw = {"payload_range": [0.0, 100.0]}
    full = make_tuner("cmaes-schedule", cfg).run(36, seed=2, env_kwargs=kw)
    ck = str(tmp_path / "ck.pkl")
    make_tuner("cmaes-schedule", cfg).run(36, seed=2, env_kwargs=kw, checkpoint=ck, stop_after=2)
    resumed = make_tuner("cmaes-schedule", cfg).run(36, seed=2, env_kwargs=kw, checkpoint=ck, resume=True)
    assert _numbers(resumed) == _numbers(full) and resumed.extra["schedule"] == full.extra["schedule"]
    # replay every episode of the best generation's winner through the env: same cost
    best_episode = next(i for i, h in enumerate(full.history) if h["best_cost"] == full.cost)
    pol = PhaseSchedule(full.extra["schedule"])
    env = gym.make("StewartGainSchedule-v1", **kw)
    costs = []
    for e in range(best_episode * 6, best_episode * 6 + 6):  # one of these episodes found it
        obs, _ = env.reset(seed=episode_seed_base(2) + e)
        while True:
            obs, _, term, trunc, info = env.step(pol.predict(obs)[0])
            if term or trunc:
                break
        costs.append(info["cost"])
    assert full.cost in costs
    assert np.all(np.asarray(full.extra["schedule"]) <= 1.0) and len(full.kp) == 6


def test_schedule_finds_what_fixed_gains_cannot():
    """A 3-phase schedule search started from CMA-ES's best fixed gains (every phase the same)
    ends below their cost on the nominal step (the search reaches and improves on its start)."""
    fixed = make_tuner("cmaes").run(400, seed=0)
    x0 = np.asarray(fixed.extra["best_action"])
    sched = make_tuner("cmaes-schedule", {"phases": 3, "x0": x0.tolist(), "sigma0": 0.1}).run(300, seed=0)
    assert sched.cost < fixed.cost


def test_residual_stage_one_is_the_cmaes_entry_and_the_residual_starts_at_its_gains():
    """ars-residual's fixed-gain stage is the cmaes entry's run (whole generations up to a third
    of the budget, here 19 x 11 = 209 episodes of 600); its policy with a zero residual scores
    exactly those gains' StewartPD-v1 cost (the schedule env with a constant action sums to the
    one-decision env's cost, to 1e-12), and the kept policy is never worse than the fixed gains."""
    import gymnasium as gym

    from agents.residual import ResidualSchedule

    res = make_tuner("ars-residual").run(600, seed=1)
    base = make_tuner("cmaes").run(209, seed=1)
    assert res.extra["base_action"] == base.extra["best_action"] and res.extra["base_cost"] == base.cost
    assert res.extra["residual_kept"] and res.cost < 0.9 * base.cost  # 0.321 against 0.405
    assert res.episodes_used <= 600
    pol = ResidualSchedule(base.extra["best_action"], np.zeros((2, 5)))
    env = gym.make("StewartGainSchedule-v1")
    obs, _ = env.reset(seed=0)
    while True:
        obs, _, term, trunc, info = env.step(pol.predict(obs)[0])
        if term or trunc:
            break
    assert info["cost"] == pytest.approx(base.cost, rel=1e-12, abs=0)


def test_residual_schedule_is_leg_local_sign_symmetric_and_zero_on_the_reference():
    from agents.residual import ResidualSchedule

    rng = np.random.default_rng(0)
    pol = ResidualSchedule(rng.uniform(-0.5, 0.5, 12), rng.normal(0, 0.3, (2, 5)))
    obs = rng.uniform(-2, 2, 23).astype(np.float32)
    assert np.allclose(pol.residual(-obs), pol.residual(obs))  # a step down is scheduled as a step up
    on_ref = obs.copy()
    on_ref[:12] = 0.0
    assert np.array_equal(pol.predict(on_ref)[0], np.clip(pol.base_action, -1, 1).astype(np.float32))
    moved = obs.copy()
    moved[2] += 1.0  # leg 3's error: only leg 3's Kp and Kd move
    d = pol.residual(moved) - pol.residual(obs)
    assert np.flatnonzero(np.abs(d) > 1e-12).tolist() == [2, 8]
    assert np.allclose(pol.predict(np.stack([obs, moved]))[0], [pol.predict(obs)[0], pol.predict(moved)[0]])
    with pytest.raises(ValueError, match="W"):
        ResidualSchedule(np.zeros(12), np.zeros((12, 24)))


def test_residual_resumes_exactly_in_either_stage_and_takes_given_gains(tmp_path):
    full = make_tuner("ars-residual").run(300, seed=3)
    for stop in (3, 12):  # in the fixed-gain stage (10 generations), and in the ARS stage
        ck = str(tmp_path / f"ck{stop}.pkl")
        make_tuner("ars-residual").run(300, seed=3, checkpoint=ck, stop_after=stop)
        resumed = make_tuner("ars-residual").run(300, seed=3, checkpoint=ck, resume=True)
        assert _numbers(resumed) == _numbers(full) and resumed.extra["residual_schedule"] == full.extra["residual_schedule"]
    given = make_tuner("ars-residual", {"base_action": full.extra["base_action"]}).run(100, seed=3)
    assert given.extra["base_episodes"] == 0 and given.extra["base_action"] == full.extra["base_action"]
    assert given.history[0]["episodes"] == 8  # the first ARS iteration: 4 directions, both signs
    for bad, msg in (({"base_fraction": 1.0}, "base_fraction must be a number in"), ({"base_action": [0.0] * 11}, "base_action must be 12"),
                     ({"base_action": [2.0] * 12}, "base_action must be 12"), ({"noise": 0.0}, "noise must be > 0")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            make_tuner("ars-residual", bad)


# ---------------------------------------------------------------------------- the open tuner protocol


def _throwaway_distribution(root):
    """A distribution with a tuner in the stewart_gym.tuners entry-point group, installed by
    putting it on the path (a module and its .dist-info: what pip leaves in site-packages)."""
    import shutil
    from pathlib import Path

    root.mkdir(parents=True)
    src = Path(__file__).parent / "data" / "hillclimb" / "hillclimb_tuner.py"
    shutil.copy(src, root / "hillclimb_tuner.py")
    info = root / "hillclimb_tuner-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hillclimb-tuner\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[stewart_gym.tuners]\nhill-climb = hillclimb_tuner:make\n")
    return root


def test_a_tuner_from_another_distribution_runs_by_name(tmp_path):
    """Registered through the entry-point group only: python -m agents NAME (with resume) and a
    profile's agents = [...] on the leaderboard, in fresh processes, with no change here."""
    import json
    import os
    import subprocess
    import sys

    root = _throwaway_distribution(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    run = lambda *a: subprocess.run([sys.executable, "-m", *a], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)  # noqa: E731
    p = run("agents", "hill-climb", "--budget", "40", "--seed", "3", "--out", "full", "--no-progress")
    assert p.returncode == 0, p.stderr
    full = json.loads((tmp_path / "full" / "result.json").read_text())
    assert full["agent"] == "hill-climb" and full["episodes_used"] == 40 and full["config"] == {"step": 0.3, "batch": 8}
    # interrupted after 20 episodes, resumed to 40: the numbers of the uninterrupted run
    assert run("agents", "hill-climb", "--budget", "20", "--seed", "3", "--out", "part", "--no-progress").returncode == 0
    p = run("agents", "hill-climb", "--budget", "40", "--seed", "3", "--out", "part", "--resume", "--no-progress")
    assert p.returncode == 0, p.stderr
    part = json.loads((tmp_path / "part" / "result.json").read_text())
    assert part["kp"] == full["kp"] and part["cost"] == full["cost"]
    # the same run; its history also has a line at 20 episodes, where the first call stopped
    seen = {h["episodes"]: h["best_cost"] for h in part["history"]}
    assert all(seen[h["episodes"]] == h["best_cost"] for h in full["history"])
    (tmp_path / "p.toml").write_text('budget = 24\nseeds = [0, 1]\nagents = ["hill-climb", "random"]\nfixed = ["paper"]\nbootstrap_reps = 50\n'
                                      '[agent_config.hill-climb]\nbatch = 6\n')  # fmt: skip
    p = run("evaluation", "--profile", "p.toml", "--out", "board", "--no-figures")
    assert p.returncode == 0, p.stderr
    board = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    e = next(e for e in board["entries"] if e["entry"] == "hill-climb")
    assert e["kind"] == "learner" and e["n_runs"] == 2 and e["episodes_used"] == 24
    assert "hill-climb" in board["fixed_target"]["entries"]


def test_ask_tell_budget_is_never_exceeded_and_bad_asks_are_named():
    from agents.asktell import AskTellTuner

    class Big:
        def __init__(self, seed):
            self.rng = np.random.default_rng(seed)

        def ask(self):
            return self.rng.uniform(-1, 1, (7, 12))

        def tell(self, a, c):
            assert a.shape == (7, 12) and c.shape == (7,)

    res = AskTellTuner("big", lambda seed: Big(seed)).run(17, seed=0)
    assert res.episodes_used == 17  # 7 + 7 + 3 of a batch the budget cut short
    bad = AskTellTuner("bad", lambda seed: type("B", (), {"ask": lambda self: np.full((2, 12), 1.5), "tell": lambda self, a, c: None})())
    with pytest.raises(ValueError, match=r"bad: ask\(\) returned an action outside \[-1, 1\]: actions\[0, 0\] = 1.5"):
        bad.run(10, seed=0)
    with pytest.raises(ValueError, match="unknown options"):
        AskTellTuner("big", lambda seed: Big(seed), colour="red")


@pytest.mark.parametrize("agent", ["scipy-de", "optuna-tpe", "optuna-cmaes", "nevergrad", "ars"])
def test_new_entries_resume_exactly_and_depend_on_the_seed(tmp_path, agent):
    pytest.importorskip("optuna")
    pytest.importorskip("nevergrad")
    full = make_tuner(agent).run(230, seed=5)
    ck = str(tmp_path / "ck.pkl")
    make_tuner(agent).run(230, seed=5, checkpoint=ck, stop_after=2)
    resumed = make_tuner(agent).run(230, seed=5, checkpoint=ck, resume=True)
    assert _numbers(resumed) == _numbers(full)
    assert make_tuner(agent).run(230, seed=6).cost != full.cost
    assert full.episodes_used <= 230 and full.sim_time_s > 0


def test_reevaluation_tells_the_mean_of_each_candidates_draws():
    """``reevaluations=r``: each candidate is scored on r episodes of their own seeds (under the
    training distribution, r different draws) and told, recorded and ranked by the mean. The same
    run with every candidate listed r times and r = 1 sees the same episodes, so the told means
    are exactly the means of its pairs; the budget counts every episode; bad values are named."""
    from agents.asktell import AskTellTuner

    class Fixed:  # three candidates per batch, told costs kept
        def __init__(self, seed, repeat=1):
            self.rng, self.repeat, self.told = np.random.default_rng(seed), repeat, []

        def ask(self):
            return np.repeat(self.rng.uniform(-1, 1, (3, 12)), self.repeat, axis=0)

        def tell(self, a, c):
            self.told.append(np.asarray(c, float).copy())

    kw = {"env_kwargs": {"preset": "realistic", "distribution": "train"}}
    objs = {}

    def factory(key, repeat):
        def make(seed):
            objs[key] = Fixed(seed, repeat)
            return objs[key]

        return make

    res = AskTellTuner("re", factory("r2", 1), reevaluations=2).run(12, seed=3, **kw)
    AskTellTuner("dup", factory("dup", 2)).run(12, seed=3, **kw)
    assert res.episodes_used == 12
    told, pairs = np.concatenate(objs["r2"].told), np.concatenate(objs["dup"].told).reshape(-1, 2)
    assert told.shape == (6,) and np.array_equal(told, pairs.mean(axis=1))
    assert np.any(pairs[:, 0] != pairs[:, 1])  # the two draws of a candidate differ: re-evaluation averages noise
    assert res.extra["best_seen_cost"] == told.min()  # the delivered gains: the best mean, not the luckiest draw
    assert res.cost == res.extra["inference"]["mean"]  # reported: their mean on the fixed inference draws
    short = AskTellTuner("re", factory("r3", 1), reevaluations=4).run(10, seed=3, **kw)
    assert short.episodes_used == 8  # two candidates of 4 episodes; the last 2 episodes cannot score a third
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="reevaluations must be an integer >= 1"):
            AskTellTuner("re", factory("x", 1), reevaluations=bad)
