"""Periodic steady states of a gait: Newton shooting and Floquet multipliers.

Under a gait of period ``T = 2 pi/omega`` the closed loop is T-periodic in time.
Position and heading are cyclic coordinates (no force depends on them), so the
steady state is a *relative* periodic orbit: body shape and body-frame
velocities repeat every period while the robot moves on by a displacement and
possibly turns by a heading change. The orbit is found on the reduced state
``r`` that leaves position and heading out:

* complex model: ``r = [phi (N-1), theta_dot (N), v_body (2)]`` with
  ``v_body = R(-theta_bar) p_dot`` the CM velocity in the frame of the mean link
  angle ``theta_bar`` (the heading);
* control-oriented model: ``r = [phi, v_phi, v_theta, v_t, v_n]`` (its
  velocities are already in the body frame; theta, p_x, p_y are dropped).

A full state is ``x = g(psi, p) . lift(r)``; in the coordinates ``(r, psi, p)``
the period map is ``r' = P(r)``, ``psi' = psi + dpsi(r)``,
``p' = p + R(psi) dp(r)``. Its Jacobian (the monodromy matrix) is computed
from the integrator's forward sensitivities (compiled: adjoint ones, or, for a
model whose joints are state entries under the acceleration PD, the reduced
closed loop's variational equations, :mod:`.reduced_monodromy`); it is block
lower triangular, so
its eigenvalues (Floquet multipliers) are those of ``dP/dr`` plus three
*trivial* multipliers equal to one, from heading, p_x and p_y.

Newton shooting solves ``P(r) - r = 0`` with ``dP/dr - I`` as the Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import compiled
from ..gaits import N_GAIT_PARAMS, Gait, JointPD, gait_parameter_vector
from ..models.base import Model
from ..closedloop import integrator_inputs, segment_integrator
from . import reduced_monodromy
from .floquet import floquet_multipliers
from .linearise import finite_difference_jacobian
from ..simulate import simulate
from ..status import RAISE_ON_FAILURE, SolveFailure, SolveInterrupted, Status, check_result
from ._newton import NewtonShooting

__all__ = ["PeriodicOrbit", "ShootingError", "find_periodic_orbit", "reduced_names",
           "reduce_state", "lift_state", "period_map", "monodromy_finite_difference",
           "floquet_multipliers"]


class ShootingError(SolveFailure):
    """Newton shooting did not converge; ``result`` is the :class:`PeriodicOrbit`
    with what was computed (its ``status``, ``message`` and residual history).

    Args:
        message: why the search stopped.
        result: the failed :class:`PeriodicOrbit`.
    """

    @property
    def history(self) -> list[float]:
        """``||P(r_k) - r_k||_inf`` per Newton iterate."""
        return list(self.result.residual_history) if self.result is not None else []

    @property
    def last_residual(self) -> float:
        return self.history[-1] if self.history else float("nan")

    @property
    def last_state(self) -> np.ndarray | None:
        """The reduced state of the last iterate."""
        return self.result.reduced_state if self.result is not None else None


# ---------------------------------------------------------------------------
# reduced coordinates (the model's planar layout, see snakeocp.models.layout)

def reduced_names(model: Model) -> list[str]:
    """Names of the reduced state, :attr:`Model.reduced_names`.

    Args:
        model: the model.
    """
    return model.reduced_names


def reduce_state(model: Model, x):
    """``x -> (r, psi, p)``, :meth:`Model.reduce`; works on CasADi symbols and numbers.

    Args:
        model: the model.
        x: a state.
    """
    return model.reduce(x)


def lift_state(model: Model, r, psi=0.0, pos=(0.0, 0.0)):
    """``(r, psi, p) -> x = g(psi, p) . lift(r)``, :meth:`Model.lift`.

    Args:
        model: the model.
        r: the reduced state.
        psi: the heading [rad].
        pos: the CM position [m].
    """
    return model.lift(r, psi, pos)


def _numeric(v) -> np.ndarray:
    return np.array(ca.DM(v)).ravel()


# ---------------------------------------------------------------------------
# the period map and its sensitivities

def _period_functions(model: Model, kind: str, tol: float):
    """CasADi Functions of ``(y = [r; psi; p], P = [p; g], z0)``: the period map
    and its Jacobian from forward sensitivities (cached on the model).

    One period is one segment of :func:`snakeocp.simulate.simulate`'s IDAS
    closed loop, ``[t_start, duration] = [0, 2 pi / omega]``."""
    return model.cached(("period_map", kind, tol),
                        lambda: _build_period_functions(model, kind, tol))


def _build_period_functions(model: Model, kind: str, tol: float):
    """The period map on the compiled DAE where compilation is on, its monodromy
    from adjoint (reverse) sensitivities: they need only the DAE's Jacobian, which
    the compiled library carries, while forward sensitivities of the complex model
    ask for the derivative of its Jacobian-vector product. On CasADi's virtual
    machine (compilation off, a first request, a build that fails) the forward
    sensitivities as before."""
    if compiled.enabled() and reduced_monodromy.applies(model, kind):
        F = segment_integrator(model, kind, "idas", (1.0,), tol, tol, 200000)
        return _reduced_period_functions(model, kind, tol, F)
    if compiled.enabled():
        try:
            F = segment_integrator(model, kind, "idas", (1.0,), tol, tol, 200000)
            if F.oracle().is_a("External"):                 # the compiled DAE
                return _period_functions_of(model, F, adjoint=True)
        except RuntimeError:        # a derivative the compiled DAE does not carry
            pass
    F = segment_integrator(model, kind, "idas", (1.0,), tol, tol, 200000, differentiable=True)
    return _period_functions_of(model, F)


def _reduced_period_functions(model: Model, kind: str, tol: float, F: ca.Function) -> dict:
    """The period map on IDAS, its monodromy from :mod:`.reduced_monodromy`
    (IDAS's sensitivities where that does not serve the gait)."""
    fmap = _period_functions_of(model, F, jacobian=False)["map"]

    def exact():
        return model.cached(("period_map_sensitivities", kind, tol), lambda: (
            _period_functions_of(model, segment_integrator(
                model, kind, "idas", (1.0,), tol, tol, 200000, differentiable=True))))["jac"]

    return {"map": fmap, "jac": reduced_monodromy.checked_jacobian(model, fmap, exact)}


def _period_functions_of(model: Model, F: ca.Function, adjoint: bool = False,
                         jacobian: bool = True) -> dict:
    ng = N_GAIT_PARAMS + model.n_links - 1

    n_r = model.n_reduced
    y = ca.MX.sym("y", model.n_x)
    Pm = ca.MX.sym("P", model.n_p + ng)
    z0 = ca.MX.sym("z0", F.size1_in("z0"))
    x0 = model.lift(y[:n_r], y[n_r], y[n_r + 1:n_r + 3])
    seg = ca.vertcat(0, 2 * ca.pi / Pm[model.n_p + 1])      # [t_start, T = 2 pi / omega]
    xf = F(x0=x0, z0=z0, p=ca.vertcat(Pm, seg))["xf"]
    rT, psiT, posT = model.reduce(xf)
    yT = ca.vertcat(rT, psiT, posT)
    fmap = ca.Function("period_map", [y, Pm, z0], [yT], ["y", "P", "z0"], ["yT"])
    if not jacobian:
        return {"map": fmap}
    if adjoint:                     # reverse mode: one adjoint sweep per row of J
        rev = ca.Function("period_map_rev", [y, Pm, z0], [yT], ["y", "P", "z0"], ["yT"],
                          {"ad_weight": 1.0, "ad_weight_sp": 1.0})
        jac = rev.factory("period_map_jac", ["y", "P", "z0"], ["yT", "jac:yT:y"])
        fjac = ca.Function("period_map_jac", [y, Pm, z0], jac(y, Pm, z0),
                           ["y", "P", "z0"], ["yT", "J"])
    else:
        fjac = ca.Function("period_map_jac", [y, Pm, z0], [yT, ca.jacobian(yT, y)],
                           ["y", "P", "z0"], ["yT", "J"])
    return {"map": fmap, "jac": fjac}


def period_map(model: Model, gait: Gait, controller: JointPD, y, params=None, *,
               tol: float = 1e-11, jacobian: bool = False):
    """One period of the closed loop in the coordinates ``y = [r; psi; p_x; p_y]``.

    Returns ``y(T)`` and, with ``jacobian=True``, also the monodromy matrix
    ``d y(T) / d y(0)`` from IDAS forward sensitivities (compiled: see the
    module docstring).

    Args:
        model, gait, controller: the closed loop (the gait's offset constant).
        y: ``[r; psi; p_x; p_y]`` at t = 0.
        params: coefficients (None: the model's preset).
        tol: IDAS relative and absolute tolerance.
        jacobian: also return the monodromy matrix.
    """
    p = model.params_vector(params)
    g = gait_parameter_vector(gait, controller, model.n_links, float(gait.offset.base))
    fn = _period_functions(model, controller.kind, tol)
    y = np.asarray(y, dtype=float).ravel()
    n_r = model.n_reduced
    x0 = _numeric(model.lift(y[:n_r], y[n_r], y[n_r + 1:]))
    z0 = integrator_inputs(model, controller, "idas", x0, g, p, 0.0, gait.period)["z0"]
    P = np.concatenate([p, g])
    if jacobian:
        yT, J = fn["jac"](y, P, z0)
        return _numeric(yT), np.array(J)
    return _numeric(fn["map"](y, P, z0))


def monodromy_finite_difference(model, gait, controller, y, params=None, *,
                                tol: float = 1e-12, step: float = 1e-5) -> np.ndarray:
    """Central finite-difference monodromy matrix (for checking the sensitivities).

    Args:
        model, gait, controller: the closed loop.
        y: the point ``[r; psi; p_x; p_y]``.
        params: coefficients (None: the model's preset).
        tol: IDAS tolerance of each period map.
        step: the finite-difference step.
    """
    return finite_difference_jacobian(
        lambda z: period_map(model, gait, controller, z, params, tol=tol), y, step,
        relative=False)


# ---------------------------------------------------------------------------
# the orbit

@dataclass(frozen=True, eq=False)
class PeriodicOrbit:
    """A (relative) periodic orbit of a gait and what was measured on it.

    Attributes:
        model: model name.
        gait, controller: the gait and the joint controller.
        period: T = 2 pi / omega [s].
        reduced_state: r at t = 0 (names in ``reduced_names``); on failure the last
            Newton iterate.
        initial_state: the full state x(0) = lift(r) with heading 0 at the origin.
        residual_history: ``||P(r_k) - r_k||_inf`` per Newton iterate.
        monodromy: d(r, psi, p)(T) / d(r, psi, p)(0) at the orbit, from sensitivities
            (on failure: at the last iterate, or None).
        floquet: list of dicts (real, imag, modulus, trivial, mode); empty on failure.
        mean_forward_velocity: time average of the model's forward velocity [m/s].
        displacement_per_period: CM displacement over one period, body frame at t=0 [m].
        heading_change_per_period: [rad].
        symmetry_residual: max |d r(T) / d(psi, p)|, zero in exact arithmetic.
        status: :class:`~snakeocp.status.Status` of the search.
        message: why it stopped, in words (empty on success).
    """

    model: str
    gait: Gait
    controller: JointPD
    period: float
    reduced_names: list
    reduced_state: np.ndarray
    initial_state: np.ndarray
    residual_history: list
    monodromy: np.ndarray | None
    floquet: list
    mean_forward_velocity: float
    displacement_per_period: np.ndarray
    heading_change_per_period: float
    symmetry_residual: float
    params: np.ndarray = field(repr=False, default=None)
    model_object: Model = field(repr=False, default=None)
    status: Status = Status.SUCCESS
    message: str = ""

    def __repr__(self) -> str:
        nontrivial = [f["modulus"] for f in self.floquet if not f["trivial"]]
        floquet = (f", largest nontrivial |multiplier|={max(nontrivial):.4g}"
                   if nontrivial else "")
        return (f"PeriodicOrbit(model={self.model!r}, gait={self.gait.pattern!r}, "
                f"status={str(self.status)!r}, period={self.period:.6g} s, "
                f"newton_iterations={len(self.residual_history)}, "
                f"mean_forward_velocity={self.mean_forward_velocity:.6g} m/s{floquet})")

    @property
    def success(self) -> bool:
        return self.status.ok

    @property
    def turning_rate(self) -> float:
        """Mean rate of heading change [rad/s]."""
        return self.heading_change_per_period / self.period

    @property
    def stable(self) -> bool:
        """All nontrivial Floquet multipliers inside the unit circle (False when
        no orbit was found)."""
        return self.success and all(f["modulus"] < 1.0 for f in self.floquet
                                    if not f["trivial"])

    def surge_multiplier(self) -> dict:
        """The largest multiplier labelled ``surge``."""
        return max((f for f in self.floquet if f["mode"] == "surge"),
                   key=lambda f: f["modulus"])

    @property
    def forward_velocity_settling_rate(self) -> float:
        """Rate [1/s] at which forward velocity settles: -ln|lambda_surge| / T
        (NaN when no orbit was found)."""
        if not any(f["mode"] == "surge" for f in self.floquet):
            return float("nan")
        return -math.log(self.surge_multiplier()["modulus"]) / self.period

    def to_dict(self) -> dict:
        return {"model": self.model, "gait": self.gait.to_dict(),
                "controller": {"kp": self.controller.kp, "kd": self.controller.kd,
                               "kind": self.controller.kind},
                "status": self.status, "message": self.message,
                "period": self.period,
                "mean_forward_velocity": self.mean_forward_velocity,
                "displacement_per_period": np.asarray(self.displacement_per_period).tolist(),
                "heading_change_per_period": self.heading_change_per_period,
                "turning_rate": self.turning_rate,
                "floquet_multipliers": self.floquet,
                "forward_velocity_settling_rate": self.forward_velocity_settling_rate,
                "stable": self.stable,
                "newton_residual_history": self.residual_history,
                "newton_iterations": len(self.residual_history) - 1,
                "symmetry_residual": self.symmetry_residual,
                "reduced_state": dict(zip(self.reduced_names, self.reduced_state.tolist()))}

    def resimulate(self, periods: int = 20, *, rtol: float = 1e-11, atol: float = 1e-11):
        """Simulate from the orbit with :func:`snakeocp.simulate.simulate` (an
        integrator independent of the shooting one); returns the reduced state at
        each period end, shape (periods + 1, n_r).

        Args:
            periods: how many periods to simulate.
            rtol, atol: the integrator tolerances.
        """
        model = self.model_object
        traj = simulate(model, self.gait, self.controller,
                        solver="idas", timepts=self.period * np.arange(periods + 1),
                        x0=self.initial_state, params=self.params, rtol=rtol, atol=atol)
        return np.array([_numeric(model.reduce(ca.DM(x))[0]) for x in traj.x])


def _validate(model: Model, gait: Gait, controller: JointPD):
    if gait.offset.intervals:
        raise ValueError("the gait's offset must be constant for a periodic orbit "
                         f"(got switching intervals {gait.offset.intervals})")
    if gait.amplitude == 0.0:
        raise ValueError("amplitude (alpha) must be non-zero: with alpha = 0 the joints are "
                         "held straight and the robot comes to rest, so the gait has no "
                         "swimming steady state (see analyse_straight for the rest state)")
    if controller.kp <= 0 or controller.kd <= 0:
        raise ValueError(f"kp and kd must be > 0 for the joints to settle onto the gait "
                         f"(got kp = {controller.kp}, kd = {controller.kd}); "
                         "without damping there is no isolated periodic orbit")


def find_periodic_orbit(model: Model, gait: Gait, controller: JointPD | None = None,
                        params=None, *, initial=None, warmup_periods: int = 0,
                        tol: float = 1e-9, max_iter: int = 15,
                        integrator_tol: float = 1e-11, samples: int = 200,
                        verbose=None,
                        raise_on_failure: bool = RAISE_ON_FAILURE) -> PeriodicOrbit:
    """Find the periodic steady state of ``gait`` by Newton shooting.

    Args:
        model, gait, controller: the closed loop (default controller: (41) with
            k_p = 200, k_d = 50). The gait's offset must be constant.
        params: coefficients (None: the model's preset).
        initial: initial guess for the reduced state (default: rest, zero).
        warmup_periods: simulate this many periods from the guess first.
        tol: stop when ``||P(r) - r||_inf < tol``.
        max_iter: Newton iterations before giving up.
        integrator_tol: IDAS relative and absolute tolerance, in [1e-20, 1).
        samples: points per period for the mean forward velocity.
        verbose: called with ``(iteration, residual)`` after each evaluation.
        raise_on_failure: when the search fails (no convergence, a singular
            Jacobian, an integrator failure), raise :class:`ShootingError`
            (default :data:`snakeocp.status.RAISE_ON_FAILURE`) instead of
            returning the failed :class:`PeriodicOrbit` with its ``status`` and
            ``message``.

    Raises:
        ShootingError: the search failed (with ``raise_on_failure``).
        snakeocp.status.SolveInterrupted: Ctrl-C; a KeyboardInterrupt whose
            ``result`` is the orbit with the last iterate (status INTERRUPTED).
    """
    controller = controller or JointPD()
    _validate(model, gait, controller)
    for name, val in (("tol", tol), ("integrator_tol", integrator_tol)):
        if not (0 < val < 1):
            raise ValueError(f"{name} must be in (0, 1), got {val!r}")
    if integrator_tol < 1e-20:          # IDAS's error weights overflow below (as simulate)
        raise ValueError(f"integrator_tol must be in [1e-20, 1), got {integrator_tol!r}")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")
    p = model.params_vector(params)
    n_r = model.n_reduced
    r = np.zeros(n_r) if initial is None else np.asarray(initial, dtype=float).ravel()
    if r.size != n_r:
        raise ValueError(f"initial must have {n_r} entries {model.reduced_names}, got {r.size}")

    def evaluate(rv, jac):
        return period_map(model, gait, controller, np.concatenate([rv, [0, 0, 0]]), p,
                          tol=integrator_tol, jacobian=jac)

    newton = NewtonShooting(evaluate, n_r, tol, int(max_iter), verbose)
    newton.run(r, int(warmup_periods))
    common = dict(model=model.name, gait=gait, controller=controller, period=gait.period,
                  reduced_names=model.reduced_names, residual_history=newton.history,
                  params=p, model_object=model)
    x0 = _numeric(model.lift(newton.r))
    J, yT = newton.J, newton.yT
    if not newton.status.ok:
        nan = float("nan")
        orbit = PeriodicOrbit(
            **common, reduced_state=newton.r, initial_state=x0, monodromy=J, floquet=[],
            mean_forward_velocity=nan,
            displacement_per_period=(yT[n_r + 1:] if yT is not None else np.full(2, nan)),
            heading_change_per_period=nan, symmetry_residual=nan,
            status=newton.status, message=newton.message)
        if newton.status is Status.INTERRUPTED:
            raise SolveInterrupted(newton.message, orbit)
        return check_result(orbit, raise_on_failure, ShootingError)
    traj = simulate(model, gait, controller, solver="idas",
                    timepts=np.linspace(0.0, gait.period, samples + 1),
                    x0=x0, params=p, rtol=integrator_tol, atol=integrator_tol)
    return PeriodicOrbit(
        **common, reduced_state=newton.r, initial_state=x0, monodromy=J,
        floquet=floquet_multipliers(model, J),
        mean_forward_velocity=float(np.mean(traj.forward_velocity[:-1])),
        displacement_per_period=yT[n_r + 1:], heading_change_per_period=float(yT[n_r]),
        symmetry_residual=float(np.max(np.abs(J[:n_r, n_r:]))))
