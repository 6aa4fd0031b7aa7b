"""The linearised LOS loop with the joint PD and the sideslip, and the steady
turning response of a plant that it needs (docs/path-following.md, section 9).

(L3) keeps the heading dynamics (H1) and the LOS law (G1) only. Two more things
decide how a plant's cross-track error enters a narrow band: the joint PD (41),
through which the commanded offset reaches the joints (the outer law sets
``phi_0`` as a parameter of the reference, without its derivatives), and the
**sideslip** in a turn, the angle between the CM's direction of motion and the
heading. With ``c`` the sideslip per unit of offset in a steady turn and the
state ``z = [e, theta - gamma, theta_dot, phi_0, phi_0_dot]`` (offset realised
by the joints, revolute-equivalent rad), linearised about the path::

    e'       = U (theta - gamma + c phi_0)                         (L5)
    theta''  = -a theta' + b U phi_0                               (H1)
    phi_0''  = k_p (phi_c - phi_0) - k_d phi_0'                     (41)
    phi_c    = -(k_theta (theta - gamma + e / Delta) + k_omega theta')   (H5), (G1)

With ``c = 0`` and ``k_p -> inf`` the characteristic polynomial is (L3). The
sideslip couples the offset straight into the cross-track rate: ``c > 0`` (the
CM moves into the turn) damps the LOS loop, ``c < 0`` (it moves out of the
turn) makes it oscillate more. A law with the heading notch (F2) adds its
states ``[z, z']``, ``z'' = (w_c/Q)(theta' - z') - w_c^2 z``, and (H5) sees
``theta - z`` and ``theta' - z'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..gaits import Gait, JointPD
from ..models.base import Model
from ..models.layout import REVOLUTE

__all__ = ["TurningResponse", "turning_response", "linear_los_matrix", "linear_los_poles"]


@dataclass(frozen=True)
class TurningResponse:
    """A plant's steady turn at a constant offset, over one gait period.

    Attributes:
        offset: the offset phi_0 [rad, revolute-equivalent].
        speed: the CM's speed over the period (chord / T) [m/s].
        turn_rate: the heading's rate over the period [rad/s].
        sideslip: direction of the chord minus the period-mean heading [rad]
            (positive: the CM moves to the left of the heading).
    """

    offset: float
    speed: float
    turn_rate: float
    sideslip: float

    @property
    def turn_rate_per_offset(self) -> float:
        """``turn_rate / offset`` [1/s]: ``b U / a`` of (H1) at steady state."""
        return self.turn_rate / self.offset

    @property
    def sideslip_per_offset(self) -> float:
        """``c`` of (L5): ``sideslip / offset`` [rad/rad]."""
        return self.sideslip / self.offset


def turning_response(model: Model, gait: Gait, controller: JointPD | None = None,
                     params=None, *, offset: float = math.radians(2.5),
                     offset_map: float | None = None, settle_periods: int = 18,
                     samples_per_period: int = 100) -> TurningResponse:
    """Simulate a steady turn from rest and measure it over the period after
    ``settle_periods``: the chord of the CM over that period (its direction is the
    direction of motion at mid-period, for a circular turn) against the heading
    averaged over the same period (the mid-period heading; the average also
    removes the gait's oscillation of the mean link angle).

    Args:
        model: the model.
        gait: the gait (its offset is replaced).
        controller: the joint PD (default k_p = 200, k_d = 50).
        params: coefficients (None: the model's preset).
        offset: phi_0 [rad, revolute-equivalent], nonzero; small enough that the
            robot turns less than pi/2 in a period (a ValueError otherwise).
        offset_map: the model's joint offset per radian of phi_0 (a gait schedule's
            amplitude map); None: the joint layout's equivalence.
        settle_periods: gait periods before the measured one, >= 1.
        samples_per_period: output samples per period, >= 2.
    """
    from ..simulate import simulate

    if not (math.isfinite(offset) and offset != 0.0):
        raise ValueError(f"offset must be a nonzero angle [rad], got {offset!r}")
    if int(settle_periods) < 1 or int(samples_per_period) < 2:
        raise ValueError(f"settle_periods must be >= 1 and samples_per_period >= 2, got "
                         f"{settle_periods!r}, {samples_per_period!r}")
    n, m = int(samples_per_period), int(settle_periods)
    joint_offset = (REVOLUTE.equivalent_amplitude(offset, model.joint) if offset_map is None
                    else float(offset_map) * offset)
    turning = Gait(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift, joint_offset)
    T = gait.period
    traj = simulate(model, turning, controller or JointPD(), params=params,
                    solver="idas", timepts=np.linspace(0.0, (m + 1) * T, (m + 1) * n + 1))
    chord = traj.cm_position[-1] - traj.cm_position[m * n]
    window = traj.heading[m * n:]
    if not abs(window[-1] - window[0]) < math.pi / 2:
        raise ValueError(f"the robot turns {window[-1] - window[0]:.3g} rad in the measured "
                         f"period at the offset {offset!r} rad: too tight a turn to measure "
                         "over one period (less than pi/2 needed); give a smaller offset")
    mean_heading = float(np.sum(0.5 * (window[1:] + window[:-1])) / n)
    slip = math.atan2(chord[1], chord[0]) - mean_heading
    return TurningResponse(float(offset), float(np.hypot(*chord) / T),
                           float((window[-1] - window[0]) / T),
                           float(math.atan2(math.sin(slip), math.cos(slip))))


def linear_los_matrix(a: float, b: float, speed: float, law, *, sideslip: float = 0.0,
                      controller: JointPD | None = None) -> np.ndarray:
    """The matrix of the linearised LOS loop (L5), (H1), (41), (H5), (G1) on the
    state ``[e, theta - gamma, theta_dot, phi_0, phi_0_dot]``; the joint PD's two
    rows and columns are left out for an ideal joint loop (``controller=False``),
    and the notch's ``[z, z']`` (F2) follow when the law has one.

    Args:
        a: (H1)'s ``lambda_1 / (1 + lambda_3)`` [1/s].
        b: (H1)'s turning gain per m/s of speed [1/(m s)] (``turning_coefficients``).
        speed: U, the speed along the path [m/s], > 0.
        law: the LOS law (:class:`~snakeocp.guidance.LineOfSight`: ``lookahead``, the
            heading gains and its notch; its integral state is not modelled here).
        sideslip: c, the sideslip per unit of offset [rad/rad] (:func:`turning_response`).
        controller: the joint PD of kind ``"acceleration"`` (default k_p = 200,
            k_d = 50); False: the joints realise the commanded offset at once.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be > 0 m/s, got {speed!r}")
    pd = None if controller is False else (controller or JointPD())
    if pd is not None and pd.kind != "acceleration":
        raise ValueError("the linearised loop models the joint PD of kind 'acceleration' "
                         f"(eq. (41) realised exactly), got {pd.kind!r}")
    h, U = law.heading, float(speed)
    wc = float(getattr(law, "notch_frequency", 0.0))
    n_pd, n_f = (0 if pd is None else 2), (2 if wc > 0 else 0)
    n = 3 + n_pd + n_f
    i_f = 3 + n_pd                                            # the notch's z, z'
    row_c = np.zeros(n)                                       # phi_c
    row_c[:3] = -h.k_theta / law.lookahead, -h.k_theta, -h.k_omega
    if n_f:
        row_c[i_f:] = h.k_theta, h.k_omega
    M = np.zeros((n, n))
    M[0, 1], M[1, 2], M[2, 2] = U, 1.0, -a
    if pd is None:                                            # phi = phi_c
        M[0] += U * sideslip * row_c
        M[2] += b * U * row_c
    else:
        M[0, 3], M[2, 3], M[3, 4] = U * sideslip, b * U, 1.0
        M[4] = pd.kp * row_c
        M[4, 3:5] += -pd.kp, -pd.kd
    if n_f:
        q = float(law.notch_quality)
        M[i_f, i_f + 1] = 1.0
        M[i_f + 1, 2], M[i_f + 1, i_f], M[i_f + 1, i_f + 1] = wc / q, -wc**2, -wc / q
    return M


def linear_los_poles(a: float, b: float, speed: float, law, *, sideslip: float = 0.0,
                     controller: JointPD | None = None) -> np.ndarray:
    """The eigenvalues of :func:`linear_los_matrix` [1/s], slowest first.

    Args:
        a, b, speed, law, sideslip, controller: as for :func:`linear_los_matrix`.
    """
    ev = np.linalg.eigvals(linear_los_matrix(a, b, speed, law, sideslip=sideslip,
                                             controller=controller))
    return ev[np.lexsort((ev.imag, -ev.real))]
