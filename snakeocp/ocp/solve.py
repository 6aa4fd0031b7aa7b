"""Solve a :class:`GaitProblem` with IPOPT: :func:`solve_gait`.

The NLP is built by :mod:`snakeocp.ocp.transcription` (what is transcribed and
how), its derivatives by :mod:`snakeocp.ocp.derivatives`, its initial guess by
:mod:`snakeocp.ocp.warm_start`; the result is re-simulated by
:mod:`snakeocp.ocp.resimulate`. This module runs IPOPT through the package's
NLP driver (:func:`snakeocp.nlp.solve_nlp`: options, iterate recorder, kept
iterate, status words) with the gait OCP's tuned settings
(:class:`~snakeocp.ocp.SolverOptions`) and says in the gait's terms what a
failed solve missed.
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from ..gaits import Gait
from ..nlp import NlpOutcome, solve_nlp
from ..params import check_integer
from ..status import RAISE_ON_FAILURE, SolveFailure, Status, check_result
from ._blas import blas_threads
from .collocation import DirectCollocation
from .derivatives import StructuredDerivatives
from .options import SolverOptions
from .problem import GaitProblem
from .resimulate import resimulate
from .sampling import constraint_violations, solution_grids
from .solution import GaitSolution, Resimulation
from .transcription import TranscribedNLP, objective_expression
from .warm_start import initial_decision

__all__ = ["solve_gait"]


def _failure_words(problem: GaitProblem, outcome: NlpOutcome, sol: dict) -> str:
    """The driver's words for a failed solve, with what the kept iterate misses."""
    hints = []
    U, P = sol["mean_forward_velocity"], sol["power_for_limits"]
    if outcome.status is Status.INFEASIBLE:
        hints.append("no nearby periodic gait meets all the limits together")
    if problem.speed is not None and U < problem.speed * (1 - 1e-6):
        hints.append(f"mean forward velocity {U:.5g} m/s below the required "
                     f"{problem.speed:.5g} m/s")
    if problem.power_budget is not None and P > problem.power_budget * (1 + 1e-6):
        hints.append(f"mean power {P:.5g} W above the budget {problem.power_budget:.5g} W")
    bad = {k: v for k, v in sol["violations"].items() if v > 1e-6}
    if bad:
        worst = max(bad, key=bad.get)
        hints.append(f"largest constraint violation {bad[worst]:.3g} in '{worst}'")
    text = outcome.message
    if hints:
        text += f"; at the {outcome.kept}: " + "; ".join(hints)
    return text + ". The fields hold that iterate, which is not a converged optimum."


def _scaled_objective(nlp: TranscribedNLP, problem: GaitProblem, options: SolverOptions,
                      w0: np.ndarray):
    """The objective in units of the warm start's speed and power, plus the
    free-form smoothing penalty."""
    U0, P0, Pa0, _, _ = (np.array(z).ravel() for z in nlp.report(w0))
    u_scale = max(abs(float(U0[0])), 1e-3) * options.objective_scale
    P_warm = float(P0[0] if problem.power == "signed" else Pa0[0])
    p_scale = max(abs(P_warm), 1e-6) * options.objective_scale
    J = objective_expression(nlp, problem.objective, u_scale, p_scale)
    if not problem.parametric and problem.smoothing > 0:
        S = ca.DM(problem.model.joint_selector)
        acc = S @ nlp.sym["Vc"]                                   # nu x K d
        jumps = ca.horzcat(acc[:, 1:] - acc[:, :-1], acc[:, :1] - acc[:, -1:])
        a0 = problem.model.joint_selector @ nlp.unpack(w0)["Vc"]
        a_ref2 = max(float(np.mean(np.sum(a0**2, axis=0))), 1e-12)
        J = J + problem.smoothing * ca.sumsqr(jumps) / (acc.shape[1] * a_ref2)
    return J


def _run_ipopt(nlp: TranscribedNLP, J, options: SolverOptions, w0: np.ndarray,
               cpu: dict, refine: int = 0) -> NlpOutcome:
    """Solve the NLP with the package's driver (:func:`snakeocp.nlp.solve_nlp`) from
    ``w0``, with the structured derivatives unless ``options`` asks for CasADi's;
    the outcome holds the kept iterate (solution, else best feasible, else least
    violation); the solution of the iterate kept so far is offered for a hard stop."""
    c0 = time.process_time()
    casadi_options = options.casadi_options()
    if options.derivatives == "structured":
        casadi_options.update(StructuredDerivatives(nlp, J).options())
    derivatives_cpu = time.process_time() - c0
    with blas_threads(options.blas_threads):
        out = solve_nlp({"x": nlp.w, "f": J, "g": nlp.g}, w0, options=options.nlp_options(),
                        lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg,
                        casadi_options=casadi_options, name="gait_ocp",
                        partial=lambda out: _solution(nlp, out, refine, dict(cpu)))
    cpu["build_solver"] = derivatives_cpu + out.cpu_time["build_solver"]
    cpu["solve"] = out.cpu_time["solve"]
    return out


def _solution(nlp: TranscribedNLP, outcome: NlpOutcome, refine: int,
              cpu: dict) -> GaitSolution:
    """The :class:`GaitSolution` of the kept iterate of an IPOPT run."""
    problem, tr = nlp.problem, nlp.tr
    w, status, iters = outcome.x, outcome.status, outcome.iterations
    U, P, Pa, T, gval = (np.array(z).ravel() for z in nlp.report(w))
    U, P, Pa, T = float(U[0]), float(P[0]), float(Pa[0]), float(T[0])
    parts = nlp.unpack(w)
    scheduled = problem.scheduled(parts["gp"][:, 0]) if problem.parametric else None
    grid, refined = solution_grids(nlp, parts, T, refine,
                                   params=None if scheduled is None else scheduled["params"])
    viol = constraint_violations(nlp, gval, w)
    P_lim = P if problem.power == "signed" else Pa
    if status.ok:
        message = (f"optimal gait found: IPOPT {outcome.return_status} after {iters} "
                   f"iterations")
    else:
        info = {"mean_forward_velocity": U, "power_for_limits": P_lim, "violations": viol}
        message = _failure_words(problem, outcome, info)
    alpha = omega = beta = schedule = None
    if problem.parametric:
        alpha, omega, beta = (float(v) for v in parts["gp"][:, 0])
        if problem.schedule is not None:
            schedule = _schedule_point(problem, alpha, scheduled, P, Pa)
            alpha = scheduled["amplitude"]
    return GaitSolution(
        problem=problem, transcription=tr, status=status,
        solver_status=outcome.return_status,
        iterations=iters, message=message, alpha=alpha, omega=omega, beta=beta,
        period=T, mean_forward_velocity=U, mean_power=P, mean_absolute_power=Pa,
        cost_of_transport=P_lim / U if U != 0 else math.inf,
        max_abs_actuator=float(np.max(np.abs(grid.u[:-1]))) if grid.u.size else 0.0,
        max_abs_joint=float(np.max(np.abs(refined.joint_coordinates))),
        heading_change=float(grid.heading[-1] - grid.heading[0]),
        constraint_violation=float(max(viol.values())), violations=viol,
        grid=grid, refined=refined, objective=outcome.f, iterate=outcome.kept,
        state_names=problem.model.state_names, cpu_time=cpu, decision=w,
        schedule=schedule)


def _schedule_point(problem: GaitProblem, alpha: float, scheduled: dict, P: float,
                    Pa: float) -> dict:
    """The solution's ``schedule`` entry: the complex-model gait the optimum stands
    for and what the schedule gives there."""
    model = problem.model
    names = model.param_names
    coeffs = {n: float(v) for n, v in zip(names, scheduled["params"])
              if n in ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3")}
    f = scheduled["power_factor"]
    return {"alpha_rad": alpha, "alpha_deg": math.degrees(alpha),
            "amplitude_map_m_per_rad": scheduled["amplitude_map"],
            "joint_amplitude_m": scheduled["amplitude"], "power_factor": f,
            "coefficients": coeffs, "params": [float(v) for v in scheduled["params"]],
            "mean_power_control_oriented": P / f,
            "mean_absolute_power_control_oriented": Pa / f}


def _solve_once(problem: GaitProblem, tr: DirectCollocation, options: SolverOptions,
                initial_gait, warm_start, refine: int) -> GaitSolution:
    """Transcribe, start, solve: the solution of the kept iterate, whatever IPOPT's
    outcome (no fallback, no re-simulation)."""
    cpu = {}
    c0 = time.process_time()
    nlp = tr.transcribe(problem)
    w0 = initial_decision(nlp, problem, initial_gait, warm_start)
    cpu["warm_start_and_build"] = time.process_time() - c0
    J = _scaled_objective(nlp, problem, options, w0)
    return _solution(nlp, _run_ipopt(nlp, J, options, w0, cpu, refine), refine, cpu)


def _with_closest_feasible(sol: GaitSolution, best: GaitSolution) -> GaitSolution:
    """``sol`` (a failure at a required speed) with ``best``, the fastest gait under
    the remaining limits, which says how far the required speed is from reach and
    is a valid gait to keep."""
    problem = sol.problem
    message = sol.message
    if best.success:
        limits = [name for name, val in (("power budget", problem.power_budget),
                                         ("actuator bound", problem.max_actuator),
                                         ("amplitude bound", problem.max_amplitude))
                  if val is not None]
        message += (f" The fastest gait under the {', '.join(limits) or 'bounds'} reaches "
                    f"{best.mean_forward_velocity:.5g} m/s (mean power "
                    f"{best.mean_power:.5g} W), so the required {problem.speed:.5g} m/s "
                    f"is out of reach; that gait is kept in closest_feasible.")
    return dataclasses.replace(sol, closest_feasible=best, message=message)


def _resimulated(sol: GaitSolution) -> GaitSolution:
    c0 = time.process_time()
    try:
        rs = resimulate(sol)
    except Exception as err:          # keep the solution; say what went wrong
        nan = math.nan
        rs = Resimulation(None, nan, nan, nan, nan, nan, nan, nan,
                          status=Status.INTEGRATOR_FAILED,
                          message=f"re-simulation failed: {err}")
    cpu = {**sol.cpu_time, "resimulate": time.process_time() - c0}
    return dataclasses.replace(sol, resimulation=rs, cpu_time=cpu)


def solve_gait(problem: GaitProblem, transcription: DirectCollocation | None = None,
               options: SolverOptions | None = None, *, initial_gait: Gait | None = None,
               warm_start: GaitSolution | None = None, resimulate_solution: bool = True,
               refine: int = 10, raise_on_failure: bool = RAISE_ON_FAILURE) -> GaitSolution:
    """Solve ``problem`` by direct collocation with IPOPT (exact Hessian).

    Args:
        problem: the :class:`GaitProblem`.
        transcription: :class:`DirectCollocation` (default 20 intervals, degree 3,
            Radau).
        options: :class:`SolverOptions`.
        initial_gait: the sinusoidal gait whose simulated periodic orbit is the
            warm start (default: the paper's gait moved inside the bounds).
        warm_start: a previous :class:`GaitSolution` to start from instead (any
            grid, parametric or free-form).
        resimulate_solution: re-simulate the result with IDAS and compare.
        refine: samples per interval of the refined grid.
        raise_on_failure: raise :class:`~snakeocp.status.SolveFailure` (carrying the
            solution in ``result``) when IPOPT does not converge; default
            :data:`snakeocp.status.RAISE_ON_FAILURE`.
    Returns:
        a :class:`GaitSolution`. When IPOPT did not converge (and
        ``raise_on_failure`` is false) ``status`` is not ``Status.SUCCESS``,
        ``message`` says why and the fields hold the best iterate visited
        (``iterate`` says which: lowest objective among the feasible ones, else
        least violation); when a required speed was given, ``closest_feasible``
        holds the fastest gait under the other limits.
    """
    for name, value, kind in (("problem", problem, GaitProblem),
                              ("transcription", transcription, DirectCollocation),
                              ("options", options, SolverOptions),
                              ("initial_gait", initial_gait, Gait),
                              ("warm_start", warm_start, GaitSolution)):
        if not (isinstance(value, kind) or (value is None and name != "problem")):
            raise TypeError(f"{name} must be a {kind.__name__}"
                            + ("" if name == "problem" else " or None")
                            + f", got {type(value).__name__} {value!r}")
    tr = transcription or DirectCollocation()
    options = options or SolverOptions()
    check_integer("refine", refine)
    if isinstance(refine, bool) or int(refine) != refine or refine < 1:
        raise ValueError(f"refine must be an integer >= 1, got {refine!r}")
    sol = _solve_once(problem, tr, options, initial_gait, warm_start, refine)
    if not sol.success and problem.speed is not None:
        relaxed = dataclasses.replace(problem, objective="speed", speed=None)
        best = _solve_once(relaxed, tr, options, initial_gait, warm_start, refine)
        sol = _with_closest_feasible(sol, best)
    if resimulate_solution:
        sol = _resimulated(sol)
    return check_result(sol, raise_on_failure, SolveFailure)
