"""Economic MPC over the gait parameters: the prediction and its NLP.

The second variant of issue 16: the decision variables are the gait's
``theta = [alpha, omega, beta, phi_0]`` (revolute-equivalent amplitude and offset
[rad], frequency [rad/s], phase shift [rad]), held over the horizon, instead of
the commanded joint accelerations. The plant follows the gait under the joint PD
(41).

**Prediction.** The control-oriented model under the same PD. Under (41) the
joints follow ``e'' + k_d e' + k_p e = 0`` (``e = phi* - phi``) whatever the fluid
does, so the joint motion over the horizon is known in closed form from the
measured joint state and ``theta`` (the error propagated by the matrix
exponential of the error dynamics), and RK4 integrates only the six body states
(:func:`snakeocp.closedloop.body_vector_field`): the PD's fast poles (-45.6 1/s)
are solved exactly, not integrated, so RK4 at 0.1 s is stable
(``tests/test_mpc_gait.py`` checks the prediction against IDAS on the full loop).

**Modifiers (plant feedback).** The control-oriented predictor rates gaits
differently from the plant (3.5 times the plant's speed at the best gait, and
``alpha`` counts twice as much), so its optimum is not the plant's. The NLP
optimises the prediction *modified* at the current gait ``theta_k`` (modifier
adaptation)::

    v(theta) = v_m + g_v . d + r_v (vhat(theta) - vhat_k - grad vhat_k . d)
    P(theta) = P_m + g_P . d + r_P (Phat(theta) - Phat_k - grad Phat_k . d)

with ``d = theta - theta_k``, ``vhat`` the predicted mean forward velocity over
the horizon, ``Phat`` the predicted mean squared joint speed, ``(v_m, P_m)`` the
plant's measured period means (its watts), ``(g_v, g_P)`` the plant's gradients
at ``theta_k`` (fitted on its measured history, :mod:`snakeocp.mpc.gait_gradients`,
or the oracle's plant-model differences; ``plant_gradients``) and
``r = measured / predicted`` at ``theta_k``: value and gradient are the plant's,
the curvature is the predictor's (scaled). At a fixed point the
plant's power is the budget and the plant's gradients satisfy its KKT conditions.
A proximal term ``rho |d / sigma|^2`` and a trust region ``|d_i| <= delta
sigma_i`` keep each step small (the predictor's curvature in ``alpha`` is convex).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from ..closedloop import body_vector_field, full_state, joint_and_body_indices, rk4_body_step
from ..gaits import JointPD, amplitude_profile
from ..models.base import Model
from .problem import SPEED_POWER_BUDGET, MpcLimits

__all__ = ["GaitMpcSettings", "gait_parameter_layout", "set_prediction_start",
           "gait_prediction", "gait_nlp",
           "GAIT_PARAMETERS"]

#: the decision variables, in order
GAIT_PARAMETERS = ("amplitude", "frequency", "phase_shift", "offset")


def _check_positive(name: str, value, unit: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}".rstrip())


@dataclass(frozen=True)
class GaitMpcSettings:
    """Settings of the economic MPC over the gait parameters (docs/mpc.md).

    Attributes:
        interval: how often the gait is re-planned [s] (the plant's period means
            are measured over the last gait period before each update; with
            ``plant_gradients = "measured"`` an update without a settled
            measurement holds the gait, so the gait changes at most every 1.9
            gait periods, rounded up to whole intervals).
        horizon: the prediction horizon [s].
        step: the RK4 step of the body states [s].
        power_budget: the mean power budget [W of the plant].
        power_backoff: the NLP holds ``(1 - power_backoff) power_budget``: a
            constraint back-off, so that the plant's mean over any window stays
            within the budget despite the small transient of each update (at the
            fixed point the measured period mean equals the NLP's bound; without a
            back-off the last 60 s of a 180 s run averaged 0.194998 W against 0.195).
        scale: ``sigma``: the scale of each of ``theta``'s four entries (rad,
            rad/s, rad, rad) in the proximal term and the trust region.
        trust_region: ``delta``: each update moves ``theta_i`` by at most
            ``delta sigma_i``.
        proximal: ``rho`` [m/s]: the weight of ``|d / sigma|^2`` against the
            predicted speed.
        modifiers: ``"first-order"`` (the plant's values and gradients),
            ``"zeroth-order"`` (the plant's values, the predictor's gradients) or
            ``"none"`` (the predictor alone, the power in plant watts through the
            power map fitted at the start).
        plant_gradients: where the first-order modifiers' gradients come from:
            ``"measured"`` (default: a least-squares fit of the plant's own settled
            measurements, :mod:`snakeocp.mpc.gait_gradients`; an update waits for a
            settled measurement, the gait in force held a gait period first) or
            ``"oracle"`` (central differences of plant-model runs from the plant's
            present state at every update: a perfect copy of the plant inside the
            controller, which a robot does not have; kept for comparison).
        history: ``K``, the settled measurements the fit keeps (``"measured"``).
        probe: the start's probing steps in units of ``sigma`` (``"measured"``).
        excitation: the bounded excitation in units of ``sigma`` (``"measured"``).
        excitation_power: the most the excitation may change the fitted power, as a
            fraction of ``power_budget`` (``"measured"``).
        regularisation: ``mu``, the fit's ridge towards the predictor's scaled
            gradients, per point in scaled units (``"measured"``).
        gradient_interval: the oracle's gradients are fitted again after this many
            seconds [s] (0: at every update; ``math.inf``: once, at the start).
        fd_step: the oracle's central-difference steps, per entry of ``theta``
            (rad, rad/s, rad, rad).
        fd_periods: gait periods of each plant run of the oracle's gradient (means
            over the last two).
        frequency_bounds: ``(omega_min, omega_max)`` [rad/s].
        phase_shift_bounds: ``(beta_min, beta_max)`` [rad].
        limits: joint limits (``joint_angle`` bounds ``alpha max_i w_i + |phi_0|``,
            the amplitude limit of ``optimise-gait --max-amplitude-deg``;
            ``joint_velocity`` bounds ``alpha omega max_i w_i``).
        controller: the joint PD of plant and prediction.
        tol: IPOPT's tolerance.
    """

    interval: float = 3.0
    horizon: float = 3.0
    step: float = 0.1
    power_budget: float = SPEED_POWER_BUDGET
    power_backoff: float = 1e-3
    scale: tuple = (math.radians(5.0), math.radians(10.0), math.radians(5.0),
                    math.radians(5.0))
    trust_region: float = 0.2
    proximal: float = 0.05
    modifiers: str = "first-order"
    plant_gradients: str = "measured"
    history: int = 8
    probe: float = 0.2
    excitation: float = 0.05
    excitation_power: float = 2e-3
    regularisation: float = 1e-6
    gradient_interval: float = 0.0
    fd_step: tuple = (math.radians(0.5), math.radians(1.0), math.radians(0.5),
                      math.radians(0.5))
    fd_periods: int = 5
    frequency_bounds: tuple = (math.radians(30.0), math.radians(240.0))
    phase_shift_bounds: tuple = (0.0, math.radians(90.0))
    limits: MpcLimits = MpcLimits()
    controller: JointPD = JointPD()
    tol: float = 1e-8

    def __post_init__(self):
        for name in ("interval", "horizon", "step", "power_budget", "trust_region",
                     "proximal", "tol"):
            _check_positive(name, getattr(self, name))
        if not (self.gradient_interval >= 0):
            raise ValueError(f"gradient_interval must be >= 0 s, got {self.gradient_interval!r}")
        if not self.tol < 1:
            raise ValueError(f"tol must be in (0, 1), got {self.tol!r}")
        if not 0 <= self.power_backoff < 0.5:
            raise ValueError(f"power_backoff must be in [0, 0.5), got {self.power_backoff!r}")
        if self.modifiers not in ("first-order", "zeroth-order", "none"):
            raise ValueError("modifiers must be 'first-order', 'zeroth-order' or 'none', "
                             f"got {self.modifiers!r}")
        if self.plant_gradients not in ("measured", "oracle"):
            raise ValueError("plant_gradients must be 'measured' or 'oracle', "
                             f"got {self.plant_gradients!r}")
        if isinstance(self.history, bool) or int(self.history) != self.history \
                or self.history < 5:
            raise ValueError(f"history must be an integer >= 5, got {self.history!r}")
        for name in ("probe", "excitation", "excitation_power", "regularisation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) \
                    or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        for name in ("scale", "fd_step"):
            v = tuple(float(a) for a in getattr(self, name))
            if len(v) != 4 or not all(math.isfinite(a) and a > 0 for a in v):
                raise ValueError(f"{name} must be four numbers > 0, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("frequency_bounds", "phase_shift_bounds"):
            lo, hi = (float(a) for a in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"{name} must be (low, high) with low < high, "
                                 f"got {(lo, hi)!r}")
            object.__setattr__(self, name, (lo, hi))
        if self.frequency_bounds[0] <= 0:
            raise ValueError(f"frequency_bounds must be > 0 rad/s, got "
                             f"{self.frequency_bounds!r}")
        if isinstance(self.fd_periods, bool) or int(self.fd_periods) != self.fd_periods \
                or self.fd_periods < 3:
            raise ValueError(f"fd_periods must be an integer >= 3, got {self.fd_periods!r}")
        if self.horizon / self.step > 2000:
            raise ValueError(f"horizon / step is {self.horizon / self.step:.3g} RK4 steps, "
                             "more than 2000")

    @property
    def objective(self) -> str:
        """``"speed"``: the one objective of this variant."""
        return "speed"

    @property
    def n_steps(self) -> int:
        """RK4 steps over the horizon."""
        return max(1, int(round(self.horizon / self.step)))

    def to_dict(self) -> dict:
        return {"decision": "gait", "objective": "speed", "interval": self.interval,
                "horizon": self.horizon, "step": self.step,
                "power_budget": self.power_budget, "power_backoff": self.power_backoff,
                "scale": list(self.scale),
                "trust_region": self.trust_region, "proximal": self.proximal,
                "modifiers": self.modifiers, "plant_gradients": self.plant_gradients,
                "history": self.history, "probe": self.probe,
                "excitation": self.excitation, "excitation_power": self.excitation_power,
                "regularisation": self.regularisation,
                # None: once, at the start (JSON has no infinity)
                "gradient_interval": (self.gradient_interval
                                      if math.isfinite(self.gradient_interval) else None),
                "fd_step": list(self.fd_step),
                "fd_periods": self.fd_periods,
                "frequency_bounds": list(self.frequency_bounds),
                "phase_shift_bounds": list(self.phase_shift_bounds),
                "limits": self.limits.to_dict(),
                "controller": {"kp": self.controller.kp, "kd": self.controller.kd},
                "nlp_solver": "ipopt", "tol": self.tol}


def gait_parameter_layout(model: Model) -> dict[str, slice]:
    """Where each part sits in the prediction's parameter vector.

    ``s0`` (the six body states), ``phi``, ``phid`` (the measured joint state,
    the model's joint unit), ``phase`` (of the reference at the start [rad]), ``p``
    (the model's coefficients), and for the NLP's modifiers ``theta_k``, ``v_m``,
    ``g_v``, ``vhat_k``, ``dvhat_k``, ``r_v``, ``P_m``, ``g_P``, ``Phat_k``,
    ``dPhat_k``, ``r_P``, ``budget``.

    Args:
        model: the prediction model.
    """
    _, R = joint_and_body_indices(model)
    nu = model.n_u
    sizes = [("s0", 2 * len(R)), ("phi", nu), ("phid", nu), ("phase", 1), ("p", model.n_p),
             ("theta_k", 4), ("v_m", 1), ("g_v", 4), ("vhat_k", 1), ("dvhat_k", 4),
             ("r_v", 1), ("P_m", 1), ("g_P", 4), ("Phat_k", 1), ("dPhat_k", 4), ("r_P", 1),
             ("budget", 1)]
    out, i = {}, 0
    for name, n in sizes:
        out[name] = slice(i, i + n)
        i += n
    out["size"] = slice(0, i)
    out["prediction"] = slice(0, out["p"].stop)
    return out


def set_prediction_start(P: np.ndarray, model: Model, x, phase: float) -> np.ndarray:
    """Write where the prediction starts into its parameter vector ``P`` (layout
    :func:`gait_parameter_layout`): ``s0`` (the body coordinates and velocities),
    ``phi``, ``phid`` (the joint state) of the model state ``x``, and ``phase``.
    Returns ``P``.

    Args:
        P: the parameter vector, written in place.
        model: the prediction model.
        x: its state (n_x).
        phase: the reference's phase at the start [rad].
    """
    lay = gait_parameter_layout(model)
    J, R = joint_and_body_indices(model)
    nq = model.n_q
    P[lay["s0"]] = x[R + [nq + i for i in R]]
    P[lay["phi"]], P[lay["phid"]] = x[J], x[[nq + i for i in J]]
    P[lay["phase"]] = phase
    return P


def _error_propagators(controller: JointPD, times) -> np.ndarray:
    """``Phi(t)`` (len(times), 2, 2) of the PD's error dynamics ``e'' = -k_d e' - k_p e``."""
    A = np.array([[0.0, 1.0], [-controller.kp, -controller.kd]])
    return np.stack([scipy.linalg.expm(A * t) for t in times])


def _joint_motion(model, settings, theta, Pv, lay, tau, Phi):
    """``j = [phi; phi'; phi'']`` at ``tau`` from the start joint state (closed form)."""
    n, k = model.n_links, model.joint.per_radian
    alpha, omega, beta, phi0 = (theta[i] for i in range(4))
    w = ca.DM(amplitude_profile("lateral", n))
    arg = Pv[lay["phase"]] + beta * ca.DM(np.arange(n - 1))

    def ref(t):
        a = k * alpha * w
        s, c = ca.sin(arg + omega * t), ca.cos(arg + omega * t)
        return a * s + k * phi0, a * omega * c, -a * omega**2 * s

    r0, rd0 = ref(0.0)[:2]
    e0, ed0 = r0 - Pv[lay["phi"]], rd0 - Pv[lay["phid"]]
    e = Phi[0, 0] * e0 + Phi[0, 1] * ed0
    ed = Phi[1, 0] * e0 + Phi[1, 1] * ed0
    edd = -settings.controller.kd * ed - settings.controller.kp * e
    r, rd, rdd = ref(tau)
    return ca.vertcat(r - e, rd - ed, rdd - edd)


def gait_prediction(model: Model, settings: GaitMpcSettings,
                    turn_drag: float = 0.0) -> ca.Function:
    """``(theta, P) -> (vhat, Phat)``: the predicted mean forward velocity [m/s] and
    mean squared joint speed [model's joint unit^2 / s^2] over the horizon under
    the gait ``theta`` (lateral undulation) and the joint PD, from the state in
    ``P`` (layout :func:`gait_parameter_layout`, its ``prediction`` part read).

    Args:
        model: the prediction model (the control-oriented model).
        settings: horizon, RK4 step, PD gains.
        turn_drag: a gait schedule's turn drag kappa (>= 0) of the coefficients in
            ``P``: the prediction runs ``c_t (1 + kappa (phi_0/alpha)^2)`` (c_n raised
            by the same) at the planned ``theta``, as ``simulate --params`` runs that
            gait (:func:`~snakeocp.calibration.turn_drag_coefficients`); 0:
            none (the graph without it).
    """
    turn_drag = float(turn_drag)
    if not (math.isfinite(turn_drag) and turn_drag >= 0):
        raise ValueError(f"turn_drag (kappa) must be >= 0, got {turn_drag!r}")
    key = ("gait_mpc_prediction", settings.n_steps, settings.horizon, settings.controller)
    return model.cached(key + ((turn_drag,) if turn_drag else ()),
                        lambda: _build_prediction(model, settings, turn_drag))


def _build_prediction(model: Model, settings: GaitMpcSettings,
                      turn_drag: float) -> ca.Function:
    lay = gait_parameter_layout(model)
    theta = ca.SX.sym("theta", 4)
    Pv = ca.SX.sym("P", lay["size"].stop)
    n, h = settings.n_steps, settings.horizon / settings.n_steps
    taus = np.arange(2 * n + 1) * h / 2
    Phi = _error_propagators(settings.controller, taus)
    js = [_joint_motion(model, settings, theta, Pv, lay, t, Phi[i]) for i, t in enumerate(taus)]
    f = body_vector_field(model)
    p, nu = Pv[lay["p"]], model.n_u
    if turn_drag:           # the offset's c_t, held over the horizon as theta is
        from ..calibration.scheduled_run import turn_drag_coefficients

        p = turn_drag_coefficients(model, p, turn_drag, theta[3], theta[0])
    s = Pv[lay["s0"]]

    def forward(s, j):
        x = full_state(model, j[:nu], j[nu:2 * nu], s)
        return model.output_dict(x, ca.DM.zeros(nu), p)["forward_velocity"]

    v = [forward(s, js[0])]
    for i in range(n):
        s = rk4_body_step(f, s, js[2 * i], js[2 * i + 1], js[2 * i + 2], p, h)
        v.append(forward(s, js[2 * i + 2]))
    wts = np.full(n + 1, 1.0 / n)
    wts[[0, -1]] /= 2                                    # trapezoid over the nodes
    vhat = sum(float(c) * vi for c, vi in zip(wts, v))
    speed2 = [ca.sumsqr(js[2 * i][nu:2 * nu]) for i in range(n + 1)]
    phat = sum(float(c) * si for c, si in zip(wts, speed2))
    return ca.Function("gait_prediction", [theta, Pv], [vhat, phat], ["theta", "P"],
                       ["vhat", "phat"])


def gait_nlp(model: Model, settings: GaitMpcSettings, turn_drag: float = 0.0) -> dict:
    """The NLP ``{"x": theta, "p": P, "f", "g"}`` of one update (module docstring):
    maximise the modified speed under the modified power budget, with the proximal
    term; ``g = [P(theta) - budget, alpha w_max + phi_0, alpha w_max - phi_0,
    alpha omega w_max]`` (the budget, the amplitude limit, the joint speed limit).

    Args:
        model: the prediction model.
        settings: the controller's settings.
        turn_drag: the coefficients' turn drag kappa (:func:`gait_prediction`).
    """
    lay = gait_parameter_layout(model)
    theta = ca.SX.sym("theta", 4)
    Pv = ca.SX.sym("P", lay["size"].stop)
    vhat, phat = gait_prediction(model, settings, turn_drag)(theta, Pv)
    d = theta - Pv[lay["theta_k"]]

    def modified(m, g, yhat, yhat_k, dyhat_k, r):
        return (Pv[lay[m]] + ca.dot(Pv[lay[g]], d)
                + Pv[lay[r]] * (yhat - Pv[lay[yhat_k]] - ca.dot(Pv[lay[dyhat_k]], d)))

    v = modified("v_m", "g_v", vhat, "vhat_k", "dvhat_k", "r_v")
    power = modified("P_m", "g_P", phat, "Phat_k", "dPhat_k", "r_P")
    sigma = ca.DM(settings.scale)
    cost = -v / 0.1 + settings.proximal / 0.1 * ca.sumsqr(d / sigma)
    w_max = float(np.max(amplitude_profile("lateral", model.n_links)))
    g = ca.vertcat(power - Pv[lay["budget"]], theta[0] * w_max + theta[3],
                   theta[0] * w_max - theta[3], theta[0] * theta[1] * w_max)
    return {"x": theta, "p": Pv, "f": cost, "g": g}
