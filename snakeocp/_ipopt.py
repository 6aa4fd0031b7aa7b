"""An IPOPT iteration callback that keeps the best iterate seen.

Used by the gait optimisation and the calibration: when IPOPT stops without
converging, what it returns is its last iterate, which is often not the most
useful point it visited. The recorder keeps the lowest-objective iterate among
those that meet the constraints to ``feas_tol`` and, failing that, the iterate
with the smallest constraint violation.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["IterateRecorder", "bound_violation"]


def bound_violation(value, lower, upper) -> float:
    """The largest amount by which ``value`` leaves ``[lower, upper]`` (elementwise):
    0 inside, inf if any value is NaN (so a NaN never passes for feasible)."""
    value = np.asarray(value, dtype=float)
    if value.size == 0:
        return 0.0
    if np.isnan(value).any():
        return math.inf
    return float(max(0.0, np.max(lower - value), np.max(value - upper)))


class IterateRecorder(ca.Callback):
    """IPOPT ``iteration_callback`` recording the best iterate.

    Args:
        nx, ng: numbers of decision variables and constraints.
        feas_tol: largest constraint violation counted as feasible.
        lbg, ubg: constraint bounds (default 0: equalities).
        lbx, ubx: variable bounds (default none). Interior-point iterates satisfy
            them, but they are counted for completeness.

    Attributes:
        best: ``(f, x)`` with the lowest objective among feasible iterates, or None.
        least_violation: ``(violation, f, x)`` with the smallest violation.
        last: ``(f, x)`` of the last iterate; ``count`` the number of iterates.
    """

    def __init__(self, nx: int, ng: int, feas_tol: float, lbg=None, ubg=None,
                 lbx=None, ubx=None, name: str = "iterates"):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.feas_tol = int(nx), int(ng), float(feas_tol)
        self.lbg = np.zeros(ng) if lbg is None else np.broadcast_to(lbg, (ng,)).astype(float)
        self.ubg = np.zeros(ng) if ubg is None else np.broadcast_to(ubg, (ng,)).astype(float)
        self.lbx = None if lbx is None else np.broadcast_to(lbx, (nx,)).astype(float)
        self.ubx = None if ubx is None else np.broadcast_to(ubx, (nx,)).astype(float)
        self.best = None
        self.least_violation = None
        self.last = None
        self.count = 0
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def violation(self, x: np.ndarray, g: np.ndarray) -> float:
        viol = bound_violation(g, self.lbg, self.ubg)
        if self.lbx is not None or self.ubx is not None:
            lo = -np.inf if self.lbx is None else self.lbx
            hi = np.inf if self.ubx is None else self.ubx
            viol = max(viol, bound_violation(x, lo, hi))
        return viol

    def eval(self, arg):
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
        return [0]
