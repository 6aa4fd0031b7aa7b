"""Evaluate one sweep point: simulate a whole number of gait periods, reduce to metrics.

Each point starts from the zero state (as in the paper) and runs ``periods``
gait periods ``T = 2 pi / omega``, sampled ``samples_per_period`` times per
period. The metrics (all defined in :mod:`snakeocp.metrics`) are averages over the last
``average_periods`` periods (the *window*), so for a periodic steady state they
do not depend on where in the cycle the window starts:

* ``mean_forward_velocity`` [m/s]: time average of the CM velocity along the
  heading;
* ``mean_power`` [W]: time average of the net actuator power ``sum u_i phidot_i``;
* ``mean_absolute_power`` [W]: time average of ``sum |u_i phidot_i|`` (actuators
  that cannot recover energy);
* ``cost_of_transport`` [J/m]: ``mean_power / |U|`` with ``U`` the mean forward
  velocity: energy per metre travelled, the same quantity as in
  ``optimise-gait`` (signed power convention);
* ``specific_cost_of_transport`` [J/(kg m)]: ``mean_absolute_power / (N m |U|)``
  with ``N m`` the robot mass: energy spent without recovery per unit mass and
  distance (this was called ``cost_of_transport`` in sweep files written before
  the rename; :mod:`.store` reads them). Both are NaN when ``|U| < 1e-4 m/s``:
  the robot does not travel, so no distance is bought with the energy;
* ``turning_rate`` [rad/s]: the mean heading over the last period of the window
  minus that over its first period, over the time between them (needs
  ``average_periods >= 2``; NaN otherwise);
* ``steady_change`` [-] and ``steady_state``: the relative change of the
  per-period means of the forward velocity and of the absolute power between
  the last two periods, the larger of the two (each relative to its last value,
  floored at 1e-4 m/s and 1e-6 W so that a robot at rest is steady);
  ``steady_state`` is ``steady_change <= steady_tol``;
* ``max_abs_actuator`` [N m or N] over the window.

With a gait schedule (``SweepSpec.schedule``) each point's ``alpha`` and
``offset`` are the complex model's joint angles: the schedule gives the point's
coefficients and amplitude map (the offset maps with the same multiplier), the
four power metrics (mean power, mean absolute power and both costs of transport)
are in complex-model watts (the model's own times the scheduled power factor),
and the record gains ``amplitude_map`` [m/rad], ``power_factor`` and
``inside_envelope``.

A point whose simulation fails is returned with ``status = "failed"``, the
metrics NaN and ``reason`` saying why; it never raises.

Models and their integrators are cached per process (:func:`get_model`; the
integrators live on the model object, see :func:`snakeocp.simulate.simulate`), so
a worker builds each model once and reuses its integrator for every gait.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time
import warnings

import numpy as np

from .. import metrics
from ..gaits import Gait, JointPD
from ..models import cached_model
from ..params import params_class
from ..simulate import explain_failure, simulate
from . import reduced

__all__ = ["evaluate_point", "trajectory_metrics", "nan_metrics", "get_model", "METRICS",
           "METRIC_UNITS"]

#: metric names, in the order results list them
METRICS = ("mean_forward_velocity", "mean_power", "mean_absolute_power",
           "cost_of_transport", "specific_cost_of_transport", "turning_rate",
           "steady_change", "steady_state", "max_abs_actuator")
METRIC_UNITS = {k: metrics.UNITS[k] for k in METRICS}

_LOCK = threading.Lock()  # one evaluation at a time per process (threaded Dask workers)

#: the process-wide cached model for ``(model, n_links, options)``
get_model = cached_model


def _params(model: str, values: dict):
    """The coefficient dataclass of ``model`` holding the point's values."""
    cls = params_class(model)
    names = {f.name for f in dataclasses.fields(cls)}
    kw = {k: values[k] for k in cls.SYMBOLS if k in names}
    if "current" in names:                 # one field (V_x, V_y) for two sweep names
        kw["current"] = (values["current_x"], values["current_y"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")        # c_n <= c_t is a legitimate sweep point
        return cls(n_links=int(values["n_links"]), **kw)


#: the metrics proportional to the power (scaled by a schedule's power factor)
_POWER_METRICS = ("mean_power", "mean_absolute_power", "cost_of_transport",
                  "specific_cost_of_transport")
_SCHEDULES: dict = {}       # per process: the loaded schedule of each sweep


def _scheduled(s: dict, values: dict):
    """``(params, gait, extra)`` of a point under a gait schedule: the schedule's
    coefficients at the point's gait (the other coefficients the point's), the
    control-oriented gait it maps to, and the record's extra entries."""
    from ..calibration.schedule import GaitPoint, Schedule

    key = json.dumps(s["schedule"], sort_keys=True)
    if key not in _SCHEDULES:
        _SCHEDULES.clear()
        _SCHEDULES[key] = Schedule.from_dict(s["schedule"], "the sweep's schedule")
    sched = _SCHEDULES[key]
    point = GaitPoint(s["pattern"], values["alpha"], values["omega"], values["beta"])
    sc = sched.coefficients(point, warn=False)
    own = _params(s["model"], values)
    # the point's offset is constant: the schedule's c_t at phi_0 / alpha
    params = sc.params_at(values["offset"] / values["alpha"]).replace(
        mass=own.mass, link_length=own.link_length, current=own.current)
    k = sc.amplitude_map
    gait = Gait(s["pattern"], k * values["alpha"], values["omega"], values["beta"],
                k * values["offset"])
    inside = not sched.check_envelope(point, n_links=values["n_links"], kp=values["kp"],
                                      kd=values["kd"], warn=False)
    return params, gait, {"amplitude_map": k, "power_factor": sc.power_factor,
                          "inside_envelope": inside}


def nan_metrics() -> dict:
    """Every metric NaN (``steady_state`` False): the metrics of a failed point."""
    return {k: (False if k == "steady_state" else math.nan) for k in METRICS}


def trajectory_metrics(traj, period: float, average_periods: int, robot_mass: float,
                       steady_tol: float) -> dict:
    """The metrics of a trajectory sampled on a whole number of gait periods.

    Args:
        traj: the simulated :class:`~snakeocp.trajectory.Trajectory`.
        period: the gait period T [s].
        average_periods: the window is the last ``average_periods`` periods.
        robot_mass: N times the link mass [kg] (for ``specific_cost_of_transport``).
        steady_tol: ``steady_state`` is ``steady_change <= steady_tol``.
    """
    tf = traj.t[-1]
    window = (tf - average_periods * period, tf)
    out = metrics.window_metrics(traj, window)
    v, p_abs = out["mean_forward_velocity"], out["mean_absolute_power"]
    change = metrics.steady_change(traj, period)
    out.update(
        specific_cost_of_transport=metrics.specific_cost_of_transport(p_abs, v, robot_mass),
        turning_rate=metrics.turning_rate(traj, period, average_periods),
        steady_change=change, steady_state=bool(change <= steady_tol),
        max_abs_actuator=metrics.max_abs_actuator(traj, window))
    return {k: out[k] for k in METRICS}


def evaluate_point(settings: dict) -> dict:
    """Metrics of one point from :meth:`SweepSpec.settings`; never raises.

    Args:
        settings: the plain-data settings of the point, ``spec.settings(index)``.

    Returns ``{"index", "status" ("ok" | "failed"), "reason", <metrics>,
    "simulated_time", "wall_time"}``.
    """
    with _LOCK:
        return _evaluate(settings)


def _run(model, gait, ctrl, params, timepts, s: dict):
    """``(trajectory or reduced samples, why it failed or "")`` of one point:
    compiled and under the acceleration PD, the body states of the reduced closed
    loop (:mod:`.reduced`); otherwise :func:`~snakeocp.simulate.simulate`."""
    if reduced.applies(model, ctrl.kind):
        p = model.params_vector(params)
        tol = reduced.TOLERANCE_FACTOR
        samples, error = reduced.simulate_body(model, gait, ctrl, p, float(timepts[-1]),
                                               len(timepts) - 1, tol * s["rtol"],
                                               tol * s["atol"])
        if not error:
            return samples, ""
        t = samples.t
        return samples, (f"integrator dop853 (reduced closed loop) failed between t = "
                         f"{t[-1]:.6g} s and t = {timepts[min(len(t), len(timepts) - 1)]:.6g} "
                         f"s (offset phi_0 = {float(gait.offset(0.0)):g}): "
                         f"{explain_failure(RuntimeError(error), reduced.MAX_STEPS)}; "
                         "the samples before are kept")
    traj = simulate(model, gait, ctrl, timepts=timepts, params=params, solver=s["solver"],
                    rtol=s["rtol"], atol=s["atol"], raise_on_failure=False)
    return traj, ("" if traj.success else traj.message)


def _evaluate(s: dict) -> dict:
    wall0 = time.perf_counter()
    values = s["values"]
    out = {"index": s["index"], "status": "ok", "reason": "", **nan_metrics(),
           "simulated_time": 0.0}
    try:
        model = get_model(s["model"], values["n_links"], s["options"])
        if s.get("schedule") is not None:
            params, gait, extra = _scheduled(s, values)
        else:
            params, extra = _params(s["model"], values), None
            gait = Gait(s["pattern"], values["alpha"], values["omega"], values["beta"],
                        values["offset"])
        ctrl = JointPD(values["kp"], values["kd"], s["controller"])
        period = gait.period
        n_samples = int(round(s["periods"] * s["samples_per_period"]))
        timepts = np.linspace(0.0, s["periods"] * period, n_samples + 1)
        traj, why = _run(model, gait, ctrl, params, timepts, s)
        out["simulated_time"] = float(traj.t[-1] - traj.t[0])
        if why:
            out["status"], out["reason"] = "failed", why
        elif not (np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.u))):
            out["status"] = "failed"
            out["reason"] = "the state or actuator values became non-finite"
        else:
            robot_mass = values["n_links"] * values["mass"]
            out.update(trajectory_metrics(traj, period, s["average_periods"], robot_mass,
                                          s["steady_tol"]))
            if extra is not None:          # the powers in complex-model watts
                for k in _POWER_METRICS:
                    out[k] = extra["power_factor"] * out[k]
                out.update(extra)
    except Exception as err:        # a point never stops the sweep: say why it failed
        out["status"] = "failed"
        lines = str(err).strip().splitlines()
        out["reason"] = f"{type(err).__name__}: {lines[-1] if lines else ''}"
    out["wall_time"] = time.perf_counter() - wall0
    return out
