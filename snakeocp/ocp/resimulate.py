"""Re-simulation of an optimal gait with IDAS, compared with the collocation.

Both gait families run through the closed loop of :mod:`snakeocp.closedloop`:
parametric gaits under the joint PD (41) towards the optimal sinusoid
(:func:`snakeocp.simulate.simulate`), free-form gaits with the joints commanded
to the collocation polynomial of the joint accelerations, interval by interval
(:func:`snakeocp.closedloop.commanded_acceleration_dae`). The means are the
package's metrics (:mod:`snakeocp.metrics`) of the re-simulated period.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import metrics
from ..closedloop import commanded_acceleration_dae
from ..simulate import explain_failure, simulate
from ..status import Status
from ..trajectory import Trajectory
from .collocation import DirectCollocation
from .solution import GaitSolution, Resimulation

__all__ = ["resimulate"]


def _freeform_integrator(model, tr: DirectCollocation, samples: int) -> ca.Function:
    """IDAS over one interval in normalised time, parameters ``[p; vec(A); duration]``
    with ``A`` the joint accelerations at the collocation points (cached on the model)."""
    def build():
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", model.n_x)
        p = ca.SX.sym("p", model.n_p)
        A = ca.SX.sym("A", model.n_u, tr.degree)     # joint accelerations at the points
        dur = ca.SX.sym("dur")
        dae = commanded_acceleration_dae(model, x, p, A @ tr.point_basis(tau),
                                         time_scale=dur)
        dae.update(p=ca.vertcat(p, ca.vec(A), dur), t=tau)
        grid = list(np.linspace(0.0, 1.0, samples + 1)[1:])
        return ca.integrator("ocp_freeform", "idas", dae, 0.0, grid,
                             {"abstol": 1e-10, "reltol": 1e-10, "calc_ic": True,
                              "max_num_steps": 100000})
    return model.cached(("ocp_freeform_idas", tr.degree, tr.scheme, samples), build)


def _trajectory(model, t, X, U, p, status: Status, message: str) -> Trajectory:
    """A :class:`Trajectory` of sampled states and actuator values."""
    out = model.evaluate_outputs(X, U, p)
    k, n = len(t), model.n_links

    def col(name, width):
        return np.asarray(out[name], dtype=float).reshape(k, width)

    return Trajectory(
        model=model.name, t=t, x=X, u=U, state_names=model.state_names,
        cm_position=col("cm_position", 2), cm_velocity=col("cm_velocity", 2),
        heading=col("heading", 1)[:, 0], forward_velocity=col("forward_velocity", 1)[:, 0],
        link_x=col("link_x", n), link_y=col("link_y", n), link_angles=col("link_angles", n),
        joint_coordinates=col("joint_coordinates", n - 1),
        joint_velocities=col("joint_velocities", n - 1), power=col("power", 1)[:, 0],
        params=np.asarray(p, dtype=float), param_names=model.param_names,
        settings={"model": model.name, "commanded": "collocation joint accelerations"},
        status=status, message=message)


def _freeform_period(sol: GaitSolution, m: int) -> Trajectory:
    """One period of a free-form solution: the model DAE with ``S vdot = a(t)``, the
    collocation polynomial of the joint accelerations, interval by interval."""
    problem, tr = sol.problem, sol.transcription
    model, p = problem.model, problem.params_vector
    K, d, T = tr.intervals, tr.degree, sol.period
    F = _freeform_integrator(model, tr, m)
    x0 = sol.initial_state
    t_list, x_list, u_list = [np.array([0.0])], [x0[None, :]], []
    x = x0.copy()
    status, message = Status.SUCCESS, ""
    # joint accelerations at the collocation points of interval k: grid rows
    rows = np.arange(K)[:, None] * (d + 1) + 1 + np.arange(d)[None, :]
    z0 = np.concatenate([np.zeros(model.n_q), sol.grid.u[0]])
    u_first = None
    for k in range(K):
        A = sol.grid.joint_accelerations[rows[k]].T          # nu x d
        try:
            r = F(x0=x, z0=z0, p=np.concatenate([p, A.ravel(order="F"), [tr.h * T]]))
        except RuntimeError as err:
            status = Status.INTEGRATOR_FAILED
            message = f"IDAS failed in interval {k}: {explain_failure(err, 100000)}"
            break
        xs, zs = np.array(r["xf"]).T, np.array(r["zf"]).T
        if u_first is None:
            _, b = model.computed_torque(x, A @ tr.interpolation_matrices([0.0])[1][0], p)
            u_first = np.array(b).ravel()
        t_list.append((k + np.linspace(0, 1, m + 1)[1:]) * tr.h * T)
        x_list.append(xs)
        u_list.append(zs[:, model.n_q:])
        x, z0 = xs[-1], zs[-1]
    t, X = np.concatenate(t_list), np.concatenate(x_list)
    U = np.concatenate([u_first[None, :]] + u_list) if u_first is not None else \
        np.zeros((1, model.n_u))
    n = min(len(t), len(U))
    return _trajectory(model, t[:n], X[:n], U[:n], p, status, message)


def resimulate(sol: GaitSolution, samples_per_interval: int = 20) -> Resimulation:
    """Re-simulate one period of ``sol`` with IDAS from its initial state and compare.

    Parametric gaits run through :func:`snakeocp.simulate.simulate` with the optimal
    gait (offset 0), the solution's coefficients and the problem's PD law;
    free-form gaits integrate the model DAE with the joint accelerations given by
    the collocation polynomial of each interval (``S vdot = a(t)``). The mean powers
    are in the solution's watts (``GaitSolution.power_factor``).

    Args:
        sol: the :class:`GaitSolution` to re-simulate.
        samples_per_interval: output samples per collocation interval.
    """
    problem, tr = sol.problem, sol.transcription
    model = problem.model
    K, T, m = tr.intervals, sol.period, samples_per_interval
    if problem.parametric:
        traj = simulate(model, sol.gait, problem.controller,
                        solver="idas", timepts=np.linspace(0.0, T, K * m + 1), x0=sol.initial_state,
                        params=sol.params_vector, rtol=1e-10, atol=1e-10,
                        raise_on_failure=False)
    else:
        traj = _freeform_period(sol, m)
    t, X = traj.t, traj.x
    window = (float(t[0]), float(t[-1]))
    U = metrics.mean_forward_velocity(traj, window)
    # in the solution's watts (with a schedule: complex-model watts by its factor)
    P = sol.power_factor * metrics.mean_power(traj, window)
    Pa = sol.power_factor * metrics.mean_absolute_power(traj, window)
    # states at the interval starts
    idx = np.arange(0, len(t), m)
    starts = sol.grid.x[np.arange(0, K * (tr.degree + 1) + 1, tr.degree + 1)]
    nk = min(len(idx), len(starts))
    state_err = float(np.max(np.abs(X[idx[:nk]] - starts[:nk])))
    ix = model.planar.position
    keep = [i for i in range(model.n_x) if i not in (ix, ix + 1)]
    per_err = float(np.max(np.abs(X[-1, keep] - X[0, keep])))
    return Resimulation(
        trajectory=traj, mean_forward_velocity=U, mean_power=P, mean_absolute_power=Pa,
        velocity_error=abs(U - sol.mean_forward_velocity) / abs(sol.mean_forward_velocity),
        power_error=abs(P - sol.mean_power) / max(abs(sol.mean_power), 1e-300),
        state_error=state_err, periodicity_error=per_err, status=traj.status,
        message=traj.message)
