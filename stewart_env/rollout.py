"""A rollout advanced interval by interval with gains that may change: :class:`Rollout`, and the
gain-schedule observation :func:`observe_legs`."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _kernel as K
from ._fast import ActuatorParams, Legs
from ._kernel import STATUS_NO_HOLD, Noise, ObsSpec, Recording, State
from .cost import RunningCost
from .gains import GainBox
from .missions import Mission
from .model import StewartModel
from .sim_options import SETTLING_BAND, SimOptions, actuators_of, check_gains, options_of
from .sim_setup import actuator_arrays, band_centres, cached_setup, sensor_noise, start_states
from .trajectory import Trajectory, trajectory_of


class Rollout:
    """A rollout advanced interval by interval, with gains that may change between intervals.

    The numbers equal those of :func:`simulate` when the gains stay constant: the same kernel runs
    the same steps, and the state, the held command and the running metrics carry over between
    intervals. Options as for :func:`simulate`; ``start="hold"`` needs ``hold_gains`` (the Kp that
    holds the start). ``running_cost`` (a :class:`~stewart_env.cost.RunningCost`) gives
    :attr:`cost_so_far`; ``observe`` (an :class:`~stewart_env._kernel.ObsSpec`) and ``gain_box``
    give :meth:`observation` and :meth:`step_action`, the gain-schedule env's step.

    >>> r = Rollout(model, missions.leg_step(model, 0.1), t_end=1.0)
    >>> while not r.done:
    ...     r.advance(10, kp, kd)          # 10 steps of dt with these gains
    >>> traj = r.result()
    """

    def __init__(
        self, model: StewartModel, mission: Mission, options: SimOptions | None = None, *, record: bool = False, hold_gains: Any = None,
        setup_cache: dict | None = None, running_cost: RunningCost | None = None, observe: ObsSpec | None = None,
        gain_box: GainBox | None = None, **kw: Any,
    ):  # fmt: skip
        self.model = model
        self.options = opts = options_of(options, kw)
        s, Fff = cached_setup(model, mission, opts, setup_cache)
        self._s = s
        self._Fff = Fff
        self.record = bool(record)
        self._running_cost = running_cost
        self._obs_spec = observe
        self._box_terms = gain_box._log_terms() if gain_box is not None else None
        n = s.n_steps
        n_rec = n // s.sample_every + 1 if record else 1
        self._rec = Recording(*(np.zeros((n_rec, w)) for w in (12, 6, 6, 6, 6, 6, 6, 6)))
        self._last_kp: np.ndarray | None = None
        self._kp: np.ndarray | None = None
        self._kd: np.ndarray | None = None
        acts = actuators_of(opts.actuator, None)
        if len(acts) != 1:
            raise ValueError("Rollout takes one actuator")
        flim, tau, lag = actuator_arrays(acts)
        self._act = None if acts[0].ideal else ActuatorParams(float(flim[0]), float(tau[0]))
        if s.hold_start:
            if hold_gains is None:
                raise ValueError("start='hold' needs hold_gains=kp (the stiffness that holds the start pose)")
            kp0 = check_gains("hold_gains", hold_gains)[None]
        else:
            kp0 = np.zeros((1, 6))
        x0, ok = start_states(model, kp0, s, np.array([model.payload]), Fff[None], flim, lag)
        x = np.zeros(18)
        x[: x0.shape[1]] = x0[0]
        self._nx = x0.shape[1]
        self._state = State(x, K.new_accumulator(), np.zeros(6), np.empty((n + 1, 6)), np.empty((n + 1, 6)), np.empty(n + 1))
        if not ok[0]:
            K.set_status(self._state.acc, STATUS_NO_HOLD)
        noiseL, noisedL = sensor_noise(s, 1)
        self._noise = Noise(noiseL[0], noisedL[0])
        self._legs = Legs(np.empty(6), np.empty(6), np.empty(6), np.empty(6))
        self.k = 0  # coarse steps done
        self._started = False
        self._machine = model.kernel_params()
        self._plan = s.plan._replace(record=self.record)
        self._rk_view: K.RolloutKernel | None = None  # built when first advanced (a batch row never is)

    def _fresh_copy(self) -> "Rollout":
        """A new rollout equal to this one as built (it must not have started): the same model,
        mission, options, start state and noise, shared (they are only read), and state, legs and
        recording of its own. An env whose next episode has the same set-up takes one instead of
        building the rollout again (a tenth of the time)."""
        new = self._setup_copy()
        st = self._state
        new._state = State(st.x.copy(), st.acc.copy(), st.Fhold.copy(), np.empty_like(st.Lh), np.empty_like(st.dLh), np.empty_like(st.Ch))
        new._legs = Legs(np.empty(6), np.empty(6), np.empty(6), np.empty(6))
        if self.record:  # (a rollout that does not record never writes its one-row recording)
            new._rec = Recording(*(np.zeros(a.shape) for a in self._rec))
        return new

    def _setup_copy(self) -> "Rollout":
        """A new rollout object sharing this one's set-up (only read), its state and legs still
        this one's until the caller gives it its own (:meth:`_fresh_copy`, or a batch row's
        views in :meth:`RolloutBatch.load_copy`). Only a rollout that has not started is copied."""
        if self._started:
            raise RuntimeError("only a rollout that has not started can be copied fresh")
        new = object.__new__(Rollout)
        new.__dict__.update(self.__dict__)
        new._rk_view = None
        return new

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        d["_rk_view"] = None  # the compiled view of the same arrays, rebuilt when next needed
        return d

    @property
    def _rk(self) -> K.RolloutKernel:
        """The compiled view of this rollout's arrays (the kernel's handle)."""
        rk = getattr(self, "_rk_view", None)  # (absent from a rollout pickled by an older version)
        if rk is None:
            rk = self._rk_view = self._kernel()
        return rk

    def _kernel(self) -> K.RolloutKernel:
        c0, span = self._box_terms if self._box_terms is not None else (np.zeros(12), np.zeros(12))
        spec = self._obs_spec if self._obs_spec is not None else ObsSpec(1.0, 1.0, 1.0, 1.0)
        return K.RolloutKernel(
            self._state, self._legs, self._Fff, self._s.ref, self._machine, self._plan, self._act, self._noise, self._rec,
            np.ascontiguousarray(c0, float), np.ascontiguousarray(span, float), ObsSpec(*(float(v) for v in spec)),
        )  # fmt: skip

    # ------------------------------------------------------------------ where it stands
    @property
    def n_steps(self) -> int:
        return self._plan.n_steps

    @property
    def dt(self) -> float:
        return self._plan.dt

    @property
    def t(self) -> float:
        return self.k * self._plan.dt

    @property
    def started(self) -> bool:
        """Whether a first interval has run."""
        return self._started

    @property
    def status(self) -> int:
        """``STATUS_OK`` (0) while running well, else why it ended: ``STATUS_SINGULAR``,
        ``STATUS_STROKE``, ``STATUS_DIVERGED`` or ``STATUS_NO_HOLD``."""
        return K.acc_status(self._state.acc)

    @property
    def failed(self) -> bool:
        return bool(K.acc_failed(self._state.acc))

    @property
    def done(self) -> bool:
        return (self._started and self.k >= self._plan.n_steps) or bool(K.acc_failed(self._state.acc))

    @property
    def iae(self) -> float:
        """Normalised IAE accumulated so far (sum over legs of int |e_i| / A dt)."""
        return K.acc_iae(self._state.acc)

    @property
    def cost_so_far(self) -> float:
        """The episode cost accumulated so far (the ``running_cost`` given at construction)."""
        if self._running_cost is None:
            raise ValueError("cost_so_far needs running_cost= (a stewart_env.cost.RunningCost) at construction")
        return self._running_cost(K.acc_iae(self._state.acc))

    @property
    def step_size(self) -> float:
        return self._s.A

    @property
    def legs(self) -> Legs:
        """The legs at the last evaluated state: lengths ``L``, rates ``dL``, applied forces ``F``
        and commanded forces ``U`` (views, updated in place by :meth:`advance`)."""
        return self._legs

    @property
    def q(self) -> np.ndarray:
        """The platform pose now (a copy)."""
        return self._state.x[:6].copy()

    @property
    def leg_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """``(L_ref, dL_ref)`` at the current time."""
        j = 0 if self._s.const else 2 * self.k
        return self._s.Lr[j], self._s.dLr[j]

    # ------------------------------------------------------------------ running it
    def set_gains(self, kp: Any, kd: Any) -> None:
        """The gains of the following intervals (6 each, or scalars)."""
        self._kp, self._kd = check_gains("kp", kp), check_gains("kd", kd)

    def advance(self, k: int, kp: Any = None, kd: Any = None) -> None:
        """Run ``k`` steps of ``dt`` (fewer at the horizon), with gains ``kp``, ``kd`` when given
        (they then stay set), else those of :meth:`set_gains`."""
        if self.done:
            raise RuntimeError("the rollout is finished (horizon reached or failed)")
        if kp is not None or kd is not None:
            if kp is None or kd is None:
                raise ValueError("give both kp and kd, or neither (then the gains of set_gains)")
            self.set_gains(kp, kd)
        if self._kp is None:
            raise ValueError("no gains: pass kp and kd, or call set_gains first")
        steps = int(k)
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {k}")
        self._run_interval(self._kp, self._kd, steps)

    def _run_interval(self, kp6: np.ndarray, kd6: np.ndarray, steps: int) -> None:
        k_stop = min(self.k + steps, self.n_steps)
        self.k = K.advance_rollout(self._rk, self.k, k_stop, self._started, kp6, kd6)
        self._started = True
        self._last_kp = kp6

    def step_action(self, action: np.ndarray, k: int, out: np.ndarray | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """The gain-schedule step in one compiled call: map ``action`` (12 values, float32 or
        float64, the kernel's arithmetic in float64; clipped to [-1, 1]) into the gains of ``gain_box``, run ``k`` steps (the rollout
        not done, ``k >= 1``, not recording) and, given ``out``, write :meth:`observation` into
        ``out[:13]``. Returns ``(flags, kp, kd)``: flags 0; 1 when the action was clipped; 2 when a
        component is not finite (then nothing was done)."""
        if self._box_terms is None or self.record or (out is not None and self._obs_spec is None):
            raise ValueError("step_action needs gain_box= (and observe= to observe) at construction and a rollout that does not record")
        if self.done:
            raise RuntimeError("the rollout is finished (horizon reached or failed)")
        kp, kd = np.empty(6), np.empty(6)
        k_stop = min(self.k + int(k), self._plan.n_steps)
        if action.dtype != np.float64:  # widened exactly, as the mapping did: one compiled variant
            action = action.astype(np.float64)
        k_new, flags = K.step_rollout(self._rk, action, kp, kd, self.k, k_stop, self._started, _NO_OBS if out is None else out)
        if flags != 2:
            self.k = k_new
            self._started = True
            self._last_kp = kp
        return flags, kp, kd

    def observation(self, out: np.ndarray | None = None) -> np.ndarray:
        """The leg errors, rate errors and elapsed time (13 values, :func:`observe_legs` with the
        ``observe`` scales) at the current state, written into ``out[:13]`` (default a new array)."""
        if self._obs_spec is None:
            raise ValueError("observation needs observe= (an ObsSpec) at construction")
        if out is None:
            out = np.empty(13)
        if not self._started:
            raise RuntimeError("no state observed yet: run a first interval (the start's observation is observe_legs of the start)")
        K._observe(self._legs.L, self._legs.dL, self.k, self._s.ref, self.dt, self._obs_spec, out)
        return out

    def result(self) -> Trajectory:
        """The :class:`Trajectory` of the rollout so far (metrics final once ``done``)."""
        metrics = np.zeros((1, K.N_METRICS))
        if self.status == STATUS_NO_HOLD:
            K.mark_no_hold(metrics, 0)
            return trajectory_of([r[None] for r in self._rec], metrics, 0, self._s, False)
        centre = np.full((1, 6), np.nan)
        if self._s.equilibrium_band and self._last_kp is not None:  # the gains that hold the end
            centre = band_centres(self.model, self._last_kp[None], self._s, np.array([self.model.payload]), self._Fff[None])
        st = self._state
        K._finalize(st.acc, st.Lh, st.Ch, self.k, self.dt, self._s.A, SETTLING_BAND, centre[0], metrics[0])
        rec = [r[None] for r in self._rec]
        return trajectory_of(rec, metrics, 0, self._s, self.record)


def observe_legs(L_ref: np.ndarray, dL_ref: np.ndarray, L: np.ndarray, dL: np.ndarray, tfrac: float, spec: ObsSpec, out: np.ndarray) -> np.ndarray:
    """The gain-schedule observation's first 13 entries (into ``out[:13]``) for legs ``L``, ``dL``
    against the reference ``L_ref``, ``dL_ref``, a fraction ``tfrac`` of the horizon in: the
    compiled definition that :meth:`Rollout.observation` and :meth:`RolloutBatch.observation` use,
    for the state before a rollout starts."""
    K.observe_legs(np.asarray(L_ref, float), np.asarray(dL_ref, float), np.asarray(L, float), np.asarray(dL, float), float(tfrac), spec, out)
    return out


_NO_OBS = np.zeros(0, np.float32)
