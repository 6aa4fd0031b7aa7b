"""The closed loop with an outer-loop controller that sets the gait's offset.

An *outer law* (guidance and heading control, :mod:`snakeocp.guidance`) turns the
robot by choosing the joint offset ``phi_0`` of the gait from the state and its
own states ``xi`` (an integrator, a filter). It is written as CasADi expressions
and appended to the joint PD closed loop of :mod:`snakeocp.closedloop.pd`, so the
augmented state ::

    y = [x; xi]

is integrated by IDAS as one DAE, and its sensitivities (shooting, Floquet
multipliers, linearisation) go through the law as well::

    xdot  = [kinematics(x, p); vdot]
    xidot = f_xi(t, x, xi, w, p)                       (the law's own states)
    0     = [residual(x, vdot, u, p); S vdot - ubar]   ubar: eq. (41) with
                                                       phi_0 = h(t, x, xi, w, p)

The joint PD is :func:`snakeocp.closedloop.pd.pd_command` with the gait
parameter vector ``g`` whose ``phi_0`` entry (and, if the law sets it, the
amplitude) is replaced by the law's expression; nothing of (41) is written
twice.

The law interface (duck-typed; :class:`snakeocp.guidance.LineOfSight` is one)::

    law.state_names : tuple[str, ...]        names of xi (may be empty)
    law.param_names : tuple[str, ...]        names of w, its numeric parameters
    law.structure   : hashable               what the graph depends on (the
                                             integrator is cached under it)
    law.expressions(model, t, x, xi, w, p) -> dict with
        "joint_offset": phi_0 in the model's joint unit (CasADi scalar),
        "state_derivative": xidot (CasADi column, len(state_names)),
        "amplitude" (optional): alpha in the joint unit, replacing the gait's,
        "coefficients" (optional): the coefficient vector the robot's dynamics
            use (an expression of the same size as p, e.g. a drag coefficient
            that depends on the offset); the law's own expressions see p,
        "signals" (optional): {name: scalar expression} to sample along a run.

Numbers that change from run to run (gains, the path segment) belong in ``w``,
so that one integrator serves them all.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np

from .. import compiled
from ..models.base import Model
from .pd import commanded_acceleration_dae, loop_symbols, pd_command, realised_motion

__all__ = ["outer_loop_functions", "outer_segment_integrator", "outer_integrator_inputs",
           "outer_loop_symbols"]


def outer_loop_symbols(model: Model, law):
    """Fresh symbols ``(t, x, xi, g, w, p)`` of the outer closed loop.

    Args:
        model: the model.
        law: the outer law (its ``state_names`` and ``param_names`` size ``xi``, ``w``).
    """
    x, g, p = loop_symbols(model)
    return (ca.SX.sym("t"), x, ca.SX.sym("xi", len(law.state_names)), g,
            ca.SX.sym("w", len(law.param_names)), p)


def _law_terms(model: Model, law, kind: str, t, x, xi, g, w, p):
    """``(ubar or u, xidot, phi_0, signals, p_robot)``: the law substituted into the
    PD, and the coefficients of the robot's dynamics (``p`` unless the law sets them)."""
    terms = law.expressions(model, t, x, xi, w, p)
    phi0 = terms["joint_offset"]
    alpha = terms.get("amplitude", g[0])
    g_law = ca.vertcat(alpha, g[1:3], phi0, g[4:])
    command = pd_command(model, kind, t, x, g_law)
    xidot = terms["state_derivative"]
    if xidot.shape[0] != len(law.state_names):
        raise ValueError(f"the law's state_derivative has {xidot.shape[0]} entries but "
                         f"it names {len(law.state_names)} states {law.state_names}")
    p_robot = terms.get("coefficients", p)
    if p_robot.shape != p.shape:
        raise ValueError(f"the law's coefficients have shape {p_robot.shape}, the model's "
                         f"{p.shape}")
    return command, xidot, phi0, dict(terms.get("signals", {})), p_robot


def outer_loop_functions(model: Model, law, kind: str = "acceleration") -> dict:
    """CasADi Functions of ``(t, y, g, w, p)`` for the outer closed loop.

    ``ydot`` (explicit ODE of ``y = [x; xi]``), ``vdot_u`` (accelerations and
    actuator values), ``u`` and ``signals`` (``joint_offset`` and the law's
    signals, one named output each). Cached on the model under the law's
    ``structure``.

    Args:
        model: the model.
        law: the outer law (see the module docstring).
        kind: the joint PD, ``"acceleration"`` (41) or ``"torque"``.
    """
    return model.cached(("outer_loop", kind, law.structure),
                        lambda: _build_outer_functions(model, law, kind))


def _build_outer_functions(model: Model, law, kind: str) -> dict:
    t, x, xi, g, w, p = outer_loop_symbols(model, law)
    command, xidot, phi0, signals, p_robot = _law_terms(model, law, kind, t, x, xi, g, w, p)
    vdot, u = realised_motion(model, kind, t, x, command, p_robot)
    y = ca.vertcat(x, xi)
    args, names = [t, y, g, w, p], ["t", "y", "g", "w", "p"]
    ydot = ca.vertcat(model.kinematics(x, p_robot), vdot, xidot)
    sig_names = ["joint_offset", *signals]
    return {
        "ydot": ca.Function("outer_closed_loop", args, [ydot], names, ["ydot"]),
        "vdot_u": ca.Function("outer_vdot_u", args, [vdot, u], names, ["vdot", "u"]),
        "u": ca.Function("outer_actuator", args, [u], names, ["u"]),
        "signals": ca.Function("outer_signals", args, [phi0, *signals.values()], names,
                               sig_names),
    }


def outer_segment_integrator(model: Model, law, kind: str, grid: tuple[float, ...],
                             rtol: float, atol: float, max_steps: int, *,
                             sensitivities: bool = False, calc_ic: bool = True) -> ca.Function:
    """IDAS integrator of the outer closed loop over ``[t_a, t_a + duration]``.

    Normalised time ``tau in [0, 1]``, parameter vector ``[p; g; w; t_a;
    duration]``, differential state ``y = [x; xi]``, algebraic ``z = [vdot; u]``
    (``vdot`` under the torque PD); returns ``y`` at the ``tau`` of ``grid``.
    Start it with :func:`outer_integrator_inputs`.

    Args:
        model: the model.
        law: the outer law.
        kind: ``"acceleration"`` or ``"torque"``.
        grid: output points in normalised time, increasing, in (0, 1].
        rtol, atol: IDAS tolerances.
        max_steps: most steps per output interval.
        sensitivities: build it on CasADi's virtual machine so that forward
            sensitivities (which need derivatives of the DAE's Jacobian) work;
            otherwise its right-hand side is compiled C where compilation is on
            (:func:`snakeocp.compiled.integrator`).
        calc_ic: let IDAS correct ``z0`` (IDACalcIC) before integrating; False
            trusts the consistent ``z0`` of :func:`outer_integrator_inputs`.
    """
    key: tuple = ("outer_integrator", kind, law.structure, grid, rtol, atol, max_steps,
                  sensitivities) + (() if calc_ic else ("no_calc_ic",))
    return model.cached(key, lambda: _new_outer_integrator(model, law, kind, grid, rtol,
                                                           atol, max_steps, sensitivities,
                                                           calc_ic))


def _new_outer_integrator(model, law, kind, grid, rtol, atol, max_steps,
                          sensitivities, calc_ic=True) -> ca.Function:
    tau = ca.SX.sym("tau")
    _, x, xi, g, w, p = outer_loop_symbols(model, law)
    seg = ca.SX.sym("seg", 2)                       # [t_start, duration]
    t = seg[0] + tau * seg[1]
    command, xidot, _, _, p_robot = _law_terms(model, law, kind, t, x, xi, g, w, p)
    if kind == "acceleration":
        dae = commanded_acceleration_dae(model, x, p_robot, command, time_scale=seg[1])
    else:
        vdot = ca.SX.sym("z", model.n_q)
        dae = {"x": x, "z": vdot,
               "ode": seg[1] * ca.vertcat(model.kinematics(x, p_robot), vdot),
               "alg": model.residual(x, vdot, command, p_robot)}
    dae["x"] = ca.vertcat(x, xi)
    dae["ode"] = ca.vertcat(dae["ode"], seg[1] * xidot)
    dae.update(p=ca.vertcat(p, g, w, seg), t=tau)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_steps,
            "calc_ic": bool(calc_ic), "suppress_algebraic": True}
    name = re.sub(r"[\W_]+", "_", f"{model.name}_outer_{kind}_{law.structure}").strip("_")
    if sensitivities:
        return ca.integrator(name, "idas", dae, 0.0, list(grid), opts)
    return compiled.integrator(name, "idas", dae, 0.0, list(grid), opts)


def outer_integrator_inputs(model: Model, law, kind: str, y, g, w, p, t_start: float,
                            duration: float) -> dict:
    """Inputs of an :func:`outer_segment_integrator`, with consistent ``z0``.

    Args:
        model: the model.
        law: the outer law.
        kind: ``"acceleration"`` or ``"torque"``.
        y: ``[x; xi]`` at ``t_start``.
        g: the gait parameter vector (its phi_0 entry is not used).
        w: the law's numeric parameters.
        p: the coefficient vector.
        t_start: start of the segment [s].
        duration: its length [s].
    """
    fns = outer_loop_functions(model, law, kind)
    vdot0, u0 = (np.array(a).ravel() for a in fns["vdot_u"](t_start, y, g, w, p))
    z0 = np.concatenate([vdot0, u0]) if kind == "acceleration" else vdot0
    return {"x0": y, "z0": z0, "p": np.concatenate([p, g, w, [t_start, duration]])}
