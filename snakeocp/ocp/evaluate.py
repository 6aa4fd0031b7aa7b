"""Gaits judged by simulation: steady-state metrics, brute-force grids, model transfer.

These are the yardsticks for the collocation optimum: a grid of sinusoidal gaits
each simulated with IDAS until its orbit has settled, scored under the same
limits as a :class:`GaitProblem`.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import metrics
from ..gaits import Gait
from ..models import joint_layout
from ..scenarios import PAPER_AMPLITUDE
from ..simulate import simulate
from .problem import GaitProblem

__all__ = ["steady_state_metrics", "grid_search", "grid_axes", "GridResult",
           "transfer_gait", "AMPLITUDE_EQUIVALENCE", "COMPARISON_AMPLITUDE"]

#: joint amplitude of the control-oriented model [m] per radian of the complex model
#: that gives the same link angles: the paper's 0.043 m for 13.9 deg (Figs. 5-6)
AMPLITUDE_EQUIVALENCE = PAPER_AMPLITUDE["control-oriented"] / PAPER_AMPLITUDE["complex"]

#: the joint amplitude bound of the study and benchmark comparisons: 0.05 m for the
#: control-oriented model and the equivalent angle (16.16 deg) for the complex one
COMPARISON_AMPLITUDE = {"control-oriented": 0.05, "complex": 0.05 / AMPLITUDE_EQUIVALENCE}


def steady_state_metrics(problem: GaitProblem, gait: Gait, *, settle_time: float = 30.0,
                         min_periods: int = 6, samples_per_period: int = 100) -> dict:
    """Simulate ``gait`` from rest until settled and measure its last period.

    Runs ``max(min_periods, ceil(settle_time / T) + 1)`` periods (the slowest
    transient, surge, decays with a time constant of a few seconds for the paper's
    coefficients) and returns the mean forward velocity, mean power (signed and
    absolute), cost of transport (J/m, in the problem's power convention: the
    quantity objective ``"cot"`` minimises), largest actuator value and heading
    change over the last period, as defined in :mod:`snakeocp.metrics`.

    Args:
        problem: the :class:`GaitProblem` (model, controller, coefficients, power
            convention).
        gait: the gait to simulate.
        settle_time: simulated time [s] the transient is given to die out.
        min_periods: the fewest periods simulated.
        samples_per_period: output samples per period (the means use them).

    Returns ``{"success": False, "status"}`` when the simulation fails.
    """
    if problem.schedule is not None:
        raise ValueError("steady_state_metrics simulates the problem's model with its own "
                         "coefficients; a scheduled problem's depend on the gait: "
                         "simulate the schedule's coefficients at the gait instead")
    T = gait.period
    periods = max(min_periods, math.ceil(settle_time / T) + 1)
    k = samples_per_period
    timepts = np.linspace(0.0, periods * T, periods * k + 1)
    traj = simulate(problem.model, gait, problem.controller, solver="idas", timepts=timepts,
                    params=problem.params_vector, rtol=1e-8, atol=1e-8,
                    raise_on_failure=False)
    if not traj.success:
        return {"success": False, "status": traj.status}
    w = ((periods - 1) * T, periods * T)
    return {"success": True, **metrics.window_metrics(traj, w, power=problem.power),
            "max_abs_actuator": metrics.max_abs_actuator(traj, w),
            "heading_change": metrics.net_heading_change(traj, w),
            "periods": periods}


@dataclass(frozen=True)
class GridResult:
    """A brute-force grid over (alpha, omega, beta).

    Attributes:
        points: (M, 3) array of alpha, omega, beta.
        metrics: one dict of :func:`steady_state_metrics` per point.
        feasible: (M,) which points meet the problem's limits.
        score: (M,) the problem's objective as a quantity to maximise (speed, or
            minus cost of transport, or minus mean power); -inf where infeasible.
        best: index of the best feasible point (-1 if none).
        cpu_time: CPU seconds for the whole grid.
    """

    points: np.ndarray
    metrics: list
    feasible: np.ndarray
    score: np.ndarray
    best: int
    cpu_time: float

    @property
    def best_point(self):
        return None if self.best < 0 else self.points[self.best]

    @property
    def best_metrics(self):
        return None if self.best < 0 else self.metrics[self.best]


def _score(problem: GaitProblem, m: dict) -> tuple[bool, float]:
    if not m.get("success"):
        return False, -math.inf
    P_lim = m["mean_power"] if problem.power == "signed" else m["mean_absolute_power"]
    ok = True
    if problem.power_budget is not None and P_lim > problem.power_budget:
        ok = False
    if problem.max_actuator is not None and m["max_abs_actuator"] > problem.max_actuator:
        ok = False
    if problem.speed is not None and m["mean_forward_velocity"] < problem.speed:
        ok = False
    if problem.objective == "speed":
        val = m["mean_forward_velocity"]
    elif problem.objective == "cot":
        ok = ok and m["mean_forward_velocity"] > 0 and math.isfinite(m["cost_of_transport"])
        val = -m["cost_of_transport"]
    else:
        val = -P_lim
    return ok, (val if ok else -math.inf)


def grid_axes(alpha_max: float, n: int):
    """The (alpha, omega, beta) axes of the brute-force grids of the study and the
    benchmark, ``n`` points each: alpha in (0, alpha_max] (``alpha_max / n`` to
    ``alpha_max``), omega from 0.5 to 5 rad/s, beta from 10 to 90 deg.

    Args:
        alpha_max: the largest amplitude (the problem's bound) [rad or m].
        n: points per axis.
    """
    return (np.linspace(alpha_max / n, alpha_max, n), np.linspace(0.5, 5.0, n),
            np.linspace(math.radians(10), math.radians(90), n))


def grid_search(problem: GaitProblem, alphas, omegas, betas, *, progress=None,
                **metric_options) -> GridResult:
    """Evaluate every (alpha, omega, beta) by simulation under ``problem``'s limits.

    Args:
        problem: a parametric :class:`GaitProblem` (its limits decide feasibility,
            its objective the score).
        alphas: amplitudes [rad or m], within the problem's amplitude bound
            (checked).
        omegas: angular frequencies [rad/s].
        betas: phase shifts [rad].
        progress: called as ``progress(done, total)`` after each point.
        **metric_options: passed to :func:`steady_state_metrics`.
    """
    if not problem.parametric:
        raise ValueError("grid_search needs a parametric problem (pattern lateral or eel)")
    a_lo, a_hi = problem.alpha_bounds()
    alphas = np.asarray(alphas, dtype=float)
    if np.any(alphas < a_lo) or np.any(alphas > a_hi * (1 + 1e-12)):
        raise ValueError(f"alphas must lie in the amplitude bounds [{a_lo}, {a_hi}]")
    pts = np.array(list(itertools.product(alphas, omegas, betas)), dtype=float)
    per_point, feas, score = [], [], []
    c0 = time.process_time()
    for i, (a, w, b) in enumerate(pts):
        m = steady_state_metrics(problem, Gait(problem.pattern, a, w, b), **metric_options)
        ok, val = _score(problem, m)
        per_point.append(m)
        feas.append(ok)
        score.append(val)
        if progress is not None:
            progress(i + 1, len(pts))
    cpu = time.process_time() - c0
    score = np.array(score)
    best = int(np.argmax(score)) if np.any(np.isfinite(score)) else -1
    return GridResult(pts, per_point, np.array(feas), score, best, cpu)


def transfer_gait(gait: Gait, source: str, target: str) -> Gait:
    """The same gait for another model: the amplitude converted with the paper's
    equivalence (0.043 m <-> 13.9 deg, equal link angles), omega and beta kept.

    Args:
        gait: the gait of the ``source`` model.
        source, target: model names, ``"complex"`` or ``"control-oriented"``.
    """
    src, dst = joint_layout(source), joint_layout(target)
    if src == dst:
        return gait
    alpha = src.equivalent_amplitude(gait.amplitude, dst)
    return Gait(gait.pattern, alpha, gait.frequency, gait.phase_shift, gait.offset)
