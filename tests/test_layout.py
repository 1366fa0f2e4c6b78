"""The code's layout rules (docs/layout.md): no import circle, the kernel's slots private to one
module, short kernel signatures, and the rollout API that the envs use."""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import agents
import evaluation
import stewart_env
from stewart_env import PAPER_GAINS, missions, simulate
from stewart_env.cost import RunningCost, running_cost
from stewart_env.simulator import STATUS_OK, STATUS_STROKE, ObsSpec, Rollout, RolloutBatch, observe_legs

PACKAGES = {p.__name__: Path(p.__file__).parent for p in (stewart_env, agents, evaluation)}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, root in PACKAGES.items():
        for path in root.rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module of the three packages that ``name`` imports, at the top or inside a function."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = base[: len(base) - node.level + 1]
                mod = ".".join(root + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def test_no_import_circle():
    """Module A imports B (at the top or lazily in a function) and B imports A, directly or
    through others: a circle. Package ``__init__`` files that re-export their own modules are
    the packages' front doors and are left out of the graph."""
    mods = _modules()
    graph = {m: {t for t in _imports(m, p, mods) if t not in PACKAGES} for m, p in mods.items() if m not in PACKAGES}
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        colour[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if colour.get(t) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(t):] + [t]))
            if t in graph and colour.get(t) is None:
                visit(t)
        stack.pop()
        colour[m] = 2

    for m in sorted(graph):
        if colour.get(m) is None:
            visit(m)


def test_metric_slots_stay_in_one_module_and_rollout_internals_in_the_kernel_and_the_simulator():
    slot = re.compile(r"\b_[AM]_[A-Z]+\b")
    private = re.compile(r"\b(?:r|rollout|probe|self\._rollout|env\._rollout)\._(?:acc|state|legs|rk|Fff|s|noise|machine|plan|act|rec)\b")
    owners_slots = {"stewart_env._metrics"}  # the accumulator's and the metrics' slots: one module
    owners = {"stewart_env._kernel", "stewart_env._block", "stewart_env.simulator", "stewart_env._metrics", "stewart_env.rollout", "stewart_env.rollout_batch"}
    for name, path in _modules().items():
        text = path.read_text()
        if name not in owners_slots:
            assert not slot.search(text), f"{path} uses a kernel slot {slot.search(text).group()}"
        if name not in owners:
            assert not private.search(text), f"{path} touches a rollout's private state: {private.search(text).group()}"


def test_no_module_of_stewart_env_is_longer_than_500_lines():
    """A module is a room with one purpose (docs/layout.md); past 500 lines it holds several."""
    long = {name: n for name, path in _modules().items() if name.startswith("stewart_env") and (n := len(path.read_text().splitlines())) > 500}
    assert not long, f"modules over 500 lines: {long}"


def _private_definitions(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Each private name (``_x``: a function, class, module-level name or ``self._x`` attribute)
    -> the packages that define it."""
    out: dict[str, set[str]] = {}
    for name, path in modules.items():
        pkg = name.split(".")[0]
        for n in ast.walk(ast.parse(path.read_text())):
            found = []
            if isinstance(n, (ast.FunctionDef, ast.ClassDef)):
                found = [n.name]
            elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store) and isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"):
                found = [n.attr]
            elif isinstance(n, ast.Assign):
                found = [t.id for t in n.targets if isinstance(t, ast.Name)]
            for f in found:
                if f.startswith("_") and not f.startswith("__"):
                    out.setdefault(f, set()).add(pkg)
    return out


def test_no_private_name_crosses_a_package_boundary():
    """``stewart_env``, ``agents`` and ``evaluation`` reach each other only through public names:
    no module imports, or reads as an attribute, a private name (``_x``) that only another of the
    three packages defines. (A name defined in both, such as a common ``_check``, is left alone.)"""
    mods = _modules()
    defs = _private_definitions(mods)
    crossings = []
    for name, path in mods.items():
        pkg = name.split(".")[0]
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.ImportFrom):
                used = [a.name for a in n.names]
            elif isinstance(n, ast.Attribute) and not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")):
                used = [n.attr]
            else:
                continue
            for u in used:
                owners = defs.get(u, set())
                if u.startswith("_") and not u.startswith("__") and owners and pkg not in owners:
                    crossings.append(f"{name}:{n.lineno} uses {u} of {sorted(owners)}")
    assert not crossings, "private names across packages:\n" + "\n".join(crossings)


def test_no_kernel_function_takes_more_than_16_parameters():
    from numba.core.registry import CPUDispatcher

    seen = 0
    for name, path in _modules().items():
        if not name.startswith("stewart_env"):
            continue
        mod = __import__(name, fromlist=["_"])
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
                n = len(inspect.signature(obj.py_func).parameters)
                seen += 1
                assert n <= 16, f"{name}.{obj.py_func.__name__} takes {n} parameters"
    assert seen >= 20  # the kernels were found


# ---------------------------------------------------------------------------- the rollout API
def _spec(table1):
    return ObsSpec(0.1, 0.1, 5.0, 1.0)


def test_rollout_in_intervals_equals_simulate_and_reports_through_its_api(table1):
    kp, kd = PAPER_GAINS
    mis = missions.leg_step(table1, 0.1)
    rc = RunningCost.of(tracking=False, scale=0.1)
    r = Rollout(table1, mis, t_end=0.5, running_cost=rc, observe=_spec(table1))
    r.set_gains(kp, kd)
    while not r.done:
        r.advance(7)
        assert r.status == STATUS_OK
        assert r.cost_so_far == running_cost(r.iae, tracking=False, scale=0.1)
        obs = r.observation()
        Lr, dLr = r.leg_reference
        expect = observe_legs(Lr, dLr, r.legs.L, r.legs.dL, min(1.0, r.t / 1.0), _spec(table1), np.empty(13))
        np.testing.assert_array_equal(obs, expect)
    one = simulate(table1, kp, kd, mis, t_end=0.5, record=False)
    assert r.result().metrics == pytest.approx(one.metrics, nan_ok=True, rel=0, abs=0)


def test_rollout_batch_rows_equal_separate_rollouts(table1, rng):
    """Rows with their own gains (changed every interval), payloads and actuators, one of them
    failing on the way, give exactly the numbers of separate rollouts."""
    mis = missions.leg_step(table1, 0.1)
    acts = [None, {"force_limit": 4400.0, "time_constant": 0.0064}, {"force_limit": 3000.0}, None]
    models = [table1, table1.replace(payload=100.0), table1, table1.replace(payload=30.0)]
    kw = dict(t_end=0.3, control_period=0.001)

    def make(i):
        return Rollout(models[i], mis, actuator=acts[i], running_cost=RunningCost(1.0), observe=_spec(table1), **kw)

    batch = RolloutBatch(4, make(0), running_cost=RunningCost(1.0), observe=_spec(table1))
    loners = [make(i) for i in range(4)]
    for i in range(4):
        batch.load(i, make(i))
    obs = np.zeros((4, 13))
    step = 0
    while not batch.done.all():
        kp = 10 ** rng.uniform(4, 6, (4, 6))
        kd = 10 ** rng.uniform(3, 5, (4, 6))
        kp[3] = 1e4 if step == 3 else kp[3]  # row 3: soft gains for a while
        live = batch.advance(10, kp, kd)
        batch.observation(obs, live)
        for i in live.tolist():
            loners[i].advance(10, kp[i], kd[i])
            assert batch.status[i] == loners[i].status
            assert batch.cost_so_far[i] == loners[i].cost_so_far
            np.testing.assert_array_equal(obs[i], loners[i].observation())
            np.testing.assert_array_equal(batch.legs.F[i], loners[i].legs.F)
        step += 1
    together = batch.results(np.arange(4))  # the metrics of every row finished in one call
    for i in range(4):
        a, b = batch.rollout(i).result(), loners[i].result()
        assert a.failure == b.failure == together[i].failure
        assert a.metrics == pytest.approx(b.metrics, nan_ok=True, rel=0, abs=0)
        assert together[i].metrics == pytest.approx(b.metrics, nan_ok=True, rel=0, abs=0)


def test_a_reloaded_batch_row_takes_the_new_rollouts_feed_forward(table1):
    """A row keeps the feed-forward table it copied while the next rollout brings the same one
    (a set-up's table is one object); a rollout with another table (here another payload, with
    gravity compensation) is copied in: each episode of the row equals a rollout run alone."""
    mis = missions.leg_step(table1, 0.1)
    kp, kd = PAPER_GAINS
    cache: dict = {}
    heavy = table1.replace(payload=80.0)

    def make(model):
        return Rollout(model, mis, t_end=0.1, gravity_compensation=True, setup_cache=cache, running_cost=RunningCost(1.0), observe=_spec(table1))

    first = make(table1)
    assert np.abs(first._Fff).max() > 0.0 and make(table1)._Fff is first._Fff  # the cached table, shared
    assert not np.array_equal(make(heavy)._Fff, first._Fff)
    batch = RolloutBatch(1, first, running_cost=RunningCost(1.0), observe=_spec(table1))
    for model in (table1, heavy, heavy, table1):
        batch.clear(0)
        batch.load(0, make(model))
        alone = make(model)
        while not batch.done.all():
            batch.advance(10, kp[None], kd[None])
            alone.advance(10, kp, kd)
        assert batch.rollout(0).result().metrics == pytest.approx(alone.result().metrics, nan_ok=True, rel=0, abs=0)
        np.testing.assert_array_equal(batch.legs.F[0], alone.legs.F)


def _assert_row_stepped_as_alone(batch, i, loner, action, flags, obs, one):
    """Row ``i`` of ``batch``, just stepped with ``action`` (its ``flags``, ``obs``), equals
    ``loner`` stepped alone with it: the flag, gains, observation, step and cost."""
    f, kp1, kd1 = loner.step_action(action, 10, one)
    kp, kd = batch.gains
    assert flags[i] == f
    np.testing.assert_array_equal(kp[i], kp1)
    np.testing.assert_array_equal(kd[i], kd1)
    np.testing.assert_array_equal(obs[i, :13], one[:13])
    assert batch.k[i] == loner.k and batch.cost_so_far[i] == loner.cost_so_far


def test_rollout_batch_step_actions_in_blocks_equals_each_rollouts_step_action(table1, rng):
    """With a block's width of rows or more running, each block maps its rows' actions in its own
    thread: every row's gains, clip flag, observation, state and cost equal its own
    :meth:`Rollout.step_action`'s, and a row of ``rows`` already done has its action mapped all
    the same (its gains and flag written, nothing run), as before the mapping moved."""
    from stewart_env._block import WB
    from stewart_env.gains import TABLE1_BOX, _map_action

    mis = missions.leg_step(table1, 0.1)
    N = WB + 3
    kw = dict(t_end=0.05, running_cost=RunningCost(1.0), observe=_spec(table1), gain_box=TABLE1_BOX)
    batch = RolloutBatch(N, Rollout(table1, mis, **kw), running_cost=RunningCost(1.0), observe=_spec(table1), gain_box=TABLE1_BOX)
    loners = [Rollout(table1, mis, **kw) for _ in range(N)]
    for i in range(N):
        batch.load(i, Rollout(table1, mis, **kw))
    obs, one = np.zeros((N, 23), np.float32), np.zeros(23, np.float32)
    c0, span = TABLE1_BOX._log_terms()
    while not batch.done[0]:  # row 0 alone to its horizon
        a = rng.uniform(-1.2, 1.2, (N, 12)).astype(np.float32)
        batch.step_actions(a, 10, obs, rows=np.array([0]))
        loners[0].step_action(a[0], 10, one)
    runs = batch.kernel_runs["blocks"]
    while not batch.done.all():
        a = rng.uniform(-1.2, 1.2, (N, 12)).astype(np.float32)  # some components clipped
        live, flags = batch.step_actions(a, 10, obs)
        kp, kd = batch.gains
        assert live.tolist() == list(range(1, N))
        kp0, kd0 = np.empty(6), np.empty(6)
        assert flags[0] == _map_action(a[0].astype(np.float64), c0, span, kp0, kd0)  # done: mapped, not run (the kernels take the action widened)
        np.testing.assert_array_equal(kp[0], kp0)
        np.testing.assert_array_equal(kd[0], kd0)
        for i in live.tolist():
            _assert_row_stepped_as_alone(batch, i, loners[i], a[i], flags, obs, one)
    assert batch.kernel_runs["blocks"] == runs + 5  # every interval of the N - 1 rows ran in blocks
    for i in range(N):
        assert batch.rollout(i).result().metrics == pytest.approx(loners[i].result().metrics, nan_ok=True, rel=0, abs=0)


def test_rollout_batch_step_actions_equals_each_rollouts_step_action(table1, rng):
    """The batch's gain-schedule step (actions mapped, advanced and observed in one call) gives
    every row exactly its own :meth:`Rollout.step_action`: gains, clip flags, state,
    observation and cost; an action that is not finite runs nothing; rows fewer than a block run
    one rollout per thread, and ``kernel_runs`` says so."""
    from stewart_env.gains import TABLE1_BOX

    mis = missions.leg_step(table1, 0.1)
    acts = [None, {"force_limit": 4400.0, "time_constant": 0.0064}, None]
    kw = dict(t_end=0.2, running_cost=RunningCost(1.0), observe=_spec(table1), gain_box=TABLE1_BOX)

    def make(i):
        return Rollout(table1, mis, actuator=acts[i], **kw)

    batch = RolloutBatch(3, make(0), running_cost=RunningCost(1.0), observe=_spec(table1), gain_box=TABLE1_BOX)
    loners = [make(i) for i in range(3)]
    for i in range(3):
        batch.load(i, make(i))
    obs, one = np.zeros((3, 23), np.float32), np.zeros(23, np.float32)
    nan = np.zeros((3, 12), np.float32)
    nan[1, 4] = np.nan
    live, flags = batch.step_actions(nan, 10, obs)
    assert live.size == 0 and flags[1] == 2 and not batch.started.any()  # nothing ran
    while not batch.done.all():
        a = rng.uniform(-1.2, 1.2, (3, 12)).astype(np.float32)  # some components clipped
        live, flags = batch.step_actions(a, 10, obs)
        for i in live.tolist():
            _assert_row_stepped_as_alone(batch, i, loners[i], a[i], flags, obs, one)
            np.testing.assert_array_equal(batch.legs.F[i], loners[i].legs.F)
    assert batch.kernel_runs == {"blocks": 0, "scalar": 20}
    for i in range(3):
        assert batch.rollout(i).result().metrics == pytest.approx(loners[i].result().metrics, nan_ok=True, rel=0, abs=0)
    with pytest.raises(ValueError, match="shape \\(3, 12\\)"):
        batch.step_actions(np.zeros((2, 12)), 10, obs)
    with pytest.raises(ValueError, match="row indices in \\[0, 3\\)"):
        batch.advance(5, np.full((3, 6), 1e5), np.full((3, 6), 1e4), rows=[0, 3])


def test_a_fresh_copy_of_a_rollout_runs_as_a_new_one(table1):
    """``Rollout._fresh_copy`` (what the gain-schedule env takes when an episode repeats the last
    set-up): each copy runs exactly as a rollout built anew, and neither touches the original or
    the other copy (their state is their own)."""
    mis = missions.leg_step(table1, 0.1)
    sensor = {"length_noise": 1e-6, "rate_noise": 1.4e-3, "delay": 1e-3}
    kw = dict(t_end=0.2, actuator={"force_limit": 4400.0, "time_constant": 0.0064}, control_period=1e-3, sensor=sensor, noise_seed=5)
    built = Rollout(table1, mis, **kw)
    x0 = built._state.x.copy()
    a, b = built._fresh_copy(), built._fresh_copy()
    new = Rollout(table1, mis, **kw)
    for r, gains in ((a, (1e5, 1e4)), (new, (1e5, 1e4)), (b, (3e5, 2e4))):
        while not r.done:
            r.advance(10, *gains)
    assert a.result().metrics == pytest.approx(new.result().metrics, nan_ok=True, rel=0, abs=0)
    assert b.result().metrics != pytest.approx(a.result().metrics, nan_ok=True, rel=0, abs=0)
    assert not built.started and built.k == 0
    np.testing.assert_array_equal(built._state.x, x0)
    with pytest.raises(RuntimeError, match="not started"):
        a._fresh_copy()


def test_a_batch_row_restarts_a_copy_of_its_template_as_a_full_load_would(table1):
    """``RolloutBatch.load_copy`` (the vector env's start of an episode that repeats its set-up)
    puts back only the start state when the row's last rollout was a copy of the same template.
    Every episode's numbers equal those of a fresh copy loaded in full, also when the row ran
    another set-up in between (another platform mass, actuator and sensor noise), loaded by
    ``load`` or by ``load_copy``, which must then load the row's machine, actuator and noise again."""
    mis = missions.leg_step(table1, 0.1)
    sensor = {"length_noise": 1e-6, "rate_noise": 1.4e-3, "delay": 1e-3}
    real = dict(actuator={"force_limit": 4400.0, "time_constant": 0.0064}, control_period=1e-3, sensor=sensor)
    heavy = table1.replace(platform_mass=1.5 * table1.platform_mass)
    a = Rollout(table1, mis, t_end=0.1, **real, noise_seed=1)
    b = Rollout(heavy, mis, t_end=0.1, actuator={"force_limit": 3000.0}, control_period=1e-3, sensor=sensor, noise_seed=2)

    def run(batch, r):
        while not batch.done[1]:
            batch.advance(7, np.full((2, 6), 2e5), np.full((2, 6), 2e4), rows=[1])
        assert batch.rollout(1) is r
        return r.result().metrics

    ref_a, ref_b = RolloutBatch(2, a), RolloutBatch(2, a)
    ref_a.load(1, a._fresh_copy())
    ref_b.load(1, b._fresh_copy())
    want = {"a": run(ref_a, ref_a.rollout(1)), "b": run(ref_b, ref_b.rollout(1))}
    assert want["a"] != pytest.approx(want["b"], nan_ok=True, rel=0, abs=0)
    batch = RolloutBatch(2, a)
    for name, how in (("a", "copy"), ("a", "copy"), ("b", "copy"), ("a", "copy"), ("b", "load"), ("a", "copy"), ("a", "copy")):
        template = a if name == "a" else b
        if how == "copy":
            r = batch.load_copy(1, template)
        else:
            r = template._fresh_copy()
            batch.load(1, r)
        assert r is not template and not r.started and r.k == 0
        assert run(batch, r) == pytest.approx(want[name], nan_ok=True, rel=0, abs=0), (name, how)
    assert not a.started and not b.started  # the templates are only read
    with pytest.raises(RuntimeError, match="not started"):
        batch.load_copy(0, r)


def test_rollout_api_refuses_misuse(table1):
    mis = missions.leg_step(table1, 0.1)
    r = Rollout(table1, mis, t_end=0.1)
    with pytest.raises(ValueError, match="no gains"):
        r.advance(5)
    with pytest.raises(ValueError, match="both kp and kd"):
        r.advance(5, kp=1e5)
    with pytest.raises(ValueError, match="running_cost"):
        r.cost_so_far
    with pytest.raises(ValueError, match="gain_box"):
        r.step_action(np.zeros(12), 5)
    batch = RolloutBatch(2, r)
    with pytest.raises(ValueError, match="hold no rollout"):
        batch.advance(5, np.full((2, 6), 1e5), np.full((2, 6), 1e4))
    other = Rollout(table1, missions.leg_step(table1, 0.05), t_end=0.1)
    with pytest.raises(ValueError, match="share its template's mission"):
        batch.load(0, other)
    r.advance(5, 1e5, 1e4)
    with pytest.raises(ValueError, match="has not started"):
        batch.load(0, r)


def test_rollout_status_names_a_stroke_failure(table1):
    r = Rollout(table1, missions.leg_step(table1, 0.1), t_end=1.0)
    while not r.done:
        r.advance(10, 1e3, 1e2)  # far too soft: the platform sags out of the stroke
    assert r.status == STATUS_STROKE and r.failed
    assert r.result().failure.startswith("stroke")


# ---------------------------------------------------------------------------- the Policy type
def test_policies_round_trip_through_plain_data(rng):
    from agents.ars import LinearPolicy
    from agents.policy import Policy, load_artifact, policy_kinds
    from agents.residual import ResidualSchedule
    from agents.schedule import PhaseSchedule

    obs = rng.uniform(-1, 1, 23).astype(np.float32)
    obs[12] = 0.4
    pols = [
        PhaseSchedule(rng.uniform(-1, 1, (3, 12))),
        LinearPolicy(rng.normal(0, 0.1, (12, 24)), rng.normal(0, 1, 23), rng.uniform(0.5, 2, 23)),
        ResidualSchedule(rng.uniform(-1, 1, 12), rng.normal(0, 0.1, (2, 5))),
    ]
    assert {"phase_schedule", "linear", "residual_schedule", "sb3"} <= set(policy_kinds())
    for p in pols:
        d = p.to_dict()
        assert d["kind"] == p.kind
        q = load_artifact(d)
        assert type(q) is type(p) and isinstance(q, Policy)
        np.testing.assert_array_equal(q.act(obs), p.act(obs))
        np.testing.assert_array_equal(q.predict(obs)[0], p.act(obs))
    with pytest.raises(ValueError, match="unknown policy kind 'nope'"):
        load_artifact({"kind": "nope"})


def test_artifact_of_reads_new_and_earlier_results():
    from agents.policy import Gains, anytime_artifacts, artifact_of, load_artifact

    old = {"agent": "cmaes-schedule", "budget": 300, "env_id": "StewartGainSchedule-v1", "kp": [1e5] * 6, "kd": [1e4] * 6,
           "extra": {"schedule": [[0.0] * 12] * 2, "anytime": {"100": {"action": [0.5] * 24}, "300": {"action": [0.1] * 24}}}}  # fmt: skip
    art = artifact_of(old)
    assert art == {"kind": "phase_schedule", "actions": [[0.0] * 12] * 2}
    assert anytime_artifacts(old) == {"100": {"kind": "phase_schedule", "actions": [[0.5] * 12] * 2}}
    gains = {"agent": "cmaes", "budget": 10, "env_id": "StewartPD-v1", "kp": [1e5] * 6, "kd": [1e4] * 6, "extra": {"best_action": [0.25] * 12}}
    g = load_artifact(artifact_of(gains))
    assert isinstance(g, Gains) and g.action.dtype == np.float32
    np.testing.assert_array_equal(g.action, np.full(12, 0.25, np.float32))
    assert artifact_of({**gains, "artifact": {"kind": "linear", "M": [[0.0]]}}) == {"kind": "linear", "M": [[0.0]]}


def test_only_the_evaluator_moves_the_episode_and_time_counters():
    counters = re.compile(r"\b(?:evaluator|pd|ev)\.(?:episodes|sim_time_s)\s*(?:\+|-)?=(?!=)")
    for name, path in _modules().items():
        if name == "agents.evaluator":
            continue
        hit = counters.search(path.read_text())
        assert hit is None, f"{path} changes an evaluator's counter itself: {hit.group()}"


# ---------------------------------------------------------------------------- one definition each
def test_settling_time_is_the_kernels_definition(table1):
    """stewart-tune's per-leg settling time and the cost's settling time are one function: on a
    response recorded at every step, simulator.settling_time of the legs equals the metric."""
    from stewart_env.simulator import settling_time

    for kp, kd in ((PAPER_GAINS[0], PAPER_GAINS[1]), (2e5, 3e3), (1e6, 1e5)):
        tr = simulate(table1, kp, kd, missions.leg_step(table1, 0.1), t_end=1.0)
        A = tr.metrics["step_size"]
        assert settling_time(tr.L, tr.t[1], A) == tr.metrics["settling_time_raw"]
        assert settling_time(tr.L[:, :1], tr.t[1], A) <= tr.metrics["settling_time_raw"]  # one leg settles no later than all six


def test_one_action_validator_for_single_and_batched_actions():
    from stewart_env.gains import action_to_gains, check_action

    a, clipped = check_action(np.full(12, 0.5, np.float32))
    assert a.dtype == np.float64 and clipped is False
    batch = np.zeros((3, 12))
    batch[1, 4] = 1.5
    a, rows = check_action(batch, (3, 12), name="actions")
    assert rows.tolist() == [False, True, False] and a[1, 4] == 1.0
    batch[2, 7] = np.nan
    with pytest.raises(ValueError, match=r"actions must be finite; actions\[2, 7\] = nan"):
        check_action(batch, (3, 12), name="actions")
    with pytest.raises(ValueError, match=r"action must lie in \[-1, 1\]; action\[1, 4\] = 1.5"):
        action_to_gains(np.where(np.isnan(batch), 0.0, batch))
    with pytest.raises(ValueError, match=r"action must have shape \(12,\), got \(11,\)"):
        check_action(np.zeros(11))
    with pytest.raises(ValueError, match="action must be real numbers"):
        check_action(np.array(["a"] * 12))


def test_the_times_are_checked_in_one_place(table1):
    from stewart_env.simulator import plan_steps

    p = plan_steps(1.0, 1e-3, sample_dt=0.01, control_period=0.002, sensor={"delay": 0.003})
    assert (p.n_steps, p.sample_every, p.hold_every, p.delay) == (1000, 10, 2, 3)
    with pytest.raises(ValueError, match=r"control_period \(0.0015 s\) must be a positive multiple of dt \(0.001 s\)"):
        plan_steps(1.0, 1e-3, control_period=0.0015)
    with pytest.raises(ValueError, match="need a sampled controller"):
        plan_steps(1.0, 1e-3, sensor={"length_noise": 1e-6})
    with pytest.raises(ValueError, match=r"time_constant \(0.0005 s\) must be 0 or >= dt"):
        plan_steps(1.0, 1e-3, time_constants=[5e-4])
    # the simulator and the environments refuse the same value with the same check
    with pytest.raises(ValueError, match=r"control_period \(0.0015 s\) must be a positive multiple of dt"):
        simulate(table1, 1e5, 1e4, missions.leg_step(table1, 0.1), t_end=0.1, control_period=0.0015)
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"control_period \(0.0015 s\) must be a positive multiple of dt"):
        gym.make("StewartPD-v1", control_period=0.0015)


def test_ars_reads_a_nested_vector_info():
    """Under a training distribution the vector env is Gymnasium's SyncVectorEnv, whose batched
    info holds a dict of arrays for a dict-valued key; ARS once indexed that dict by env number
    (KeyError: 12, found by the multi-protocol board)."""
    from agents.ars import _env_info

    info = {"cost": np.array([1.0, 2.0]), "_cost": np.array([True, True]),
            "sources": {"actuator": np.array(["a", "b"], dtype=object), "_actuator": np.array([True, True])}, "final_obs": np.zeros((2, 3))}  # fmt: skip
    assert _env_info(info, 1) == {"cost": 2.0, "sources": {"actuator": "b"}}
