"""Settings of the gait optimisation: the gait OCP's tuned IPOPT values and how
the NLP is built and run.

IPOPT itself is driven by :func:`snakeocp.nlp.solve_nlp`, the package's one NLP
driver; :meth:`SolverOptions.nlp_options` turns the IPOPT part of these settings
into its :class:`~snakeocp.nlp.NlpOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..nlp import NlpOptions
from ..params import check_integer

__all__ = ["SolverOptions"]


@dataclass(frozen=True)
class SolverOptions:
    """Options of the gait optimisation (the defaults are the gait OCP's tuned values).

    Attributes:
        max_iter: IPOPT iteration limit.
        tol: IPOPT's convergence tolerance (scaled NLP error).
        constr_viol_tol: absolute constraint-violation tolerance at convergence.
        acceptable_tol: tolerance of IPOPT's "solved to acceptable level".
        linear_solver: IPOPT's linear solver (``"mumps"`` ships with CasADi).
        mumps_pivot_order: MUMPS fill-reducing ordering (5: METIS, measured 2-4x
            faster than the automatic choice on these banded periodic KKT systems).
        mu_strategy: barrier update, ``"monotone"`` (default) or ``"adaptive"``.
            From the simulated warm start, monotone with a small ``mu_init``
            converged in 10-15 iterations where adaptive wandered for hundreds
            (control-oriented model, N = 10, measured).
        mu_init: initial barrier parameter (small: the warm start is close to a
            periodic orbit already).
        print_level: IPOPT verbosity 0..12 (0: silent).
        objective_scale: the objective is divided by the warm start's value of the
            objective quantity times this factor (larger: smaller objective, more
            cautious steps).
        derivatives: how the constraint Jacobian and the Lagrangian Hessian are
            built. ``"structured"`` (default): one interval's exact derivatives built
            in SX and mapped over the intervals, assembled with the constant
            coupling between them (see ``solve._StructuredDerivatives``).
            ``"casadi"``: CasADi's AD on the whole NLP graph (same matrices, slower
            to evaluate in MX or slower to build with ``expand``).
        expand: with ``derivatives="casadi"``, expand the MX graph to SX before
            solving: faster evaluations, but the whole-NLP SX Hessian takes seconds
            to build, so off by default.
        blas_threads: OpenBLAS threads during the solve (the library MUMPS uses);
            1 by default: on these KKT systems more threads gave no wall-clock gain,
            doubled the CPU time and made iteration counts vary between runs
            (measured, see ``snakeocp/ocp/_blas.py``). ``None`` leaves it alone.
        extra: further IPOPT options, passed through unchanged.
        feasible_tol: largest constraint violation for which an iterate counts as
            feasible when a failed solve chooses which iterate to keep.
    """

    max_iter: int = 500
    tol: float = 1e-8
    constr_viol_tol: float = 1e-8
    acceptable_tol: float = 1e-6
    linear_solver: str = "mumps"
    mumps_pivot_order: int = 5
    mu_strategy: str = "monotone"
    mu_init: float = 1e-3
    print_level: int = 0
    objective_scale: float = 1.0
    derivatives: str = "structured"
    expand: bool = False
    blas_threads: int | None = 1
    extra: dict = field(default_factory=dict)
    feasible_tol: float = 1e-6

    def __post_init__(self):
        check_integer("max_iter", self.max_iter)
        check_integer("print_level", self.print_level)
        if self.blas_threads is not None:
            check_integer("blas_threads", self.blas_threads)
        if isinstance(self.max_iter, bool) or int(self.max_iter) != self.max_iter \
                or not 0 <= self.max_iter < 2**31:
            raise ValueError(f"max_iter must be an integer in [0, 2**31 - 1], got "
                             f"{self.max_iter!r}")
        for name in ("tol", "constr_viol_tol", "acceptable_tol", "mu_init", "feasible_tol"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and 0 < val < 1):
                raise ValueError(f"{name} must be in (0, 1), got {val!r}")
        if self.mu_strategy not in ("adaptive", "monotone"):
            raise ValueError(f"mu_strategy must be 'adaptive' or 'monotone', "
                             f"got {self.mu_strategy!r}")
        if self.blas_threads is not None and (
                isinstance(self.blas_threads, bool) or int(self.blas_threads) != self.blas_threads
                or self.blas_threads < 1):
            raise ValueError(f"blas_threads must be None or an integer >= 1, "
                             f"got {self.blas_threads!r}")
        if self.derivatives not in ("structured", "casadi"):
            raise ValueError(f"derivatives must be 'structured' or 'casadi', "
                             f"got {self.derivatives!r}")
        if not 0 <= int(self.print_level) <= 12:
            raise ValueError(f"print_level must be in [0, 12], got {self.print_level!r}")

    def nlp_options(self) -> NlpOptions:
        """The IPOPT part as the NLP driver's :class:`~snakeocp.nlp.NlpOptions`."""
        return NlpOptions(
            max_iter=int(self.max_iter), tol=self.tol, constr_viol_tol=self.constr_viol_tol,
            acceptable_tol=self.acceptable_tol, mu_strategy=self.mu_strategy,
            mu_init=self.mu_init, linear_solver=self.linear_solver,
            mumps_pivot_order=(int(self.mumps_pivot_order) if self.linear_solver == "mumps"
                               else None),
            print_level=int(self.print_level), feasible_tol=self.feasible_tol,
            extra=dict(self.extra))

    def casadi_options(self) -> dict:
        """The ``nlpsol`` options that belong to the problem rather than to IPOPT."""
        return {"expand": bool(self.expand)}

    def to_casadi(self) -> dict:
        """All options of ``casadi.nlpsol`` as the solve passes them (without the
        derivative Functions and the iteration callback, which it adds)."""
        return {**self.nlp_options().to_casadi(), **self.casadi_options()}
