"""The PD closed loop on the body states, in linear body coordinates.

:mod:`snakeocp.closedloop.reduced` needs the joint coordinates to be entries of
the state (the control-oriented model). The complex model's are differences of
its link angles, ``phi = S q`` with ``S = -[D, 0]``; the same reduction holds in
any coordinates ``[phi; q_b] = Q q`` with ``Q = [S; N^T]`` invertible. Here
``N`` is an orthonormal basis of the null space of ``S`` (for the complex
model: the mean link angle direction and the CM position), and the velocities
change alike, ``[phi_dot; v_b] = Q v`` (``phi_dot = S v`` in both models).

Under eq. (41) the joints follow ``e'' + k_d e' + k_p e = 0`` in closed form,
whatever the fluid does; the body accelerations are ``N^T vdot`` with ``(vdot,
u)`` the model's own computed torque at ``ubar = phi_ddot``
(:attr:`~snakeocp.models.base.Model.computed_torque`: ``M vdot = b + B u``, ``S
vdot = phi_ddot``), the same graph the full loop's ODE uses. The error
dynamics' closed form (:func:`error_transition`) is written in CasADi so that
a compiled integrator of the body states carries the joint motion inside.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..gaits import symbolic_reference
from ..models.base import Model

__all__ = ["body_coordinates", "body_loop", "error_transition", "pd_joint_motion"]


def body_coordinates(model: Model) -> np.ndarray:
    """``Q`` (n_q x n_q) with ``[phi; q_b] = Q q``: the joint selector's rows, then
    an orthonormal basis of its null space.

    Args:
        model: the model.
    """
    S = np.asarray(model.joint_selector, dtype=float)
    _, _, Vt = np.linalg.svd(S)
    return np.vstack([S, Vt[np.linalg.matrix_rank(S):]])


def body_loop(model: Model) -> ca.Function:
    """``(s, j, p) -> (sdot, x, u)``: the body states' rates ``sdot`` (``s = [q_b;
    v_b]`` of :func:`body_coordinates`) driven by the joint motion ``j = [phi;
    phi_dot; phi_ddot]``, with the full state ``x`` and the actuator values ``u``
    (built once per model).

    Args:
        model: the model.
    """
    return model.cached(("body_loop",), lambda: _build(model))


def _build(model: Model) -> ca.Function:
    nu, nq = model.n_u, model.n_q
    Q = body_coordinates(model)
    Qi = np.linalg.inv(Q)
    QJ, QR, Nt = ca.DM(Qi[:, :nu]), ca.DM(Qi[:, nu:]), ca.DM(Q[nu:])
    s, p = ca.SX.sym("s", 2 * (nq - nu)), ca.SX.sym("p", model.n_p)
    j = ca.SX.sym("j", 3 * nu)
    phi, phid, phidd = j[:nu], j[nu:2 * nu], j[2 * nu:]
    qb, vb = s[:nq - nu], s[nq - nu:]
    x = ca.vertcat(QJ @ phi + QR @ qb, QJ @ phid + QR @ vb)
    vdot, u = model.computed_torque(x, phidd, p)       # S vdot = phi_ddot exactly
    sdot = ca.vertcat(Nt @ model.kinematics(x, p), Nt @ vdot)
    return ca.Function("body_loop", [s, j, p], [sdot, x, u], ["s", "j", "p"],
                       ["sdot", "x", "u"])


def error_transition(tau, kp, kd):
    """``expm(A_e tau)`` of the PD error dynamics ``e'' + k_d e' + k_p e = 0``
    (``A_e = [[0, 1], [-k_p, -k_d]]``) as four CasADi expressions, row-major, for
    symbolic gains: ``e^{s tau} (c I + q (A_e - s I))`` with ``s = -k_d / 2``,
    ``d^2 = s^2 - k_p``, ``c, q = cosh(d tau), sinh(d tau) / d`` for real roots
    (with ``expm1`` for small ``d tau``: no cancellation, no overflow) and ``cos, sin / d``
    for complex ones (the double root is the limit of both).

    Args:
        tau: time since the error was ``E0`` [s] (CasADi scalar).
        kp, kd: the PD gains (CasADi scalars).
    """
    sr, d2 = -kd / 2, kd * kd / 4 - kp
    dr = ca.fmax(ca.sqrt(ca.fmax(d2, 0)), 1e-150)
    dc = ca.fmax(ca.sqrt(ca.fmax(-d2, 0)), 1e-150)
    em = ca.exp((sr - dr) * tau)
    c_real = (ca.exp((sr + dr) * tau) + em) / 2
    q_real = ca.if_else(dr * tau < 1, em * ca.expm1(2 * dr * tau),     # no cancellation
                        ca.exp((sr + dr) * tau) - em) / (2 * dr)      # no overflow
    e = ca.exp(sr * tau)
    c = ca.if_else(d2 > 0, c_real, e * ca.cos(dc * tau))
    q = ca.if_else(d2 > 0, q_real, e * ca.sin(dc * tau) / dc)
    return c + q * kd / 2, q, -q * kp, c - q * kd / 2


def pd_joint_motion(t, g, E0, n_links: int):
    """``j = [phi; phi_dot; phi_ddot]`` at time ``t`` under eq. (41) from the
    tracking error ``E0 = [e(0); e'(0)]`` at ``t = 0`` (constant offset), CasADi.

    Args:
        t: time [s] (CasADi scalar).
        g: the gait parameter vector (``k_p = g[4]``, ``k_d = g[5]``).
        E0: ``[e(0); e'(0)]``, 2 (N-1) entries.
        n_links: N.
    """
    nu = n_links - 1
    kp, kd = g[4], g[5]
    P00, P01, P10, P11 = error_transition(t, kp, kd)
    e = P00 * E0[:nu] + P01 * E0[nu:]
    ed = P10 * E0[:nu] + P11 * E0[nu:]
    ref = symbolic_reference(t, g, n_links)
    return ca.vertcat(ref[0] - e, ref[1] - ed, ref[2] + kd * ed + kp * e)
