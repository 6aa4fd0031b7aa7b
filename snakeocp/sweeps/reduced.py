"""The compiled sweep evaluator: one gait on the body states of the reduced
closed loop, in one call into generated C.

Under the acceleration PD (eq. 41) the joints follow ``e'' + k_d e' + k_p e =
0`` whatever the fluid does, so their motion from rest is known in closed form
(:func:`snakeocp.closedloop.body.pd_joint_motion`) and only the body states
(heading, CM position and their rates; for the complex model in the linear
coordinates of :func:`snakeocp.closedloop.body.body_coordinates`) need
integrating. They are not stiff: the PD's fast error mode (-45.6 1/s at ``k_p =
200``, ``k_d = 50``), which bounds every integrator of the full loop, is inside
the closed form. The ODE ``s' = f(tau, s, P)`` in the normalised time ``tau = t
/ t_end`` (one library serves every gait of a sample count) goes to the
compiled DOP853 (:func:`snakeocp.compiled.ode_integrator`, adaptive, every
sample a step end, at a tenth of the sweep's tolerances:
:data:`TOLERANCE_FACTOR`); the record's samples (forward velocity, heading,
actuator values, joint velocities, power) come from one compiled map over the
samples,
and :func:`snakeocp.sweeps.evaluate.trajectory_metrics` reduces them exactly as
it reduces a :class:`~snakeocp.trajectory.Trajectory` (same trapezoids, same
windows).

Used by :func:`snakeocp.sweeps.evaluate_point` when compilation is on and the
controller is ``"acceleration"`` (any model: the computed torque serves any
input matrix); otherwise the point is simulated as before (IDAS or CVODES on the full loop).
Its records differ from IDAS's by less than IDAS's own error at the sweep's
tolerance (``tests/test_sweep_reduced.py``, benchmarks/README.md).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from .. import compiled
from ..closedloop import body_loop, pd_joint_motion
from ..gaits import N_GAIT_PARAMS, Gait, JointPD, gait_parameter_vector
from ..models.base import Model
from ..simulate import SimulationInterrupted
from ..trajectory import Trajectory

__all__ = ["applies", "BodySamples", "simulate_body"]

#: most DOP853 steps between two samples
MAX_STEPS = 20000
#: DOP853 runs at the sweep's rtol and atol times this: at the sweep's own 1e-6
#: the complex model with quadratic drag (|v| v, not smooth) strayed by 5.9e-8
#: m/s in mean speed at the centre gait, over IDAS's 3.7e-8; at 1e-7 by 6.6e-10,
#: for 2 % more evaluations on the linear-drag model (1310 against 1286)
TOLERANCE_FACTOR = 0.1


def applies(model: Model, kind: str) -> bool:
    """Whether the reduced evaluator serves ``model`` under the PD law ``kind``
    (compilation on and the acceleration PD).

    Args:
        model: the model.
        kind: the PD law, ``"acceleration"`` or ``"torque"``.
    """
    del model                       # every model: the computed torque serves any B
    return kind == "acceleration" and compiled.enabled()


@dataclasses.dataclass(frozen=True)
class BodySamples:
    """The samples of a reduced run that the sweep's metrics read (the fields
    and window arithmetic of :class:`~snakeocp.trajectory.Trajectory`).

    Args:
        t: sample times [s], (K,).
        forward_velocity: CM velocity along the heading [m/s], (K,).
        heading: heading [rad], (K,).
        u: actuator values, (K, N-1).
        joint_velocities: phi_dot, (K, N-1).
        power: ``sum_i u_i phi_dot_i`` [W], (K,).
        x: the full state ``[q; v]``, (K, n_x).
    """

    t: np.ndarray
    forward_velocity: np.ndarray
    heading: np.ndarray
    u: np.ndarray
    joint_velocities: np.ndarray
    power: np.ndarray
    x: np.ndarray

    window_mask = Trajectory.window_mask
    time_average = Trajectory.time_average
    absolute_power = Trajectory.absolute_power


def _n_params(model: Model) -> int:
    """Size of ``P = [p; g; E0; t_end]``."""
    return model.n_p + N_GAIT_PARAMS + model.n_links - 1 + 2 * model.n_u + 1


def _symbols(model: Model):
    """``(tau, s, P, p, g, E0, t)``: the ODE's inputs and the pieces of ``P``."""
    n_s = 2 * (model.n_q - model.n_u)
    tau, s, P = ca.SX.sym("tau"), ca.SX.sym("s", n_s), ca.SX.sym("P", _n_params(model))
    ng = N_GAIT_PARAMS + model.n_links - 1
    p, g = P[:model.n_p], P[model.n_p:model.n_p + ng]
    E0, t_end = P[model.n_p + ng:-1], P[-1]
    return tau, s, P, p, g, E0, tau * t_end


def _ode(model: Model) -> ca.Function:
    """``sdot = f(tau, s, P)`` in the normalised time."""
    tau, s, P, p, g, E0, t = _symbols(model)
    sdot = body_loop(model)(s, pd_joint_motion(t, g, E0, model.n_links), p)[0]
    name = f"{model.name.replace('-', '_')}_body_loop"
    return ca.Function(name, [tau, s, P], [sdot * P[-1]], ["t", "x", "p"], ["xdot"])


def _samples_function(model: Model, k: int) -> ca.Function:
    """``(tau (1 x k), s (n_s x k), P) -> rows [U, heading, power, u, phi_dot, x]``."""
    tau, s, P, p, g, E0, t = _symbols(model)
    nu = model.n_u
    j = pd_joint_motion(t, g, E0, model.n_links)
    _, x, u = body_loop(model)(s, j, p)
    out = model.output_dict(x, u, p)
    row = ca.vertcat(out["forward_velocity"], out["heading"], ca.dot(u, j[nu:2 * nu]), u,
                     j[nu:2 * nu], x)
    f = ca.Function("body_samples", [tau, s, P], [row])
    name = f"{model.name.replace('-', '_')}_body_samples_{k}"
    ins = [ca.MX.sym("tau", 1, k), ca.MX.sym("s", s.shape[0], k), ca.MX.sym("P", P.shape[0])]
    return ca.Function(name, ins, [f.map(k)(*ins)], ["tau", "s", "P"], ["rows"])


def _integrator(model: Model, n_samples: int, rtol: float, atol: float):
    ode = model.cached(("body_loop_ode",), lambda: _ode(model))
    grid = np.linspace(0.0, 1.0, n_samples + 1)[1:]
    return model.cached(("body_loop_dop853", n_samples, rtol, atol, MAX_STEPS),
                        lambda: compiled.ode_integrator(ode.name(), ode, grid, rtol, atol,
                                                        MAX_STEPS))


def _samples(model: Model, n_samples: int):
    return model.cached(("body_samples", n_samples), lambda: compiled.compile_function(
        _samples_function(model, n_samples + 1), with_jacobian=False))


def simulate_body(model: Model, gait: Gait, controller: JointPD, params, t_end: float,
                  n_samples: int, rtol: float, atol: float) -> tuple[BodySamples, str]:
    """The reduced closed loop from rest over ``[0, t_end]`` on ``n_samples + 1``
    equally spaced samples: ``(samples, "")``, or ``(samples so far, why it
    failed)``.

    Args:
        model: the model (:func:`applies`).
        gait: the gait (a constant offset).
        controller: the acceleration PD.
        params: the coefficient vector.
        t_end: the end time [s].
        n_samples: the number of sample intervals.
        rtol, atol: DOP853's tolerances.

    Raises:
        SimulationInterrupted: Ctrl-C arrived during the integration.
    """
    segments = gait.offset.segments(0.0, t_end)
    if len(segments) != 1:
        raise ValueError("the reduced sweep evaluator needs a constant offset")
    p = np.asarray(params, dtype=float).ravel()
    g = gait_parameter_vector(gait, controller, model.n_links, segments[0][2])
    ref0 = gait.reference(0.0, model.n_links)      # from rest: e(0) = phi*(0)
    P = np.concatenate([p, g, ref0[0][0], ref0[1][0], [t_end]])
    F = _integrator(model, n_samples, rtol, atol)
    xs, error, _ = F.run(np.zeros(F.n_x), P)
    if error is not None and "interrupted" in str(error):   # Ctrl-C stops the sweep
        raise SimulationInterrupted(f"interrupted by the user at t = "
                                    f"{xs.shape[0] * t_end / n_samples:.6g} s")
    reached = xs.shape[0]
    tau = np.linspace(0.0, 1.0, n_samples + 1)
    S = np.vstack([np.zeros((1, F.n_x)), xs])
    S_full = np.vstack([S, np.repeat(S[-1:], n_samples + 1 - S.shape[0], axis=0)])
    rows = np.array(_samples(model, n_samples)(tau[None, :], S_full.T, P))[:, :reached + 1]
    nu = model.n_u
    samples = BodySamples(t=tau[:reached + 1] * t_end, forward_velocity=rows[0],
                          heading=rows[1], power=rows[2], u=rows[3:3 + nu].T,
                          joint_velocities=rows[3 + nu:3 + 2 * nu].T,
                          x=rows[3 + 2 * nu:].T)
    return samples, ("" if error is None else str(error))
