"""``snakeocp simulate``: one run of either model."""

from __future__ import annotations

import math
import os

from ..gaits import Gait, JointPD, OffsetSchedule
from ..models import make_model
from ..reports import trajectory_summary
from ..scenarios import DEFAULT_AMPLITUDE, SCENARIOS, paper_scenario, sample_times
from ..simulate import SIMULATE_SOLVERS, SimulationInterrupted, simulate
from ._common import (Progress, add_json_flag, check_validity, emit_json, info, joint_value,
                      model_params, pick_rad_or_deg)
from ._output import Output, atomic_write, partial_path
from ._schedule import load_schedule_arg, scheduled_gait

#: the files this command writes (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output((".csv", ".nc"))}


def _offset_interval(text: str):
    try:
        a, b, v = (float(z) for z in text.split(":"))
    except ValueError:
        raise ValueError(f"--offset must be T_START:T_END:VALUE, got {text!r}") from None
    return (a, b, v)


def add_gait_arguments(p) -> None:
    """Gait and run options shared by the commands that simulate.

    Args:
        p: the command's argument parser.
    """
    p.add_argument("--model", required=True, choices=["complex", "control-oriented"],
                   help="which model to simulate")
    p.add_argument("--scenario", choices=SCENARIOS,
                   help="start from one of the paper's scenarios; explicit options override it")
    p.add_argument("--pattern", choices=["lateral", "eel"], help="gait, eq. (5) or (6)")
    p.add_argument("--alpha", type=float,
                   help="amplitude alpha (rad for complex, m for control-oriented)")
    p.add_argument("--alpha-deg", type=float, help="amplitude alpha in degrees (complex)")
    p.add_argument("--omega", type=float, help="angular frequency omega [rad/s]")
    p.add_argument("--omega-deg", type=float, help="angular frequency omega [deg/s]")
    p.add_argument("--beta", type=float, help="phase shift beta [rad]")
    p.add_argument("--beta-deg", type=float, help="phase shift beta [deg]")
    p.add_argument("--offset", action="append", type=_offset_interval, metavar="T0:T1:VALUE",
                   help="joint offset phi_0 = VALUE on [T0, T1) (joint units); repeatable")
    p.add_argument("--offset-deg", action="append", type=_offset_interval, metavar="T0:T1:DEG",
                   help="with a gait schedule (--params): the complex model's joint offset "
                        "[deg] on [T0, T1), mapped to metres by the scheduled amplitude map")
    p.add_argument("--links", type=int, help="number of links N (default 10)")
    p.add_argument("--kp", type=float, help="PD gain k_p (default 200)")
    p.add_argument("--kd", type=float, help="PD gain k_d (default 50)")
    p.add_argument("--controller", choices=["acceleration", "torque"],
                   help="PD on commanded joint accelerations (eq. 41, default) or on torques")
    p.add_argument("--t-final", type=float, help="horizon [s]")
    p.add_argument("--dt", type=float, help="output sample spacing [s] (default 0.05)")
    p.add_argument("--solver", choices=SIMULATE_SOLVERS, default=None,
                   help="auto (default): dop853 where compiled code can run, else idas "
                        "(--no-compile, no C compiler); idas: the DAE; cvodes: the "
                        "explicit ODE; dop853: the explicit ODE with an 8th-order "
                        "Runge-Kutta integrator, both compiled C (needs a C compiler; "
                        "3-6x faster than idas at equal accuracy, and more accurate at "
                        "the same --rtol)")
    p.add_argument("--rtol", type=float, default=None,
                   help="relative tolerance (default: the solver's own, 1e-8 for "
                        "idas and cvodes, 1e-5 for dop853: as accurate on the paper's runs)")
    p.add_argument("--atol", type=float, default=None,
                   help="absolute tolerance (default: the solver's own, as --rtol)")
    p.add_argument("--quadratic-drag", action="store_true",
                   help="complex model: add [1]'s quadratic drag")
    p.add_argument("--current", type=float, nargs=2, metavar=("VX", "VY"),
                   help="constant current (V_x, V_y) [m/s], either model (complex: "
                        "with --added-mass kirchhoff for the Galilean-invariant plant)")
    p.add_argument("--added-mass", choices=["paper", "kirchhoff"], default="paper",
                   help="complex model: eq. (2a-c) as printed, or with the Kirchhoff "
                        "gyroscopic force and Munk moment (energy-consistent)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file (TOML or JSON) in place of the model's preset")


def _structural_options(args) -> dict:
    """The model options the flags set; those left at their default are not passed,
    so the model builds with its own defaults, and the model builder refuses an
    option it does not take (``make_model``'s message names it)."""
    options = {}
    if args.quadratic_drag:
        options["quadratic_drag"] = True
    if args.current is not None:
        options["current"] = True
    if args.added_mass != "paper":
        options["added_mass"] = args.added_mass
    return options


def resolve_run(args, record: bool = False):
    """(model, gait, controller, timepts, params, window, turns) from parsed arguments.

    Args:
        args: arguments parsed with the options of :func:`add_gait_arguments`.
        record: put the values decided here into ``args.resolved_settings`` (for the
            settings file of a single run).
    """
    n = args.links if args.links is not None else 10
    if args.scenario:
        sc = paper_scenario(args.scenario, args.model)
        gait, ctrl, tf, dt = sc.gait, sc.controller, sc.t_final, sc.dt
        window, turns = sc.velocity_window, sc.turns
    else:
        gait, ctrl, tf, dt, window, turns = None, JointPD(), 60.0, 0.05, None, ()
    pattern = args.pattern or (gait.pattern if gait else "lateral")
    schedule = load_schedule_arg(args)
    if args.offset_deg and schedule is None:
        raise ValueError("--offset-deg needs a gait schedule (--params FILE from snakeocp "
                         "calibrate --schedule); give --offset in the joint unit")
    default_amplitude = gait.amplitude if gait is not None else DEFAULT_AMPLITUDE[args.model]
    default_offset = gait.offset if gait else OffsetSchedule()
    alpha = (default_amplitude if schedule is not None else    # replaced by the schedule's
             joint_value(args.alpha_deg, args.alpha, default_amplitude,
                         model=args.model, option="alpha"))
    omega = pick_rad_or_deg(args.omega_deg, args.omega,
                            gait.frequency if gait else math.radians(120.0),
                            conflict="give --omega or --omega-deg, not both")
    beta = pick_rad_or_deg(args.beta_deg, args.beta,
                           gait.phase_shift if gait else math.radians(40.0),
                           conflict="give --beta or --beta-deg, not both")
    offset = (OffsetSchedule(tuple(args.offset)) if args.offset else
              gait.offset if gait else OffsetSchedule())
    gait = Gait(pattern, alpha, omega, beta, offset)
    ctrl = JointPD(args.kp if args.kp is not None else ctrl.kp,
                   args.kd if args.kd is not None else ctrl.kd,
                   args.controller or ctrl.kind)
    tf = args.t_final if args.t_final is not None else tf
    dt = args.dt if args.dt is not None else dt
    if not (math.isfinite(tf) and tf > 0):
        raise ValueError(f"--t-final must be > 0 s, got {tf}")
    if not (math.isfinite(dt) and 0 < dt <= tf):
        raise ValueError(f"--dt must be in (0, --t-final] = (0, {tf:g}] s, got {dt}")
    check_run_size(tf, dt, n)
    options = _structural_options(args)
    if schedule is not None:
        gait, params, args.schedule_details = scheduled_gait(
            args, schedule, pattern, omega, beta, default_amplitude, default_offset, ctrl, n)
    else:
        params = model_params(args.model, n, args.params, links_given=args.links is not None)
    if args.current is not None:
        params = params.replace(current=tuple(args.current))
    model = make_model(args.model, params, **options)
    timepts = sample_times(tf, dt)
    if window is not None and window[1] > tf:
        window = None
    if record:
        _record_resolved(args, gait, ctrl, model.n_links, tf, dt, schedule is not None)
    return model, gait, ctrl, timepts, params, window, list(turns)


def _record_resolved(args, gait, ctrl, n, tf, dt, scheduled: bool) -> None:
    """Put the values decided here for options left unset into ``args.resolved_settings``,
    so the settings file records them (a rerun after a default changes gives the same
    run). A value given in degrees, or set by a gait schedule, is left as given."""
    rec = {"pattern": gait.pattern, "links": n, "kp": ctrl.kp, "kd": ctrl.kd,
           "controller": ctrl.kind, "t-final": tf, "dt": dt}
    if args.omega_deg is None:
        rec["omega"] = gait.frequency
    if args.beta_deg is None:
        rec["beta"] = gait.phase_shift
    if not scheduled:
        if args.alpha_deg is None:
            rec["alpha"] = gait.amplitude
        if gait.offset.base == 0.0:
            rec["offset"] = [f"{float(a)!r}:{float(b)!r}:{float(v)!r}"
                             for a, b, v in gait.offset.intervals]
    args.resolved_settings = {**getattr(args, "resolved_settings", {}), **rec}


def integrator_options(args) -> dict:
    """``solver``, ``rtol`` and ``atol`` for :func:`snakeocp.simulate.simulate` from the
    options of :func:`add_gait_arguments` (None, left unset: "auto", the solver's own).

    Args:
        args: the parsed arguments.
    """
    return {"solver": args.solver or "auto", "rtol": args.rtol, "atol": args.atol}


def record_integrator(args, traj) -> dict:
    """The solver and tolerances that ran (``traj.settings``), recorded for the
    settings file (an ``auto`` left unset is written as the solver it chose, so a
    rerun with ``--config`` integrates alike); returns ``{solver, rtol, atol}``.

    Args:
        args: the parsed arguments (``resolved_settings`` is updated).
        traj: the trajectory the run returned.
    """
    ran = {k: traj.settings[k] for k in ("solver", "rtol", "atol")}
    args.resolved_settings = {**getattr(args, "resolved_settings", {}), **ran}
    return ran


def _memory_bytes() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16.0 * 2**30


def _size_words(n_bytes: float) -> str:
    for unit, scale in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes / 2**10:.3g} KiB"


def check_run_size(t_final: float, dt: float, n_links: int) -> None:
    """Refuse a run whose output samples would not fit in half of this machine's
    memory, with the estimate (states, outputs and their copies: about
    ``(10 N + 40)`` numbers of 8 bytes per sample).

    Args:
        t_final: horizon [s].
        dt: output sample spacing [s].
        n_links: N.
    """
    samples = t_final / dt + 1
    need = samples * (10 * n_links + 40) * 8
    have = _memory_bytes()
    if need > have / 2:
        raise ValueError(f"--t-final {t_final:g} s at --dt {dt:g} s with --links "
                         f"{n_links}: {samples:.3g} output samples, about "
                         f"{_size_words(need)} of memory, more than half of "
                         f"this machine's {_size_words(have)}; shorten --t-final or "
                         f"widen --dt")


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser("simulate", help="simulate one model for a gait or a paper scenario",
                       description="Simulate either model under the joint PD controller.")
    add_gait_arguments(p)
    p.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"),
                   help="window for the mean forward velocity [s] (default: the "
                        "scenario's, else the second half of the run)")
    p.add_argument("--out", metavar="FILE", help="write the trajectory (.csv or .nc)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Simulate one run and report its summary; returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    model, gait, ctrl, timepts, params, window, turns = resolve_run(args, record=True)
    if args.window:
        window = tuple(args.window)
    prog = Progress(f"simulate {model.name}", enabled=True)
    turn_drag = (getattr(args, "schedule_details", None) or {}).get("turn_drag", 0.0)
    try:
        if turn_drag:      # the schedule's c_t depends on the offset: one run per segment
            from ..calibration.scheduled_run import simulate_scheduled

            traj = simulate_scheduled(model, gait, ctrl, timepts=timepts, params=params,
                                      turn_drag=turn_drag, **integrator_options(args),
                                      progress=prog, raise_on_failure=False)
        else:
            traj = simulate(model, gait, ctrl, timepts=timepts, params=params,
                            **integrator_options(args), progress=prog,
                            raise_on_failure=False)
    except SimulationInterrupted as err:
        _save_partial(err.trajectory, args.out)
        raise
    integrator = record_integrator(args, traj)
    if not traj.success:
        return _report_failure(traj, args)
    check_validity(model, traj, scheduled=getattr(args, "schedule_details", None) is not None)
    summary = trajectory_summary(traj, window, turns)
    if args.window is None:
        if summary.get("velocity_window") is not None:
            args.resolved_settings["window"] = [float(v) for v in summary["velocity_window"]]
    details = getattr(args, "schedule_details", None)
    if details is not None:       # the power in the complex model's watts, by the schedule
        summary["schedule"] = {**details, "mean_power_complex_w":
                               details["power_factor"] * summary["mean_power"]}
    summary["integrator"] = integrator
    if args.out:
        summary["output_file"] = str(write_trajectory(traj, args.out))
        info(f"wrote {args.out}")
    if args.json:
        emit_json(summary)
    else:
        info(f"{model.name} ({integrator['solver']}, rtol {integrator['rtol']:g}, atol "
             f"{integrator['atol']:g}): final position ({summary['final_position'][0]:.4f}, "
             f"{summary['final_position'][1]:.4f}) m, heading "
             f"{summary['final_heading_deg']:.2f} deg, mean forward velocity "
             f"{summary['mean_forward_velocity']:.5f} m/s over {summary['velocity_window']} s")
    return 0


def write_trajectory(traj, path, *, partial: bool = False):
    """Write ``traj`` atomically as netCDF (``.nc``) or CSV (any other suffix); a
    partial CSV starts with ``# status: ...`` and ``# message: ...`` lines.

    Args:
        traj: the trajectory.
        path: the file to write.
        partial: mark the CSV as a partial result (its status and message inside).
    """
    from pathlib import Path
    path = Path(path)
    with atomic_write(path) as tmp:
        if path.suffix.lower() == ".nc":
            traj.to_netcdf(tmp)
        else:
            traj.to_csv(tmp)
            if partial:
                body = tmp.read_text()
                words = " ".join(str(traj.message).split())
                tmp.write_text(f"# status: {traj.status}\n# message: {words}\n{body}")
    return path


def _save_partial(traj, out):
    """Write what a stopped run computed beside ``out`` (never under it)."""
    if not out or traj is None or len(traj.t) == 0:
        return None
    path = write_trajectory(traj, partial_path(out), partial=True)
    info(f"wrote the partial trajectory ({len(traj.t)} samples, t = {traj.t[0]:g}-"
         f"{traj.t[-1]:g} s) to {path}")
    return path


def _report_failure(traj, args) -> int:
    """An integrator failure: the reason, the partial file, ``status`` in the JSON; exit 1."""
    info(f"snakeocp simulate: the simulation failed: {traj.message}")
    path = _save_partial(traj, args.out)
    if args.json:
        emit_json({"status": str(traj.status), "message": traj.message,
                   "samples": int(len(traj.t)),
                   "t_reached": float(traj.t[-1]) if len(traj.t) else None,
                   "partial_file": str(path) if path else None,
                   "integrator": {k: traj.settings[k] for k in ("solver", "rtol", "atol")}})
    return 1
