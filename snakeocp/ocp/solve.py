"""Transcribe a :class:`GaitProblem` by direct collocation and solve it with IPOPT.

Dynamics: the model's implicit residual ``r(x, vdot, u, p) = 0`` is enforced at
every collocation point with ``vdot`` and ``u`` as decision variables, plus
``S vdot = ubar`` (the PD law (41), parametric gaits). The residual is linear
in ``vdot`` and ``u`` and as sparse as the model's equations; the explicit
closed loop would carry the symbolic solution of the (n_q + N - 1) KKT system of
the computed torque into every point, a far denser graph for the same
problem, and its exact Hessian would be much costlier.

Periodicity: every state except the CM position returns to its initial value
(shape, link or body angles, all velocities); with ``no_net_heading_change``
off the heading may turn by a free angle per period (body-frame velocities
periodic). Parametric gaits (zero offset) turn by exactly zero per period by
symmetry (the orbit shifted by half a period is its mirror image), so for them
the turn is left free rather than imposed twice (a redundant equality makes the
KKT system singular); the solution reports the heading change found. The initial CM position and heading are fixed at zero (they are
symmetries of the swimming problem); free-form gaits also fix ``phi_1(0) = 0``
(time-shift symmetry).
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from ..gaits import Gait, JointPD, gait_parameter_vector
from ..scenarios import PAPER_AMPLITUDE
from ..simulate import closed_loop_functions, simulate
from .._ipopt import IterateRecorder, bound_violation
from ._blas import blas_threads
from .collocation import DirectCollocation
from .options import SolverOptions
from .problem import GaitProblem
from .solution import GaitSolution, Resimulation, SampledGait

__all__ = ["solve_gait", "periodic_warm_start", "resimulate"]

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

_STATUS_WORDS = {
    "Infeasible_Problem_Detected": "IPOPT found the constraints locally infeasible: no "
                                   "periodic gait meets all the limits together",
    "Maximum_Iterations_Exceeded": "IPOPT reached its iteration limit before converging",
    "Restoration_Failed": "IPOPT's feasibility restoration failed (the limits are "
                          "probably incompatible, or the problem is badly scaled)",
    "Search_Direction_Becomes_Too_Small": "IPOPT's search direction became too small",
    "Maximum_CpuTime_Exceeded": "IPOPT reached its CPU time limit",
    "Error_In_Step_Computation": "IPOPT could not compute a step",
    "Diverging_Iterates": "the iterates diverged",
    "Invalid_Number_Detected": "a NaN or Inf appeared in the problem functions",
}


# --------------------------------------------------------------------------- helpers
def _position_indices(model):
    names = list(model.state_names)
    return names.index("p_x"), names.index("p_y")


def _heading_fn(model):
    x = ca.SX.sym("x", model.n_x)
    p = ca.SX.sym("p", model.n_p)
    h = model.outputs(x, ca.DM.zeros(model.n_u), p)[2]
    return ca.Function("heading", [x, p], [h])


def _anchor(model, X: np.ndarray, p) -> np.ndarray:
    """Rotate and translate sampled states so that heading and CM position are 0 at
    the first sample (the model's symmetries)."""
    X = np.array(X, dtype=float)
    h0 = float(_heading_fn(model)(X[0], p))
    ix, iy = _position_indices(model)
    c, s = math.cos(-h0), math.sin(-h0)
    px, py = X[:, ix] - X[0, ix], X[:, iy] - X[0, iy]
    X[:, ix], X[:, iy] = c * px - s * py, s * px + c * py
    names = list(model.state_names)
    if model.name == "complex":
        n = model.n_links
        X[:, :n] -= h0
        jx, jy = names.index("p_x_dot"), names.index("p_y_dot")
        vx, vy = X[:, jx].copy(), X[:, jy].copy()
        X[:, jx], X[:, jy] = c * vx - s * vy, s * vx + c * vy
    else:
        X[:, names.index("theta")] -= h0
    return X


def default_initial_gait(problem: GaitProblem) -> Gait:
    """The paper's gait (omega 120 deg/s, beta 40 deg, Fig. 5/6 amplitude), moved
    inside the problem's bounds."""
    pattern = "lateral" if problem.pattern == "free" else problem.pattern
    a_lo, a_hi = problem.alpha_bounds() if problem.parametric else (0.0, math.inf)
    alpha = PAPER_AMPLITUDE.get(problem.model.name, 0.05)
    if problem.max_amplitude is not None:
        w = GaitProblem(problem.model, pattern=pattern).amplitude_weights().max()
        alpha = min(alpha, 0.9 * problem.max_amplitude / w)
    alpha = min(max(alpha, a_lo), a_hi)
    w_lo, w_hi = problem.frequency_bounds
    omega = min(max(math.radians(120.0), w_lo), w_hi)
    b_lo, b_hi = problem.phase_bounds
    beta = min(max(math.radians(40.0), b_lo), b_hi)
    return Gait(pattern, alpha, omega, beta)


def periodic_warm_start(problem: GaitProblem, gait: Gait, periods: int = 12,
                        samples_per_period: int = 400):
    """Simulate ``periods`` periods of ``gait`` from rest and return the last one,
    anchored (heading and CM position zero at its start), as (t, x) with t from 0
    to the period."""
    T = gait.period
    k = samples_per_period
    timepts = np.linspace(0.0, periods * T, periods * k + 1)
    ctrl = problem.controller if problem.controller.kind == "acceleration" else JointPD()
    traj = simulate(problem.model, gait, ctrl, timepts=timepts,
                    params=problem.params_vector, rtol=1e-8, atol=1e-8)
    X = traj.x[-(k + 1):]
    return np.linspace(0.0, T, k + 1), _anchor(problem.model, X, problem.params_vector)


# ----------------------------------------------------------------- the transcription
class _Transcribed:
    """The NLP of ``problem`` under ``tr``: decision layout, constraints, bounds."""

    def __init__(self, problem: GaitProblem, tr: DirectCollocation):
        self.problem, self.tr = problem, tr
        model = problem.model
        self.model = model
        nx, nq, nu, npar = model.n_x, model.n_q, model.n_u, model.n_p
        K, d = tr.intervals, tr.degree
        C, D, B = tr.tables()
        h = tr.h
        pts = tr.points
        S = ca.DM(model.joint_selector)
        eps = problem.power_smoothing

        # ---- one interval, in SX
        X0 = ca.SX.sym("X0", nx)
        Xc = ca.SX.sym("Xc", nx, d)
        Vc = ca.SX.sym("Vc", nq, d)
        Uc = ca.SX.sym("Uc", nu, d)
        T = ca.SX.sym("T")
        gp = ca.SX.sym("gp", 3)          # alpha, omega, beta
        tau0 = ca.SX.sym("tau0")
        p = ca.SX.sym("p", npar)
        Xall = ca.horzcat(X0, Xc)
        ubar_fn = closed_loop_functions(model, "acceleration")["ubar"]
        w = problem.amplitude_weights() if problem.parametric else np.zeros(nu)
        g_vec = ca.vertcat(gp[0], gp[1], gp[2], 0.0, problem.controller.kp,
                           problem.controller.kd, ca.DM(w))
        defects, residuals, pd, phis, fwds, pows = [], [], [], [], [], []
        int_u = int_p = int_pabs = 0
        phis.append(S @ X0[:nq])
        for j in range(d):
            xj, vj, uj = Xc[:, j], Vc[:, j], Uc[:, j]
            slope = Xall @ ca.DM(C[:, j])
            f = ca.vertcat(model.kinematics(xj, p), vj)
            defects.append(slope - h * T * f)
            residuals.append(model.residual(xj, vj, uj, p))
            if problem.parametric:
                t_phys = T * (tau0 + h * pts[j])
                pd.append(S @ vj - ubar_fn(t_phys, xj, g_vec, p))
            outs = model.outputs(xj, uj, p)
            fwd, pw = outs[3], outs[9]
            phis.append(outs[7])
            fwds.append(fwd)
            pows.append(pw)
            int_u += h * B[j] * fwd
            int_p += h * B[j] * pw
            # no regeneration: every actuator pays |u_i phi_dot_i| (as
            # Trajectory.mean_power(absolute=True)), smoothed |z| ~ sqrt(z^2+eps^2)-eps
            pj = uj * (S @ xj[nq:])
            int_pabs += h * B[j] * ca.sum1(ca.sqrt(pj**2 + eps**2) - eps)
        xend = Xall @ ca.DM(D)
        eqs = ca.vertcat(*[ca.vec(z) for z in defects + residuals + pd])
        self.interval = ca.Function(
            "interval", [X0, Xc, Vc, Uc, T, gp, tau0, p],
            [eqs, xend, int_u, int_p, int_pabs, ca.horzcat(*phis)],
            ["X0", "Xc", "Vc", "Uc", "T", "gp", "tau0", "p"],
            ["eqs", "xend", "int_u", "int_p", "int_pabs", "phi"])

        # ---- decision variables (MX). The gait parameters (or the period) are
        # copied per interval and linked by equalities, and the period means are
        # variables tied to their quadrature sums: this keeps the KKT matrix banded
        # (no dense rows or Hessian blocks), which MUMPS factorises quickly.
        self.blocks = [("Xs", (nx, K)), ("Xc", (nx, K * d)), ("Vc", (nq, K * d)),
                       ("Uc", (nu, K * d))]
        if problem.parametric:
            self.blocks.append(("gp", (3, K)))
        else:
            self.blocks.append(("T", (1, K)))
        # running integrals of U, P, |P| over the period (banded, unlike one sum)
        self.blocks.append(("acc", (3, K + 1)))
        # For a sinusoid with zero offset the half-period shift is the mirror image,
        # so a periodic orbit turns by exactly zero per period: imposing it would be
        # a redundant (rank-deficient) constraint. The turn is then a free variable
        # and the solution reports the heading change it found.
        self.free_turn = problem.parametric or not problem.no_net_heading_change
        if self.free_turn:
            self.blocks.append(("turn", (1, 1)))
        self.offsets, off = {}, 0
        for name, shape in self.blocks:
            self.offsets[name] = (off, shape)
            off += shape[0] * shape[1]
        self.n_w = off
        # one symbol for the whole decision vector; the blocks are reshaped slices
        self.w = ca.MX.sym("w", self.n_w)
        V = {name: ca.reshape(self.w[o:o + s[0] * s[1]], s[0], s[1])
             for name, (o, s) in self.offsets.items()}
        self.sym = V
        if problem.parametric:
            link = V["gp"][:, 1:] - V["gp"][:, :-1]
            self.T_expr = 2 * math.pi / V["gp"][1, 0]
        else:
            link = V["T"][:, 1:] - V["T"][:, :-1]
            self.T_expr = V["T"][0, 0]
        p_num = ca.DM(problem.params_vector)

        # ---- the interval as a function of its own slice z of the decision vector
        # (state at the start, collocation states, accelerations, actuators, gait
        # parameters or period) and constants c (its start time, the coefficients).
        # Its Jacobian and Lagrangian Hessian are built once, in SX, for one
        # interval, and mapped: see _StructuredDerivatives.
        n_gq = 3 if problem.parametric else 1
        gq = ca.SX.sym("gq", n_gq)
        if problem.parametric:
            T_cell, gp_cell = 2 * math.pi / gq[1], gq
        else:
            T_cell, gp_cell = gq[0], ca.SX.zeros(3)
        z = ca.vertcat(X0, ca.vec(Xc), ca.vec(Vc), ca.vec(Uc), gq)
        c = ca.vertcat(tau0, p)
        cell_out = self.interval(X0, Xc, Vc, Uc, T_cell, gp_cell, tau0, p)
        n_eq = cell_out[0].shape[0]
        y = ca.vertcat(*[ca.vec(o) for o in cell_out])
        self.cell = ca.Function("cell", [z, c], [y], ["z", "c"], ["y"])
        self.n_z, self.n_y = z.shape[0], y.shape[0]
        idx = np.zeros((self.n_z, K), dtype=int)
        for k in range(K):
            parts = [self._indices("Xs", slice(None), slice(k, k + 1)),
                     self._indices("Xc", slice(None), slice(k * d, (k + 1) * d)),
                     self._indices("Vc", slice(None), slice(k * d, (k + 1) * d)),
                     self._indices("Uc", slice(None), slice(k * d, (k + 1) * d)),
                     self._indices("gp" if problem.parametric else "T",
                                   slice(None), slice(k, k + 1))]
            idx[:, k] = np.concatenate(parts)
        self.cell_index = idx
        self.Z = ca.reshape(self.w[idx.ravel(order="F").tolist()], self.n_z, K)
        self.C = ca.DM(np.vstack([np.arange(K) * h,
                                  np.tile(np.asarray(problem.params_vector)[:, None], K)]))
        Y_real = self.cell.map(K)(self.Z, self.C)             # n_y x K
        # The constraints are built on a symbol Y for the interval outputs; they
        # are affine in Y (g = A vec(Y) + h(w)), which the structured derivatives use.
        self.Y = ca.MX.sym("Y", self.n_y, K)
        Y = self.Y
        r = 0
        rows = {}
        for name, n in (("eqs", n_eq), ("xend", nx), ("iu", 1), ("ip", 1), ("ipa", 1),
                        ("phi", nu * (d + 1))):
            rows[name] = Y[r:r + n, :]
            r += n
        eqs_all, xend_all, phi_all = rows["eqs"], rows["xend"], rows["phi"]
        increments = ca.vertcat(rows["iu"], rows["ip"], rows["ipa"])      # 3 x K
        acc = V["acc"]
        self.mean_u = acc[0, K]
        self.mean_p = acc[1, K]
        self.mean_pabs = acc[2, K]
        P_obj = self.mean_p if problem.power == "signed" else self.mean_pabs
        self.P_obj = P_obj

        g, lbg, ubg, self.groups = [], [], [], []

        def add(name, expr, lo, hi):
            expr = ca.vec(expr)
            n = expr.shape[0]
            g.append(expr)
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))
            self.groups.append((name, n))

        add("dynamics", eqs_all, 0.0, 0.0)
        add("parameter_link", link, 0.0, 0.0)
        add("running_means", acc[:, 1:] - acc[:, :-1] - increments, 0.0, 0.0)
        add("continuity", V["Xs"][:, 1:] - xend_all[:, :-1], 0.0, 0.0)
        ix, iy = _position_indices(model)
        x_start, x_end = V["Xs"][:, 0], xend_all[:, -1]
        keep = [i for i in range(nx) if i not in (ix, iy)]
        per = x_end - x_start
        if self.free_turn:
            per = self._rotated_periodicity(x_start, x_end, V["turn"])
        add("periodicity", per[keep], 0.0, 0.0)
        add("heading_anchor", _heading_fn(model)(x_start, p_num), 0.0, 0.0)
        if not problem.parametric:
            add("time_anchor", (S @ x_start[:nq])[0], 0.0, 0.0)
            if problem.max_amplitude is not None:
                A = problem.max_amplitude
                add("joint_amplitude", phi_all, -A, A)
        if problem.power_budget is not None:
            add("power_budget", P_obj, -np.inf, problem.power_budget)
        u_floor = problem.speed if problem.speed is not None else (
            1e-4 if problem.objective == "cot" else None)
        if u_floor is not None:
            add("speed", self.mean_u, u_floor, np.inf)
        self.g_of_Y = ca.vertcat(*g)
        self.g = ca.substitute(self.g_of_Y, self.Y, Y_real)
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        inc_real = ca.substitute(increments, self.Y, Y_real)
        self.sums_fn = ca.Function("sums", [self.w], [ca.horzcat(
            ca.DM.zeros(3, 1), ca.cumsum(inc_real, 1))])

        # ---- bounds
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        self.lbw, self.ubw = lbw, ubw
        for idx in (ix, iy):
            self._set_bound("Xs", (idx, 0), 0.0, 0.0)
        for r in range(3):
            self._set_bound("acc", (r, 0), 0.0, 0.0)
        if problem.max_actuator is not None:
            self._set_bound("Uc", None, -problem.max_actuator, problem.max_actuator)
        w_lo, w_hi = problem.frequency_bounds
        if problem.parametric:
            a_lo, a_hi = problem.alpha_bounds()
            b_lo, b_hi = problem.phase_bounds
            for k in range(K):
                self._set_bound("gp", (0, k), a_lo, a_hi)
                self._set_bound("gp", (1, k), w_lo, w_hi)
                self._set_bound("gp", (2, k), b_lo, b_hi)
        else:
            for k in range(K):
                self._set_bound("T", (0, k), 2 * math.pi / w_hi, 2 * math.pi / w_lo)
        if self.free_turn:
            self._set_bound("turn", (0, 0), -math.pi, math.pi)

        self.report = ca.Function("report", [self.w],
                                  [self.mean_u, self.mean_p, self.mean_pabs, self.T_expr,
                                   self.g])

    def _rotated_periodicity(self, x0, x1, turn):
        model = self.model
        names = list(model.state_names)
        if model.name == "complex":
            n = model.n_links
            per = x1 - x0
            per[:n] = x1[:n] - x0[:n] - turn
            jx, jy = names.index("p_x_dot"), names.index("p_y_dot")
            c, s = ca.cos(turn), ca.sin(turn)
            per[jx] = x1[jx] - (c * x0[jx] - s * x0[jy])
            per[jy] = x1[jy] - (s * x0[jx] + c * x0[jy])
            return per
        per = x1 - x0
        it = names.index("theta")
        per[it] = x1[it] - x0[it] - turn
        return per

    def _set_bound(self, name, index, lo, hi):
        off, shape = self.offsets[name]
        if index is None:
            sl = slice(off, off + shape[0] * shape[1])
        else:
            r, c = index
            sl = off + c * shape[0] + r
        self.lbw[sl] = lo
        self.ubw[sl] = hi

    def _indices(self, name, rows, cols) -> np.ndarray:
        """Positions in the decision vector of block ``name``[rows, cols], column-major."""
        off, shape = self.offsets[name]
        grid = off + np.arange(shape[0] * shape[1]).reshape(shape, order="F")
        return grid[rows, cols].ravel(order="F")

    def pack(self, values: dict) -> np.ndarray:
        w = np.zeros(self.n_w)
        for name, (off, shape) in self.offsets.items():
            val = np.broadcast_to(np.asarray(values.get(name, 0.0), dtype=float), shape)
            w[off:off + shape[0] * shape[1]] = val.ravel(order="F")
        return w

    def unpack(self, w: np.ndarray) -> dict:
        out = {}
        for name, (off, shape) in self.offsets.items():
            out[name] = np.asarray(w[off:off + shape[0] * shape[1]]).reshape(shape, order="F")
        return out

    # ------------------------------------------------------------------ warm start
    def initial_guess(self, tau_of_state, state_at, vdot_u_at, gait_params=None, T=None):
        """Decision vector from callables giving the state and (vdot, u) at normalised
        times (arrays)."""
        tr = self.tr
        K, d = tr.intervals, tr.degree
        t_starts = np.arange(K) * tr.h
        t_coll = tr.collocation_times().ravel()
        Xs = state_at(t_starts).T
        Xc = state_at(t_coll).T
        Vd, Uu = vdot_u_at(t_coll)
        vals = {"Xs": Xs, "Xc": Xc, "Vc": Vd.T, "Uc": Uu.T}
        if self.problem.parametric:
            vals["gp"] = np.asarray(gait_params, dtype=float).reshape(3, 1)
        else:
            vals["T"] = T
        w = self.pack(vals)
        off, _ = self.offsets["acc"]
        w[off:off + 3 * (self.tr.intervals + 1)] = np.array(
            self.sums_fn(w)).ravel(order="F")
        return w


class _StructuredDerivatives:
    """Exact Jacobian and Lagrangian Hessian of the transcribed NLP, assembled from
    one interval's derivatives.

    The constraints are ``g(w) = A vec(Y(w)) + h(w)``: ``Y`` stacks the interval
    outputs (collocation equations, end state, quadrature increments, joint
    values), each interval a function of its own slice ``z_k`` of ``w``; ``A`` is
    constant (checked) and ``h`` holds the few terms outside the intervals
    (links, periodicity, anchors, limits). Then

        J_g = A diag(J_k) P + dh/dw,
        H   = P' diag(H_k(mu_k)) P + d2(lam_f f + lam_g' h)/dw2,  mu = A' lam_g,

    with ``P`` the selection of the slices ``z_k`` from ``w`` and ``J_k``, ``H_k``
    the Jacobian and the Hessian of ``mu_k' y`` of one interval, built once in SX
    (small, sparse, fast to evaluate) and mapped over the intervals. CasADi's own
    AD on the whole NLP gives the same matrices (tested) but either propagates
    every colour of the Jacobian through every interval at run time (MX) or takes
    seconds to build (SX, whole-NLP symbolic derivatives).
    """

    def __init__(self, nlp: "_Transcribed", f):
        K = nlp.tr.intervals
        W, Y = nlp.w, nlp.Y
        zs, cs = nlp.cell.sx_in()
        y = nlp.cell(zs, cs)
        mu = ca.SX.sym("mu", nlp.n_y)
        jcell = ca.Function("cell_jac", [zs, cs], [ca.jacobian(y, zs)])
        hcell = ca.Function("cell_hess", [zs, cs, mu],
                            [ca.hessian(ca.dot(mu, y), zs)[0]])
        A_expr = ca.jacobian(nlp.g_of_Y, Y)
        if ca.depends_on(A_expr, ca.vertcat(W, ca.vec(Y))):
            raise AssertionError("the constraints are not affine in the interval outputs")
        A = ca.sparsify(ca.evalf(A_expr))
        h = ca.substitute(nlp.g_of_Y, Y, ca.DM.zeros(Y.shape))
        nz = nlp.n_z
        rows = np.arange(nz * K)
        cols = nlp.cell_index.ravel(order="F")
        P = ca.DM(ca.Sparsity.triplet(nz * K, nlp.n_w, rows.tolist(), cols.tolist()), 1.0)
        p = ca.MX.sym("p", 0, 1)
        Jm = jcell.map(K)(nlp.Z, nlp.C)
        J = ca.mtimes(A, ca.mtimes(ca.diagcat(*ca.horzsplit(Jm, nz)), P)) \
            + ca.jacobian(h, W)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", nlp.g.shape[0])
        Mu = ca.reshape(ca.mtimes(A.T, lam_g), nlp.n_y, K)
        Hm = hcell.map(K)(nlp.Z, nlp.C, Mu)
        H = ca.mtimes(P.T, ca.mtimes(ca.diagcat(*ca.horzsplit(Hm, nz)), P)) \
            + ca.hessian(lam_f * f + ca.dot(lam_g, h), W)[0]
        self.jac_g = ca.Function("nlp_jac_g", [W, p], [nlp.g, J],
                                 ["x", "p"], ["g", "jac_g_x"])
        self.hess_lag = ca.Function("nlp_hess_l", [W, p, lam_f, lam_g], [ca.triu(H)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def options(self) -> dict:
        return {"jac_g": self.jac_g, "hess_lag": self.hess_lag}


# -------------------------------------------------------------------------- solving
def _warm_start_guess(nlp: _Transcribed, problem, initial_gait, warm_start):
    model = problem.model
    p = problem.params_vector
    if warm_start is not None:
        # a previous solution on any grid: its refined samples, the actuators
        # recomputed from its joint accelerations by the computed torque
        T = warm_start.period
        ref = warm_start.refined

        def state_at(tau):
            return warm_start.sample_state(np.atleast_1d(tau) * T)

        def vdot_u_at(tau):
            t = np.atleast_1d(tau) * T
            acc = np.stack([np.interp(t, ref.t, ref.joint_accelerations[:, i])
                            for i in range(model.n_u)], axis=1)
            vd, uu = [], []
            for xk, ak in zip(state_at(tau), acc):
                a, b = model.computed_torque(xk, ak, p)
                vd.append(np.array(a).ravel())
                uu.append(np.array(b).ravel())
            return np.array(vd), np.array(uu)

        gait = warm_start.gait or default_initial_gait(problem)
        gp = [gait.amplitude, 2 * math.pi / T, gait.phase_shift]
        return nlp.initial_guess(None, state_at, vdot_u_at, gp, T)

    gait = initial_gait or default_initial_gait(problem)
    T = gait.period
    ts, Xs = periodic_warm_start(problem, gait)

    def state_at(tau):
        return np.stack([np.interp(np.atleast_1d(tau) * T, ts, Xs[:, i])
                         for i in range(model.n_x)], axis=1)

    ctrl = problem.controller if problem.controller.kind == "acceleration" else JointPD()
    gvec = gait_parameter_vector(gait, ctrl, model.n_links, 0.0)
    fns = closed_loop_functions(model, "acceleration")

    def vdot_u_at(tau):
        vd, uu = [], []
        for tk, xk in zip(np.atleast_1d(tau) * T, state_at(tau)):
            a, b = fns["vdot_u"](tk, xk, gvec, p)
            vd.append(np.array(a).ravel())
            uu.append(np.array(b).ravel())
        return np.array(vd), np.array(uu)

    gp = [gait.amplitude, gait.frequency, gait.phase_shift]
    return nlp.initial_guess(None, state_at, vdot_u_at, gp, T)


def _sampled(model, p, t, X, U, Vd):
    S = model.joint_selector
    out = model.evaluate_outputs(X, U, p)
    k = len(t)
    return SampledGait(
        t=np.asarray(t), x=X, u=U, joint_accelerations=Vd @ S.T,
        joint_coordinates=np.asarray(out["joint_coordinates"]).reshape(k, -1),
        joint_velocities=np.asarray(out["joint_velocities"]).reshape(k, -1),
        forward_velocity=np.asarray(out["forward_velocity"]).reshape(k),
        power=np.asarray(out["power"]).reshape(k),
        heading=np.asarray(out["heading"]).reshape(k),
        cm_position=np.asarray(out["cm_position"]).reshape(k, 2))


def _grids(nlp: _Transcribed, parts: dict, T: float, refine: int):
    """Collocation grid and refined grid from the decision values."""
    tr, model = nlp.tr, nlp.model
    K, d = tr.intervals, tr.degree
    p = nlp.problem.params_vector
    Xs, Xc, Vc, Uc = parts["Xs"], parts["Xc"], parts["Vc"], parts["Uc"]
    _, D, _ = tr.tables()
    t_grid, x_grid, u_grid, v_grid = [], [], [], []
    t_ref, x_ref, u_ref, v_ref = [], [], [], []
    loc = np.linspace(0.0, 1.0, refine, endpoint=False)
    Ls, La = tr.interpolation_matrices(loc)
    Ls0, La0 = tr.interpolation_matrices(np.array([0.0]))
    for k in range(K):
        nodes = np.column_stack([Xs[:, k], Xc[:, k * d:(k + 1) * d]])     # nx x (d+1)
        Vk, Uk = Vc[:, k * d:(k + 1) * d], Uc[:, k * d:(k + 1) * d]
        # algebraic values at the interval start extrapolated from the points
        t_grid.append((k + tr.nodes) * tr.h * T)
        x_grid.append(nodes.T)
        u_grid.append(np.vstack([(La0 @ Uk.T), Uk.T]))
        v_grid.append(np.vstack([(La0 @ Vk.T), Vk.T]))
        t_ref.append((k + loc) * tr.h * T)
        x_ref.append(Ls @ nodes.T)
        u_ref.append(La @ Uk.T)
        v_ref.append(La @ Vk.T)
    x_end = np.column_stack([Xs[:, -1], Xc[:, -d:]]) @ D
    # the period end: the last state polynomial's end value
    t_grid.append([T])
    x_grid.append(x_end[None, :])
    u_grid.append(u_grid[0][:1])
    v_grid.append(v_grid[0][:1])
    t_ref.append([T])
    x_ref.append(x_end[None, :])
    u_ref.append(u_ref[0][:1])
    v_ref.append(v_ref[0][:1])
    cat = lambda z: np.concatenate(z)  # noqa: E731
    grid = _sampled(model, p, cat(t_grid), cat(x_grid), cat(u_grid), cat(v_grid))
    refined = _sampled(model, p, cat(t_ref), cat(x_ref), cat(u_ref), cat(v_ref))
    return grid, refined


def _violations(nlp: _Transcribed, gval: np.ndarray, w: np.ndarray) -> dict:
    out, off = {}, 0
    for name, n in nlp.groups:
        sl = slice(off, off + n)
        out[name] = bound_violation(gval[sl], nlp.lbg[sl], nlp.ubg[sl])
        off += n
    out["variable_bounds"] = bound_violation(w, nlp.lbw, nlp.ubw)
    return out


def _objective(nlp: _Transcribed, objective: str, u_scale: float = 1.0,
               p_scale: float = 1.0):
    """The objective to minimise, in units of the given speed and power scales."""
    if objective == "speed":
        return -nlp.mean_u / u_scale
    if objective == "cot":
        return (nlp.P_obj / nlp.mean_u) / (p_scale / u_scale)
    return nlp.P_obj / p_scale


#: largest constraint violation for which an iterate counts as feasible when the
#: best iterate of a failed solve is chosen
FEASIBLE = 1e-6

_KEPT_WORDS = {
    "best feasible iterate": "the best iterate IPOPT visited that meets every constraint "
                             f"to {FEASIBLE:g} (lowest objective among those)",
    "least-violation iterate": "the iterate IPOPT visited with the smallest constraint "
                               "violation (none met every constraint)",
    "last iterate": "IPOPT's last iterate",
}


def _failure_words(problem: GaitProblem, status: str, sol: dict,
                   kept: str = "last iterate") -> str:
    words = _STATUS_WORDS.get(status, f"IPOPT stopped with status {status}")
    hints = []
    U, P = sol["mean_forward_velocity"], sol["power_for_limits"]
    if problem.speed is not None and U < problem.speed * (1 - 1e-6):
        hints.append(f"mean forward velocity {U:.5g} m/s below the required "
                     f"{problem.speed:.5g} m/s")
    if problem.power_budget is not None and P > problem.power_budget * (1 + 1e-6):
        hints.append(f"mean power {P:.5g} W above the budget {problem.power_budget:.5g} W")
    bad = {k: v for k, v in sol["violations"].items() if v > 1e-6}
    if bad:
        worst = max(bad, key=bad.get)
        hints.append(f"largest constraint violation {bad[worst]:.3g} in '{worst}'")
    text = f"{words} (IPOPT status {status} after {sol['iterations']} iterations)"
    if hints:
        text += f"; at the {kept}: " + "; ".join(hints)
    return (text + f". The fields hold {_KEPT_WORDS.get(kept, kept)}, which is not a "
            f"converged optimum.")


def solve_gait(problem: GaitProblem, transcription: DirectCollocation | None = None,
               options: SolverOptions | None = None, *, initial_gait: Gait | None = None,
               warm_start: GaitSolution | None = None, resimulate_solution: bool = True,
               refine: int = 10, _allow_fallback: bool = True) -> GaitSolution:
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
    Returns:
        a :class:`GaitSolution`; on failure ``success`` is False, ``message`` says
        why and the fields hold the best iterate visited (``iterate`` says which:
        lowest objective among the feasible ones, else least violation); when a
        required speed was
        given, ``closest_feasible`` holds the fastest gait under the other limits.
    """
    tr = transcription or DirectCollocation()
    options = options or SolverOptions()
    if isinstance(refine, bool) or int(refine) != refine or refine < 1:
        raise ValueError(f"refine must be an integer >= 1, got {refine!r}")
    cpu = {}
    c0 = time.process_time()
    nlp = _Transcribed(problem, tr)
    w0 = _warm_start_guess(nlp, problem, initial_gait, warm_start)
    cpu["warm_start_and_build"] = time.process_time() - c0

    # objective, scaled by the warm start's values
    U0, P0, Pa0, _, _ = (np.array(z).ravel() for z in nlp.report(w0))
    u_scale = max(abs(float(U0[0])), 1e-3) * options.objective_scale
    P_warm = float(P0[0] if problem.power == "signed" else Pa0[0])
    p_scale = max(abs(P_warm), 1e-6) * options.objective_scale
    J = _objective(nlp, problem.objective, u_scale, p_scale)
    if not problem.parametric and problem.smoothing > 0:
        S = ca.DM(problem.model.joint_selector)
        acc = S @ nlp.sym["Vc"]                                   # nu x K d
        jumps = ca.horzcat(acc[:, 1:] - acc[:, :-1], acc[:, :1] - acc[:, -1:])
        a0 = problem.model.joint_selector @ nlp.unpack(w0)["Vc"]
        a_ref2 = max(float(np.mean(np.sum(a0**2, axis=0))), 1e-12)
        J = J + problem.smoothing * ca.sumsqr(jumps) / (acc.shape[1] * a_ref2)
    c0 = time.process_time()
    casadi_opts = options.to_casadi()
    recorder = IterateRecorder(nlp.n_w, nlp.g.shape[0], FEASIBLE, nlp.lbg, nlp.ubg,
                               nlp.lbw, nlp.ubw, name="gait_iterates")
    casadi_opts["iteration_callback"] = recorder
    if options.derivatives == "structured":
        casadi_opts.update(_StructuredDerivatives(nlp, J).options())
    solver = ca.nlpsol("gait_ocp", "ipopt", {"x": nlp.w, "f": J, "g": nlp.g},
                       casadi_opts)
    cpu["build_solver"] = time.process_time() - c0
    c0 = time.process_time()
    with blas_threads(options.blas_threads):
        res = solver(x0=w0, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    cpu["solve"] = time.process_time() - c0
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", -1))
    success = status in SUCCESS_STATUSES

    w = np.array(res["x"]).ravel()
    f_val = float(res["f"])
    kept = "optimum" if success else "last iterate"
    if not success:
        # keep the most useful point IPOPT visited, not just where it stopped
        if recorder.best is not None:
            f_val, w = recorder.best
            kept = "best feasible iterate"
        elif recorder.least_violation is not None:
            _, f_val, w = recorder.least_violation
            kept = "least-violation iterate"
    U, P, Pa, T, gval = (np.array(z).ravel() for z in nlp.report(w))
    U, P, Pa, T = float(U[0]), float(P[0]), float(Pa[0]), float(T[0])
    parts = nlp.unpack(w)
    grid, refined = _grids(nlp, parts, T, refine)
    viol = _violations(nlp, gval, w)
    P_lim = P if problem.power == "signed" else Pa
    info = {"mean_forward_velocity": U, "power_for_limits": P_lim, "violations": viol,
            "iterations": iters}
    if success:
        message = (f"optimal gait found: IPOPT {status} after {iters} iterations")
    else:
        message = _failure_words(problem, status, info, kept)
    alpha = omega = beta = None
    if problem.parametric:
        alpha, omega, beta = (float(v) for v in parts["gp"][:, 0])
    heading = grid.heading
    sol = GaitSolution(
        problem=problem, transcription=tr, success=success, status=status,
        iterations=iters, message=message, alpha=alpha, omega=omega, beta=beta,
        period=T, mean_forward_velocity=U, mean_power=P, mean_absolute_power=Pa,
        cost_of_transport=P_lim / U if U != 0 else math.inf,
        max_abs_actuator=float(np.max(np.abs(grid.u[:-1]))) if grid.u.size else 0.0,
        max_abs_joint=float(np.max(np.abs(refined.joint_coordinates))),
        heading_change=float(heading[-1] - heading[0]),
        constraint_violation=float(max(viol.values())), violations=viol,
        grid=grid, refined=refined, objective=f_val, iterate=kept,
        state_names=problem.model.state_names, cpu_time=cpu, decision=w)
    if not success and problem.speed is not None and _allow_fallback:
        # Diagnose: the fastest gait under the remaining limits. It says how far the
        # required speed is from reach and is a valid gait to keep.
        relaxed = dataclasses.replace(problem, objective="speed", speed=None)
        best = solve_gait(relaxed, tr, options, initial_gait=initial_gait,
                          warm_start=warm_start, resimulate_solution=False,
                          refine=refine, _allow_fallback=False)
        object.__setattr__(sol, "closest_feasible", best)
        if best.success:
            limits = [name for name, val in (("power budget", problem.power_budget),
                                             ("actuator bound", problem.max_actuator),
                                             ("amplitude bound", problem.max_amplitude))
                      if val is not None]
            msg = (f" The fastest gait under the {', '.join(limits) or 'bounds'} reaches "
                   f"{best.mean_forward_velocity:.5g} m/s (mean power "
                   f"{best.mean_power:.5g} W), so the required {problem.speed:.5g} m/s is "
                   f"out of reach; that gait is kept in closest_feasible.")
            object.__setattr__(sol, "message", sol.message + msg)
    if resimulate_solution:
        c0 = time.process_time()
        try:
            rs = resimulate(sol)
        except Exception as err:          # keep the solution; say what went wrong
            rs = Resimulation(None, math.nan, math.nan, math.nan, math.nan, math.nan,
                              math.nan, math.nan, f"re-simulation failed: {err}")
        cpu["resimulate"] = time.process_time() - c0
        object.__setattr__(sol, "resimulation", rs)
    return sol


# ------------------------------------------------------------------------ resimulation
def _freeform_integrator(model, tr: DirectCollocation, samples: int):
    key = ("ocp_freeform_idas", tr.degree, tr.scheme, samples)
    if key in model._cache:
        return model._cache[key]
    nq, nu, d = model.n_q, model.n_u, tr.degree
    tau = ca.SX.sym("tau")
    x = ca.SX.sym("x", model.n_x)
    z = ca.SX.sym("z", nq + nu)
    vdot, u = z[:nq], z[nq:]
    p = ca.SX.sym("p", model.n_p)
    A = ca.SX.sym("A", nu, d)             # joint accelerations at the points
    dur = ca.SX.sym("dur")
    pts = tr.points
    basis = []
    for r in range(d):
        b = 1
        for s in range(d):
            if s != r:
                b = b * (tau - pts[s]) / (pts[r] - pts[s])
        basis.append(b)
    a_tau = A @ ca.vertcat(*basis)
    S = ca.DM(model.joint_selector)
    dae = {"x": x, "z": z, "p": ca.vertcat(p, ca.vec(A), dur), "t": tau,
           "ode": dur * ca.vertcat(model.kinematics(x, p), vdot),
           "alg": ca.vertcat(model.residual(x, vdot, u, p), S @ vdot - a_tau)}
    grid = list(np.linspace(0.0, 1.0, samples + 1)[1:])
    F = ca.integrator("ocp_freeform", "idas", dae, 0.0, grid,
                      {"abstol": 1e-10, "reltol": 1e-10, "calc_ic": True,
                       "max_num_steps": 100000})
    model._cache[key] = F
    return F


def resimulate(sol: GaitSolution, samples_per_interval: int = 20) -> Resimulation:
    """Re-simulate one period of ``sol`` with IDAS from its initial state and compare.

    Parametric gaits run through :func:`snakeocp.simulate.simulate` with the optimal
    gait (offset 0) and the problem's PD law; free-form gaits integrate the model
    DAE with the joint accelerations given by the collocation polynomial of each
    interval (``S vdot = a(t)``).
    """
    problem, tr = sol.problem, sol.transcription
    model, p = problem.model, problem.params_vector
    K, d, T = tr.intervals, tr.degree, sol.period
    m = samples_per_interval
    x0 = sol.initial_state
    if problem.parametric:
        timepts = np.linspace(0.0, T, K * m + 1)
        traj = simulate(model, sol.gait, problem.controller, timepts=timepts, x0=x0,
                        params=p, rtol=1e-10, atol=1e-10, raise_on_failure=False)
        t, X, Uu, status = traj.t, traj.x, traj.u, traj.status
        fwd, pw = traj.forward_velocity, traj.power
    else:
        F = _freeform_integrator(model, tr, m)
        parts_vc = sol.grid.joint_accelerations
        t_list, x_list, u_list = [np.array([0.0])], [x0[None, :]], []
        x = x0.copy()
        status = "success"
        # joint accelerations at the collocation points of interval k: grid rows
        rows = np.arange(K)[:, None] * (d + 1) + 1 + np.arange(d)[None, :]
        z0 = np.concatenate([np.zeros(model.n_q), sol.grid.u[0]])
        u_first = None
        for k in range(K):
            A = parts_vc[rows[k]].T          # nu x d
            try:
                r = F(x0=x, z0=z0, p=np.concatenate([p, A.ravel(order="F"), [tr.h * T]]))
            except RuntimeError as err:
                status = f"IDAS failed in interval {k}: {str(err).splitlines()[-1]}"
                break
            xs = np.array(r["xf"]).T
            zs = np.array(r["zf"]).T
            if u_first is None:
                a, b = model.computed_torque(x, A @ tr.interpolation_matrices([0.0])[1][0], p)
                u_first = np.array(b).ravel()
            t_list.append((k + np.linspace(0, 1, m + 1)[1:]) * tr.h * T)
            x_list.append(xs)
            u_list.append(zs[:, model.n_q:])
            x, z0 = xs[-1], zs[-1]
        t = np.concatenate(t_list)
        X = np.concatenate(x_list)
        Uu = np.concatenate([u_first[None, :]] + u_list) if u_first is not None else \
            np.zeros((1, model.n_u))
        n = min(len(t), len(Uu))
        t, X, Uu = t[:n], X[:n], Uu[:n]
        out = model.evaluate_outputs(X, Uu, p)
        fwd = np.asarray(out["forward_velocity"]).reshape(-1)
        pw = np.asarray(out["power"]).reshape(-1)
        traj = None
    dur = t[-1] - t[0]
    U = float(np.trapezoid(fwd, t) / dur)
    P = float(np.trapezoid(pw, t) / dur)
    S = model.joint_selector
    joint_power = np.abs(Uu * (X[:, model.n_q:] @ S.T)).sum(axis=1)
    Pa = float(np.trapezoid(joint_power, t) / dur)
    # states at the interval starts
    idx = np.arange(0, len(t), m)
    starts = sol.grid.x[np.arange(0, K * (d + 1) + 1, d + 1)]
    nk = min(len(idx), len(starts))
    state_err = float(np.max(np.abs(X[idx[:nk]] - starts[:nk])))
    ix, iy = _position_indices(model)
    keep = [i for i in range(model.n_x) if i not in (ix, iy)]
    per_err = float(np.max(np.abs(X[-1, keep] - X[0, keep])))
    return Resimulation(
        trajectory=traj if problem.parametric else {"t": t, "x": X, "u": Uu},
        mean_forward_velocity=U, mean_power=P, mean_absolute_power=Pa,
        velocity_error=abs(U - sol.mean_forward_velocity) / abs(sol.mean_forward_velocity),
        power_error=abs(P - sol.mean_power) / max(abs(sol.mean_power), 1e-300),
        state_error=state_err, periodicity_error=per_err, status=status)
