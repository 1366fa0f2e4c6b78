"""What a tuner delivers under a noisy training cost: the selection step on common random numbers
(charged to the budget) and the inference value it reports (agents.selection)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import stewart_env  # noqa: F401
from agents import make_tuner
from agents.asktell import AskTellTuner
from agents.evaluator import Evaluator, episode_seed_base
from agents.selection import (
    INFERENCE_DRAWS, SELECTION_CANDIDATES, SELECTION_SHARE, inference_seeds, selection_plan, selection_seeds,
)  # fmt: skip
from evaluation.suite import REALISTIC_SUITE

#: a noisy training task (the realistic preset's sensor noise and machine draws), kept short
NOISY = {"preset": "realistic", "horizon": 0.3, "randomise": {"force_limit": (3300.0, 5500.0), "platform_mass_scale": (0.8, 1.25)}}


def test_the_plan_spends_its_share_only_under_noise_and_only_where_it_can_select():
    assert selection_plan(3000, noisy=False) is None
    p = selection_plan(3000, noisy=True)
    assert (p.tuning, p.candidates, p.draws) == (2700, SELECTION_CANDIDATES, 50) and p.episodes == 300
    assert p.episodes <= SELECTION_SHARE * 3000
    assert selection_plan(179, noisy=True) is None  # fewer than 3 draws per candidate: no step
    assert selection_plan(180, noisy=True).draws == 3


def test_the_evaluator_knows_a_noisy_training_task():
    assert not Evaluator("StewartPD-v1", {}).noisy
    assert not Evaluator("StewartPD-v1", {"actuator": {"force_limit": 4400.0, "time_constant": 0.008}}).noisy
    for kw in ({"preset": "realistic"}, {"payload_range": (0.0, 100.0)}, {"distribution": "train"}, {"randomise": {"leg_mass_scale": (0.9, 1.1)}}):
        assert Evaluator("StewartPD-v1", kw).noisy, kw
    # a set of tasks is noisy when one of them is
    assert Evaluator("StewartPD-v1", {}, tasks=[{}, {"payload_range": (0.0, 50.0)}]).noisy


def _fresh_costs(action: np.ndarray, seeds: list[int], kw: dict) -> np.ndarray:
    """The cost of ``action`` on fresh single environments reset with ``seeds``: a check written
    apart from the evaluator."""
    env = gym.make("StewartPD-v1", **kw)
    out = []
    for s in seeds:
        env.reset(seed=int(s))
        out.append(env.step(np.asarray(action, np.float32))[4]["cost"])
    return np.array(out)


@pytest.fixture(scope="module")
def noisy_cmaes():
    return make_tuner("cmaes").run(300, seed=4, env_kwargs=NOISY)


def test_a_noisy_run_selects_on_common_draws_and_reports_the_inference_value(noisy_cmaes):
    res = noisy_cmaes
    sel, inf = res.extra["selection"], res.extra["inference"]
    plan = selection_plan(300, True)
    assert res.episodes_used == 300 == plan.tuning + len(sel["candidates"]) * sel["draws"]
    assert sel["draws"] == plan.draws and len(sel["candidates"]) == SELECTION_CANDIDATES
    # pycma's distribution mean comes first; the rest are the best distinct gain sets seen
    assert sel["candidates"][0]["source"] == "recommendation"
    assert all(c["source"] == "seen" for c in sel["candidates"][1:])
    acts = [np.array(c["action"]) for c in sel["candidates"]]
    assert len({a.tobytes() for a in acts}) == len(acts)
    # every candidate was scored on the same draws: recomputed on fresh envs at those seeds
    seeds = selection_seeds(4, sel["draws"])
    assert sel["first_seed"] == seeds[0]
    for c, a in zip(sel["candidates"], acts):
        assert _fresh_costs(a, seeds, NOISY).mean() == pytest.approx(c["mean"], rel=1e-12)
    # the lowest mean is delivered, and the reported cost is its mean on the fixed inference draws
    means = [c["mean"] for c in sel["candidates"]]
    assert sel["chosen"] == int(np.argmin(means))
    np.testing.assert_array_equal(res.extra["best_action"], acts[sel["chosen"]])
    assert inf["draws"] == INFERENCE_DRAWS
    assert res.cost == inf["mean"] == pytest.approx(_fresh_costs(acts[sel["chosen"]], inference_seeds(), NOISY).mean(), rel=1e-12)
    # the best cost seen is kept as a diagnostic: the luckiest draw, below what the gains cost
    assert res.extra["best_seen_cost"] < res.cost
    # the selection's entry closes the history, which keeps the best seen as its best_cost
    assert res.history[-1]["episodes"] == 300 and res.history[-1]["selected_cost"] == means[sel["chosen"]]


def test_the_recommendation_is_pycmas_distribution_mean(noisy_cmaes):
    """Rebuilt from a checkpoint of the same run: the first candidate is es.result.xfavorite."""
    from agents.cmaes import cma_ask_tell

    obj = cma_ask_tell(seed=4)
    X = obj.ask()
    obj.tell(X, np.arange(len(X), dtype=float))  # one generation told: the mean has moved
    assert not np.allclose(obj.es.result.xfavorite, 0.0)
    np.testing.assert_array_equal(obj.recommend(), np.clip(obj.es.result.xfavorite, -1, 1))
    assert np.all(np.abs(np.array(noisy_cmaes.extra["selection"]["candidates"][0]["action"])) <= 1)


def test_a_deterministic_task_has_no_selection_and_reports_the_best_cost():
    res = make_tuner("cmaes").run(300, seed=4)
    assert "selection" not in res.extra and "inference" not in res.extra and "best_seen_cost" not in res.extra
    assert res.episodes_used == 300 and res.cost == min(h["best_cost"] for h in res.history)
    assert "selected_cost" not in res.history[-1]


def test_a_noisy_run_resumes_and_continues_to_the_uninterrupted_numbers(tmp_path):
    def numbers(r):
        return r.kp, r.kd, r.cost, r.episodes_used, r.extra["selection"], r.extra["inference"]["mean"], [(h["episodes"], h["best_cost"]) for h in r.history]

    full = make_tuner("ga", {"population": 20}).run(300, seed=1, env_kwargs=NOISY)
    ck = str(tmp_path / "ck.pkl")
    make_tuner("ga", {"population": 20}).run(300, seed=1, env_kwargs=NOISY, checkpoint=ck, stop_after=3)
    resumed = make_tuner("ga", {"population": 20}).run(300, seed=1, env_kwargs=NOISY, checkpoint=ck, resume=True)
    assert numbers(resumed) == numbers(full)
    # a finished run continued with a larger budget tunes on from its best seen and selects again
    # (CMA-ES: the ask/tell loop finishes a generation the smaller budget cut short)
    ck2 = str(tmp_path / "ck2.pkl")
    make_tuner("cmaes").run(200, seed=1, env_kwargs=NOISY, checkpoint=ck2)
    longer = make_tuner("cmaes").run(400, seed=1, env_kwargs=NOISY, checkpoint=ck2, resume=True)
    straight = make_tuner("cmaes").run(400, seed=1, env_kwargs=NOISY)
    assert numbers(longer)[:-1] == numbers(straight)[:-1]  # the history also holds the cut generation's two parts
    assert [h for h in longer.history if "selected_cost" in h] == [longer.history[-1]]


def test_selection_and_inference_draws_are_apart_from_training_and_held_out_seeds():
    held = set(range(len(REALISTIC_SUITE)))
    inf = set(inference_seeds())
    assert not inf & held
    for seed in range(10):
        train = set(range(episode_seed_base(seed), episode_seed_base(seed) + 3000))
        sel = set(selection_seeds(seed, 50))
        assert not sel & held and not sel & train and not inf & train and not inf & sel


class _Plugin:
    """An ask/tell plugin with its own recommendation (a fixed point it trusts)."""

    def __init__(self, seed: int, point: float = 0.25):
        self.rng, self.point = np.random.default_rng(seed), point

    def ask(self):
        return self.rng.uniform(-1, 1, (10, 12))

    def tell(self, actions, costs):
        pass

    def recommend(self):
        return np.full(12, self.point)


def test_a_plugin_recommendation_is_the_first_candidate_and_a_bad_one_is_named():
    res = AskTellTuner("plugin", _Plugin).run(200, seed=0, env_kwargs=NOISY)
    first = res.extra["selection"]["candidates"][0]
    assert first["source"] == "recommendation" and first["action"] == [0.25] * 12
    with pytest.raises(ValueError, match=r"bad: recommend\(\) returned an action outside \[-1, 1\]"):
        AskTellTuner("bad", _Plugin, point=3.0).run(200, seed=0, env_kwargs=NOISY)


def test_nevergrad_is_told_the_cost_is_noisy():
    pytest.importorskip("nevergrad")
    from agents.external import nevergrad_ngopt

    assert nevergrad_ngopt(seed=0, budget=100, noisy=True).opt.parametrization.function.deterministic is False
    assert nevergrad_ngopt(seed=0, budget=100).opt.parametrization.function.deterministic is True
    res = make_tuner("nevergrad").run(200, seed=0, env_kwargs=NOISY)
    assert res.extra["selection"]["candidates"][0]["source"] == "recommendation"


def test_a_noisy_board_ranks_delivered_gains_by_their_inference_values(tmp_path):
    """On a noisy profile the board's training-distribution column is the runs' inference values,
    its ERT and curves follow the inference value of what each run would deliver at each budget,
    and its anytime scores re-score that delivery, not the best draw seen."""
    from evaluation.harness import run_profile
    from evaluation.profile import Profile

    prof = Profile(name="noisy", budget=200, seeds=[0], agents=["cmaes"], fixed=["paper"], workers=1, bootstrap_reps=100, train_env=dict(NOISY))
    board = run_profile(prof, str(tmp_path), progress=False, figures=False)
    res = __import__("json").loads((tmp_path / "runs" / "noisy" / "cmaes" / "seed-0" / "result.json").read_text())
    cm = next(e for e in board["entries"] if e["entry"] == "cmaes")
    assert cm["training_distribution_cost"]["iqm"]["value"] == res["cost"] == res["extra"]["inference"]["mean"]
    trace = res["extra"]["inference_trace"]
    assert [t["episodes"] for t in trace] == [100, 200] and trace[-1]["best_cost"] == res["cost"]
    # at 100 episodes (no selection below 180) the run would deliver pycma's mean as it was then
    snap = res["extra"]["anytime"]["100"]
    assert snap["action"] == snap["recommended"][0] and snap["inference"] == trace[0]["best_cost"]
    assert snap["inference"] == pytest.approx(_fresh_costs(np.array(snap["action"]), inference_seeds(), NOISY).mean(), rel=1e-12)
    assert board["fixed_target"]["entries"]["cmaes"]["trace"] == "inference"
    assert cm["curve"]["episodes"][-1] == 200
    md = (tmp_path / "leaderboard.md").read_text()
    assert "## The training distribution: what the delivered gains cost" in md and "| cmaes | inference |" in md
