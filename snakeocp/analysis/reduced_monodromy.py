"""The monodromy matrix of a gait period from the reduced closed loop, as one
compiled Function.

Under eq. (41) with the acceleration PD the joints follow the tracking-error
dynamics ``e'' + k_d e' + k_p e = 0`` (``e = phi* - phi``) whatever the fluid
does (:mod:`snakeocp.closedloop.reduced`), so over one period

* the joint part of the monodromy is ``expm(A_e T)`` per joint, in closed form
  (``A_e = [[0, 1], [-k_p, -k_d]]``), whose eigenvalues are the PD's
  multipliers ``exp(s T)``;
* the body states ``s`` (heading, CM position and their rates) obey
  ``s' = f(s, j(t), p)`` (:func:`~snakeocp.closedloop.body_vector_field`) with the
  joint motion ``j`` a known function of the initial tracking error ``E0 = (e(0),
  e'(0))``; their sensitivities ``Psi = ds(t) / d(s(0), E0)`` obey the variational
  equations ``Psi' = f_s Psi + f_j dj/dE0``.

``s`` and ``Psi`` are integrated together with classical RK4 on a mesh graded
near ``t = 0``, where the PD's error modes (``s_fast = -45.6``, ``s_slow = -4.4
1/s`` at ``k_p = 200``, ``k_d = 50``) decay: the step is ``h(t) = min(h_max,
max(0.003 e^{|s| t / 4} / |s|))`` over both modes (RK4's local error on a mode
decaying as ``e^{s t}`` is then the same along the mesh) with ``h_max = 0.015 /
max(omega, |Im s|)``, scaled down to the next step count of
:data:`STEP_COUNTS`, so that one compiled Function serves every gait of that
count (861 steps for the Fig. 5 gait). Against IDAS's forward sensitivities of
the full loop at tolerance 1e-11 (control-oriented model, Fig. 5 gait) the
monodromy agrees to 3.7e-10 (IDAS's own error: a finer mesh changes it by less
than 2e-10) and the Floquet moduli to 1e-11. The result is the Jacobian of the
period map in the coordinates ``y = (r, psi, p)`` of
:func:`snakeocp.analysis.periodic.period_map`, lift and reduction included.

Only for models whose joint coordinates are entries of the state and whose
input matrix is constant (the control-oriented model); :func:`applies` says
whether a model is one.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .. import compiled
from ..closedloop import body_vector_field, full_state, joint_and_body_indices
from ..gaits import N_GAIT_PARAMS, symbolic_reference
from ..models.base import Model

__all__ = ["applies", "checked_jacobian", "monodromy_function", "mesh_data",
           "period_map_and_monodromy"]

#: step counts the mesh is scaled to (one compiled Function per count)
STEP_COUNTS = tuple(int(round(256 * 2 ** (k / 4))) for k in range(25))
#: rows of the per-step data: t_k, h_k and expm(A_e tau) (row-major) at tau = t_k,
#: t_k + h_k / 2, t_k + h_k
STEP_DATA_ROWS = 14


def applies(model: Model, kind: str) -> bool:
    """Whether the reduced monodromy serves ``model`` under the PD law ``kind``.

    Args:
        model: the model.
        kind: the PD law, ``"acceleration"`` or ``"torque"``.
    """
    if kind != "acceleration":
        return False
    try:
        body_vector_field(model)
    except ValueError:                  # joints not state entries, or B not constant
        return False
    return True


def _error_roots(kp: float, kd: float) -> np.ndarray:
    return np.roots([1.0, kd, kp])


def _expm_error(kp: float, kd: float, tau: np.ndarray) -> np.ndarray:
    """``expm(A_e tau)`` for each tau, shape (len(tau), 2, 2), in closed form:
    ``e^{s tau} (c I + q (A_e - s I))`` with ``s = -k_d / 2``, ``d^2 = s^2 - k_p`` and
    ``c, q = cosh(d tau), sinh(d tau) / d`` (``cos``, ``sin`` for ``d^2 < 0``; ``1,
    tau`` for a double root)."""
    tau = np.asarray(tau, dtype=float).ravel()
    s, d2 = -kd / 2, kd * kd / 4 - kp
    d = math.sqrt(abs(d2))
    if d2 > 0:                      # two real roots s +- d (both < 0 for k_p > 0)
        em = np.exp((s - d) * tau)
        c = (np.exp((s + d) * tau) + em) / 2
        q = em * np.expm1(2 * d * tau) / (2 * d)      # no cancellation near d = 0
    else:                           # complex roots s +- i d, or the double root s
        e = np.exp(s * tau)
        c, q = e * np.cos(d * tau), e * tau * np.sinc(d * tau / np.pi)
    shifted = np.array([[kd / 2, 1.0], [-kp, -kd / 2]])          # A_e - s I
    return c[:, None, None] * np.eye(2) + q[:, None, None] * shifted


def _step_sizes(t, rates, omega: float):
    """The step size h(t) of the mesh (see the module docstring)."""
    fast, slow = float(np.abs(rates.real).max()), float(np.abs(rates.real).min())
    cap = 0.015 / max(abs(omega), float(np.abs(rates.imag).max()), 1e-3)
    grow = [0.003 / lam * np.exp(np.minimum(lam * t / 4, 700.0)) for lam in (fast, slow)]
    return np.minimum(cap, np.maximum(*grow))


def _mesh(period: float, kp: float, kd: float, omega: float) -> np.ndarray:
    """Step boundaries ``0 = t_0 < ... < t_M = period``: the steps of
    :func:`_step_sizes` scaled down to the next count of :data:`STEP_COUNTS`."""
    fine = np.linspace(0.0, period, 4001)
    inv_h = 1.0 / _step_sizes(fine, _error_roots(kp, kd), omega)
    sigma = np.concatenate([[0.0], np.cumsum(np.diff(fine) * (inv_h[1:] + inv_h[:-1]) / 2)])
    needed = float(sigma[-1])
    count = next((m for m in STEP_COUNTS if m >= needed), None)
    if count is None:
        raise ValueError(f"the period {period} s needs {needed:.0f} RK4 steps, more than "
                         f"{STEP_COUNTS[-1]}")
    t = np.interp(np.linspace(0.0, needed, count + 1), sigma, fine)
    t[0], t[-1] = 0.0, period
    return t


def mesh_data(period: float, kp: float, kd: float, omega: float) -> np.ndarray:
    """Per-step data of the mesh, shape (:data:`STEP_DATA_ROWS`, M).

    Args:
        period: the gait period T [s].
        kp, kd: the PD gains.
        omega: the gait frequency [rad/s].
    """
    t = _mesh(period, kp, kd, omega)
    tk, h = t[:-1], np.diff(t)
    stages = [_expm_error(kp, kd, tau).reshape(-1, 4) for tau in (tk, tk + h / 2, t[1:])]
    return np.vstack([tk, h, *(s.T for s in stages)])


def monodromy_function(model: Model, steps: int) -> ca.Function:
    """``(y, P, D, phi_T) -> (yT, J)``: the period map and its monodromy matrix
    ``J = d y(T) / d y(0)`` on ``steps``
    RK4 steps (``D`` from :func:`mesh_data`, ``phi_T = expm(A_e T)`` row-major,
    ``P = [p; g]``), compiled where compilation is on; cached on the model.

    Args:
        model: the model (:func:`applies`).
        steps: the number of steps of the mesh (one of :data:`STEP_COUNTS`).
    """
    return model.cached(("reduced_monodromy", steps),
                        lambda: compiled.compile_function(_build(model, steps),
                                                          with_jacobian=False))


def _joint_motion(model: Model, tau, Phi, E0, g):
    """``j = [phi; phi_dot; phi_ddot]`` at time tau from the closed form ``Phi =
    expm(A_e tau)`` (4 entries, row-major) and the initial error ``E0``."""
    nu = model.n_u
    kp, kd = g[4], g[5]
    e = Phi[0] * E0[:nu] + Phi[1] * E0[nu:]
    ed = Phi[2] * E0[:nu] + Phi[3] * E0[nu:]
    ref = symbolic_reference(tau, g, model.n_links)
    return ca.vertcat(ref[0] - e, ref[1] - ed, ref[2] + kd * ed + kp * e)


def _step_function(model: Model) -> ca.Function:
    """One RK4 step of ``(s, Psi)``; the error ``E0`` and ``P`` ride along."""
    f = body_vector_field(model)
    _, R = joint_and_body_indices(model)
    ns, nu, n_p = 2 * len(R), model.n_u, model.n_p
    nd = ns + 2 * nu
    ng = N_GAIT_PARAMS + model.n_links - 1
    w = ca.SX.sym("w", ns + ns * nd + 2 * nu + n_p + ng)
    d = ca.SX.sym("d", STEP_DATA_ROWS)
    E0 = w[ns + ns * nd:ns + ns * nd + 2 * nu]
    P = w[ns + ns * nd + 2 * nu:]
    p, g = P[:n_p], P[n_p:]
    kp, kd = g[4], g[5]
    s_sym = ca.SX.sym("s", ns)
    j_sym = ca.SX.sym("j", 3 * nu)
    fs = f(s_sym, j_sym, p)
    A = ca.Function("body_jacobians", [s_sym, j_sym, p],
                    [fs, ca.jacobian(fs, s_sym), ca.jacobian(fs, j_sym)])

    def rhs(s, Psi, tau, Phi):
        sdot, As, Aj = A(s, _joint_motion(model, tau, Phi, E0, g), p)
        Aphi, Aphid, Aphidd = Aj[:, :nu], Aj[:, nu:2 * nu], Aj[:, 2 * nu:]
        Be = -Phi[0] * Aphi - Phi[2] * Aphid + (kd * Phi[2] + kp * Phi[0]) * Aphidd
        Bed = -Phi[1] * Aphi - Phi[3] * Aphid + (kd * Phi[3] + kp * Phi[1]) * Aphidd
        return sdot, As @ Psi + ca.horzcat(ca.SX.zeros(ns, ns), Be, Bed)

    s = w[:ns]
    Psi = ca.reshape(w[ns:ns + ns * nd], ns, nd)
    t, h = d[0], d[1]
    P0, Pm, P1 = d[2:6], d[6:10], d[10:14]
    k1 = rhs(s, Psi, t, P0)
    k2 = rhs(s + h / 2 * k1[0], Psi + h / 2 * k1[1], t + h / 2, Pm)
    k3 = rhs(s + h / 2 * k2[0], Psi + h / 2 * k2[1], t + h / 2, Pm)
    k4 = rhs(s + h * k3[0], Psi + h * k3[1], t + h, P1)
    s1 = s + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    Psi1 = Psi + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    w1 = ca.vertcat(s1, ca.vec(Psi1), E0, P)
    return ca.Function("reduced_rk4_step", [w, d], [w1], ["w", "d"], ["w_next"])


def _build(model: Model, steps: int) -> ca.Function:
    J_idx, R = joint_and_body_indices(model)
    nq, nu, n_p, n_r = model.n_q, model.n_u, model.n_p, model.n_reduced
    ns = 2 * len(R)
    nd = ns + 2 * nu
    ng = N_GAIT_PARAMS + model.n_links - 1
    # initial state: y -> x0 -> (s0, E0) and its Jacobian
    y = ca.SX.sym("y", model.n_x)
    P = ca.SX.sym("P", n_p + ng)
    g = P[n_p:]
    x0 = model.lift(y[:n_r], y[n_r], y[n_r + 1:n_r + 3])
    ref0 = symbolic_reference(0.0, g, model.n_links)
    E0 = ca.vertcat(ref0[0] - ca.vertcat(*[x0[i] for i in J_idx]),
                    ref0[1] - ca.vertcat(*[x0[nq + i] for i in J_idx]))
    s0 = ca.vertcat(*[x0[i] for i in R], *[x0[nq + i] for i in R])
    z0 = ca.vertcat(s0, E0)
    pre = ca.Function("reduced_start", [y, P], [z0, ca.jacobian(z0, y)])
    # end of the period: (s_T, Psi_T, E0) -> y_T and d y_T / d y
    sT, PsiT = ca.SX.sym("sT", ns), ca.SX.sym("PsiT", ns, nd)
    E0s, PhiT, dz0 = ca.SX.sym("E0", 2 * nu), ca.SX.sym("PhiT", 4), ca.SX.sym("dz0", nd, nd)
    period = 2 * ca.pi / g[1]
    jT = _joint_motion(model, period, PhiT, E0s, g)
    rT, psiT, posT = model.reduce(full_state(model, jT[:nu], jT[nu:2 * nu], sT))
    yT = ca.vertcat(rT, psiT, posT)
    dzT = ca.vertcat(PsiT, ca.horzcat(ca.SX.zeros(2 * nu, ns), ca.SX.eye(2 * nu)))
    J = ca.jacobian(yT, ca.vertcat(sT, E0s)) @ dzT @ dz0
    post = ca.Function("reduced_end", [sT, PsiT, E0s, P, PhiT, dz0], [yT, J])
    # the whole period: MX graph of the three pieces and the fold of the step
    ym, Pm = ca.MX.sym("y", model.n_x), ca.MX.sym("P", n_p + ng)
    D, PhiTm = ca.MX.sym("D", STEP_DATA_ROWS, steps), ca.MX.sym("phi_T", 4)
    z0m, dz0m = pre(ym, Pm)
    Psi0 = ca.horzcat(ca.MX.eye(ns), ca.MX.zeros(ns, 2 * nu))
    w0 = ca.vertcat(z0m[:ns], ca.vec(Psi0), z0m[ns:], Pm)
    fold = _step_function(model).fold(steps)
    wT = fold(w0, D)
    yTm, Jm = post(wT[:ns], ca.reshape(wT[ns:ns + ns * nd], ns, nd), z0m[ns:], Pm, PhiTm, dz0m)
    return ca.Function(f"{model.name.replace('-', '_')}_reduced_monodromy_{steps}",
                       [ym, Pm, D, PhiTm], [yTm, Jm], ["y", "P", "D", "phi_T"], ["yT", "J"])


def period_map_and_monodromy(model: Model, y, P) -> tuple[np.ndarray, np.ndarray]:
    """``(y(T), d y(T) / d y(0))`` from the reduced closed loop (see
    :func:`monodromy_function`).

    Args:
        model: the model (:func:`applies`).
        y: ``[r; psi; p_x; p_y]`` at t = 0.
        P: ``[p; g]``, the coefficients and the gait parameter vector.
    """
    P = np.asarray(P, dtype=float).ravel()
    omega, kp, kd = (float(P[model.n_p + k]) for k in (1, 4, 5))
    period = 2 * math.pi / omega
    D = mesh_data(period, kp, kd, omega)
    PhiT = _expm_error(kp, kd, np.array([period]))[0].ravel()
    yT, J = monodromy_function(model, D.shape[1])(y, P, D, PhiT)
    return np.array(yT).ravel(), np.array(J)


def checked_jacobian(model: Model, period_map, exact):
    """``jac(y, P, z0) -> (y(T), J)``: ``y(T)`` from ``period_map`` (IDAS), ``J``
    from :func:`period_map_and_monodromy` where its own ``y(T)`` agrees with
    IDAS's to ``1e-8 (1 + |y(T)|)``; otherwise (the mesh too coarse for the
    gait, or a period longer than the largest mesh serves) from ``exact()``,
    IDAS's sensitivities.

    Args:
        model: the model (:func:`applies`).
        period_map: the Function ``(y, P, z0) -> y(T)``.
        exact: returns the Function ``(y, P, z0) -> (y(T), J)`` to fall back on.
    """

    def jac(y, P, z0):
        yT = np.array(period_map(y, P, z0)).ravel()
        try:
            yT_reduced, J = period_map_and_monodromy(model, y, P)
        except ValueError:          # a period longer than the largest mesh serves
            yT_reduced = np.full_like(yT, np.nan)
        if np.max(np.abs(yT_reduced - yT)) <= 1e-8 * (1.0 + np.max(np.abs(yT))):
            return yT, J
        return exact()(y, P, z0)

    return jac
