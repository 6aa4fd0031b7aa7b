"""Design on the control-oriented model, confirm on the complex one (issue 12 item 5).

A gait optimised on the scheduled control-oriented model stands for a
complex-model gait (alpha the complex model's joint angle). :func:`confirm_on_complex`
runs that gait on the complex model from rest until its orbit has settled and
measures its last period, and solves the complex model's own gait problem under
the same limits (power budget in the same watts, alpha, omega and beta within the
same bounds), so that the design can be judged by the model it stands for: the
complex speed against the control-oriented prediction, and against the best the
complex model can do.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .._repr import compact_repr
from ..gaits import Gait
from ..models import make_model
from ..params import paper_params
from .evaluate import steady_state_metrics
from .problem import GaitProblem
from .solution import GaitSolution
from .solve import solve_gait

__all__ = ["Confirmation", "confirm_on_complex", "complex_problem"]


@dataclass(frozen=True, eq=False)
class Confirmation:
    """A scheduled control-oriented optimum checked on the complex model.

    Attributes:
        gait: the complex-model gait the optimum stands for (alpha [rad]).
        predicted_speed: the control-oriented optimum's mean forward velocity [m/s].
        predicted_power: its mean power [W of the complex model, by the schedule].
        complex_speed: ``gait`` on the complex model, mean forward velocity over
            the last period after ``settle_time`` [m/s].
        complex_power: its mean power [W] (the problem's power convention).
        complex_optimum: the complex model's own optimum under the same limits (a
            :class:`~snakeocp.ocp.GaitSolution`), or None when not asked for.
        settle_time: simulated time before the measured period [s].
    """

    __repr__ = compact_repr

    gait: Gait
    predicted_speed: float
    predicted_power: float
    complex_speed: float
    complex_power: float
    complex_optimum: GaitSolution | None
    settle_time: float

    @property
    def speed_error_vs_prediction(self) -> float:
        """``complex_speed / predicted_speed - 1``."""
        return self.complex_speed / self.predicted_speed - 1.0

    @property
    def power_error_vs_prediction(self) -> float:
        """``complex_power / predicted_power - 1`` (the schedule's power factor's
        error at this gait)."""
        return self.complex_power / self.predicted_power - 1.0

    @property
    def speed_error_vs_complex_optimum(self) -> float:
        """``complex_speed / complex optimum's speed - 1`` (NaN without it)."""
        if self.complex_optimum is None:
            return math.nan
        return self.complex_speed / self.complex_optimum.mean_forward_velocity - 1.0

    def to_dict(self) -> dict:
        """Scalars for JSON (errors in %, angles also in degrees)."""
        g = self.gait
        out = {"gait": {"pattern": g.pattern, "alpha_deg": math.degrees(g.amplitude),
                        "omega_deg": math.degrees(g.frequency),
                        "beta_deg": math.degrees(g.phase_shift)},
               "predicted_speed": self.predicted_speed,
               "predicted_power": self.predicted_power,
               "complex_speed": self.complex_speed, "complex_power": self.complex_power,
               "settle_time": self.settle_time,
               "speed_error_vs_prediction_pct": 100 * self.speed_error_vs_prediction,
               "speed_error_vs_complex_optimum_pct":
                   100 * self.speed_error_vs_complex_optimum,
               "power_error_vs_prediction_pct": 100 * self.power_error_vs_prediction,
               "complex_optimum": None}
        opt = self.complex_optimum
        if opt is not None:
            out["complex_optimum"] = {
                "success": opt.success, "status": str(opt.status), "message": opt.message,
                "alpha_deg": math.degrees(opt.alpha), "omega_deg": math.degrees(opt.omega),
                "beta_deg": math.degrees(opt.beta),
                "mean_forward_velocity": opt.mean_forward_velocity,
                "mean_power": opt.mean_power, "limits": opt.problem.describe()}
        return out


def complex_problem(problem: GaitProblem, complex_model=None) -> GaitProblem:
    """The complex model's gait problem under the limits of the scheduled
    ``problem``: the same objective, power budget (the same watts) and convention,
    actuator-free, ``|phi_i| <= alpha_max max_i w_i`` and omega, beta within the
    scheduled problem's bounds (its envelope).

    Args:
        problem: a scheduled :class:`GaitProblem` (control-oriented).
        complex_model: the complex model (default the paper's, N of the problem).
    """
    if problem.schedule is None:
        raise ValueError("complex_problem needs a scheduled problem (GaitProblem.schedule)")
    model = complex_model or make_model("complex", paper_params("complex",
                                                                problem.model.n_links))
    (_, a_hi), omega_b, beta_b = problem.gait_bounds()
    return GaitProblem(model, pattern=problem.pattern, objective=problem.objective,
                       max_amplitude=a_hi * float(np.max(problem.amplitude_weights())),
                       power_budget=problem.power_budget, speed=problem.speed,
                       power=problem.power, frequency_bounds=omega_b, phase_bounds=beta_b,
                       controller=problem.controller)


def confirm_on_complex(sol: GaitSolution, *, complex_model=None, settle_time: float = 60.0,
                       optimum: bool = True, transcription=None, options=None) -> Confirmation:
    """Run the complex-model gait of a scheduled optimum on the complex model, and
    (``optimum``) solve the complex model's own problem under the same limits.

    Args:
        sol: the solution of a scheduled problem (``sol.schedule`` set).
        complex_model: the complex model (default the paper's with N of the problem).
        settle_time: simulated time [s] before the measured period.
        optimum: also solve the complex model's problem (:func:`complex_problem`).
        transcription: its :class:`~snakeocp.ocp.DirectCollocation` (default
            the solution's).
        options: its :class:`~snakeocp.ocp.SolverOptions` (default the package's).
    """
    if sol.schedule is None:
        raise ValueError("confirm_on_complex needs the solution of a scheduled problem")
    problem = sol.problem
    cx = complex_problem(problem, complex_model)
    gait = Gait(problem.pattern, sol.schedule["alpha_rad"], sol.omega, sol.beta)
    m = steady_state_metrics(cx, gait, settle_time=settle_time)
    if not m["success"]:
        raise RuntimeError(f"the complex model's run of {gait} failed: {m['status']}")
    power = m["mean_power"] if problem.power == "signed" else m["mean_absolute_power"]
    best = None
    if optimum:
        best = solve_gait(cx, transcription or sol.transcription, options,
                          raise_on_failure=False)
        best = dataclasses.replace(best, decision=None)
    return Confirmation(gait, sol.mean_forward_velocity,
                        sol.mean_power if problem.power == "signed"
                        else sol.mean_absolute_power,
                        m["mean_forward_velocity"], power, best, settle_time)
