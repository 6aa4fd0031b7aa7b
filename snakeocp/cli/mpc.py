"""``snakeocp mpc``: receding-horizon control on the control-oriented model,
steering the complex model (or the control-oriented one)."""

from __future__ import annotations

import math
import time

from ._common import (add_json_flag, check_validity, emit_json, given, info, model_params,
                      record_resolved, write_run_result)
from ._output import Output

#: the files this command writes (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output((".csv",))}


#: the plants' structural options: under a current the complex plant is the
#: Galilean-invariant one (Kirchhoff added mass, docs/complex-model.md section 6)
PLANT_OPTIONS = {"complex": {"added_mass": "kirchhoff", "current": True},
                 "control-oriented": {"current": True}}


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "mpc", help="model predictive control: the control-oriented model predicts, the "
                    "complex model is the plant",
        description="Receding-horizon control (docs/mpc.md): every 1/RATE s the "
                    "control-oriented model (with the current) plans the commanded joint "
                    "accelerations over the horizon, the plant (IDAS) runs the first of "
                    "them. Starts at rest and straight (default: the RAM 2016 start, CM at "
                    "(0, 1.97) m, heading -88.3 deg); the path is the x axis. The complex "
                    "plant is the Galilean-invariant one (Kirchhoff added mass).")
    p.add_argument("--plant", choices=["complex", "control-oriented"], default="complex",
                   help="the simulated model (default complex)")
    p.add_argument("--objective", choices=["path", "speed"], default="path",
                   help="'path': cross-track and heading to the x axis; 'speed': maximise the "
                        "mean forward velocity under a mean power budget (default path)")
    p.add_argument("--decision", choices=["acceleration", "gait"], default="acceleration",
                   help="'acceleration': the plan's commanded joint accelerations at --rate; "
                        "'gait': the gait parameters (alpha, omega, beta, offset) of "
                        "lateral undulation, re-planned every 1/--rate s (default one "
                        "update per 3 s) from the best sinusoidal gait, with the plant's "
                        "measured velocity and power and their gradients as modifiers "
                        "(speed objective, IPOPT; docs/mpc.md; default acceleration)")
    p.add_argument("--plant-gradients", choices=["measured", "oracle"], default="measured",
                   help="--decision gait: the plant's gradients from its own measured "
                        "history ('measured', default: a least-squares fit with probing "
                        "and a small excitation) or from plant-model runs at every update "
                        "('oracle': a perfect copy of the plant inside the controller, "
                        "for comparison)")
    p.add_argument("--path", default="line", metavar="line|FILE.toml",
                   help="path objective: 'line' (the x axis, default) or a TOML file with "
                        "'waypoints = [[x, y], ...]' (and 'acceptance_radius'), followed "
                        "segment by segment with circle-of-acceptance switching")
    p.add_argument("--horizon", type=float,
                   help="prediction horizon [s] (default one gait period, 3 s at 120 deg/s)")
    p.add_argument("--rate", type=float,
                   help="control rate [Hz] (default 10; --decision gait: 1/3, one update "
                        "per 3 s)")
    p.add_argument("--nlp-solver", choices=["fatrop", "ipopt", "rti"],
                   help="fatrop, IPOPT (the reference) or a real-time iteration "
                        "(sqpmethod + hpipm, one iteration per step; default rti; "
                        "--decision gait takes ipopt only)")
    p.add_argument("--current", type=float, nargs=2, metavar=("VX", "VY"), default=(0.0, 0.0),
                   help="constant current (V_x, V_y) [m/s] (default none)")
    p.add_argument("--start-position", type=float, nargs=2, metavar=("X", "Y"),
                   default=(0.0, 1.97), help="CM at t = 0 [m] (default 0 1.97)")
    p.add_argument("--start-heading-deg", type=float, default=-88.3,
                   help="heading at t = 0 [deg] (default -88.3)")
    p.add_argument("--t-final", type=float, default=300.0, help="run length [s] (default 300)")
    p.add_argument("--power-budget", type=float,
                   help="mean power budget [W of the plant] (default: 0.195 W for speed, the "
                        "gait's plant power for path)")
    p.add_argument("--power-backoff", type=float,
                   help="the share of --power-budget the NLP keeps in reserve: it holds "
                        "(1 - b) times the budget, in [0, 0.5) (default 0.04 for the path "
                        "objective, 0 for speed; --decision gait 0.001)")
    p.add_argument("--tol", type=float,
                   help="fatrop / IPOPT tolerance (default 1e-6; --decision gait 1e-8)")
    p.add_argument("--max-iter", type=int, default=100,
                   help="fatrop / IPOPT iterations per step (default 100)")
    p.add_argument("--links", type=int, default=10, help="number of links N (default 10)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file of the prediction model (e.g. the calibrated "
                        "file of snakeocp calibrate) in place of the paper's preset")
    p.add_argument("--out", metavar="FILE.csv",
                   help="write the plant's trajectory with the cross-track error")
    add_json_flag(p)
    p.set_defaults(func=run)


#: the defaults of the options whose default depends on ``--decision`` (recorded in
#: the settings file as values the run decided)
DECISION_DEFAULTS = {"acceleration": {"rate": 10.0, "nlp_solver": "rti", "tol": 1e-6},
                     "gait": {"rate": 1.0 / 3.0, "nlp_solver": "ipopt", "tol": 1e-8}}


def _resolve_decision_defaults(args) -> None:
    for dest, value in DECISION_DEFAULTS[args.decision].items():
        if getattr(args, dest) is None:
            setattr(args, dest, value)
            record_resolved(args, **{dest: value})


#: options of one --decision only, and their defaults: another value for a run of
#: the other decision would be dropped without a word (a settings file records the
#: defaults of both, so a rerun from it must pass)
ONLY_FOR = {"plant_gradients": ("gait", "measured"), "max_iter": ("acceleration", 100)}


def _check(args) -> None:
    for dest, (decision, default) in ONLY_FOR.items():
        if getattr(args, dest) != default and args.decision != decision:
            raise ValueError(f"--{dest.replace('_', '-')} is an option of --decision "
                             f"{decision}, not of --decision {args.decision}")
    if args.objective == "speed" and args.path != "line":
        raise ValueError("--path is for the path objective; --objective speed swims for "
                         "speed")
    for name in ("rate", "t_final"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {v}")
    if args.horizon is not None and not (math.isfinite(args.horizon) and args.horizon > 0):
        raise ValueError(f"--horizon must be > 0 s, got {args.horizon}")
    b = args.power_backoff
    if b is not None and not 0 <= b < 0.5:
        raise ValueError(f"--power-backoff must be in [0, 0.5), got {b:g}")
    if args.links < 2:
        raise ValueError(f"--links must be an integer >= 2, got {args.links}")
    if args.max_iter < 1:
        raise ValueError(f"--max-iter must be an integer >= 1, got {args.max_iter}")
    _check_start_and_current(args)
    horizon = 3.0 if args.horizon is None else args.horizon     # about one gait period
    if horizon * args.rate > MAX_STAGES:
        raise ValueError(f"--horizon {horizon:g} s at --rate {args.rate:g} Hz is "
                         f"{horizon * args.rate:.3g} stages, more than {MAX_STAGES}")
    if not 1 <= args.t_final * args.rate <= MAX_STEPS:
        raise ValueError(f"--t-final {args.t_final:g} s at --rate {args.rate:g} Hz is "
                         f"{args.t_final * args.rate:.3g} control steps; give 1 to "
                         f"{MAX_STEPS}")


#: the most prediction stages and closed-loop steps one run takes
MAX_STAGES, MAX_STEPS = 2000, 1_000_000
#: the largest start coordinate [m]: the longest run (MAX_STEPS at 10 Hz, 1e5 s) at
#: the robot's speed (about 0.1 m/s) covers 10 km
MAX_START = 1e4
#: the largest current speed [m/s]: ten times the robot's own speed (about 0.1 m/s)
MAX_CURRENT = 1.0


def _check_start_and_current(args) -> None:
    """Refuse a start or a current the controller cannot make sense of (a start
    at 1e300 m made every solve fail).

    Args:
        args: the parsed arguments (``start_position``, ``current``).
    """
    x, y = args.start_position
    if max(abs(x), abs(y)) > MAX_START:
        raise ValueError(f"--start-position ({x:g}, {y:g}) m is outside the range "
                         f"[-{MAX_START:g}, {MAX_START:g}] m of each coordinate")
    speed = math.hypot(*args.current)
    if speed > MAX_CURRENT:
        raise ValueError(f"--current ({args.current[0]:g}, {args.current[1]:g}) m/s has "
                         f"|V| = {speed:g} m/s, outside the range [0, {MAX_CURRENT:g}] m/s "
                         "(ten times the robot's speed)")


def run(args) -> int:
    """Run the closed loop and report timing, failures and metrics; returns the exit
    status (1 when the plant's integrator failed).

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from ..guidance import Path, load_path
    from ..models import make_model
    from ..mpc import RAM2016_GAIT, MpcSettings, run_mpc
    from ..params import paper_params

    _resolve_decision_defaults(args)
    _check(args)
    if args.decision == "gait":
        return _run_gait(args)
    path = Path.straight() if args.path == "line" else load_path(args.path)
    horizon = RAM2016_GAIT.period if args.horizon is None else args.horizon
    record_resolved(args, horizon=horizon)
    stages = max(1, int(round(horizon * args.rate)))
    settings = MpcSettings(objective=args.objective, stages=stages, rate=args.rate,
                           nlp_solver=args.nlp_solver, tol=args.tol, max_iter=args.max_iter,
                           power_budget=args.power_budget, power_backoff=args.power_backoff)
    record_resolved(args, power_backoff=settings.power_backoff)
    current = tuple(float(c) for c in args.current)
    pred, schedule = _predictor(args, current, RAM2016_GAIT)
    plant = make_model(args.plant, _with_current(paper_params(args.plant, args.links), current),
                       **PLANT_OPTIONS[args.plant])
    info(f"mpc: {args.objective} on the {plant.name} plant, {settings.nlp_solver}, "
         f"{stages} stages of {settings.dt:.3g} s, current {current} m/s")
    t0 = time.perf_counter()
    res = run_mpc(plant, pred, settings, t_final=args.t_final,
                  plant_params=plant.default_params, predictor_params=pred.default_params,
                  start_position=tuple(args.start_position),
                  start_heading=math.radians(args.start_heading_deg), path=path,
                  turn_drag=_turn_drag(schedule), raise_on_failure=False)
    # the budget the run resolved (the path objective's default: its gait's power on
    # the plant), recorded so that a --config rerun survives a change of that default
    record_resolved(args, power_budget=res.settings.power_budget)
    _check_validity(plant, pred, res.trajectory, scheduled=schedule is not None)
    out = res.summary()
    out.update(plant=plant.name, objective=args.objective, nlp_solver=args.nlp_solver,
               horizon=settings.stages / settings.rate, stages=settings.stages,
               rate=settings.rate, current=list(current), path=path.to_dict(),
               start_position=list(args.start_position),
               start_heading_deg=args.start_heading_deg,
               settings=res.settings.to_dict(), wall_time=time.perf_counter() - t0)
    return _finish(args, res, out, schedule, _acceleration_line)


def _acceleration_line(out: dict) -> str:
    """The human line of an acceleration run: solve times, failures, speed, power.

    Args:
        out: the run's JSON object.
    """
    return (f"solve time median {out['median_solve_time'] * 1e3:.2f} ms, p95 "
            f"{out['p95_solve_time'] * 1e3:.2f} ms; failures {out['failures']} of "
            f"{out['steps']}; mean forward velocity (last 60 s) "
            f"{out['mean_forward_velocity_last_60s']:.4f} m/s, mean power "
            f"{out['mean_power_last_60s']:.4f} W")


def _run_gait(args) -> int:
    """``--decision gait``: the economic MPC over the gait parameters."""
    from ..models import make_model
    from ..mpc import BEST_SINUSOIDAL_GAIT, GaitMpcSettings, run_gait_mpc
    from ..mpc.problem import SPEED_POWER_BUDGET
    from ..params import paper_params

    if args.objective != "speed":
        raise ValueError("--decision gait needs --objective speed (the economic MPC), got "
                         f"--objective {args.objective}")
    if args.nlp_solver != "ipopt":
        raise ValueError("--decision gait solves its four-variable NLP with IPOPT; "
                         f"--nlp-solver {args.nlp_solver} is for --decision acceleration")
    interval = 1.0 / args.rate
    horizon = 3.0 if args.horizon is None else args.horizon
    budget = SPEED_POWER_BUDGET if args.power_budget is None else args.power_budget
    record_resolved(args, horizon=horizon, power_budget=budget)
    backoff = {} if args.power_backoff is None else {"power_backoff": args.power_backoff}
    settings = GaitMpcSettings(interval=interval, horizon=horizon, power_budget=budget,
                               tol=args.tol, plant_gradients=args.plant_gradients, **backoff)
    record_resolved(args, power_backoff=settings.power_backoff)
    current = tuple(float(c) for c in args.current)
    pred, schedule = _predictor(args, current, BEST_SINUSOIDAL_GAIT)
    plant = make_model(args.plant, _with_current(paper_params(args.plant, args.links), current),
                       **PLANT_OPTIONS[args.plant])
    info(f"mpc: gait parameters for speed on the {plant.name} plant, one update per "
         f"{interval:.3g} s, horizon {horizon:.3g} s, current {current} m/s")
    t0 = time.perf_counter()
    res = run_gait_mpc(plant, pred, settings, t_final=args.t_final, gait=BEST_SINUSOIDAL_GAIT,
                       plant_params=plant.default_params,
                       predictor_params=pred.default_params,
                       start_position=tuple(args.start_position),
                       start_heading=math.radians(args.start_heading_deg),
                       turn_drag=_turn_drag(schedule), raise_on_failure=False)
    _check_validity(plant, pred, res.trajectory, scheduled=schedule is not None)
    out = res.summary()
    out.update(plant=plant.name, objective="speed", decision="gait", nlp_solver="ipopt",
               horizon=horizon, rate=1.0 / interval, current=list(current),
               start_position=list(args.start_position),
               start_heading_deg=args.start_heading_deg, settings=settings.to_dict(),
               final_gait=res.info["final_gait"], holds=res.info["holds"],
               probes=res.info["probes"], wall_time=time.perf_counter() - t0)
    return _finish(args, res, out, schedule, _gait_line)


def _gait_line(out: dict) -> str:
    """The human line of a gait run: speed, power, failures.

    Args:
        out: the run's JSON object.
    """
    return (f"mean forward velocity (last 60 s) {out['mean_forward_velocity_last_60s']:.4f} "
            f"m/s, mean power {out['mean_power_last_60s']:.4f} W; failures "
            f"{out['failures']} of {out['steps']}")


def _finish(args, res, out: dict, schedule, line) -> int:
    """Write the result, print it (JSON, or the human line) and give the exit code.

    Args:
        args: the parsed arguments (``out``, ``json``).
        res: the MPC result.
        out: the run's JSON object.
        schedule: the schedule record, or None.
        line: ``out -> str``, the human line (built only without ``--json``).
    """
    if schedule is not None:
        out["schedule"] = schedule
    write_run_result(res, out, args.out)
    if args.json:
        emit_json(out)
    else:
        info(line(out))
    return 0 if res.success else 1


def _predictor(args, current, gait):
    """The prediction model and the JSON ``schedule`` entry (None without a schedule).

    With a gait schedule (``--params`` from ``snakeocp calibrate --schedule``) the
    predictor runs the coefficients the schedule gives at the commanded ``gait``,
    and its joints take the scheduled amplitude map as their equivalence to the
    plant's joint angles (the state map, the gait's shape, the joint limits and the
    power map all convert through it), and its turn drag acts at the planned offset
    (``run_mpc``'s and ``run_gait_mpc``'s ``turn_drag``). The schedule's power factor
    is reported, not used: the MPC's budget is already in the plant's watts through
    the power map it fits on the plant (docs/mpc.md)."""
    import dataclasses

    from ..models import make_model
    from ._schedule import load_schedule_file, scheduled_predictor

    schedule = load_schedule_file(args.params)
    if schedule is None:
        coefficients = model_params("control-oriented", args.links, args.params,
                                    links_given=given(args, "links"))
        return make_model("control-oriented", _with_current(coefficients, current),
                          current=True), None
    coefficients, k, details = scheduled_predictor(schedule, gait, args.links)
    pred = make_model("control-oriented", _with_current(coefficients, current), current=True)
    # a fresh model (nothing cached on it yet) whose joints map by the schedule's k
    pred = dataclasses.replace(pred, joint=dataclasses.replace(pred.joint, per_radian=k))
    details["power_factor_used"] = False
    details["power_factor_note"] = ("the budget is in the plant's watts through the MPC's "
                                    "power map fitted on the plant")
    return pred, details


def _turn_drag(schedule) -> float:
    """The schedule's turn drag kappa, which the prediction applies at its planned
    offset (0 without a schedule).

    Args:
        schedule: the JSON ``schedule`` entry of :func:`_predictor`, or None.
    """
    return 0.0 if schedule is None else float(schedule["turn_drag"])


def _check_validity(plant, pred, traj, scheduled: bool) -> None:
    """Warn where the plant leaves its range, and where the prediction model is run
    outside its own: along the plant's joint motion in the predictor's joint unit
    (the MPC's equivalence, ``JointLayout.per_radian``); with a schedule its
    envelope was checked instead."""
    check_validity(plant, traj)
    if not scheduled and plant.joint != pred.joint and len(traj.t):
        phi = plant.joint.equivalent_amplitude(traj.joint_coordinates, pred.joint)
        check_validity(pred, motion=phi, params=pred.default_params,
                       what="the prediction model's motion (the plant's, mapped)")


def _with_current(params, current):
    from dataclasses import replace

    return replace(params, current=current)
