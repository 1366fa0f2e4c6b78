"""The tuner registry: every entry of the CLI, the profiles and the leaderboard, by name.

Each :class:`TunerSpec` declares its name, its ``kind`` (``"learner"``: it searches within a
budget; ``"fixed"``: gains chosen without search), what it ``returns`` (``"gains"``: 12 gains,
scored as fixed gains on the held-out suite; ``"policy"``: a gain-schedule policy, scored by
running it) and how it is made. The CLI, the harness and the figures read the registry; none of
them tests a tuner by name.

Third-party tuners register through the entry-point group ``stewart_gym.tuners``: the entry point
names a factory, called with the tuner's options as keywords plus ``seed`` (and ``budget`` when
it takes one), that returns an ask/tell object (:mod:`agents.asktell`). Such a tuner is a
learner returning gains; it works by name in ``python -m agents NAME``, in a profile's
``agents = [...]`` and on the leaderboard, with checkpoints and exact resume. A factory may set
the attributes ``stewart_gym_description`` and ``stewart_gym_extra`` (the pip extra it needs).
"""

from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Callable

__all__ = ["TunerSpec", "ENTRY_POINT_GROUP", "register", "get", "names", "make", "specs"]

ENTRY_POINT_GROUP = "stewart_gym.tuners"


@dataclass(frozen=True)
class TunerSpec:
    """A registered tuner.

    ``target`` is ``"module:attribute"`` (imported on first use, so optional extras are needed
    only by the tuners that use them); with ``protocol="tuner"`` it is a
    :class:`~agents.base.Tuner` subclass called with the options, with ``protocol="ask-tell"`` an
    ask/tell factory run by :class:`~agents.asktell.AskTellTuner`. ``env_id`` is the environment
    it trains on, ``extra`` the pip extra it needs, ``weight`` its run time per episode relative
    to CMA-ES (the harness starts the longest jobs first).
    """

    name: str
    target: str | Callable[..., Any]
    kind: str = "learner"
    returns: str = "gains"
    protocol: str = "tuner"
    env_id: str = "StewartPD-v1"
    extra: str | None = None
    weight: float = 1.0
    description: str = ""
    source: str = "stewart-gym"
    #: ``--config FILE`` is an RL Baselines3 Zoo YAML (SB3 tuners) rather than a table of options
    zoo_config: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("learner", "fixed"):
            raise ValueError(f"tuner {self.name!r}: kind must be 'learner' or 'fixed', got {self.kind!r}")
        if self.returns not in ("gains", "policy"):
            raise ValueError(f"tuner {self.name!r}: returns must be 'gains' or 'policy', got {self.returns!r}")
        if self.protocol not in ("tuner", "ask-tell"):
            raise ValueError(f"tuner {self.name!r}: protocol must be 'tuner' or 'ask-tell', got {self.protocol!r}")

    def load(self) -> Callable[..., Any]:
        if callable(self.target):
            return self.target
        mod, _, attr = self.target.partition(":")
        try:
            obj: Any = importlib.import_module(mod)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except ImportError as e:
            hint = f": pip install 'stewart-gym[{self.extra}]'" if self.extra else ""
            raise ImportError(f"tuner {self.name!r} needs {e.name or mod}, which is not installed{hint}") from e
        return obj

    def load_artifact(self, result: dict, run_dir: str | None = None):
        """What a run of this tuner delivered (its ``result.json`` and run directory): the
        :class:`~agents.policy.Gains` or the :class:`~agents.policy.Policy`."""
        from .policy import artifact_of, load_artifact

        return load_artifact(artifact_of(result, run_dir), run_dir)

    def make(self, config: dict | None = None):
        """The tuner with options ``config`` (a :class:`~agents.base.Tuner`)."""
        factory = self.load()
        config = dict(config or {})
        if self.protocol == "ask-tell":
            from .asktell import AskTellTuner

            return AskTellTuner(self.name, factory, env_id=self.env_id, **config)
        return factory(**config)


_BUILTIN: list[TunerSpec] = [
    TunerSpec("ga", "agents.ga:GeneticAlgorithm", description="the paper's binary-coded GA (population 100, 10 % mutation)"),
    TunerSpec("cmaes", "agents.cmaes:cma_ask_tell", protocol="ask-tell", extra="es", description="CMA-ES (pycma)"),
    TunerSpec("cmaes-schedule", "agents.schedule:CMAESSchedule", returns="policy", env_id="StewartGainSchedule-v1", extra="es", weight=1.2,
              description="CMA-ES over a 3-phase time-indexed gain schedule"),  # fmt: skip
    TunerSpec("random", "agents.random_search:RandomSearch", description="uniform random search of the action box"),
    TunerSpec("ppo", "agents.ppo:PPOTuner", extra="rl", weight=1.3, zoo_config=True, description="PPO (stable-baselines3), one decision per episode"),
    TunerSpec("ppo-schedule", "agents.ppo:PPOScheduleTuner", returns="policy", env_id="StewartGainSchedule-v1", extra="rl", weight=10.0,
              zoo_config=True, description="PPO gain-schedule policy on StewartGainSchedule-v1"),  # fmt: skip
    TunerSpec("scipy-de", "agents.external:scipy_de", protocol="ask-tell", description="scipy.optimize.differential_evolution, vectorised"),
    TunerSpec("optuna-tpe", "agents.external:optuna_tpe", protocol="ask-tell", extra="tuners", weight=1.5, description="Optuna TPESampler"),
    TunerSpec("optuna-cmaes", "agents.external:optuna_cmaes", protocol="ask-tell", extra="tuners", weight=1.2, description="Optuna CmaEsSampler"),
    TunerSpec("optuna-gp", "agents.external:optuna_gp", protocol="ask-tell", extra="tuners", weight=8.0, description="Optuna GPSampler (Bayesian optimisation)"),
    TunerSpec("nevergrad", "agents.external:nevergrad_ngopt", protocol="ask-tell", extra="tuners", weight=1.2, description="Nevergrad NGOpt"),
    TunerSpec("ars", "agents.ars:ARS", returns="policy", env_id="StewartGainSchedule-v1", weight=2.0,
              description="ARS V2-t (Mania et al. 2018): a linear gain-schedule policy"),  # fmt: skip
    TunerSpec("ars-residual", "agents.residual:ResidualARS", returns="policy", env_id="StewartGainSchedule-v1", weight=2.0,
              description="CMA-ES fixed gains, then ARS on a linear residual gain schedule around them"),  # fmt: skip
    TunerSpec("sac", "agents.sac:SACScheduleTuner", returns="policy", env_id="StewartGainSchedule-v1", extra="rl", weight=12.0,
              zoo_config=True, description="SAC (stable-baselines3) gain-schedule policy"),  # fmt: skip
    TunerSpec("model", "agents.fixed:ModelBasedTuner", kind="fixed", description="loop-shaping PD from the model (phase margin against lag and delay), lowered until the margin requirements hold"),
    TunerSpec("paper", "agents.fixed:PaperGains", kind="fixed", description="the seed paper's published GA gains"),
    TunerSpec("midrange", "agents.fixed:MidrangeGains", kind="fixed", description="the centre of the gain box"),
]

_REGISTRY: dict[str, TunerSpec] = {s.name: s for s in _BUILTIN}
_LOADED_ENTRY_POINTS = False


def register(spec: TunerSpec, *, replace: bool = False) -> TunerSpec:
    """Add a tuner (by code; distributions use the entry-point group instead)."""
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"a tuner named {spec.name!r} is already registered (from {_REGISTRY[spec.name].source})")
    _REGISTRY[spec.name] = spec
    return spec


def _load_entry_points() -> None:
    global _LOADED_ENTRY_POINTS
    if _LOADED_ENTRY_POINTS:
        return
    _LOADED_ENTRY_POINTS = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        src = f"{dist.name} {dist.version}" if dist is not None else "an installed distribution"
        if ep.name in _REGISTRY:  # a registered name wins; the distribution's tuner is ignored, loudly
            if _REGISTRY[ep.name].source != f"entry point {ep.value} ({src})":
                warnings.warn(
                    f"the {ENTRY_POINT_GROUP} entry point {ep.name!r} = {ep.value} of {src} is ignored: {ep.name!r} is already "
                    f"registered (from {_REGISTRY[ep.name].source}); the distribution must give its tuner another name",
                    RuntimeWarning,
                    stacklevel=3,
                )
            continue
        _REGISTRY[ep.name] = TunerSpec(ep.name, _EntryPointTarget(ep), protocol="ask-tell", source=f"entry point {ep.value} ({src})",
                                       description=f"third-party tuner from {src}")  # fmt: skip


class _EntryPointTarget:
    """A factory behind an entry point, loaded when first called (picklable by name)."""

    def __init__(self, ep: metadata.EntryPoint):
        self.value = ep.value
        self.name = ep.name
        self._f = None

    def _load(self):
        if self._f is None:
            mod, _, attr = self.value.partition(":")
            try:
                obj: Any = importlib.import_module(mod.strip())
                for part in attr.strip().split("."):
                    obj = getattr(obj, part)
            except ImportError as e:
                raise ImportError(f"tuner {self.name!r}: its entry point {self.value} names module {e.name or mod.strip()!r}, which cannot be imported ({e})") from None
            except AttributeError:
                raise ImportError(f"tuner {self.name!r}: its entry point {self.value} names {attr.strip()!r}, which module {mod.strip()!r} does not have") from None
            self._f = obj
        return self._f

    def __call__(self, *a, **kw):
        return self._load()(*a, **kw)

    @property
    def __signature__(self):
        import inspect

        return inspect.signature(self._load())

    def __getstate__(self):
        return {"value": self.value, "name": self.name, "_f": None}


def specs() -> dict[str, TunerSpec]:
    """Every registered tuner, built-ins first, then the entry points of installed distributions."""
    _load_entry_points()
    return dict(_REGISTRY)


def get(name: str) -> TunerSpec:
    s = specs()
    if name not in s:
        raise ValueError(f"unknown agent {name!r}; registered tuners: {', '.join(s)}")
    return s[name]


def names(kind: str | None = None) -> list[str]:
    """Registered names, optionally of one kind (``"learner"`` or ``"fixed"``)."""
    return [n for n, s in specs().items() if kind is None or s.kind == kind]


def make(name: str, config: dict | None = None):
    """The tuner ``name`` with options ``config``."""
    return get(name).make(config)
