"""Newton shooting on a period map ``P(r) - r = 0`` (used by :mod:`.periodic`)."""

from __future__ import annotations

import numpy as np

from ..simulate import explain_failure
from ..status import Status, watch_interrupts

__all__ = ["NewtonShooting"]


class NewtonShooting:
    """Newton shooting on ``P(r) - r = 0``; after :meth:`run`, ``r``, ``yT``, ``J``,
    ``history``, ``status`` and ``message`` say where it stopped."""

    def __init__(self, evaluate, n_r, tol, max_iter, verbose):
        self.evaluate, self.n_r, self.tol = evaluate, n_r, tol
        self.max_iter, self.verbose = max_iter, verbose
        self.history: list[float] = []
        self.r = self.yT = self.J = None
        self.status, self.message = Status.SUCCESS, ""

    def _stop(self, status: Status, message: str) -> None:
        self.status, self.message = status, message

    def run(self, r, warmup_periods: int) -> None:
        self.r = r
        with watch_interrupts() as interrupt:
            try:
                for _ in range(warmup_periods):
                    self.r = self.evaluate(self.r, False)[:self.n_r]
                self._iterate()
            except KeyboardInterrupt:
                self._interrupted()
            except RuntimeError as err:
                if interrupt.fired:          # CasADi reports Ctrl-C as a failed residual
                    return self._interrupted()
                last = self.history[-1] if self.history else float("nan")
                self._stop(Status.INTEGRATOR_FAILED,
                           f"the integrator failed during shooting: "
                           f"{explain_failure(err, 200000)}; last residual {last:.3e}")

    def _interrupted(self) -> None:
        last = self.history[-1] if self.history else float("nan")
        self._stop(Status.INTERRUPTED,
                   f"shooting interrupted by the user after {len(self.history)} Newton "
                   f"evaluations (last residual {last:.3e}); the last iterate is kept")

    def _iterate(self) -> None:
        n_r, history = self.n_r, self.history
        for it in range(self.max_iter + 1):
            self.yT, self.J = self.evaluate(self.r, True)
            res = self.yT[:n_r] - self.r
            history.append(float(np.max(np.abs(res))))
            if self.verbose is not None:
                self.verbose(it, history[-1])
            if not np.all(np.isfinite(res)):
                return self._stop(Status.SOLVER_FAILED,
                                  "the period map returned non-finite values")
            if history[-1] < self.tol:
                return None
            if it == self.max_iter:
                return self._stop(
                    Status.MAX_ITERATIONS,
                    f"Newton shooting did not converge in {self.max_iter} iterations: last "
                    f"residual ||P(r) - r||_inf = {history[-1]:.3e} (tolerance "
                    f"{self.tol:.1e}); residuals per step: "
                    + ", ".join(f"{h:.2e}" for h in history))
            try:
                self.r = self.r - np.linalg.solve(self.J[:n_r, :n_r] - np.eye(n_r), res)
            except np.linalg.LinAlgError:
                return self._stop(
                    Status.SOLVER_FAILED,
                    f"the shooting Jacobian dP/dr - I is singular (a Floquet multiplier "
                    f"equals one) at residual {history[-1]:.3e}")
        return None
