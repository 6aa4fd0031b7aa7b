"""Path following: the outer closed loop integrated along a path, with waypoint
switching as events that split the integration.

The run integrates :func:`snakeocp.closedloop.outer.outer_segment_integrator`
in chunks of output samples. After each chunk the switching function ::

    s(t) = |p(t) - P_{k+1}| - R              (circle of acceptance)

is checked at the samples; at its first sign change the crossing is located
by regula falsi on a one-step integration from the sample before, the
integration is cut there (an extra sample at the event), the law's segment
parameters switch to segment ``k + 1`` and the integration restarts from the
event state. Reaching the last waypoint is recorded the same way; the robot
then follows the last segment's line onward.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..batch import batch_function
from ..closedloop.outer import (outer_integrator_inputs, outer_loop_functions,
                                outer_segment_integrator)
from ..gaits import Gait, JointPD, gait_parameter_vector
from ..models.base import Model
from ..simulate import explain_failure
from ..status import RAISE_ON_FAILURE, SolveFailure, Status, check_result
from ..trajectory import Trajectory
from .paths import Path
from .result import PathFollowingResult, law_settings

__all__ = ["follow_path", "PathFollowingError", "start_state", "check_headway"]


class PathFollowingError(SolveFailure):
    """The integrator failed during path following; ``result`` holds what was computed."""


def start_state(model: Model, position=(0.0, 0.0), heading: float = 0.0) -> np.ndarray:
    """The robot at rest and straight, CM at ``position``, heading ``heading``.

    Args:
        model: the model (its planar layout places the robot).
        position: CM position [m].
        heading: heading [rad] (mean link angle for the complex model).
    """
    return np.array(model.lift(np.zeros(model.n_reduced), heading, position)).ravel()


def check_headway(speed: float, current, path: Path) -> list[str]:
    """Warnings about a current that the robot, swimming at ``speed`` through the
    water, cannot or can barely cross; raises ValueError when no heading gives it
    headway along a segment.

    Over ground, holding the path needs ``|V_n| < U`` (the current's normal
    component) and then gives the speed ``V_t + sqrt(U^2 - V_n^2)`` along it.

    Args:
        speed: U, the robot's forward speed through the water [m/s].
        current: ``(V_x, V_y)`` [m/s].
        path: the path.
    """
    vx, vy = (float(c) for c in current)
    notes = []
    for k in range(path.n_segments):
        g = path.angle(k)
        vt = vx * math.cos(g) + vy * math.sin(g)
        vn = -vx * math.sin(g) + vy * math.cos(g)
        if abs(vn) >= speed:
            raise ValueError(
                f"the current ({vx:g}, {vy:g}) m/s is too strong to hold segment {k}: its "
                f"component across the path, {abs(vn):.4g} m/s, is at least the robot's "
                f"speed through the water, {speed:.4g} m/s")
        ground = vt + math.sqrt(speed**2 - vn**2)
        if ground <= 0:
            raise ValueError(
                f"the current ({vx:g}, {vy:g}) m/s is too strong: on segment {k} the robot "
                f"(speed through the water {speed:.4g} m/s) would make no headway, its "
                f"speed over ground along the path being {ground:.4g} m/s")
        if ground < 0.25 * speed:
            notes.append(f"segment {k}: the current leaves a speed over ground along the "
                         f"path of only {ground:.4g} m/s (through the water "
                         f"{speed:.4g} m/s)")
    return notes


def follow_path(model: Model, gait: Gait, law, path: Path | None = None,
                controller: JointPD | None = None, *, t_final: float, dt: float = 0.05,
                start_position=(0.0, 0.0), start_heading: float = 0.0, x0=None,
                params=None, rtol: float = 1e-8, atol: float = 1e-8,
                max_steps: int = 200000, chunk: int = 200, progress=None,
                raise_on_failure: bool = RAISE_ON_FAILURE) -> PathFollowingResult:
    """Follow ``path`` with ``gait`` whose offset is set by the outer ``law``.

    Args:
        model: the model (with ``current=True`` its coefficients' current acts).
        gait: the gait; its offset is replaced by the law's.
        law: an outer law (:class:`~snakeocp.guidance.LineOfSight` or your own, see
            :mod:`snakeocp.closedloop.outer`).
        path: the path (default the x axis, :meth:`Path.straight`).
        controller: the joint PD (default k_p = 200, k_d = 50, eq. (41)).
        t_final: horizon [s], > 0.
        dt: output spacing [s].
        start_position: CM position at t = 0 [m] (robot at rest and straight).
        start_heading: heading at t = 0 [rad].
        x0: a full initial state instead (overrides the two above).
        params: coefficients (None: the model's preset).
        rtol, atol: IDAS tolerances.
        max_steps: most steps per output interval.
        chunk: output samples per integrator call (events are checked after each).
        progress: called as ``progress(t_reached, t_final)``.
        raise_on_failure: raise :class:`PathFollowingError` when the integrator
            fails instead of returning the truncated result.
    """
    controller = controller or JointPD()
    path = path or Path.straight()
    if not (math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be > 0 s, got {t_final!r}")
    if not (math.isfinite(dt) and 0 < dt <= t_final):
        raise ValueError(f"dt must be in (0, t_final] s, got {dt!r}")
    p = model.params_vector(params)
    x = start_state(model, start_position, start_heading) if x0 is None else \
        np.asarray(x0, dtype=float).ravel()
    if x.size != model.n_x:
        raise ValueError(f"x0 must have {model.n_x} entries, got {x.size}")
    _check_current(model, law, path, p)
    y = np.concatenate([x, np.zeros(len(law.state_names))])
    g = gait_parameter_vector(gait, controller, model.n_links, 0.0)
    run = _EventRun(model, law, controller.kind, path, g, p, rtol, atol, max_steps)
    n_out = int(round(t_final / dt))
    t_grid = np.linspace(0.0, n_out * dt, n_out + 1)
    wall = time.perf_counter()
    message = run.integrate(t_grid, y, int(chunk), progress)
    status = Status.INTEGRATOR_FAILED if message else Status.SUCCESS
    result = _make_result(run, model, gait, controller, law, path, p, status, message,
                          time.perf_counter() - wall, dict(rtol=rtol, atol=atol))
    return check_result(result, raise_on_failure, PathFollowingError)


def _check_current(model: Model, law, path: Path, p: np.ndarray) -> None:
    """:func:`check_headway` for a model built with a current and a law that knows
    its design speed (a ValueError when the current is too strong, warnings when
    it is nearly so)."""
    speed = getattr(law, "design_speed", None)
    if not model.options.get("current") or speed is None:
        return
    current = [p[model.param_names.index(n)] for n in ("current_x", "current_y")]
    for note in check_headway(speed, current, path):
        warnings.warn(note, stacklevel=3)


class _EventRun:
    """The chunked integration with waypoint events (see the module docstring)."""

    def __init__(self, model, law, kind, path, g, p, rtol, atol, max_steps):
        self.model, self.law, self.kind, self.path = model, law, kind, path
        self.g, self.p = g, p
        self.tols = (rtol, atol, max_steps)
        self.k = 0
        self.times, self.states, self.segments = [], [], []
        self.waypoint_times = [None] * (0 if path.line else path.n_segments)
        self.i_pos = model.planar.position

    def _F(self, grid, calc_ic=True):
        return outer_segment_integrator(self.model, self.law, self.kind, grid, *self.tols,
                                        calc_ic=calc_ic)

    def _w(self):
        return self.law.parameter_vector(self.path.segment_parameters(self.k))

    def _step(self, y, ta, pts):
        """States at the times ``pts`` (> ta) from ``y`` at ``ta``."""
        tb = pts[-1]
        grid = tuple(np.round((np.asarray(pts) - ta) / (tb - ta), 12))
        args = outer_integrator_inputs(self.model, self.law, self.kind, y, self.g, self._w(),
                                       self.p, ta, tb - ta)
        try:
            return np.array(self._F(grid)(**args)["xf"]).T
        except RuntimeError as err:
            if "IDACalcIC" not in str(err):
                raise
            # IDACalcIC can fail its line search on a z0 that is already consistent
            # to rounding (seen at a waypoint event, and at chunk restarts of the
            # complex model with the heading notch): start it a hair away, and if
            # its line search fails again, integrate without IDACalcIC (z0 then only
            # seeds the first step's Newton iteration; as accurate: the tests)
            z0 = args["z0"]
            args["z0"] = z0 * (1 + 1e-7) + 1e-9
            try:
                return np.array(self._F(grid)(**args)["xf"]).T
            except RuntimeError as again:
                if "IDA_LINESEARCH_FAIL" not in str(again):
                    raise
            args["z0"] = z0
            return np.array(self._F(grid, calc_ic=False)(**args)["xf"]).T

    def _switch_value(self, y):
        if not self.path.switches(self.k) or self.waypoint_times[self.k] is not None:
            return 1.0
        i = self.i_pos
        return self.path.distance_to_next(y[i:i + 2], self.k) - self.path.acceptance_radius

    def _record(self, t, y):
        self.times.append(float(t))
        self.states.append(np.array(y, dtype=float))
        self.segments.append(self.k)

    def integrate(self, t_grid, y, chunk, progress) -> str:
        self._record(t_grid[0], y)
        j, n = 0, t_grid.size - 1
        while j < n:
            pts = t_grid[j + 1:min(j + chunk, n) + 1]
            try:
                y, j = self._chunk(t_grid, j, y, pts)
            except RuntimeError as err:
                return (f"the integrator failed after t = {self.times[-1]:.6g} s: "
                        f"{explain_failure(err, self.tols[2])}")
            if progress is not None:
                progress(float(t_grid[j]), float(t_grid[-1]))
        return ""

    def _chunk(self, t_grid, j, y, pts):
        """Integrate to the samples ``pts`` from ``y`` at ``t_grid[j]``, stopping at
        the first event; returns the state and grid index reached."""
        ys = self._step(y, t_grid[j], pts)
        hit = np.flatnonzero(np.array([self._switch_value(v) for v in ys]) <= 0)
        if hit.size == 0:
            for tt, v in zip(pts, ys):
                self._record(tt, v)
            return ys[-1], j + pts.size
        m = int(hit[0])
        for tt, v in zip(pts[:m], ys[:m]):
            self._record(tt, v)
        ta, ya = (pts[m - 1], ys[m - 1]) if m > 0 else (t_grid[j], y)
        te, ye = self._locate(ta, ya, pts[m])
        self.waypoint_times[self.k] = float(te)
        if self.k + 1 < self.path.n_segments:
            self.k += 1
        self._record(te, ye)
        if pts[m] - te > 1e-9:                  # on to the next output sample
            ye = self._step(ye, te, [pts[m]])[-1]
            self._record(pts[m], ye)
        return ye, j + m + 1

    def _locate(self, ta, ya, tb):
        """The event time in (ta, tb] and the state there (regula falsi, Illinois)."""
        sa = self._switch_value(ya)
        yb = self._step(ya, ta, [tb])[-1]
        sb = self._switch_value(yb)
        lo, hi, ylo = ta, tb, ya
        side = 0
        for _ in range(40):
            tm = hi - sb * (hi - lo) / (sb - sa) if sb != sa else 0.5 * (lo + hi)
            tm = min(max(tm, lo + 1e-12), hi - 1e-12) if hi - lo > 2e-12 else hi
            ym = self._step(ylo, lo, [tm])[-1] if tm > lo else ylo
            sm = self._switch_value(ym)
            if sm <= 0:
                hi, sb, yb = tm, sm, ym
                if side == -1:
                    sa *= 0.5
                side = -1
            else:
                lo, sa, ylo = tm, sm, ym
                if side == 1:
                    sb *= 0.5
                side = 1
            if hi - lo < 1e-9 or abs(sm) < 1e-10:
                break
        return hi, yb


def _make_result(run, model, gait, controller, law, path, p, status, message, wall, extra):
    t = np.array(run.times)
    Y = np.array(run.states)
    seg = np.array(run.segments)
    n_x = model.n_x
    X, Xi = Y[:, :n_x], Y[:, n_x:]
    fns = outer_loop_functions(model, law, controller.kind)
    names = fns["signals"].name_out()
    k_n = t.size
    W = np.array([law.parameter_vector(path.segment_parameters(int(k))) for k in seg]).T
    W = W.reshape(len(law.param_names), k_n)
    batch_u = model.cached(("outer_u_batch", controller.kind, law.structure),
                           lambda: batch_function(fns["u"]))
    batch_sig = model.cached(("outer_signals_batch", controller.kind, law.structure),
                             lambda: batch_function(fns["signals"]))
    args = (t[None, :], Y.T, run.g, W, p)
    U = np.asarray(batch_u(*args, k=k_n)[0]).reshape(model.n_u, k_n).T
    sig = {n: np.asarray(v, dtype=float).reshape(k_n)
           for n, v in zip(names, batch_sig(*args, k=k_n))}
    outs = model.evaluate_outputs(X, U, p)

    gait_used = Gait(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift)
    settings = {"model": model.name, "options": model.options, "gait": gait_used.to_dict(),
                "controller": {"kp": controller.kp, "kd": controller.kd,
                               "kind": controller.kind},
                "params": dict(zip(model.param_names, p.tolist())), "path": path.to_dict(),
                "law": law_settings(law), **extra}
    traj = Trajectory.from_outputs(model, t, X, U, outs, p, solver_stats={"wall_time": wall},
                                   settings=settings, status=status, message=message)
    cte = np.array(sig.get("cross_track_error", np.full(k_n, np.nan)))
    href = np.array(sig.get("heading_reference", np.full(k_n, np.nan)))
    return PathFollowingResult(
        trajectory=traj, path=path, law=law, cross_track_error=cte, heading_reference=href,
        joint_offset=np.array(sig["joint_offset"]), outer_states=Xi.reshape(k_n, -1),
        outer_state_names=tuple(law.state_names), segment=seg,
        waypoint_times=tuple(run.waypoint_times), period=gait.period, settings=settings,
        status=status, message=message)


