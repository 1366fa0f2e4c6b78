"""Baseline tuners for StewartPD-v1 and StewartGainSchedule-v1 under one interface.

Every tuner takes a budget in episodes (closed-loop simulations) and a seed and returns a
:class:`~agents.base.TuneResult` (best gains, their cost, and the history of episodes used,
best cost so far and wall time). ``python -m agents <agent> --budget N --seed S --out DIR`` runs one.
"""

from .asktell import AskTellTuner, CallbackAskTell
from .base import RunState, Tuner, TuneResult
from .run import make_tuner, run_agent
from .registry import ENTRY_POINT_GROUP, TunerSpec, register

__all__ = ["AGENTS", "AskTellTuner", "CallbackAskTell", "ENTRY_POINT_GROUP", "RunState", "Tuner", "TuneResult", "TunerSpec",
           "make_tuner", "register", "run_agent"]  # fmt: skip


def __getattr__(name: str):
    if name == "AGENTS":  # every registered tuner, third-party entry points included
        from . import registry

        return tuple(registry.names())
    raise AttributeError(name)
