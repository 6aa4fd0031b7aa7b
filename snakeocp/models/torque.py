"""The computed torque of partial feedback linearisation (reading note 7): the actuator
values ``u`` and accelerations ``vdot`` that realise commanded joint accelerations,
derived from a model's implicit residual for :func:`snakeocp.models.base.build_model`."""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["computed_torque"]


def _constant_input(residual, vdot, u, ubar, S, B):
    """``(vdot, u)`` with ``M vdot = b + B u`` and ``S vdot = ubar`` for a constant ``B``.

    The same solution as the KKT system ``[M -B; S 0] [vdot; u] = [b; ubar]``,
    found with a much smaller graph (about half the instructions for the complex
    model, a tenth for the control-oriented one): ``vdot = S^+ ubar + N w`` with
    ``N`` spanning the null space of ``S`` satisfies the joint constraint for any
    ``w``; projecting the dynamics onto the left null space ``Q`` of ``B``
    (``Q^T B = 0``) leaves ``Q^T (M vdot - b) = 0``, a square system for ``w``
    (3 x 3 here), and then ``u = B^+ (M vdot - b)``, exact because ``M vdot - b``
    lies in the range of ``B``. ``M vdot - b`` is the residual at ``u = 0``.
    """
    from scipy.linalg import null_space

    n_u = u.shape[0]
    S_pinv, N = np.linalg.pinv(S), null_space(S)
    Q, B_pinv = null_space(B.T), np.linalg.pinv(B)
    w = ca.SX.sym("w", N.shape[1])
    vdot_w = ca.mtimes(ca.DM(S_pinv), ubar) + ca.mtimes(ca.DM(N), w)
    r_free = ca.substitute(residual, ca.vertcat(vdot, u),
                           ca.vertcat(vdot_w, ca.DM.zeros(n_u)))     # M vdot(w) - b
    projected = ca.mtimes(ca.DM(Q.T), r_free)                       # linear in w
    A_w = ca.jacobian(projected, w)
    w_sol = ca.solve(A_w, -ca.substitute(projected, w, ca.DM.zeros(w.shape[0])))
    ct_vdot = ca.substitute(vdot_w, w, w_sol)
    ct_u = ca.mtimes(ca.DM(B_pinv), ca.substitute(r_free, w, w_sol))
    return ct_vdot, ct_u


def computed_torque(residual, vdot, u, ubar, S, mass, bias, input_matrix, symbols):
    """Partial feedback linearisation: ``(vdot, u)`` with ``M vdot = b + B u`` and
    ``S vdot = ubar`` (the null-space form when ``B`` is constant, else the KKT
    system ``[M -B; S 0] [vdot; u] = [b; ubar]``).

    Args:
        residual: the implicit dynamics ``M vdot - b - B u`` (SX expression).
        vdot, u: its acceleration and actuator symbols.
        ubar: the symbol of the commanded joint accelerations.
        S: the joint selector (numbers), ``phi = S q``.
        mass, bias, input_matrix: ``M``, ``b`` and ``B`` as expressions.
        symbols: the symbols ``B`` may depend on (state and coefficients): a ``B``
            free of them takes the null-space form.
    """
    if not ca.depends_on(input_matrix, symbols):
        return _constant_input(residual, vdot, u, ubar, S, np.array(ca.evalf(input_matrix)))
    n_q, n_u = vdot.shape[0], u.shape[0]
    kkt = ca.blockcat([[mass, -input_matrix], [ca.DM(S), ca.DM.zeros(n_u, n_u)]])
    sol = ca.solve(kkt, ca.vertcat(bias, ubar))
    return sol[:n_q], sol[n_q:]
