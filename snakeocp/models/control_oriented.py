"""The control-oriented model: prismatic joints, eq. (40) of the paper.

State (39): ``x = [phi (N-1), theta, p_x, p_y, v_phi (N-1), v_theta, v_t, v_n]``,
input the transformed actuator forces ``u`` (N-1). Joint coordinates are normal
offsets in metres, ``phi_i = n_{i+1} - n_i``; ``l`` is the full link length.

Eq. (40e) and (40g) are coupled through ``vdot_t`` and ``vdot_phi`` (reading
note 6), so the model is written as a residual linear in the accelerations and
solved as a whole. Corrections to the printed equations, each derived from the
force balance (21)-(32) in ``docs/control-oriented-model.md`` and tested in
``tests/test_models_derivations.py``:

* (40h): the last bracket is ``k1 c_p phi^T A Dbar v_phi + k1^2/2 phi^T A Dbar
  vdot_phi``; the printed equation swaps ``v_phi`` and ``vdot_phi``.
* (25): the tangential drag uses the normal link velocity ``v_n e - Dbar phidot``
  (the printed ``v_t e`` contradicts (23) and (33)).
* ``\\ddot D`` is ``Dbar`` (reading note 2).

With ``current=True`` the fluid forces act on the motion relative to a constant
current (V_x, V_y) (the extension of Kelasidi, Pettersen, Gravdahl 2015, derived
here from the same force balance, section 10 of the notes); the state keeps its meaning
(``v_t, v_n`` are the CM velocity over ground in the t-n frame).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..kinematics import matrix_A, matrix_D, matrix_Dbar
from ..params import ControlOrientedParams
from .base import Model, build_model
from .layout import PRISMATIC, PlanarLayout

__all__ = ["control_oriented_model", "planar_layout"]


def control_oriented_model(params: ControlOrientedParams | None = None, *,
                           current: bool = False) -> Model:
    """Build eq. (40) for ``params.n_links`` links; all coefficients are symbolic in ``p``.

    Args:
        params: the preset (default :meth:`ControlOrientedParams.paper`).
        current: add a constant irrotational current ``params.current``: the fluid
            forces act on the motion relative to the water, eq. (C4)-(C7) of
            docs/control-oriented-model.md (Galilean invariant). Off, the graph is
            eq. (40) itself; on, with a zero current, it gives the same numbers.
    """
    params = params or ControlOrientedParams.paper()
    n = params.n_links
    Dbar, ebar = ca.DM(matrix_Dbar(n)), ca.DM.ones(n - 1)

    p = ca.SX.sym("p", len(ControlOrientedParams.SYMBOLS))
    m, l, c_t, c_n, mu_n, lam1, lam2, lam3, V_x, V_y = ca.vertsplit(p)

    phi = ca.SX.sym("phi", n - 1)
    theta, px, py = ca.SX.sym("theta"), ca.SX.sym("p_x"), ca.SX.sym("p_y")
    v_phi = ca.SX.sym("v_phi", n - 1)
    v_theta, v_t, v_n = ca.SX.sym("v_theta"), ca.SX.sym("v_t"), ca.SX.sym("v_n")
    dv_phi = ca.SX.sym("vdot_phi", n - 1)
    dv_theta, dv_t, dv_n = ca.SX.sym("vdot_theta"), ca.SX.sym("vdot_t"), ca.SX.sym("vdot_n")
    u = ca.SX.sym("u", n - 1)

    if current:
        rv_t, rv_n, rdv_t, rdv_n = _relative_to_water(theta, v_theta, v_t, v_n, dv_t, dv_n,
                                                      V_x, V_y)
    else:
        rv_t, rv_n, rdv_t, rdv_n = v_t, v_n, dv_t, dv_n
    residual = _eq40_residual(n, (m, l, c_t, c_n, mu_n, lam1, lam2, lam3),
                              phi, v_phi, dv_phi, v_theta, dv_theta, rv_t, rv_n, rdv_t, rdv_n, u)

    q = ca.vertcat(phi, theta, px, py)
    v = ca.vertcat(v_phi, v_theta, v_t, v_n)
    vdot = ca.vertcat(dv_phi, dv_theta, dv_t, dv_n)
    cm_velocity = ca.vertcat(v_t * ca.cos(theta) - v_n * ca.sin(theta),     # (40c)
                             v_t * ca.sin(theta) + v_n * ca.cos(theta))     # (40d)
    qdot = ca.vertcat(v_phi, v_theta, cm_velocity)

    # link centres, eq. (14), relative to the CM and rotated into the global frame
    t_rel = -l * Dbar @ ebar
    n_rel = -Dbar @ phi
    X = px + ca.cos(theta) * t_rel - ca.sin(theta) * n_rel
    Y = py + ca.sin(theta) * t_rel + ca.cos(theta) * n_rel
    # kinetic energy of the links' translation (15) and the normal added mass
    n_dot = v_n - Dbar @ v_phi
    energy = 0.5 * (n * m * v_t**2 + (m + mu_n) * ca.sumsqr(n_dot))

    S = np.hstack([np.eye(n - 1), np.zeros((n - 1, 3))])
    names = ([f"phi{i + 1}" for i in range(n - 1)] + ["theta", "p_x", "p_y"]
             + [f"v_phi{i + 1}" for i in range(n - 1)] + ["v_theta", "v_t", "v_n"])
    return build_model(
        name="control-oriented", n_links=n, q=q, v=v, p=p, vdot=vdot, u=u, qdot=qdot,
        residual=residual, joint_selector=S, state_names=names,
        param_names=ControlOrientedParams.SYMBOLS,
        cm_position=ca.vertcat(px, py), cm_velocity=cm_velocity, heading=theta,
        forward_velocity=v_t, link_x=X, link_y=Y,
        link_angles=theta * ca.DM.ones(n), energy=energy,
        default_params=params.vector(), options=dict(current=True) if current else {},
        joint=PRISMATIC,
        planar=planar_layout(n), link_fluid_force=False)


def planar_layout(n: int) -> PlanarLayout:
    """How the state (39) turns and moves: ``theta`` is the heading, ``(p_x, p_y)`` a
    world-frame vector, ``(v_t, v_n)`` body-frame velocities that do not turn.

    Args:
        n: the number of links N.
    """
    return PlanarLayout(n_q=n + 2, position=n, velocity=2 * n + 2, velocity_frame="body",
                        heading=n - 1)


def _relative_to_water(theta, v_theta, v_t, v_n, dv_t, dv_n, V_x, V_y):
    """CM velocity and acceleration relative to the water in the t-n frame, (C1)-(C3)
    of docs/control-oriented-model.md: the current's components turn with the frame."""
    V_t = V_x * ca.cos(theta) + V_y * ca.sin(theta)            # (C1)
    V_n = -V_x * ca.sin(theta) + V_y * ca.cos(theta)
    return (v_t - V_t, v_n - V_n,                                # (C2)
            dv_t - v_theta * V_n, dv_n + v_theta * V_t)          # (C3)


def _eq40_residual(n, coefficients, phi, v_phi, dv_phi, v_theta, dv_theta,
                   v_t, v_n, dv_t, dv_n, u):
    """Eq. (40e)-(40h) as a residual linear in the accelerations; with a current,
    ``v_t, v_n, dv_t, dv_n`` are relative to the water, (C4)-(C7)."""
    m, l, c_t, c_n, mu_n, lam1, lam2, lam3 = coefficients
    A, D, Dbar = (ca.DM(M) for M in (matrix_A(n), matrix_D(n), matrix_Dbar(n)))
    ebar = ca.DM.ones(n - 1)
    k1 = mu_n / l
    k2 = n * m + n * mu_n
    c_p = (c_n - c_t) / (2 * l)
    s = ca.dot(ebar, phi)                      # ebar^T phi
    ADt_phi = A @ D.T @ phi
    P_v = ca.dot(phi, A @ Dbar @ v_phi)        # phi^T A Dbar v_phi
    P_dv = ca.dot(phi, A @ Dbar @ dv_phi)      # phi^T A Dbar vdot_phi
    inv_k3 = n * m * k2 - (k1 * s) ** 2         # 1 / k3

    # (40e) multiplied by k2 / N = m + mu_n; (C4)
    r_phi = ((m + mu_n) * dv_phi + c_n * v_phi - (k1 / 2 * dv_t + c_p * v_t) * ADt_phi
             - D @ D.T @ u)
    # (40f) multiplied by 1 + lambda_3; (C5)
    r_theta = (1 + lam3) * dv_theta + lam1 * v_theta - lam2 / (n - 1) * v_t * s
    # (40g) multiplied by 1 / k3; (C6)
    r_t = (inv_k3 * dv_t
           - (k1 * 2 * c_p * s**2 - k2 * c_t * n) * v_t
           - (k2 * 2 * c_p * s - k1 * c_n * n * s) * v_n
           + (k2 * k1 / 2 * P_dv + k2 * c_p * P_v))
    # (40h) multiplied by 1 / k3, with the corrected last bracket; (C7)
    r_n = (inv_k3 * dv_n
           - (n * m * 2 * c_p * s - k1 * c_t * n * s) * v_t
           - (k1 * 2 * c_p * s**2 - n**2 * m * c_n) * v_n
           + s * (k1 * c_p * P_v + k1**2 / 2 * P_dv))
    return ca.vertcat(r_phi, r_theta, r_t, r_n)
