"""The power map: the plant's actuator power from the predicted joint motion.

The control-oriented model's actuator power ``u . phi'`` is not the plant's
(its prismatic joints and linearised fluid forces make it negative on average
for the paper's lateral undulation, 30 deg / 70 deg/s), so a budget in the
plant's watts cannot be put on it. The plant's power is dissipated by the
drag on the links, which grows with the square of the joint speeds; the map ::

    P_plant  ~  c |phi'_pred|^2          (phi' in the prediction's unit, m/s)

is fitted once on the plant: ``c`` is the plant's mean power over a steady gait
period divided by the period mean of ``|k phi'_plant|^2`` (``k`` the amplitude
equivalence, so ``k phi'_plant`` is the predictor's joint speed). It is checked
in the closed loop by comparing the plant's measured mean power with the budget
(docs/mpc.md, tests/test_mpc.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gaits import Gait, JointPD
from ..models.base import Model
from ..models.layout import REVOLUTE

__all__ = ["power_map", "PowerMap"]


@dataclass(frozen=True)
class PowerMap:
    """The fitted map.

    Attributes:
        scale: ``c`` [W s^2/m^2].
        gait_power: the plant's mean power on the gait it was fitted on [W].
        gait: that gait (revolute-equivalent).
    """

    scale: float
    gait_power: float
    gait: Gait


def power_map(plant: Model, predictor: Model, gait: Gait, params=None,
              periods: int = 10) -> PowerMap:
    """``c`` [W s^2/m^2] of the map in the module docstring, from a run of ``gait``
    (revolute-equivalent amplitude) on ``plant`` under the joint PD from rest,
    averaged over its last half; with the gait's mean power on the plant.

    Args:
        plant: the simulated model.
        predictor: the prediction model (its joint unit).
        gait: the gait the map is fitted on.
        params: the plant's coefficients (None: its preset).
        periods: gait periods simulated.
    """
    from ..simulate import simulate

    k = plant.joint.equivalent_amplitude(1.0, predictor.joint)
    g = Gait(gait.pattern, REVOLUTE.equivalent_amplitude(gait.amplitude, plant.joint),
             gait.frequency, gait.phase_shift)
    T = gait.period
    traj = simulate(plant, g, JointPD(), params=plant.params_vector(params),
                    solver="idas", timepts=np.linspace(0.0, periods * T, periods * 40 + 1))
    window = (periods * T / 2, periods * T)
    mean_p = traj.mean_power(window)
    speed2 = np.sum((k * traj.joint_velocities) ** 2, axis=1)
    return PowerMap(float(mean_p / traj.time_average(speed2, window)), float(mean_p), gait)
