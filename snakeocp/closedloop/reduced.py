"""The PD closed loop reduced to the body states: a first-class variant of
:mod:`snakeocp.closedloop.pd` for models with a constant input matrix.

Under eq. (41) the actuators realise ``S vdot = ubar`` exactly, so the joints
follow the tracking-error dynamics ``e'' + k_d e' + k_p e = 0`` (``e = phi* -
phi``) whatever the fluid does: their motion is known in closed form
(:func:`joint_motion`). What remains are the body states ``s = [q_b; v_b]``
(heading, CM position and their rates for eq. (40)), driven by the joint motion
``j = [phi; phi_dot; phi_ddot]``: their accelerations solve the rows
``N_B^T (M vdot - b) = 0`` of the model's own dynamics that the actuators
cannot reach (``N_B^T B = 0``), with ``M``, ``b``, ``B`` and the kinematics
taken from the model (:func:`body_vector_field`).

Same motion as the full loop (``closed_loop_functions(model, "acceleration")``,
checked in the tests to 1e-10) on 6 states instead of 2(N + 2), and without
the stiff joint error dynamics (eigenvalues -4.4 and -45.6 1/s at k_p = 200,
k_d = 50), which the closed form solves exactly: a few RK4 steps per sample of
a gait period stay stable and accurate where the full loop's would not. Per
right-hand side (control-oriented model, N = 10) it costs 576 SX instructions
against 714 for the full loop's ``xdot``. The calibration's multiple shooting
(:mod:`snakeocp.calibration.shooting`) integrates it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..models.base import Model

__all__ = ["body_vector_field", "full_state", "joint_and_body_indices", "joint_motion"]


def joint_and_body_indices(model: Model) -> tuple[list[int], list[int]]:
    """``(joint, body)``: the indices in ``q`` of the joint coordinates and of the
    remaining (body) coordinates.

    Args:
        model: a model whose joint coordinates are entries of ``q`` (rows of the
            joint selector are unit vectors), as the control-oriented model's are.
    """
    S = np.asarray(model.joint_selector)
    rows_ok = np.all(np.isin(S, (0.0, 1.0))) and np.all(S.sum(axis=1) == 1)
    joint = [int(np.flatnonzero(row)[0]) for row in S] if rows_ok else []
    if not rows_ok or len(set(joint)) != len(joint):
        raise ValueError(f"the {model.name} model's joint coordinates are not entries of its "
                         "state; the reduced closed loop needs a model like the "
                         "control-oriented one")
    rest = [i for i in range(model.n_q) if i not in joint]
    return joint, rest


def full_state(model: Model, phi, phid, s):
    """``x = [q; v]`` from the joint motion and the body states (CasADi column).

    Args:
        model: the model (see :func:`joint_and_body_indices`).
        phi, phid: joint coordinates and velocities (N-1 entries each).
        s: body states ``[q_b; v_b]`` in the order of :func:`joint_and_body_indices`.
    """
    J, R = joint_and_body_indices(model)
    q: list = [None] * model.n_q
    v: list = [None] * model.n_q
    for a, i in enumerate(J):
        q[i], v[i] = phi[a], phid[a]
    for a, i in enumerate(R):
        q[i], v[i] = s[a], s[len(R) + a]
    return ca.vertcat(*q, *v)


def body_vector_field(model: Model) -> ca.Function:
    """``sdot = f(s, j, p)``: the closed loop's body states ``s = [q_b; v_b]``
    (for eq. (40): theta, p_x, p_y, v_theta, v_t, v_n) driven by the joint motion
    ``j = [phi; phi_dot; phi_ddot]`` (built once per model).

    Under eq. (41) the joints follow ``phi_ddot = ubar`` whatever the fluid does,
    so their motion is known in advance (:func:`joint_motion`); the remaining
    accelerations solve the rows ``N_B^T (M vdot - b) = 0`` of the model's own
    dynamics that the actuators cannot reach (``N_B^T B = 0``). Needs a constant
    input matrix ``B``, true for the control-oriented model.

    Args:
        model: the model whose closed loop it is (its joint coordinates must be
            entries of its state).
    """
    return model.cached(("reduced_body_field",), lambda: _build_body_vector_field(model))


def rk4_body_step(f, s, j0, jm, j1, p, h):
    """One classical RK4 step of ``sdot = f(s, j, p)`` (:func:`body_vector_field`)
    over ``h``, with the joint motion known at the step's start, middle and end.

    Args:
        f: the body vector field.
        s: the body states at the start.
        j0: the joint motion ``[phi; phi_dot; phi_ddot]`` at the start.
        jm: the same at the middle.
        j1: the same at the end.
        p: the coefficient vector.
        h: the step [s].
    """
    k1 = f(s, j0, p)
    k2 = f(s + h / 2 * k1, jm, p)
    k3 = f(s + h / 2 * k2, jm, p)
    k4 = f(s + h * k3, j1, p)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _build_body_vector_field(model: Model) -> ca.Function:
    J, R = joint_and_body_indices(model)
    nu = model.n_u
    xs, ps = ca.SX.sym("x", model.n_x), ca.SX.sym("p", model.n_p)
    if ca.jacobian(model.input_matrix(xs, ps), ca.vertcat(xs, ps)).nnz() != 0:
        raise ValueError(f"the {model.name} model's input matrix depends on the state; "
                         "the reduced closed loop needs a constant one")
    B = np.array(model.input_matrix(np.zeros(model.n_x), model.default_params))
    U, _, _ = np.linalg.svd(B)
    NB = ca.DM(U[:, np.linalg.matrix_rank(B):])            # left null space of B
    s = ca.SX.sym("s", 2 * len(R))
    j = ca.SX.sym("j", 3 * nu)
    phi, phid, phidd = j[:nu], j[nu:2 * nu], j[2 * nu:]
    x = full_state(model, phi, phid, s)
    M, b = model.mass_matrix(x, ps), model.bias(x, ps)
    MR = ca.horzcat(*[M[:, i] for i in R])
    MJ = ca.horzcat(*[M[:, i] for i in J])
    w = ca.solve(NB.T @ MR, NB.T @ (b - MJ @ phidd))
    qdot = model.kinematics(x, ps)
    sdot = ca.vertcat(*[qdot[i] for i in R], w)
    return ca.Function("body_vector_field", [s, j, ps], [sdot], ["s", "j", "p"], ["sdot"])


def joint_motion(gait, controller, times, n_links: int, segment_time=None):
    """Joint motion ``(phi, phi_dot, phi_ddot)`` under eq. (41) from rest at t = 0.

    The tracking error ``e = phi^* - phi`` obeys ``e'' + k_d e' + k_p e = 0``; at a
    switch of the offset ``e`` jumps with ``phi^*`` and ``e'`` is continuous.
    ``times`` is any array of times >= 0; ``segment_time`` (same shape, default
    ``times``) says which offset segment each time belongs to (for the left limit
    at a switching time). Returns three arrays of shape ``times.shape + (N-1,)``.

    Args:
        gait: the :class:`~snakeocp.gaits.Gait` (reference and offset schedule).
        controller: the :class:`~snakeocp.gaits.JointPD` (``kp``, ``kd``).
        times: times [s] (any shape).
        n_links: N.
        segment_time: times that pick each time's offset segment (default ``times``).
    """
    times = np.asarray(times, dtype=float)
    seg_t = times if segment_time is None else np.asarray(segment_time, dtype=float)
    kp, kd = controller.kp, controller.kd
    Aerr = np.array([[0.0, 1.0], [-kp, -kd]])
    lam, V = np.linalg.eig(Aerr)
    use_eig = np.linalg.cond(V) < 1e6
    Vi = np.linalg.inv(V) if use_eig else None

    def propagate(tau, E0):          # tau (n,), E0 (2, N-1) -> (n, 2, N-1)
        if use_eig:
            Phi = np.einsum("ij,nj,jk->nik", V, np.exp(np.outer(tau, lam)), Vi).real
        else:
            from scipy.linalg import expm
            Phi = np.stack([expm(Aerr * tk) for tk in tau])
        return Phi @ E0

    tf = float(max(times.max(initial=0.0), seg_t.max(initial=0.0)))
    segments = gait.offset.segments(0.0, max(tf, 1e-9) + 1e-9)
    out_e = np.zeros(times.shape + (2, n_links - 1))
    ref0 = gait.reference(0.0, n_links)
    E = np.vstack([ref0[0][0], ref0[1][0]])         # e(0), e'(0) from rest
    prev_offset = segments[0][2]
    flat_t, flat_s = times.ravel(), seg_t.ravel()
    flat_e = out_e.reshape(-1, 2, n_links - 1)
    for idx, (ta, tb, off) in enumerate(segments):
        E = E + np.vstack([np.full(n_links - 1, off - prev_offset), np.zeros(n_links - 1)])
        last = idx == len(segments) - 1
        sel = (flat_s >= ta) & ((flat_s < tb) | last)
        if sel.any():
            flat_e[sel] = propagate(flat_t[sel] - ta, E)
        E = propagate(np.array([tb - ta]), E)[0]
        prev_offset = off
    # phi = phi^* - e with the reference of each time's own segment
    ref = gait.reference(flat_t, n_links, offset=gait.offset(flat_s)[:, None])
    e, ed = flat_e[:, 0, :], flat_e[:, 1, :]
    edd = -kd * ed - kp * e
    shape = times.shape + (n_links - 1,)
    return ((ref[0] - e).reshape(shape), (ref[1] - ed).reshape(shape),
            (ref[2] - edd).reshape(shape))
