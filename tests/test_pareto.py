"""The cost-margin view (evaluation.pareto): the non-dominated filter, the NSGA-II front of a
board, its points scored and certified as runs are, the figure, the report and the site's data."""

import json

import numpy as np
import pytest

from evaluation.pareto import non_dominated


def _brute_force_front(c, m):
    keep = []
    for i in range(len(c)):
        dominated = any((c[j] <= c[i] and m[j] >= m[i]) and (c[j] < c[i] or m[j] > m[i]) for j in range(len(c)))
        if not dominated:
            keep.append(i)
    return keep


def test_non_dominated_is_the_brute_force_front():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 60):
        c, m = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        c[: n // 3] = np.round(c[: n // 3], 1)  # ties in cost
        got = non_dominated(c, m)
        assert sorted(got.tolist()) == _brute_force_front(c, m)
        assert np.all(np.diff(c[got]) >= 0) and np.all(np.diff(m[got]) > 0)  # by cost; margin rising along it
    # two identical points: one kept; a point better in both: alone
    assert non_dominated([1.0, 1.0], [0.5, 0.5]).tolist() == [0]
    assert non_dominated([2.0, 1.0, 3.0], [0.1, 0.9, 0.5]).tolist() == [1]


@pytest.fixture(scope="module")
def pareto_board(tmp_path_factory):
    from evaluation.jobs import run_profile
    from evaluation.profile import Profile

    from evaluation import pareto

    out = tmp_path_factory.mktemp("pareto")
    mp = pytest.MonkeyPatch()  # a smaller front than the boards' (3 NSGA-II points, 2 levels): the same code, fewer points to score
    mp.setattr(pareto, "FRONT_POINTS", 3)
    mp.setattr(pareto, "EPSILON_LEVELS", (0.3, 0.6))
    prof = Profile(name="pareto", budget=40, seeds=[0], agents=["random"], fixed=["paper", "model"], reference="model", suite="realistic",
                   train_env={"preset": "realistic"}, workers=1, bootstrap_reps=50, agent_config={"random": {"batch": 20}}, pareto=True)  # fmt: skip
    board = run_profile(prof, str(out), progress=False, figures=False)
    yield prof, board.to_dict(), out
    mp.undo()


def test_the_front_is_searched_scored_and_certified_as_runs_are(pareto_board):
    from evaluation.board import heldout_estimates
    from evaluation.certification import certify_gains

    prof, board, out = pareto_board
    pv = board["pareto"]
    stored = json.loads((out / "runs" / "pareto" / "pareto" / "front.json").read_text())
    assert stored["episodes"] == pv["episodes"] == 40 and pv["search"]["budget"] == 40
    t = stored["trials"]
    assert len(t["training_cost"]) == 40
    # the front: the search's non-dominated trials (cost down, disk margin up); up to FRONT_POINTS of them scored
    front = non_dominated(t["training_cost"], t["disk_margin"])
    nsga = [p for p in stored["points"] if p["method"] == "nsga2"]
    assert stored["front_size"] == len(front) and 1 <= len(nsga) <= 3 == stored["config"]["points"]
    assert {p["trial"] for p in nsga} <= set(front.tolist())
    # the epsilon-constraint half: one CMA-ES run per level, the budget split between them
    eps = [p for p in stored["points"] if p["method"] == "epsilon"]
    assert [p["level"] for p in eps] == [0.3, 0.6] == stored["config"]["epsilon_levels"] and all(p["episodes"] <= 20 for p in eps)
    assert pv["search"]["epsilon_episodes"] == sum(p["episodes"] for p in eps)
    names = [m["name"] for m in board["missions"]]
    ref = np.array([m["reference_cost"] for m in board["missions"]])
    key = lambda p: (p["method"], p["certificate"]["margins"]["disk_margin"])  # noqa: E731
    assert len(pv["front"]) == len(stored["points"])
    for p, q in zip(sorted(stored["points"], key=key), pv["front"]):
        assert q["method"] == p["method"]
        # the board's point: the stored certificate's disk margin and the board's aggregate of the stored scores
        assert q["disk_margin"] == p["certificate"]["margins"]["disk_margin"] and q["kp"] == p["kp"]
        row = np.array([p["scores"][n]["cost"] for n in names[1:]]) / ref[1:]
        assert q["heldout"] == pytest.approx(heldout_estimates(prof, row[None, :], reps=1)["iqm"]["value"], rel=1e-12)
    # one point certified again from its gains alone: the same certificate
    p = stored["points"][0]
    assert certify_gains({"preset": "realistic"}, p["kp"], p["kd"]) == p["certificate"]
    # every run is a point: its certificate's disk margin; a run's held-out score from the board's own rows
    assert len(pv["runs"]) == 1 + 2  # random, paper, model
    for r in pv["runs"]:
        rows = [x for x in board["runs"] if x["entry"] == r["entry"] and x["seed"] == r["seed"]]
        assert r["disk_margin"] == rows[0]["disk_margin"] and r["passes"] == rows[0]["passes"]
        row = np.array([x["normalised_cost"] for x in rows if x["mission"] != names[0]])
        assert r["heldout"] == pytest.approx(heldout_estimates(prof, row[None, :], reps=1)["iqm"]["value"], rel=1e-12)
    model = next(r for r in pv["runs"] if r["entry"] == "model")
    assert model["passes"] and model["disk_margin"] >= 0.3
    # the marked points are exactly the front's points no other front point beats on both axes
    F = pv["front"]
    marked = {i for i, p in enumerate(F) if p.get("non_dominated")}
    assert marked == set(non_dominated([p["heldout"] for p in F], [p["disk_margin"] for p in F]).tolist())
    ends = sorted((F[i] for i in marked), key=lambda p: p["disk_margin"])
    if len(ends) > 1:
        want = 0.1 * (ends[-1]["heldout"] - ends[0]["heldout"]) / (ends[-1]["disk_margin"] - ends[0]["disk_margin"])
        assert pv["cost_per_0.1_disk_margin"] == pytest.approx(want, rel=1e-12)


def test_a_rebuilt_board_reuses_the_front_and_a_new_budget_searches_again(pareto_board, monkeypatch):
    from evaluation import pareto

    prof, board, out = pareto_board
    runs_root = str(out / "runs" / "pareto")
    calls = []
    real = pareto.search_front
    monkeypatch.setattr(pareto, "search_front", lambda *a, **k: calls.append(a) or real(*a, **k))
    stored = json.loads((out / "runs" / "pareto" / "pareto" / "front.json").read_text())
    monkeypatch.setattr(pareto, "FRONT_POINTS", 3)
    monkeypatch.setattr(pareto, "EPSILON_LEVELS", (0.3, 0.6))
    again = pareto.load_or_search_front(runs_root, prof.train_env, prof.budget, prof.suite)
    assert calls == [] and again["points"] == stored["points"]
    # another budget, sampler seed or level set is another front: the stored one is not reused
    assert pareto.front_config(prof.train_env, 50, prof.suite) != stored["config"] == pareto.front_config(prof.train_env, prof.budget, prof.suite)
    assert pareto.front_config(prof.train_env, prof.budget, prof.suite, seed=1) != stored["config"]
    monkeypatch.setattr(pareto, "EPSILON_LEVELS", (0.3,))
    assert pareto.front_config(prof.train_env, prof.budget, prof.suite) != stored["config"]


def test_the_figure_report_and_site_show_the_front(pareto_board, tmp_path):
    from evaluation.figures import pareto_figure
    from evaluation.report import leaderboard_markdown
    from evaluation.site import _pareto_block

    _, board, _ = pareto_board
    pareto_figure(board, str(tmp_path / "pareto.png"))
    assert (tmp_path / "pareto.png").stat().st_size > 20_000
    md = leaderboard_markdown(board)
    assert "## Cost against robustness: the front" in md
    for p in board["pareto"]["front"]:
        assert f"| {p['disk_margin']:.3f} | {p['heldout']:.3f} | {p['training_cost']:.4f} |" in md
    assert "| CMA-ES, eps 0.6 |" in md
    assert 'id="chart-pareto"' in _pareto_block(board) and _pareto_block({**board, "pareto": None}) == ""


def test_a_profile_without_a_disk_requirement_refuses_the_view():
    from evaluation.profile import Profile

    with pytest.raises(ValueError, match="pareto = true needs a training task with a disk-margin requirement"):
        Profile(name="x", budget=10, seeds=[0], agents=["random"], pareto=True)
    with pytest.raises(ValueError, match="pareto must be true or false, got 'yes'"):
        Profile(name="x", budget=10, seeds=[0], agents=["random"], train_env={"preset": "realistic"}, pareto="yes")
