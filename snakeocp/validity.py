"""The validity envelope: warn when a run leaves the range its model was derived for.

Two ranges, and a run is checked against one of them:

* **the model's own range**, declared by the model (its
  :class:`~snakeocp.models.layout.JointLayout`): the control-oriented model rests on
  the small link angles of Assumption 1, valid for ``|theta_i| < 20 deg``
  (Remark 3). Its link angles are measured from the state the way the model's
  derivation takes them, ``theta_i = (phi_{i-1} + phi_i) / (2 l)`` (eq. (22),
  ``JointLayout.link_angles``), relative to the heading. The complex model makes
  no small-angle assumption; for every model a joint coordinate beyond the
  layout's ``limit`` (90 deg, one link length) is flagged as well;
* **the envelope of a calibrated gait schedule** (``snakeocp calibrate
  --schedule``): when a run uses such a file, its envelope (alpha, omega, beta of
  the complex-model gait, and N, k_p, k_d) takes precedence over the model's own
  range, since the schedule was fitted and validated there.

Each finding is an :class:`EnvelopeWarning` carrying the quantity, its value,
the range and its unit; :meth:`EnvelopeWarning.as_dict` is the form every
command's JSON lists under ``warnings``:
``{"quantity": str or null, "value": float or null, "range": [lo, hi] or null,
"unit": str, "message": str}`` (a warning that names no quantity has nulls).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["EnvelopeWarning", "check_motion", "check_trajectory", "check_gait",
           "check_schedule", "issue", "gait_motion", "worst_of"]


class EnvelopeWarning(UserWarning):
    """A run outside the range its model was derived for, or outside a calibrated
    file's envelope.

    Args:
        message: the sentence a person reads (names the quantity, value and range).
        quantity: the quantity's name (``"link_angle"``, ``"alpha"``, ...), or None.
        value: its value in ``unit``, or None.
        range: ``(lo, hi)`` of the valid range in ``unit``, or None.
        unit: the unit of ``value`` and ``range``.
    """

    def __init__(self, message: str, quantity: str | None = None, value: float | None = None,
                 range: tuple[float, float] | None = None, unit: str = ""):
        super().__init__(message)
        self.message = str(message)
        self.quantity = quantity
        self.value = None if value is None else float(value)
        self.range = None if range is None else (float(range[0]), float(range[1]))
        self.unit = unit

    def __str__(self) -> str:
        return self.message

    def as_dict(self) -> dict:
        """``{quantity, value, range, unit, message}`` (JSON-ready)."""
        return {"quantity": self.quantity, "value": self.value,
                "range": None if self.range is None else list(self.range),
                "unit": self.unit, "message": self.message}


def _param(params, names, name: str):
    if isinstance(params, dict):
        return float(params[name]) if name in params else None
    if hasattr(params, name):
        return float(getattr(params, name))
    if names is not None and name in names:
        return float(np.asarray(params, dtype=float)[list(names).index(name)])
    return None


def check_motion(model, phi, params, *, t=None, what: str = "the run") -> list[EnvelopeWarning]:
    """The model's own range checked along joint coordinates ``phi``.

    Args:
        model: the :class:`~snakeocp.models.Model` (what its joint layout declares).
        phi: joint coordinates in the model's joint unit, shape (K, N-1).
        params: the coefficients (a parameter dataclass, a dict by name, or the
            numeric vector in the order of ``model.param_names``).
        t: the sample times [s] of ``phi`` (for the message), or None.
        what: what the motion is, for the message (``"the run"``, ``"the gait"``).
    """
    joint = model.joint
    phi = np.atleast_2d(np.asarray(phi, dtype=float))
    if phi.size == 0:
        return []
    names = getattr(model, "param_names", None)
    found = []
    length = _param(params, names, "link_length")
    if joint.link_angle_limit is not None and length is not None:
        theta = np.abs(joint.link_angles(phi, length))
        k, i = np.unravel_index(int(np.nanargmax(theta)), theta.shape)
        peak, lim = math.degrees(theta[k, i]), math.degrees(joint.link_angle_limit)
        if peak > lim:
            when = f" at t = {float(t[k]):.4g} s" if t is not None else ""
            found.append(EnvelopeWarning(
                f"link angle |theta_{i + 1}| = {peak:.4g} deg in {what}{when} lies outside "
                f"the {model.name} model's range |theta_i| < {lim:g} deg (small angles, "
                f"Assumption 1; theta_i = (phi_(i-1) + phi_i) / (2 l)): its results there "
                f"are an extrapolation", "link_angle", peak, (-lim, lim), "deg"))
    scale = 1.0 if joint.scale_param is None else _param(params, names, joint.scale_param)
    if scale is not None:
        lim = joint.limit * scale
        peak = float(np.nanmax(np.abs(phi)))
        if peak > lim:
            conv = math.degrees if joint.is_angle else float
            unit = "deg" if joint.is_angle else joint.unit
            found.append(EnvelopeWarning(
                f"joint coordinate |phi| = {conv(peak):.4g} {unit} in {what} lies beyond the "
                f"{model.name} model's meaningful range |phi| <= {conv(lim):.4g} {unit}",
                "joint_coordinate", conv(peak), (-conv(lim), conv(lim)), unit))
    return found


def check_trajectory(model, traj, *, schedule=None, point=None, n_links=None, kp=None,
                     kd=None) -> list[EnvelopeWarning]:
    """The findings for a simulated trajectory: the schedule's envelope when a gait
    schedule is in use (it takes precedence), else the model's own range along
    the trajectory's joint coordinates.

    Args:
        model: the model that was simulated.
        traj: the :class:`~snakeocp.trajectory.Trajectory`.
        schedule: the gait schedule in use, or None.
        point: the complex-model gait the schedule was evaluated at (with ``schedule``).
        n_links: N of the run (with ``schedule``).
        kp: k_p of the run (with ``schedule``).
        kd: k_d of the run (with ``schedule``).
    """
    if schedule is not None:
        return check_schedule(schedule, point, n_links=n_links, kp=kp, kd=kd)
    return check_motion(model, traj.joint_coordinates, traj.params, t=traj.t)


def gait_motion(gait, n_links: int, samples: int = 64) -> np.ndarray:
    """The reference joint motion of ``gait`` over one period, for every offset
    value its schedule takes: shape (K, N-1).

    Args:
        gait: the :class:`~snakeocp.gaits.Gait`.
        n_links: N.
        samples: samples per period and offset value.
    """
    t = np.linspace(0.0, gait.period, samples, endpoint=False)
    offsets = {gait.offset.base, *(v for _, _, v in gait.offset.intervals)}
    return np.vstack([gait.reference(t, n_links, offset=v)[0] for v in sorted(offsets)])


def check_gait(model, gait, params, *, schedule=None, point=None, kp=None,
               kd=None) -> list[EnvelopeWarning]:
    """The findings for a gait (its reference joint motion, which the joint PD
    follows): the schedule's envelope when one is in use, else the model's range.

    Args:
        model: the model the gait is run on.
        gait: the :class:`~snakeocp.gaits.Gait` (in the model's joint unit).
        params: the coefficients (dataclass or numeric vector).
        schedule: the gait schedule in use, or None.
        point: the complex-model gait the schedule was evaluated at (with ``schedule``).
        kp: k_p of the run (with ``schedule``).
        kd: k_d of the run (with ``schedule``).
    """
    if schedule is not None:
        return check_schedule(schedule, point, n_links=model.n_links, kp=kp, kd=kd)
    return check_motion(model, gait_motion(gait, model.n_links), params, what="the gait")


def check_schedule(schedule, point, *, n_links=None, kp=None, kd=None) -> list[EnvelopeWarning]:
    """The findings of a gait schedule's envelope at ``point``: the gait's alpha,
    omega and beta against the envelope's ranges for its pattern, and N, k_p,
    k_d against the calibration's fixed values.

    Args:
        schedule: the :class:`~snakeocp.calibration.schedule.Schedule` (its
            ``envelope`` ``{pattern: {param: (lo, hi)}}`` in degrees and ``fixed``).
        point: the complex-model gait (:class:`~snakeocp.calibration.schedule.GaitPoint`).
        n_links: N of the run, when known.
        kp: k_p of the run, when known.
        kd: k_d of the run, when known.
    """
    found, env = [], schedule.envelope[point.pattern]
    units = {"alpha": "deg", "omega": "deg/s", "beta": "deg"}
    tail = ": the calibrated model is validated inside the envelope only"
    for name, val in point.degrees.items():
        lo, hi = env[name]
        if not (lo - 1e-9 <= val <= hi + 1e-9):
            found.append(EnvelopeWarning(
                f"{name} = {val:.4g} {units[name]} lies outside the calibration envelope "
                f"[{lo:g}, {hi:g}] {units[name]} ({point.pattern}){tail}",
                name, val, (lo, hi), units[name]))
    for name, val in (("n_links", n_links), ("kp", kp), ("kd", kd)):
        if val is not None and float(val) != float(schedule.fixed[name]):
            ref = float(schedule.fixed[name])
            found.append(EnvelopeWarning(
                f"{name} = {val:g} differs from the calibration's {ref:g}{tail}",
                name, float(val), (ref, ref), ""))
    return found


def worst_of(findings, n_total: int, what: str = "points") -> list[EnvelopeWarning]:
    """One finding per quantity out of many runs (a sweep's points): the one with
    the largest ``|value|``, its message prefixed with how many runs had one.

    Args:
        findings: one list of :class:`EnvelopeWarning` per run.
        n_total: the number of runs.
        what: what a run is, for the message.
    """
    worst: dict = {}
    count: dict = {}
    for run in findings:
        for w in run:
            count[w.quantity] = count.get(w.quantity, 0) + 1
            if w.quantity not in worst or abs(w.value or 0.0) > abs(worst[w.quantity].value or 0.0):
                worst[w.quantity] = w
    return [EnvelopeWarning(f"{count[q]} of {n_total} {what}: the largest: {w.message}",
                            w.quantity, w.value, w.range, w.unit) for q, w in worst.items()]


def issue(findings, stacklevel: int = 2) -> list[EnvelopeWarning]:
    """Issue each finding as a Python warning (category :class:`EnvelopeWarning`);
    returns them.

    Args:
        findings: the :class:`EnvelopeWarning` instances.
        stacklevel: passed to :func:`warnings.warn`.
    """
    for w in findings:
        warnings.warn(w, stacklevel=stacklevel + 1)
    return list(findings)
