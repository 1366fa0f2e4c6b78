"""Fixed entries and the model-based design: gains chosen without any search.

* ``paper``: the seed paper's published GA gains (Section V).
* ``midrange``: the geometric centre of the Table I box (Kp = 1e5 N/m, Kd = 1e4 N s/m).
* ``model``: the PD an engineer writes from the model, no simulation: the honest engineering
  baseline and the realistic boards' normalising reference. By default a **loop-shaping** design
  (:func:`loop_shaping_gains`): each leg is a mass ``m`` (the diagonal of the leg-space mass matrix
  at home, ``M_L = J^-T M J^-1``: the platform, payload and legs as seen by that actuator) behind
  the actuator's force lag ``tau``, the sensor delay ``d`` and the zero-order hold of the sampled
  controller (half a period ``T``), ``P(s) = e^(-s (d + T/2)) / (m s^2 (1 + tau s))``. The PD
  ``Kd (s + z)`` puts its zero a ``zero_ratio`` ``r`` (3) below the crossover ``w_c``, so its phase
  lead there is ``atan r``; the crossover is the largest at which the phase margin
  ``atan r - atan(w_c tau) - w_c (d + T/2)`` is the required one (the task's
  ``phase_margin_min_deg`` requirement, 45 deg without one), and the gains put ``|C P| = 1`` at
  ``w_c``: ``Kd = m w_c sqrt(1 + (w_c tau)^2) / sqrt(1 + 1/r^2)``, ``Kp = Kd w_c / r``. The
  design's approximations (legs decoupled, the hold as a delay) are then checked on the exact
  sampled loop of :mod:`stewart_env.margins`: where the task has margin requirements the crossover
  is lowered (by 5 % steps) until every requirement holds at every pose x payload point of the
  certificate grid (:func:`agents.certificate.default_poses`, the requirements' payloads). With
  ideal actuators only the gain box bounds the crossover. The actuator's force limit plays no part:
  a step larger than the actuator can follow saturates, and the margins are what keep it stable.
  ``design="damping"`` keeps the earlier rule (:func:`model_based_gains`: a damping ratio and the
  largest bandwidth that the box, a no-saturation limit on the step's command and a 30 deg phase
  budget allow).

Each is scored once (one episode), so ``episodes_used`` is 1.
"""

from __future__ import annotations

import warnings

import numpy as np

from stewart_env.gains import PAPER_GAINS, TABLE1_BOX, GainBox, log_map, log_unmap, gains_to_action

from .base import RunState, Tuner

__all__ = ["PaperGains", "MidrangeGains", "ModelBasedTuner", "model_based_gains", "loop_shaping_gains", "shaped_crossover", "paper_gains"]


def crossover_factor(zeta: float) -> float:
    """``w_c / omega`` of the PD loop ``(2 zeta omega s + omega^2) / s^2``: where its gain is 1."""
    return float(np.sqrt(2 * zeta**2 + np.sqrt(4 * zeta**4 + 1)))


def phase_limited_crossover(tau: float, delay: float, period: float | None, budget_rad: float) -> float:
    """The largest crossover ``w_c`` (rad/s) at which the lag ``atan(w_c tau)`` plus the delay
    ``w_c (delay + period / 2)`` take at most ``budget_rad``; inf when there is no lag or delay."""
    d = delay + (0.5 * period if period else 0.0)
    if tau <= 0 and d <= 0:
        return float("inf")
    f = lambda w: np.arctan(w * tau) + w * d - budget_rad  # noqa: E731 - increasing in w
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    lo = 0.0
    for _ in range(200):  # bisection to the double
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return lo


def model_based_gains(
    model, zeta: float = 0.8, omega: float | None = None, box: GainBox | None = None, *, actuator=None, sensor=None,
    control_period: float | None = None, step: float | None = None, phase_budget_deg: float = 30.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``(kp, kd)`` from the leg-space mass at home, a damping ratio and a bandwidth (rad/s),
    inside the gain box (default Table I's). Without ``omega`` the bandwidth is the largest that
    the box (the heaviest leg at the top of the Kp range), the ``actuator``'s force limit for a
    step of ``step`` m, and its lag with the ``sensor`` delay and the ``control_period`` (the
    module docstring's rule) allow."""
    b = TABLE1_BOX if box is None else box
    if not (zeta > 0):
        raise ValueError(f"zeta must be > 0, got {zeta!r}")
    if not (0 < phase_budget_deg < 90):
        raise ValueError(f"phase_budget_deg must be in (0, 90), got {phase_budget_deg!r}")
    m = _leg_masses(model)
    if omega is None:
        omega = float(np.sqrt(b.kp_bounds[1] / m.max()))
        limit = getattr(actuator, "force_limit", None)
        if limit is not None and step:  # Kp A + F_static <= F_max on the most loaded leg
            room = limit - float(np.abs(model.static_forces()).max())
            if room <= 0:
                raise ValueError(f"the actuator's force limit {limit:g} N is below the static leg load: no gains can hold the platform")
            omega = min(omega, float(np.sqrt(room / abs(step) / m.max())))
        tau = float(getattr(actuator, "time_constant", 0.0) or 0.0)
        delay = float(getattr(sensor, "delay", 0.0) or 0.0)
        wc = phase_limited_crossover(tau, delay, control_period, np.radians(phase_budget_deg))
        omega = min(omega, wc / crossover_factor(zeta))
    elif not (omega > 0):
        raise ValueError(f"omega must be > 0 rad/s, got {omega!r}")
    kp = np.clip(m * omega**2, *b.kp_bounds)
    kd = np.clip(2 * zeta * np.sqrt(kp * m), *b.kd_bounds)
    return kp, kd


def _leg_masses(model) -> np.ndarray:
    """The diagonal of the leg-space mass matrix at home, ``J^-T M J^-1`` (kg per leg)."""
    M, _ = model.mass_matrix(model.home)
    Jinv = np.linalg.inv(model.leg_jacobian(model.home))
    return np.diag(Jinv.T @ M @ Jinv)


def shaped_crossover(tau: float, delay: float, period: float | None, phase_margin_deg: float, zero_ratio: float) -> float:
    """The largest crossover ``w_c`` (rad/s) at which the PD with its zero ``zero_ratio`` below it
    keeps ``phase_margin_deg`` against the lag ``tau``, the delay and half the ``period``:
    ``atan r - atan(w_c tau) - w_c (delay + period / 2) = PM`` (inf with neither lag nor delay)."""
    budget = np.arctan(zero_ratio) - np.radians(phase_margin_deg)
    if not budget > 0:
        raise ValueError(f"a zero ratio of {zero_ratio!r} gives {np.degrees(np.arctan(zero_ratio)):.1f} deg of phase lead, "
                         f"not enough for a {phase_margin_deg!r} deg phase margin: raise zero_ratio")  # fmt: skip
    return phase_limited_crossover(tau, delay, period, float(budget))


def _shaped_gains(m: np.ndarray, wc: float, tau: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    kd = m * wc * np.sqrt(1.0 + (wc * tau) ** 2) / np.sqrt(1.0 + 1.0 / r**2)  # |C P| = 1 at wc
    return kd * wc / r, kd


def loop_shaping_gains(
    model, box: GainBox | None = None, *, actuator=None, sensor=None, control_period: float | None = None, phase_margin_deg: float = 45.0,
    zero_ratio: float = 3.0, check=None, step: float = 0.95, max_steps: int = 80,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """``(kp, kd, design)``: the loop-shaping PD of the module docstring for ``model`` under the
    ``actuator`` lag, the ``sensor`` delay and a controller of ``control_period`` (None:
    continuous), inside the gain box (default Table I's). ``check(kp, kd)``, when given, says
    whether a gain set meets the requirements (e.g. a
    :class:`~stewart_env.constraint.MarginConstraint`'s ``feasible``); the crossover is lowered by
    the factor ``step`` until it does, at most ``max_steps`` times or until every gain sits on the
    box's lower bounds; where no crossover meets them the unlowered design is returned with
    ``design["feasible"]`` False and the requirements' ``shortfall``. ``design`` records the
    crossover, the steps taken, why the crossover is what it is and ``feasible`` (None without
    ``check``)."""
    b = TABLE1_BOX if box is None else box
    if not (0 < phase_margin_deg < 90):
        raise ValueError(f"phase_margin_deg must be in (0, 90), got {phase_margin_deg!r}")
    if not (zero_ratio > 0 and np.isfinite(zero_ratio)):
        raise ValueError(f"zero_ratio must be a finite number > 0, got {zero_ratio!r}")
    if not (0 < step < 1):
        raise ValueError(f"step must be in (0, 1), got {step!r}")
    m = _leg_masses(model)
    tau = float(getattr(actuator, "time_constant", 0.0) or 0.0)
    delay = float(getattr(sensor, "delay", 0.0) or 0.0)
    wc = shaped_crossover(tau, delay, control_period, phase_margin_deg, zero_ratio)
    bound = "phase margin"
    # the box: the largest crossover at which every leg's gains stay under the upper bounds
    over = lambda w: max(float(np.max(g / hi)) for g, hi in zip(_shaped_gains(m, w, tau, zero_ratio), (b.kp_bounds[1], b.kd_bounds[1])))  # noqa: E731
    if not np.isfinite(wc) or over(wc) > 1.0:
        lo, hi = 0.0, 1.0
        while over(hi) <= 1.0:
            hi *= 2.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            lo, hi = (mid, hi) if over(mid) <= 1.0 else (lo, mid)
        wc, bound = lo, "gain box"
    design = {"crossover_rad_s": wc, "phase_margin_deg": float(phase_margin_deg), "zero_ratio": float(zero_ratio), "leg_masses_kg": m.tolist(),
              "bound": bound, "lowered": 0, "feasible": None}  # fmt: skip
    first = prev = None
    for k in range(max_steps + 1):
        kp, kd = (np.clip(g, *bnd) for g, bnd in zip(_shaped_gains(m, wc, tau, zero_ratio), (b.kp_bounds, b.kd_bounds)))
        if check is None:
            break
        if prev is not None and np.array_equal(kp, prev[0]) and np.array_equal(kd, prev[1]):
            k = max_steps  # every gain at the box's lower bounds: lowering changes nothing
        else:
            verdict = check(kp, kd)
            feasible = verdict is True or (isinstance(verdict, dict) and bool(verdict.get("feasible")))
            design["feasible"] = feasible
            if feasible:
                break
            if isinstance(verdict, dict):
                design["shortfall"] = verdict.get("constraint_shortfall")
        first = first or (kp, kd, wc)
        if k == max_steps:  # no crossover meets them: the unlowered design, said so
            kp, kd, wc = first
            design.update(lowered=0, bound=bound, feasible=False)
            break
        prev = (kp, kd)
        wc *= step
        design["lowered"] = k + 1
        design["bound"] = "requirements"
    design["crossover_rad_s"] = float(wc)
    return kp, kd, design


def paper_gains(box: GainBox | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The paper's gains (Table I's machine); on a machine with another gain box, the gains at the
    same place in that box (the same action), which the leg-mass rule of the machine files makes
    the same natural frequencies and damping ratios."""
    if box is None or box == TABLE1_BOX:
        return PAPER_GAINS
    kp, kd = PAPER_GAINS
    a_kp, a_kd = log_unmap(kp, *TABLE1_BOX.kp_bounds), log_unmap(kd, *TABLE1_BOX.kd_bounds)
    return log_map(a_kp, *box.kp_bounds), log_map(a_kd, *box.kd_bounds)


class _Fixed(Tuner):
    defaults: dict = {}

    def gains(self, evaluator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def init_state(self, seed: int, budget: int):
        return None

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        kp, kd = self.gains(evaluator)
        A = gains_to_action(kp, kd, evaluator.gain_box).astype(float)[None]
        costs, infos = evaluator.evaluate(A)
        state.record(costs, A, infos, state.wall_time_s)
        state.done = True


class PaperGains(_Fixed):
    name = "paper"

    def gains(self, evaluator):
        return paper_gains(evaluator.gain_box)


class MidrangeGains(_Fixed):
    name = "midrange"

    def gains(self, evaluator):
        kp, kd = evaluator.gain_box.centre
        return np.full(6, kp), np.full(6, kd)


class ModelBasedTuner(_Fixed):
    """The ``model`` entry: the loop-shaping design (the module docstring), or with
    ``design="damping"`` the earlier damping-ratio rule. ``design_record`` holds the last design's
    crossover and how it was bounded."""

    name = "model"
    defaults = dict(design="loop-shaping", phase_margin_deg=None, zero_ratio=3.0, zeta=0.8, omega=None, phase_budget_deg=30.0)

    def gains(self, evaluator):
        from stewart_env.envs.task import TaskConfig

        design = self.config["design"]
        if design not in ("loop-shaping", "damping"):
            raise ValueError(f"model: design must be 'loop-shaping' or 'damping', got {design!r}")
        task = TaskConfig.build(**evaluator.env_kwargs)
        model = task.make_model(task.payload)
        kw = dict(actuator=task.actuator, sensor=task.sensor, control_period=task.control_period)
        if design == "damping":
            step = task.make_mission(model).step_size(model)[0] if task.is_step else None  # the largest leg motion (m)
            return model_based_gains(model, self.config["zeta"], self.config["omega"], task.gain_box, step=step,
                                     phase_budget_deg=self.config["phase_budget_deg"], **kw)  # fmt: skip
        req = task.requirements
        pm = self.config["phase_margin_deg"]
        if pm is None:
            pm = float(req.limits["phase_margin_min_deg"]) if req is not None and "phase_margin_min_deg" in req.limits else 45.0
        check = requirement_check(task) if req is not None else None
        kp, kd, self.design_record = loop_shaping_gains(model, task.gain_box, phase_margin_deg=pm, zero_ratio=self.config["zero_ratio"], check=check, **kw)
        if self.design_record["feasible"] is False:
            warnings.warn(f"model: no loop-shaping crossover meets the requirements of {task.machine_spec.name} "
                          f"(shortfall {self.design_record.get('shortfall')}); the unlowered design is delivered", stacklevel=2)  # fmt: skip
        return kp, kd

    def result(self, state, seed, budget, evaluator):
        res = super().result(state, seed, budget, evaluator)
        if getattr(self, "design_record", None) is not None:
            res.extra["design"] = self.design_record
        return res


def requirement_check(task):
    """``check(kp, kd)`` for :func:`loop_shaping_gains`: the task's margin requirements at every
    pose x payload of the certificate grid, first on plants linearised once at the commanded poses
    (:class:`~stewart_env.constraint.MarginConstraint`), and where those hold, as the certificate
    computes them (:func:`agents.certificate.certify_margins`: at the equilibrium the gains hold,
    refined disk margin). None when the requirements name no margin."""
    from stewart_env.constraint import MARGIN_REQUIREMENTS, MarginConstraint

    from .certificate import certify_margins, default_poses

    req, mach = task.requirements, task.machine_spec
    if not set(req.limits) & set(MARGIN_REQUIREMENTS):
        return None
    poses = [np.asarray(q, float) for q in (req.poses or default_poses(mach))]
    fast = MarginConstraint(mach, req, actuator=task.actuator, sensor=task.sensor, control_period=task.control_period, poses=poses)

    def check(kp, kd):
        r = fast.evaluate(kp, kd)
        if not r["feasible"]:
            return r
        return certify_margins(task, kp, kd, poses=poses)

    return check
