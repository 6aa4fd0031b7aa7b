"""The closed loop of a model under a joint controller, written once.

:mod:`snakeocp.closedloop.pd` holds the joint PD of the paper (eq. 41) as an
explicit ODE and as an IDAS DAE in residual form; simulation, linearisation,
shooting and Floquet analysis, free-form re-simulation and calibration build on
it (see that module's docstring for how each calls it).
"""

from .pd import (CONTROLLER_KINDS, SOLVERS, closed_loop_functions, closed_loop_jacobians,
                 commanded_acceleration_dae, gait_parameter_matrix, integrator_inputs,
                 loop_symbols, pd_command, segment_integrator)
from .body import body_coordinates, body_loop, error_transition, pd_joint_motion
from .reduced import (body_vector_field, full_state, joint_and_body_indices, joint_motion,
                      rk4_body_step)

__all__ = ["CONTROLLER_KINDS", "SOLVERS", "closed_loop_functions", "closed_loop_jacobians",
           "commanded_acceleration_dae", "gait_parameter_matrix", "integrator_inputs",
           "loop_symbols", "pd_command", "segment_integrator",
           "body_vector_field", "full_state", "joint_and_body_indices", "joint_motion",
           "rk4_body_step",
           "body_coordinates", "body_loop", "error_transition", "pd_joint_motion"]
