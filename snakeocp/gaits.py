"""Gaits (joint references) and joint controllers.

Lateral undulation, eq. (5), and eel-like motion, eq. (6), share one form::

    phi_i^*(t) = alpha * w_i * sin(omega t + (i - 1) beta) + phi_0(t)

with the amplitude profile ``w_i = 1`` (lateral undulation) or
``w_i = (N - i)/(N + 1)`` (eel-like). ``phi_0(t)`` is piecewise constant
(:class:`OffsetSchedule`). The simulator passes ``alpha, omega, beta, phi_0``
and the controller gains as integrator *parameters*, so one integrator serves
every gait of a model.

Controllers:

* :class:`JointPD` with ``kind="acceleration"`` is the PD law (41) on the
  partially feedback-linearised dynamics: it commands the joint accelerations
  ``ubar = phi_ddot^* + k_d (phi_dot^* - phi_dot) + k_p (phi^* - phi)`` and the
  model solves for the actuator torques (forces) that realise them (reading
  note 7);
* ``kind="torque"`` applies ``u = k_p (phi^* - phi) + k_d (phi_dot^* - phi_dot)``
  directly as joint torques (forces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .params import check_finite, check_nonnegative, check_positive

__all__ = ["Gait", "OffsetSchedule", "JointPD", "amplitude_profile", "PATTERNS",
           "gait_parameter_vector", "N_GAIT_PARAMS"]

PATTERNS = ("lateral", "eel")


def amplitude_profile(pattern: str, n_links: int) -> np.ndarray:
    """Joint amplitude weights ``w_i``, i = 1..N-1, of eq. (5) or (6).

    Args:
        pattern: ``"lateral"`` (``w_i = 1``) or ``"eel"`` (``w_i = (N - i)/(N + 1)``).
        n_links: number of links N.
    """
    i = np.arange(1, n_links)
    if pattern == "lateral":
        return np.ones(n_links - 1)
    if pattern == "eel":
        return (n_links - i) / (n_links + 1)
    raise ValueError(f"pattern must be one of {PATTERNS}, got {pattern!r}")


@dataclass(frozen=True)
class OffsetSchedule:
    """Piecewise-constant joint offset ``phi_0(t)``.

    ``intervals`` is a tuple of ``(t_start, t_end, value)``; outside every
    interval the offset is ``base``. Values are in the joint unit of the model
    (rad for the complex model, m for the control-oriented one).
    """

    intervals: tuple[tuple[float, float, float], ...] = ()
    base: float = 0.0

    def __post_init__(self):
        ivs = []
        if isinstance(self.intervals, (str, bytes)) or not hasattr(self.intervals, "__iter__"):
            raise TypeError(f"intervals must be a sequence of (t_start, t_end, value), got "
                            f"{self.intervals!r}")
        for k, iv in enumerate(self.intervals):
            if isinstance(iv, (str, bytes)) or not hasattr(iv, "__len__") or len(iv) != 3:
                raise ValueError(f"offset interval {k} must be (t_start, t_end, value), got {iv!r}")
            a, b, v = (check_finite(f"offset interval {k}", float(z)) for z in iv)
            if not b > a:
                raise ValueError(f"offset interval {k}: t_end must be > t_start, got [{a}, {b}]")
            ivs.append((a, b, v))
        ivs.sort()
        for (a0, b0, _), (a1, _, _) in zip(ivs, ivs[1:]):
            if a1 < b0:
                raise ValueError(f"offset intervals overlap: [{a0}, {b0}] and one starting at {a1}")
        object.__setattr__(self, "intervals", tuple(ivs))
        object.__setattr__(self, "base", check_finite("offset base", self.base))

    @classmethod
    def constant(cls, value: float = 0.0) -> "OffsetSchedule":
        """The same offset at all times.

        Args:
            value: phi_0 in the model's joint unit.
        """
        return cls((), value)

    def value(self, t: float) -> float:
        """The offset phi_0 at one time.

        Args:
            t: time [s]; an interval holds on ``[t_start, t_end)``.
        """
        for a, b, v in self.intervals:
            if a <= t < b:
                return v
        return self.base

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.base, dtype=float)
        for a, b, v in self.intervals:          # sorted, non-overlapping: as value()
            out[(a <= t) & (t < b)] = v
        return out

    def breakpoints(self) -> list[float]:
        return sorted({z for a, b, _ in self.intervals for z in (a, b)})

    def segments(self, t0: float, tf: float) -> list[tuple[float, float, float]]:
        """Split ``[t0, tf]`` at the switching times: ``[(ta, tb, phi_0), ...]``.

        Args:
            t0, tf: the span to split [s].
        """
        cuts = [t0] + [z for z in self.breakpoints() if t0 < z < tf] + [tf]
        return [(a, b, self.value(0.5 * (a + b))) for a, b in zip(cuts, cuts[1:])]

    def mirrored(self) -> "OffsetSchedule":
        return OffsetSchedule(tuple((a, b, -v) for a, b, v in self.intervals), -self.base)

    def to_dict(self) -> dict:
        return {"intervals": [list(iv) for iv in self.intervals], "base": self.base}

    @classmethod
    def from_dict(cls, d: dict) -> "OffsetSchedule":
        """The inverse of :meth:`to_dict`.

        Args:
            d: ``{"intervals": [[t_start, t_end, value], ...], "base": value}``.
        """
        return cls(tuple(tuple(iv) for iv in d.get("intervals", ())), d.get("base", 0.0))


#: the largest gait frequency taken [rad/s] (a period of 6 microseconds; beyond it
#: the reference's acceleration alpha omega^2 overflows long before a model could run)
MAX_FREQUENCY = 1e6


@dataclass(frozen=True)
class Gait:
    """A sinusoidal gait, eq. (5) or (6).

    Attributes:
        pattern: ``"lateral"`` (eq. 5) or ``"eel"`` (eq. 6).
        amplitude: alpha [rad] (complex model) or [m] (control-oriented model); a
            negative amplitude is the same gait shifted by half a period.
        frequency: omega [rad/s], > 0.
        phase_shift: beta [rad], the phase lag between consecutive joints.
        offset: the joint offset phi_0, a number or an :class:`OffsetSchedule`.
    """

    pattern: str = "lateral"
    amplitude: float = math.radians(30.0)
    frequency: float = math.radians(120.0)
    phase_shift: float = math.radians(40.0)
    offset: OffsetSchedule = field(default_factory=OffsetSchedule)

    def __post_init__(self):
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        check_finite("amplitude (alpha)", self.amplitude)
        if check_positive("frequency (omega)", self.frequency, "rad/s") > MAX_FREQUENCY:
            raise ValueError(f"frequency (omega) must be <= {MAX_FREQUENCY:g} rad/s, got "
                             f"{self.frequency!r}")
        check_finite("phase_shift (beta)", self.phase_shift)
        if not isinstance(self.offset, OffsetSchedule):
            object.__setattr__(self, "offset",
                               OffsetSchedule.constant(check_finite("offset", self.offset)))

    @property
    def period(self) -> float:
        return 2 * math.pi / self.frequency

    def mirrored(self) -> "Gait":
        """The mirror image about the x axis: every joint reference negated."""
        return Gait(self.pattern, -self.amplitude, self.frequency, self.phase_shift,
                    self.offset.mirrored())

    def reference(self, t, n_links: int, offset: float | None = None):
        """``(phi*, phi_dot*, phi_ddot*)`` at times ``t`` (shape (K, N-1)).

        Args:
            t: sample times [s], a number or shape (K,).
            n_links: number of links N.
            offset: a constant phi_0 in place of the gait's offset schedule.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        w = amplitude_profile(self.pattern, n_links)
        arg = self.frequency * t + np.arange(n_links - 1) * self.phase_shift
        a = self.amplitude * w
        phi0 = self.offset(t[:, 0])[:, None] if offset is None else offset
        return (a * np.sin(arg) + phi0,
                a * self.frequency * np.cos(arg),
                -a * self.frequency**2 * np.sin(arg))

    def to_dict(self) -> dict:
        return {"pattern": self.pattern, "amplitude": self.amplitude,
                "frequency": self.frequency, "phase_shift": self.phase_shift,
                "offset": self.offset.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Gait":
        """The inverse of :meth:`to_dict` (e.g. a trajectory's ``settings["gait"]``).

        Args:
            d: the dictionary :meth:`to_dict` writes (``offset`` optional).
        """
        return cls(d["pattern"], d["amplitude"], d["frequency"], d["phase_shift"],
                   OffsetSchedule.from_dict(d.get("offset", {})))


@dataclass(frozen=True)
class JointPD:
    """Joint PD controller, eq. (41).

    Attributes:
        kp: proportional gain k_p [1/s^2 for ``acceleration``; N m/rad or N/m for
            ``torque``].
        kd: derivative gain k_d [1/s for ``acceleration``; N m s/rad or N s/m].
        kind: ``"acceleration"`` (eq. 41 on the feedback-linearised dynamics) or
            ``"torque"`` (plain PD torque).
    """

    kp: float = 200.0
    kd: float = 50.0
    kind: str = "acceleration"

    def __post_init__(self):
        check_nonnegative("kp", self.kp)
        check_nonnegative("kd", self.kd)
        if self.kind not in ("acceleration", "torque"):
            raise ValueError(f"controller kind must be 'acceleration' or 'torque', "
                             f"got {self.kind!r}")


#: layout of the gait parameter vector passed to integrators:
#: [alpha, omega, beta, phi_0, k_p, k_d, w_1 .. w_{N-1}]
N_GAIT_PARAMS = 6


def gait_parameter_vector(gait: Gait, controller: JointPD, n_links: int,
                          offset: float) -> np.ndarray:
    """The gait parameter vector ``[alpha, omega, beta, phi_0, k_p, k_d, w_1 .. w_{N-1}]``
    that integrators take as a parameter.

    Args:
        gait: the gait (amplitude, frequency, phase shift, pattern).
        controller: the joint PD (gains).
        n_links: number of links N.
        offset: phi_0 on the segment being integrated (joint unit).
    """
    return np.concatenate([[gait.amplitude, gait.frequency, gait.phase_shift, offset,
                            controller.kp, controller.kd],
                           amplitude_profile(gait.pattern, n_links)])


def symbolic_reference(t, g, n_links: int):
    """CasADi ``(phi*, phi_dot*, phi_ddot*)`` from the gait parameter vector ``g``.

    Args:
        t: time [s] (CasADi scalar).
        g: the gait parameter vector (layout of :func:`gait_parameter_vector`).
        n_links: number of links N.
    """
    alpha, omega, beta, phi0 = g[0], g[1], g[2], g[3]
    w = g[N_GAIT_PARAMS:N_GAIT_PARAMS + n_links - 1]
    arg = omega * t + beta * ca.DM(np.arange(n_links - 1))
    a = alpha * w
    return (a * ca.sin(arg) + phi0, a * omega * ca.cos(arg),
            -a * omega**2 * ca.sin(arg))
