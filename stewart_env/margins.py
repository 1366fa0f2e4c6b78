"""Stability margins fast enough to check on every episode: the plant's frequency response, cached.

:mod:`stewart_env.linear` builds the closed loop and hands it to python-control, which costs tens
to hundreds of episodes per gain set. The gains enter the loop only through the PD (eq. 15), so
everything else is computed once per machine, pose, payload and task, by
:func:`plant_response`: the plant of :func:`stewart_env.linear.plant` (the actuator lag, the
zero-order hold and the sensor delay included) and its frequency response ``P(w)`` from the six
commands to the measured leg lengths (rows 0-5) and rates (rows 6-11) on a fixed log grid, by
the plant's modes (``P = z^-m C V (z - lambda)^-1 V^-1 B``).

For a gain set the loop broken at all six actuators is ``L(w) = [diag Kp, diag Kd] P(w)``, and
:func:`margins` reads off it, in numpy:

* **per leg** (its loop broken at its actuator, the other five closed: ``L_i = 1 / S_ii - 1``
  with ``S = (I + L)^-1``) the gain margin (the nearest critical factor above 1, where the
  Nyquist curve crosses the negative real axis), the gain-reduction margin (the nearest below
  1) and the phase margin (the smallest distance from -180 deg at a gain crossover), as
  :func:`stewart_env.linear.loop_margins` defines them;
* the **uniform gain margin**: the factor on all twelve gains together at which the loop goes
  unstable, the smallest ``k > 1`` with ``-1/k`` an eigenvalue of ``L(w)`` (consecutive grid
  points' eigenvalues paired by nearness; factors above :data:`UNIFORM_MAX` read as inf);
* the balanced **disk margin** ``alpha = 1 / max_w mu(S - I/2)`` (six complex scalar
  uncertainties, one per actuator; ``control.disk_margins`` with ``skew=0``), ``mu`` bounded
  from above by ``sigma_max(D M D^-1)`` with ``D`` the Perron scaling of ``|M|``; an upper
  bound on ``mu`` is a lower bound on ``alpha``, so the estimate errs on the safe side;
* whether the closed loop is stable (the eigenvalues of its matrix, the delay line included).

Every crossing is located on the grid and refined by regula falsi (Illinois) on the plant's
exact response at new frequencies, and the disk margin's worst peaks by nested sub-grids, so the
results do not depend on the grid beyond its putting each crossing and peak in its own
interval. ``accurate=True`` (the certificate's setting) also minimises ``sigma_max(D M D^-1)``
over ``D`` at the worst peaks (Nelder-Mead from the Perron scaling: the bound python-control's
``ab13md`` computes). tests/test_margins.py checks every number against
:mod:`stewart_env.linear` and python-control on fine grids.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _cmat as _cm
from . import _margins as _k
from .linear import Plant, delay_line, plant

__all__ = ["PlantResponse", "plant_response", "margins", "DEFAULT_POINTS", "UNIFORM_MAX", "MARGIN_KEYS"]

#: frequencies on the cached grid (log-spaced, 0.1 rad/s to just below the Nyquist frequency):
#: enough that every crossing and peak of the shipped machines' loops has its own interval
#: (tests/test_margins.py compares with 5000-point grids)
DEFAULT_POINTS = 120
#: the largest factor the uniform gain margin reports (40 dB); beyond it the margin reads inf
#: (eigenvalues are computed only where one can lie in the band of factors up to it)
UNIFORM_MAX = 1e2
#: the scalar margins :func:`margins` returns
MARGIN_KEYS = ("gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_db", "disk_margin")
_ITERS = 40  # at most this many regula-falsi steps per crossing (Illinois: superlinear; they stop at 1e-12 in log-frequency)


@dataclass(frozen=True, eq=False)
class PlantResponse:
    """The plant (a :class:`stewart_env.linear.Plant`) and its response ``P (len(omega), 12, 6)``
    on ``omega`` (rad/s), the delay included; :meth:`at` evaluates it anywhere, exactly. Kept
    for new frequencies: the plant's modes (``H`` one row of eigenvalues, ``QtB = V^-1 B``,
    ``CQ = C V``) or its Hessenberg form ``A = Q H Q^T`` (``Q^T B``, ``C Q``)."""

    plant: Plant
    omega: np.ndarray
    P: np.ndarray = field(repr=False)
    H: np.ndarray = field(repr=False)
    QtB: np.ndarray = field(repr=False)
    CQ: np.ndarray = field(repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    def at(self, w: Any) -> np.ndarray:
        """The plant's response ``(len(w), 12, 6)`` at frequencies ``w`` (rad/s)."""
        w = np.atleast_1d(np.asarray(w, float))
        p = self.plant
        z = 1j * w if p.period is None else np.exp(1j * w * p.period)
        M = z[:, None, None] * np.eye(p.A.shape[0]) - p.A
        out = p.C @ np.linalg.solve(M, np.broadcast_to(p.B.astype(complex), (w.size, *p.B.shape)))
        if p.delay:
            out *= (z ** (-p.delay))[:, None, None]
        return out

    def closed_matrix(self, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
        """The closed loop's state matrix, the delay line included (as
        :attr:`stewart_env.linear.ClosedLoop.A_closed`)."""
        Aw, Bw, Cm, _ = self._line
        return Aw - (Bw * kp) @ Cm[:6] - (Bw * kd) @ Cm[6:]

    def stable(self, kp: Any, kd: Any) -> bool:
        """Whether the closed loop with gains ``kp``, ``kd`` is stable (its poles)."""
        ev = np.linalg.eigvals(self.closed_matrix(np.asarray(kp, float), np.asarray(kd, float)))
        return bool(np.all(np.abs(ev) < 1.0)) if self.plant.period else bool(np.all(ev.real < 0.0))

    @property
    def _line(self):
        line = self._cache.get("line")
        if line is None:
            line = self._cache["line"] = delay_line(self.plant)
        return line

    def _at_kernel(self, w: np.ndarray) -> np.ndarray:
        """The response at ``w`` as the compiled refinements evaluate it (modal or Hessenberg)."""
        out = np.empty((w.size, 12, 6), complex)
        L = np.empty((12, 6), complex)
        for i, x in enumerate(np.log(w)):
            _k.loop_at(self.H, self.QtB, self.CQ, float(x), *self._zargs, L)
            out[i] = L
        return out

    @property
    def _zargs(self) -> tuple[float, int]:
        return (float(self.plant.period or 0.0), int(self.plant.delay))


def plant_response(model, q0: Any = None, *, actuator=None, sensor=None, control_period: float | None = None, points: int = DEFAULT_POINTS,
                   omega: Any = None) -> PlantResponse:  # fmt: skip
    """The :class:`PlantResponse` of ``model`` (its payload included) at rest at pose ``q0``
    (default home) under the actuator's lag, the sensor's delay and a zero-order-hold controller
    of period ``control_period`` (None: continuous), on ``omega`` (default ``points`` log-spaced
    frequencies from 0.1 rad/s to just below the Nyquist frequency, or 1e5 rad/s continuous)."""
    from scipy.linalg import hessenberg

    p = plant(model, q0, actuator=actuator, sensor=sensor, control_period=control_period)
    if omega is None:
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 16:
            raise ValueError(f"points must be an integer >= 16 for the margins' grid, got {points!r}")
        top = 0.9999 * np.pi / p.period if p.period else 1e5
        omega = np.logspace(-1, np.log10(top), int(points))
    omega = np.asarray(omega, float)
    if omega.ndim != 1 or omega.size < 16 or not np.all(np.isfinite(omega)) or not np.all(np.diff(omega) > 0) or omega[0] <= 0:
        raise ValueError(f"omega must be >= 16 increasing positive frequencies (rad/s), got {omega!r}")
    # the loop at a new frequency: on the plant's modes where they are well conditioned (O(n) a
    # frequency), else on its Hessenberg form (Laub; O(n^2)); checked against the direct solve
    lam, V = np.linalg.eig(p.A)
    pr = None
    if np.linalg.cond(V) < 1e6:
        pr = PlantResponse(p, omega, np.empty((0, 12, 6), complex), lam[None].astype(complex), np.linalg.solve(V, p.B).astype(complex),
                           (p.C @ V).astype(complex))  # fmt: skip
        w = omega[:: max(1, omega.size // 8)]
        if not np.allclose(pr._at_kernel(w), pr.at(w), rtol=1e-9, atol=1e-12 * np.abs(pr.at(w)).max()):
            pr = None
    if pr is None:
        H, Q = hessenberg(p.A, calc_q=True)
        pr = PlantResponse(p, omega, np.empty((0, 12, 6), complex), H.astype(complex), (Q.T @ p.B).astype(complex), (p.C @ Q).astype(complex))
    object.__setattr__(pr, "P", pr.at(omega))
    return pr


def _loop(P: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """``L = [diag Kp, diag Kd] P``: the loop broken at the six actuators, ``(n, 6, 6)``."""
    return kp[:, None] * P[:, :6, :] + kd[:, None] * P[:, 6:, :]


def _mu_min_d(M: np.ndarray) -> float:
    """``min_D sigma_max(D M D^-1)`` for one 6 x 6 ``M`` (D positive diagonal, ``d_6 = 1``) by
    Nelder-Mead in ``log d`` from the Perron scaling."""
    from scipy.optimize import minimize

    A = np.abs(M) + 1e-300
    d0 = np.empty(6)
    _cm.perron(A, 60, d0)
    d0 = np.log(d0)
    d0 = d0[:5] - d0[5]

    def f(ld):
        d = np.exp(np.r_[ld, 0.0])
        return float(np.linalg.svd(d[:, None] * M / d[None, :], compute_uv=False)[0])

    r = minimize(f, d0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-10, "maxiter": 3000})
    return min(float(r.fun), f(d0))


def _mu_perron(M: np.ndarray) -> float:
    """``sigma_max(D M D^-1)`` with the Perron scaling, the singular value by LAPACK."""
    d = np.empty(6)
    _cm.perron(np.abs(M) + 1e-300, 60, d)
    return float(np.linalg.svd(d[:, None] * M / d[None, :], compute_uv=False)[0])


#: the certificate's dense window around each refined peak of the disk margin's bound: +-DENSE_SPAN
#: in log-frequency (+-22 %, about three steps of the default grid), DENSE_POINTS points
DENSE_SPAN, DENSE_POINTS = 0.2, 41


def _dense_peaks(pr: PlantResponse, kp: np.ndarray, kd: np.ndarray, x: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The refined peaks ``x`` (log-frequencies) with their bounds, and every local maximum of the
    Perron-scaled bound on a dense window around each (two peaks less than a grid step apart,
    which the sweep reads as one, are told apart: a lightly damped pair measured 3 % apart in the
    disk margin on Table I's mid-range gains)."""
    if x.size == 0:
        return x, bound
    top = np.log(0.9999 * np.pi / pr.plant.period) if pr.plant.period else np.log(pr.omega[-1])
    xs = np.unique(np.clip((x[:, None] + np.linspace(-DENSE_SPAN, DENSE_SPAN, DENSE_POINTS)[None, :]).ravel(), np.log(pr.omega[0]), top))
    L = _loop(pr.at(np.exp(xs)), kp, kd)
    I6 = np.eye(6)
    mu = np.array([_mu_perron(np.linalg.inv(I6 + Lk) - 0.5 * I6) for Lk in L])
    peak = np.r_[mu[0] >= mu[1], (mu[1:-1] >= mu[:-2]) & (mu[1:-1] >= mu[2:]), mu[-1] >= mu[-2]] if mu.size > 2 else np.ones(mu.size, bool)
    return np.r_[x, xs[peak]], np.r_[bound, mu[peak]]


def margins(pr: PlantResponse, kp: Any, kd: Any, *, disk: bool = True, uniform: bool = True, accurate: bool = False) -> dict[str, Any]:
    """The stability margins of gains ``kp``, ``kd`` (6 each, or scalars; N/m, N s/m) on ``pr``:

    ``stable``; per leg (lists of 6) ``gain_margin_db``, ``gain_reduction_margin`` (a factor, 0
    when none), ``phase_margin_deg``; ``gain_margin_min_db``, ``phase_margin_min_deg``,
    ``uniform_gain_margin_db`` (None when ``uniform`` is False), ``disk_margin`` and
    ``disk_frequency`` (rad/s; None and nan when ``disk`` is False). A margin with no crossing is
    inf. An unstable closed loop has no margins: every margin is then 0 (dB, deg and alpha
    alike), so a requirement on it is violated by its whole limit. ``accurate`` optimises the
    disk margin's scaling at its peaks (certificates; about 10x slower). Cached per gain set."""
    kp = np.broadcast_to(np.asarray(kp, float), (6,)).copy()
    kd = np.broadcast_to(np.asarray(kd, float), (6,)).copy()
    if not (np.all(np.isfinite(kp)) and np.all(np.isfinite(kd))):
        raise ValueError(f"the gains must be finite, got kp = {kp.tolist()}, kd = {kd.tolist()}")
    key = (kp.tobytes(), kd.tobytes(), disk, uniform, accurate)
    hit = pr._cache.get(key)
    if hit is not None:
        return dict(hit)
    out: dict[str, Any] = {"stable": pr.stable(kp, kd)}
    if not out["stable"]:
        z6 = [0.0] * 6
        out.update(gain_margin_db=z6, gain_reduction_margin=z6, phase_margin_deg=z6, gain_margin_min_db=0.0, phase_margin_min_deg=0.0,
                   uniform_gain_margin_db=0.0 if uniform else None, disk_margin=0.0 if disk else None, disk_frequency=float("nan"))  # fmt: skip
    else:
        res, peaks = np.empty(21), np.empty((2, 12 if accurate else 3))
        _k.evaluate(pr.P, kp, kd, np.log(pr.omega), pr.H, pr.QtB, pr.CQ, *pr._zargs, UNIFORM_MAX, uniform, disk, peaks.shape[1], res, peaks)
        with np.errstate(divide="ignore"):
            gdb = 20.0 * np.log10(res[0:6])
            out.update(gain_margin_db=gdb.tolist(), gain_reduction_margin=res[6:12].tolist(), phase_margin_deg=res[12:18].tolist(),
                       gain_margin_min_db=float(gdb.min()), phase_margin_min_deg=float(res[12:18].min()),
                       uniform_gain_margin_db=float(20.0 * np.log10(res[18])) if uniform else None)  # fmt: skip
        if disk:
            # at the worst peaks the bound again with LAPACK's singular value; accurate: with the best
            # scaling D, peak by peak in the order of the Perron bound until that bound (which is above
            # the best-D one at every frequency) falls below the worst found
            ok = np.isfinite(peaks[0])
            x, bound = peaks[0][ok], peaks[1][ok]
            if accurate:  # two peaks closer than the grid's spacing read as one there: a dense window around each
                x, bound = _dense_peaks(pr, kp, kd, x, bound)
            x = x[np.argsort(-bound)]
            bound = np.sort(bound)[::-1]
            I6 = np.eye(6)
            best, at = -np.inf, float("nan")
            for xi, bi in zip(x, bound):
                if accurate and bi < best:
                    break
                M = np.linalg.inv(I6 + _loop(pr.at(np.exp([xi])), kp, kd)[0]) - 0.5 * I6
                mu = _mu_min_d(M) if accurate else max(_mu_perron(M), bi)
                if mu > best:
                    best, at = mu, float(np.exp(xi))
            out["disk_margin"], out["disk_frequency"] = float(1.0 / best), at
        else:
            out["disk_margin"], out["disk_frequency"] = None, float("nan")
    if len(pr._cache) > 4096:
        pr._cache.clear()
    pr._cache[key] = out
    return dict(out)
