"""The margin requirements as the tuners take them (the ``constraint`` option of every gain search).

With ``constraint=True`` a tuner searches subject to its task's margin requirements (the
realistic track's defaults, docs/machines.md, or the task's ``requirements=``): each candidate's
constraint values come from :class:`stewart_env.constraint.MarginConstraint` (a function of the
gains alone: the nominal machine at home at each requirement payload), and each library takes
them its own documented way:

* ``cmaes``: pycma's ``cma.ConstrainedFitnessAL`` (an augmented Lagrangian over the signed
  constraint values, ``find_feasible_first=True``; ``update(es)`` after every generation);
* ``optuna-tpe``, ``optuna-gp``: the samplers' ``constraints_func`` (the signed values, stored on
  each trial as the user attribute ``constraint`` before it is told); ``optuna-cmaes``:
  ``CmaEsSampler`` takes no constraints, so it is told the Deb key below;
* ``nevergrad``: ``tell(candidate, loss, constraint_violation=...)`` with the signed values;
* ``scipy-de``: ``differential_evolution(constraints=NonlinearConstraint(g, -inf, 0))``, scipy's
  own feasibility rules (an infeasible trial is not simulated: it costs no episode);
* ``ga``: Deb's feasibility rules (Deb 2000) in a binary tournament and in the survivor ranking;
* ``random``: Deb's rules for the best so far.

Whatever the library, the harness keeps the run's best, its anytime bests, the selection step's
candidates and its choice by Deb's rules (:func:`deb_keys`): a feasible gain set beats an
infeasible one, two feasible ones compare by cost, two infeasible ones by violation. The signed
value of a requirement is ``(limit - value) / limit`` at its worst payload, clipped to [-1, 1]
(<= 0 when it holds); the violation is the sum of their positive parts, the environments'
``info["constraint_violation"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TunerConstraint", "deb_keys", "DEB_OFFSET", "check_constraint_option", "ranked"]

#: added to an infeasible candidate's violation in :func:`deb_keys`: above any finite cost
#: (a failed episode's cost is a few hundred at most)
DEB_OFFSET = 1e9


def deb_keys(costs: Any, violations: Any) -> np.ndarray:
    """Deb's feasibility rules as one number to minimise: the cost where the violation is 0,
    ``DEB_OFFSET + violation`` where it is not."""
    c, v = np.asarray(costs, float), np.asarray(violations, float)
    return np.where(v > 0.0, DEB_OFFSET + v, c)


def ranked(evaluator, actions: Any, costs: Any, infos: list[dict]) -> tuple[list[dict], np.ndarray | None]:
    """``(infos, keys)`` of an evaluated batch: under the evaluator's constraint, each info with its
    ``constraint_violation`` and the batch's Deb keys; without one the infos and None."""
    con = getattr(evaluator, "constraint", None)
    if con is None:
        return infos, None
    v = con.violations(actions)
    return [dict(i, constraint_violation=float(x)) for i, x in zip(infos, v)], deb_keys(costs, v)


def check_constraint_option(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: constraint must be True or False (search subject to the task's margin requirements), got {value!r}")
    return bool(value)


class TunerConstraint:
    """The margin requirements of the task ``env_kwargs`` for actions in ``gain_box``.

    ``values(actions)``: (n, m) signed constraint values (<= 0 feasible), one column per
    requirement of :attr:`keys`; ``violations(actions)``: (n,) their positive parts summed.
    Pickles without its plants (rebuilt on first use), so it travels in checkpoints."""

    def __init__(self, env_kwargs: dict, gain_box):
        self.env_kwargs = dict(env_kwargs or {})
        self.gain_box = gain_box
        self._c = None
        self._build()

    def _build(self):
        if self._c is None:
            from stewart_env.envs.task import TaskConfig

            kw = {k: v for k, v in self.env_kwargs.items() if k != "randomise"}
            c = TaskConfig.build(**kw).margin_constraint()
            if c is None:
                raise ValueError("constraint=True needs margin requirements on the task: the realistic preset's defaults (preset='realistic'), "
                                 f"or requirements= with a margin key; the task {self.env_kwargs!r} has none")  # fmt: skip
            self._c = c
        return self._c

    @property
    def keys(self) -> list[str]:
        return list(self._build().limits)

    def values(self, actions: Any) -> np.ndarray:
        from stewart_env.gains import action_to_gains

        A = np.atleast_2d(np.asarray(actions, float))
        c = self._build()
        out = np.empty((A.shape[0], len(c.limits)))
        for i, a in enumerate(A):
            kp, kd = action_to_gains(np.clip(a, -1.0, 1.0), self.gain_box)
            g = c.evaluate(kp, kd)["constraint_values"]
            out[i] = [g[k] for k in c.limits]
        return out

    def violations(self, actions: Any) -> np.ndarray:
        return np.maximum(self.values(actions), 0.0).sum(axis=1)

    def __getstate__(self) -> dict:
        return {"env_kwargs": self.env_kwargs, "gain_box": self.gain_box}

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._c = None
