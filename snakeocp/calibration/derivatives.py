"""The calibration NLP for IPOPT with its exact derivatives (constraint Jacobian,
Lagrangian Hessian, objective gradient, and the residual Jacobian of the
report), assembled from one shooting interval's and one sample's, compiled.

The NLP of :class:`~.shooting.CalibrationProblem` has the decision vector
``x = [z; vec(W_r) for each run r; vec(Z_r) for each run r]`` (node states
``W_r``, one local copy ``Z_r[:, k]`` of ``z`` per interval), the constraints
``g = [vec(step_k(X_k, Z_k) - W_k) for each run; vec(Z_r - z) for each run]``
(``X = [0, W]``: the first node is the rest state) and the objective

    f = s/n sum_c |A_c w_c (Y_c - Y_c^ref)|^2,    Y[:, k] = y(X_k, Z_{max(k-1,0)})

(``s`` the objective's scale, 1/2 in :func:`~.fit.fit`). Every interval's step
and every sample's output see only their own node and copy, so

    J_g = J_lin + P_g' diag(J_k) P_x,
    H   = sum_c J_Y,c' M_c J_Y,c + P' diag(H_y,k(G_k)) P + P' diag(H_s,k(lam_k)) P

with ``M_c = 2 s w_c^2 / n A_c' A_c`` (banded: the period filter), ``G = lam_f
M (Y - Y^ref)`` the objective's gradient in the outputs, ``J_k``, ``H_s,k`` the
Jacobian and the Hessian of ``lam_k' step`` of one interval and ``J_Y``,
``H_y,k`` those of ``G_k' y`` of one sample, each built once in SX (the step's
Hessian, the largest, is about 30 000 instructions for N = 10), compiled
(:func:`snakeocp.compiled.compile_function`) and mapped over the intervals;
``f``, ``g`` and ``grad_f = J_Y' M (Y - Y^ref)`` go through the same blocks.
CasADi's own AD on the MX graph gives the same matrices (tested) but runs the
second derivatives of every mapped step on the virtual machine: 0.8 s per
Hessian on the small gait set, against 41 ms for these blocks on the VM and
2.4 ms compiled.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..compiled import compile_function

__all__ = ["ShootingDerivatives", "sparse_matrix"]


def sparse_matrix(a) -> ca.DM:
    """A numpy array as a sparse DM of its nonzeros (what ``sparsify(DM(a))`` gives,
    without converting every entry of a large, mostly empty array).

    Args:
        a: a 2-D array.
    """
    a = np.asarray(a, dtype=float)
    rows, cols = np.nonzero(a)
    return ca.DM.triplet(rows.tolist(), cols.tolist(), ca.DM(a[rows, cols]), *a.shape)


def _nonzeros(m):
    """An SX matrix's structural nonzeros as a column, and their (row, col) pattern."""
    rows, cols = m.sparsity().get_triplet()
    nz = ca.vertcat(*m.nonzeros()) if m.nnz() else ca.SX(0, 1)
    return nz, np.array(rows, dtype=int), np.array(cols, dtype=int)


class _Blocks:
    """The compiled derivatives of one run key's step and output Functions.

    ``step_value(s, ju, zl, h) -> sf`` and ``out_value(s, jn, zl) -> y`` (the step
    and the outputs themselves), ``step(s, ju, zl, h) -> (sf, J)``,
    ``step_hess(s, ju, zl, h, lam) -> H``, ``out(s, jn, zl) -> (y, J)``,
    ``out_hess(s, jn, zl, c) -> H``: Jacobians and upper triangles of the
    Hessians with respect to ``[s; zl]`` as nonzero columns, their patterns in
    ``*_pattern`` (rows, cols).
    """

    def __init__(self, fs: ca.Function, fy: ca.Function):
        s, ju, zl, h = fs.sx_in()
        v = ca.vertcat(s, zl)
        sf = fs(s, ju, zl, h)
        lam = ca.SX.sym("lam", sf.numel())
        jnz, *self.step_pattern = _nonzeros(ca.jacobian(sf, v))
        hnz, *self.step_hess_pattern = _nonzeros(ca.triu(ca.hessian(ca.dot(lam, sf), v)[0]))
        so, jn, zo = fy.sx_in()
        vo = ca.vertcat(so, zo)
        y = fy(so, jn, zo)
        c = ca.SX.sym("c", y.numel())
        ynz, *self.out_pattern = _nonzeros(ca.jacobian(y, vo))
        yhnz, *self.out_hess_pattern = _nonzeros(ca.triu(ca.hessian(ca.dot(c, y), vo)[0]))
        # the step and the outputs themselves (f and g of the NLP), with their Jacobians
        # so that CasADi can differentiate the NLP where it wants to (nlpsol builds
        # its nlp_grad Function from it; IPOPT's derivatives are the ones below)
        self.step_value = compile_function(fs, with_jacobian=True)
        self.out_value = compile_function(fy, with_jacobian=True)
        self.step = compile_function(ca.Function(
            "calibration_step_jac", [s, ju, zl, h], [sf, jnz]), with_jacobian=False)
        self.step_hess = compile_function(ca.Function(
            "calibration_step_hess", [s, ju, zl, h, lam], [hnz]), with_jacobian=False)
        self.out = compile_function(ca.Function(
            "calibration_output_jac", [so, jn, zo], [y, ynz]), with_jacobian=False)
        self.out_hess = compile_function(ca.Function(
            "calibration_output_hess", [so, jn, zo, c], [yhnz]), with_jacobian=False)


class _Triplets:
    """(row, col, value index) lists of a sparse matrix assembled from value columns."""

    def __init__(self):
        self.rows, self.cols, self.index, self.values, self.count = [], [], [], [], 0

    def add(self, values, rows: np.ndarray, cols: np.ndarray, upper=False):
        """Add the ``nnz x m`` block values ``values`` (an MX): its entry ``(e, k)``
        goes to ``(rows[k, e], cols[k, e])``, dropped where either is -1; with
        ``upper`` the pair is ordered into the upper triangle."""
        keep = (rows >= 0) & (cols >= 0)
        r, c = (np.minimum(rows, cols), np.maximum(rows, cols)) if upper else (rows, cols)
        idx = self.count + np.arange(rows.size).reshape(rows.shape)
        self.rows.append(r[keep])
        self.cols.append(c[keep])
        self.index.append(idx[keep])
        self.values.append(ca.vec(values))
        self.count += rows.size

    def matrix(self, shape):
        """The sparse MX matrix, duplicates summed."""
        rows = np.concatenate(self.rows).tolist() if self.rows else []
        cols = np.concatenate(self.cols).tolist() if self.cols else []
        index = np.concatenate(self.index).tolist() if self.index else []
        sp, mapping = ca.Sparsity.triplet(shape[0], shape[1], rows, cols, True)
        S = ca.DM(ca.Sparsity.triplet(sp.nnz(), self.count, list(mapping), index), 1.0)
        values = ca.vertcat(*self.values) if self.values else ca.MX(0, 1)
        return ca.MX(sp, ca.mtimes(S, values))


def _run_indices(ns: int, nz: int, K: int, base_w: int, base_z: int):
    """Indices into ``x`` of the ``[s; zl]`` of each interval (K-1, ns+nz) and each
    sample (K, ns+nz); -1 where ``s`` is the fixed rest state."""
    w = base_w + ns * np.arange(K - 1)[:, None] + np.arange(ns)[None, :]   # W[:, j]
    zc = base_z + nz * np.arange(K - 1)[:, None] + np.arange(nz)[None, :]  # Z[:, j]
    s_of_node = np.vstack([np.full((1, ns), -1), w])                       # X[:, k]
    interval = np.hstack([s_of_node[:-1], zc])
    sample = np.hstack([s_of_node, zc[np.maximum(np.arange(K) - 1, 0)]])
    return interval, sample


def _pattern_indices(index: np.ndarray, pattern, row_of=None):
    """Per block (rows of ``index``), the global (row, col) of each pattern entry:
    ``row_of`` (block -> base row) for a Jacobian, else both from ``index``."""
    pr, pc = pattern
    cols = index[:, pc]
    rows = index[:, pr] if row_of is None else row_of[:, None] + pr[None, :]
    return rows, cols


class ShootingDerivatives:
    """``jac_g`` and ``hess_lag`` Functions of a calibration NLP for ``casadi.nlpsol``,
    and ``residual(x) -> (r, dr/dx)`` for the sensitivities of the report.

    Args:
        problem: the :class:`~.shooting.CalibrationProblem` (its :meth:`build` NLP).
        scale: the objective is ``scale * cost`` (:func:`~.fit.fit` minimises half
            the cost).
    """

    def __init__(self, problem, scale: float = 0.5):
        b = problem.build()
        nz, nx = b["z"].numel(), b["z"].numel() + b["w"].numel()
        x = ca.MX.sym("x", nx)
        self._problem, self._b, self._nz, self._nx, self._scale = problem, b, nz, nx, scale
        self._x = x
        self._runs = self._layout(problem, nz)
        self.blocks, by_graph = {}, {}
        for run in problem.runs:          # runs whose graphs agree share one set of blocks
            key = problem.layout.run_key(run)
            if key not in self.blocks:
                fs, fy = problem.local_functions(run)
                graph = fs.serialize() + fy.serialize()
                if graph not in by_graph:
                    by_graph[graph] = _Blocks(fs, fy)
                self.blocks[key] = by_graph[graph]
        self._wa, self._ref = self._filters()
        self._Y, self._Jy = self._outputs()
        self.jac_g = self._jacobian()
        self.hess_lag = self._hessian()
        self.residual = self._residual()
        self.grad_f = self._gradient()

    def nlp(self) -> dict:
        """The NLP for ``casadi.nlpsol``, ``{"x", "f", "g"}``, evaluated through the
        compiled blocks: the same functions as :meth:`CalibrationProblem.build`'s."""
        return {"x": self._x, "f": self._f, "g": self._g}

    def options(self) -> dict:
        """The ``nlpsol`` options: ``grad_f``, ``jac_g`` and ``hess_lag``, and no
        multipliers of the (empty) parameter vector, which CasADi would get by
        differentiating :meth:`nlp` (its compiled blocks carry no derivatives)."""
        return {"grad_f": self.grad_f, "jac_g": self.jac_g, "hess_lag": self.hess_lag,
                "calc_lam_p": False}

    @staticmethod
    def _layout(problem, nz: int) -> list[dict]:
        """Per run: its arrays, its slices of ``x`` and ``g``, the index tables."""
        ns = problem.local_functions(problem.runs[0])[0].size1_in(0)
        sizes = [problem.run_arrays(run).t.size for run in problem.runs]
        n_w = sum(ns * (K - 1) for K in sizes)
        out, off_w, off_z, off_c, off_t, off_s = [], nz, nz + n_w, 0, 0, 0
        n_cont = n_w
        for run, K in zip(problem.runs, sizes):
            interval, sample = _run_indices(ns, nz, K, off_w, off_z)
            a = problem.run_arrays(run)
            out.append(dict(run=run, a=a, ju=ca.DM(a.ju), jn=ca.DM(a.jn), K=K, ns=ns, w=off_w,
                            z=off_z, c=off_c, t=n_cont + off_t, sample0=off_s,
                            interval=interval, sample=sample))
            off_w += ns * (K - 1)
            off_z += nz * (K - 1)
            off_c += ns * (K - 1)
            off_t += nz * (K - 1)
            off_s += K
        return out

    def _nodes(self, r: dict):
        """(X, Z): the run's nodes with the rest state first, and its copies of ``z``."""
        ns, K, nz = r["ns"], r["K"], self._nz
        W = ca.reshape(self._x[r["w"]:r["w"] + ns * (K - 1)], ns, K - 1)
        Z = ca.reshape(self._x[r["z"]:r["z"] + nz * (K - 1)], nz, K - 1)
        return ca.horzcat(ca.DM.zeros(ns, 1), W), Z

    # ---------------------------------------------------------------- Jacobian
    def _linear_part(self) -> ca.DM:
        """``dg/dx`` of the terms linear in ``x``: ``-W_k`` and ``Z - z``."""
        rows, cols, vals, nz = [], [], [], self._nz
        for r in self._runs:
            ns, K = r["ns"], r["K"]
            n = ns * (K - 1)
            rows += list(range(r["c"], r["c"] + n))
            cols += list(range(r["w"], r["w"] + n))
            vals += [-1.0] * n
            m = nz * (K - 1)
            rows += list(range(r["t"], r["t"] + m)) * 2
            cols += list(range(r["z"], r["z"] + m)) + list(range(nz)) * (K - 1)
            vals += [1.0] * m + [-1.0] * m
        ng = self._b["g"].shape[0]
        return ca.DM.triplet(rows, cols, ca.DM(vals), ng, self._nx)

    def _jacobian(self) -> ca.Function:
        trip, cont, tie = _Triplets(), [], []
        z = self._x[:self._nz]
        for r in self._runs:
            blk = self.blocks[self._problem.layout.run_key(r["run"])]
            X, Z = self._nodes(r)
            K, a = r["K"], r["a"]
            _, jv = blk.step.map(K - 1)(X[:, :-1], r["ju"], Z, a.h)
            sf = blk.step_value.map(K - 1)(X[:, :-1], r["ju"], Z, a.h)
            cont.append(ca.vec(sf - X[:, 1:]))
            tie.append(ca.vec(Z - ca.repmat(z, 1, K - 1)))
            base = r["c"] + r["ns"] * np.arange(K - 1)
            rows, cols = _pattern_indices(r["interval"], blk.step_pattern, base)
            trip.add(jv, rows, cols)
        g = self._g = ca.vertcat(*cont, *tie)
        J = trip.matrix((g.shape[0], self._nx)) + self._linear_part()
        p = ca.MX.sym("p", 0, 1)
        return ca.Function("nlp_jac_g", [self._x, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # ---------------------------------------------------------------- outputs
    def _outputs(self):
        """``Y`` (3, all samples of every run) and, per channel, ``dY_c/dx`` (sparse MX)."""
        n_s = sum(r["K"] for r in self._runs)
        Y, Jy = [], [_Triplets() for _ in range(3)]
        for r in self._runs:
            blk = self.blocks[self._problem.layout.run_key(r["run"])]
            X, Z = self._nodes(r)
            K = r["K"]
            y, jv = blk.out.map(K)(X, r["jn"], ca.horzcat(Z[:, 0], Z))
            Y.append(y)
            pr, pc = blk.out_pattern
            sample_rows = r["sample0"] + np.arange(K)
            for c in range(3):
                sel = np.flatnonzero(pr == c)
                rows = np.repeat(sample_rows[:, None], sel.size, axis=1)
                Jy[c].add(jv[sel.tolist(), :], rows, r["sample"][:, pc[sel]])
        return ca.horzcat(*Y), [J.matrix((n_s, self._nx)) for J in Jy]

    def _filters(self):
        """Per channel, over every sample of every run: ``w_c A_c`` (sparse DM, one
        block per run) and the stacked references ``Y_c^ref``."""
        wv = self._problem.weights.vector()
        WA = [ca.diagcat(*[sparse_matrix(r["a"].A[c]) for r in self._runs]) * wv[c]
              for c in range(3)]
        ref = [ca.DM(np.concatenate([r["a"].Y[c] for r in self._runs])) for c in range(3)]
        return WA, ref

    def _weights(self) -> list:
        """``M_c = 2 s/n (w_c A_c)' (w_c A_c)``: ``f = s/n sum_c |w_c A_c (Y_c - ref_c)|^2``
        has the gradient ``sum_c J_Y,c' M_c (Y_c - ref_c)`` and the Gauss-Newton part
        ``sum_c J_Y,c' M_c J_Y,c`` of its Hessian."""
        return [ca.mtimes(self._wa[c].T, self._wa[c]) * (2 * self._scale / self._b["n_cols"])
                for c in range(3)]

    def _objective(self):
        """``f`` through the compiled outputs alone (no Jacobian evaluated)."""
        Y = []
        for r in self._runs:
            blk = self.blocks[self._problem.layout.run_key(r["run"])]
            X, Z = self._nodes(r)
            Y.append(blk.out_value.map(r["K"])(X, r["jn"], ca.horzcat(Z[:, 0], Z)))
        Y = ca.horzcat(*Y)
        return sum(ca.sumsqr(ca.mtimes(self._wa[c], Y[c, :].T - self._ref[c]))
                   for c in range(3)) * (self._scale / self._b["n_cols"])

    def _gradient(self) -> ca.Function:
        E = [self._Y[c, :].T - self._ref[c] for c in range(3)]
        f = sum(ca.sumsqr(ca.mtimes(self._wa[c], E[c])) for c in range(3)) \
            * (self._scale / self._b["n_cols"])
        self._f = self._objective()
        M = self._weights()
        grad = ca.densify(sum(ca.mtimes(self._Jy[c].T, ca.mtimes(M[c], E[c]))
                              for c in range(3)))       # IPOPT reads it as a dense column
        p = ca.MX.sym("p", 0, 1)
        return ca.Function("nlp_grad_f", [self._x, p], [f, grad], ["x", "p"],
                           ["f", "grad_f_x"])

    def _residual(self) -> ca.Function:
        """``r(x)`` and ``dr/dx``: the weighted residual of :meth:`CalibrationProblem.build`
        (per run, the compared samples' channels interleaved)."""
        Yall, Jy = self._Y, self._Jy
        WA, ref = self._wa, self._ref
        rows, cols, off_r, off_c = [], [], 0, 0
        for r in self._runs:                     # r[3 j + c] of run r is channel c, row j
            n = r["a"].A[0].shape[0]
            for c in range(3):
                rows += (off_r + 3 * np.arange(n) + c).tolist()
                cols += (c * WA[0].shape[0] + off_c + np.arange(n)).tolist()
            off_r += 3 * n
            off_c += n
        P = ca.DM(ca.Sparsity.triplet(off_r, 3 * off_c, rows, cols), 1.0)
        res = ca.vertcat(*[ca.mtimes(WA[c], Yall[c, :].T - ref[c]) for c in range(3)])
        jac = ca.vertcat(*[ca.mtimes(WA[c], Jy[c]) for c in range(3)])
        return ca.Function("nlp_residual", [self._x], [ca.mtimes(P, res), ca.mtimes(P, jac)],
                           ["x"], ["r", "jac_r_x"])

    # ---------------------------------------------------------------- Hessian
    def _hessian(self) -> ca.Function:
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self._b["g"].shape[0])
        H = _Triplets()
        Yall, Jy, ref, M = self._Y, self._Jy, self._ref, self._weights()
        G = ca.vertcat(*[ca.mtimes(M[c], Yall[c, :].T - ref[c]).T for c in range(3)]) * lam_f
        off = 0
        for r in self._runs:
            blk = self.blocks[self._problem.layout.run_key(r["run"])]
            X, Z = self._nodes(r)
            K, a, ns = r["K"], r["a"], r["ns"]
            lam = ca.reshape(lam_g[r["c"]:r["c"] + ns * (K - 1)], ns, K - 1)
            hv = blk.step_hess.map(K - 1)(X[:, :-1], r["ju"], Z, a.h, lam)
            H.add(hv, *_pattern_indices(r["interval"], blk.step_hess_pattern), upper=True)
            hy = blk.out_hess.map(K)(X, r["jn"], ca.horzcat(Z[:, 0], Z),
                                     G[:, off:off + K])
            H.add(hy, *_pattern_indices(r["sample"], blk.out_hess_pattern), upper=True)
            off += K
        Hm = H.matrix((self._nx, self._nx))
        for c in range(3):
            Hm = Hm + ca.triu(ca.mtimes(Jy[c].T, ca.mtimes(M[c] * lam_f, Jy[c])))
        p = ca.MX.sym("p", 0, 1)
        return ca.Function("nlp_hess_l", [self._x, p, lam_f, lam_g], [Hm],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
