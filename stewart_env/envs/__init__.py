"""Gymnasium environments of stewart-gym (registered when ``stewart_env`` is imported)."""

from .gain_schedule import StewartGainScheduleEnv
from .stewart_pd import StewartPDEnv
from .task import TaskConfig
from .vector import StewartPDVectorEnv

__all__ = ["StewartPDEnv", "StewartGainScheduleEnv", "StewartPDVectorEnv", "TaskConfig", "register_envs"]


def register_envs() -> None:
    """Register StewartPD-v0 and StewartGainSchedule-v0 with Gymnasium (idempotent)."""
    import gymnasium

    if "StewartPD-v0" not in gymnasium.registry:
        gymnasium.register(
            id="StewartPD-v0",
            entry_point="stewart_env.envs.stewart_pd:StewartPDEnv",
            vector_entry_point="stewart_env.envs.vector:StewartPDVectorEnv",
        )
    if "StewartGainSchedule-v0" not in gymnasium.registry:
        gymnasium.register(id="StewartGainSchedule-v0", entry_point="stewart_env.envs.gain_schedule:StewartGainScheduleEnv")
