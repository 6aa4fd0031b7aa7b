"""The joint PD closed loop of the paper, eq. (41), in its two forms.

Under the PD law on commanded joint accelerations (``kind="acceleration"``)::

    ubar = phi*'' + k_d (phi*' - phi') + k_p (phi* - phi)          (41)

the actuators realise ``S vdot = ubar`` exactly (partial feedback
linearisation, :attr:`Model.computed_torque`). Under the torque PD
(``kind="torque"``) ``u = k_p (phi* - phi) + k_d (phi*' - phi')`` drives the
joints directly. The closed loop is written here once, in two forms:

* **explicit ODE**: ``xdot = [kinematics(x); vdot]`` with
  ``(vdot, u) = computed_torque(x, ubar, p)`` (or ``model.ode`` under the
  torque PD): for CVODES, linearisation and anything that wants ``f(t, x)``;
* **IDAS DAE** in residual form, differential states ``x`` and algebraic
  ``z = [vdot; u]`` (``z = vdot`` under the torque PD)::

      xdot = [kinematics(x, p); vdot]
      0    = [residual(x, vdot, u, p); S vdot - ubar]            (index 1)

The gait enters as the parameter vector ``g``
(:func:`snakeocp.gaits.gait_parameter_vector`), so one integrator serves every
gait, gain and coefficient set.

How the other layers use it:

* :func:`snakeocp.simulate.simulate` integrates segments with
  :func:`segment_integrator` (IDAS or CVODES) started by
  :func:`integrator_inputs`, and samples the actuator values with
  :func:`closed_loop_functions`;
* :mod:`snakeocp.analysis.periodic` builds its period map from the same
  :func:`segment_integrator`; :mod:`snakeocp.analysis.linearise` linearises the
  DAE residual (:func:`closed_loop_jacobians`);
* free-form re-simulation of an optimal gait (``ocp``) commands joint
  accelerations that are not a PD law but a collocation polynomial ``a(tau)``:
  build the same DAE with :func:`commanded_acceleration_dae`, e.g.::

      x, p = ca.SX.sym("x", model.n_x), ca.SX.sym("p", model.n_p)
      dae = commanded_acceleration_dae(model, x, p, a_tau, time_scale=duration)
      dae.update(p=ca.vertcat(p, ca.vec(A), duration), t=tau)
      F = ca.integrator("freeform", "idas", dae, 0.0, grid, options)

  (``dae`` holds ``x``, ``z``, ``ode`` and ``alg``; the graph is the one the
  re-simulation builds today, so its numbers stay bit-identical);
* calibration's joint motion is the motion this closed loop imposes exactly:
  under (41) the tracking error ``e = phi* - phi`` obeys
  ``e'' + k_d e' + k_p e = 0`` whatever the fluid does, so the joints can be
  propagated in closed form and only the non-joint states need integrating
  (calibration's reduced vector field, ``closedloop/reduced.py``); a test of it
  should compare with the joint coordinates of :func:`closed_loop_functions`'s
  ``xdot`` integrated from the same state.
"""

from __future__ import annotations

from typing import cast

import casadi as ca
import numpy as np

from .. import compiled
from ..gaits import N_GAIT_PARAMS, Gait, JointPD, gait_parameter_vector, symbolic_reference
from ..models._store import graph_identity
from ..models.base import Model

__all__ = ["CONTROLLER_KINDS", "SOLVERS", "closed_loop_functions", "closed_loop_jacobians",
           "commanded_acceleration_dae", "gait_parameter_matrix", "integrator_inputs",
           "loop_symbols", "pd_command", "realised_motion", "segment_integrator"]

CONTROLLER_KINDS = ("acceleration", "torque")
#: "dop853": compiled C only (snakeocp.compiled.native), on the explicit ODE
SOLVERS = ("idas", "cvodes", "dop853")


def _check_kind(kind: str) -> None:
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f"controller kind must be 'acceleration' or 'torque', got {kind!r}")


def loop_symbols(model: Model):
    """Fresh symbols ``(x, g, p)``: state, gait parameter vector, coefficients.

    Args:
        model: the model whose closed loop they parameterise.
    """
    return (ca.SX.sym("x", model.n_x), ca.SX.sym("g", N_GAIT_PARAMS + model.n_links - 1),
            ca.SX.sym("p", model.n_p))


def pd_command(model: Model, kind: str, t, x, g):
    """The PD law at ``(t, x)``: the commanded joint accelerations ``ubar`` of (41)
    (``kind="acceleration"``) or the actuator values ``u`` (``kind="torque"``).

    Args:
        model: the model.
        kind: ``"acceleration"`` or ``"torque"``.
        t: time [s] (CasADi scalar).
        x: the state (CasADi column).
        g: the gait parameter vector (CasADi column).
    """
    _check_kind(kind)
    nq = model.n_q
    S = ca.DM(model.joint_selector)
    phi, phid = S @ x[:nq], S @ x[nq:]
    r, rd, rdd = symbolic_reference(t, g, model.n_links)
    kp, kd = g[4], g[5]
    if kind == "acceleration":
        return rdd + kd * (rd - phid) + kp * (r - phi)      # eq. (41)
    return kp * (r - phi) + kd * (rd - phid)


def realised_motion(model: Model, kind: str, t, x, command, p):
    """``(vdot, u)``: the accelerations and actuator values a controller's
    ``command`` gives, commanded joint accelerations realised by the computed
    torque (``kind="acceleration"``) or actuator values themselves (``"torque"``).

    Args:
        model: the model.
        kind: ``"acceleration"`` or ``"torque"``.
        t: time [s] (CasADi scalar).
        x: the state (CasADi column).
        command: the controller's output (:func:`pd_command` or an outer law's).
        p: the coefficients (CasADi column).
    """
    if kind == "acceleration":
        return model.computed_torque(x, command, p)
    return model.ode(t, x, command, p)[model.n_q:], command


def closed_loop_functions(model: Model, kind: str) -> dict:
    """Symbolic closed loop of ``model`` under the joint PD of ``kind``.

    Returns a dict of CasADi Functions of ``(t, x, g, p)``, ``g`` the gait
    parameter vector: ``xdot`` (explicit ODE), ``u`` (actuator values),
    ``vdot_u`` (both accelerations and actuator values) and, for
    ``kind="acceleration"``, ``ubar`` (the commanded joint accelerations (41)).
    Built once per model and kind.

    Args:
        model: the model.
        kind: ``"acceleration"`` (eq. (41) through the computed torque) or
            ``"torque"``.
    """
    _check_kind(kind)
    return model.cached(("closed_loop", kind), lambda: _build_closed_loop(model, kind))


def _build_closed_loop(model: Model, kind: str) -> dict:
    t = ca.SX.sym("t")
    x, g, p = loop_symbols(model)
    command = pd_command(model, kind, t, x, g)
    vdot, u = realised_motion(model, kind, t, x, command, p)
    qdot = model.kinematics(x, p)
    args, names = [t, x, g, p], ["t", "x", "g", "p"]
    fns = {
        "xdot": ca.Function("closed_loop", args, [ca.vertcat(qdot, vdot)], names, ["xdot"]),
        "u": ca.Function("actuator", args, [u], names, ["u"]),
        "vdot_u": ca.Function("vdot_u", args, [vdot, u], names, ["vdot", "u"]),
    }
    if kind == "acceleration":
        fns["ubar"] = ca.Function("ubar", args, [command], names, ["ubar"])
    return fns


def commanded_acceleration_dae(model: Model, x, p, ubar, *, time_scale=None) -> dict:
    """The model's DAE with the joints following commanded accelerations ``ubar``.

    Differential states ``x``, algebraic ``z = [vdot; u]``::

        ode = time_scale * [kinematics(x, p); vdot]
        alg = [residual(x, vdot, u, p); S vdot - ubar]

    Returns a dict with ``x``, ``z``, ``ode``, ``alg`` (add ``p`` and ``t`` and
    pass it to ``casadi.integrator(..., "idas", ...)``).

    Args:
        model: the model.
        x: the state symbol (CasADi SX column, ``model.n_x``).
        p: the coefficient symbol or expression.
        ubar: the commanded joint accelerations, an expression in ``x``, ``p``
            and whatever the caller makes a parameter (a PD law, a polynomial).
        time_scale: multiplies the state derivative (integration in normalised
            time ``tau = (t - t_a) / duration``); None for none.
    """
    nq = model.n_q
    z = ca.SX.sym("z", nq + model.n_u)
    vdot, u = z[:nq], z[nq:]
    S = ca.DM(model.joint_selector)
    xdot = ca.vertcat(model.kinematics(x, p), vdot)
    return {"x": x, "z": z, "ode": xdot if time_scale is None else time_scale * xdot,
            "alg": ca.vertcat(model.residual(x, vdot, u, p), S @ vdot - ubar)}


def _pd_dae(model: Model, kind: str, t, x, g, p, time_scale) -> dict:
    """The DAE of the PD closed loop (see the module docstring)."""
    if kind == "acceleration":
        ubar = closed_loop_functions(model, kind)["ubar"](t, x, g, p)
        return commanded_acceleration_dae(model, x, p, ubar, time_scale=time_scale)
    vdot = ca.SX.sym("z", model.n_q)
    u = closed_loop_functions(model, kind)["u"](t, x, g, p)
    return {"x": x, "z": vdot,
            "ode": time_scale * ca.vertcat(model.kinematics(x, p), vdot),
            "alg": model.residual(x, vdot, u, p)}


def segment_integrator(model: Model, kind: str, solver: str, grid: tuple[float, ...],
                       rtol: float, atol: float, max_steps: int, *,
                       differentiable: bool = False
                       ) -> ca.Function | compiled.NativeIntegrator:
    """Integrator of the closed loop over one segment ``[t_a, t_a + duration]``.

    It runs in normalised time ``tau in [0, 1]`` with the parameter vector
    ``[p; g; t_a; duration]`` and returns the states at the ``tau`` of ``grid``;
    start it with :func:`integrator_inputs`. Built once per model, kind, solver,
    grid and tolerances, so it serves any gait, offset or coefficients.

    Args:
        model: the model.
        kind: the PD law, ``"acceleration"`` or ``"torque"``.
        solver: ``"idas"`` (the DAE), ``"cvodes"`` (the explicit ODE) or
            ``"dop853"`` (the explicit ODE in compiled C with an explicit
            Runge-Kutta integrator, :func:`snakeocp.compiled.ode_integrator`:
            a :class:`~snakeocp.compiled.NativeIntegrator`, run with its ``run``
            method, not a CasADi Function; raises
            :class:`~snakeocp.compiled.NativeSolverUnavailable` where it cannot
            be compiled).
        grid: output points in normalised time, increasing, in (0, 1].
        rtol, atol: integrator tolerances.
        max_steps: most steps per output interval.
        differentiable: build it on CasADi's virtual machine, whose DAE has
            derivatives of every order. The compiled DAE of
            :func:`snakeocp.compiled.integrator` carries its first derivatives,
            not the derivatives of its Jacobian: enough for adjoint
            sensitivities (the compiled monodromy matrix of
            :mod:`snakeocp.analysis.periodic`), not for the complex model's
            forward sensitivities, which ask for the derivative of the
            Jacobian-vector product.
    """
    _check_kind(kind)
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    return model.cached(("integrator", kind, solver, grid, rtol, atol, max_steps,
                         differentiable),
                        lambda: _new_integrator(model, kind, solver, grid, rtol, atol,
                                                max_steps, differentiable))


def _new_integrator(model: Model, kind: str, solver: str, grid: tuple[float, ...],
                    rtol: float, atol: float, max_steps: int,
                    differentiable: bool = False
                    ) -> ca.Function | compiled.NativeIntegrator:
    # the DAE does not depend on the grid or the tolerances: built once per model
    # (a run split at offset switches asks for one integrator per segment length)
    def dae_of(solver):
        return model.cached(("segment_dae", kind, solver),
                            lambda: _segment_dae(model, kind, solver))

    if solver == "dop853":
        if differentiable:
            raise ValueError("solver 'dop853' (compiled C) has no derivatives; use 'idas' "
                             "or 'cvodes' for a differentiable integrator")
        name = f"{model.name.replace('-', '_')}_{kind}"     # the library adds _dop853
        # built only when its library or the record of its key is missing
        def ode():
            return model.cached(("segment_ode", kind),
                                lambda: _segment_ode(dae_of(solver)[0], name))

        return compiled.ode_integrator(name, ode, grid, rtol, atol, max_steps,
                                       known_as=graph_identity(model, f"segment_ode {kind}"))
    name = f"{model.name.replace('-', '_')}_{solver}_{kind}"
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_steps,
            **_solver_options(solver)}
    if differentiable:
        return ca.integrator(name, solver, dae_of(solver)[0], 0.0, list(grid), opts)
    # the DAE is built only when its library or the record of its key is missing
    return compiled.integrator(name, solver, lambda: dae_of(solver)[0], 0.0, grid, opts,
                               known_as=graph_identity(model, f"segment_dae {kind} {solver}"))


def _segment_ode(dae: dict, name: str) -> ca.Function:
    """The explicit closed loop of ``dae`` (the CVODES form) as ``f(tau, x, P)``."""
    return ca.Function(f"{name}_ode", [dae["t"], dae["x"], dae["p"]], [dae["ode"]],
                       ["tau", "x", "p"], ["xdot"])


def _segment_dae(model: Model, kind: str, solver: str) -> tuple[dict, dict]:
    """``(dae, options)``: the closed loop in normalised time for ``solver`` and the
    solver options that go with it (see :func:`segment_integrator`)."""
    tau = ca.SX.sym("tau")
    x, g, p = loop_symbols(model)
    seg = ca.SX.sym("seg", 2)                   # [t_start, duration]
    t = seg[0] + tau * seg[1]
    if solver == "idas":
        dae = _pd_dae(model, kind, t, x, g, p, seg[1])
    else:
        xdot = closed_loop_functions(model, kind)["xdot"](t, x, g, p)
        dae = {"x": x, "ode": seg[1] * xdot}
    dae.update(p=ca.vertcat(p, g, seg), t=tau)
    return dae, _solver_options(solver)


def _solver_options(solver: str) -> dict:
    """The options of the segment integrators of ``solver`` beside the tolerances."""
    if solver == "idas":
        # (CSparse's LU instead of the default sparse QR would take 10-20 % less
        # time, but a blown-up coefficient then ends in a Newton failure instead of
        # the NaN the residual reports, and the run's reason is lost)
        return {"calc_ic": True, "suppress_algebraic": True}
    # CVODES's default Newton convergence test (0.1 of the local error weight)
    # leaves a nonlinear-solver error that, accumulated over the paper's 200 s
    # runs, reaches 1e-5 m at rtol = 1e-8; 0.01 removes it.
    return {"nonlin_conv_coeff": 0.01}


def integrator_inputs(model: Model, controller: JointPD, solver: str, x, g, p,
                      t_start: float, duration: float) -> dict:
    """Inputs of a :func:`segment_integrator`; for IDAS with consistent
    ``z0 = [vdot; u]`` (``vdot`` under the torque PD) from the explicit form.

    Args:
        model: the model.
        controller: the joint PD (its ``kind`` picks the closed loop).
        solver: ``"idas"`` or ``"cvodes"``.
        x: the state at ``t_start``.
        g: the gait parameter vector on the segment.
        p: the coefficient vector.
        t_start: start of the segment [s].
        duration: its length [s].
    """
    args = {"x0": x, "p": np.concatenate([p, g, [t_start, duration]])}
    if solver == "idas":
        fns = closed_loop_functions(model, controller.kind)
        vdot0, u0 = (np.array(a).ravel() for a in fns["vdot_u"](t_start, x, g, p))
        args["z0"] = np.concatenate([vdot0, u0]) if controller.kind == "acceleration" else vdot0
    return args


def gait_parameter_matrix(gait: Gait, controller: JointPD, n_links: int,
                          t: np.ndarray) -> np.ndarray:
    """The gait parameter vector at each of the times ``t``, one column per time
    (only the phi_0 row varies, with the offset schedule).

    Args:
        gait: the gait.
        controller: the joint PD (gains).
        n_links: number of links N.
        t: sample times [s], shape (K,).
    """
    G = np.tile(gait_parameter_vector(gait, controller, n_links, 0.0)[:, None], (1, t.size))
    G[3] = gait.offset(t)                       # the phi_0 row, sample by sample
    return G


def closed_loop_jacobians(model: Model, balance: bool = False) -> ca.Function:
    """``(x, phi_ref, gains, p) -> (A, B)``: the closed loop under (41) with a
    constant joint reference ``phi*`` (``phi*' = phi*'' = 0``), linearised.

    The Jacobians come from the DAE residual ``F(x, z) = [residual; S vdot -
    ubar]`` by the implicit function theorem, ``dz/dx = -(dF/dz)^-1 dF/dx`` at the
    closed loop's own ``z`` (from :attr:`Model.computed_torque`). ``balance``
    adds a constant generalised force ``f_0`` that makes ``x`` an equilibrium
    (frozen at ``-(b + B u)`` there, see :mod:`snakeocp.analysis.linearise`);
    ``z`` is then the balanced loop's, the computed torque less its value at
    ``ubar = 0``. ``gains = [k_p, k_d]``.

    Args:
        model: the model.
        balance: add the balancing force.
    """
    return model.cached(("closed_loop_jacobians", balance),
                        lambda: _build_closed_loop_jacobians(model, balance))


def _build_closed_loop_jacobians(model: Model, balance: bool) -> ca.Function:
    nq, nu = model.n_q, model.n_u
    x = ca.SX.sym("x", model.n_x)
    ref = ca.SX.sym("phi_ref", nu)
    gains = ca.SX.sym("gains", 2)             # [k_p, k_d]
    p = ca.SX.sym("p", model.n_p)
    S = ca.DM(model.joint_selector)
    ubar = gains[0] * (ref - S @ x[:nq]) - gains[1] * (S @ x[nq:])     # (41), phi* constant
    dae = commanded_acceleration_dae(model, x, p, ubar)
    z, F = dae["z"], dae["alg"]
    z_loop = cast(ca.SX, ca.vertcat(*model.computed_torque(x, ubar, p)))    # (vdot, u)
    if balance:
        z_loop = z_loop - ca.vertcat(*model.computed_torque(x, ca.DM.zeros(nu), p))
    K = ca.jacobian(F, z)
    dz = -ca.solve(K, ca.horzcat(ca.jacobian(F, x), ca.jacobian(F, ref)))
    dz = ca.substitute(dz, z, z_loop)
    qdot = model.kinematics(x, p)
    A = ca.vertcat(ca.jacobian(qdot, x), dz[:nq, :model.n_x])
    B = ca.vertcat(ca.DM.zeros(nq, nu), dz[:nq, model.n_x:])
    return ca.Function("closed_loop_linearisation", [x, ref, gains, p], [A, B],
                       ["x", "phi_ref", "gains", "p"], ["A", "B"])
