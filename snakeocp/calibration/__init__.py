"""Calibration of the control-oriented model's coefficients against complex-model runs.

* :mod:`.data`: gait sets, reference runs, labelled netCDF files;
* :mod:`.parameterisation`: the decision vector of a fit and the amplitude map;
* :mod:`.shooting`: the multiple-shooting transcription of the closed loop;
* :mod:`.fit`: weighted least squares with IPOPT, the typed result;
* :mod:`.report`: fitted values, costs, held-out errors, identifiability;
* :mod:`.schedule`, :mod:`.schedule_file`, :mod:`.schedule_design`,
  :mod:`.schedule_fit`: the gait-scheduled calibration (coefficients, amplitude
  map and power factor as smooth functions of the gait over an envelope);
  :mod:`.schedule_casadi`: a schedule as a CasADi Function of the gait (for the
  gait optimisation); :mod:`.scheduled_run`: runs whose c_t depends on the
  commanded offset (a schedule's turn drag).
"""

from .data import GAIT_SETS, CalibrationData, GaitRun, GaitSpec, gait_set, generate_data
from .fit import (DEFAULT_FREE, FIT_OPTIONS, MAX_BOUND_FACTOR, CalibrationResult,
                  check_coefficients, fit)
from .parameterisation import (ALPHA_REF, AMPLITUDE_MAP_MODES, COEFFICIENTS,
                               PAPER_AMPLITUDE_MAP, Parameterisation, joint_amplitude)
from .schedule import ENVELOPE, EnvelopeWarning, GaitPoint, Schedule, ScheduledCoefficients
from .schedule_casadi import schedule_function
from .schedule_fit import calibrate_schedule
from .scheduled_run import (simulate_scheduled, turn_drag_coefficients, turn_drag_expression,
                            turn_drag_params)
from .shooting import FILTERS, CalibrationProblem, FitWeights

__all__ = ["GAIT_SETS", "PAPER_AMPLITUDE_MAP", "CalibrationData", "GaitRun", "GaitSpec",
           "gait_set", "generate_data", "AMPLITUDE_MAP_MODES", "COEFFICIENTS", "ALPHA_REF",
           "DEFAULT_FREE", "FIT_OPTIONS", "MAX_BOUND_FACTOR", "FILTERS", "CalibrationProblem",
           "CalibrationResult", "FitWeights", "Parameterisation", "check_coefficients", "fit",
           "joint_amplitude", "ENVELOPE", "EnvelopeWarning", "GaitPoint", "Schedule",
           "ScheduledCoefficients", "calibrate_schedule", "schedule_function",
           "simulate_scheduled", "turn_drag_coefficients", "turn_drag_expression",
           "turn_drag_params"]
