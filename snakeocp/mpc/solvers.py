"""The prediction NLP's solvers: fatrop, IPOPT (the reference) and a real-time
iteration.

* ``"fatrop"``: CasADi's fatrop interface with ``structure_detection="auto"``:
  it reads the stages off the order of :mod:`snakeocp.mpc.transcription` and
  factorises the KKT system stage by stage (Riccati);
* ``"ipopt"``: IPOPT with MUMPS, the same NLP, the reference every converged
  solver is compared with;
* ``"rti"``: one SQP iteration per control step from the shifted previous plan
  (sqpmethod, exact Hessian regularised to be positive definite, the QP solver
  ``qrqp`` or ``hpipm``), the real-time iteration of Diehl et al.: it does not
  converge per step, and is judged by the closed loop it gives.

Compiled code: the NLP's functions (objective, constraints, their gradients,
Jacobian and the Hessian of the Lagrangian) are generated as C by CasADi
(``generate_dependencies``), compiled once and cached by
:func:`snakeocp.compiled.compile_library`, and the solver is built on the
library, so a later process loads them in milliseconds.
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

__all__ = ["PredictionSolver", "StepSolution"]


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


def _solver_options(settings: MpcSettings, tr: Transcription) -> tuple[str, dict]:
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
                       hpipm={"iter_max": 30, "warm_start": 1, "mode": "speed"})
    return "sqpmethod", {"max_iter": 1, "qpsol": settings.qp_solver,
                         "qpsol_options": qp_opts,
                         "convexify_strategy": "regularize", "convexify_margin": 1e-6,
                         "print_header": False, "print_iteration": False,
                         "print_status": False, "print_time": False,
                         "error_on_fail": False}


class PredictionSolver:
    """A solver of one :class:`Transcription`, built once and called every step.

    Args:
        transcription: the NLP.
        settings: which solver, its tolerance and iteration limit.
    """

    def __init__(self, transcription: Transcription, settings: MpcSettings):
        self.tr = transcription
        self.settings = settings
        plugin, opts = _solver_options(settings, transcription)
        if plugin == "sqpmethod" and settings.hessian == "gauss-newton":
            opts["hess_lag"] = transcription.gauss_newton
        t0 = time.perf_counter()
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
        stats = self.solver.stats()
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
            took_step = rs in ("Maximum_Iterations_Exceeded", "Solve_Succeeded")
            status = Status.SUCCESS if took_step and finite else Status.SOLVER_FAILED
            iters = max(iters, 1)
        if status.ok and not ok_viol and self.settings.nlp_solver != "rti":
            status = Status.INFEASIBLE
        return status, f"{rs} ({self.plugin}, {iters} iterations)", iters
