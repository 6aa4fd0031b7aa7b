"""Calibration of the control-oriented model's coefficients against complex-model runs.

* :mod:`.data`: gait sets, reference runs, labelled netCDF files;
* :mod:`.fit`: weighted least squares by multiple shooting with IPOPT;
* :mod:`.report`: fitted values, costs, held-out errors, identifiability.
"""

from .data import (GAIT_SETS, PAPER_AMPLITUDE_MAP, CalibrationData, GaitRun, GaitSpec,
                   gait_set, generate_data)
from .fit import (AMPLITUDE_MAP_MODES, COEFFICIENTS, CalibrationResult, FitWeights, fit,
                  body_vector_field, joint_motion)

__all__ = ["GAIT_SETS", "PAPER_AMPLITUDE_MAP", "CalibrationData", "GaitRun", "GaitSpec",
           "gait_set", "generate_data", "AMPLITUDE_MAP_MODES", "COEFFICIENTS",
           "CalibrationResult", "FitWeights", "fit", "body_vector_field", "joint_motion"]
