"""The result of a gait optimisation: typed fields, one array layout, export.

Array layout as in :class:`~snakeocp.trajectory.Trajectory`: the first axis is
time. ``grid`` holds the collocation grid (every interval start followed by its
collocation points, then the period end), ``refined`` the collocation
polynomials evaluated on a finer uniform grid.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._json import to_jsonable
from ..gaits import Gait
from ..nlp import Kept
from ..status import Status
from ..trajectory import write_columns_csv
from .._repr import compact_repr

__all__ = ["GaitSolution", "SampledGait", "Resimulation"]


@dataclass(frozen=True, eq=False)
class SampledGait:
    """One period sampled on a time grid.

    Attributes:
        t: times [s], (K,), from 0 to the period.
        x: states, (K, n_x).
        u: actuator torques [N m] or forces [N], (K, N-1).
        joint_accelerations: commanded joint accelerations ``S vdot``, (K, N-1).
        joint_coordinates: phi [rad or m], (K, N-1).
        joint_velocities: phi_dot, (K, N-1).
        forward_velocity: [m/s], (K,).
        power: ``sum u_i phi_dot_i`` [W], (K,).
        heading: [rad], (K,).
        cm_position: [m], (K, 2).
    """

    __repr__ = compact_repr

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    joint_accelerations: np.ndarray
    joint_coordinates: np.ndarray
    joint_velocities: np.ndarray
    forward_velocity: np.ndarray
    power: np.ndarray
    heading: np.ndarray
    cm_position: np.ndarray

    def columns(self, state_names) -> dict:
        """Flat named columns (time, states, actuators, accelerations, outputs).

        Args:
            state_names: names of the columns of ``x``.
        """
        cols = {"t": self.t}
        for i, name in enumerate(state_names):
            cols[name] = self.x[:, i]
        for i in range(self.u.shape[1]):
            cols[f"actuator{i + 1}"] = self.u[:, i]
        for i in range(self.u.shape[1]):
            cols[f"joint_acceleration{i + 1}"] = self.joint_accelerations[:, i]
        cols["forward_velocity"] = self.forward_velocity
        cols["power"] = self.power
        cols["heading"] = self.heading
        return cols


@dataclass(frozen=True, eq=False)
class Resimulation:
    """The optimal gait re-simulated with IDAS from the collocation initial state.

    Attributes:
        trajectory: the simulated :class:`~snakeocp.trajectory.Trajectory` (one period).
        mean_forward_velocity: its mean forward velocity over the period [m/s].
        mean_power: its mean power [W] (signed) and ``mean_absolute_power``, in the
            solution's watts (complex-model watts by the power factor with a schedule).
        velocity_error: |U_sim - U_col| / |U_col|.
        power_error: |P_sim - P_col| / |P_col|.
        state_error: max over the interval starts of the inf-norm of x_sim - x_col
            (mixed units: rad, m, rad/s, m/s).
        periodicity_error: inf-norm of the simulated shape/velocity states at the
            period end minus at the start (positions excluded).
        status: the simulator's :class:`~snakeocp.status.Status` (a ``str`` too:
            ``"success"``).
        message: why the re-simulation stopped early, in words (empty on success).
    """

    __repr__ = compact_repr

    trajectory: object
    mean_forward_velocity: float
    mean_power: float
    mean_absolute_power: float
    velocity_error: float
    power_error: float
    state_error: float
    periodicity_error: float
    status: Status
    message: str = ""

    def to_dict(self) -> dict:
        return {"mean_forward_velocity": self.mean_forward_velocity,
                "mean_power": self.mean_power,
                "mean_absolute_power": self.mean_absolute_power,
                "velocity_error": self.velocity_error, "power_error": self.power_error,
                "state_error": self.state_error,
                "periodicity_error": self.periodicity_error, "status": str(self.status),
                "message": self.message}


@dataclass(frozen=True, eq=False)
class GaitSolution:
    """An optimal (or best found) gait.

    Attributes:
        problem: the :class:`~snakeocp.ocp.GaitProblem`.
        transcription: the :class:`~snakeocp.ocp.DirectCollocation`.
        status: a :class:`~snakeocp.status.Status`; ``Status.SUCCESS`` when IPOPT
            converged (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``).
        solver_status: IPOPT's own return status.
        iterations: IPOPT iteration count.
        message: what happened, in words; on failure why, and which iterate the
            fields hold.
        iterate: which iterate the fields hold, a :class:`snakeocp.nlp.Kept` (equal
            to its words): ``"solution"`` on success; after a failure
            ``"best feasible iterate"`` (lowest objective among the iterates that
            meet every constraint to ``SolverOptions.feasible_tol``),
            ``"least-violation iterate"``, ``"last iterate"`` or ``"start"``.
        alpha, omega, beta: the gait parameters (parametric; None for free-form),
            alpha in the model's joint unit, omega [rad/s], beta [rad].
        period: T [s].
        mean_forward_velocity: [m/s] (collocation quadrature).
        mean_power: mean ``sum u_i phi_dot_i`` [W] (signed); ``mean_absolute_power``
            the mean of ``sum_i |u_i phi_dot_i|`` (smoothed as in the problem).
        cost_of_transport: mean power (the problem's convention) / mean forward
            velocity [J/m].
        max_abs_actuator: [N m or N]; max_abs_joint: [rad or m].
        heading_change: net heading change over the period [rad].
        constraint_violation: largest violation of any constraint at the returned
            iterate; ``violations`` per constraint group.
        grid: the collocation grid, a :class:`SampledGait`.
        refined: the polynomials on a refined grid, a :class:`SampledGait`.
        resimulation: a :class:`Resimulation` or None.
        objective: the objective value (scaled as solved).
        cpu_time: CPU seconds of ``warm_start``, ``build``, ``solve``, ``resimulate``.
        closest_feasible: after a failure with a required speed, the fastest gait
            under the other limits (a :class:`GaitSolution`), else None.
        state_names: names of the columns of ``x``.
        schedule: with a gait schedule, the complex-model gait the optimum stands
            for and what the schedule gives there (``alpha_rad``, ``alpha_deg``,
            ``amplitude_map_m_per_rad``, ``joint_amplitude_m``, ``power_factor``,
            ``coefficients``, ``params``, and the means in the model's own watts,
            ``mean_power_control_oriented``); ``alpha`` is then the model's joint
            amplitude [m] and the mean powers are complex-model watts (the sampled
            ``power`` of ``grid`` and ``refined`` stays the model's own). None
            without a schedule.
    """

    __repr__ = compact_repr

    problem: object
    transcription: object
    status: Status
    solver_status: str
    iterations: int
    message: str
    alpha: float | None
    omega: float | None
    beta: float | None
    period: float
    mean_forward_velocity: float
    mean_power: float
    mean_absolute_power: float
    cost_of_transport: float
    max_abs_actuator: float
    max_abs_joint: float
    heading_change: float
    constraint_violation: float
    violations: dict
    grid: SampledGait
    refined: SampledGait
    objective: float
    state_names: tuple
    resimulation: Resimulation | None = None
    iterate: Kept = Kept.SOLUTION
    cpu_time: dict = field(default_factory=dict)
    decision: np.ndarray | None = field(default=None, repr=False)
    closest_feasible: "GaitSolution | None" = field(default=None, repr=False)
    schedule: dict | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """IPOPT converged (``status`` is ``Status.SUCCESS``)."""
        return self.status.ok

    @property
    def gait(self) -> Gait | None:
        """The optimal sinusoidal gait (parametric problems), offset 0."""
        if self.alpha is None:
            return None
        return Gait(self.problem.pattern, self.alpha, self.omega, self.beta)

    @property
    def params_vector(self) -> np.ndarray:
        """The model's parameter vector at the solution (a schedule's at the optimal
        gait, else the problem's)."""
        if self.schedule is not None:
            return np.asarray(self.schedule["params"], dtype=float)
        return self.problem.params_vector

    @property
    def power_factor(self) -> float:
        """Watts of the solution's mean powers per watt of the model (the schedule's
        power factor, else 1)."""
        return 1.0 if self.schedule is None else float(self.schedule["power_factor"])

    @property
    def initial_state(self) -> np.ndarray:
        return self.grid.x[0].copy()

    def sample_state(self, t) -> np.ndarray:
        """States at times in [0, period] from the refined grid (linear between
        refined samples; used for warm starts).

        Args:
            t: times [s], a number or an array (M,).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.stack([np.interp(t, self.refined.t, self.refined.x[:, i])
                         for i in range(self.refined.x.shape[1])], axis=1)

    def to_dict(self) -> dict:
        """Scalars for JSON (SI units; keys ending ``_deg`` are degrees)."""
        out = {
            "model": self.problem.model.name, "n_links": self.problem.model.n_links,
            "pattern": self.problem.pattern, "objective": self.problem.objective,
            "success": self.success, "status": str(self.status),
            "solver_status": self.solver_status, "iterations": self.iterations,
            "message": self.message, "iterate": str(self.iterate),
            "alpha": self.alpha, "omega": self.omega, "beta": self.beta,
            "omega_deg": None if self.omega is None else math.degrees(self.omega),
            "beta_deg": None if self.beta is None else math.degrees(self.beta),
            "period": self.period,
            "mean_forward_velocity": self.mean_forward_velocity,
            "mean_power": self.mean_power,
            "mean_absolute_power": self.mean_absolute_power,
            "cost_of_transport": self.cost_of_transport,
            "max_abs_actuator": self.max_abs_actuator, "max_abs_joint": self.max_abs_joint,
            "heading_change": self.heading_change,
            "constraint_violation": self.constraint_violation,
            "violations": self.violations,
            "problem": self.problem.describe(),
            "transcription": self.transcription.describe(),
            "cpu_time": self.cpu_time,
        }
        if self.alpha is not None and self.problem.model.joint.is_angle:
            out["alpha_deg"] = math.degrees(self.alpha)
        if self.closest_feasible is not None:
            cf = self.closest_feasible
            out["closest_feasible"] = {
                "success": cf.success, "status": str(cf.status),
                "solver_status": cf.solver_status, "alpha": cf.alpha,
                "omega": cf.omega, "beta": cf.beta, "period": cf.period,
                "mean_forward_velocity": cf.mean_forward_velocity,
                "mean_power": cf.mean_power, "cost_of_transport": cf.cost_of_transport}
        if self.schedule is not None:
            out["schedule"] = dict(self.schedule)
        if self.resimulation is not None:
            out["resimulation"] = self.resimulation.to_dict()
            out["resimulation_velocity_error"] = self.resimulation.velocity_error
            out["resimulation_state_error"] = self.resimulation.state_error
        return out

    def save_trajectory(self, path, refined: bool = True) -> Path:
        """Write one period as CSV (or JSON by suffix).

        Args:
            path: the file to write; a ``.json`` suffix writes JSON with the summary.
            refined: write the refined grid (default) rather than the collocation grid.
        """
        path = Path(path)
        data = self.refined if refined else self.grid
        cols = data.columns(self.state_names)
        if path.suffix == ".json":
            path.write_text(json.dumps({**{k: v.tolist() for k, v in cols.items()},
                                        "summary": to_jsonable(self.to_dict())}))
            return path
        return write_columns_csv(path, cols)

