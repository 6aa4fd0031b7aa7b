"""The NLP of a :class:`GaitProblem` under a :class:`DirectCollocation`.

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
KKT system singular); the solution reports the heading change found. The
initial CM position and heading are fixed at zero (they are symmetries of the
swimming problem); free-form gaits also fix ``phi_1(0) = 0`` (time-shift
symmetry).

Layout: one interval is a function of its own slice ``z_k`` of the decision
vector (start state, collocation states, accelerations, actuators, gait
parameters or period); the constraints are affine in the stacked interval
outputs ``Y``, which :mod:`snakeocp.ocp.derivatives` uses.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..closedloop import closed_loop_functions
from .problem import GaitProblem

if TYPE_CHECKING:      # DirectCollocation.transcribe builds this class: no import cycle
    from .collocation import DirectCollocation

__all__ = ["TranscribedNLP", "objective_expression"]


class TranscribedNLP:
    """The NLP of ``problem`` under ``tr``: decision layout, constraints, bounds.

    Args:
        problem: the :class:`~snakeocp.ocp.GaitProblem`.
        tr: the :class:`~snakeocp.ocp.DirectCollocation`.

    Attributes (the ones the solver and the derivatives use):
        w: the decision vector (MX symbol), ``n_w`` long; ``sym`` its named blocks.
        g, lbg, ubg: the constraints and their bounds; ``groups`` names their rows.
        lbw, ubw: the variable bounds.
        mean_u, mean_p, mean_pabs: mean forward velocity, signed and absolute power
            (quadratures on the collocation points, as decision variables).
        P_obj: the mean power in the problem's convention.
        cell: one interval ``y = cell(z, c)``; ``cell_index`` the positions of each
            interval's ``z_k`` in ``w``; ``Z``, ``C`` the mapped arguments; ``Y``
            the symbol of the interval outputs and ``g_of_Y`` the constraints on it.
        report: ``w -> (mean_u, mean_p, mean_pabs, T, g)``.
    """

    def __init__(self, problem: GaitProblem, tr: DirectCollocation):
        self.problem, self.tr = problem, tr
        self.model = problem.model
        self.interval = self._interval_function()
        self._layout()
        Y_real = self._cells()
        self._constraints(Y_real)
        self._bounds()
        self.report = ca.Function("report", [self.w],
                                  [self.mean_u, self.mean_p, self.mean_pabs, self.T_expr,
                                   self.g])

    # ------------------------------------------------------------ one interval
    def _interval_function(self) -> ca.Function:
        """One interval in SX: collocation defects, residuals, the PD law, the end
        state, the quadrature increments of U, P, |P| and the joint values."""
        problem, tr, model = self.problem, self.tr, self.model
        nx, nq, nu, npar = model.n_x, model.n_q, model.n_u, model.n_p
        d = tr.degree
        C, D, B = tr.tables()
        h, pts = tr.h, tr.points
        S = ca.DM(model.joint_selector)
        eps = problem.power_smoothing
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
        defects, residuals, pd, phis = [], [], [], []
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
            outs = model.outputs(x=xj, u=uj, p=p)
            fwd, pw = outs["forward_velocity"], outs["power"]
            phis.append(outs["joint_coordinates"])
            int_u += h * B[j] * fwd
            int_p += h * B[j] * pw
            # no regeneration: every actuator pays |u_i phi_dot_i| (as
            # Trajectory.mean_power(absolute=True)), smoothed |z| ~ sqrt(z^2+eps^2)-eps
            pj = uj * (S @ xj[nq:])
            int_pabs += h * B[j] * ca.sum1(ca.sqrt(pj**2 + eps**2) - eps)
        xend = Xall @ ca.DM(D)
        eqs = ca.vertcat(*[ca.vec(z) for z in defects + residuals + pd])
        return ca.Function(
            "interval", [X0, Xc, Vc, Uc, T, gp, tau0, p],
            [eqs, xend, int_u, int_p, int_pabs, ca.horzcat(*phis)],
            ["X0", "Xc", "Vc", "Uc", "T", "gp", "tau0", "p"],
            ["eqs", "xend", "int_u", "int_p", "int_pabs", "phi"])

    # ------------------------------------------------------- decision variables
    def _layout(self) -> None:
        """The decision blocks. The gait parameters (or the period) are copied per
        interval and linked by equalities, and the period means are running sums
        tied to their quadrature increments: this keeps the KKT matrix banded (no
        dense rows or Hessian blocks), which MUMPS factorises quickly."""
        problem, model = self.problem, self.model
        nx, nq, nu = model.n_x, model.n_q, model.n_u
        K, d = self.tr.intervals, self.tr.degree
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
        self.sym = {name: ca.reshape(self.w[o:o + s[0] * s[1]], s[0], s[1])
                    for name, (o, s) in self.offsets.items()}
        if problem.parametric:
            self.T_expr = 2 * math.pi / self.sym["gp"][1, 0]
        else:
            self.T_expr = self.sym["T"][0, 0]

    def _cells(self):
        """The interval as a function of its own slice z of the decision vector and
        constants c (its start time, the coefficients), mapped over the intervals.
        Returns the interval outputs as expressions of ``w``."""
        problem = self.problem
        K, d, h = self.tr.intervals, self.tr.degree, self.tr.h
        X0, Xc, Vc, Uc, _, _, tau0, p = self.interval.sx_in()
        n_gq = 3 if problem.parametric else 1
        gq = ca.SX.sym("gq", n_gq)
        if problem.parametric:
            T_cell, gp_cell = 2 * math.pi / gq[1], gq
        else:
            T_cell, gp_cell = gq[0], ca.SX.zeros(3)
        z = ca.vertcat(X0, ca.vec(Xc), ca.vec(Vc), ca.vec(Uc), gq)
        c = ca.vertcat(tau0, p)
        schedule = problem.schedule_function()
        if schedule is None:
            cell_out = self.interval(X0, Xc, Vc, Uc, T_cell, gp_cell, tau0, p)
        else:
            # the schedule at the decision gait: the model's amplitude, coefficients
            # and the power factor (complex-model watts) as expressions of gq
            sch = schedule(gait=gq, p=p)
            gp_cell = ca.vertcat(sch["joint_amplitude"], gq[1], gq[2])
            cell_out = list(self.interval(X0, Xc, Vc, Uc, T_cell, gp_cell, tau0,
                                          sch["params"]))
            for i in (3, 4):                # int_p, int_pabs
                cell_out[i] = sch["power_factor"] * cell_out[i]
        self.n_eq = cell_out[0].shape[0]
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
        return self.cell.map(K)(self.Z, self.C)             # n_y x K

    # -------------------------------------------------------------- constraints
    def _output_rows(self) -> dict:
        """The rows of the interval-output symbol ``Y`` by name."""
        nx, nu = self.model.n_x, self.model.n_u
        rows, r = {}, 0
        for name, n in (("eqs", self.n_eq), ("xend", nx), ("iu", 1), ("ip", 1),
                        ("ipa", 1), ("phi", nu * (self.tr.degree + 1))):
            rows[name] = self.Y[r:r + n, :]
            r += n
        return rows

    def _constraints(self, Y_real) -> None:
        """The constraints, built on a symbol ``Y`` for the interval outputs; they
        are affine in ``Y`` (g = A vec(Y) + h(w)), which the structured derivatives
        use. ``g`` substitutes the real interval outputs."""
        problem, model = self.problem, self.model
        nx, nq = model.n_x, model.n_q
        K = self.tr.intervals
        V = self.sym
        S = ca.DM(model.joint_selector)
        self.Y = ca.MX.sym("Y", self.n_y, K)
        rows = self._output_rows()
        increments = ca.vertcat(rows["iu"], rows["ip"], rows["ipa"])      # 3 x K
        acc = V["acc"]
        self.mean_u, self.mean_p, self.mean_pabs = acc[0, K], acc[1, K], acc[2, K]
        self.P_obj = self.mean_p if problem.power == "signed" else self.mean_pabs
        blk = "gp" if problem.parametric else "T"
        g, lbg, ubg, self.groups = [], [], [], []

        def add(name, expr, lo, hi):
            expr = ca.vec(expr)
            n = expr.shape[0]
            g.append(expr)
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))
            self.groups.append((name, n))

        add("dynamics", rows["eqs"], 0.0, 0.0)
        add("parameter_link", V[blk][:, 1:] - V[blk][:, :-1], 0.0, 0.0)
        add("running_means", acc[:, 1:] - acc[:, :-1] - increments, 0.0, 0.0)
        add("continuity", V["Xs"][:, 1:] - rows["xend"][:, :-1], 0.0, 0.0)
        ix = model.planar.position
        x_start, x_end = V["Xs"][:, 0], rows["xend"][:, -1]
        keep = [i for i in range(nx) if i not in (ix, ix + 1)]
        # the end state is the start state turned by the free angle (positions left out)
        per = x_end - (model.rotate(x_start, V["turn"]) if self.free_turn else x_start)
        add("periodicity", per[keep], 0.0, 0.0)
        add("heading_anchor", _state_heading(model)(x_start, ca.DM(problem.params_vector)),
            0.0, 0.0)
        if not problem.parametric:
            add("time_anchor", (S @ x_start[:nq])[0], 0.0, 0.0)
            if problem.max_amplitude is not None:
                A = problem.max_amplitude
                add("joint_amplitude", rows["phi"], -A, A)
        if problem.power_budget is not None:
            add("power_budget", self.P_obj, -np.inf, problem.power_budget)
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

    # ------------------------------------------------------------------ bounds
    def _bounds(self) -> None:
        problem = self.problem
        K = self.tr.intervals
        self.lbw = np.full(self.n_w, -np.inf)
        self.ubw = np.full(self.n_w, np.inf)
        ix = self.model.planar.position
        for idx in (ix, ix + 1):
            self._set_bound("Xs", (idx, 0), 0.0, 0.0)
        for r in range(3):
            self._set_bound("acc", (r, 0), 0.0, 0.0)
        if problem.max_actuator is not None:
            self._set_bound("Uc", None, -problem.max_actuator, problem.max_actuator)
        w_lo, w_hi = problem.frequency_bounds
        if problem.parametric:
            (a_lo, a_hi), (w_lo, w_hi), (b_lo, b_hi) = problem.gait_bounds()
            for k in range(K):
                self._set_bound("gp", (0, k), a_lo, a_hi)
                self._set_bound("gp", (1, k), w_lo, w_hi)
                self._set_bound("gp", (2, k), b_lo, b_hi)
        else:
            for k in range(K):
                self._set_bound("T", (0, k), 2 * math.pi / w_hi, 2 * math.pi / w_lo)
        if self.free_turn:
            self._set_bound("turn", (0, 0), -math.pi, math.pi)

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

    # ------------------------------------------------------- decision values
    def pack(self, values: dict) -> np.ndarray:
        """Decision vector from named block values (missing blocks: zero).

        Args:
            values: block name -> array (broadcast to the block's shape).
        """
        w = np.zeros(self.n_w)
        for name, (off, shape) in self.offsets.items():
            val = np.broadcast_to(np.asarray(values.get(name, 0.0), dtype=float), shape)
            w[off:off + shape[0] * shape[1]] = val.ravel(order="F")
        return w

    def unpack(self, w: np.ndarray) -> dict:
        """Named block values of a decision vector.

        Args:
            w: the decision vector, (n_w,).
        """
        out = {}
        for name, (off, shape) in self.offsets.items():
            out[name] = np.asarray(w[off:off + shape[0] * shape[1]]).reshape(shape, order="F")
        return out

    def initial_guess(self, state_at, vdot_u_at, gait_params=None, T=None) -> np.ndarray:
        """Decision vector from the state and (vdot, u) along a period; the running
        means are filled in from their increments.

        Args:
            state_at: normalised times (M,) -> states (M, n_x).
            vdot_u_at: normalised times (M,) -> (vdot (M, n_q), u (M, N-1)).
            gait_params: (alpha, omega, beta) of a parametric problem.
            T: the period [s] of a free-form problem.
        """
        tr = self.tr
        t_starts = np.arange(tr.intervals) * tr.h
        t_coll = tr.collocation_times().ravel()
        Vd, Uu = vdot_u_at(t_coll)
        vals = {"Xs": state_at(t_starts).T, "Xc": state_at(t_coll).T, "Vc": Vd.T,
                "Uc": Uu.T}
        if self.problem.parametric:
            vals["gp"] = np.asarray(gait_params, dtype=float).reshape(3, 1)
        else:
            vals["T"] = T
        w = self.pack(vals)
        off, _ = self.offsets["acc"]
        w[off:off + 3 * (tr.intervals + 1)] = np.array(self.sums_fn(w)).ravel(order="F")
        return w


def _state_heading(model) -> ca.Function:
    """``heading(x, p)``, the model's named output as an SX Function of the state: its
    Hessian is exactly sparse (an MX call of the whole outputs Function would carry
    the structural Hessian of every output into the NLP's, and the changed pattern
    changes MUMPS's pivots and IPOPT's path)."""
    def build():
        x, p = ca.SX.sym("x", model.n_x), ca.SX.sym("p", model.n_p)
        return ca.Function("heading", [x, p], [model.output("heading", x, p=p)])
    return model.cached(("ocp_state_heading",), build)


def objective_expression(nlp: TranscribedNLP, objective: str, u_scale: float = 1.0,
                         p_scale: float = 1.0):
    """The objective to minimise, in units of the given speed and power scales.

    Args:
        nlp: the :class:`TranscribedNLP`.
        objective: ``"speed"``, ``"cot"`` or ``"power"``.
        u_scale: speed scale [m/s].
        p_scale: power scale [W].
    """
    if objective == "speed":
        return -nlp.mean_u / u_scale
    if objective == "cot":
        return (nlp.P_obj / nlp.mean_u) / (p_scale / u_scale)
    return nlp.P_obj / p_scale
