"""The receding-horizon loop: the plant and the predictor kept apart.

Every ``dt = 1 / rate`` seconds the controller

1. measures the plant's state and maps it to the prediction's coordinates
   (:func:`snakeocp.mpc.estimate.state_map`);
2. solves the prediction NLP from the previous plan shifted by one stage (the
   warm start; at the first step, a roll-out of the gait under the joint PD);
3. applies the first commanded joint accelerations of the plan, converted to the
   plant's joint unit, held constant over the sample: the plant integrates its
   own DAE under commanded accelerations
   (:func:`snakeocp.closedloop.commanded_acceleration_dae`) with IDAS.

No step goes without a control: when a solve fails (or raises), the shifted
previous plan is applied instead and the step is counted in ``failures``; the
run never stops with a traceback because of the solver. An integrator failure of
the plant ends the run early with ``Status.INTEGRATOR_FAILED`` (what was
computed is kept).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .. import compiled
from ..closedloop import commanded_acceleration_dae
from ..gaits import Gait
from ..models.base import Model
from ..models.layout import REVOLUTE
from ..simulate import explain_failure
from ..status import RAISE_ON_FAILURE, SolveFailure, Status, check_result
from ..trajectory import Trajectory
from .estimate import command_map, state_map
from .power import power_map
from .problem import SPEED_POWER_BUDGET, MpcSettings
from .result import MpcResult, run_status
from .solvers import PredictionSolver, StepSolution
from .transcription import Transcription, gait_vector, power_parameters, transcribe

__all__ = ["MpcResult", "MpcError", "run_mpc", "plant_step_integrator", "initial_plan"]

#: the RAM 2016 eel-like gait (issue 13): the shape the path objective keeps
RAM2016_GAIT = Gait("eel", math.radians(40.0), math.radians(120.0), math.radians(40.0))


#: IDAS's most steps over one control sample of the plant
PLANT_MAX_STEPS = 100000


class MpcError(SolveFailure):
    """The plant's integrator failed; ``result`` holds the run up to then."""


def plant_step_integrator(plant: Model, dt: float, samples: int, rtol: float = 1e-8,
                          atol: float = 1e-8) -> ca.Function:
    """IDAS over one control sample of the plant's DAE under a constant commanded
    joint acceleration ``ubar`` (parameter ``[p; ubar]``), output at ``samples``
    equally spaced points of the sample.

    Args:
        plant: the simulated model.
        dt: the sample length [s].
        samples: output points per sample (the last is the sample's end).
        rtol, atol: IDAS tolerances.
    """
    def build():
        x = ca.SX.sym("x", plant.n_x)
        p = ca.SX.sym("p", plant.n_p)
        ubar = ca.SX.sym("ubar", plant.n_u)
        dae = commanded_acceleration_dae(plant, x, p, ubar)
        dae.update(p=ca.vertcat(p, ubar))
        grid = [dt * (j + 1) / samples for j in range(samples)]
        opts = {"abstol": atol, "reltol": rtol, "calc_ic": True, "suppress_algebraic": True,
                "max_num_steps": PLANT_MAX_STEPS}
        return compiled.integrator(f"mpc_plant_{plant.name.replace('-', '_')}", "idas", dae,
                                   0.0, grid, opts)

    return plant.cached(("mpc_plant", float(dt), int(samples), rtol, atol), build)


def _gait_pd(model: Model, x, t: float, gait: Gait, a_max: float, kp: float = 200.0,
             kd: float = 50.0) -> np.ndarray:
    """The joint PD (41) tracking ``gait`` (zero offset) at ``(t, x)``, in the
    model's joint unit, clipped to the acceleration limit."""
    k = REVOLUTE.equivalent_amplitude(1.0, model.joint)
    r, rd, rdd = (v[0] * k for v in gait.reference(t, model.n_links))
    S, nq = model.joint_selector, model.n_q
    return np.clip(rdd + kd * (rd - S @ x[nq:]) + kp * (r - S @ x[:nq]), -a_max, a_max)


def initial_plan(tr: Transcription, model: Model, settings: MpcSettings, x0, P,
                 gait: Gait) -> np.ndarray:
    """A start point for the first solve: the prediction rolled out under the
    joint PD (41) tracking ``gait`` (zero offset, k_p = 200, k_d = 50),
    accelerations clipped to the limit.

    Args:
        tr: the transcription.
        model: the prediction model.
        settings: the controller's settings.
        x0: the predicted initial state.
        P: the parameter vector (its ``t0`` and ``p`` are used, and with a turn
            drag its ``gait`` and ``turn_drag``).
        gait: the gait to roll out (revolute-equivalent amplitude).
    """
    lay = tr.layout
    t0 = float(P[lay["t0"]][0])
    a_max = settings.limits.joint_acceleration * model.joint.per_radian
    Z = [np.concatenate([x0, [0.0]])]
    A = []
    for j in range(tr.n_stages):
        A.append(_gait_pd(model, Z[-1][:model.n_x], t0 + j * settings.dt, gait, a_max))
        Z.append(tr.step(Z[-1], A[-1], t0 + j * settings.dt, P))
    return tr.join(np.array(Z), np.array(A))


def _shift(tr: Transcription, w: np.ndarray, model: Model, settings: MpcSettings, P,
           gait: Gait) -> np.ndarray:
    """The plan one stage later: drop the first stage and append one of the joint
    PD tracking the gait from the plan's last state (so that a plan shifted again
    and again, as repeated failures do, stays a bounded gait); the energy counted
    from the new start. ``P`` is the new step's parameter vector."""
    Z, A = tr.split(w)
    lay = tr.layout
    t_end = float(P[lay["t0"]][0]) + (tr.n_stages - 1) * settings.dt
    a_max = settings.limits.joint_acceleration * model.joint.per_radian
    a_new = _gait_pd(model, Z[-1][:model.n_x], t_end, gait, a_max)
    z_new = tr.step(Z[-1], a_new, t_end, P)
    Z = np.vstack([Z[1:], z_new[None, :]])
    A = np.vstack([A[1:], a_new[None, :]])
    Z[:, -1] -= Z[0, -1]
    return tr.join(Z, A)


def _resolve_power(plant, predictor, settings, pp, gait) -> MpcSettings:
    """Settings with the power map and budget filled in (see :class:`MpcSettings`)."""
    from dataclasses import replace

    if settings.power_scale is not None and settings.power_budget is not None:
        return settings
    pm = power_map(plant, predictor, gait, pp)
    budget = settings.power_budget
    if budget is None:
        budget = SPEED_POWER_BUDGET if settings.objective == "speed" else pm.gait_power
    scale = settings.power_scale if settings.power_scale is not None else pm.scale
    return replace(settings, power_budget=float(budget), power_scale=float(scale))


def run_mpc(plant: Model, predictor: Model, settings: MpcSettings, *, t_final: float,
            plant_params=None, predictor_params=None, x0=None, start_position=(0.0, 1.97),
            start_heading: float = math.radians(-88.3), path=None,
            gait: Gait = RAM2016_GAIT, samples: int = 5, progress=None,
            turn_drag: float = 0.0, raise_on_failure: bool = RAISE_ON_FAILURE) -> MpcResult:
    """Run the receding-horizon controller on ``plant`` for ``t_final`` seconds.

    Args:
        plant: the simulated model (the complex model, or the control-oriented
            one for comparison); its coefficients' current acts when it is built
            with ``current=True``.
        predictor: the prediction model (control-oriented).
        settings: the controller's settings.
        t_final: length of the run [s].
        plant_params, predictor_params: coefficients (None: the models' presets).
        x0: the plant's initial state (default: at rest and straight at
            ``start_position`` with ``start_heading``).
        start_position: CM position at t = 0 [m].
        start_heading: heading at t = 0 [rad].
        path: the :class:`~snakeocp.guidance.Path` of the path objective (default
            the x axis): a straight line, or waypoints whose segments are followed
            in turn, switching to the next when the CM enters the circle of
            acceptance of the segment's end (the last segment's line is followed
            on after the last waypoint).
        gait: the gait whose shape the path objective keeps (and that seeds the
            first plan), revolute-equivalent.
        samples: plant output points per control step.
        progress: called as ``progress(t, t_final)`` after each step.
        turn_drag: a gait schedule's turn drag kappa (>= 0) of ``predictor_params``:
            each stage predicts with ``c_t (1 + kappa (m/alpha)^2)`` (c_n raised by
            the same), ``m`` the plan's joint offset from ``gait``'s wave at the
            stage's start and alpha ``gait``'s amplitude, as ``simulate --params``
            runs an offset (:func:`~snakeocp.calibration.turn_drag_coefficients`);
            0: none (the NLP without it).
        raise_on_failure: raise :class:`MpcError` when the plant's integrator fails.
    """
    from ..guidance import Path, start_state

    if not (math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be > 0 s, got {t_final!r}")
    if predictor.planar.heading is None:
        raise ValueError("the prediction model must have its heading as a state (the "
                         f"control-oriented model); {predictor.name!r} has none")
    if not (math.isfinite(turn_drag) and turn_drag >= 0):
        raise ValueError(f"turn_drag (kappa) must be >= 0, got {turn_drag!r}")
    path = path or Path.straight()
    pp = plant.params_vector(plant_params)
    x = start_state(plant, start_position, start_heading) if x0 is None else \
        np.asarray(x0, dtype=float).ravel()
    settings = _resolve_power(plant, predictor, settings, pp, gait)
    loop = _Loop(plant, predictor, settings, pp, predictor.params_vector(predictor_params),
                 path, gait, samples, float(turn_drag))
    status, message = loop.run(x, int(round(t_final / settings.dt)), t_final, progress)
    status, message = run_status(loop.steps["solved"], status, message, FALLBACK)
    result = _result(plant, pp, np.array(loop.ts), np.array(loop.xs), np.array(loop.cmds),
                     samples, path, settings, gait, loop, status, message)
    return check_result(result, raise_on_failure, MpcError)


#: what the plant runs when a step's solve fails (``_Loop.control``), in words
FALLBACK = ("the fallback plan: the start roll-out of the joint PD tracking the gait, "
            "shifted one step at each failed solve")


class _Loop:
    """The receding-horizon loop's state (see the module docstring)."""

    def __init__(self, plant, predictor, settings, pp, pq, path, gait, samples, turn_drag):
        self.plant, self.predictor, self.settings = plant, predictor, settings
        self.pp, self.gait, self.samples = pp, gait, samples
        self.tr = tr = transcribe(predictor, settings, turn_drag=turn_drag > 0)
        self.solver = PredictionSolver(tr, settings)
        self.estimate = state_map(plant, predictor)
        self.to_plant = command_map(plant, predictor)
        self.F = plant_step_integrator(plant, settings.dt, samples)
        # the torques at a sample's points, built once (not per step)
        self.torque_map = plant.computed_torque.map(samples + 1)
        lay = self.lay = tr.layout
        P = self.P = np.zeros(lay["size"].stop)
        P[lay["p"]] = pq
        P[lay["path"]] = path.segment_parameters(0)
        P[lay["gait"]] = gait_vector(gait, predictor)
        P[lay["weights"]] = settings.weights.vector()
        P[lay["energy_budget"]], P[lay["stage_power"]] = power_parameters(
            settings, settings.power_scale)
        if turn_drag > 0:
            P[lay["turn_drag"]] = turn_drag
        self.ts, self.xs, self.cmds = [0.0], [], []
        self.steps = {k: [] for k in ("step_times", "wall", "cpu", "iters", "solved")}
        self.plan, self.lam = None, None
        self.path, self.e_int = path, 0.0
        self.segment, self.reached = 0, 0          # active segment, waypoints reached
        self.segments: list[int] = []              # the active segment of each step
        self.i_pos = plant.planar.position
        self.power_scale = settings.power_scale
        self.window = max(1, int(round(gait.period / settings.dt)))
        self.energy_log: list[tuple[float, float]] = []
        self.k = REVOLUTE.equivalent_amplitude(1.0, predictor.joint) / \
            REVOLUTE.equivalent_amplitude(1.0, plant.joint)
        self.scales: list[float] = []
        self.spent: list[float] = []

    def _adapt_power_map(self, X, ubar) -> None:
        """Re-fit ``c`` from the plant's power and joint speeds of the last period
        (``X``: the sample's ``samples + 1`` plant states, its start included)."""
        s = self.settings
        S, nq = self.plant.joint_selector, self.plant.n_q
        _, U = self.torque_map(X.T, np.tile(ubar[:, None], X.shape[0]), self.pp)
        qd = X[:, nq:] @ S.T
        power = float(np.mean(np.sum(np.array(U).T * qd, axis=1)))
        speed2 = float(np.mean(np.sum((self.k * qd) ** 2, axis=1)))
        self.energy_log = (self.energy_log + [(power, speed2)])[-self.window:]
        p_sum, s_sum = (sum(v) for v in zip(*self.energy_log))
        if s.adaptive_power_map and len(self.energy_log) == self.window \
                and s_sum > 1e-12 and p_sum > 0:
            self.power_scale = float(np.clip(p_sum / s_sum, s.power_scale / 10,
                                             s.power_scale * 10))
        # the budget over the past and the horizon together: what the plant spent
        # since the start (or over the last ``power_window`` seconds) is taken from
        # the horizon's share, so no plan can spend now what it promises to save
        # later, and the run's mean power keeps the budget (docs/mpc.md)
        self.spent.append(power * s.dt)
        if math.isfinite(s.power_window):
            self.spent = self.spent[-max(1, int(round(s.power_window / s.dt))):]
        past = len(self.spent) * s.dt
        left = s.held_budget * (past + s.horizon) - sum(self.spent)
        self.P[self.lay["energy_budget"]], self.P[self.lay["stage_power"]] = power_parameters(
            s, self.power_scale, max(left, 0.05 * s.held_budget * s.horizon))
        self.scales.append(self.power_scale)

    def _switch_segment(self, x) -> None:
        """Circle-of-acceptance switching (as :mod:`snakeocp.guidance`): when the CM
        is within ``acceptance_radius`` of the active segment's end, that waypoint
        is reached and the next segment becomes active (the integral restarts)."""
        path, pos = self.path, x[self.i_pos:self.i_pos + 2]
        while (path.switches(self.segment) and self.reached <= self.segment
               and path.distance_to_next(pos, self.segment) < path.acceptance_radius):
            self.reached = self.segment + 1
            if self.segment + 1 < path.n_segments:
                self.segment += 1
                self.e_int = 0.0
        self.P[self.lay["path"]] = path.segment_parameters(self.segment)

    def _integral_action(self, x) -> None:
        """Move the followed line by ``-k_i int e dt`` (measured e, anti-windup)."""
        s = self.settings
        if s.objective != "path" or s.integral_gain == 0:
            return
        e = float(self.path.cross_track_error(x[self.i_pos:self.i_pos + 2], self.segment)[0])
        bound = s.integral_limit / s.integral_gain
        self.e_int = float(np.clip(self.e_int + s.dt * e, -bound, bound))
        xk, yk, gamma = self.path.segment_parameters(self.segment)
        shift = -s.integral_gain * self.e_int
        self.P[self.lay["path"]] = [xk - shift * np.sin(gamma), yk + shift * np.cos(gamma),
                                    gamma]

    def control(self, x, tk: float) -> np.ndarray:
        """Solve at ``(tk, x)`` and return the commanded accelerations (plant unit)."""
        tr, lay, P = self.tr, self.lay, self.P
        if self.settings.objective == "path":
            self._switch_segment(x)
            if tk > 0:
                self._integral_action(x)
        self.segments.append(self.segment)
        P[lay["x_init"]] = np.array(self.estimate(x)).ravel()
        P[lay["t0"]] = tk
        if self.plan is None:
            w0 = initial_plan(tr, self.predictor, self.settings, P[lay["x_init"]], P, self.gait)
        else:
            w0 = _shift(tr, self.plan, self.predictor, self.settings, P, self.gait)
        sol: StepSolution = self.solver.solve(w0, P, self.lam)
        if sol.status.ok:
            self.plan, self.lam = sol.w, sol.lam_g
        else:
            self.plan = w0          # the shifted previous plan (or the roll-out)
        for key, val in (("step_times", tk), ("wall", sol.wall_time), ("cpu", sol.cpu_time),
                         ("iters", sol.iterations), ("solved", sol.status.ok)):
            self.steps[key].append(val)
        return tr.split(self.plan)[1][0] * self.to_plant

    def run(self, x, n_steps: int, t_final: float, progress):
        dt, samples, pp = self.settings.dt, self.samples, self.pp
        self.xs.append(x.copy())
        for k in range(n_steps):
            tk = k * dt
            ubar = self.control(x, tk)
            self.cmds.append(ubar)
            try:
                vdot0, u0 = self.plant.computed_torque(x, ubar, pp)      # consistent z0
                z0 = np.concatenate([np.array(vdot0).ravel(), np.array(u0).ravel()])
                res = self.F(x0=x, z0=z0, p=np.concatenate([pp, ubar]))
            except RuntimeError as err:
                return Status.INTEGRATOR_FAILED, (
                    f"the plant's integrator failed after t = {tk:.6g} s: "
                    f"{explain_failure(err, PLANT_MAX_STEPS)}")
            X = np.array(res["xf"]).T
            self._adapt_power_map(np.vstack([x[None, :], X]), ubar)
            self.ts += [tk + dt * (j + 1) / samples for j in range(samples)]
            self.xs += list(X)
            x = X[-1].copy()
            if progress is not None:
                progress(tk + dt, t_final)
        return Status.SUCCESS, ""


def _result(plant, pp, t, X, cmds, samples, path, settings, gait, loop, status, message):
    steps = loop.steps
    K = t.size
    n = plant.n_links
    # the command acting on each sample's interval (the first sample takes the first)
    U_cmd = np.vstack([cmds[:1], np.repeat(cmds, samples, axis=0)])[:K] if len(cmds) else \
        np.zeros((K, plant.n_u))
    _, U = plant.computed_torque.map(K)(X.T, U_cmd.T, pp)
    U = np.array(U).T
    outs = plant.evaluate_outputs(X, U, pp)

    traj = Trajectory.from_outputs(
        plant, t, X, U, outs, pp,
        settings={"controller": "mpc", "mpc": settings.to_dict(), "model": plant.name,
                  "options": plant.options},
        status=status, message=message)
    # the active segment at each sample (that of the step the sample ends)
    seg = np.concatenate([[0], np.repeat(np.asarray(loop.segments, int), samples)])[:K]
    e = np.zeros(K)
    if settings.objective == "path":
        for k in np.unique(seg):
            e[seg == k] = path.cross_track_error(traj.cm_position[seg == k], int(k))
    return MpcResult(traj, settings, np.array(steps["step_times"]), np.array(steps["wall"]),
                     np.array(steps["cpu"]), np.array(steps["iters"]),
                     np.array(steps["solved"], dtype=bool), np.asarray(cmds).reshape(-1, n - 1),
                     e, gait.period, {"path": path.to_dict(), "gait": gait.to_dict(),
                      "waypoints_reached": loop.reached,
                      "waypoints_total": path.n_segments if not path.line else 0},
                     status, message)
