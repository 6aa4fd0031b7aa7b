"""Linearisation of either model from exact CasADi Jacobians.

``linearise(model, x, u, params)`` returns the Jacobians of ``model.ode`` and of
a set of model outputs at an operating point, as a python-control
:class:`control.StateSpace` that carries the model's state, input and output
names. The same graph that simulates the model is differentiated; there is no
second copy of the equations.

An operating point away from rest is usually not an equilibrium (a straight
robot coasting at speed U decelerates under tangential drag). ``balance=True``
linearises the system with a constant generalised force ``f_0`` added to the
dynamics, ``M vdot = b + B u + f_0``, chosen so that the operating point is an
equilibrium (``f_0 = -(b + B u)`` there): for straight swimming it is a tow
force along the body that cancels the tangential drag. Because ``f_0`` is
constant, its only effect on the Jacobian is to remove the term
``d(M^{-1})/dx (b + B u)``.
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np

from ..closedloop import closed_loop_jacobians
from ..control_systems import DEFAULT_OUTPUTS, output_signal_names
from ..models.base import Model

__all__ = ["linearise", "linearise_closed_loop", "finite_difference_jacobian",
           "DEFAULT_OUTPUTS", "REDUCED_OUTPUTS", "output_names"]

#: outputs of a reduced linearisation: those that do not change when the robot is
#: turned or moved (the cyclic coordinates are not states of the reduced system)
REDUCED_OUTPUTS = ("forward_velocity", "joint_coordinates")

def output_names(model: Model, outputs=DEFAULT_OUTPUTS) -> list[str]:
    """Names of the scalar outputs, e.g. ``cm_position_x``, ``phi3``
    (:func:`snakeocp.control_systems.output_signal_names`).

    Args:
        model: the model.
        outputs: names of ``model.outputs``.
    """
    return output_signal_names(model, outputs)


def _point(model: Model, x, u, params):
    x = np.asarray(x, dtype=float).ravel()
    if x.size != model.n_x:
        raise ValueError(f"x must have {model.n_x} entries ({model.name} model), got {x.size}")
    u = np.zeros(model.n_u) if u is None else np.asarray(u, dtype=float).ravel()
    if u.size != model.n_u:
        raise ValueError(f"u must have {model.n_u} entries, got {u.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise ValueError("x and u must be finite")
    return x, u, model.params_vector(params)


def _jacobian_functions(model: Model, outputs, balance: bool):
    return model.cached(("linearise", tuple(outputs), balance),
                        lambda: _build_jacobian_functions(model, outputs, balance))


def _build_jacobian_functions(model: Model, outputs, balance: bool):
    x = ca.SX.sym("x", model.n_x)
    u = ca.SX.sym("u", model.n_u)
    p = ca.SX.sym("p", model.n_p)
    t = ca.SX.sym("t")
    if balance:
        # M vdot = b + B u + f0 with f0 frozen at -(b + B u) of the operating point
        f0 = ca.SX.sym("f0", model.n_q)
        M = model.mass_matrix(x, p)
        rhs = model.bias(x, p) + model.input_matrix(x, p) @ u + f0
        xdot = ca.vertcat(model.kinematics(x, p), ca.solve(M, rhs))
        A = ca.substitute(ca.jacobian(xdot, x), f0,
                          -(model.bias(x, p) + model.input_matrix(x, p) @ u))
        B = ca.jacobian(xdot, u)
    else:
        xdot = model.ode(t, x, u, p)
        A = ca.jacobian(xdot, x)
        B = ca.jacobian(xdot, u)
    outs = model.output_dict(x, u, p)
    y = ca.vertcat(*[ca.vec(outs[o]) for o in outputs])
    C, D = ca.jacobian(y, x), ca.jacobian(y, u)
    return ca.Function("linearisation", [x, u, p], [A, B, C, D],
                       ["x", "u", "p"], ["A", "B", "C", "D"])


def linearise(model: Model, x, u=None, params=None, *, outputs=None,
              balance: bool = False, reduced: bool = False) -> control.StateSpace:
    """Linearise ``model`` at the state ``x`` and input ``u`` (default zero).

    Args:
        model: a :class:`~snakeocp.models.Model`.
        x: operating state, ``model.n_x`` entries (``model.state_names``).
        u: operating input (joint torques or forces), default zero.
        params: coefficients (None: the model's preset).
        outputs: model outputs to report (names of ``model.outputs``); default
            :data:`DEFAULT_OUTPUTS`, or :data:`REDUCED_OUTPUTS` when ``reduced``.
        balance: add the constant generalised force that makes ``(x, u)`` an
            equilibrium (see the module docstring). Without it, ``A`` and ``B``
            are exactly the Jacobians of ``model.ode``.
        reduced: linearise the dynamics of the reduced state (``model.reduce``:
            heading and CM position left out, CM velocity in the heading frame;
            states ``model.reduced_names``), so that the marginal, uncontrollable
            cyclic modes are gone and ``control.lqr`` works on the system as it
            is. Only outputs that do not change when the robot is turned or moved
            can be reported.

    Returns:
        ``control.StateSpace`` with ``A = d xdot/dx``, ``B = d xdot/du``,
        ``C = dy/dx``, ``D = dy/du`` and the model's state and input names (or
        the same for the reduced state ``r``).
    """
    x, u, p = _point(model, x, u, params)
    outputs = _default_outputs(outputs, reduced)
    if reduced:
        x = _standard_point(model, x)
    A, B, C, D = (np.array(M) for M in _jacobian_functions(model, tuple(outputs),
                                                             balance)(x, u, p))
    name = f"{model.name} linearised"
    return _state_space(model, x, p, A, B, C, D, list(model.input_names), outputs, reduced,
                        name)


def linearise_closed_loop(model: Model, x, params=None, *, kp: float = 200.0,
                          kd: float = 50.0, balance: bool = False, outputs=None,
                          reduced: bool = False) -> control.StateSpace:
    """Linearisation with the joint PD (41) on commanded accelerations closed.

    The reference is held constant at the joint coordinates of ``x`` (so ``x``
    is on the reference) and is the input of the returned system: ``B`` maps a
    change of the joint reference ``phi*`` to the state derivative. The outputs
    are those of :func:`linearise` (the same names and rows).

    Args:
        model: a :class:`~snakeocp.models.Model`.
        x: operating state, ``model.n_x`` entries.
        params: coefficients (None: the model's preset).
        kp, kd: the gains of (41).
        balance: add the constant generalised force that makes ``x`` an
            equilibrium (see the module docstring).
        outputs: as for :func:`linearise`; outputs that depend on the actuator
            values (``power``) are refused.
        reduced: as for :func:`linearise`.
    """
    x, u, p = _point(model, x, None, params)
    outputs = _default_outputs(outputs, reduced)
    if reduced:
        x = _standard_point(model, x)
    ref = model.joint_selector @ x[:model.n_q]
    A, B = (np.array(M) for M in
            closed_loop_jacobians(model, balance)(x, ref, [kp, kd], p))
    jac = _jacobian_functions(model, tuple(outputs), balance)
    _, _, C, _ = (np.array(M) for M in jac(x, u, p))
    if jac.sparsity_out("D").nnz() > 0:
        raise ValueError(f"outputs {list(outputs)}: a closed-loop linearisation reports "
                         "only outputs of the state (power depends on the actuator values)")
    inputs = [f"{n}_ref" for n in model.joint_names]
    return _state_space(model, x, p, A, B, C, np.zeros((C.shape[0], model.n_u)), inputs,
                        outputs, reduced, f"{model.name} closed loop linearised")


def _default_outputs(outputs, reduced: bool) -> tuple[str, ...]:
    if outputs is None:
        return REDUCED_OUTPUTS if reduced else DEFAULT_OUTPUTS
    return tuple(outputs)


def _standard_point(model: Model, x: np.ndarray) -> np.ndarray:
    """``x`` turned and moved to heading 0 at the origin (the same reduced state)."""
    r, _, _ = model.reduce(x)
    return np.array(model.lift(r)).ravel()


def _state_space(model, x, p, A, B, C, D, inputs, outputs, reduced, name):
    if not reduced:
        return control.ss(A, B, C, D, states=list(model.state_names), inputs=inputs,
                          outputs=output_names(model, outputs), name=name)
    A, B, C = _reduce_linearisation(model, x, p, A, B, C, outputs)
    return control.ss(A, B, C, D, states=model.reduced_names, inputs=inputs,
                      outputs=output_names(model, outputs), name=f"{name}, reduced")


def _reduce_linearisation(model, x, p, A, B, C, outputs):
    """``(A_r, B_r, C_r)`` of the reduced state ``r = reduce(x)`` at a point ``x``
    with heading 0 at the origin (``x = lift(r)``).

    With ``R = dr/dx`` and ``L = d lift/dr``, ``r' = R(x) f(x, u)`` gives
    ``A_r = (H + R A) L``, ``B_r = R B``, ``C_r = C L``, where ``H = d(R w)/dx``
    at ``w = f``. ``R`` depends on ``x`` only through the heading (the world-frame
    CM velocity is turned by it) and ``L`` has no heading component, so only the
    heading rate of ``w`` contributes to ``H L``: ``w = [kinematics; 0]`` is exact
    for the open and the closed loop alike.
    """
    r = np.array(model.reduce(x)[0]).ravel()
    w = np.concatenate([np.array(model.kinematics(x, p)).ravel(), np.zeros(model.n_q)])
    R, L, H, G = (np.array(M) for M in _reduction_function(model)(x, r, w))
    moving = np.abs(C @ G).max(axis=1, initial=0.0) > 1e-9 * max(1.0, np.abs(C).max())
    if np.any(moving):
        bad = [n for n, m in zip(output_names(model, outputs), moving) if m]
        raise ValueError(f"outputs {bad} change when the robot is turned or moved: a "
                         f"reduced linearisation can report only outputs such as "
                         f"{list(REDUCED_OUTPUTS)}")
    return (H + R @ A) @ L, R @ B, C @ L


def _reduction_function(model: Model) -> ca.Function:
    """``(x, r, w) -> (R, L, H, G)``: ``R = dr/dx``, ``L = d lift(r)/dr``,
    ``H = d(R w)/dx``, ``G = d lift(r, psi, p)/d(psi, p)`` at ``psi = 0, p = 0``."""
    def build():
        x = ca.SX.sym("x", model.n_x)
        w = ca.SX.sym("w", model.n_x)
        r = ca.SX.sym("r", model.n_reduced)
        g = ca.SX.sym("g", 3)                       # heading, p_x, p_y
        r_of_x = model.reduce(x)[0]
        R = ca.jacobian(r_of_x, x)
        H = ca.jacobian(ca.jtimes(r_of_x, x, w), x)
        lifted = model.lift(r, g[0], (g[1], g[2]))
        L = ca.substitute(ca.jacobian(lifted, r), g, ca.DM.zeros(3))
        G = ca.substitute(ca.jacobian(lifted, g), g, ca.DM.zeros(3))
        return ca.Function("reduction", [x, r, w], [R, L, H, G], ["x", "r", "w"],
                           ["R", "L", "H", "G"])
    return model.cached(("reduction_jacobians",), build)


def finite_difference_jacobian(fun, x0, step: float = 1e-6, *,
                               relative: bool = True) -> np.ndarray:
    """Central finite-difference Jacobian of ``fun`` (array -> array) at ``x0``.

    Steps are relative, ``h_j = step * max(1, |x0_j|)``, or ``h_j = step``.

    Args:
        fun: the function, array -> array.
        x0: the point.
        step: the step (relative unless ``relative`` is False).
        relative: scale the step with ``max(1, |x0_j|)``.
    """
    x0 = np.asarray(x0, dtype=float).ravel()
    columns = []
    for j in range(x0.size):
        h = step * max(1.0, abs(x0[j])) if relative else step
        e = np.zeros_like(x0)
        e[j] = h
        columns.append((np.asarray(fun(x0 + e), dtype=float).ravel()
                        - np.asarray(fun(x0 - e), dtype=float).ravel()) / (2 * h))
    return np.column_stack(columns)
