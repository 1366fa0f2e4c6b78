"""Leaderboard profiles: the schema of a profile file, its validation, and the shipped profiles."""

from __future__ import annotations

import importlib.resources
import os
import re
from dataclasses import MISSING, dataclass, field, fields



try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .suite import SUITES


#: the shipped profiles (package data, read through importlib.resources)
PROFILE_DIR = importlib.resources.files("evaluation").joinpath("profiles")
#: a profile's name names folders (results/<name>/, runs/<name>/): a name, never a path
PROFILE_NAME = r"[A-Za-z0-9][A-Za-z0-9._-]*"
def spec_of(name: str):
    """The registry's :class:`~agents.registry.TunerSpec` of the agent ``name``."""
    from agents import registry

    return registry.get(name)


def is_fixed(name: str) -> bool:
    """Whether the agent ``name`` is a fixed gain set (no training, one run on the board)."""
    return spec_of(name).kind == "fixed"


def _fixed_names() -> list[str]:
    from agents import registry

    return registry.names("fixed")


def __getattr__(name: str):  # LEARNERS and FIXED: read from the tuner registry
    from agents import registry

    if name == "LEARNERS":
        return tuple(registry.names("learner"))
    if name == "FIXED":
        return tuple(registry.names("fixed"))
    raise AttributeError(name)


@dataclass
class Profile:
    """A leaderboard configuration (a TOML file; see ``evaluation/profiles/``)."""

    name: str
    budget: int
    seeds: list[int]
    agents: list[str]
    fixed: list[str] = field(default_factory=_fixed_names)
    reference: str = "paper"
    agent_config: dict = field(default_factory=dict)
    train_env: dict = field(default_factory=dict)
    workers: int = 2
    bootstrap_reps: int = 2000
    description: str = ""
    suite: str = "paper"
    machine: str | None = None
    #: the cost-margin view (evaluation.pareto): every run against its certified disk margin and a
    #: front at the profile's budget (NSGA-II, and CMA-ES under disk-margin levels); needs a
    #: disk-margin requirement on the training task
    pareto: bool = False

    def __post_init__(self) -> None:
        from agents.base import check_budget

        if not isinstance(self.name, str) or not re.fullmatch(PROFILE_NAME, self.name):
            raise ValueError(f"profile name must be a name of letters, digits, '.', '_' and '-' starting with a letter or digit "
                             f"(it names the runs' and the board's folders), got {self.name!r}")  # fmt: skip
        try:
            check_budget(self.budget)
        except ValueError as e:
            raise ValueError(f"profile {self.name}: {e}") from None
        if not self.seeds:
            raise ValueError(f"profile {self.name}: give at least one seed")
        from agents import registry

        learners, fixed = registry.names("learner"), registry.names("fixed")
        for a in self.agents:
            if a not in learners:
                raise ValueError(f"profile {self.name}: unknown agent {a!r}; learners are {learners}")
        for f in self.fixed:
            if f not in fixed:
                raise ValueError(f"profile {self.name}: unknown fixed entry {f!r}; fixed entries are {fixed}")
        if self.suite not in SUITES:
            raise ValueError(f"profile {self.name}: suite must be one of {sorted(SUITES)}, got {self.suite!r}")
        if self.reference not in fixed:
            raise ValueError(f"profile {self.name}: reference must be a fixed entry, got {self.reference!r}")
        if self.machine is not None:
            from stewart_env.machine import load_machine

            try:
                load_machine(self.machine)
            except ValueError as e:
                raise ValueError(f"profile {self.name}: machine: {e}") from None
            have = self.train_env.get("machine")
            if have is not None and have != self.machine:
                raise ValueError(f"profile {self.name}: machine {self.machine!r} and train_env machine {have!r} differ")
            # the machine is part of the training task (recorded with every run)
            self.train_env = {**self.train_env, "machine": self.machine}
        self.budget = int(self.budget)
        self.seeds = [int(s) for s in self.seeds]
        if not isinstance(self.pareto, bool):
            raise ValueError(f"profile {self.name}: pareto must be true or false, got {self.pareto!r}")
        if self.pareto:
            from .certification import certification_task

            task = certification_task(self.train_env)
            if task is None or "disk_margin_min" not in task.requirements.limits:
                raise ValueError(f"profile {self.name}: pareto = true needs a training task with a disk-margin requirement (disk_margin_min: "
                                 "the realistic preset's defaults, or requirements=); this one has none")  # fmt: skip

    def budget_of(self, agent: str) -> int:
        """An entry's budget: the profile's, or its own ``budget`` in ``agent_config`` (for a tuner
        whose cost per episode grows with the episodes, such as Gaussian-process BO)."""
        from agents.base import check_budget

        b = (self.agent_config.get(agent) or {}).get("budget", self.budget)
        try:
            check_budget(b)
        except ValueError as e:
            raise ValueError(f"profile {self.name}: agent_config.{agent}.budget: {e}") from None
        return min(b, self.budget)  # never above the profile's (a smaller --budget caps it too)

    def config_of(self, agent: str) -> dict:
        """The tuner options of ``agent`` (its ``agent_config`` without ``budget``)."""
        return {k: v for k, v in (self.agent_config.get(agent) or {}).items() if k != "budget"}

    def jobs(self) -> list[tuple[str, int]]:
        fixed = list(dict.fromkeys(self.fixed + [self.reference]))
        return [(a, s) for a in self.agents for s in self.seeds] + [(f, 0) for f in fixed]


def shipped_profiles() -> list[str]:
    return sorted(p.name[:-5] for p in PROFILE_DIR.iterdir() if p.name.endswith(".toml"))


def load_profile(name_or_path: str) -> Profile:
    """A profile by name (``quick``, ``paper``) or from a TOML path; every error names the file."""
    if os.path.isfile(name_or_path):
        path, text = name_or_path, open(name_or_path, "rb").read()
    else:
        res = PROFILE_DIR.joinpath(f"{name_or_path}.toml")
        if name_or_path.endswith(".toml") or not res.is_file():
            raise ValueError(f"no profile {name_or_path!r}: give a TOML file or one of {shipped_profiles()}")
        path, text = f"{name_or_path} (shipped profile)", res.read_bytes()
    try:
        data = tomllib.loads(text.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"profile {path}: not valid TOML: {e}") from None
    data.setdefault("name", os.path.splitext(os.path.basename(name_or_path))[0])
    m = data.get("machine")
    if isinstance(m, str) and os.path.isfile(name_or_path):  # a machine file next to the profile
        beside = os.path.join(os.path.dirname(os.path.abspath(name_or_path)), m)
        if not os.path.isabs(m) and os.path.isfile(beside):
            data["machine"] = beside
        elif os.path.isfile(m):
            data["machine"] = os.path.abspath(m)
    names = [f.name for f in fields(Profile)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"profile {path}: unknown key(s) {unknown}; valid keys: {names}")
    missing = [f.name for f in fields(Profile) if f.default is MISSING and f.default_factory is MISSING and f.name not in data]
    if missing:
        raise ValueError(f"profile {path}: missing key(s) {missing}")
    return Profile(**data)
