"""One IPOPT driver for every nonlinear program of the package.

The gait optimisation (:func:`snakeocp.ocp.solve_gait`) and the calibration
(:func:`snakeocp.calibration.fit`) both solve an NLP

    minimise f(x)  subject to  lbg <= g(x) <= ubg,  lbx <= x <= ubx

with IPOPT through ``casadi.nlpsol``. What they share lives here:

* :class:`NlpOptions`: the IPOPT settings as a documented, validated, frozen
  object. Its defaults are IPOPT's own; each problem keeps its tuned values as a
  module constant (the calibration's :data:`snakeocp.calibration.fit.FIT_OPTIONS`:
  adaptive barrier, ``tol = 1e-10``; the gait OCP's monotone barrier with a small
  ``mu_init`` and MUMPS with METIS ordering);
* :class:`IterateRecorder`: an iteration callback that remembers the best feasible,
  the least-violation and the last iterate (each to :mod:`snakeocp.progress`);
* the kept-iterate rule (:class:`Kept`): on success the solution; otherwise the
  lowest objective among the iterates that meet the constraints to
  ``NlpOptions.feasible_tol``, else the one with the smallest violation, else
  the last (the start when IPOPT returned nothing);
* IPOPT's return status mapped to :class:`snakeocp.status.Status`, with words a
  person can read (:func:`ipopt_status`, :func:`describe_ipopt`).

How a problem calls it (the gait OCP, for example)::

    with blas_threads(options.blas_threads):
        out = solve_nlp({"x": nlp.w, "f": J, "g": nlp.g}, w0, options=GAIT_OPTIONS,
                        lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg,
                        casadi_options=structured.options(), name="gait_ocp")
    out.x, out.f, out.status, out.kept, out.message     # kept iterate, Status, Kept, words

``casadi_options`` carries what belongs to the problem, not to IPOPT
(derivative Functions such as ``hess_lag``, ``expand``); the problem builds its
own result from the outcome and adds its own words to ``out.message``. The gait
OCP's ``SolverOptions`` (objective scaling, derivative mode, BLAS threads as
well) turns its IPOPT part into an :class:`NlpOptions`.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .params import check_integer
from .progress import offer_partial, report_iteration
from .status import Status

__all__ = ["IPOPT_WORDS", "IterateRecorder", "Kept", "NlpOptions", "NlpOutcome",
           "bound_violation", "describe_ipopt", "ipopt_status", "solve_nlp"]


# --------------------------------------------------------------------------- options
@dataclass(frozen=True)
class NlpOptions:
    """Settings of one IPOPT solve (``casadi.nlpsol(..., "ipopt", opts)``).

    Every default is IPOPT's own; ``None`` leaves an option to IPOPT.

    Attributes:
        max_iter: iteration limit (0 to 2**31 - 1; 0 evaluates the start only).
        tol: convergence tolerance on the scaled NLP error, in (0, 1).
        constr_viol_tol: absolute constraint-violation tolerance at convergence
            (IPOPT's default 1e-4).
        acceptable_tol: tolerance of "solved to acceptable level" (IPOPT: 1e-6).
        mu_strategy: barrier update, ``"monotone"`` (IPOPT's default) or
            ``"adaptive"``.
        mu_init: initial barrier parameter (IPOPT: 0.1).
        linear_solver: IPOPT's linear solver (IPOPT: ``"mumps"``, which ships
            with CasADi).
        mumps_pivot_order: MUMPS fill-reducing ordering (IPOPT: 7, automatic;
            5 is METIS).
        print_level: IPOPT's verbosity, 0 (silent) to 12.
        print_time: let CasADi print its timing table after the solve.
        feasible_tol: largest constraint violation (bounds included) for which an
            iterate counts as feasible when a failed solve chooses which iterate
            to keep. Not an IPOPT option.
        extra: further IPOPT options by IPOPT's name (an ``ipopt.`` prefix is
            accepted and dropped), passed through unchanged and applied last.
    """

    max_iter: int = 3000
    tol: float = 1e-8
    constr_viol_tol: float | None = None
    acceptable_tol: float | None = None
    mu_strategy: str = "monotone"
    mu_init: float | None = None
    linear_solver: str | None = None
    mumps_pivot_order: int | None = None
    print_level: int = 0
    print_time: bool = False
    feasible_tol: float = 1e-6
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        check_integer("max_iter", self.max_iter, 0, 2**31 - 1)   # IPOPT counts in a C int
        for name in ("tol", "constr_viol_tol", "acceptable_tol", "mu_init", "feasible_tol"):
            val = getattr(self, name)
            if val is None and name not in ("tol", "feasible_tol"):
                continue
            if isinstance(val, bool) or not (isinstance(val, (int, float)) and 0 < val < 1):
                raise ValueError(f"{name} must be in (0, 1), got {val!r}")
        if self.mu_strategy not in ("adaptive", "monotone"):
            raise ValueError(f"mu_strategy must be 'adaptive' or 'monotone', "
                             f"got {self.mu_strategy!r}")
        if isinstance(self.print_level, bool) or int(self.print_level) != self.print_level \
                or not 0 <= self.print_level <= 12:
            raise ValueError(f"print_level must be an integer in [0, 12], "
                             f"got {self.print_level!r}")
        if not isinstance(self.extra, dict):
            raise ValueError(f"extra must be a dict of IPOPT options, got {self.extra!r}")

    def ipopt(self) -> dict:
        """The IPOPT options by IPOPT's names (``sb = "yes"`` hides its banner)."""
        out: dict = {"max_iter": int(self.max_iter), "tol": self.tol}
        for name in ("constr_viol_tol", "acceptable_tol", "mu_init", "linear_solver"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out["mu_strategy"] = self.mu_strategy
        if self.mumps_pivot_order is not None:
            out["mumps_pivot_order"] = int(self.mumps_pivot_order)
        out.update(print_level=int(self.print_level), sb="yes")
        out.update({k.removeprefix("ipopt."): v for k, v in self.extra.items()})
        return out

    def to_casadi(self) -> dict:
        """Options of ``casadi.nlpsol`` (IPOPT's under ``"ipopt"``)."""
        return {"ipopt": self.ipopt(), "print_time": bool(self.print_time), "error_on_fail": False}


# --------------------------------------------------------------------------- status
#: IPOPT's return statuses in words (statuses not listed: "IPOPT stopped with status ...")
IPOPT_WORDS = {
    "Solve_Succeeded": "IPOPT converged",
    "Solved_To_Acceptable_Level": "IPOPT converged to its acceptable tolerance",
    "Feasible_Point_Found": "IPOPT found a feasible point of a square problem",
    "Maximum_Iterations_Exceeded": "IPOPT reached its iteration limit before converging",
    "Maximum_CpuTime_Exceeded": "IPOPT reached its CPU time limit",
    "Maximum_WallTime_Exceeded": "IPOPT reached its wall-clock time limit",
    "Infeasible_Problem_Detected": "IPOPT found the constraints locally infeasible",
    "Restoration_Failed": "IPOPT's feasibility restoration failed (the constraints are "
                          "probably incompatible, or the problem is badly scaled)",
    "Search_Direction_Becomes_Too_Small": "IPOPT's search direction became too small",
    "Error_In_Step_Computation": "IPOPT could not compute a step",
    "Diverging_Iterates": "the iterates diverged",
    "Invalid_Number_Detected": "a NaN or Inf appeared in the problem functions",
    "User_Requested_Stop": "the solve was stopped by the user",
    "Not_Enough_Degrees_Of_Freedom": "fewer variables than equality constraints",
}

_STATUS_OF = {
    "Solve_Succeeded": Status.SUCCESS,
    "Solved_To_Acceptable_Level": Status.SUCCESS,
    "Feasible_Point_Found": Status.SUCCESS,
    "Maximum_Iterations_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": Status.MAX_ITERATIONS,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Restoration_Failed": Status.INFEASIBLE,
    "User_Requested_Stop": Status.INTERRUPTED,
}


def ipopt_status(return_status: str) -> Status:
    """The :class:`Status` of an IPOPT return status (unknown ones: SOLVER_FAILED).

    Args:
        return_status: IPOPT's word, ``solver.stats()["return_status"]``.
    """
    return _STATUS_OF.get(str(return_status), Status.SOLVER_FAILED)


def describe_ipopt(return_status: str) -> str:
    """IPOPT's return status in words.

    Args:
        return_status: IPOPT's word, ``solver.stats()["return_status"]``.
    """
    return IPOPT_WORDS.get(str(return_status), f"IPOPT stopped with status {return_status}")


# --------------------------------------------------------------------------- iterates
def bound_violation(value, lower, upper) -> float:
    """The largest amount by which ``value`` leaves ``[lower, upper]`` (elementwise):
    0 inside, inf if any value is NaN (so a NaN never passes for feasible).

    Args:
        value: the values (any shape).
        lower, upper: their bounds (numbers or arrays broadcasting to ``value``).
    """
    value = np.asarray(value, dtype=float)
    if value.size == 0:
        return 0.0
    if np.isnan(value).any():
        return math.inf
    return float(max(0.0, np.max(lower - value), np.max(value - upper)))


class IterateRecorder(ca.Callback):
    """IPOPT ``iteration_callback`` recording the most useful iterates.

    Args:
        nx, ng: numbers of decision variables and constraints.
        feas_tol: largest constraint violation counted as feasible.
        lbg, ubg: constraint bounds (default 0: equalities).
        lbx, ubx: variable bounds (default none). Interior-point iterates satisfy
            them up to IPOPT's bound relaxation, but they are counted for
            completeness.
        name: the Function's name.

    Attributes:
        best: ``(f, x)`` with the lowest objective among feasible iterates, or None.
        least_violation: ``(violation, f, x)`` with the smallest violation.
        last: ``(f, x)`` of the last iterate; ``count`` the number of iterates.
    """

    def __init__(self, nx: int, ng: int, feas_tol: float, lbg=None, ubg=None,
                 lbx=None, ubx=None, name: str = "iterates"):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.feas_tol = int(nx), int(ng), float(feas_tol)
        self.lbg = np.zeros(ng) if lbg is None else _vector(lbg, ng)
        self.ubg = np.zeros(ng) if ubg is None else _vector(ubg, ng)
        self.lbx, self.ubx = (None if v is None else _vector(v, nx) for v in (lbx, ubx))
        self.best = self.least_violation = self.last = None
        self.count = 0
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        """CasADi callback interface.

        Args:
            i: input index (the inputs are ``nlpsol``'s outputs).
        """
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        """CasADi callback interface.

        Args:
            i: output index (one output, a return flag).
        """
        return "ret"

    def get_sparsity_in(self, i):
        """CasADi callback interface.

        Args:
            i: input index.
        """
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def violation(self, x: np.ndarray, g: np.ndarray) -> float:
        """Largest violation of the constraint and variable bounds at ``(x, g)``.

        Args:
            x: decision variables.
            g: constraint values at ``x``.
        """
        viol = bound_violation(g, self.lbg, self.ubg)
        if self.lbx is not None or self.ubx is not None:
            lo = -np.inf if self.lbx is None else self.lbx
            hi = np.inf if self.ubx is None else self.ubx
            viol = max(viol, bound_violation(x, lo, hi))
        return viol

    def eval(self, arg):
        """Record one iterate (called by IPOPT after each iteration).

        Args:
            arg: the ``nlpsol`` outputs at the iterate (``f``, ``x``, ``g``, ...).
        """
        d = dict(zip(ca.nlpsol_out(), arg))
        f = float(d["f"])
        x = np.array(d["x"]).ravel()
        g = np.array(d["g"]).ravel()
        viol = self.violation(x, g)
        self.count += 1
        self.last = (f, x.copy())
        if math.isfinite(f) and viol <= self.feas_tol and (self.best is None or f < self.best[0]):
            self.best = (f, x.copy())
        if self.least_violation is None or viol < self.least_violation[0]:
            self.least_violation = (viol, f, x.copy())
        report_iteration(self.count - 1, f, viol)         # snakeocp.progress, if asked
        return [0]


def _vector(value, n: int) -> np.ndarray:       # a number or n numbers -> (n,) floats
    return np.broadcast_to(np.asarray(value, dtype=float).ravel(), (n,)).astype(float)


class Kept(str, enum.Enum):
    """Which iterate a solve returns (compares equal to its value)."""

    SOLUTION = "solution"
    BEST_FEASIBLE = "best feasible iterate"
    LEAST_VIOLATION = "least-violation iterate"
    LAST = "last iterate"
    START = "start"

    def __str__(self) -> str:
        return self.value

    def describe(self, feasible_tol: float) -> str:
        """What the kept point is, in words.

        Args:
            feasible_tol: the violation up to which an iterate counted as feasible.
        """
        return {
            Kept.SOLUTION: "the converged solution",
            Kept.BEST_FEASIBLE: "the best iterate IPOPT visited that meets every constraint "
                                f"to {feasible_tol:g} (lowest objective among those)",
            Kept.LEAST_VIOLATION: "the iterate IPOPT visited with the smallest constraint "
                                  f"violation (none met every constraint to {feasible_tol:g})",
            Kept.LAST: "IPOPT's last iterate",
            Kept.START: "the start (IPOPT returned no iterate)",
        }[self]


# --------------------------------------------------------------------------- driver
@dataclass(frozen=True, eq=False)
class NlpOutcome:
    """What one IPOPT solve gave.

    Attributes:
        x: the kept iterate (see ``kept``).
        f: the objective at ``x`` as IPOPT evaluated it (NaN for the start).
        status: :class:`Status` of the solve (from IPOPT's return status;
            SOLVER_FAILED when an evaluation raised).
        return_status: IPOPT's return status word.
        iterations: IPOPT's iteration count.
        kept: which iterate ``x`` is (:class:`Kept`).
        message: the outcome in words (status, iterations, what was kept).
        error: the last line of an exception raised inside the solve, or None.
        stats: ``solver.stats()``.
        cpu_time: ``{"build_solver": s, "solve": s}`` (process time).
        wall_time: seconds of the solve itself.
        options: the :class:`NlpOptions` it ran with.
    """

    x: np.ndarray
    f: float
    status: Status
    return_status: str
    iterations: int
    kept: Kept
    message: str
    error: str | None
    stats: dict
    cpu_time: dict
    wall_time: float
    options: NlpOptions

    @property
    def success(self) -> bool:
        return self.status.ok


def _kept_iterate(success: bool, x, f, recorder: IterateRecorder, x0):
    """``(kept, x, f)``: the solution, else best feasible, least violation, last, start."""
    if success and x is not None:
        return Kept.SOLUTION, x, f
    if recorder.best is not None:
        return Kept.BEST_FEASIBLE, recorder.best[1], recorder.best[0]
    if recorder.least_violation is not None:
        _, f_l, x_l = recorder.least_violation
        return Kept.LEAST_VIOLATION, x_l, f_l
    if x is not None:
        return Kept.LAST, x, f
    return Kept.START, np.asarray(x0, dtype=float).ravel().copy(), math.nan


def solve_nlp(problem: dict, x0, *, options: NlpOptions | None = None, lbx=-np.inf,
              ubx=np.inf, lbg=0.0, ubg=0.0, casadi_options: dict | None = None,
              name: str = "nlp", partial=None) -> NlpOutcome:
    """Solve ``problem`` with IPOPT from ``x0`` and keep the most useful iterate.

    Args:
        problem: ``{"x": ..., "f": ..., "g": ...}`` for ``casadi.nlpsol``.
        x0: start point.
        options: :class:`NlpOptions` (default IPOPT's defaults).
        lbx, ubx: variable bounds (numbers or arrays).
        lbg, ubg: constraint bounds (default 0: equalities).
        casadi_options: further ``nlpsol`` options that belong to the problem
            (``hess_lag``, ``jac_g_x``, ``expand``, ...); an
            ``iteration_callback`` here is an error (the driver sets its own).
        name: the solver's name.
        partial: the problem's result of an outcome, offered with the iterate kept so far.
    Returns:
        an :class:`NlpOutcome`; a failed solve is never raised, its status and
        kept iterate say what happened.
    """
    options = options or NlpOptions()
    casadi_options = dict(casadi_options or {})
    if "iteration_callback" in casadi_options:
        raise ValueError("casadi_options must not set iteration_callback: solve_nlp "
                         "records the iterates itself")
    nx = int(problem["x"].numel())
    ng = int(problem["g"].numel()) if "g" in problem else 0
    recorder = IterateRecorder(nx, ng, options.feasible_tol, lbg, ubg, lbx, ubx,
                               name=f"{name}_iterates")
    opts = {**options.to_casadi(), **casadi_options, "iteration_callback": recorder}
    if partial is not None:      # for a hard stop on Ctrl-C (snakeocp.cli._interrupt)
        stop = {"return_status": "User_Requested_Stop"}
        offer_partial(lambda: partial(_outcome(recorder, x0, options, stop)))
    c0 = time.process_time()
    solver = ca.nlpsol(name, "ipopt", problem, opts)
    cpu = {"build_solver": time.process_time() - c0}
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        x, f, error = np.array(res["x"]).ravel(), float(res["f"]), None
    except RuntimeError as err:                      # evaluation errors inside IPOPT
        x, f, error = None, math.nan, str(err).strip().splitlines()[-1]
    cpu["solve"] = time.process_time() - c0
    wall = time.perf_counter() - w0
    return _outcome(recorder, x0, options, dict(solver.stats()), x, f, error, cpu, wall)


def _outcome(recorder, x0, options, stats, x=None, f=math.nan, error=None, cpu=None, wall=math.nan):
    """The :class:`NlpOutcome` of a solve with these IPOPT ``stats``, ``x``, ``f``, ``error``."""
    return_status = str(stats.get("return_status", "unknown"))
    status = ipopt_status(return_status) if error is None else Status.SOLVER_FAILED
    iterations = int(stats.get("iter_count", max(recorder.count - 1, 0)))
    kept, x, f = _kept_iterate(status.ok, x, f, recorder, x0)
    message = (f"{describe_ipopt(return_status)} (IPOPT status {return_status} after "
               f"{iterations} iterations)")
    if error is not None:
        message += f"; the solve raised: {error}"
    if not status.ok:
        message += f"; kept {kept.describe(options.feasible_tol)}"
    return NlpOutcome(x, f, status, return_status, iterations, kept, message, error,
                      stats, cpu or {}, wall, options)
