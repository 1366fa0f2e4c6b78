"""A workspace certificate of tuned gains: margins and requirement checks over poses x payloads.

At every pose and payload of the grid (a machine's ``[requirements]`` ``poses`` and ``payloads``,
or by default the workspace grid of :func:`default_poses` and 0, half and all of
``max_payload``) the gains are checked on the machine's own task (its actuator, sensor and
controller, as the environment runs them):

* the linear loop (``stewart_env.linear``'s plant, its margins by :mod:`stewart_env.margins`) at
  the rest pose the PD holds there: each leg's gain and phase margin (broken at its actuator, the
  others closed), the gain margin of all six legs scaled together, the multi-loop disk margin,
  the closed-loop poles' stability;
* the nonlinear simulator: every leg stepped by the machine's nominal step from that pose
  (overshoot, the 2 % settling time, steady-state error, peak force against the limit), and
  the circle of eq. 17 around that pose (the platform centre's largest tracking error).

:func:`certify` returns every point's numbers and, per requirement, the worst value, where it
occurs (pose, payload, leg) and PASS or FAIL; where a requirement fails it says by how much.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["default_poses", "default_payloads", "certify", "certify_margins", "leg_step_metrics"]


def default_poses(machine) -> list[list[float]]:
    """Home and eight poses around it inside the stroke: +-x, +-y, +-z by 20 % of the stroke span,
    and a roll and a pitch of the angle that moves the platform joints by as much."""
    m = machine.model
    S = m.stroke[1] - m.stroke[0]
    rp = float(np.linalg.norm(m.platform_joints[:, :2], axis=1).max())
    d, a = 0.2 * S, 0.2 * S / rp
    h = m.home
    offs = [np.zeros(6)] + [s * np.eye(6)[k] * (d if k < 3 else a) for k in (0, 1, 2) for s in (1, -1)] + [a * np.eye(6)[3], a * np.eye(6)[4]]
    poses = []
    for o in offs:
        for shrink in (1.0, 0.5, 0.25):  # pull a pose in until it is inside the stroke
            qq = h + o * shrink
            if bool(m.in_stroke(qq)) and float(np.linalg.cond(m.leg_jacobian(qq))) < 1e3:
                poses.append(qq.tolist())
                break
    return poses


def default_payloads(machine) -> list[float]:
    return [0.0, 0.5 * machine.task.max_payload, machine.task.max_payload]


def leg_step_metrics(traj, A: float, band: float) -> list[dict]:
    """Per leg of a leg-step response: overshoot (fraction of the leg's step), settling time
    (:func:`stewart_env.simulator.settling_time` of the leg: the last exit from +-band*A around
    its final value, as the cost measures it), steady-state error (m) and peak force (N)."""
    from stewart_env.simulator import settling_time

    out = []
    t = traj.t
    for i in range(6):
        L, Lr = traj.L[:, i], traj.L_ref[:, i]
        d = Lr[-1] - L[0]
        y = (L - L[0]) / d if abs(d) > 0 else np.zeros_like(L)
        ts = settling_time(L, t[1] - t[0] if t.size > 1 else 0.0, A, band)  # the simulator's one definition
        out.append({"leg": i + 1, "step": float(d), "overshoot": float(max(0.0, y.max() - 1.0)), "settling_time": ts,
                    "steady_state_error": float(abs(Lr[-1] - L[-1])), "peak_force": float(np.abs(traj.F[:, i]).max())})  # fmt: skip
    return out


def certify_margins(task, kp: Any, kd: Any, *, poses=None, payloads=None) -> dict:
    """The margin requirements of ``task.requirements`` at every pose x payload of the certificate
    grid, each loop linearised at the equilibrium the gains hold there (as :func:`certify` does),
    by :func:`stewart_env.margins.margins` with the refined disk margin: the dict of
    :meth:`stewart_env.constraint.MarginConstraint.evaluate` (``feasible``,
    ``constraint_violation``, ``constraint_shortfall``, ``margins``: the worst of each with its
    pose index and payload). An equilibrium that cannot be held counts as an unstable loop."""
    from stewart_env.constraint import MARGIN_REQUIREMENTS, constraint_result
    from stewart_env.margins import margins, plant_response
    from stewart_env.simulator import hold_equilibrium

    req, mach = task.requirements, task.machine_spec
    kp, kd = np.broadcast_to(np.asarray(kp, float), (6,)), np.broadcast_to(np.asarray(kd, float), (6,))
    limits = {k: v for k, v in req.limits.items() if k in MARGIN_REQUIREMENTS}
    poses = [np.asarray(q, float) for q in (poses or req.poses or default_poses(mach))]
    payloads = [float(p) for p in (payloads or req.payloads or default_payloads(mach))]
    unstable = {"stable": False, **dict.fromkeys(MARGIN_REQUIREMENTS.values(), 0.0)}
    measured, where = [], []
    for ip, q in enumerate(poses):
        for p in payloads:
            model = mach.model.replace(payload=p)
            try:
                q_eq = hold_equilibrium(model, kp, q, gravity_compensation=task.gravity_compensation)
                pr = plant_response(model, q_eq, actuator=task.actuator, sensor=task.sensor, control_period=task.control_period)
                m = margins(pr, kp, kd, uniform="uniform_gain_margin_min_db" in limits, disk="disk_margin_min" in limits, accurate=True)
            except ValueError:
                m = unstable
            measured.append(m)
            where.append((ip, p))
    return constraint_result(limits, measured, where)


def certify(machine, kp: Any, kd: Any, requirements=None, *, env_kwargs: dict | None = None, poses=None, payloads=None, disk: bool = True) -> dict:
    """The certificate of gains ``kp``, ``kd`` on ``machine`` (a Machine) under the task of
    ``env_kwargs`` (the environment's arguments: ``preset``, ``control_period``, ...)."""
    from stewart_env import missions, simulate
    from stewart_env.envs.task import TaskConfig
    from stewart_env.margins import margins as fast_margins
    from stewart_env.margins import plant_response
    from stewart_env.requirements import REQUIREMENT_LIMITS, Requirements
    from stewart_env.simulator import SETTLING_BAND, hold_equilibrium

    req = requirements or machine.requirements or Requirements()
    task = TaskConfig.build(**{**(env_kwargs or {}), "machine": machine})
    kp, kd = np.broadcast_to(np.asarray(kp, float), (6,)), np.broadcast_to(np.asarray(kd, float), (6,))
    poses = [list(p) for p in (poses or req.poses or default_poses(machine))]
    payloads = list(payloads or req.payloads or default_payloads(machine))
    A = float(task.step_amplitude)
    act, sen, T = task.actuator, task.sensor, task.control_period
    dt = task.dt
    limit = act.force_limit
    points = []
    for ip, q in enumerate(poses):
        for p in payloads:
            model = machine.model.replace(payload=float(p))
            pt: dict[str, Any] = {"pose": q, "pose_index": ip, "payload": float(p)}
            try:
                q_eq = hold_equilibrium(model, kp, q, gravity_compensation=task.gravity_compensation)
                pt["stable"] = False  # until the margins say otherwise
                # stewart_env.margins on the plant's cached response: every crossing refined on the exact
                # loop (python-control's stability_margins on a fixed grid agree to 1e-3 at 10x the time,
                # tests/test_margins.py), the disk margin at the loop's peaks with the best scaling there
                pr = plant_response(model, q_eq, actuator=act, sensor=sen, control_period=T)
                fm = fast_margins(pr, kp, kd, uniform=True, disk=False)
                pt["stable"] = bool(fm["stable"])
                pt["legs"] = [{"leg": i + 1, "gain_margin": float(10 ** (g / 20)), "gain_margin_db": float(g), "gain_reduction_margin": float(r),
                               "phase_margin_deg": float(p_)}
                              for i, (g, r, p_) in enumerate(zip(fm["gain_margin_db"], fm["gain_reduction_margin"], fm["phase_margin_deg"]))]  # fmt: skip
                pt["gain_margin_min_db"] = float(fm["gain_margin_min_db"])
                pt["phase_margin_min_deg"] = float(fm["phase_margin_min_deg"])
                pt["worst_leg"] = int(np.argmin(fm["gain_margin_db"])) + 1
                pt["uniform_gain_margin_db"] = float(fm["uniform_gain_margin_db"])  # all six legs' gains scaled together (inf above 40 dB)
                if disk:
                    try:
                        pt["disk_margin"] = fast_margins(pr, kp, kd, uniform=False, accurate=True)["disk_margin"]
                    except Exception as e:  # noqa: BLE001 - a failed solve: said in the report
                        pt["disk_margin"] = None
                        pt["disk_margin_error"] = f"{type(e).__name__}: {e}"
            except ValueError as e:
                pt["stable"], pt["linear_error"] = False, str(e)
            except Exception as e:  # noqa: BLE001 - a failed solve of the linear loop: said in the report, its margins not measured
                pt["linear_error"] = f"{type(e).__name__}: {e}"
            kw = dict(t_end=task.t_end if task.is_step else 1.0 * task.time_scale, dt=dt, control_period=T, actuator=act, sensor=sen,
                      gravity_compensation=task.gravity_compensation)  # fmt: skip
            try:
                mis = missions.leg_step(model, A, start=q)
                tr = simulate(model, kp, kd, mis, **kw, record=True)
                legs = leg_step_metrics(tr, A, SETTLING_BAND)
                pt["failure"] = tr.failure
                pt["step_legs"] = legs
                for k in ("overshoot", "settling_time", "steady_state_error", "peak_force"):
                    pt[k] = max(m[k] for m in legs)
                pt["peak_force_fraction"] = None if limit is None else pt["peak_force"] / limit
            except ValueError as e:
                pt["failure"] = f"step not possible from this pose: {e}"
            try:
                circ = missions.circle(period=task.circle_period, radius=task.circle_radius, center=q)
                tc = simulate(model, kp, kd, circ, **{**kw, "t_end": task.circle_period}, start="hold", record=False)
                pt["tracking_error"] = float(tc.metrics["task_error_max"])
                pt["circle_failure"] = tc.failure
            except ValueError as e:
                pt["tracking_error"], pt["circle_failure"] = float("nan"), str(e)
            points.append(pt)
    measured = {  # requirement -> (the point's value, which leg) of each point
        "overshoot_max": lambda pt: (pt.get("overshoot"), _argmax(pt, "overshoot")),
        "settling_time_max": lambda pt: (pt.get("settling_time"), _argmax(pt, "settling_time")),
        "steady_state_error_max": lambda pt: (pt.get("steady_state_error"), _argmax(pt, "steady_state_error")),
        "tracking_error_max": lambda pt: (pt.get("tracking_error"), None),
        "peak_force_fraction_max": lambda pt: (pt.get("peak_force_fraction"), _argmax(pt, "peak_force")),
        "gain_margin_min_db": lambda pt: (pt.get("gain_margin_min_db"), pt.get("worst_leg")),
        "phase_margin_min_deg": lambda pt: (pt.get("phase_margin_min_deg"), _argmin_pm(pt)),
        "uniform_gain_margin_min_db": lambda pt: (pt.get("uniform_gain_margin_db"), None),
        "disk_margin_min": lambda pt: (pt.get("disk_margin"), None),
    }
    checks = []
    for key, (kind, what, unit) in REQUIREMENT_LIMITS.items():
        vals = [(measured[key](pt), pt) for pt in points]
        vals = [((v, leg), pt) for (v, leg), pt in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
        limit_v = req.limits.get(key)
        if not vals:
            checks.append({"key": key, "what": what, "unit": unit, "limit": limit_v, "worst": None, "pass": None if limit_v is None else False,
                           "note": "not measured (no linear model or no limit)"})  # fmt: skip
            continue
        pick = max if kind == "max" else min
        (v, leg), pt = pick(vals, key=lambda x: x[0][0])
        met = None if limit_v is None else bool((v <= limit_v) if kind == "max" else (v >= limit_v))
        note = None
        failed = [pp for pp in points if pp.get("failure")] if key in ("overshoot_max", "settling_time_max", "steady_state_error_max", "peak_force_fraction_max") else []
        margin_keys = ("gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_min_db", "disk_margin_min")
        if key in margin_keys:
            failed = [pp for pp in points if not pp.get("stable")]
        if failed and limit_v is not None:  # a failed step (or an unstable loop) somewhere fails the requirement, whatever the rest
            f0 = failed[0]
            note = (f"the step failed at {len(failed)} of {len(points)} points (first: pose {f0['pose_index']}, {f0['payload']:g} kg: {f0['failure']})"
                    if key not in margin_keys
                    else f"the linear loop is unstable at {len(failed)} of {len(points)} points (first: pose {f0['pose_index']}, {f0['payload']:g} kg)")
        ok = None if limit_v is None else (met and not failed)
        checks.append({"key": key, "what": what, "unit": unit, "limit": limit_v, "worst": float(v), "leg": leg, "pose": pt["pose"],
                       "pose_index": pt["pose_index"], "payload": pt["payload"], "pass": ok,
                       "by": float(v - limit_v) if met is False else None, "note": note})  # fmt: skip
    worst = min((pt for pt in points if pt.get("legs")), key=lambda pt: pt["gain_margin_min_db"], default=None)
    return {"gains": {"kp": kp.tolist(), "kd": kd.tolist()}, "poses": poses, "payloads": payloads, "points": points, "checks": checks, "requirements": req.to_dict(),
            "passed": all(c["pass"] is not False for c in checks),
            "worst_loop": None if worst is None else {"pose": worst["pose"], "pose_index": worst["pose_index"], "payload": worst["payload"], "leg": worst["worst_leg"]},
            "task": {"actuator": act.to_dict(), "sensor": sen.to_dict(), "control_period": T, "step": A, "sources": dict(task.sources)}}  # fmt: skip


def _argmax(pt: dict, k: str) -> int | None:
    legs = pt.get("step_legs")
    return None if not legs else int(np.argmax([m[k] for m in legs])) + 1


def _argmin_pm(pt: dict) -> int | None:
    legs = pt.get("legs")
    return None if not legs else int(np.argmin([m["phase_margin_deg"] for m in legs])) + 1


class RequirementPenalty:
    """Tuning subject to requirements, by penalty: ``cost + weight * sum of relative violations``.

    For each gain set the nominal step's own metrics (from the episode's info: overshoot,
    settling time, steady-state error, peak force against the limit, or the step's first
    command ``Kp A + F_static`` where it is larger: the applied force saturates at the limit,
    which would leave the search no slope above it) and the margin requirements (each leg's gain
    and phase margin, the uniform gain margin, the disk margin) of the linear loop at every pose x
    payload of the certificate's grid (the requirements' ``poses`` or :func:`default_poses`, and
    their payloads; :class:`stewart_env.constraint.MarginConstraint` with ``poses``, each loop
    linearised at its commanded pose) are compared with the limits; a requirement missed by a
    fraction ``v`` of its limit (``(value - limit) / limit`` for a maximum, ``(limit - value) /
    limit`` for a minimum, the worst payload for a margin) adds ``weight * v`` to the cost
    (``weight`` = 10: a 10 % miss costs as much as the whole response of mid-range gains). An
    unstable linear loop adds ``weight`` per margin requirement. The tracking error is not
    penalised (it needs the circle's simulation), and the step's metrics only at the nominal
    payload (penalising the heaviest payload's peak command as well was measured to do worse on
    Table I: Kp fell to 1.5e4 N/m and the overshoot at 500 kg rose to 45 %)."""

    def __init__(self, machine_spec: str, env_kwargs: dict, requirements, weight: float = 10.0):

        self.machine_spec = machine_spec
        self.env_kwargs = {k: v for k, v in env_kwargs.items() if k != "machine"}
        self.limits = dict(requirements.limits)
        self.requirements = requirements
        self.weight = float(weight)
        self.spec = {"limits": self.limits, "weight": self.weight,
                     "where": "nominal step and its peak command; the margins at every pose x payload of the certificate grid (stewart_env.constraint)"}  # fmt: skip
        self._setup()

    def _setup(self) -> None:
        from stewart_env.envs.task import TaskConfig

        self._task = t = TaskConfig.build(machine=self.machine_spec, **self.env_kwargs)
        m = t.machine_spec.model
        self._step = abs(t.make_mission(m).step_size(m)[1]) if t.is_step else np.zeros(6)
        self._F0 = np.abs(m.static_forces())
        from stewart_env.constraint import MARGIN_REQUIREMENTS, MarginConstraint

        self._constraint = None
        if set(self.limits) & set(MARGIN_REQUIREMENTS):
            try:
                poses = self.requirements.poses or default_poses(t.machine_spec)  # the certificate's grid, so a feasible set certifies
                self._constraint = MarginConstraint(t.machine_spec, self.requirements, actuator=t.actuator, sensor=t.sensor, control_period=t.control_period,
                                                    poses=poses)  # fmt: skip
            except ValueError as e:  # no exact linear loop (a delay that is no whole number of periods): the certificate says so
                self.spec["margins_not_penalised"] = str(e)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._setup()

    def __call__(self, actions: np.ndarray, infos: list[dict]) -> np.ndarray:
        lim, t = self.limits, self._task
        out = np.zeros(len(infos))
        flim = t.actuator.force_limit
        for n, info in enumerate(infos):
            v = 0.0
            if info.get("failure"):
                out[n] = 0.0  # a failed episode's cost is already the failure penalty
                continue
            # the peak force: the applied one saturates at the limit and gives the search no slope
            # above it, so the step's first command is taken where it is larger (Kp A + F_static)
            peak = info.get("peak_force", 0.0)
            if flim is not None and "kp" in info:
                peak = max(peak, float(np.max(np.asarray(info["kp"], float) * self._step + self._F0)))
            for key, measured in (("overshoot_max", info.get("overshoot")), ("settling_time_max", info.get("settling_time")),
                                  ("steady_state_error_max", info.get("steady_state_error")),
                                  ("peak_force_fraction_max", None if flim is None else peak / flim)):  # fmt: skip
                if key in lim and measured is not None and np.isfinite(measured):
                    v += max(0.0, (measured - lim[key]) / lim[key])
            if self._constraint is not None and "kp" in info:  # every margin requirement at home, at each payload
                v += sum(self._constraint.evaluate(info["kp"], info["kd"])["constraint_shortfall"].values())
            out[n] = self.weight * v
        return out
