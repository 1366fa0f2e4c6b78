"""What a tuner delivers, as one type: fixed gains or a gain-schedule :class:`Policy`.

A :class:`Policy` maps a StewartGainSchedule-v1 observation to its 12 actions (``act``; ``predict``
has stable-baselines3's signature) and is saved as plain data (``to_dict`` / :func:`load_artifact`):
a ``kind`` plus its parameters. The kinds are registered by the classes that own them
(:func:`register_policy`): ``phase_schedule`` (:class:`agents.schedule.PhaseSchedule`),
``linear`` (:class:`agents.ars.LinearPolicy`), ``residual_schedule``
(:class:`agents.residual.ResidualSchedule`) and ``sb3`` (:class:`SB3Policy`, a saved SB3 model).

A result's *artifact* is that plain data: ``{"kind": "gains", "kp", "kd", "action"}`` or a
policy's ``to_dict()``. :func:`artifact_of` reads it from a result (``result["artifact"]``, or
from the fields of a result written before artifacts existed), :func:`anytime_artifacts` gives
what the run would have delivered at each anytime budget, and :func:`load_artifact` turns an
artifact into :class:`Gains` or a :class:`Policy`. The harness scores these; it never reads a
tuner's private fields.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

__all__ = ["Policy", "Gains", "SB3Policy", "register_policy", "policy_kinds", "artifact_of", "anytime_artifacts", "load_artifact"]

#: kind -> "module:Class" of the policies this package defines (imported on first use)
_BUILTIN = {
    "phase_schedule": "agents.schedule:PhaseSchedule",
    "linear": "agents.ars:LinearPolicy",
    "residual_schedule": "agents.residual:ResidualSchedule",
    "sb3": "agents.policy:SB3Policy",
}
_KINDS: dict[str, type] = {}


def register_policy(cls: type) -> type:
    """Class decorator: ``cls.kind`` names ``cls`` in saved artifacts."""
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"{cls.__name__} needs a class attribute kind (a non-empty string)")
    if kind in _KINDS and _KINDS[kind] is not cls:
        raise ValueError(f"policy kind {kind!r} is already registered to {_KINDS[kind].__name__}")
    _KINDS[kind] = cls
    return cls


def policy_kinds() -> list[str]:
    return sorted(set(_BUILTIN) | set(_KINDS))


def _policy_class(kind: str) -> type:
    if kind not in _KINDS and kind in _BUILTIN:
        mod, _, name = _BUILTIN[kind].partition(":")
        getattr(importlib.import_module(mod), name)  # registers it
    if kind not in _KINDS:
        raise ValueError(f"unknown policy kind {kind!r}; known kinds: {policy_kinds()}")
    return _KINDS[kind]


class Policy:
    """A gain-schedule policy for StewartGainSchedule-v1. Subclasses set ``kind``, implement
    ``act`` and ``params`` (the keyword arguments that rebuild them) and are registered with
    :func:`register_policy`."""

    kind: ClassVar[str] = ""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The 12 actions in [-1, 1] (float32) for one observation (or a batch)."""
        raise NotImplementedError

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """stable-baselines3's signature: ``(action, state)``."""
        return self.act(obs), None

    def params(self) -> dict:
        """The keyword arguments of the constructor, as plain data."""
        raise NotImplementedError

    def to_dict(self) -> dict:
        return {"kind": self.kind, **self.params()}

    @staticmethod
    def from_dict(d: dict, base_dir: str | None = None) -> "Policy":
        """The policy that ``to_dict`` saved (``base_dir``: where an ``sb3`` policy's file lies)."""
        if not isinstance(d, dict) or "kind" not in d:
            raise ValueError(f"a saved policy is a dict with a 'kind', got {d!r:.80}")
        cls = _policy_class(d["kind"])
        kw = {k: v for k, v in d.items() if k != "kind"}
        if getattr(cls, "needs_base_dir", False):
            kw["base_dir"] = base_dir
        return cls(**kw)


@register_policy
class SB3Policy(Policy):
    """A stable-baselines3 model saved as ``file`` (a zip beside the result) of class ``algo``,
    optionally with the weights ``state`` of an earlier point of training (base64 of
    ``torch.save(policy.state_dict())``, the anytime snapshots)."""

    kind = "sb3"
    needs_base_dir = True

    def __init__(self, algo: str = "PPO", file: str = "policy.zip", state: str | None = None, base_dir: str | None = None, model: Any = None):
        self.algo, self.file, self.state = str(algo), str(file), state
        if model is None:
            import stable_baselines3

            path = self.file if base_dir is None else os.path.join(base_dir, self.file)
            if not os.path.exists(path):
                raise FileNotFoundError(f"the {self.algo} policy file {path} does not exist")
            model = getattr(stable_baselines3, self.algo).load(path, device="cpu")
            if state is not None:
                import base64
                import io

                import torch

                model.policy.load_state_dict(torch.load(io.BytesIO(base64.b64decode(state)), weights_only=True))
        self.model = model

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]

    def params(self) -> dict:
        return {"algo": self.algo, "file": self.file} | ({"state": self.state} if self.state is not None else {})


@dataclass(frozen=True)
class Gains:
    """Fixed gains: the 12 actions that StewartPD-v1 takes for them (``action``), and ``kp``, ``kd``."""

    action: np.ndarray
    kp: tuple[float, ...]
    kd: tuple[float, ...]


# ---------------------------------------------------------------------------- artifacts of results
def _legacy_policy(extra: dict, result: dict, base_dir: str | None) -> dict | None:
    """The policy of a result written before artifacts (its tuner's fields in ``extra``)."""
    if extra.get("schedule") is not None:
        return {"kind": "phase_schedule", "actions": extra["schedule"]}
    if extra.get("linear_policy") is not None:
        return {"kind": "linear", **extra["linear_policy"]}
    if extra.get("residual_schedule") is not None:
        return {"kind": "residual_schedule", **extra["residual_schedule"]}
    if str(result.get("env_id", "")).startswith("StewartGainSchedule") and (base_dir is None or os.path.exists(os.path.join(base_dir, "policy.zip"))):
        return {"kind": "sb3", "algo": extra.get("sb3_algo", "PPO"), "file": "policy.zip"}
    return None


def _gains_artifact(result: dict, action: Any = None) -> dict:
    from stewart_env.envs.task import gain_box_for
    from stewart_env.gains import gains_to_action

    if action is None or len(action) != 12:
        action = gains_to_action(result["kp"], result["kd"], gain_box_for(result.get("env_kwargs") or {}))
    return {"kind": "gains", "kp": list(result["kp"]), "kd": list(result["kd"]), "action": np.asarray(action, np.float32).tolist()}


def artifact_of(result: dict, base_dir: str | None = None) -> dict:
    """What ``result`` delivers, as plain data: its ``artifact``, or for a result written before
    artifacts the policy or gains its fields describe (``base_dir``: the run's directory, where a
    saved SB3 model would lie)."""
    if result.get("artifact") is not None:
        return result["artifact"]
    extra = result.get("extra") or {}
    pol = _legacy_policy(extra, result, base_dir)
    return pol if pol is not None else _gains_artifact(result, extra.get("best_action"))


def anytime_artifacts(result: dict, base_dir: str | None = None) -> dict[str, dict]:
    """``{budget: artifact}``: what the run would have delivered at each anytime budget below its
    own (the best gains or schedule found by then, or the policy as it was then)."""
    extra = result.get("extra") or {}
    final = artifact_of(result, base_dir)
    out: dict[str, dict] = {}
    for mark, snap in (extra.get("anytime") or {}).items():
        if int(mark) >= int(result["budget"]):
            continue  # the final scores are the anytime scores at the run's own budget
        if "artifact" in snap:
            art = snap["artifact"]
        elif "policy_state" in snap:
            art = {**final, "state": snap["policy_state"]}
        elif "linear_policy" in snap:
            art = {"kind": "linear", **snap["linear_policy"]}
        elif "residual_schedule" in snap:
            art = {"kind": "residual_schedule", **snap["residual_schedule"]}
        elif "action" in snap:
            a = np.asarray(snap["action"], float)
            if final["kind"] == "phase_schedule":
                art = {"kind": "phase_schedule", "actions": a.reshape(-1, 12).tolist()}
            else:
                art = {"kind": "gains", "kp": final.get("kp"), "kd": final.get("kd"), "action": a.tolist()}
        else:
            continue
        out[str(mark)] = art
    return out


def load_artifact(artifact: dict, base_dir: str | None = None) -> Gains | Policy:
    """:class:`Gains` or the :class:`Policy` that an artifact describes."""
    if artifact.get("kind") == "gains":
        return Gains(np.asarray(artifact["action"], dtype=np.float32), tuple(artifact.get("kp") or ()), tuple(artifact.get("kd") or ()))
    return Policy.from_dict(artifact, base_dir)
