"""Periodic gait optimisation by direct collocation (IPOPT through CasADi).

Three separate objects, as in rockit: the problem (:class:`GaitProblem`), the
transcription (:class:`DirectCollocation`) and the solver options
(:class:`SolverOptions`); :func:`solve_gait` combines them and returns a
:class:`GaitSolution`.
"""

from .collocation import SCHEMES, DirectCollocation
from .options import SolverOptions
from .problem import OBJECTIVES, PATTERNS, POWER_CONVENTIONS, GaitProblem
from .solution import GaitSolution, Resimulation, SampledGait
from .evaluate import (AMPLITUDE_EQUIVALENCE, COMPARISON_AMPLITUDE, GridResult, grid_axes,
                       grid_search, steady_state_metrics, transfer_gait)
from .resimulate import resimulate
from .solve import solve_gait
from .confirm import Confirmation, complex_problem, confirm_on_complex
from .warm_start import default_initial_gait, periodic_warm_start

__all__ = ["GaitProblem", "DirectCollocation", "SolverOptions", "GaitSolution",
           "SampledGait", "Resimulation", "solve_gait", "resimulate",
           "periodic_warm_start", "default_initial_gait", "PATTERNS", "OBJECTIVES",
           "POWER_CONVENTIONS", "SCHEMES", "steady_state_metrics", "grid_search",
           "GridResult", "grid_axes", "transfer_gait", "AMPLITUDE_EQUIVALENCE",
           "COMPARISON_AMPLITUDE", "Confirmation", "complex_problem", "confirm_on_complex"]
