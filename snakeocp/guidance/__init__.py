"""Outer-loop control: path following with line-of-sight guidance.

* :mod:`~snakeocp.guidance.paths`: straight lines and waypoint paths (:class:`Path`);
* :mod:`~snakeocp.guidance.laws`: LOS / integral LOS and the heading controller,
  CasADi expressions that set the gait's offset (:class:`LineOfSight`);
* :mod:`~snakeocp.guidance.design`: the gains from the averaged turning
  dynamics (40f) (:func:`design_line_of_sight`);
* :mod:`~snakeocp.guidance.follow`: the run with waypoint events
  (:func:`follow_path`, :class:`PathFollowingResult`);
* :mod:`~snakeocp.guidance.stability`: the converged orbit on a straight path
  and its Floquet multipliers;
* :mod:`~snakeocp.guidance.linear`: the linearised LOS loop with the joint PD and
  the sideslip, and a plant's steady turning response
  (:func:`linear_los_poles`, :func:`turning_response`).

The outer loop itself is :mod:`snakeocp.closedloop.outer`. See
docs/path-following.md.
"""

from .design import (DEFAULT_LOOKAHEAD_LENGTHS, GUIDANCE_KINDS, design_line_of_sight,
                     gait_speed, heading_loop, robot_length, triple_pole)
from .follow import PathFollowingError, check_headway, follow_path, start_state
from .result import CONVERGENCE_THRESHOLD, PathFollowingResult, convergence_time, period_mean
from .laws import (DEFAULT_OFFSET_LIMIT, HeadingController, LineOfSight,
                   heading_rate_expression, turning_coefficients, wrap_angle)
from .paths import Path, PathError, load_path
from .linear import TurningResponse, linear_los_matrix, linear_los_poles, turning_response
from .stability import (PathOrbit, PathOrbitError, find_path_orbit,
                        path_monodromy_finite_difference, path_period_map)

__all__ = ["Path", "PathError", "load_path", "LineOfSight", "HeadingController",
           "DEFAULT_OFFSET_LIMIT", "heading_rate_expression", "turning_coefficients",
           "wrap_angle", "design_line_of_sight", "triple_pole", "heading_loop", "gait_speed",
           "robot_length", "GUIDANCE_KINDS", "DEFAULT_LOOKAHEAD_LENGTHS", "follow_path",
           "PathFollowingResult", "PathFollowingError", "check_headway",
           "convergence_time", "period_mean", "start_state", "CONVERGENCE_THRESHOLD",
           "PathOrbit", "PathOrbitError", "find_path_orbit", "path_period_map",
           "path_monodromy_finite_difference", "TurningResponse", "turning_response",
           "linear_los_matrix", "linear_los_poles"]
