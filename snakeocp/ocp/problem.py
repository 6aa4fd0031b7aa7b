"""The periodic gait optimisation problem (what is optimised, under which limits).

One gait period of the closed loop is optimised with a free period. Two families
of decision variables:

* ``pattern="lateral"`` or ``"eel"`` (parametric): alpha, omega, beta of eq. (5)
  or (6) with zero offset; the joints follow the reference through the PD law
  (41) on the partially feedback-linearised dynamics, ``S vdot = ubar``;
* ``pattern="free"`` (free-form): the joint motion itself. The commanded joint
  accelerations ``S vdot`` at the collocation points are free; the actuator
  torques (forces) are whatever the model needs to realise them.

Power is the mechanical actuator power ``P = sum_i u_i phi_dot_i`` [W]. With
``power="signed"`` (default) negative power is energy recovered by the actuators
and counted as such (the mean is the energy dissipated in the fluid per unit
time on a periodic orbit); ``power="absolute"`` charges every actuator its
``|u_i phi_dot_i|`` (no regeneration, no transfer between joints; the same as
``Trajectory.mean_power(absolute=True)``), smoothed as ``sqrt(z^2 + eps^2) - eps``
with ``eps = power_smoothing``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..gaits import JointPD, amplitude_profile
from ..models.base import Model
from ..params import check_finite, check_positive

__all__ = ["GaitProblem", "PATTERNS", "OBJECTIVES", "POWER_CONVENTIONS"]

PATTERNS = ("lateral", "eel", "free")
OBJECTIVES = ("speed", "cot", "power")
POWER_CONVENTIONS = ("signed", "absolute")


def _opt_positive(name, value, unit):
    return None if value is None else check_positive(name, value, unit)


@dataclass(frozen=True, eq=False)
class GaitProblem:
    """A periodic gait optimisation problem for one model.

    Attributes:
        model: the :class:`~snakeocp.models.Model`.
        pattern: ``"lateral"``, ``"eel"`` (parametric) or ``"free"`` (free-form).
        objective: ``"speed"`` (maximise the mean forward velocity), ``"cot"``
            (minimise the cost of transport, mean power / mean forward velocity,
            [J/m]) or ``"power"`` (minimise the mean power at the required speed).
        max_amplitude: bound on every joint coordinate ``|phi_i|`` over the
            period [rad for the complex model, m for the control-oriented one];
            for a parametric gait this is ``|alpha| max_i w_i <= max_amplitude``.
        max_actuator: bound on every actuator ``|u_i|`` [N m or N].
        power_budget: bound on the mean power [W] (convention ``power``).
        speed: required mean forward velocity [m/s]: a lower bound for every
            objective; objective ``"power"`` needs it.
        power: ``"signed"`` or ``"absolute"`` (see the module docstring).
        power_smoothing: eps of the smoothed absolute value [W].
        frequency_bounds: bounds on omega = 2 pi / T [rad/s].
        phase_bounds: bounds on beta [rad] (parametric gaits).
        controller: the joint PD (41) the parametric gaits run under; its gains
            set how the joints follow the reference (kind "acceleration" only).
        params: model coefficients (None: the model's preset).
        smoothing: free-form only: weight of a penalty on the squared differences
            of the commanded joint accelerations between successive collocation
            points (normalised by their mean square at the warm start). Without it
            the free-form optimum can chatter between collocation points, where
            the quadrature of power does not see it (measured: the re-simulated
            power was 50 times the collocation value on the complex model). On
            a smooth gait the penalty is about ``smoothing (2 pi / (K d))^2`` of
            the objective. 0 disables it.
        no_net_heading_change: constrain the heading to return to its initial
            value after one period (else it may turn by a free angle per period).
        schedule: a gait schedule (:class:`~snakeocp.calibration.Schedule`, the
            file of ``snakeocp calibrate --schedule``) for the control-oriented
            model, or None. With it the decision alpha is the complex model's joint
            amplitude [rad] that the gait stands for, the coefficients and the
            amplitude map are the schedule's CasADi expressions of (alpha, omega,
            beta), the mean power is in complex-model watts (the scheduled power
            factor times the model's own; the budget, the objective and the
            solution's means too), ``max_amplitude`` bounds the complex model's
            joint angle [rad], and alpha, omega and beta are bounded to the
            schedule's envelope as well.
    """

    model: Model
    pattern: str = "lateral"
    objective: str = "speed"
    max_amplitude: float | None = None
    max_actuator: float | None = None
    power_budget: float | None = None
    speed: float | None = None
    power: str = "signed"
    power_smoothing: float = 1e-4
    frequency_bounds: tuple[float, float] = (0.2, 20.0)
    phase_bounds: tuple[float, float] = (0.0, math.pi)
    controller: JointPD = field(default_factory=JointPD)
    params: object = None
    no_net_heading_change: bool = True
    smoothing: float = 1e-2
    schedule: object = None

    def __post_init__(self):
        if not isinstance(self.model, Model):
            raise ValueError("model must be a snakeocp Model (see snakeocp.models.make_model)")
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.power not in POWER_CONVENTIONS:
            raise ValueError(f"power must be one of {POWER_CONVENTIONS}, got {self.power!r}")
        joint = self.model.joint
        object.__setattr__(self, "max_amplitude",
                           _opt_positive("max_amplitude", self.max_amplitude, joint.unit))
        object.__setattr__(self, "max_actuator", _opt_positive(
            "max_actuator", self.max_actuator, joint.actuator_unit))
        object.__setattr__(self, "power_budget",
                           _opt_positive("power_budget", self.power_budget, "W"))
        object.__setattr__(self, "speed", _opt_positive("speed", self.speed, "m/s"))
        check_positive("power_smoothing", self.power_smoothing, "W")
        if check_finite("smoothing", self.smoothing) < 0:
            raise ValueError(f"smoothing must be >= 0, got {self.smoothing!r}")
        for name in ("frequency_bounds", "phase_bounds"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") \
                    or len(value) != 2:
                raise TypeError(f"{name} must be a pair (low, high), got {value!r}")
        if not isinstance(self.controller, JointPD):
            raise TypeError(f"controller must be a JointPD, got {type(self.controller).__name__}")
        lo, hi = (check_finite("frequency_bounds", v) for v in self.frequency_bounds)
        if not 0 < lo < hi:
            raise ValueError(f"frequency_bounds must satisfy 0 < omega_min < omega_max "
                             f"[rad/s], got {self.frequency_bounds}")
        object.__setattr__(self, "frequency_bounds", (lo, hi))
        blo, bhi = (check_finite("phase_bounds", v) for v in self.phase_bounds)
        if not blo < bhi:
            raise ValueError(f"phase_bounds must satisfy beta_min < beta_max [rad], "
                             f"got {self.phase_bounds}")
        object.__setattr__(self, "phase_bounds", (blo, bhi))
        if self.objective == "power" and self.speed is None:
            raise ValueError("objective 'power' (minimise mean power at a required speed) "
                             "needs speed, the required mean forward velocity [m/s]")
        if self.pattern != "free" and self.controller.kind != "acceleration":
            raise ValueError("the parametric gaits run under the PD law (41) on commanded "
                             "joint accelerations: controller.kind must be 'acceleration'")
        self.model.params_vector(self.params)      # validates params
        if self.schedule is not None:
            self._check_schedule()

    def _check_schedule(self) -> None:
        if not hasattr(self.schedule, "n_links"):
            raise TypeError(f"schedule must be a snakeocp.calibration.Schedule, got "
                            f"{type(self.schedule).__name__} {self.schedule!r}")
        if self.model.joint.is_angle:
            raise ValueError(f"a gait schedule sets the control-oriented model's "
                             f"coefficients; it does not apply to the {self.model.name} model")
        if not self.parametric:
            raise ValueError("a gait schedule depends on (alpha, omega, beta): it needs a "
                             "parametric pattern (lateral or eel), not 'free'")
        if self.schedule.n_links != self.model.n_links:
            raise ValueError(f"the gait schedule is calibrated for N = "
                             f"{self.schedule.n_links} links, the model has "
                             f"{self.model.n_links}")
        bounds = self.gait_bounds()
        for name, (lo, hi) in zip(("alpha", "omega", "beta"), bounds):
            if not lo < hi:
                raise ValueError(f"the limits leave no {name} inside the schedule's "
                                 f"envelope: bounds [{lo:.6g}, {hi:.6g}] (rad, rad/s)")

    @property
    def parametric(self) -> bool:
        return self.pattern != "free"

    @property
    def params_vector(self) -> np.ndarray:
        return self.model.params_vector(self.params)

    def amplitude_weights(self) -> np.ndarray:
        """``w_i`` of eq. (5)/(6) (parametric gaits)."""
        return amplitude_profile(self.pattern, self.model.n_links)

    def alpha_bounds(self) -> tuple[float, float]:
        """Bounds on alpha >= 0 (a negative alpha is a half-period time shift); with
        a schedule, on the complex model's joint amplitude [rad] within the envelope."""
        if self.schedule is not None:
            return self.gait_bounds()[0]
        if self.max_amplitude is not None:
            return (0.0, self.max_amplitude / float(np.max(self.amplitude_weights())))
        # without a bound: the model's default (60 deg of joint angle, or half a
        # link length)
        return (0.0, self.model.default_joint_bound(self.params))

    def gait_bounds(self) -> tuple[tuple[float, float], ...]:
        """Bounds on the decision ``(alpha, omega, beta)`` of a parametric gait: the
        problem's own, and with a schedule its envelope too (alpha the complex
        model's joint amplitude [rad], omega [rad/s], beta [rad])."""
        if self.schedule is None:
            return (self.alpha_bounds(), self.frequency_bounds, self.phase_bounds)
        env = self.schedule.envelope[self.pattern]
        rad = {name: (math.radians(lo), math.radians(hi)) for name, (lo, hi) in env.items()}
        a_hi = rad["alpha"][1]
        if self.max_amplitude is not None:
            a_hi = min(a_hi, self.max_amplitude / float(np.max(self.amplitude_weights())))
        own = {"omega": self.frequency_bounds, "beta": self.phase_bounds}
        return ((rad["alpha"][0], a_hi),) + tuple(
            (max(own[n][0], rad[n][0]), min(own[n][1], rad[n][1])) for n in ("omega", "beta"))

    def schedule_function(self):
        """The schedule as a CasADi Function of the gait (see
        :func:`snakeocp.calibration.schedule_casadi.schedule_function`), or None."""
        if self.schedule is None:
            return None
        from ..calibration.schedule_casadi import schedule_function
        return schedule_function(self.schedule, self.pattern, self.model.param_names)

    def scheduled(self, gait_params) -> dict:
        """What the model runs for the decision ``(alpha, omega, beta)``: ``amplitude``
        (the model's joint amplitude), ``params`` (its parameter vector),
        ``power_factor`` and ``amplitude_map`` (1 and None without a schedule).

        Args:
            gait_params: ``(alpha, omega, beta)`` in the decision's units.
        """
        alpha = float(gait_params[0])
        f = self.schedule_function()
        if f is None:
            return {"amplitude": alpha, "params": self.params_vector, "power_factor": 1.0,
                    "amplitude_map": None}
        from ..calibration.schedule import GaitPoint
        # numerically first: a map that overflows at this gait is refused naming the file
        self.schedule.values(GaitPoint(self.pattern, *(float(v) for v in gait_params)))
        out = f(gait=ca.DM([float(v) for v in gait_params]), p=self.params_vector)
        return {"amplitude": float(out["joint_amplitude"]),
                "params": np.array(out["params"], dtype=float).ravel(),
                "power_factor": float(out["power_factor"]),
                "amplitude_map": float(out["amplitude_map"])}

    def describe(self) -> dict:
        return {"model": self.model.name, "n_links": self.model.n_links,
                "pattern": self.pattern, "objective": self.objective,
                "max_amplitude": self.max_amplitude, "max_actuator": self.max_actuator,
                "power_budget": self.power_budget, "speed": self.speed,
                "power": self.power, "frequency_bounds": list(self.frequency_bounds),
                "phase_bounds": list(self.phase_bounds),
                "controller": {"kp": self.controller.kp, "kd": self.controller.kd},
                "no_net_heading_change": self.no_net_heading_change,
                "smoothing": self.smoothing if self.pattern == "free" else None,
                "joint_unit": self.model.joint_unit,
                "schedule": None if self.schedule is None else {
                    "envelope": self.schedule.envelope[self.pattern],
                    "max_amplitude_unit": "rad (complex-model joint angle)"}}
