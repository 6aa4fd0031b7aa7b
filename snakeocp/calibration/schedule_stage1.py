"""Stage 1 of the gait-scheduled calibration: the control-oriented values that make
eq. (40) match one complex-model run (:func:`fit_gait`).

Decision vector: the log of the amplitude map k, ``a = lambda_1/(1+lambda_3)``
and ``b = lambda_2/(1+lambda_3)`` (by default; ``free`` may add c_t, ``c_n -
c_t`` and mu_n, each with a weak prior towards the paper's value). Residual, over
the whole run from rest: the period-mean heading [deg], the period-mean forward
velocity (in 3 % of the mean speed) at 8 points per period, and the mean speed
over the validation window (a near-constraint, 2e-4). Bounded least squares
(scipy, trust region reflective), finite-difference Jacobian.

The simulation inside the fit is not IDAS but the reduced closed loop
(:func:`~snakeocp.closedloop.body_vector_field`: the joints follow the PD law's
closed-form motion, :func:`~snakeocp.closedloop.joint_motion`, and only the six
body states are integrated), two RK4 steps per sample, compiled: about 2-8 ms
a run against 60-170 ms for IDAS, so a whole-run fit costs a few seconds per
gait. The values found are then checked on the model's own simulator (IDAS):
the reported errors and the power factor come from that run.

Why c_t, c_n, mu_n stay at the paper's values by default (docs/calibration.md,
"Turning"): freed per gait they bring every held-out gait's own best fit within
1-2 deg, but they are nearly interchangeable with the map (finding 3), land
anywhere along that valley and do not smooth across the gaits; smoothed first
and then held, they gave no better held-out errors than the paper's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..closedloop import joint_and_body_indices, joint_motion
from ..gaits import JointPD
from ..models import make_model
from ..params import ControlOrientedParams
from .schedule import BOUNDS, ENVELOPE_FIXED
from .schedule_design import (Reference, RunSpec, heading_error, offset_ratio, period_mean,
                              run_gait)
from .shooting import rk4_step_function

__all__ = ["GaitFit", "fit_gait", "RunModel", "residual_function", "FREE", "MAP_AND_TURNING",
           "HEADING_SCALE_DEG", "VELOCITY_SCALE", "MEAN_SPEED_SCALE"]

#: residual scales of stage 1: the period-mean heading [deg], the period-mean
#: forward velocity (relative to the run's mean speed) and the mean speed (relative)
HEADING_SCALE_DEG = 1.0
VELOCITY_SCALE = 0.03
MEAN_SPEED_SCALE = 2e-4
#: the period-mean series enter the residual at every STRIDE-th sample (8 per period)
STRIDE = 4
#: RK4 steps per sample interval of the stage-1 simulation
SUBSTEPS = 2
#: the fitted per-gait values, in the order of the decision vector (log values)
FREE = ("amplitude_map", "c_t", "c_n_excess", "mu_n", "lambda_1_ratio", "lambda_2_ratio",
        "turn_drag")
#: what stage 1 fits by default: the map and the two turning values (c_t, c_n, mu_n
#: held at the base values; see the module docstring)
MAP_AND_TURNING = ("amplitude_map", "lambda_1_ratio", "lambda_2_ratio")
#: the start of kappa, the offset-dependent tangential drag (where it is fitted)
TURN_DRAG_START = 1.0
#: the default start of stage 1's least squares (the base values)
STARTS = ({},)
#: the default starts where kappa is fitted: it trades against the turning gain
#: along a shallow valley, and from kappa = 1 alone 40 evaluations stop short of a
#: small kappa (synthetic data without one: 0.35-0.55 instead of the bound 0.01)
TURN_DRAG_STARTS = ({"turn_drag": 0.05}, {"turn_drag": 2.0})
#: weight of the prior on log c_t, log(c_n - c_t), log mu_n around the paper's
#: values (one unit of residual per factor e), where those are freed
PRIOR_WEIGHT = 3.0
_PRIORED = ("c_t", "c_n_excess", "mu_n")
#: the paper's values (the centres of the bounds, which span a factor 30 either way)
_PAPER_VALUES = {q: math.sqrt(lo * hi) for q, (lo, hi) in BOUNDS.items()}


@dataclass(frozen=True)
class GaitFit:
    """The per-gait values of stage 1 and how well they match.

    Attributes:
        spec: the gait.
        values: ``{quantity: value}`` (every quantity of :data:`~.schedule.QUANTITIES`).
        speed_error: relative mean-speed error at these values.
        heading_error: heading error [rad].
        runs: simulations of the control-oriented model used (stage 1's RK4 runs).
    """

    spec: RunSpec
    values: dict
    speed_error: float
    heading_error: float
    runs: int


def _params(base: ControlOrientedParams, a: float, b: float, c_n_excess: float | None = None,
            mu_n: float | None = None) -> ControlOrientedParams:
    """``base`` with ``lambda_1 = a (1 + lambda_3)``, ``lambda_2 = b (1 + lambda_3)``
    and, where given, ``c_n = c_t + c_n_excess`` and ``mu_n``."""
    p = base.replace(lambda_1=a * (1 + base.lambda_3), lambda_2=b * (1 + base.lambda_3))
    if c_n_excess is not None:
        p = p.replace(c_n=p.c_t + c_n_excess)
    if mu_n is not None:
        p = p.replace(mu_n=mu_n)
    return p


def _build_step(model, substeps: int) -> ca.Function:
    """``step(s, ju, k, h, p)``: ``substeps`` RK4 steps of the body states over one
    sample interval ``h``, the joints moving as ``k`` times the unit-amplitude
    motion ``ju`` at the ``2 substeps + 1`` stage times (compiled where possible)."""
    from ..compiled import compile_function

    step = rk4_step_function(model, substeps, name=f"schedule_stage1_rk4_{substeps}")
    return compile_function(step, with_jacobian=False)


class RunModel:
    """The control-oriented closed loop on one run's grid as a function of the log
    values ``x`` of ``free`` (entries of :data:`FREE`; the others from ``base``): the
    heading and forward velocity at the samples (RK4 on the reduced closed loop,
    :func:`~snakeocp.closedloop.body_vector_field`; the joints' motion in closed
    form, :func:`~snakeocp.closedloop.joint_motion`).

    Args:
        model: the control-oriented model.
        spec: the run (grid, gait, offsets in the complex model's joint angles).
        base: the coefficients not in ``free``.
        free: the names of the entries of ``x`` (``"amplitude_map"`` among them).
        turn_drag: kappa where ``free`` does not name it (0: constant c_t).
    """

    def __init__(self, model, spec: RunSpec, base: ControlOrientedParams, free: tuple,
                 turn_drag: float = 0.0):
        step = model.cached(("schedule_stage1_step", SUBSTEPS),
                            lambda: _build_step(model, SUBSTEPS))
        t = spec.timepts()
        h, K, m = float(t[1] - t[0]), t.size, SUBSTEPS
        stage = t[:-1, None] + h * np.arange(2 * m + 1)[None, :] / (2 * m)
        mid = np.repeat((t[:-1] + 0.5 * h)[:, None], 2 * m + 1, axis=1)
        jm = joint_motion(spec.gait(None), JointPD(ENVELOPE_FIXED["kp"], ENVELOPE_FIXED["kd"],
                                                   "acceleration"), stage, model.n_links,
                          segment_time=mid)
        ju = np.concatenate(jm, axis=-1).reshape(K - 1, -1).T
        x = ca.MX.sym("x", len(free))
        v = dict(zip(free, ca.vertsplit(ca.exp(x))))
        names = model.param_names
        p = [ca.MX(c) for c in base.vector()]
        l3 = base.lambda_3
        c_t = v.get("c_t", base.c_t)
        excess = v.get("c_n_excess", base.c_n - base.c_t)
        kappa = v.get("turn_drag", turn_drag)
        if "turn_drag" in free or turn_drag:     # c_t (1 + kappa r^2), r = phi_0/alpha
            r2 = ca.DM(offset_ratio(spec, t[:-1] + 0.5 * h) ** 2).T
            c_t = c_t * (1 + kappa * r2)
        for name, val in (("c_t", c_t), ("c_n", c_t + excess),
                          ("mu_n", v.get("mu_n", base.mu_n)),
                          ("lambda_1", v["lambda_1_ratio"] * (1 + l3)),
                          ("lambda_2", v["lambda_2_ratio"] * (1 + l3))):
            p[names.index(name)] = val
        k = v["amplitude_map"]
        p = [ca.MX(e) if isinstance(e, float) else e for e in p]
        if any(e.size2() > 1 for e in p):
            p = [ca.repmat(e, 1, K - 1) if e.size2() == 1 else e for e in p]
        P = ca.vertcat(*p)
        S = step.mapaccum("run", K - 1)(ca.DM.zeros(step.size1_in(0)), ca.DM(ju), k, h, P)
        _, R = joint_and_body_indices(model)
        body = [model.state_names[i] for i in R] + [model.state_names[model.n_q + i] for i in R]
        i_th, i_v = body.index("theta"), body.index("v_t")
        self.t = t
        self.f = ca.Function("run", [x], [ca.vertcat(0, S[i_th, :].T), ca.vertcat(0, S[i_v, :].T)])

    def __call__(self, x) -> tuple[np.ndarray, np.ndarray]:
        th, v = self.f(x)
        return np.array(th).ravel(), np.array(v).ravel()


def residual_function(run: RunModel, ref: Reference, free: tuple,
                      mean_speed_scale: float = MEAN_SPEED_SCALE):
    """``r(x)``: the period-mean heading [deg / HEADING_SCALE_DEG], the period-mean
    forward velocity [/ (VELOCITY_SCALE mean speed)] at every STRIDE-th sample, the
    mean speed over ``ref.window`` [relative / mean_speed_scale] and the prior on
    the fluid coefficients among ``free``.

    Args:
        run: the simulation (:class:`RunModel`).
        ref: the reference run on the same grid.
        free: the names of the entries of ``x`` (as ``run``'s).
        mean_speed_scale: the mean speed's scale (relative).
    """
    T = ref.spec.period
    th_ref = period_mean(ref.t, ref.heading, T)[1][::STRIDE]
    v_ref = period_mean(ref.t, ref.forward_velocity, T)[1][::STRIDE]
    w = (run.t >= ref.window[0] - 1e-12) & (run.t <= ref.window[1] + 1e-12)
    scale_mean = math.sqrt(th_ref.size) / mean_speed_scale
    x_prior = np.log([_PAPER_VALUES[q] for q in free])
    w_prior = np.array([PRIOR_WEIGHT if q in _PRIORED else 0.0 for q in free])

    def r(x):
        th, v = run(x)
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(v))):
            return np.full(2 * th_ref.size + 1 + len(free), 1e6)
        mean = np.trapezoid(v[w], run.t[w]) / (run.t[w][-1] - run.t[w][0])
        return np.concatenate([
            np.degrees(period_mean(run.t, th, T)[1][::STRIDE] - th_ref) / HEADING_SCALE_DEG,
            (period_mean(run.t, v, T)[1][::STRIDE] - v_ref) / (VELOCITY_SCALE * ref.mean_speed),
            [scale_mean * (mean / ref.mean_speed - 1)], w_prior * (x - x_prior)])
    return r


def fit_gait(ref: Reference, base: ControlOrientedParams | None = None, *, model=None,
             free: tuple = MAP_AND_TURNING, starts: tuple | None = None,
             max_evaluations: int = 40, turn_drag: float = 0.0) -> GaitFit:
    """Stage 1 for one gait: the amplitude map k, ``lambda_1/(1+lambda_3)``,
    ``lambda_2/(1+lambda_3)`` (and c_t, ``c_n - c_t``, mu_n where ``free`` names
    them; else ``base``'s) and the power factor that make the control-oriented
    model match ``ref``'s mean speed, period-mean forward velocity and period-mean
    heading over the whole run, from rest (the module docstring says how); the
    errors and the power factor are those of the model's own simulator (IDAS) at
    the values found.

    Args:
        ref: the reference run.
        base: the held coefficients (default the paper's).
        model: the control-oriented model (built once by the caller).
        free: the fitted values (the first ``"amplitude_map"``, the rest from
            :data:`FREE`); the others are ``base``'s.
        starts: start values, each ``{name: value}`` over entries of :data:`FREE`
            (the others ``base``'s; k is then scaled to the reference's mean speed);
            the best end point is kept (default :data:`STARTS`, or
            :data:`TURN_DRAG_STARTS` where kappa is fitted).
        max_evaluations: most residual evaluations per start.
        turn_drag: kappa of the offset-dependent c_t where ``free`` does not name it.
    """
    from scipy.optimize import least_squares

    base = base or ControlOrientedParams.paper(ref.joints.shape[1] + 1)
    model = model or make_model("control-oriented", base)
    free = tuple(free)
    if free[0] != "amplitude_map" or not set(free) <= set(FREE):
        raise ValueError(f"free must start with 'amplitude_map' and name entries of {FREE}, "
                         f"got {free}")
    run = RunModel(model, ref.spec, base, free, turn_drag)
    residual = residual_function(run, ref, free)
    lo = np.log([BOUNDS[q][0] for q in free]) + 1e-6
    hi = np.log([BOUNDS[q][1] for q in free]) - 1e-6
    held = {"amplitude_map": _PAPER_VALUES["amplitude_map"], "c_t": base.c_t,
            "c_n_excess": base.c_n - base.c_t, "mu_n": base.mu_n,
            "lambda_1_ratio": base.lambda_1 / (1 + base.lambda_3),
            "lambda_2_ratio": base.lambda_2 / (1 + base.lambda_3), "turn_drag": TURN_DRAG_START}
    best, evaluations = None, 0
    if starts is None:
        starts = TURN_DRAG_STARTS if "turn_drag" in free else STARTS
    for st in starts:
        x0 = np.log([{**held, **st}[q] for q in free])
        s0 = _mean_speed(run, x0, ref)
        if math.isfinite(s0) and s0 > 0:      # the speed grows as k^2 in eq. (40g)
            x0[0] += (math.log(ref.mean_speed) - math.log(s0)) / 2
        sol = least_squares(residual, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=1.0,
                            diff_step=1e-6, xtol=1e-8, ftol=1e-10, max_nfev=max_evaluations)
        evaluations += sol.nfev + len(x0) * sol.njev
        if best is None or sol.cost < best.cost:
            best = sol
    v = {**held, **dict(zip(free, (float(c) for c in np.exp(best.x))))}
    k, a, b = v["amplitude_map"], v["lambda_1_ratio"], v["lambda_2_ratio"]
    p = _params(base, a, b, v["c_n_excess"], v["mu_n"]).replace(c_t=v["c_t"])
    p = p.replace(c_n=v["c_t"] + v["c_n_excess"])
    kappa = v["turn_drag"] if "turn_drag" in free else turn_drag
    co = run_gait(model, ref.spec, p, k, kappa)
    values = {"amplitude_map": k, "c_t": v["c_t"], "c_n_excess": v["c_n_excess"], "mu_n": v["mu_n"],
              "lambda_1_ratio": a, "turning_gain": b / a, "turn_drag": kappa,
              "power_factor": ref.mean_power / co.mean_power}
    return GaitFit(ref.spec, values, co.mean_speed / ref.mean_speed - 1,
                   heading_error(co.t, co.heading, ref.heading, ref.spec.period), evaluations)


def _mean_speed(run: RunModel, x, ref: Reference) -> float:
    _, v = run(x)
    w = (run.t >= ref.window[0] - 1e-12) & (run.t <= ref.window[1] + 1e-12)
    return float(np.trapezoid(v[w], run.t[w]) / (run.t[w][-1] - run.t[w][0]))
