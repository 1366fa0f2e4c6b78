"""Gymnasium environments of stewart-gym (registered when ``stewart_env`` is imported).

``-v1`` ids use the default objective (:data:`stewart_env.cost.DEFAULT_OBJECTIVE`, the error
integral over the whole horizon plus the settling time) and start tracking missions at the PD's
hold equilibrium; ``-v0`` ids keep the first release's literal reading of eq. 16 and the
free-fall start. Both take ``objective=`` and ``circle_start=`` to choose otherwise.
"""

from .gain_schedule import StewartGainScheduleEnv
from .schedule_vector import StewartGainScheduleVectorEnv
from .stewart_pd import StewartPDEnv
from .task import TaskConfig
from .vector import StewartPDVectorEnv

__all__ = ["StewartPDEnv", "StewartGainScheduleEnv", "StewartPDVectorEnv", "StewartGainScheduleVectorEnv", "TaskConfig", "register_envs", "ENV_IDS"]

#: the keyword arguments that make a -v0 environment
V0_KWARGS = {"objective": "literal", "circle_start": "rest"}
ENV_IDS = ("StewartPD-v1", "StewartGainSchedule-v1", "StewartPD-v0", "StewartGainSchedule-v0")


def _sync_fallback(cls, env_cls, num_envs: int = 1, **kwargs):
    """The native vector env ``cls``, or, for a training ``distribution`` (whose slots each draw
    their own mission, so that no two slots share a batch), a ``SyncVectorEnv`` of ``env_cls``:
    the same numbers, one simulation per slot. The native classes built directly are right with
    a distribution too (each slot's drawn task is part of its batch group; tested)."""
    if kwargs.get("distribution") is None:
        return cls(num_envs=num_envs, **kwargs)
    from gymnasium.vector import SyncVectorEnv

    auto = kwargs.pop("autoreset_mode", None)
    kwargs.pop("max_episode_steps", None)
    fns = [lambda: env_cls(**kwargs) for _ in range(int(num_envs))]
    return SyncVectorEnv(fns, **({} if auto is None else {"autoreset_mode": auto}))


def make_pd_vector(num_envs: int = 1, **kwargs):
    """The vector entry point of StewartPD: :class:`StewartPDVectorEnv` (a sync fallback with a
    training distribution)."""
    return _sync_fallback(StewartPDVectorEnv, StewartPDEnv, num_envs, **kwargs)


def make_schedule_vector(num_envs: int = 1, **kwargs):
    """The vector entry point of StewartGainSchedule: :class:`StewartGainScheduleVectorEnv` (a
    sync fallback with a training distribution)."""
    return _sync_fallback(StewartGainScheduleVectorEnv, StewartGainScheduleEnv, num_envs, **kwargs)


def register_envs() -> None:
    """Register StewartPD-v1/-v0 and StewartGainSchedule-v1/-v0 with Gymnasium (idempotent)."""
    import gymnasium

    for version, kwargs in (("v1", {}), ("v0", V0_KWARGS)):
        if f"StewartPD-{version}" not in gymnasium.registry:
            gymnasium.register(
                id=f"StewartPD-{version}",
                entry_point="stewart_env.envs.stewart_pd:StewartPDEnv",
                vector_entry_point="stewart_env.envs:make_pd_vector",
                kwargs=dict(kwargs),
            )
        if f"StewartGainSchedule-{version}" not in gymnasium.registry:
            gymnasium.register(
                id=f"StewartGainSchedule-{version}",
                entry_point="stewart_env.envs.gain_schedule:StewartGainScheduleEnv",
                vector_entry_point="stewart_env.envs:make_schedule_vector",
                kwargs=dict(kwargs),
            )
