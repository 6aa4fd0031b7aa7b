"""Initial guesses of the gait NLP: a simulated periodic orbit or a previous solution."""

from __future__ import annotations

import math

import numpy as np

from ..gaits import Gait, JointPD, gait_parameter_vector
from ..scenarios import PAPER_AMPLITUDE
from ..closedloop import closed_loop_functions
from ..simulate import simulate
from .problem import GaitProblem
from .transcription import TranscribedNLP

__all__ = ["default_initial_gait", "periodic_warm_start", "initial_decision"]


def default_initial_gait(problem: GaitProblem) -> Gait:
    """The paper's gait (omega 120 deg/s, beta 40 deg, Fig. 5/6 amplitude), moved
    inside the problem's bounds (with a schedule, in the decision's units: alpha the
    complex model's 13.9 deg).

    Args:
        problem: the :class:`GaitProblem` whose bounds the gait must meet.
    """
    pattern = "lateral" if problem.pattern == "free" else problem.pattern
    a_lo, a_hi = problem.alpha_bounds() if problem.parametric else (0.0, math.inf)
    # with a schedule the decision alpha is the complex model's joint angle
    name = "complex" if problem.schedule is not None else problem.model.name
    alpha = PAPER_AMPLITUDE.get(name, 0.05)
    if problem.max_amplitude is not None:
        w = GaitProblem(problem.model, pattern=pattern).amplitude_weights().max()
        alpha = min(alpha, 0.9 * problem.max_amplitude / w)
    alpha = min(max(alpha, a_lo), a_hi)
    if problem.parametric:
        _, (w_lo, w_hi), (b_lo, b_hi) = problem.gait_bounds()
    else:
        (w_lo, w_hi), (b_lo, b_hi) = problem.frequency_bounds, problem.phase_bounds
    omega = min(max(math.radians(120.0), w_lo), w_hi)
    beta = min(max(math.radians(40.0), b_lo), b_hi)
    return Gait(pattern, alpha, omega, beta)


def _warm_controller(problem: GaitProblem) -> JointPD:
    """The PD law the warm-start orbit is simulated under."""
    return problem.controller if problem.controller.kind == "acceleration" else JointPD()


def periodic_warm_start(problem: GaitProblem, gait: Gait, periods: int = 12,
                        samples_per_period: int = 400, params=None):
    """Simulate ``periods`` periods of ``gait`` from rest and return the last one,
    anchored (heading and CM position zero at its start), as (t, x) with t from 0
    to the period.

    Args:
        problem: the :class:`GaitProblem` (model, coefficients, PD gains).
        gait: the sinusoidal gait to simulate.
        periods: periods simulated from rest.
        samples_per_period: output samples per period.
        params: the model's parameter vector (None: the problem's).
    """
    T = gait.period
    k = samples_per_period
    timepts = np.linspace(0.0, periods * T, periods * k + 1)
    traj = simulate(problem.model, gait, _warm_controller(problem), solver="idas",
                    timepts=timepts,
                    params=problem.params_vector if params is None else params,
                    rtol=1e-8, atol=1e-8)
    X = traj.x[-(k + 1):]
    return np.linspace(0.0, T, k + 1), problem.model.anchor(X)


def _from_solution(nlp: TranscribedNLP, problem: GaitProblem, warm_start) -> np.ndarray:
    """A previous solution on any grid: its refined samples, the actuators
    recomputed from its joint accelerations by the computed torque."""
    model = problem.model
    T = warm_start.period
    ref = warm_start.refined
    gait = warm_start.gait or default_initial_gait(problem)
    alpha = gait.amplitude
    if problem.schedule is not None:       # the decision: the complex-model angle
        alpha = (warm_start.schedule["alpha_rad"] if warm_start.schedule is not None
                 else default_initial_gait(problem).amplitude)
    gp = [alpha, 2 * math.pi / T, gait.phase_shift]
    p = problem.scheduled(gp)["params"] if problem.parametric else problem.params_vector

    def state_at(tau):
        return warm_start.sample_state(np.atleast_1d(tau) * T)

    def vdot_u_at(tau):
        t = np.atleast_1d(tau) * T
        acc = np.stack([np.interp(t, ref.t, ref.joint_accelerations[:, i])
                        for i in range(model.n_u)], axis=1)
        vd, uu = [], []
        for xk, ak in zip(state_at(tau), acc):
            a, b = model.computed_torque(xk, ak, p)
            vd.append(np.array(a).ravel())
            uu.append(np.array(b).ravel())
        return np.array(vd), np.array(uu)

    return nlp.initial_guess(state_at, vdot_u_at, gp, T)


def _from_gait(nlp: TranscribedNLP, problem: GaitProblem, gait: Gait) -> np.ndarray:
    """The simulated periodic orbit of ``gait``, the accelerations and actuators
    from the closed loop along it."""
    model = problem.model
    T = gait.period
    gp = [gait.amplitude, gait.frequency, gait.phase_shift]
    if problem.schedule is not None:     # gait in the decision's units (complex angle)
        sch = problem.scheduled(gp)
        p = sch["params"]
        gait = Gait(gait.pattern, sch["amplitude"], gait.frequency, gait.phase_shift)
    else:
        p = problem.params_vector
    ts, Xs = periodic_warm_start(problem, gait, params=p)

    def state_at(tau):
        return np.stack([np.interp(np.atleast_1d(tau) * T, ts, Xs[:, i])
                         for i in range(model.n_x)], axis=1)

    gvec = gait_parameter_vector(gait, _warm_controller(problem), model.n_links, 0.0)
    fns = closed_loop_functions(model, "acceleration")

    def vdot_u_at(tau):
        vd, uu = [], []
        for tk, xk in zip(np.atleast_1d(tau) * T, state_at(tau)):
            a, b = fns["vdot_u"](tk, xk, gvec, p)
            vd.append(np.array(a).ravel())
            uu.append(np.array(b).ravel())
        return np.array(vd), np.array(uu)

    return nlp.initial_guess(state_at, vdot_u_at, gp, T)


def initial_decision(nlp: TranscribedNLP, problem: GaitProblem, initial_gait=None,
                     warm_start=None) -> np.ndarray:
    """The NLP's initial decision vector.

    Args:
        nlp: the :class:`~snakeocp.ocp.transcription.TranscribedNLP`.
        problem: its problem.
        initial_gait: a sinusoidal gait whose simulated orbit is the start (default
            :func:`default_initial_gait`; with a schedule its amplitude is the
            complex model's joint angle [rad]).
        warm_start: a previous :class:`GaitSolution` to start from instead.
    """
    if warm_start is not None:
        return _from_solution(nlp, problem, warm_start)
    return _from_gait(nlp, problem, initial_gait or default_initial_gait(problem))
