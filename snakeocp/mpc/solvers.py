"""The prediction NLP's solvers: fatrop, IPOPT (the reference) and a real-time
iteration.

* ``"fatrop"``: CasADi's fatrop interface with ``structure_detection="auto"``:
  it reads the stages off the order of :mod:`snakeocp.mpc.transcription` and
  factorises the KKT system stage by stage (Riccati);
* ``"ipopt"``: IPOPT with MUMPS, the same NLP, the reference every converged
  solver is compared with;
* ``"rti"``: one SQP iteration per control step from the shifted previous plan
  (the QP solver ``qrqp`` or ``hpipm``), the real-time iteration of Diehl et
  al.: it does not converge per step, and is judged by the closed loop it gives.
  With the Gauss-Newton Hessian (the default) the step is one CasADi Function,
  :func:`rti_step_function`: QP data at the plan, the QP, the full step, the
  objective and constraints at the new plan; with the exact Hessian it is
  sqpmethod with ``max_iter = 1``. Both take the same step (the Hessian
  regularised by Gershgorin's bound to a margin of 1e-6, as sqpmethod's
  ``convexify_strategy="regularize"``; 2.5e-10 apart in the plan).

Compiled code: the NLP's functions (objective, constraints, their gradients,
Jacobian and the Hessian of the Lagrangian; for the RTI step its QP data and
its objective and constraints) are generated as C by CasADi, compiled once and
cached by :mod:`snakeocp.compiled`, so a later process loads them in
milliseconds.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import compiled
from ..nlp import ipopt_status
from ..status import Status
from .problem import MpcSettings
from .transcription import Transcription, bounded_nodes

__all__ = ["PredictionSolver", "StepSolution", "rti_step_function", "solver_options"]


@dataclass(frozen=True)
class StepSolution:
    """One solve of the prediction.

    Attributes:
        w: the decision vector found (the start point when the solve failed badly).
        lam_g: constraint multipliers.
        cost: the objective.
        status: :class:`~snakeocp.status.Status`.
        message: the solver's return status in words.
        iterations: iterations taken.
        wall_time: wall-clock time of the solve [s].
        cpu_time: process CPU time of the solve [s].
        constraint_violation: largest violation of the constraints and bounds.
    """

    w: np.ndarray
    lam_g: np.ndarray
    cost: float
    status: Status
    message: str
    iterations: int
    wall_time: float
    cpu_time: float
    constraint_violation: float


def solver_options(settings: MpcSettings, tr: Transcription) -> tuple[str, dict]:
    """``(plugin, options)`` of CasADi's ``nlpsol`` for ``settings.nlp_solver``
    (the RTI's: sqpmethod with one iteration; its ``qpsol_options`` are also those
    of :func:`rti_step_function`'s QP).

    Args:
        settings: the controller's settings.
        tr: the transcription (the stage sizes hpipm needs).
    """
    if settings.nlp_solver == "ipopt":
        return "ipopt", {"ipopt": {"tol": settings.tol, "max_iter": settings.max_iter,
                                   "print_level": 0, "sb": "yes",
                                   "mu_strategy": "adaptive"},
                         "print_time": False, "error_on_fail": False}
    if settings.nlp_solver == "fatrop":
        return "fatrop", {"structure_detection": "auto", "equality": list(tr.equality),
                          "fatrop": {"tol": settings.tol, "max_iter": settings.max_iter,
                                     "print_level": 0, "mu_init": 1e-1},
                          "print_time": False, "error_on_fail": False}
    K, nz, na = tr.n_stages, tr.n_z, tr.n_a
    m = min(bounded_nodes(settings), K - 1)          # node power bounds, stages 1 .. K-1
    n_term = tr.lbg.size - K * nz - nz - m
    qp_opts = {"error_on_fail": False}
    if settings.qp_solver == "qrqp":
        qp_opts.update(print_iter=False, print_header=False)
    else:       # hpipm: the stages of the transcription, as fatrop reads them
        qp_opts.update(N=K, nx=[nz] * (K + 1), nu=[na] * K + [0],
                       ng=[nz] + [1] * m + [0] * (K - 1 - m) + [n_term],
                       # mu0 = 0.1 (the mode's default is 10) and residuals to 1e-6
                       # (1e-8): 9 -> 7 interior-point iterations in the median
                       # step and no step at iter_max; the closed loop's
                       # convergence time and power unchanged (docs/mpc.md)
                       hpipm={"iter_max": 30, "warm_start": 1, "mode": "speed",
                              "mu0": 0.1, "res_g_max": 1e-6, "res_b_max": 1e-6,
                              "res_d_max": 1e-6, "res_m_max": 1e-6})
    return "sqpmethod", {"max_iter": 1, "qpsol": settings.qp_solver,
                         "qpsol_options": qp_opts,
                         "convexify_strategy": "regularize", "convexify_margin": 1e-6,
                         "print_header": False, "print_iteration": False,
                         "print_status": False, "print_time": False,
                         "error_on_fail": False}


def _regularised(H: ca.MX, margin: float) -> ca.MX:
    """``H + r I`` with ``r = max(0, margin - l)``, ``l`` Gershgorin's lower bound
    on the eigenvalues of the symmetric ``H`` (sqpmethod's ``"regularize"``)."""
    n = H.shape[0]
    H = H + ca.MX(ca.Sparsity.diag(n), 0)          # the diagonal, structurally
    d = ca.diag(H)
    lower = ca.mmin(d - (ca.sum1(ca.fabs(H)).T - ca.fabs(d)))
    return H + ca.fmax(0, margin - lower) * ca.MX.eye(n)


def _maybe_compiled(f: ca.Function, compile_: bool) -> ca.Function:
    """``f`` compiled (cached C) when asked and possible, else expanded to SX."""
    if compile_ and compiled.enabled():
        return compiled.compile_function(f, with_jacobian=False)
    return f.expand()


def rti_step_function(tr: Transcription, qp_solver: str, qp_options: dict,
                      compile_: bool = True, margin: float = 1e-6) -> ca.Function:
    """``(w0, P) -> (w, lam_g, f, g)``: one real-time iteration as one Function.

    The QP at ``w0`` (the Gauss-Newton Hessian ``tr.gauss_newton`` regularised as
    :func:`_regularised`, the objective's gradient, the constraints and their
    Jacobian, all from one generated function), solved by ``qp_solver``; the full
    step ``w = w0 + dw``; the QP's constraint multipliers; the objective and the
    constraints at ``w`` (a second generated function). sqpmethod with
    ``max_iter = 1`` takes the same step; this one skips its second Jacobian, its
    line search and its per-call bookkeeping.

    Args:
        tr: the transcription.
        qp_solver: a CasADi conic plugin (``"hpipm"`` or ``"qrqp"``).
        qp_options: the plugin's options (hpipm: the stage sizes).
        compile_: generate and cache C for the two functions (else SX on the VM).
        margin: the regularisation's lower bound on the Hessian's eigenvalues.
    """
    nlp = tr.nlp
    w, P = nlp["x"], nlp["p"]
    H = _regularised(tr.gauss_newton(w, P, 1.0, ca.MX.zeros(nlp["g"].shape[0])), margin)
    J = ca.jacobian(nlp["g"], w)
    data = _maybe_compiled(ca.Function("mpc_rti_qp_data", [w, P],
                                       [H, ca.gradient(nlp["f"], w), J, nlp["g"]],
                                       ["w", "P"], ["H", "grad_f", "jac_g", "g"]), compile_)
    fg = _maybe_compiled(ca.Function("mpc_rti_fg", [w, P], [nlp["f"], nlp["g"]],
                                     ["w", "P"], ["f", "g"]), compile_)
    qp = ca.conic("mpc_rti_qp", qp_solver, {"h": H.sparsity(), "a": J.sparsity()},
                  qp_options)
    w0, P0 = ca.MX.sym("w0", w.shape[0]), ca.MX.sym("P", P.shape[0])
    Hk, gk, Jk, g0 = data(w0, P0)
    lbw, ubw, lbg, ubg = (ca.DM(v) for v in (tr.lbw, tr.ubw, tr.lbg, tr.ubg))
    sol = qp(h=Hk, g=gk, a=Jk, lba=lbg - g0, uba=ubg - g0, lbx=lbw - w0, ubx=ubw - w0)
    w1 = w0 + sol["x"]
    f1, g1 = fg(w1, P0)
    return ca.Function("mpc_rti_step", [w0, P0], [w1, sol["lam_a"], f1, g1],
                       ["w0", "P"], ["w", "lam_g", "f", "g"])


class PredictionSolver:
    """A solver of one :class:`Transcription`, built once and called every step.

    Args:
        transcription: the NLP.
        settings: which solver, its tolerance and iteration limit.
    """

    def __init__(self, transcription: Transcription, settings: MpcSettings):
        self.tr = transcription
        self.settings = settings
        plugin, opts = solver_options(settings, transcription)
        if plugin == "sqpmethod" and settings.hessian == "gauss-newton":
            opts["hess_lag"] = transcription.gauss_newton
        t0 = time.perf_counter()
        self.one_call = plugin == "sqpmethod" and settings.hessian == "gauss-newton"
        if self.one_call:
            self.solver = rti_step_function(transcription, settings.qp_solver,
                                            opts["qpsol_options"], settings.compile)
        else:
            self.solver = self._build(plugin, opts)
        self.build_time = time.perf_counter() - t0
        self.plugin = plugin

    def _build(self, plugin: str, opts: dict) -> ca.Function:
        name = f"mpc_{self.settings.objective}_{self.settings.nlp_solver}"
        nlp = self.tr.nlp
        if not (self.settings.compile and compiled.enabled()):
            # the VM evaluates an expanded (SX) graph fastest
            return ca.nlpsol(name, plugin, nlp, {**opts, "expand": True})
        # the NLP's graph and the solver's options determine the generated code
        identity = (ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]]).serialize()
                    + plugin + repr(sorted(opts.items())))
        def write_source(path):
            folder, file = os.path.split(path)
            with contextlib.chdir(folder):   # generate_dependencies writes into the cwd
                ca.nlpsol(name, plugin, nlp, opts).generate_dependencies(file)

        lib = compiled.compile_library(name, identity, write_source)
        if lib is None:
            return ca.nlpsol(name, plugin, nlp, {**opts, "expand": True})
        return ca.nlpsol(name, plugin, str(lib), opts)

    def solve(self, w0, P, lam_g0=None) -> StepSolution:
        """Solve from ``w0`` with parameters ``P``.

        Args:
            w0: start point (the shifted previous plan).
            P: the parameter vector.
            lam_g0: start multipliers (RTI uses them).
        """
        if self.one_call:
            args = {"w0": w0, "P": P}
        else:
            args = {"x0": w0, "p": P, "lbx": self.tr.lbw, "ubx": self.tr.ubw,
                    "lbg": self.tr.lbg, "ubg": self.tr.ubg}
            if lam_g0 is not None:
                args["lam_g0"] = lam_g0
        c0, t0 = time.process_time(), time.perf_counter()
        try:
            res = self.solver(**args)
            error = None
        except RuntimeError as err:
            res, error = None, str(err).strip().splitlines()[-1]
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if self.one_call and res is not None:
            res = {"x": res["w"], **res}
            # one step by construction: judged below by its finiteness alone
            stats = {"return_status": "Step_Taken", "iter_count": 1}
        else:
            stats = self.solver.stats() if res is not None else {}
        if res is None:
            return StepSolution(np.asarray(w0, float), np.zeros(self.tr.lbg.size), math.nan,
                                Status.SOLVER_FAILED, f"the solve raised: {error}",
                                0, wall, cpu, math.inf)
        w = np.array(res["x"]).ravel()
        g = np.array(res["g"]).ravel()
        viol = float(max(np.max(np.maximum(self.tr.lbg - g, 0.0), initial=0.0),
                         np.max(np.maximum(g - self.tr.ubg, 0.0), initial=0.0),
                         np.max(np.maximum(self.tr.lbw - w, 0.0), initial=0.0),
                         np.max(np.maximum(w - self.tr.ubw, 0.0), initial=0.0)))
        finite = bool(np.all(np.isfinite(w)))
        ok_viol = finite and viol < 1e-4
        status, message, iters = self._status(stats, ok_viol, finite)
        return StepSolution(w, np.array(res["lam_g"]).ravel(), float(res["f"]), status,
                            message, iters, wall, cpu, viol)

    def _status(self, stats: dict, ok_viol: bool, finite: bool):
        rs = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        if self.plugin == "ipopt":
            status = ipopt_status(rs)
        elif self.plugin == "fatrop":
            status = Status.SUCCESS if stats.get("success", False) else (
                Status.MAX_ITERATIONS if iters >= self.settings.max_iter
                else Status.SOLVER_FAILED)
        else:
            # a real-time iteration takes one step by design: it succeeds when the
            # QP was solved and the step is finite and (nearly) feasible
            took_step = rs in ("Maximum_Iterations_Exceeded", "Solve_Succeeded", "Step_Taken")
            status = Status.SUCCESS if took_step and finite else Status.SOLVER_FAILED
            iters = max(iters, 1)
        if status.ok and not ok_viol and self.settings.nlp_solver != "rti":
            status = Status.INFEASIBLE
        how = f"{self.settings.qp_solver} QP" if self.one_call else self.plugin
        return status, f"{rs} ({how}, {iters} iterations)", iters
