"""Stability of straight-path following: the converged orbit and its Floquet
multipliers.

On a straight path the closed loop (robot, joint PD, guidance law) is
invariant under translation along the path, and the gait makes it
T-periodic in time, so the converged motion is periodic *in the path frame*:
every state repeats after a period except the along-track position ``s``,
which grows by ``s(T)``. The orbit is found on the state reduced by that
translation. For the path through ``P_0`` with direction ``t`` and normal ``n``::

    s = (p - P_0) . t,   e = (p - P_0) . n          (along-track, cross-track)
    y_red = [x with the CM position left out; e; xi]
    y = lift(y_red, s):  the CM at P_0 + e n + s t  (the model's translate)

and the period map ``y_red -> y_red(T)`` (one IDAS integration of
:func:`snakeocp.closedloop.outer.outer_segment_integrator` from gait phase 0)
is solved for its fixed point by Newton shooting on ``Phi(y_red) - y_red``,
with the Jacobian from IDAS forward sensitivities. In ``(y_red, s)`` the
monodromy matrix is block lower triangular, ``[[dPhi/dy_red, 0], [ds(T)/dy_red,
1]]``: its eigenvalues are those of ``dPhi/dy_red`` and one *trivial*
multiplier 1 from ``s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..closedloop.outer import outer_integrator_inputs, outer_segment_integrator
from ..gaits import Gait, JointPD, gait_parameter_vector
from ..models.base import Model
from ..status import RAISE_ON_FAILURE, SolveFailure, Status, check_result
from .paths import Path
from .._repr import compact_repr

__all__ = ["PathOrbit", "PathOrbitError", "path_frame_reduce", "path_frame_lift",
           "path_period_map", "find_path_orbit", "path_monodromy_finite_difference"]


class PathOrbitError(SolveFailure):
    """Newton shooting for the path-following orbit did not converge."""


def _frame(path: Path):
    x0, y0, gamma = path.segment_parameters(0)
    return np.array([x0, y0]), np.array([math.cos(gamma), math.sin(gamma)]), \
        np.array([-math.sin(gamma), math.cos(gamma)])


def path_frame_reduce(model: Model, path: Path, y):
    """``y = [x; xi] -> (y_red, s)`` for the straight ``path`` (CasADi or numbers).

    Args:
        model: the model (its planar layout locates the CM position).
        path: a straight path.
        y: the outer loop's state.
    """
    if not isinstance(y, (ca.SX, ca.MX, ca.DM)):
        y = ca.DM(np.asarray(y, dtype=float).ravel())
    P0, tv, nv = _frame(path)
    i = model.planar.position
    d = y[i:i + 2] - ca.DM(P0)
    s = ca.dot(d, ca.DM(tv))
    e = ca.dot(d, ca.DM(nv))
    return ca.vertcat(y[:i], y[i + 2:model.n_x], e, y[model.n_x:]), s


def path_frame_lift(model: Model, path: Path, y_red, s=0.0):
    """The inverse of :func:`path_frame_reduce`.

    Args:
        model: the model.
        path: the straight path.
        y_red: the reduced state.
        s: the along-track position [m].
    """
    if not isinstance(y_red, (ca.SX, ca.MX, ca.DM)):
        y_red = ca.DM(np.asarray(y_red, dtype=float).ravel())
    P0, tv, nv = _frame(path)
    i, n_x = model.planar.position, model.n_x
    e = y_red[n_x - 2]
    x_at_origin = ca.vertcat(y_red[:i], 0, 0, y_red[i:n_x - 2])
    pos = ca.DM(P0) + e * ca.DM(nv) + s * ca.DM(tv)
    return ca.vertcat(model.translate(x_at_origin, (pos[0], pos[1])), y_red[n_x - 1:])


def _period_function(model, law, kind, path, tol):
    key = ("path_period_map", kind, law.structure, path.waypoints, tol)
    return model.cached(key, lambda: _build_period_function(model, law, kind, path, tol))


def _build_period_function(model, law, kind, path, tol):
    F = outer_segment_integrator(model, law, kind, (1.0,), tol, tol, 200000,
                                 sensitivities=True)
    n_red = model.n_x - 1 + len(law.state_names)
    v = ca.MX.sym("v", n_red + 1)                 # [y_red; s]
    P = ca.MX.sym("P", F.size1_in("p"))
    z0 = ca.MX.sym("z0", F.size1_in("z0"))
    yf = F(x0=path_frame_lift(model, path, v[:n_red], v[n_red]), z0=z0, p=P)["xf"]
    r, s = path_frame_reduce(model, path, yf)
    out = ca.vertcat(r, s)
    return {"map": ca.Function("path_period_map", [v, P, z0], [out]),
            "jac": ca.Function("path_period_jac", [v, P, z0], [out, ca.jacobian(out, v)])}


def path_period_map(model: Model, gait: Gait, law, path: Path, v, params=None,
                    controller: JointPD | None = None, *, tol: float = 1e-10,
                    jacobian: bool = False):
    """One gait period of the outer closed loop in the coordinates ``v = [y_red; s]``
    from gait phase 0; with ``jacobian`` also ``d v(T) / d v(0)`` (IDAS forward
    sensitivities).

    Args:
        model, gait, law, path: the closed loop and the straight path.
        v: ``[y_red; s]``.
        params: coefficients (None: the model's preset).
        controller: the joint PD (default k_p = 200, k_d = 50).
        tol: IDAS tolerance.
        jacobian: also return the monodromy matrix.
    """
    controller = controller or JointPD()
    p = model.params_vector(params)
    g = gait_parameter_vector(gait, controller, model.n_links, 0.0)
    w = law.parameter_vector(path.segment_parameters(0))
    v = np.asarray(v, dtype=float).ravel()
    y0 = np.array(path_frame_lift(model, path, v[:-1], v[-1])).ravel()
    args = outer_integrator_inputs(model, law, controller.kind, y0, g, w, p, 0.0, gait.period)
    fn = _period_function(model, law, controller.kind, path, tol)
    if jacobian:
        out, J = fn["jac"](v, args["p"], args["z0"])
        return np.array(out).ravel(), np.array(J)
    return np.array(fn["map"](v, args["p"], args["z0"])).ravel()


def path_monodromy_finite_difference(model, gait, law, path, v, params=None, controller=None,
                                     *, tol: float = 1e-12, step: float = 1e-4) -> np.ndarray:
    """Central finite-difference ``d v(T) / d v(0)``, to check the sensitivities.

    Args:
        model, gait, law, path: the closed loop.
        v: the point ``[y_red; s]``.
        params, controller: as for :func:`path_period_map`.
        tol: IDAS tolerance of each evaluation.
        step: the finite-difference step.
    """
    from ..analysis.linearise import finite_difference_jacobian   # python-control: not at start-up

    return finite_difference_jacobian(
        lambda z: path_period_map(model, gait, law, path, z, params, controller, tol=tol), v,
        step, relative=False)


@dataclass(frozen=True, eq=False)
class PathOrbit:
    """The periodic orbit of straight-path following, in the path frame.

    Attributes:
        model: model name.
        law: the outer law.
        period: the gait period T [s].
        reduced_names: names of ``y_red``.
        reduced_state: ``y_red`` at gait phase 0 on the orbit.
        monodromy: ``d(y_red, s)(T) / d(y_red, s)(0)`` from sensitivities.
        floquet: multipliers, largest modulus first: dicts with ``real``,
            ``imag``, ``modulus``, ``trivial`` (the along-track one).
        advance_per_period: ``s(T) - s(0)`` [m].
        symmetry_residual: ``max |d y_red(T) / d s|``, zero in exact arithmetic.
        residual_history: ``||Phi(y_red) - y_red||_inf`` per Newton iterate.
        status, message: the outcome in words.
    """

    __repr__ = compact_repr

    model: str
    law: object
    period: float
    reduced_names: tuple
    reduced_state: np.ndarray
    monodromy: np.ndarray | None
    floquet: list
    advance_per_period: float
    symmetry_residual: float
    residual_history: list
    status: Status = Status.SUCCESS
    message: str = ""

    @property
    def success(self) -> bool:
        return self.status.ok

    @property
    def stable(self) -> bool:
        """Every nontrivial multiplier inside the unit circle."""
        return self.success and all(f["modulus"] < 1 for f in self.floquet if not f["trivial"])

    @property
    def speed_along_path(self) -> float:
        """Mean speed over ground along the path [m/s]."""
        return self.advance_per_period / self.period

    def to_dict(self) -> dict:
        return {"model": self.model, "period": self.period, "status": str(self.status),
                "message": self.message, "stable": self.stable,
                "floquet_multipliers": self.floquet,
                "advance_per_period": self.advance_per_period,
                "speed_along_path": self.speed_along_path,
                "symmetry_residual": self.symmetry_residual,
                "newton_residual_history": self.residual_history,
                "reduced_state": dict(zip(self.reduced_names, self.reduced_state.tolist()))}


def _multipliers(J: np.ndarray) -> list[dict]:
    n = J.shape[0] - 1
    eig = np.linalg.eigvals(J[:n, :n])
    out = [{"real": float(z.real), "imag": float(z.imag), "modulus": float(abs(z)),
            "trivial": False} for z in eig]
    out.append({"real": float(J[n, n]), "imag": 0.0, "modulus": float(abs(J[n, n])),
                "trivial": True, "mode": "along-track translation"})
    return sorted(out, key=lambda f: -f["modulus"])


def find_path_orbit(model: Model, gait: Gait, law, path: Path | None = None, params=None,
                    controller: JointPD | None = None, *, initial, tol: float = 1e-9,
                    max_iter: int = 10, integrator_tol: float = 1e-10,
                    raise_on_failure: bool = RAISE_ON_FAILURE) -> PathOrbit:
    """Newton shooting for the path-following orbit from a converged state.

    Args:
        model, gait, law: the closed loop.
        path: a straight path (default the x axis).
        params, controller: as for :func:`path_period_map`.
        initial: the outer loop's state ``y = [x; xi]`` at a time that is a
            multiple of the gait period (gait phase 0), e.g. the end of a
            :func:`~snakeocp.guidance.follow_path` run of whole periods.
        tol: stop at ``||Phi(y_red) - y_red||_inf < tol``.
        max_iter: Newton iterations.
        integrator_tol: IDAS tolerance.
        raise_on_failure: raise :class:`PathOrbitError` on failure instead of
            returning the orbit with its ``status``.
    """
    path = path or Path.straight()
    if not path.line:
        raise ValueError("the orbit is periodic in the path frame only on a straight line "
                         "(Path.straight)")
    r, _ = path_frame_reduce(model, path, initial)
    r = np.array(r).ravel()
    n = r.size
    hist, status, message = [], Status.SUCCESS, ""
    J = out = None
    for it in range(max_iter + 1):
        out, J = path_period_map(model, gait, law, path, np.append(r, 0.0), params, controller,
                                 tol=integrator_tol, jacobian=True)
        res = out[:n] - r
        hist.append(float(np.max(np.abs(res))))
        if hist[-1] < tol:
            break
        if it == max_iter or not np.all(np.isfinite(res)):
            status = Status.MAX_ITERATIONS
            message = (f"Newton shooting for the path-following orbit did not converge in "
                       f"{max_iter} iterations (residuals " +
                       ", ".join(f"{h:.2e}" for h in hist) + ")")
            break
        r = r - np.linalg.solve(J[:n, :n] - np.eye(n), res)
    names = ([nm for k, nm in enumerate(model.state_names)
              if k not in (model.planar.position, model.planar.position + 1)]
             + ["cross_track_error", *law.state_names])
    orbit = PathOrbit(model=model.name, law=law, period=gait.period, reduced_names=tuple(names),
                      reduced_state=r, monodromy=J, floquet=_multipliers(J) if status.ok else [],
                      advance_per_period=float(out[n]),
                      symmetry_residual=float(np.max(np.abs(J[:n, n]))),
                      residual_history=hist, status=status, message=message)
    return check_result(orbit, raise_on_failure, PathOrbitError)
