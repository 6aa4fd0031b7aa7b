"""Multiple shooting of the prediction, in the stage-wise order fatrop needs.

Stage ``k`` (``k = 0 .. K-1``) holds the augmented state ``z_k = [x_k; E_k]``
(the control-oriented state (39) and the integral of the squared joint
speeds, ``E' = |phi'|^2``, which the power map turns into the plant's energy:
plant power ~ ``power_scale * |phi'|^2``, see :func:`snakeocp.mpc.power_map`) and the
commanded joint accelerations
``a_k`` (constant over the stage). One stage is ``substeps`` RK4 steps of ::

    x' = [kinematics(x, p); vdot],   (vdot, u) = computed_torque(x, a, p)
    E' = |v_phi|^2

Decision vector and constraints, stage by stage (fatrop's
``structure_detection="auto"`` reads the stages off this order)::

    w = [z_0, a_0, z_1, a_1, ..., z_{K-1}, a_{K-1}, z_K]
    g = [z_1 - F(z_0, a_0), z_0 - [x_init; 0],            (stage 0)
         z_2 - F(z_1, a_1), ...,                          (stages 1 .. K-1)
         E_K - E_budget <= 0, terminal(z_K)]              (stage K)

Box bounds on ``w`` hold the joint angle, joint velocity and acceleration
limits. Everything that changes from step to step is in the parameter vector
(layout :func:`parameter_layout`), so one solver serves the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..gaits import Gait, amplitude_profile
from ..models.base import Model
from .problem import MpcSettings

__all__ = ["Transcription", "transcribe", "parameter_layout", "stage_dynamics"]


def parameter_layout(model: Model, turn_drag: bool = False) -> dict[str, slice]:
    """Where each part sits in the NLP's parameter vector.

    ``x_init`` (n_x), ``p`` (the model's coefficients), ``t0`` [s], ``path``
    ``[x_k, y_k, gamma]``, ``gait`` ``[alpha, omega, beta, w_1 .. w_{N-1}]``
    (alpha in the model's joint unit), ``weights`` (:meth:`MpcWeights.vector`),
    ``energy_budget`` (the bound on ``E_K``: power budget / power_scale * horizon),
    ``stage_power`` (the bound on ``|phi'|^2`` at every node ``k >= 1``:
    ``power_peak`` * power budget / power_scale), see :func:`power_parameters`;
    with a turn drag, last, ``turn_drag`` (a gait schedule's kappa, see
    :func:`snakeocp.calibration.turn_drag_coefficients`).

    Args:
        model: the prediction model.
        turn_drag: whether the prediction's c_t depends on the planned offset.
    """
    sizes = [("x_init", model.n_x), ("p", model.n_p), ("t0", 1), ("path", 3),
             ("gait", 3 + model.n_u), ("weights", 9), ("energy_budget", 1),
             ("stage_power", 1)] + ([("turn_drag", 1)] if turn_drag else [])
    out, i = {}, 0
    for name, n in sizes:
        out[name] = slice(i, i + n)
        i += n
    out["size"] = slice(0, i)
    return out


def power_parameters(settings: MpcSettings, power_scale: float,
                     energy: float | None = None) -> tuple[float, float]:
    """``(energy_budget, stage_power)`` of the parameter vector.

    Args:
        settings: the controller (``held_budget``, ``power_peak``, horizon).
        power_scale: the power map ``c`` [W s^2/m^2] in force.
        energy: the plant energy [J] the horizon may spend (None: budget * horizon).
    """
    if energy is None:
        energy = settings.held_budget * settings.horizon
    return (energy / power_scale,
            settings.power_peak * settings.held_budget / power_scale)


def bounded_nodes(settings: MpcSettings) -> int:
    """How many nodes ``k = 1, 2, ...`` carry the power bound (``power_nodes``, at
    most the horizon's ``K``).

    Args:
        settings: the controller.
    """
    return min(int(settings.power_nodes), settings.stages)


def stage_dynamics(model: Model, dt: float, substeps: int) -> ca.Function:
    """``F(z, a, p) -> z_next``: one stage of ``substeps`` RK4 steps of the
    augmented prediction (state and energy).

    Args:
        model: the prediction model.
        dt: stage length [s].
        substeps: RK4 steps per stage.
    """
    def build():
        x = ca.SX.sym("x", model.n_x)
        a = ca.SX.sym("a", model.n_u)
        p = ca.SX.sym("p", model.n_p)
        vdot, u = model.computed_torque(x, a, p)
        nq = model.n_q
        S = ca.DM(model.joint_selector)
        rhs = ca.Function("rhs", [x, a, p],
                          [ca.vertcat(model.kinematics(x, p), vdot),
                           ca.sumsqr(S @ x[nq:])])
        z = ca.SX.sym("z", model.n_x + 1)
        h = dt / substeps
        xs, e = z[:model.n_x], z[model.n_x]
        for _ in range(substeps):
            k1, q1 = rhs(xs, a, p)
            k2, q2 = rhs(xs + h / 2 * k1, a, p)
            k3, q3 = rhs(xs + h / 2 * k2, a, p)
            k4, q4 = rhs(xs + h * k3, a, p)
            xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            e = e + h / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
        return ca.Function("mpc_stage", [z, a, p], [ca.vertcat(xs, e)], ["z", "a", "p"],
                           ["z_next"])

    return model.cached(("mpc_stage", float(dt), int(substeps)), build)


@dataclass(frozen=True, eq=False)
class Transcription:
    """The prediction NLP of one objective.

    Attributes:
        nlp: ``{"x": w, "p": P, "f": J, "g": g}`` (SX).
        n_stages: K.
        n_z: size of the augmented state (n_x + 1).
        n_a: number of commanded accelerations (N - 1).
        lbw, ubw: the box bounds on ``w`` (with the initial state left free: it is
            fixed by its equality constraint).
        lbg, ubg: constraint bounds.
        equality: which entries of ``g`` are equalities (fatrop's ``equality``).
        layout: :func:`parameter_layout`.
        stage: the stage map ``F(z, a, p)``.
        gauss_newton: ``(x, p, lam_f, lam_g) -> H``, the Hessian of the cost alone
            (full, symmetric), the RTI's ``hess_lag`` when
            ``MpcSettings.hessian == "gauss-newton"``.
        coefficients: ``(x, t, P) -> p``, the coefficients of the stage that starts
            at ``(t, x)``: the model's with a turn drag at the planned offset (the
            mean over the joints of ``phi - phi_gait(t)``, held over the stage as
            ``simulate`` holds an offset's c_t over its segment); None: ``P``'s
            ``p`` itself (no turn drag).
    """

    nlp: dict
    n_stages: int
    n_z: int
    n_a: int
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    equality: list
    layout: dict
    stage: ca.Function
    gauss_newton: ca.Function
    coefficients: ca.Function | None = None

    @property
    def n_w(self) -> int:
        return self.n_stages * (self.n_z + self.n_a) + self.n_z

    def step(self, z, a, t: float, P) -> np.ndarray:
        """The augmented state one stage after ``z`` under ``a`` (numbers), with the
        stage's coefficients (:attr:`coefficients`).

        Args:
            z: the augmented state ``[x; E]`` at the stage's start.
            a: the commanded accelerations.
            t: the stage's start time [s].
            P: the parameter vector.
        """
        p = (P[self.layout["p"]] if self.coefficients is None
             else self.coefficients(z[:self.n_z - 1], t, P))
        return np.array(self.stage(z, a, p)).ravel()

    def split(self, w) -> tuple[np.ndarray, np.ndarray]:
        """``w -> (Z (K+1, n_z), A (K, n_a))``.

        Args:
            w: a decision vector.
        """
        w = np.asarray(w, dtype=float).ravel()
        blk = self.n_z + self.n_a
        K = self.n_stages
        body = w[:K * blk].reshape(K, blk)
        Z = np.vstack([body[:, :self.n_z], w[K * blk:][None, :]])
        return Z, body[:, self.n_z:]

    def join(self, Z, A) -> np.ndarray:
        """The inverse of :meth:`split`.

        Args:
            Z: states (K+1, n_z).
            A: accelerations (K, n_a).
        """
        Z, A = np.asarray(Z, dtype=float), np.asarray(A, dtype=float)
        body = np.hstack([Z[:-1], A]).ravel()
        return np.concatenate([body, Z[-1]])


def gait_vector(gait: Gait, model: Model) -> np.ndarray:
    """``[alpha, omega, beta, w_1 .. w_{N-1}]`` of ``gait`` for the parameter
    vector, alpha converted into the model's joint unit.

    Args:
        gait: a gait with a revolute-equivalent amplitude [rad].
        model: the prediction model.
    """
    alpha = gait.amplitude * model.joint.per_radian
    return np.concatenate([[alpha, gait.frequency, gait.phase_shift],
                           amplitude_profile(gait.pattern, model.n_links)])


def _gait_wave(g, n: int, t):
    """``(alpha, phi_gait(t))``: the gait's amplitude and joint reference (zero offset)
    from the parameter vector's ``gait`` entries ``g``."""
    alpha, omega, beta, prof = g[0], g[1], g[2], g[3:3 + n - 1]
    return alpha, alpha * prof * ca.sin(omega * t + beta * ca.DM(np.arange(n - 1)))


def _coefficient_function(model: Model, lay: dict, n_par: int) -> ca.Function:
    """``(x, t, P) -> p`` of :attr:`Transcription.coefficients` (with a turn drag)."""
    from ..calibration.scheduled_run import turn_drag_coefficients

    x = ca.SX.sym("x", model.n_x)
    t = ca.SX.sym("t")
    P = ca.SX.sym("P", n_par)
    n = model.n_links
    alpha, phi_gait = _gait_wave(P[lay["gait"]], n, t)
    offset = ca.sum1(ca.DM(model.joint_selector) @ x[:model.n_q] - phi_gait) / (n - 1)
    p = turn_drag_coefficients(model, P[lay["p"]], P[lay["turn_drag"]], offset, alpha)
    return ca.Function("mpc_stage_coefficients", [x, t, P], [p], ["x", "t", "P"], ["p"])


def _stage_cost(model: Model, settings: MpcSettings, x, a, t, P, lay, a_max):
    """The stage cost of the objective (see :class:`MpcWeights`)."""
    w = P[lay["weights"]]
    w_cross, w_head, w_gait, w_acc, w_speed, _, delta, w_prog, w_off = (w[i] for i in range(9))
    n = model.n_links
    cost = w_acc * ca.sumsqr(a) / a_max**2
    theta = x[model.planar.heading]
    i = model.planar.position
    px, py = x[i], x[i + 1]
    alpha, phi_gait = _gait_wave(P[lay["gait"]], n, t)
    phi = ca.DM(model.joint_selector) @ x[:model.n_q]
    # both objectives stay near the gait's wave (where the prediction model holds);
    # its mean joint offset m, which steers, has a weight of its own. The split
    # couples the joints in the Hessian, so it is built only when the settings
    # weight the offset apart (else the NLP is the one before the split)
    d = phi - phi_gait
    if settings.weights.offset == settings.weights.gait:
        cost += w_gait * ca.sumsqr(d) / alpha**2
    else:
        m = ca.sum1(d) / (n - 1)
        cost += (w_gait * ca.sumsqr(d - m) + w_off * (n - 1) * m**2) / alpha**2
    if settings.objective == "path":
        xk, yk, gamma = (P[lay["path"]][j] for j in range(3))
        e = -(px - xk) * ca.sin(gamma) + (py - yk) * ca.cos(gamma)          # (P1)
        theta_los = gamma - ca.atan(e / delta)
        vel = model.output_dict(x, ca.DM.zeros(model.n_u), P[lay["p"]])["cm_velocity"]
        progress = vel[0] * ca.cos(gamma) + vel[1] * ca.sin(gamma)   # along the path
        cost += (w_cross * e**2 + w_head * 2 * (1 - ca.cos(theta - theta_los))
                 - w_prog * progress / 0.1)
    else:
        v_t = model.output_dict(x, ca.DM.zeros(model.n_u), P[lay["p"]])["forward_velocity"]
        cost += -w_speed * v_t / 0.1
    return cost


def transcribe(model: Model, settings: MpcSettings, turn_drag: bool = False) -> Transcription:
    """Build the multiple-shooting NLP of ``settings.objective`` on ``model``.

    Args:
        model: the prediction model (the control-oriented model).
        settings: horizon, rate, limits, objective.
        turn_drag: give each stage the coefficients of a gait schedule's turn drag
            at the plan's offset (kappa in the parameter vector's ``turn_drag``,
            :attr:`Transcription.coefficients`); False: the NLP without it.
    """
    key = ("mpc_transcription", settings.objective, settings.stages, settings.dt,
           settings.substeps, settings.limits, settings.periodic_terminal,
           bounded_nodes(settings), settings.weights.offset != settings.weights.gait)
    return model.cached(key + (("turn_drag",) if turn_drag else ()),
                        lambda: _transcribe(model, settings, turn_drag))


def _cost_function(model: Model, settings: MpcSettings, lay: dict, a_max: float,
                   n_par: int) -> ca.Function:
    """``L(x, a, t, P) -> l``, the stage cost as one SX Function (called once per
    stage by the MX graph, so generated code holds it and its derivatives once)."""
    x = ca.SX.sym("x", model.n_x)
    a = ca.SX.sym("a", model.n_u)
    t = ca.SX.sym("t")
    P = ca.SX.sym("P", n_par)
    return ca.Function("mpc_stage_cost", [x, a, t, P],
                       [_stage_cost(model, settings, x, a, t, P, lay, a_max)],
                       ["x", "a", "t", "P"], ["l"])


def _transcribe(model: Model, settings: MpcSettings, turn_drag: bool) -> Transcription:
    K, dt = settings.stages, settings.dt
    nx, na = model.n_x, model.n_u
    nz = nx + 1
    lay = parameter_layout(model, turn_drag)
    n_par = lay["size"].stop
    P = ca.MX.sym("P", n_par)
    F = stage_dynamics(model, dt, settings.substeps)
    k_rad = model.joint.per_radian
    lim = settings.limits
    a_max = lim.joint_acceleration * k_rad
    L = _cost_function(model, settings, lay, a_max, n_par)
    p = P[lay["p"]]
    t0 = P[lay["t0"]]
    w_term = P[lay["weights"]][5]
    S_joint = ca.DM(model.joint_selector)
    n_bound = bounded_nodes(settings)
    C = _coefficient_function(model, lay, n_par) if turn_drag else None

    Zs = [ca.MX.sym(f"z{k}", nz) for k in range(K + 1)]
    As = [ca.MX.sym(f"a{k}", na) for k in range(K)]
    w, g, eq = [], [], []
    cost = 0
    for k in range(K):
        w += [Zs[k], As[k]]
        p_k = p if C is None else C(Zs[k][:nx], t0 + k * dt, P)     # the stage's c_t
        g.append(Zs[k + 1] - F(Zs[k], As[k], p_k))
        eq += [True] * nz
        if k == 0:
            g.append(Zs[0] - ca.vertcat(P[lay["x_init"]], 0))
            eq += [True] * nz
        elif k <= n_bound:   # no front-loading: the power at the nodes (the first is measured)
            g.append(ca.sumsqr(S_joint @ Zs[k][model.n_q:nx]) - P[lay["stage_power"]])
            eq.append(False)
        cost += L(Zs[k][:nx], As[k], t0 + k * dt, P) * dt
    w.append(Zs[K])
    lbg = [0.0 if e else -np.inf for e in eq]
    ubg = [0.0] * len(eq)
    zK = Zs[K]
    if n_bound >= K:
        g.append(ca.sumsqr(S_joint @ zK[model.n_q:nx]) - P[lay["stage_power"]])
        eq.append(False)
        lbg.append(-np.inf)
        ubg.append(0.0)
    # the power budget over the horizon, through the power map
    g.append(zK[nx] - P[lay["energy_budget"]])
    eq.append(False)
    lbg.append(-np.inf)
    ubg.append(0.0)
    if settings.objective == "path":
        cost += w_term * L(zK[:nx], ca.DM.zeros(na), t0 + K * dt, P) * dt
    else:
        # the terminal ingredient: a periodic joint shape
        if settings.periodic_terminal:
            nq, S = model.n_q, S_joint
            x_init = P[lay["x_init"]]
            g.append(ca.vertcat(S @ (zK[:nq] - x_init[:nq]), S @ (zK[nq:nx] - x_init[nq:])))
            eq += [True] * (2 * na)
            lbg += [0.0] * (2 * na)
            ubg += [0.0] * (2 * na)
    nlp = {"x": ca.vertcat(*w), "p": P, "f": cost, "g": ca.vertcat(*g)}
    # the cost's own Hessian, without the constraints' curvature (a generalised
    # Gauss-Newton Hessian: block diagonal by stage, no second derivatives of F)
    W = nlp["x"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp["g"].shape[0])
    H_cost = ca.hessian(cost, W)[0]
    gauss_newton = ca.Function("nlp_hess_l", [W, P, lam_f, lam_g], [lam_f * H_cost],
                               ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    # box bounds: joint angle and velocity on z, accelerations on a
    S = model.joint_selector
    joint_q = np.flatnonzero(np.abs(S).sum(axis=0) > 0)          # phi entries of q
    zb = np.full(nz, np.inf)
    zb[joint_q] = lim.joint_angle * k_rad
    zb[model.n_q + joint_q] = lim.joint_velocity * k_rad
    ab = np.full(na, a_max)
    ub = np.concatenate([np.tile(np.concatenate([zb, ab]), K), zb])
    ub[:nz] = np.inf          # z_0 is fixed by its equality: no bound may conflict
    return Transcription(nlp, K, nz, na, -ub, ub, np.array(lbg, float), np.array(ubg, float),
                         eq, lay, F, gauss_newton, C)
