"""Model predictive control: the control-oriented model predicts, the complex one
(or the control-oriented one, for comparison) is the plant.

* :mod:`~snakeocp.mpc.problem`: settings, limits, weights (:class:`MpcSettings`);
* :mod:`~snakeocp.mpc.transcription`: multiple shooting in fatrop's stage order;
* :mod:`~snakeocp.mpc.solvers`: fatrop, IPOPT and the real-time iteration, on
  compiled, cached code;
* :mod:`~snakeocp.mpc.estimate`: the plant's state in the prediction's coordinates;
* :mod:`~snakeocp.mpc.loop`: the receding-horizon loop (:func:`run_mpc`);
* :mod:`~snakeocp.mpc.gait_prediction`, :mod:`~snakeocp.mpc.gait_loop`: the
  economic variant over the gait parameters with the plant's modifiers
  (:func:`run_gait_mpc`); :mod:`~snakeocp.mpc.gait_gradients`: the plant's
  gradients fitted on its measured history (:class:`GaitHistory`).

See docs/mpc.md.
"""

from .compare import (BEST_SINUSOIDAL_GAIT, ilos_scenario, mpc_models, path_scenario,
                      speed_scenario)
from .estimate import command_map, state_map
from .gait_gradients import GaitHistory
from .gait_loop import gait_of, plant_gait_gradient, plant_gait_response, run_gait_mpc
from .gait_prediction import GaitMpcSettings, gait_nlp, gait_parameter_layout, gait_prediction
from .loop import RAM2016_GAIT, MpcError, MpcResult, initial_plan, plant_step_integrator, run_mpc
from .power import PowerMap, power_map
from .problem import NLP_SOLVERS, OBJECTIVES, MpcLimits, MpcSettings, MpcWeights
from .solvers import PredictionSolver, StepSolution
from .transcription import (Transcription, gait_vector, parameter_layout, power_parameters,
                            stage_dynamics, transcribe)

__all__ = ["MpcSettings", "MpcLimits", "MpcWeights", "OBJECTIVES", "NLP_SOLVERS",
           "Transcription", "transcribe", "parameter_layout", "stage_dynamics", "gait_vector",
           "power_parameters",
           "PredictionSolver", "StepSolution", "state_map", "command_map", "run_mpc",
           "MpcResult", "MpcError", "initial_plan", "plant_step_integrator", "RAM2016_GAIT",
           "power_map", "PowerMap",
           "mpc_models", "path_scenario", "ilos_scenario", "speed_scenario",
           "BEST_SINUSOIDAL_GAIT",
           "GaitMpcSettings", "gait_prediction", "gait_nlp", "gait_parameter_layout",
           "run_gait_mpc", "plant_gait_response", "plant_gait_gradient", "gait_of", "GaitHistory"]
