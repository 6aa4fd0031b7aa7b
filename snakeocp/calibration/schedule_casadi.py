"""A :class:`~.schedule.Schedule` as a CasADi Function of the gait parameters.

The gait optimisation moves alpha, omega and beta, and a schedule's coefficients,
amplitude map and power factor depend on them; so the optimiser needs the
schedule as an expression of its decision variables, with exact derivatives.
:func:`schedule_function` writes the schedule's log-polynomials in SX:

    u_i = 2 (x_i [deg] - lo_i) / (hi_i - lo_i) - 1,    q(u) = exp(sum_j c_j prod_i u_i^e_ji)

(the same normalisation and terms as :meth:`.schedule.Schedule.values`), and
places the coefficients into the control-oriented model's parameter vector as
:meth:`.schedule.Schedule.coefficients` does: ``c_n = c_t + c_n_excess``,
``lambda_1 = lambda_1_ratio (1 + lambda_3)``, ``lambda_2 = turning_gain
lambda_1``, ``lambda_3`` the schedule's; the other entries (mass, link length,
current) come from the parameter vector passed in.
"""

from __future__ import annotations

import math

import casadi as ca

from .schedule import GAIT_PARAMETERS, Schedule

__all__ = ["schedule_function", "SCHEDULED_ENTRIES"]

#: the entries of the control-oriented parameter vector a schedule sets
SCHEDULED_ENTRIES = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3")


def _log_polynomial(poly, u) -> ca.SX:
    """``sum_j c_j prod_i u_i^e_ji`` in SX."""
    total = 0
    for c, exps in zip(poly.coefficients, poly.terms):
        term = ca.SX(c)
        for i, e in enumerate(exps):
            if e:
                term = term * u[i] ** e
        total = total + term
    return total


def schedule_function(schedule: Schedule, pattern: str, param_names) -> ca.Function:
    """``f(gait, p) -> (amplitude_map, joint_amplitude, params, power_factor)`` of the
    schedule for one pattern.

    Inputs: ``gait = [alpha, omega, beta]`` (the complex model's joint amplitude
    [rad], omega [rad/s], beta [rad]) and ``p``, a control-oriented parameter
    vector whose entries outside :data:`SCHEDULED_ENTRIES` are kept. Outputs: the
    map k [m/rad], the control-oriented amplitude ``k alpha`` [m], ``params``, the
    parameter vector ``p`` with the scheduled coefficients (those of straight swimming),
    the power factor (complex-model watts per control-oriented watt) and the turn
    drag kappa (0 when the schedule has none): under an offset phi_0, c_t and c_n
    grow by ``c_t kappa (phi_0/alpha)^2``
    (:func:`~.scheduled_run.turn_drag_expression`).

    Args:
        schedule: the schedule.
        pattern: ``"lateral"`` or ``"eel"``.
        param_names: the model's parameter names (``Model.param_names``).
    """
    param_names = tuple(param_names)
    missing = [n for n in SCHEDULED_ENTRIES if n not in param_names]
    if missing:
        raise ValueError(f"a gait schedule sets {SCHEDULED_ENTRIES}; the model's "
                         f"parameters {param_names} lack {missing}")
    if pattern not in schedule.quantities:
        raise ValueError(f"the schedule has no pattern {pattern!r}")
    gait = ca.SX.sym("gait", 3)
    p = ca.SX.sym("p", len(param_names))
    env = schedule.envelope[pattern]
    u = [2 * (gait[i] * (180.0 / math.pi) - env[name][0]) / (env[name][1] - env[name][0]) - 1
         for i, name in enumerate(GAIT_PARAMETERS)]
    q = {name: ca.exp(_log_polynomial(poly, u))
         for name, poly in schedule.quantities[pattern].items()}
    l3 = schedule.lambda_3
    lambda_1 = q["lambda_1_ratio"] * (1 + l3)
    values = {"c_t": q["c_t"], "c_n": q["c_t"] + q["c_n_excess"], "mu_n": q["mu_n"],
              "lambda_1": lambda_1, "lambda_2": q["turning_gain"] * lambda_1,
              "lambda_3": ca.SX(l3)}
    p_out = ca.vertcat(*[values.get(name, p[i]) for i, name in enumerate(param_names)])
    k = q["amplitude_map"]
    kappa = q.get("turn_drag", ca.SX(0))
    return ca.Function("gait_schedule", [gait, p],
                       [k, k * gait[0], p_out, q["power_factor"], kappa],
                       ["gait", "p"], ["amplitude_map", "joint_amplitude", "params",
                                       "power_factor", "turn_drag"])
