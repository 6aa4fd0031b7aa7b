"""What the receding-horizon controller solves: settings, limits and weights.

The prediction model is the control-oriented model (eq. 40, with a constant
current when built with ``current=True``) under *commanded joint
accelerations* ``a`` (the decision variables): the actuators realise
``phi'' = a`` exactly through the computed torque (partial feedback
linearisation, :attr:`Model.computed_torque`), so the joints are double
integrators and only the heading, position and body velocities depend on the
fluid. ``a`` is held constant over each stage of length ``dt = 1 / rate``.

Units: limits are given revolute-equivalent (rad, rad/s, rad/s^2) and converted
to the prediction model's joint unit by its joint's ``per_radian`` (the paper's
0.043 m <-> 13.9 deg equivalence), so one setting means the same joint motion on
both models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["OBJECTIVES", "NLP_SOLVERS", "MpcLimits", "MpcWeights", "MpcSettings",
           "SPEED_POWER_BUDGET"]

#: the speed objective's default budget [W]: the paper gait's plant power (issue 16)
SPEED_POWER_BUDGET = 0.195
#: the path objective's default back-off of the budget (MpcSettings.power_backoff)
PATH_POWER_BACKOFF = 0.04

OBJECTIVES = ("path", "speed")
NLP_SOLVERS = ("fatrop", "ipopt", "rti")


def _positive(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")
    return value


@dataclass(frozen=True)
class MpcLimits:
    """Joint and actuator limits of the prediction, revolute-equivalent.

    The defaults are the RAM 2016 eel-like gait's envelope (issue 13): the
    largest joint amplitude ``alpha N / (N + 1)`` at alpha = 40 deg (36.4 deg for
    N = 10) plus the ILOS offset saturation of 20 deg, i.e. 56.4 deg; its joint
    speed ``alpha omega``; its acceleration ``alpha omega^2`` and the PD's
    transient (k_p = 200 on a 20 deg step) well inside 60 rad/s^2.

    Attributes:
        joint_angle: bound on ``|phi_i|`` [rad], in (0, pi/2].
        joint_velocity: bound on ``|phi_i'|`` [rad/s], > 0.
        joint_acceleration: bound on the commanded ``|phi_i''|`` [rad/s^2], > 0
            (the actuator limit: the computed torque grows with it).
    """

    joint_angle: float = math.radians(56.4)
    joint_velocity: float = 3.0
    joint_acceleration: float = 60.0

    def __post_init__(self):
        a = _positive("joint_angle", self.joint_angle, "rad")
        if a > math.pi / 2:
            raise ValueError(f"joint_angle must be at most pi/2 rad, got {a!r}")
        _positive("joint_velocity", self.joint_velocity, "rad/s")
        _positive("joint_acceleration", self.joint_acceleration, "rad/s^2")

    def to_dict(self) -> dict:
        return {"joint_angle": self.joint_angle, "joint_velocity": self.joint_velocity,
                "joint_acceleration": self.joint_acceleration}


@dataclass(frozen=True)
class MpcWeights:
    """Weights of the stage cost (every term is made dimensionless first).

    Path objective, per stage (docs/mpc.md)::

        w_cross (e / e_ref)^2 + w_heading 2 (1 - cos(theta - theta_los))
        + (w_gait |d - m 1|^2 + w_offset (N-1) m^2) / alpha^2 + w_accel |a|^2 / a_max^2
        - w_progress (p_dot . path direction) / v_ref

    with ``d = phi - phi_gait(t)`` and ``m`` its mean over the joints: the
    deviation from the gait's wave, and the joint offset the plan steers with
    (``w_offset = w_gait`` is the plain ``w_gait |d|^2 / alpha^2``);

    with ``e`` the cross-track error (P1), ``theta_los = gamma - atan(e /
    lookahead)`` the line-of-sight heading, ``phi_gait`` the gait's joint
    reference with zero offset; the last term rewards progress along the path
    (without it the robot may as well swim the other way). Speed objective::

        -w_speed v_t / v_ref + (w_gait |d - m 1|^2 + w_offset (N-1) m^2) / alpha^2
        + w_accel |a|^2 / a_max^2

    (the gait term keeps the plan near the shapes the prediction model was made
    for: without it the economic plan drove the control-oriented model towards
    its singularity ``k1 |ebar^T phi| -> sqrt(N m k2)`` and diverged)

    Attributes:
        cross_track: ``w_cross`` (e_ref = 1 m).
        heading: ``w_heading``.
        gait: ``w_gait``: how strongly the plan keeps the gait's wave.
        offset: ``w_offset``: how strongly the plan keeps the gait's zero mean
            joint offset (the offset steers, as phi_0 does for LOS). Only when it
            differs from ``gait`` is the split term built into the NLP (it couples
            the joints in the Hessian); otherwise the term is ``w_gait |d|^2``.
        acceleration: ``w_accel``.
        speed: ``w_speed`` (v_ref = 0.1 m/s).
        progress: ``w_progress``, small: it only tells the two directions along
            the path apart (a large one lets the plan exploit the prediction model
            away from the gaits it was made for).
        terminal: the terminal cost is ``terminal`` times the stage cost at the end.
        lookahead: the line-of-sight distance Delta [m] of ``theta_los``.
    """

    cross_track: float = 20.0
    heading: float = 5.0
    gait: float = 5.0
    acceleration: float = 300.0
    speed: float = 1.0
    progress: float = 0.1
    terminal: float = 5.0
    lookahead: float = 2.8
    offset: float = 5.0

    def __post_init__(self):
        for name in ("cross_track", "heading", "gait", "acceleration", "speed", "progress",
                     "terminal", "offset"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"weight {name} must be >= 0, got {v!r}")
        _positive("lookahead", self.lookahead, "m")

    def vector(self) -> list[float]:
        """The weights in the order the transcription takes them."""
        return [self.cross_track, self.heading, self.gait, self.acceleration, self.speed,
                self.terminal, self.lookahead, self.progress, self.offset]

    def to_dict(self) -> dict:
        return dict(zip(("cross_track", "heading", "gait", "acceleration", "speed",
                         "terminal", "lookahead", "progress", "offset"), self.vector()))


@dataclass(frozen=True)
class MpcSettings:
    """The receding-horizon controller's settings.

    Attributes:
        objective: ``"path"`` (cross-track and heading to a straight path) or
            ``"speed"`` (economic: maximise the mean forward velocity under a mean
            power budget).
        stages: number of control stages of the horizon (horizon = stages / rate).
        rate: control rate [Hz]; each stage holds one commanded acceleration.
        substeps: RK4 steps per stage of the prediction (the commanded
            acceleration removes the PD's fast poles, so RK4 at 0.1 s is stable:
            the slowest-to-fastest rates of (40) are below 5 1/s).
        nlp_solver: ``"fatrop"``, ``"ipopt"`` or ``"rti"`` (one SQP iteration per
            step, sqpmethod with the QP solver ``qp_solver``).
        qp_solver: the QP solver of ``"rti"``: ``"hpipm"`` (Riccati on the stages,
            the fast one) or ``"qrqp"`` (CasADi's sparse active set).
        hessian: the RTI's Hessian: ``"gauss-newton"`` (the cost's Hessian alone,
            no second derivatives of the dynamics: cheap, positive semi-definite for
            the path cost near the path) or ``"exact"`` (the Lagrangian's, made
            positive definite by regularisation). fatrop (whose interface takes no
            user Hessian) and IPOPT, the reference, use the exact Hessian.
        tol: convergence tolerance of fatrop and IPOPT.
        max_iter: their iteration limit per control step.
        limits: :class:`MpcLimits`.
        weights: :class:`MpcWeights`.
        power_budget: the mean power budget over the horizon [W of the plant];
            both objectives keep it. None: the speed objective takes 0.195 W (the
            paper gait's, issue 16), the path objective the power of its gait on
            the plant (what LOS/ILOS with that gait use).
        power_backoff: the NLP holds ``(1 - power_backoff) power_budget``, so that the
            run's mean power keeps the budget: the power map under-rates the start's
            turning motions (1-2 W for the first 15 s against 0.32 W) and the plans
            promise savings the next plans do not make, so without a back-off the
            path run spent 0.335 W over 300 s against its 0.3227 W (+3.8 %),
            0.328 W over the last 60 s; with 0.04, 0.322 W (docs/mpc.md). None:
            0.04 for the path objective, 0 for the speed objective (which holds its
            budget with every node bounded).
        power_scale: the power map [W s^2 / m^2]: the plant's mean power per unit
            of the predicted mean squared joint speed ``|phi'|^2`` (prediction
            units); None: fitted on the plant by :func:`snakeocp.mpc.power_map`
            at the start of a run. The control-oriented
            model's own ``u . phi'`` is no plant power (it is negative for the
            paper's lateral gait), so the budget goes through this map.
        periodic_terminal: the speed objective's terminal ingredient: the predicted
            joint shape and joint velocities at the end of the horizon equal those
            at its start (the plan is one period of a gait; docs/mpc.md).
        adaptive_power_map: re-fit the power map in the loop from the plant's
            measured actuator power and joint speeds over the last gait period
            (``c = sum P / sum |k phi'|^2``, held within a factor 10 of the fitted
            start value): the map fitted on one gait does not hold for the motions
            MPC makes (docs/mpc.md).
        power_peak: the power at every node of the plan is at most ``power_peak``
            times the budget (through the power map): without it a plan spent
            now what it promised to save at the end of the horizon, and the next
            plan did the same (docs/mpc.md). None: 1.5 for the path objective (room
            to turn), 1.0 for the speed objective (whose plan otherwise runs at the
            node bound and leaves the saving to a future that never comes).
        power_nodes: how many nodes ``k = 1, 2, ...`` of the plan carry the
            ``power_peak`` bound. None: the first node only for the path objective
            (the stage that is applied; its budget over the run keeps the mean, and
            29 more bounds cost the RTI 3 ms of its 6 per step), every node for the
            speed objective (with the first alone it spent 0.208 W against 0.195).
        power_window: the budget holds for the mean power over the last
            ``power_window`` seconds and the horizon together [s]; ``math.inf``: over
            the whole run from its start (the run's mean power keeps the budget, the
            start's transient included). None: ``inf`` for the path objective, the
            horizon for the speed objective (the start's debt, paid back over the
            run, made the periodic plan infeasible).
        integral_gain: ``k_i`` [1/s] of the path objective's integral action
            (offset-free tracking under model mismatch): the line the plan follows is
            moved across the path by ``-k_i * int e dt`` of the *measured* cross-track
            error ``e``; 0 switches it off.
        integral_limit: anti-windup: ``|k_i int e dt|`` is held within this [m].
        compile: generate C for the solver's functions and keep it in the cache of
            :mod:`snakeocp.compiled` (follows ``SNAKEOCP_NO_COMPILE``).
    """

    objective: str = "path"
    stages: int = 30
    rate: float = 10.0
    substeps: int = 1
    nlp_solver: str = "fatrop"
    qp_solver: str = "hpipm"
    hessian: str = "gauss-newton"
    tol: float = 1e-6
    max_iter: int = 100
    limits: MpcLimits = field(default_factory=MpcLimits)
    weights: MpcWeights = field(default_factory=MpcWeights)
    power_budget: float | None = None
    power_backoff: float | None = None
    power_scale: float | None = None
    periodic_terminal: bool = True
    adaptive_power_map: bool = True
    power_peak: float | None = None
    power_nodes: int | None = None
    power_window: float | None = None
    integral_gain: float = 0.02
    integral_limit: float = 0.5
    compile: bool = True

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.nlp_solver not in NLP_SOLVERS:
            raise ValueError(f"nlp_solver must be one of {NLP_SOLVERS}, "
                             f"got {self.nlp_solver!r}")
        if self.hessian not in ("gauss-newton", "exact"):
            raise ValueError(f"hessian must be 'gauss-newton' or 'exact', got {self.hessian!r}")
        if self.qp_solver not in ("qrqp", "hpipm"):
            raise ValueError(f"qp_solver must be 'qrqp' or 'hpipm', got {self.qp_solver!r}")
        for name in ("stages", "substeps", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        _positive("rate", self.rate, "Hz")
        if not (math.isfinite(self.integral_gain) and self.integral_gain >= 0):
            raise ValueError(f"integral_gain must be >= 0 1/s, got {self.integral_gain!r}")
        _positive("integral_limit", self.integral_limit, "m")
        if not 0 < self.tol < 1:
            raise ValueError(f"tol must be in (0, 1), got {self.tol!r}")
        speed = self.objective == "speed"
        if self.power_peak is None:
            object.__setattr__(self, "power_peak", 1.0 if speed else 1.5)
        if self.power_window is None:
            object.__setattr__(self, "power_window", self.horizon if speed else math.inf)
        _positive("power_peak", self.power_peak, "")
        if self.power_nodes is None:
            object.__setattr__(self, "power_nodes", self.stages if speed else 1)
        n = self.power_nodes
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"power_nodes must be an integer >= 1, "
                             f"got {self.power_nodes!r}")
        if not (self.power_window > 0):
            raise ValueError(f"power_window must be > 0 s, got {self.power_window!r}")
        if self.power_budget is not None:
            _positive("power_budget", self.power_budget, "W")
        if self.power_backoff is None:
            object.__setattr__(self, "power_backoff", 0.0 if speed else PATH_POWER_BACKOFF)
        if not 0 <= self.power_backoff < 0.5:
            raise ValueError(f"power_backoff must be in [0, 0.5), got {self.power_backoff!r}")
        if self.power_scale is not None:
            _positive("power_scale", self.power_scale, "W s^2/m^2")

    @property
    def dt(self) -> float:
        """Stage length [s]."""
        return 1.0 / self.rate

    @property
    def horizon(self) -> float:
        """Horizon length [s]."""
        return self.stages / self.rate

    @property
    def held_budget(self) -> float:
        """The power the NLP holds [W]: ``(1 - power_backoff) power_budget``."""
        return self.power_budget * (1 - self.power_backoff)

    def to_dict(self) -> dict:
        return {"objective": self.objective, "stages": self.stages, "rate": self.rate,
                "horizon": self.horizon, "substeps": self.substeps,
                "nlp_solver": self.nlp_solver, "qp_solver": self.qp_solver,
                "hessian": self.hessian, "tol": self.tol,
                "max_iter": self.max_iter, "limits": self.limits.to_dict(),
                "weights": self.weights.to_dict(), "power_budget": self.power_budget,
                "power_backoff": self.power_backoff,
                "power_scale": self.power_scale,
                "periodic_terminal": self.periodic_terminal,
                "adaptive_power_map": self.adaptive_power_map,
                "power_peak": self.power_peak, "power_nodes": self.power_nodes,
                # None: the whole run (JSON has no infinity)
                "power_window": (self.power_window if math.isfinite(self.power_window)
                                 else None),
                "integral_gain": self.integral_gain, "integral_limit": self.integral_limit}
