"""Harness and leaderboard: statistics on known inputs, end to end, resume, output agreement, Ray."""

import csv
import json
import re
import numpy as np
import pytest

from evaluation import stats
from evaluation.cli import main
from evaluation.harness import Profile, load_profile, run_profile
from evaluation.suite import SUITE


def test_iqm_and_aggregates_on_known_inputs():
    assert stats.iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm(np.array([[1.0, 100.0], [2.0, 3.0]])) == pytest.approx(2.5)
    a = stats.aggregate(np.array([1.0, 2.0, 3.0, 10.0]))
    assert a["median"] == 2.5 and a["mean"] == 4.0 and a["iqm"] == pytest.approx(2.5)


def test_bootstrap_ci():
    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 1.0, (40, 3))
    lo, hi = stats.stratified_bootstrap_ci(x, stats.iqm, reps=500)
    assert lo < stats.iqm(x) < hi and hi - lo < 1.0
    # the standard error of the mean of 120 N(0,1) draws is 0.091: a 95 % CI is about +-0.18
    lo, hi = stats.stratified_bootstrap_ci(x, lambda s: float(np.mean(s)), reps=2000)
    assert 0.25 < hi - lo < 0.45
    assert stats.stratified_bootstrap_ci(np.array([[2.0, 3.0]]), stats.iqm) == (2.5, 2.5)


def _per_replicate_ci(s, fn, reps, seed):
    """The bootstrap interval as first defined: ``fn`` of each resampled matrix, one at a time."""
    idx = np.random.default_rng(seed).integers(0, s.shape[0], (reps,) + s.shape)
    boot = np.array([fn(np.take_along_axis(s, idx[r], axis=0)) for r in range(reps)])
    return tuple(float(v) for v in np.quantile(boot, [0.025, 0.975]))


def test_bootstrap_replicates_at_once_equal_one_at_a_time_to_the_last_bit():
    """The board's intervals take every replicate in one array call (IQM, median and mean of all
    scores, of mission groups weighing the same, and the probability of improvement); each must
    equal its replicate computed alone, bit for bit, or the committed boards would change. Cases:
    ties (rounded scores), a NaN, magnitudes over 16 decades, groups of one to several columns."""
    rng = np.random.default_rng(11)
    for case in range(12):
        n, m, reps = int(rng.integers(2, 7)), int(rng.integers(2, 16)), int(rng.integers(10, 40))
        s = rng.lognormal(0.0, 1.0, (n, m))
        if case % 4 == 1:
            s = np.round(s, 1)
        elif case % 4 == 2:
            s[rng.integers(n), rng.integers(m)] = np.nan
        elif case % 4 == 3:
            s *= 10.0 ** rng.uniform(-8, 8, (n, m))
        ie = stats.interval_estimates(s, reps=reps, seed=case)
        groups = [f"g{g}" for g in rng.integers(0, min(m, 4), m)]
        ge = stats.grouped_interval_estimates(s, groups, reps=reps, seed=case)
        cols = [np.array([j for j, g in enumerate(groups) if g == name]) for name in dict.fromkeys(groups)]
        for k, f in stats.AGGREGATES.items():
            assert np.array_equal((ie[k]["ci_low"], ie[k]["ci_high"]), _per_replicate_ci(s, f, reps, case), equal_nan=True), (case, k)
            grouped = lambda x, f=f: float(np.mean([f(x[:, c]) for c in cols]))  # noqa: E731
            assert np.array_equal((ge[k]["ci_low"], ge[k]["ci_high"]), _per_replicate_ci(s, grouped, reps, case), equal_nan=True), (case, k, groups)
        c = stats.curve_iqm(s, reps=reps, seed=case)
        for j in range(m):
            assert np.array_equal((c["ci_low"][j], c["ci_high"][j]), _per_replicate_ci(s[:, j : j + 1], stats.iqm, reps, case), equal_nan=True), (case, j)
        y = np.round(rng.lognormal(0.0, 1.0, (int(rng.integers(1, 6)), m)), 1)
        p = stats.probability_of_improvement(s, y, reps=reps, seed=case)
        r = np.random.default_rng(case)
        boot = []
        for _ in range(reps):  # the draws and _poi of each replicate, one at a time
            xi = np.take_along_axis(s, r.integers(0, s.shape[0], s.shape), axis=0)
            yi = np.take_along_axis(y, r.integers(0, y.shape[0], y.shape), axis=0)
            boot.append(stats._poi(xi, yi))
        assert (p["ci_low"], p["ci_high"]) == tuple(float(v) for v in np.quantile(boot, [0.025, 0.975]))
    # many runs and tasks: the replicates go in several calls (bounded memory), the same numbers
    x, y = np.round(rng.random((40, 30)), 2), np.round(rng.random((40, 30)), 2)
    p, r, boot = stats.probability_of_improvement(x, y, reps=200, seed=1), np.random.default_rng(1), []
    for _ in range(200):
        xi = np.take_along_axis(x, r.integers(0, 40, x.shape), axis=0)
        boot.append(stats._poi(xi, np.take_along_axis(y, r.integers(0, 40, y.shape), axis=0)))
    assert (p["ci_low"], p["ci_high"]) == tuple(float(v) for v in np.quantile(boot, [0.025, 0.975]))


def test_probability_of_improvement_on_known_inputs():
    x = np.array([[1.0], [2.0]])
    y = np.array([[3.0], [4.0]])
    assert stats.probability_of_improvement(x, y)["value"] == 1.0
    assert stats.probability_of_improvement(y, x)["value"] == 0.0
    assert stats.probability_of_improvement(x, x)["value"] == 0.5
    # 1 < 2 and 3 > 2: one win and one loss of two comparisons
    assert stats.probability_of_improvement(np.array([[1.0], [3.0]]), np.array([[2.0]]))["value"] == 0.5
    # averaged over tasks: a win on task 0 and a tie on task 1
    assert stats.probability_of_improvement(np.array([[1.0, 5.0]]), np.array([[2.0, 5.0]]))["value"] == 0.75


def test_curve_iqm_shapes():
    c = stats.curve_iqm(np.array([[3.0, 2.0, 1.0], [4.0, 2.0, 1.5]]), reps=100)
    assert len(c["iqm"]) == 3 and all(lo <= v <= hi for v, lo, hi in zip(c["iqm"], c["ci_low"], c["ci_high"]))


def test_profiles_load_and_validate(tmp_path):
    q, p = load_profile("quick"), load_profile("paper")
    assert q.budget <= 500 and len(q.seeds) >= 3
    assert p.budget == 3000 and len(p.seeds) >= 10
    bad = tmp_path / "bad.toml"
    bad.write_text('budget = 10\nseeds = [0]\nagents = ["hill-climb"]\n')
    with pytest.raises(ValueError, match="unknown agent"):
        load_profile(str(bad))
    with pytest.raises(ValueError, match="no profile"):
        load_profile("nope")


def _tiny(name="tiny", **kw):
    base = dict(
        name=name, budget=20, seeds=[0, 1], agents=["ga", "random"], fixed=["paper", "model"], workers=1, bootstrap_reps=200,
        agent_config={"ga": {"population": 10}, "random": {"batch": 10}},
    )
    base.update(kw)
    return Profile(**base)


def _numbers(board):
    return [(r["entry"], r["seed"], r["mission"], r["cost"]) for r in board["runs"]]


@pytest.fixture(scope="module")
def tiny_board(tmp_path_factory):
    """One tiny leaderboard shared by the tests that read its outputs."""
    out = tmp_path_factory.mktemp("tiny")
    return run_profile(_tiny(), str(out), progress=False), out


def test_outputs_agree_and_rank(tiny_board):
    board, tmp_path = tiny_board
    md = (tmp_path / "leaderboard.md").read_text()
    js = json.loads((tmp_path / "leaderboard.json").read_text())
    rows = list(csv.DictReader((tmp_path / "leaderboard.csv").open()))
    # JSON = what run_profile returned; CSV = JSON's per-run records
    assert js["entries"][0]["entry"] == board["entries"][0]["entry"]
    assert len(rows) == len(js["runs"]) == (2 * 2 + 2) * len(SUITE)
    for r, j in zip(rows, js["runs"]):
        assert r["entry"] == j["entry"] and int(r["seed"]) == j["seed"] and r["mission"] == j["mission"]
        assert float(r["cost"]) == j["cost"]
    # Markdown: the ranked table carries the JSON aggregates in the JSON order
    table = [l for l in md.splitlines() if re.match(r"\| \d+ \|", l)]
    assert [l.split("|")[2].strip() for l in table] == [e["entry"] for e in js["entries"]]
    for l, e in zip(table, js["entries"]):
        assert f"{e['heldout_normalised']['iqm']['value']:.3f}" in l.split("|")[5]
    vals = [e["heldout_normalised"]["iqm"]["value"] for e in js["entries"]]
    assert vals == sorted(vals)
    paper = next(e for e in js["entries"] if e["entry"] == "paper")
    assert paper["heldout_normalised"]["iqm"]["value"] == pytest.approx(1.0)
    assert js["profile"]["budget"] == 20 and js["versions"]["numpy"]
    # the kernels' first compile is timed apart from each run's wall time, and shown
    assert all(e["compile_s"] is not None and e["compile_s"] > 0 for e in js["entries"]) and "| compile (s) |" in md
    for f in ("sample_efficiency.png", "missions.png", "fig8_leg_lengths.png", "fig9_forces.png", "fig10_track_error.png", "fig11_payload.png", "platform.png"):
        assert (tmp_path / "figures" / f).stat().st_size > 10_000


def test_resume_after_interruption(tmp_path):
    prof = _tiny()
    assert run_profile(prof, str(tmp_path / "a"), progress=False, max_jobs=3) == {}
    done = list((tmp_path / "a" / "runs" / "tiny").rglob("scores.json"))
    assert len(done) == 3
    resumed = run_profile(prof, str(tmp_path / "a"), progress=False, figures=False)
    fresh = run_profile(prof, str(tmp_path / "b"), progress=False, figures=False)
    assert _numbers(resumed) == _numbers(fresh)
    assert resumed["entries"][0]["heldout_normalised"] == fresh["entries"][0]["heldout_normalised"]


def test_runs_record_library_versions_and_the_board_says_when_they_differ(tmp_path):
    """Every run's result.json records the versions its numbers depend on; a board built from runs
    of other versions (or of none recorded) names the library, the versions and the runs."""
    from agents.versions import RESULT_LIBRARIES, library_versions

    prof = _tiny(agents=["random"], seeds=[0, 1], fixed=["paper"])
    board = run_profile(prof, str(tmp_path), progress=False, figures=False)
    now = library_versions()
    for lib in ("numpy", "numba", "scipy", "cma", "optuna", "cmaes", "nevergrad", "stable-baselines3", "torch"):
        assert lib in RESULT_LIBRARIES and now[lib]  # installed in the test environment
    res = json.loads((tmp_path / "runs" / "tiny" / "random" / "seed-0" / "result.json").read_text())
    assert res["versions"] == now
    assert board["run_versions"] == {"not_recorded": [], "differ": {}}
    assert "Runs made with another" not in (tmp_path / "leaderboard.md").read_text()
    # one run made with another Optuna, one that recorded nothing: the rebuilt board says so
    res["versions"]["optuna"] = "0.0.1"
    (tmp_path / "runs" / "tiny" / "random" / "seed-0" / "result.json").write_text(json.dumps(res))
    old = json.loads((tmp_path / "runs" / "tiny" / "random" / "seed-1" / "result.json").read_text())
    del old["versions"]
    (tmp_path / "runs" / "tiny" / "random" / "seed-1" / "result.json").write_text(json.dumps(old))
    rebuilt = run_profile(prof, str(tmp_path), progress=False, figures=False)
    assert rebuilt["run_versions"] == {"not_recorded": ["random/seed-1"], "differ": {"optuna": {"now": now["optuna"], "runs": {"0.0.1": ["random/seed-0"]}}}}
    md = (tmp_path / "leaderboard.md").read_text()
    assert f"**Runs made with another optuna** than this board's {now['optuna']}: 0.0.1 in 1 run(s) (random/seed-0)" in md
    assert "1 run(s) recorded no library versions" in md


def test_cli_end_to_end_with_schedule_policy(tmp_path, capsys):
    prof = tmp_path / "p.toml"
    prof.write_text(
        'name = "e2e"\nbudget = 3\nseeds = [0]\nagents = ["ppo-schedule", "cmaes"]\nfixed = ["paper"]\nworkers = 2\nbootstrap_reps = 100\n'
        '[agent_config.ppo-schedule]\noverrides = { n_envs = 1, n_steps = 100, batch_size = 50, n_epochs = 1 }\n'
        '[agent_config.cmaes]\npopsize = 3\n'
    )
    assert main(["--profile", str(prof), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    js = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    assert {e["entry"] for e in js["entries"]} == {"ppo-schedule", "cmaes", "paper"}
    assert all(np.isfinite(r["cost"]) for r in js["runs"])
    # not a terminal: one line per finished job, and one when building the tables
    assert "Leaderboard" in out and out.count("] ") >= 3 and "building the tables and figures" in out


def test_ray_backend_same_numbers(tmp_path):
    pytest.importorskip("ray", reason="the 'distributed' extra is not installed")
    prof = _tiny(agents=["ga"], seeds=[0], fixed=["paper"])
    local = run_profile(prof, str(tmp_path / "l"), progress=False, figures=False)
    remote = run_profile(prof, str(tmp_path / "r"), backend="ray", progress=False, figures=False)
    assert _numbers(local) == _numbers(remote)


def test_heldout_iqm_recomputed_from_the_per_run_scores(tiny_board):
    """The held-out aggregate holds the held-out missions only (not the training task): it is
    recomputed here from the per-run normalised scores in leaderboard.json."""
    _, out = tiny_board
    js = json.loads((out / "leaderboard.json").read_text())
    train = js["missions"][0]["name"]
    assert "training task" in train
    for e in js["entries"]:
        held = np.array([[r["normalised_cost"] for r in js["runs"] if r["entry"] == e["entry"] and r["seed"] == s and r["mission"] != train]
                         for s in sorted({r["seed"] for r in js["runs"] if r["entry"] == e["entry"]})])  # fmt: skip
        assert held.shape[1] == len(SUITE) - 1
        assert e["heldout_normalised"]["iqm"]["value"] == pytest.approx(stats.iqm(held), rel=1e-12)
        with_train = np.array([[r["normalised_cost"] for r in js["runs"] if r["entry"] == e["entry"] and r["seed"] == s]
                               for s in sorted({r["seed"] for r in js["runs"] if r["entry"] == e["entry"]})])  # fmt: skip
        assert e["all_normalised"]["iqm"]["value"] == pytest.approx(stats.iqm(with_train), rel=1e-12)


def test_fixed_target_statistics_on_known_inputs():
    hist = [{"episodes": 10, "best_cost": 3.0}, {"episodes": 20, "best_cost": 1.0}, {"episodes": 30, "best_cost": 0.5}]
    assert stats.hitting_episodes(hist, 2.0) == 20 and stats.hitting_episodes(hist, 0.5) == 30
    assert stats.hitting_episodes(hist, 0.1) == np.inf
    # COCO's ERT: (20 + 30 + 100 unsuccessful) / 2 successes
    assert stats.ert(np.array([20.0, 30.0, np.inf]), np.array([100.0, 100.0, 100.0])) == 75.0
    assert stats.ert(np.array([np.inf]), np.array([50.0])) == np.inf
    np.testing.assert_allclose(stats.runtime_ecdf(np.array([[5.0, np.inf], [10.0, 20.0]]), [1, 5, 10, 100]), [0, 0.25, 0.5, 0.75])
    t = stats.target_ladder(4.0, 0.25, 5)
    np.testing.assert_allclose(t, [4.0, 2.0, 1.0, 0.5, 0.25])
    with pytest.raises(ValueError):
        stats.target_ladder(0.2, 0.5)


def test_anytime_scores_and_fixed_target_on_a_board(tmp_path):
    """Anytime scores at 100 episodes are what the run had then: for best-so-far tuners the
    training-task cost at 100 episodes is no better than at the end; the ERT table covers every
    learner and the ladder spans the random median to the best cost found."""
    p = Profile(name="anytime", budget=130, seeds=[0, 1], agents=["cmaes", "random", "ars", "ars-residual"], fixed=["paper"], bootstrap_reps=100)
    board = run_profile(p, out=str(tmp_path), progress=False, figures=True)
    ent = {e["entry"]: e for e in board["entries"]}
    for a in ("cmaes", "random", "ars", "ars-residual"):
        assert "100" in ent[a]["anytime"], a
    # a residual schedule's snapshot is scored by running it: the same cost as the env gives it
    import gymnasium as gym

    from agents.residual import ResidualSchedule

    run = tmp_path / "runs" / "anytime" / "ars-residual" / "seed-0"
    snap = json.loads((run / "result.json").read_text())["extra"]["anytime"]["100"]["residual_schedule"]
    pol, env = ResidualSchedule(**snap), gym.make("StewartGainSchedule-v1")
    obs, _ = env.reset(seed=0)
    while True:
        obs, _, term, trunc, info = env.step(pol.predict(obs)[0])
        if term or trunc:
            break
    sc = json.loads((run / "scores.json").read_text())
    assert sc["anytime"]["100"][next(iter(sc["scores"]))]["cost"] == info["cost"]
    for a in ("cmaes", "random"):
        for seed in (0, 1):
            sc = json.loads((tmp_path / "runs" / "anytime" / a / f"seed-{seed}" / "scores.json").read_text())
            first = next(iter(sc["scores"]))
            assert sc["anytime"]["100"][first]["cost"] >= sc["scores"][first]["cost"]
    # the anytime IQM is over the held-out missions only (the training task is its own column),
    # normalised by the reference, recomputed here from the runs' files
    names = [n for n, _, _ in SUITE]
    ref = json.loads((tmp_path / "runs" / "anytime" / "paper" / "seed-0" / "scores.json").read_text())["scores"]
    for a in ("cmaes", "random"):
        at = [json.loads((tmp_path / "runs" / "anytime" / a / f"seed-{s}" / "scores.json").read_text())["anytime"]["100"] for s in (0, 1)]
        norm = np.array([[sc[n]["cost"] / ref[n]["cost"] for n in names[1:]] for sc in at])
        assert ent[a]["anytime"]["100"]["value"] == pytest.approx(stats.iqm(norm), rel=1e-12)
    ft = board["fixed_target"]
    assert set(ft["entries"]) == {"cmaes", "random", "ars", "ars-residual"}
    assert ft["targets"][0] == pytest.approx(ft["random_median"]) and ft["targets"][-1] == pytest.approx(ft["best_found"])
    assert max(min(ft["entries"][a]["ert"]) for a in ft["entries"]) < np.inf  # the easiest target is reached
    assert (tmp_path / "figures" / "ecdf.png").stat().st_size > 5000
    md = (tmp_path / "leaderboard.md").read_text()
    assert "## Anytime" in md and "## Fixed target" in md and "overhead (s)" in md
