"""The result of a closed-loop MPC run: the plant's trajectory, per-step solve
times, iterations and failures, and the measures of issue 16."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..status import Status
from ..trajectory import Trajectory, write_columns_csv
from .problem import MpcSettings

__all__ = ["MpcResult", "run_status"]


@dataclass(frozen=True, eq=False)
class MpcResult:
    """A closed-loop MPC run.

    Attributes:
        trajectory: the plant's trajectory (``samples`` points per control step).
        settings: the controller's settings (:class:`MpcSettings`, or
            :class:`~snakeocp.mpc.GaitMpcSettings` for the gait-parameter variant).
        step_times: control instants [s], (M,).
        solve_times: wall-clock time of each solve [s], (M,).
        cpu_times: process CPU time of each solve [s], (M,).
        iterations: solver iterations per step, (M,).
        solved: whether each step's solve succeeded, (M,) (False: the shifted
            plan was applied).
        commands: the applied commanded joint accelerations, plant unit, (M, N-1);
            for the gait-parameter variant the gait ``[alpha, omega, beta, phi_0]``
            (revolute-equivalent) set at each update, (M, 4).
        cross_track_error: signed distance of the CM to the path [m] (path
            objective; zeros otherwise), at the trajectory's samples.
        period: the gait period [s] used for period means.
        info: the run's settings for JSON (plant, current, start, path, ...).
        status, message: the plant integration's outcome.
    """

    trajectory: Trajectory
    settings: MpcSettings
    step_times: np.ndarray
    solve_times: np.ndarray
    cpu_times: np.ndarray
    iterations: np.ndarray
    solved: np.ndarray
    commands: np.ndarray
    cross_track_error: np.ndarray
    period: float
    info: dict = field(default_factory=dict)
    status: Status = Status.SUCCESS
    message: str = ""

    @property
    def success(self) -> bool:
        """True when the plant was integrated to the end (solver failures are
        counted in :attr:`failures`, not here)."""
        return self.status.ok

    @property
    def failures(self) -> int:
        """Steps whose solve failed (the shifted plan was applied)."""
        return int(np.sum(~self.solved))

    def timing(self, skip: int = 1) -> dict:
        """Per-step solve times [s]: median, 95th percentile, max, mean CPU.

        Args:
            skip: leading steps left out (the first solve starts cold).
        """
        w, c = self.solve_times[skip:], self.cpu_times[skip:]
        if w.size == 0:
            w, c = self.solve_times, self.cpu_times
        if w.size == 0:                  # no solve in the run (a gait MPC still waiting)
            return {key: None for key in ("median_solve_time", "p95_solve_time",
                                          "max_solve_time", "median_cpu_time", "p95_cpu_time",
                                          "max_cpu_time", "first_solve_time")} | {
                "timing_skips_first": int(skip)}
        return {"median_solve_time": float(np.median(w)),
                "p95_solve_time": float(np.percentile(w, 95)),
                "max_solve_time": float(np.max(w)),
                "median_cpu_time": float(np.median(c)),
                "p95_cpu_time": float(np.percentile(c, 95)),
                "max_cpu_time": float(np.max(c)),
                "first_solve_time": float(self.solve_times[0]),
                "timing_skips_first": int(skip)}

    def summary(self) -> dict:
        """Timing, iterations, failures and the closed-loop metrics (SI units)."""
        from ..guidance.result import convergence_time, period_mean

        traj = self.trajectory
        t = traj.t
        T = self.period
        t_end = float(t[-1])
        last = (max(t_end - 60.0, 0.0), t_end)
        its = self.iterations
        out = {**self.timing(),
               "iterations_median": float(np.median(its)) if its.size else None,
               "iterations_max": int(np.max(its)) if its.size else None,
               "iterations_total": int(np.sum(its)),
               "steps": int(self.solved.size), "failures": self.failures,
               "mean_forward_velocity_last_60s": traj.mean_forward_velocity(last),
               "mean_power_last_60s": traj.mean_power(last),
               "mean_power": traj.mean_power((0.0, t_end)),
               "final_position": traj.cm_position[-1].tolist(), "final_time": t_end,
               "status": str(self.status), "message": self.message}
        if self.settings.objective == "path":
            mean = period_mean(t, self.cross_track_error, T)
            tc = convergence_time(t, mean)
            after = t >= (tc if tc is not None else np.inf)
            out.update({"cross_track_error": float(mean[-1]),
                        "convergence_time": tc,
                        "max_cross_track_after_convergence":
                            float(np.max(np.abs(mean[after]))) if after.any() else None,
                        "mean_power_until_convergence":
                            traj.mean_power((0.0, tc)) if tc else None,
                        "waypoints_reached": self.info.get("waypoints_reached", 0),
                        "waypoints_total": self.info.get("waypoints_total", 0)})
        return out

    def columns(self) -> dict:
        """The trajectory's columns plus the cross-track error."""
        cols = dict(self.trajectory.columns())
        cols["cross_track_error"] = self.cross_track_error
        return cols

    def to_csv(self, path):
        """Write :meth:`columns` as CSV.

        Args:
            path: the file to write.
        """
        return write_columns_csv(path, self.columns())


def run_status(solved, status: Status, message: str, fallback: str) -> tuple[Status, str]:
    """The run's outcome with its solves counted: a run whose every solve failed
    did not control the plant (it ran ``fallback`` throughout), so it did not
    succeed, whatever the plant's integrator did.

    Args:
        solved: whether each step's solve succeeded, (M,).
        status: the plant integration's status.
        message: the plant integration's message.
        fallback: what the plant ran in place of a solved plan, in words.
    """
    solved = np.asarray(solved, dtype=bool)
    if not status.ok or solved.size == 0 or solved.any():
        return status, message
    return Status.SOLVER_FAILED, (f"all {solved.size} solves failed, so the controller "
                                  f"never steered: the plant ran throughout on {fallback}")
