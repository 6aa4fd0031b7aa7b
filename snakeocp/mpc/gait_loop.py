"""The receding-horizon loop of the economic MPC over the gait parameters.

Every ``interval`` seconds the controller

1. measures the plant's mean forward velocity and mean power over the last gait
   period (the plant's own watts: ``sum_i u_i phi_dot_i``);
2. estimates the plant's gradients of both with respect to ``theta`` at the gait
   in force (``"first-order"`` modifiers). By default (``plant_gradients =
   "measured"``) from the plant's measured history only
   (:class:`~snakeocp.mpc.gait_gradients.GaitHistory`): an update takes place only
   when the last period's measurement is settled (the gait in force held a period
   before it, two from rest), the start gait is probed along each entry of
   ``theta`` until the history determines the fit, and a small bounded
   excitation keeps it informative. ``"oracle"`` instead runs the plant's model
   from the plant's present state for central differences
   (:func:`plant_gait_gradient`), a perfect copy of the plant that a robot does
   not have, kept for comparison;
3. maps the plant's state to the prediction's coordinates
   (:func:`snakeocp.mpc.estimate.state_map`), solves the modified NLP of
   :mod:`snakeocp.mpc.gait_prediction` with IPOPT from the gait in force, and
   hands the new gait to the plant's joint PD (41), the reference's phase
   continued (no jump in phase when ``omega`` changes).

A failed solve keeps the gait in force (counted in ``failures``).
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..gaits import Gait
from ..models.base import Model
from ..models.layout import REVOLUTE
from ..status import RAISE_ON_FAILURE, Status, check_result
from ..trajectory import Trajectory
from .estimate import state_map
from .gait_gradients import GaitHistory
from .gait_prediction import (GaitMpcSettings, gait_nlp, gait_parameter_layout, gait_prediction,
                              set_prediction_start)
from .loop import MpcError
from .power import power_map
from .result import MpcResult, run_status

#: periods a changed gait is held before the period that measures it: the plant's
#: period means settle within about one (after +1 deg of beta: 38 % of the steady
#: change in speed over the first period, 98.5 % over the second)
SETTLE = 0.9

__all__ = ["run_gait_mpc", "plant_gait_response", "plant_gait_gradient", "gait_of"]


def gait_of(theta) -> Gait:
    """The lateral-undulation :class:`~snakeocp.gaits.Gait` of ``theta = [alpha,
    omega, beta, phi_0]`` (revolute-equivalent).

    Args:
        theta: the four gait parameters [rad, rad/s, rad, rad].
    """
    return Gait("lateral", float(theta[0]), float(theta[1]), float(theta[2]), float(theta[3]))


def _plant_run(plant: Model, theta, x, phase: float, duration: float, samples: int, pp,
               settings: GaitMpcSettings) -> Trajectory:
    """The plant under the PD tracking ``theta`` from ``x``, the reference starting at
    ``phase``; its time axis starts at 0."""
    from dataclasses import replace

    from ..simulate import simulate

    k = REVOLUTE.equivalent_amplitude(1.0, plant.joint)
    g = gait_of([theta[0] * k, theta[1], theta[2], theta[3] * k])
    t_a = phase / theta[1]
    traj = simulate(plant, g, settings.controller, x0=x, params=pp, raise_on_failure=False,
                    solver="idas", timepts=t_a + np.linspace(0.0, duration, samples + 1))
    return replace(traj, t=traj.t - t_a)


def plant_gait_response(plant: Model, theta, x, phase: float, pp,
                        settings: GaitMpcSettings) -> tuple[float, float]:
    """``(v, P)``: the plant's mean forward velocity [m/s] and mean power [W] over
    the last two of ``fd_periods`` periods of the gait ``theta`` from the state ``x``.

    Args:
        plant: the plant's model.
        theta: the gait parameters (revolute-equivalent).
        x: the plant's state to start from.
        phase: the reference's phase at the start [rad].
        pp: the plant's coefficient vector.
        settings: the controller's settings (``fd_periods``, the PD).
    """
    T = 2 * math.pi / theta[1]
    m = settings.fd_periods
    traj = _plant_run(plant, theta, x, phase, m * T, 40 * m, pp, settings)
    window = ((m - 2) * T, m * T)
    return traj.mean_forward_velocity(window), traj.mean_power(window)


def plant_gait_gradient(plant: Model, theta, x, phase: float, pp,
                        settings: GaitMpcSettings) -> tuple[np.ndarray, np.ndarray]:
    """``(g_v, g_P)``: central differences of :func:`plant_gait_response` with
    respect to ``theta`` (steps ``settings.fd_step``).

    Args:
        plant: the plant's model.
        theta: the gait parameters (revolute-equivalent).
        x: the plant's state to start from.
        phase: the reference's phase at the start [rad].
        pp: the plant's coefficient vector.
        settings: the controller's settings.
    """
    gv, gp = np.zeros(4), np.zeros(4)
    for i, h in enumerate(settings.fd_step):
        plus, minus = np.array(theta, float), np.array(theta, float)
        plus[i] += h
        minus[i] -= h
        (vp, pp_), (vm, pm) = (plant_gait_response(plant, th, x, phase, pp, settings)
                               for th in (plus, minus))
        gv[i], gp[i] = (vp - vm) / (2 * h), (pp_ - pm) / (2 * h)
    return gv, gp


def run_gait_mpc(plant: Model, predictor: Model, settings: GaitMpcSettings, *,
                 t_final: float, gait: Gait, plant_params=None, predictor_params=None,
                 x0=None, start_position=(0.0, 1.97), start_heading=math.radians(-88.3),
                 progress=None, turn_drag: float = 0.0,
                 raise_on_failure: bool = RAISE_ON_FAILURE) -> MpcResult:
    """Run the economic MPC over the gait parameters on ``plant`` for ``t_final``
    seconds, starting from ``gait`` (lateral undulation, revolute-equivalent).

    Args:
        plant: the simulated model (the complex model, or the control-oriented one).
        predictor: the prediction model (control-oriented).
        settings: the controller's settings.
        t_final: length of the run [s].
        gait: the start gait (its pattern must be lateral; offset constant).
        plant_params, predictor_params: coefficients (None: the models' presets).
        x0: the plant's initial state (default: at rest and straight at
            ``start_position`` with ``start_heading``).
        start_position: CM position at t = 0 [m].
        start_heading: heading at t = 0 [rad].
        progress: called as ``progress(t, t_final)`` after each update.
        turn_drag: a gait schedule's turn drag kappa (>= 0) of ``predictor_params``,
            applied at the planned offset
            (:func:`~snakeocp.mpc.gait_prediction.gait_prediction`); 0: none.
        raise_on_failure: raise :class:`~snakeocp.mpc.MpcError` when the plant's
            integrator fails.
    """
    from ..guidance import start_state

    if not (math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be > 0 s, got {t_final!r}")
    if gait.pattern != "lateral" or gait.offset.intervals:
        raise ValueError("the gait-parameter MPC starts from a lateral gait with a constant "
                         f"offset, got {gait.pattern!r}")
    pp = plant.params_vector(plant_params)
    x = start_state(plant, start_position, start_heading) if x0 is None else \
        np.asarray(x0, dtype=float).ravel()
    loop = _GaitLoop(plant, predictor, settings, pp, predictor.params_vector(predictor_params),
                     gait, turn_drag)
    status, message = loop.run(x, t_final, progress)
    status, message = run_status(loop.log["solved"], status, message,
                                 "the gait in force, kept at every failed update "
                                 "(from the start gait)")
    result = loop.result(status, message)
    return check_result(result, raise_on_failure, MpcError)


class _GaitLoop:
    """The loop's state (see the module docstring)."""

    def __init__(self, plant, predictor, settings, pp, pq, gait, turn_drag):
        self.plant, self.predictor, self.settings, self.pp = plant, predictor, settings, pp
        self.theta = np.array([gait.amplitude, gait.frequency, gait.phase_shift,
                               gait.offset.value(0.0)])
        self.gait0 = gait
        lay = self.lay = gait_parameter_layout(predictor)
        self.P = np.zeros(lay["size"].stop)
        self.P[lay["p"]] = pq
        self.P[lay["budget"]] = settings.power_budget * (1 - settings.power_backoff)
        self.estimate = state_map(plant, predictor)
        self.predict = gait_prediction(predictor, settings, turn_drag)
        th, Pv = ca.MX.sym("theta", 4), ca.MX.sym("P", lay["size"].stop)
        self.d_predict = ca.Function("gait_prediction_jac", [th, Pv],
                                     [ca.jacobian(e, th) for e in self.predict(th, Pv)])
        self.solver = ca.nlpsol("gait_mpc", "ipopt", gait_nlp(predictor, settings, turn_drag),
                                {"ipopt": {"tol": settings.tol, "print_level": 0, "sb": "yes",
                                           "max_iter": 200},
                                 "print_time": False, "error_on_fail": False})
        self.pieces: list[Trajectory] = []
        self.log = {k: [] for k in ("t", "wall", "cpu", "iters", "solved", "theta", "v_m",
                                    "P_m", "g_v", "g_P")}
        self.phase, self.t = 0.0, 0.0
        self.fallback_power = None       # the power map's plant values before a measurement
        self.gradient = None             # (t, g_v, g_P) of the oracle's last gradient fit
        self.measured = settings.plant_gradients == "measured" and settings.modifiers != "none"
        self.history = GaitHistory(settings.history, settings.scale)
        self.since, self.taken = 0.0, False     # when the gait in force was set; measured?
        self.holds, self.probes = 0, []

    def _period_means(self):
        """The plant's mean velocity and power over the last period of the gait in force."""
        T = 2 * math.pi / self.theta[1]
        t = np.concatenate([p.t for p in self.pieces])
        v = np.concatenate([p.forward_velocity for p in self.pieces])
        P = np.concatenate([p.power for p in self.pieces])
        m = t >= self.t - T - 1e-9
        return (float(np.trapezoid(v[m], t[m]) / (t[m][-1] - t[m][0])),
                float(np.trapezoid(P[m], t[m]) / (t[m][-1] - t[m][0])))

    def _settled(self) -> bool:
        """Whether the last period's measurement is a settled, new one (the gait in
        force held ``SETTLE`` periods before it; from rest, two)."""
        T = 2 * math.pi / self.theta[1]
        return (not self.taken and self.t - self.since >= (1 + SETTLE) * T - 1e-9
                and self.t >= 3 * T - 1e-9)

    def _measure(self, x):
        """The plant's period means over the last gait period, and the oracle's gradients."""
        s, th = self.settings, self.theta
        T = 2 * math.pi / th[1]
        if self.t >= 2 * T - 1e-9:         # a period after the start's transient
            v_m, P_m = self._period_means()
        else:                     # the start's transient: the plant's steady response
            v_m, P_m = plant_gait_response(self.plant, th, x, self.phase, self.pp, s)
        if s.modifiers != "first-order":
            return v_m, P_m, None, None
        if self.gradient is None or self.t - self.gradient[0] >= s.gradient_interval - 1e-9:
            self.gradient = (self.t, *plant_gait_gradient(self.plant, th, x, self.phase,
                                                          self.pp, s))
        return v_m, P_m, self.gradient[1], self.gradient[2]

    def _modifiers(self, x, v_m, P_m, g_v, g_P):
        """Fill the NLP's parameters; ``g_v = "fit"``: the gradients from the history
        (ridge towards the predictor's scaled ones). Returns the gradients used."""
        lay, P, s = self.lay, self.P, self.settings
        set_prediction_start(P, self.predictor, np.array(self.estimate(x)).ravel(), self.phase)
        P[lay["theta_k"]] = self.theta
        vh, ph = (float(a) for a in self.predict(self.theta, P))
        dvh, dph = (np.array(a).ravel() for a in self.d_predict(self.theta, P))
        if s.modifiers == "none":
            if self.fallback_power is None:
                self.fallback_power = power_map(self.plant, self.predictor, gait_of(
                    self.theta), self.pp).scale
            v_m, P_m, r_v, r_P = vh, self.fallback_power * ph, 1.0, self.fallback_power
            g_v, g_P = dvh, r_P * dph
        else:
            r_v, r_P = v_m / vh, P_m / ph
            if g_v is None:                                   # zeroth order
                g_v, g_P = r_v * dvh, r_P * dph
            elif isinstance(g_v, str):                        # the measured history
                g_v, g_P = self.history.fit(self.theta, (r_v * dvh, r_P * dph),
                                            s.regularisation)
        for name, val in (("v_m", v_m), ("g_v", g_v), ("vhat_k", vh), ("dvhat_k", dvh),
                          ("r_v", r_v), ("P_m", P_m), ("g_P", g_P), ("Phat_k", ph),
                          ("dPhat_k", dph), ("r_P", r_P)):
            P[lay[name]] = val
        return g_v, g_P

    def _bounds(self):
        s, th = self.settings, self.theta
        d = s.trust_region * np.array(s.scale)
        lo = np.array([1e-3, s.frequency_bounds[0], s.phase_shift_bounds[0], -math.inf])
        hi = np.array([math.inf, s.frequency_bounds[1], s.phase_shift_bounds[1], math.inf])
        lbx, ubx = np.maximum(th - d, lo), np.minimum(th + d, hi)
        lim = s.limits
        ubg = [0.0, lim.joint_angle, lim.joint_angle, lim.joint_velocity]
        return lbx, ubx, [-math.inf] * 4, ubg

    def _measured_step(self):
        """A settled measurement into the history; ``(v_m, P_m)``, or None to hold the
        gait (no settled measurement yet, or a probe of the start gait was set)."""
        s = self.settings
        if not self._settled():
            self.holds += 1
            return None
        v_m, P_m = self._period_means()
        self.history.add(self.theta, v_m, P_m)
        self.taken = True
        n = len(self.history)
        if s.modifiers == "first-order" and s.probe > 0 and n <= self.history.fitted:
            start = self.history.points[0][0]
            self.theta = start + s.probe * np.array(s.scale) * np.eye(4)[n - 1]
            self.since, self.taken = self.t, False
            self.probes.append([self.t, *map(float, self.theta)])
            return None
        return v_m, P_m

    def update(self, x) -> None:
        """Measure, solve and set the next gait (the gait in force if the solve fails)."""
        s = self.settings
        if self.measured:
            means = self._measured_step()
            if means is None:
                return
            v_m, P_m = means
            g = "fit" if s.modifiers == "first-order" else None
            g_v, g_P = self._modifiers(x, v_m, P_m, g, g)
        else:
            v_m, P_m, g_v, g_P = self._measure(x)
            g_v, g_P = self._modifiers(x, v_m, P_m, g_v, g_P)
        lbx, ubx, lbg, ubg = self._bounds()
        w0, c0 = time.perf_counter(), time.process_time()
        sol = self.solver(x0=np.clip(self.theta, lbx, ubx), p=self.P, lbx=lbx, ubx=ubx,
                          lbg=lbg, ubg=ubg)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        stats = self.solver.stats()
        ok = bool(stats["success"])
        for key, val in (("t", self.t), ("wall", wall), ("cpu", cpu),
                         ("iters", stats["iter_count"]), ("solved", ok),
                         ("v_m", v_m), ("P_m", P_m),
                         ("g_v", g_v if s.modifiers == "first-order" else np.full(4, np.nan)),
                         ("g_P", g_P if s.modifiers == "first-order" else np.full(4, np.nan))):
            self.log[key].append(val)
        new = np.array(sol["x"]).ravel() if ok else self.theta
        if self.measured and s.modifiers == "first-order":
            lo = np.array([1e-3, s.frequency_bounds[0], s.phase_shift_bounds[0], -math.inf])
            hi = np.array([math.inf, s.frequency_bounds[1], s.phase_shift_bounds[1], math.inf])
            move = self.history.excitation(new, s.excitation, g_P,
                                           s.excitation_power * s.power_budget)
            new = np.clip(new + move, lo, hi)
        self.theta = new
        self.since, self.taken = self.t, False
        self.log["theta"].append(self.theta.copy())

    def run(self, x, t_final: float, progress):
        s = self.settings
        while self.t < t_final - 1e-9:
            self.update(x)
            dur = min(s.interval, t_final - self.t)
            piece = _plant_run(self.plant, self.theta, x, self.phase, dur,
                               max(1, int(round(dur / 0.02))), self.pp, s)
            piece = _shifted(piece, self.t, drop_first=bool(self.pieces))
            self.pieces.append(piece)
            if not piece.status.ok:
                return Status.INTEGRATOR_FAILED, (f"the plant's integrator failed after "
                                                  f"t = {self.t:.6g} s: {piece.message}")
            x = piece.x[-1].copy()
            self.phase = math.fmod(self.phase + self.theta[1] * dur, 2 * math.pi)
            self.t += dur
            if progress is not None:
                progress(self.t, t_final)
        return Status.SUCCESS, ""

    def result(self, status, message) -> MpcResult:
        plant = self.plant
        t = np.concatenate([p.t for p in self.pieces])
        X = np.vstack([p.x for p in self.pieces])
        U = np.vstack([p.u for p in self.pieces])
        traj = Trajectory.from_outputs(
            plant, t, X, U, plant.evaluate_outputs(X, U, self.pp), self.pp,
            settings={"controller": "mpc", "mpc": self.settings.to_dict(),
                      "model": plant.name, "options": plant.options},
            status=status, message=message)
        lg = self.log
        thetas = np.array(lg["theta"])
        info = {"gait": self.gait0.to_dict(), "decision": "gait",
                "gait_parameters": thetas.tolist(),
                "measured_velocity": lg["v_m"], "measured_power": lg["P_m"],
                "plant_velocity_gradient": [list(map(float, g)) for g in lg["g_v"]],
                "plant_power_gradient": [list(map(float, g)) for g in lg["g_P"]],
                "final_gait": list(map(float, self.theta)), "holds": self.holds,
                "probes": self.probes}
        return MpcResult(traj, self.settings, np.array(lg["t"]), np.array(lg["wall"]),
                         np.array(lg["cpu"]), np.array(lg["iters"]),
                         np.array(lg["solved"], dtype=bool), thetas,
                         np.zeros(t.size), 2 * math.pi / self.gait0.frequency, info,
                         status, message)


def _shifted(traj: Trajectory, t0: float, drop_first: bool) -> Trajectory:
    """``traj`` with its times moved by ``t0`` (its first sample dropped when it
    repeats the previous piece's last)."""
    from dataclasses import fields, replace

    k = 1 if drop_first else 0
    changes = {}
    for f in fields(traj):
        val = getattr(traj, f.name)
        if f.name != "params" and isinstance(val, np.ndarray) and val.ndim >= 1 \
                and val.shape[0] == traj.t.size:
            changes[f.name] = val[k:]
    changes["t"] = traj.t[k:] + t0
    return replace(traj, **changes)
