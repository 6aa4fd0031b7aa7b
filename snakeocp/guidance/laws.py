"""Guidance laws and the heading controller, as CasADi expressions.

Line-of-sight guidance (LOS) for the segment ``[x_k, y_k, gamma_k]`` of a path
with look-ahead distance ``Delta`` and, for integral LOS (ILOS, Borhaug, Pavlov,
Pettersen 2008; Kelasidi et al., T-RO 2017), integral gain ``sigma``::

    e          = -(p_x - x_k) sin gamma_k + (p_y - y_k) cos gamma_k      (P1)
    theta_ref  = gamma_k - atan((e + sigma y_int) / Delta)               (G1)
    d/dt y_int = Delta e / ((e + sigma y_int)^2 + Delta^2)               (G2)

(``sigma = 0`` and no ``y_int`` is LOS). (G2) is the anti-windup form: the
integration slows down as the integral term grows. The heading controller
(docs/path-following.md, (H1)-(H6)) sets the joint offset from the wrapped
heading error and the heading rate::

    e_theta = atan2(sin(theta - theta_ref), cos(theta - theta_ref))      (H4)
    phi_0   = phi_max tanh(-(k_theta e_theta + k_omega theta_dot) / phi_max)  (H5)

``phi_0`` is a revolute-equivalent angle [rad]; a model whose joints are not
angles gets the equivalent offset through its joint layout's amplitude map
(:meth:`~snakeocp.models.layout.JointLayout.equivalent_amplitude`, the paper's
0.043 m per 13.9 deg). The heading is the model's named output ``heading`` (the
mean link angle of the complex model), unfiltered, and ``theta_dot`` is its
rate along the kinematics, so the law has no state besides ``y_int``. It uses
no measured forward velocity: the gains are designed for a constant speed, so
the law is well defined at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..models.layout import PRISMATIC, REVOLUTE
from ..params import ControlOrientedParams

__all__ = ["HeadingController", "LineOfSight", "DEFAULT_OFFSET_LIMIT", "turning_coefficients",
           "heading_rate_expression", "wrap_angle"]

#: default saturation of phi_0 [rad]: 20 deg keeps alpha w_1 + phi_0 under the
#: 60 deg joint bound for the eel-like 40 deg gait (w_1 = 9/11) and lateral 30 deg
DEFAULT_OFFSET_LIMIT = math.radians(20.0)


def wrap_angle(a):
    """``a`` wrapped into (-pi, pi] (CasADi or numbers), smooth away from +-pi.

    Args:
        a: an angle [rad].
    """
    if isinstance(a, (ca.SX, ca.MX, ca.DM)):
        return ca.atan2(ca.sin(a), ca.cos(a))
    return np.arctan2(np.sin(a), np.cos(a))


def heading_rate_expression(model, x, p):
    """``d heading / dt`` along the model's kinematics (CasADi), e.g. the mean link
    angular velocity of the complex model, ``v_theta`` of the control-oriented one.

    Args:
        model: the model.
        x: the state (CasADi SX column).
        p: the coefficients.
    """
    heading = model.output("heading", x, p=p)
    qdot = model.kinematics(x, p)
    return ca.jtimes(heading, x, ca.vertcat(qdot, ca.DM.zeros(model.n_q)))


@dataclass(frozen=True)
class HeadingController:
    """The heading controller (H5): ``phi_0`` from the heading error and rate.

    Attributes:
        k_theta: heading gain [rad of phi_0 per rad of error], >= 0.
        k_omega: heading-rate gain [rad s / rad], >= 0.
        offset_limit: saturation ``phi_max`` of the offset [rad] (smooth, tanh), > 0.
    """

    k_theta: float
    k_omega: float = 0.0
    offset_limit: float = DEFAULT_OFFSET_LIMIT

    def __post_init__(self):
        for name in ("k_theta", "k_omega"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")
        if not (math.isfinite(self.offset_limit) and 0 < self.offset_limit < math.pi / 2):
            raise ValueError(f"offset_limit must be in (0, pi/2) rad, got {self.offset_limit!r}")

    @classmethod
    def design(cls, speed: float, *, natural_frequency: float = 0.5, damping: float = 0.9,
               coefficients: ControlOrientedParams | None = None,
               offset_limit: float = DEFAULT_OFFSET_LIMIT) -> "HeadingController":
        """Gains that give the averaged turning dynamics (40f) at forward speed
        ``speed`` the heading-error dynamics ``s^2 + 2 zeta w_n s + w_n^2``
        (docs/path-following.md, (H1)-(H3))::

            a = lambda_1 / (1 + lambda_3),   b = lambda_2 kappa / (1 + lambda_3)
            k_theta = w_n^2 / (b U),          k_omega = (2 zeta w_n - a) / (b U)

        with ``kappa`` [m/rad] the prismatic joint's offset per revolute-equivalent
        radian. When ``2 zeta w_n < a`` the fluid alone damps more than asked and
        ``k_omega = 0``.

        Args:
            speed: the forward speed U the gains are designed for [m/s], > 0.
            natural_frequency: w_n [rad/s], > 0 (well below the gait frequency,
                for the averaging behind (40f) to hold).
            damping: zeta, > 0.
            coefficients: the control-oriented model's coefficients (default the
                paper's).
            offset_limit: the saturation phi_max [rad].
        """
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0 m/s, got {speed!r}")
        if not (natural_frequency > 0 and damping > 0):
            raise ValueError("natural_frequency and damping must be > 0, got "
                             f"{natural_frequency!r}, {damping!r}")
        a, b = turning_coefficients(coefficients)
        bU = b * speed
        try:
            gains = (natural_frequency**2 / bU,
                     max(0.0, (2 * damping * natural_frequency - a) / bU))
        except OverflowError:
            gains = (math.inf, math.inf)
        if not all(math.isfinite(k) for k in gains):
            raise ValueError(f"the heading gains for speed {speed!r} m/s, natural_frequency "
                             f"{natural_frequency!r} rad/s and damping {damping!r} are not "
                             "finite numbers; give smaller values")
        return cls(*gains, offset_limit)

    def offset(self, heading_error, heading_rate):
        """(H5): the saturated offset [rad, revolute-equivalent].

        Args:
            heading_error: the wrapped heading error [rad].
            heading_rate: the heading rate [rad/s].
        """
        raw = -(self.k_theta * heading_error + self.k_omega * heading_rate)
        lim = self.offset_limit
        return lim * (ca.tanh(raw / lim) if isinstance(raw, (ca.SX, ca.MX, ca.DM))
                      else np.tanh(raw / lim))


def turning_coefficients(coefficients: ControlOrientedParams | None = None,
                         offset_map: float | None = None):
    """``(a, b)`` of the averaged turning dynamics (H1), ``theta'' = -a theta' +
    b v_t phi_0`` with ``phi_0`` in revolute-equivalent rad: ``a = lambda_1 / (1 +
    lambda_3)`` [1/s], ``b = lambda_2 kappa / (1 + lambda_3)`` [1/(m s) per m/s].

    Args:
        coefficients: the control-oriented coefficients (default the paper's).
        offset_map: ``kappa`` [m/rad], the control-oriented offset per radian of
            phi_0 (a gait schedule's amplitude map); None: the paper's 0.043 m per
            13.9 deg.
    """
    c = coefficients or ControlOrientedParams.paper()
    kappa = (REVOLUTE.equivalent_amplitude(1.0, PRISMATIC) if offset_map is None
             else float(offset_map))                              # m per rad
    return c.lambda_1 / (1 + c.lambda_3), c.lambda_2 * kappa / (1 + c.lambda_3)


@dataclass(frozen=True)
class LineOfSight:
    """LOS (``integral_gain = 0``) or ILOS guidance (G1)-(G2) with the heading
    controller (H5); an outer law for :mod:`snakeocp.closedloop.outer`.

    Attributes:
        lookahead: look-ahead distance Delta [m], > 0.
        heading: the heading controller.
        integral_gain: sigma [m/s] (0 for LOS; ILOS when > 0).
        integral: keep the ILOS state ``y_int`` even with ``integral_gain = 0``
            (True when ``integral_gain > 0``).
        design_speed: the forward speed through the water the gains were designed
            for [m/s] (None if not known); :func:`snakeocp.guidance.follow_path`
            checks a current against it.
        offset_map: the model's joint offset per revolute-equivalent radian of
            ``phi_0`` (e.g. a gait schedule's amplitude map [m/rad]); None: the
            joint layout's own equivalence (the paper's 0.043 m per 13.9 deg).
        turn_drag: a gait schedule's turn drag kappa (>= 0; 0: none): the robot's
            tangential drag becomes ``c_t (1 + kappa (phi_0/alpha)^2)`` and ``c_n``
            grows by the same amount, with ``phi_0`` the law's offset
            (docs/calibration.md; a model with ``c_t`` and ``c_n`` coefficients).
        amplitude: alpha of that ratio, the gait's amplitude in the model's joint
            unit (needed when ``turn_drag > 0``).
        notch_frequency: the frequency omega_c [rad/s] of a notch filter on the
            heading (>= 0; 0: none; the gait frequency removes the mean link angle's
            oscillation): the band-pass states ``z'' + (omega_c/Q) z' + omega_c^2 z =
            (omega_c/Q) theta_dot`` (F2), started at rest (zero, as every law
            state in :func:`~snakeocp.guidance.follow_path`), and (H4)/(H5) use
            ``theta - z`` and ``theta_dot - z'``.
        notch_quality: the notch's quality factor Q, > 0.
    """

    lookahead: float
    heading: HeadingController
    integral_gain: float = 0.0
    integral: bool | None = None
    design_speed: float | None = None
    offset_map: float | None = None
    turn_drag: float = 0.0
    amplitude: float | None = None
    notch_frequency: float = 0.0
    notch_quality: float = 1.0

    def __post_init__(self):
        d = self.lookahead
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d > 0):
            raise ValueError(f"lookahead (Delta) must be > 0 m, got {d!r}")
        s = self.integral_gain
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"integral_gain (sigma) must be >= 0 m/s, got {s!r}")
        if self.integral is None:
            object.__setattr__(self, "integral", s > 0)
        if s > 0 and not self.integral:
            raise ValueError("integral_gain > 0 needs the integral state (integral=True)")
        k = self.offset_map
        if k is not None:
            if not (math.isfinite(k) and k > 0):
                raise ValueError(f"offset_map must be > 0, got {k!r}")
            object.__setattr__(self, "offset_map", float(k))
        kappa, amp = self.turn_drag, self.amplitude
        if not (math.isfinite(kappa) and kappa >= 0):
            raise ValueError(f"turn_drag (kappa) must be >= 0, got {kappa!r}")
        if kappa > 0 and not (amp is not None and math.isfinite(amp) and amp != 0):
            raise ValueError(f"a turn drag needs the gait's amplitude (nonzero), got {amp!r}")
        wc, q = self.notch_frequency, self.notch_quality
        if not (math.isfinite(wc) and wc >= 0 and math.isfinite(q) and q > 0):
            raise ValueError(f"notch_frequency must be >= 0 rad/s and notch_quality > 0, "
                             f"got {wc!r}, {q!r}")

    @property
    def name(self) -> str:
        return "ilos" if self.integral else "los"

    @property
    def state_names(self) -> tuple[str, ...]:
        return (("y_int",) if self.integral else ()) + \
            (("heading_notch", "heading_notch_rate") if self.notch_frequency > 0 else ())

    @property
    def param_names(self) -> tuple[str, ...]:
        names = ("x_k", "y_k", "gamma_k", "lookahead", "integral_gain", "k_theta",
                 "k_omega", "offset_limit")
        return (names + (("turn_drag", "amplitude") if self.turn_drag > 0 else ())
                + (("notch_frequency", "notch_quality") if self.notch_frequency > 0 else ()))

    @property
    def structure(self):
        out = ("line_of_sight", self.integral)
        if self.offset_map is not None:
            out += ("offset_map", repr(self.offset_map))
        return (out + (("turn_drag",) if self.turn_drag > 0 else ())
                + (("notch",) if self.notch_frequency > 0 else ()))

    def parameter_vector(self, segment) -> np.ndarray:
        """``w``: the segment ``[x_k, y_k, gamma_k]`` and the gains.

        Args:
            segment: ``[x_k, y_k, gamma_k]`` ([m, m, rad]),
                :meth:`snakeocp.guidance.Path.segment_parameters`.
        """
        h = self.heading
        extra = [self.turn_drag, self.amplitude] if self.turn_drag > 0 else []
        extra += [self.notch_frequency, self.notch_quality] if self.notch_frequency > 0 else []
        return np.concatenate([np.asarray(segment, dtype=float).ravel(),
                               [self.lookahead, self.integral_gain, h.k_theta, h.k_omega,
                                h.offset_limit], extra])

    def expressions(self, model, t, x, xi, w, p) -> dict:
        """(P1), (G1), (G2), (H4), (H5), (F2) at ``(t, x, xi)``; see
        :mod:`snakeocp.closedloop.outer` for the interface.

        Args:
            model: the model (its outputs ``cm_position``, ``heading``).
            t: time (unused: the law is autonomous).
            x: the robot's state.
            xi: ``[y_int]`` for ILOS, then ``z, z'`` with a notch.
            w: the parameter vector of :meth:`parameter_vector`.
            p: the coefficients.
        """
        xk, yk, gamma, delta, sigma, k_th, k_om, lim = ca.vertsplit(w[:8])
        pos = model.output("cm_position", x, p=p)
        e = -(pos[0] - xk) * ca.sin(gamma) + (pos[1] - yk) * ca.cos(gamma)        # (P1)
        shifted = e + sigma * xi[0] if self.integral else e
        theta_ref = gamma - ca.atan(shifted / delta)                               # (G1)
        xidot = [delta * e / (shifted**2 + delta**2)] if self.integral else []     # (G2)
        theta = model.output("heading", x, p=p)
        rate = heading_rate_expression(model, x, p)
        if self.notch_frequency > 0:
            j = int(self.integral)
            z, zdot, wc, q = xi[j], xi[j + 1], w[-2], w[-1]
            xidot += [zdot, wc / q * (rate - zdot) - wc**2 * z]                    # (F2)
            theta, rate = theta - z, rate - zdot
        e_theta = wrap_angle(theta - theta_ref)                                    # (H4)
        raw = -(k_th * e_theta + k_om * rate)
        phi0 = lim * ca.tanh(raw / lim)                                            # (H5)
        offset = (REVOLUTE.equivalent_amplitude(phi0, model.joint) if self.offset_map is None
                  else self.offset_map * phi0)
        out = {"joint_offset": offset,
               "state_derivative": ca.vertcat(*xidot) if xidot else ca.SX(0, 1),
               "signals": {"cross_track_error": e, "heading_reference": theta_ref,
                           "heading_error": e_theta,
                           "joint_offset_equivalent_rad": phi0}}
        if self.turn_drag > 0:
            from ..calibration.scheduled_run import turn_drag_coefficients

            out["coefficients"] = turn_drag_coefficients(model, p, w[8], offset, w[9])
        return out

