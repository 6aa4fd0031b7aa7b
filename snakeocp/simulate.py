"""Closed-loop simulation of either model with IDAS, CVODES or DOP853.

The default solver ``"auto"`` is the compiled DOP853 where compiled code can run
(compilation on and a C compiler found), else IDAS; each solver has its own
default tolerances (:data:`DEFAULT_TOLERANCES`), and the solver and tolerances
that ran are in the trajectory's ``settings``.

The horizon is split at the switching times of the offset schedule so that no
step straddles a discontinuity. Each segment ``[t_a, t_b]`` is integrated in
normalised time ``tau = (t - t_a)/(t_b - t_a)`` with ``t_a``, ``t_b - t_a``, the
gait, the controller gains and the model coefficients as integrator
*parameters*: the integrator is built once per model, controller kind, solver,
tolerances and normalised output grid, and reused for any gait, offset or
coefficients.

The closed loop itself (the IDAS DAE and the explicit CVODES form) is built in
:mod:`snakeocp.closedloop`.
"""

from __future__ import annotations

import math
import re
import time
from typing import Callable

import numpy as np

from .compiled import NativeIntegrator, NativeSolverUnavailable, compiler, enabled
from .closedloop import (SOLVERS, closed_loop_functions, integrator_inputs,
                         segment_integrator)
from .gaits import Gait, JointPD, gait_parameter_vector
from .models.base import Model
from .status import (RAISE_ON_FAILURE, SolveFailure, SolveInterrupted, Status, check_result,
                     watch_interrupts)
from .sampling import SampleValues
from .trajectory import Trajectory
from .units import trajectory_units

# closed_loop_functions lives in snakeocp.closedloop; re-exported for old callers
__all__ = ["simulate", "SimulationError", "SimulationInterrupted", "closed_loop_functions",
           "explain_failure", "DEFAULT_TOLERANCES", "SIMULATE_SOLVERS", "resolve_solver"]

#: the solvers :func:`simulate` takes: ``"auto"`` and those of :mod:`snakeocp.closedloop`
SIMULATE_SOLVERS = ("auto",) + tuple(SOLVERS)

#: ``(rtol, atol)`` each solver runs at when none are given. DOP853's 1e-5 is chosen
#: for accuracy, not speed: on Fig. 5 and Fig. 6 (both models, 4001 samples), the
#: largest error of any state at any sample against IDAS at 1e-11 is at most that of
#: IDAS at 1e-8 (docs/guide.md, "Choosing the solver", has the measured errors).
DEFAULT_TOLERANCES = {"idas": (1e-8, 1e-8), "cvodes": (1e-8, 1e-8), "dop853": (1e-5, 1e-5)}


def resolve_solver(solver: str = "auto") -> str:
    """The solver that ``solver`` stands for in this process: ``"auto"`` is
    ``"dop853"`` where compiled code can run (compilation on, a C compiler found),
    else ``"idas"``; any other name is itself. (Should DOP853's library fail to
    build, :func:`simulate` still falls back to IDAS.)

    Args:
        solver: ``"auto"``, ``"idas"``, ``"cvodes"`` or ``"dop853"``.
    """
    if solver not in SIMULATE_SOLVERS:
        raise ValueError(f"solver must be one of {SIMULATE_SOLVERS}, got {solver!r}")
    if solver != "auto":
        return solver
    return "dop853" if enabled() and compiler() is not None else "idas"


class SimulationError(SolveFailure):
    """The integrator failed; ``trajectory`` (also ``result``) holds what was
    computed before.

    Args:
        message: what failed, where and why.
        trajectory: the truncated trajectory (``status`` INTEGRATOR_FAILED).
    """

    def __init__(self, message: str, trajectory: Trajectory | None = None):
        super().__init__(message, trajectory)

    @property
    def trajectory(self) -> Trajectory | None:
        return self.result


class SimulationInterrupted(SolveInterrupted):
    """Ctrl-C stopped :func:`simulate`; ``trajectory`` (also ``result``) holds the
    samples reached, with ``status`` INTERRUPTED. A :class:`KeyboardInterrupt`.

    Args:
        message: when it was interrupted and what was kept.
        trajectory: the truncated trajectory.
    """

    def __init__(self, message: str, trajectory: Trajectory | None = None):
        super().__init__(message, trajectory)

    @property
    def trajectory(self) -> Trajectory | None:
        return self.result


_FAILURE_WORDS = {
    "TOO_MUCH_WORK": "it took more than max_steps = {max_steps} steps within one output "
                     "interval (the motion may be too fast or stiff for the tolerances; "
                     "raise max_steps or loosen rtol/atol)",
    "ERR_FAIL": "the local error test failed repeatedly and the step size collapsed "
                "(a singular mass matrix, a blow-up or a discontinuity?)",
    "CONV_FAIL": "the Newton iteration of the implicit solver failed to converge repeatedly",
    "TOO_CLOSE": "the output interval is too short for the integrator",
    "IC_FAIL": "no consistent initial accelerations and actuator values could be found",
    "LSETUP_FAIL": "the linear solver could not factorise the iteration matrix",
    "RES_FAIL": "the model's equations could not be evaluated (a NaN or inf: the state "
                "or a coefficient has blown up)",
    "RHSFUNC_FAIL": "the model's equations could not be evaluated (a NaN or inf: the "
                    "state or a coefficient has blown up)",
    "REP_RES_ERR": "the model's equations kept giving NaN or inf (a coefficient or the "
                   "state is out of range)",
}


def explain_failure(err: Exception, max_steps: int) -> str:
    """Why an integrator stopped, in words (from the failure code in its message).

    Args:
        err: the integrator's exception.
        max_steps: the step limit it ran under (quoted for ``TOO_MUCH_WORK``).
    """
    text = str(err)
    for code, words in _FAILURE_WORDS.items():
        if code in text:
            return words.format(max_steps=max_steps)
    found = re.search(r'returned "([A-Z_]+)"', text)
    if found:
        return f"the integrator stopped with {found.group(1)}"
    return text.strip().splitlines()[-1]


def _validate_timepts(timepts) -> np.ndarray:
    try:
        t = np.asarray(timepts, dtype=float).ravel()
    except (TypeError, ValueError):
        raise TypeError(f"timepts must be an increasing sequence of times [s], got "
                        f"{timepts!r}") from None
    if t.size < 2:
        raise ValueError("timepts must hold at least two times")
    if not np.all(np.isfinite(t)):
        raise ValueError("timepts must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("timepts must be strictly increasing")
    return t


def simulate(model: Model, gait: Gait, controller: JointPD | None = None, *,
             timepts, x0=None, params=None, solver: str = "auto", rtol: float | None = None,
             atol: float | None = None, max_steps: int = 200000,
             progress: Callable[[float, float], None] | None = None,
             raise_on_failure: bool = RAISE_ON_FAILURE) -> Trajectory:
    """Simulate ``model`` following ``gait`` under ``controller`` on ``timepts``.

    Args:
        model: a :class:`~snakeocp.models.Model`.
        gait: the joint reference, :class:`~snakeocp.gaits.Gait`.
        controller: :class:`~snakeocp.gaits.JointPD` (default: eq. (41) with the
            paper's gains k_p = 200, k_d = 50).
        timepts: output times [s], strictly increasing; the run starts at
            ``timepts[0]``.
        x0: initial state (default zero, as in the paper).
        params: model coefficients: None (the model's preset), a params dataclass
            or a vector in ``model.param_names`` order.
        solver: ``"auto"`` (default): ``"dop853"`` where compiled code can run,
            else ``"idas"`` (:func:`resolve_solver`; on CasADi's virtual machine,
            ``--no-compile`` or without a C compiler exactly IDAS at 1e-8);
            ``"idas"`` (the DAE), ``"cvodes"`` (the explicit ODE) or
            ``"dop853"``: the explicit ODE and an explicit Runge-Kutta pair of
            orders 8 and 5(3) with dense output, both compiled C and run without
            CasADi (:mod:`snakeocp.compiled.native`); 3-6x faster than compiled
            IDAS at equal accuracy, and more accurate at the same ``rtol``
            (steps are taken on the error of the states, not of an index-1
            DAE). It needs a C compiler and compilation on (a ValueError,
            :class:`~snakeocp.compiled.NativeSolverUnavailable`, says why not).
        rtol, atol: integrator tolerances (rtol in (0, 1), atol in [1e-20, 1));
            None: the solver's own (:data:`DEFAULT_TOLERANCES`: 1e-8 for IDAS and
            CVODES, 1e-5 for DOP853, as accurate on the paper's runs). Given, they
            apply to whichever solver runs.
        max_steps: most integrator steps per output interval (>= 1).
        progress: called as ``progress(t_reached, t_final)`` after each segment.
        raise_on_failure: when the integrator fails, raise :class:`SimulationError`
            (default :data:`snakeocp.status.RAISE_ON_FAILURE`; its ``trajectory``
            holds the samples computed before the failure) instead of returning
            that truncated trajectory with ``status``
            :attr:`~snakeocp.status.Status.INTEGRATOR_FAILED` and a ``message``
            that says what went wrong.

    Returns:
        A :class:`~snakeocp.trajectory.Trajectory` with ``status`` and ``message``.

    Raises:
        SimulationError: the integrator failed (with ``raise_on_failure``).
        SimulationInterrupted: Ctrl-C (SIGINT) arrived; raised whatever
            ``raise_on_failure`` says, within a fraction of a second of the signal.
            A :class:`KeyboardInterrupt` whose ``trajectory`` holds the samples
            reached (``status`` :attr:`~snakeocp.status.Status.INTERRUPTED`),
            for a caller that saves them.
    """
    controller = controller or JointPD()
    _check_arguments(model, gait, controller, solver, rtol, atol, max_steps, progress)
    t_all = _validate_timepts(timepts)
    p = model.params_vector(params)
    try:
        x = np.zeros(model.n_x) if x0 is None else np.asarray(x0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise TypeError(f"x0 must be a vector of {model.n_x} numbers, got {x0!r}") from None
    if x.size != model.n_x:
        raise ValueError(f"x0 must have {model.n_x} entries ({model.name} model), got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x0 must be finite")

    run = _Run(model, controller, solver, (rtol, atol), max_steps, p,
               SampleValues(model, gait, controller, p))
    t_out, x_out, stats, status, message = run.integrate(gait, t_all, x, progress)
    traj = _make_trajectory(model, gait, controller, t_out, x_out, p, stats, status,
                            message, dict(solver=run.solver, rtol=run.rtol, atol=run.atol),
                            run.samples.values(t_out, x_out))
    if status is Status.INTERRUPTED:
        raise SimulationInterrupted(message, traj)
    return check_result(traj, raise_on_failure, SimulationError)


#: the smallest absolute tolerance taken: below it IDAS's error weights overflow and
#: a run crawls for ever (atol = 1e-200 made no progress in 60 s)
MIN_ATOL = 1e-20


def _check_arguments(model, gait, controller, solver, rtol, atol, max_steps,
                     progress=None) -> None:
    """TypeError/ValueError naming the argument of :func:`simulate` that is wrong."""
    for name, value, kind in (("model", model, Model), ("gait", gait, Gait),
                              ("controller", controller, JointPD)):
        if not isinstance(value, kind):
            hint = (" (build one with snakeocp.make_model)" if name == "model" else "")
            raise TypeError(f"{name} must be a {kind.__name__}, got "
                            f"{type(value).__name__} {value!r}{hint}")
    if solver not in SIMULATE_SOLVERS:
        raise ValueError(f"solver must be one of {SIMULATE_SOLVERS}, got {solver!r}")
    for name, tol, low in (("rtol", rtol, 0.0), ("atol", atol, MIN_ATOL)):
        if tol is None:                 # the solver's own
            continue
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)):
            raise TypeError(f"{name} must be a number, got {tol!r}")
        inside = (0 < tol < 1) if low == 0 else (low <= tol < 1)
        if not (math.isfinite(tol) and inside):
            bracket = "(0, 1)" if low == 0 else f"[{low:g}, 1)"
            raise ValueError(f"{name} must be in {bracket}, got {tol!r}")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable as progress(t_reached, t_final), got "
                        f"{type(progress).__name__} {progress!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
        raise TypeError(f"max_steps must be an integer, got {max_steps!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")


class _Run:
    """One simulation: the integrators of a model, controller, solver and
    tolerances, run segment by segment over the offset schedule.

    Each segment's integrator writes its output samples into arrays of ours as
    it reaches them (:func:`_evaluate_into`), so when it stops early (a failure,
    or Ctrl-C, which CasADi reports as a failed residual) the samples reached so
    far are kept without integrating anything again.
    """

    def __init__(self, model, controller, solver, tolerances, max_steps, p,
                 samples: SampleValues):
        self.model, self.controller, self.max_steps, self.p = model, controller, max_steps, p
        self.samples, self.last = samples, False
        self.auto, self.tolerances = solver == "auto", tolerances
        self.use(resolve_solver(solver))

    def use(self, solver: str) -> None:
        """Run ``solver``, at the tolerances given or else at its own."""
        self.solver = solver
        own = DEFAULT_TOLERANCES[solver]
        self.rtol, self.atol = (own[i] if tol is None else tol
                                for i, tol in enumerate(self.tolerances))

    def integrator(self, grid, first: bool):
        """The segment integrator on ``grid``; "auto" falls back to IDAS when
        DOP853's library cannot be built (only before the first segment)."""
        def build():
            return segment_integrator(self.model, self.controller.kind, self.solver, grid,
                                      self.rtol, self.atol, self.max_steps)
        try:
            return build()
        except NativeSolverUnavailable:
            if not (self.auto and first and self.solver == "dop853"):
                raise
        self.use("idas")
        return build()

    def integrate(self, gait, t_all, x, progress):
        """Returns ``(t, x, stats, status, message)``; ``message`` is empty on success."""
        t0, tf = t_all[0], t_all[-1]
        times, states = [np.array([t0])], [x.copy()[None, :]]    # one block per segment
        self.samples.add(times[0], states[0])
        stats: dict = {"segments": 0, "wall_time": 0.0}
        status, message = Status.SUCCESS, ""
        wall0 = time.perf_counter()
        segments = list(gait.offset.segments(t0, tf))
        with watch_interrupts() as interrupt:
            try:
                for i, (ta, tb, phi0) in enumerate(segments):
                    self.last = i == len(segments) - 1
                    status, message, x = self.segment(gait, t_all, x, ta, tb, phi0, times,
                                                      states, stats, interrupt)
                    if not status.ok:
                        break
                    if progress is not None:
                        progress(tb, tf)
            except KeyboardInterrupt:
                status = Status.INTERRUPTED
        k = min(len(times), len(states))      # an interrupt between two appends
        t_out, x_out = np.concatenate(times[:k]), np.concatenate(states[:k])
        if status is Status.INTERRUPTED:
            message = (f"interrupted by the user at t = {t_out[-1]:.6g} s of "
                       f"[{t0:.6g}, {tf:.6g}] s; the {t_out.size} samples reached are kept")
        stats["wall_time"] = time.perf_counter() - wall0
        return t_out, x_out, stats, status, message

    def segment(self, gait, t_all, x, ta, tb, phi0, times, states, stats, interrupt):
        """Integrate ``[ta, tb]`` from ``x``, appending the output samples reached (one
        block of times, one of states); returns ``(status, message, x_end)``, ``x_end``
        the last state reached."""
        model, controller = self.model, self.controller
        g = gait_parameter_vector(gait, controller, model.n_links, phi0)
        inside = t_all[(t_all > ta + 1e-12) & (t_all < tb - 1e-12)]
        pts = np.concatenate([inside, [tb]])
        grid = tuple(np.round((pts - ta) / (tb - ta), 12))
        keep = np.ones(pts.size, dtype=bool)    # the points inside are output times,
        keep[-1] = bool(np.any(t_all == tb))    # the segment end may not be one
        F = self.integrator(grid, first=stats["segments"] == 0)
        args = integrator_inputs(model, controller, self.solver, x, g, self.p, ta, tb - ta)
        xs, error, run_stats = _evaluate_into(F, args, model.n_x, len(pts), self.samples)
        reached = len(xs)
        times.append(pts[:reached][keep[:reached]])
        states.append(xs[keep[:reached]])
        # evaluated meanwhile where the next segment integrates without Python's lock
        self.samples.add(times[-1], states[-1], background=(
            isinstance(F, NativeIntegrator) and not self.last and error is None))
        x_end = xs[-1] if reached else x
        for k, val in run_stats.items():
            if isinstance(val, (int, float)) and not isinstance(val, bool) and k.startswith("n"):
                stats[k] = stats.get(k, 0) + val
        if error is None:
            stats["segments"] += 1
            return Status.SUCCESS, "", x_end
        if interrupt.fired:
            return Status.INTERRUPTED, "", x_end
        t_from = pts[reached - 1] if reached else ta
        return Status.INTEGRATOR_FAILED, (
            f"integrator {self.solver} failed between t = {t_from:.6g} s and "
            f"t = {pts[reached]:.6g} s (offset phi_0 = {phi0:g}): "
            f"{explain_failure(error, self.max_steps)}; the samples before are kept"), x_end


def _stats(buf) -> dict:
    try:
        return dict(buf.stats())
    except RuntimeError:                # a memory that has not been set up yet
        return {}


def _evaluate_into(F, args: dict, n_x: int, n_out: int, samples: SampleValues):
    if isinstance(F, NativeIntegrator):     # samples evaluated meanwhile (no CasADi here)
        return samples.beside(lambda: F.run(args["x0"], args["p"]))
    return _evaluate_casadi_into(F, args, n_x, n_out)


def _evaluate_casadi_into(F, args: dict, n_x: int, n_out: int):
    """Evaluate the CasADi integrator ``F`` writing into arrays of ours, so that the
    output samples it reached before stopping early survive the error (a compiled
    :class:`~snakeocp.compiled.NativeIntegrator` does the same by itself).

    Returns ``(xs, error, stats)``: the states at the output points reached
    (``(r, n_x)``, ``r = n_out`` on success); None, or the ``RuntimeError`` that
    stopped it; the integrator's statistics of this evaluation.
    Unreached samples are told apart by the NaN they were filled with (a state
    the integrator accepted is finite).
    """
    buf, evaluate = F.buffer()
    keep_alive = []
    for i, name in enumerate(F.name_in()):
        a = np.zeros(F.sparsity_in(i).nnz())
        if name in args:
            a[:] = np.asarray(args[name], dtype=float).ravel()
        keep_alive.append(a)
        buf.set_arg(i, a.data)                  # a memoryview of a
    out = {}
    for i, name in enumerate(F.name_out()):
        out[name] = np.full(F.sparsity_out(i).nnz(), np.nan)
        buf.set_res(i, out[name].data)
    before = _stats(buf)            # a reused memory keeps its call counters
    try:
        evaluate()
        error = None
    except RuntimeError as err:
        error = err
    xs = out["xf"].reshape(n_out, n_x)
    stats = _stats(buf)
    for k, v in before.items():     # CasADi's n_call_* add up over a memory's life
        if k.startswith("n_call_") and isinstance(v, int) and k in stats:
            stats[k] -= v
    if error is None:
        return xs, None, stats
    finite = np.all(np.isfinite(xs), axis=1)
    reached = n_out if finite.all() else int(np.argmin(finite))
    return xs[:reached], error, stats


def _make_trajectory(model, gait, controller, t, x, p, stats, status, message,
                     extra, values) -> Trajectory:
    u, out = values                             # sampling.values_at(...) at t, x
    settings = {"model": model.name, "options": model.options, "gait": gait.to_dict(),
                "controller": {"kp": controller.kp, "kd": controller.kd,
                               "kind": controller.kind},
                "params": dict(zip(model.param_names, p.tolist())), **extra}
    return Trajectory.from_outputs(model, t, x, u, out, p, solver_stats=stats,
                                   settings=settings, status=status, message=message,
                                   units=trajectory_units(model))
