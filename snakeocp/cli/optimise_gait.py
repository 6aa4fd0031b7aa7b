"""``snakeocp optimise-gait``: the optimal periodic gait by direct collocation (IPOPT)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ._common import (IterationLog, add_json_flag, check_validity, emit_json, given, info,
                      joint_value, model_params, record_resolved, warn_all)
from ._interrupt import save_on_hard_stop
from ._output import Output, atomic_write, check_outputs, partial_path


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "optimise-gait", help="optimal periodic gait by direct collocation and IPOPT",
        description="Optimise one gait period (free period) of either model by direct "
                    "collocation with IPOPT: sinusoidal gait parameters (lateral, eel) or "
                    "free-form joint motion, for speed, cost of transport or power, under "
                    "joint amplitude, actuator and mean power limits. The result is "
                    "re-simulated with IDAS from its initial state and compared.")
    p.add_argument("--model", required=True, choices=["complex", "control-oriented"])
    p.add_argument("--pattern", required=True, choices=["lateral", "eel", "free"],
                   help="sinusoidal gait eq. (5)/(6) (alpha, omega, beta optimised) or "
                        "free-form joint motion")
    p.add_argument("--objective", required=True, choices=["speed", "cot", "power"],
                   help="maximise mean forward velocity, minimise cost of transport "
                        "(cost_of_transport in the JSON: mean power / mean forward "
                        "velocity [J/m], power of the --power convention), or minimise "
                        "mean power at --speed")
    p.add_argument("--max-amplitude", type=float,
                   help="bound on every |phi_i| (rad for complex, m for control-oriented)")
    p.add_argument("--max-amplitude-deg", type=float,
                   help="bound on every |phi_i| in degrees (complex model; with a gait "
                        "schedule, the complex-model joint angle the gait stands for)")
    p.add_argument("--max-actuator", type=float,
                   help="bound on every actuator |u_i| [N m for complex, N for "
                        "control-oriented]")
    p.add_argument("--power-budget", type=float,
                   help="bound on the mean power [W]; for --objective speed the default is "
                        "the paper gait's mean power on this model (Figs. 5/6: omega = "
                        "120 deg/s, beta = 40 deg, lateral or eel per --pattern); with a "
                        "gait schedule, in complex-model watts, default the Fig. 5 gait's "
                        "on the complex model (0.195 W)")
    p.add_argument("--speed", type=float,
                   help="required mean forward velocity [m/s] (needed by --objective power)")
    p.add_argument("--power", choices=["signed", "absolute"], default="signed",
                   help="power convention of the power budget, the objective and "
                        "cost_of_transport: signed (negative power recovered, default) or "
                        "absolute (|P|, no regeneration)")
    p.add_argument("--omega-min", type=float, default=0.2, help="lowest omega [rad/s] (0.2)")
    p.add_argument("--omega-max", type=float, default=20.0, help="highest omega [rad/s] (20)")
    p.add_argument("--links", type=int, default=10, help="number of links N (default 10)")
    p.add_argument("--kp", type=float, default=200.0, help="PD gain k_p (default 200)")
    p.add_argument("--kd", type=float, default=50.0, help="PD gain k_d (default 50)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file (TOML or JSON) in place of the model's preset; "
                        "a gait schedule (snakeocp calibrate --schedule) makes the "
                        "control-oriented coefficients, amplitude map and power factor "
                        "functions of the optimised gait, within its envelope "
                        "(docs/gait-optimisation.md)")
    p.add_argument("--no-confirm", action="store_true",
                   help="with a gait schedule: skip running the optimum on the complex "
                        "model and the complex model's own optimum under the same limits")
    p.add_argument("--intervals", type=int, default=20,
                   help="collocation intervals over the period (default 20)")
    p.add_argument("--degree", type=int, default=3, help="collocation degree (default 3)")
    p.add_argument("--scheme", choices=["radau", "legendre"], default="radau")
    p.add_argument("--max-iter", type=int, default=500, help="IPOPT iterations (default 500)")
    p.add_argument("--tol", type=float, default=1e-8, help="IPOPT tolerance (default 1e-8)")
    p.add_argument("--out", metavar="FILE",
                   help="write the optimal period (refined grid) as CSV or JSON; for "
                        "--pattern free the default is optimal_gait_free.csv")
    p.add_argument("--no-resimulate", action="store_true",
                   help="skip the IDAS re-simulation of the result")
    add_json_flag(p)
    p.set_defaults(func=run)


#: the files this command writes (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output((".csv", ".json"))}
_FREE_DEFAULT = "optimal_gait_free.csv"
#: periods simulated from rest for the paper gait's power; the mean is over the last few
_PAPER_PERIODS, _PAPER_MEAN_PERIODS = 20, 3


def paper_gait_power(model, pattern, controller, power="signed") -> float:
    """The mean power [W] of the paper's gait on ``model`` (Figs. 5/6: the paper's
    amplitude for the model, omega = 120 deg/s, beta = 40 deg, no offset), over its
    last periods of a run from rest, in the convention ``power`` the gait problem uses.

    Args:
        model: the model (with its coefficients).
        pattern: ``"lateral"`` or ``"eel"`` (``"free"`` takes the lateral gait).
        controller: the joint PD law of the problem.
        power: ``"signed"`` or ``"absolute"``.
    """
    import numpy as np

    from ..gaits import Gait
    from ..scenarios import PAPER_AMPLITUDE
    from ..simulate import simulate

    omega, beta = math.radians(120.0), math.radians(40.0)
    gait = Gait("lateral" if pattern == "free" else pattern,
                PAPER_AMPLITUDE[model.name], omega, beta)
    period = 2 * math.pi / omega
    t = np.linspace(0.0, _PAPER_PERIODS * period, 100 * _PAPER_PERIODS + 1)
    traj = simulate(model, gait, controller, solver="idas", timepts=t)
    window = ((_PAPER_PERIODS - _PAPER_MEAN_PERIODS) * period, _PAPER_PERIODS * period)
    return traj.mean_power(window, absolute=(power == "absolute"))


def _resolve_limits(args, model, controller, max_amp, schedule=None) -> dict:
    """The limits the problem runs under, each with its source. The speed objective
    without ``--power-budget`` gets the paper gait's mean power as budget (issue 14
    item 5: otherwise the optimum runs to the frequency and amplitude bounds); with
    a gait schedule, the Fig. 5 gait's on the complex model (0.195 W, both patterns:
    issue 12 item 5), in complex-model watts."""
    limits = {"power_convention": args.power}
    if args.power_budget is not None:
        limits.update(power_budget=args.power_budget, power_budget_source="--power-budget")
    elif args.objective == "speed":
        if schedule is None:
            budget = paper_gait_power(model, args.pattern, controller, args.power)
        else:     # issue 12 item 5: the Fig. 5 gait's 0.195 W of the complex model
            budget = paper_gait_power(_complex_model(model.n_links), "lateral", controller,
                                      args.power)
        if not (math.isfinite(budget) and budget > 0):
            raise ValueError(f"the paper gait's mean power on this model is {budget!r} W "
                             f"({args.power}), not a usable budget: give --power-budget")
        limits.update(power_budget=budget, power_budget_source="default: paper gait" + (
            "" if schedule is None else " (Fig. 5, lateral) on the complex model"))
    else:
        limits.update(power_budget=None, power_budget_source=None)
    if schedule is not None:
        return _scheduled_limits(args, limits, schedule, max_amp)
    if max_amp is not None:
        limits.update(max_amplitude=max_amp, max_amplitude_source="--max-amplitude")
    else:
        limits.update(max_amplitude=model.default_joint_bound(),
                      max_amplitude_source="default: model joint bound")
    limits.update(amplitude_unit=model.joint_unit, max_actuator=args.max_actuator,
                  max_actuator_unit=model.joint.actuator_unit,
                  omega_bounds=[args.omega_min, args.omega_max])
    return limits


def _complex_model(n_links):
    from ..models import make_model
    from ..params import paper_params

    return make_model("complex", paper_params("complex", n_links))


def _scheduled_limits(args, limits, schedule, max_amp) -> dict:
    """The amplitude and envelope part of the limits with a gait schedule: the
    joint-angle bound in the complex model's radians, the envelope as bounds."""
    env = schedule.envelope[args.pattern]
    if max_amp is not None:
        limits.update(max_amplitude=max_amp, max_amplitude_source="--max-amplitude-deg")
    else:
        limits.update(max_amplitude=None,
                      max_amplitude_source="the schedule's envelope of alpha")
    limits.update(amplitude_unit="rad (complex-model joint angle)",
                  max_actuator=args.max_actuator, max_actuator_unit="N",
                  omega_bounds=[max(args.omega_min, math.radians(env["omega"][0])),
                                min(args.omega_max, math.radians(env["omega"][1]))],
                  envelope_deg={k: list(v) for k, v in env.items()})
    return limits


def _describe_limits(limits) -> str:
    parts = []
    if limits["power_budget"] is not None:
        parts.append(f"mean power <= {limits['power_budget']:.6g} W "
                     f"({limits['power_convention']}, {limits['power_budget_source']})")
    if limits["max_amplitude"] is not None:
        parts.append(f"|phi_i| <= {limits['max_amplitude']:.6g} {limits['amplitude_unit']} "
                     f"({limits['max_amplitude_source']})")
    if "envelope_deg" in limits:
        env = limits["envelope_deg"]
        parts.append("the schedule's envelope: " + ", ".join(
            f"{k} in [{lo:g}, {hi:g}] {'deg/s' if k == 'omega' else 'deg'}"
            for k, (lo, hi) in env.items()))
    if limits["max_actuator"] is not None:
        parts.append(f"|u_i| <= {limits['max_actuator']:.6g} {limits['max_actuator_unit']}")
    lo, hi = limits["omega_bounds"]
    parts.append(f"{lo:g} <= omega <= {hi:g} rad/s")
    return "optimise-gait: active limits: " + "; ".join(parts)


def _write_partial(sol, summary, out) -> None:
    """The iterate of a solve that did not succeed, beside ``out`` (``o.partial.csv``
    starting with ``# status:`` and ``# message:`` lines, or ``.json`` with them in
    its summary), never under it."""
    path = partial_path(out)
    with atomic_write(path) as tmp:
        sol.save_trajectory(tmp)
        if tmp.suffix.lower() == ".json":
            data = json.loads(tmp.read_text())
            data["summary"].update(status=summary["status"], message=summary["message"])
            tmp.write_text(json.dumps(data))
        else:
            words = " ".join(str(summary["message"]).split())
            tmp.write_text(f"# status: {summary['status']}\n# message: {words}\n"
                           + tmp.read_text())
    summary["partial_file"] = str(path)
    info(f"wrote the iterate IPOPT had reached to {path} (not an optimum)")


def _interrupted(sol, summary, out, as_json) -> int:
    """Ctrl-C stopped IPOPT: the last kept iterate goes beside ``out`` (never under it),
    marked as interrupted; exit 130."""
    from ..status import Status

    summary.update(status=str(Status.INTERRUPTED), success=False,
                   message=f"interrupted by the user; {sol.message}")
    if out:
        _write_partial(sol, summary, out)
    info(f"optimise-gait: interrupted ({sol.message})")
    if as_json:
        emit_json(summary)
    return 130


def _hard_stop(sol, out) -> None:
    """Ctrl-C that IPOPT did not let stop in time: the iterate kept so far beside ``out``."""
    if out:
        _write_partial(sol, {"status": "interrupted", "message": "interrupted by the user "
                             f"(saved by the hard stop, inside an IPOPT iteration); "
                             f"{sol.message}"}, out)


def _problem(args):
    """``(model, GaitProblem, limits)`` of the command line; with a gait schedule
    (``--params``) the problem carries it and the amplitude bound is the complex
    model's joint angle (``--max-amplitude-deg``)."""
    from ..gaits import JointPD
    from ..models import make_model
    from ..ocp import GaitProblem
    from ._schedule import load_schedule_arg

    if args.links < 2:
        raise ValueError(f"--links must be an integer >= 2, got {args.links}")
    if not 0 < args.omega_min < args.omega_max:     # in the option's words, not the API's
        raise ValueError(f"--omega-min and --omega-max must satisfy 0 < omega-min < "
                         f"omega-max [rad/s], got {args.omega_min:g} and {args.omega_max:g}")
    if args.objective == "power" and args.speed is None:
        raise ValueError("--objective power (least mean power at a required speed) needs "
                         "--speed, the required mean forward velocity [m/s]")
    schedule = load_schedule_arg(args)
    if schedule is None:
        max_amp = joint_value(args.max_amplitude_deg, args.max_amplitude, None,
                              model=args.model, option="max-amplitude")
        params = model_params(args.model, args.links, args.params,
                              links_given=given(args, "links"))
    else:
        if args.pattern == "free":
            raise ValueError("a gait schedule depends on (alpha, omega, beta): it needs a "
                             "parametric pattern (lateral or eel), not 'free'")
        if args.max_amplitude is not None:
            raise ValueError("with a gait schedule (--params) give the amplitude bound as "
                             "the complex model's joint angle, --max-amplitude-deg, not "
                             "--max-amplitude in metres")
        max_amp = (None if args.max_amplitude_deg is None
                   else math.radians(args.max_amplitude_deg))
        params = model_params(args.model, args.links)
    model = make_model(args.model, params)
    controller = JointPD(args.kp, args.kd, "acceleration")
    limits = _resolve_limits(args, model, controller, max_amp, schedule)
    record_resolved(args, power_budget=limits["power_budget"],
                    max_amplitude=limits["max_amplitude"] if max_amp is None else None)
    problem = GaitProblem(
        model, pattern=args.pattern, objective=args.objective, max_amplitude=max_amp,
        max_actuator=args.max_actuator, power_budget=limits["power_budget"], speed=args.speed,
        power=args.power, frequency_bounds=(args.omega_min, args.omega_max),
        controller=controller, schedule=schedule)
    if schedule is not None:      # the gait stays in the envelope by its bounds
        from .. import validity
        from ..calibration.schedule import GaitPoint

        mid = GaitPoint.from_degrees(args.pattern, *(
            sum(schedule.envelope[args.pattern][k]) / 2 for k in ("alpha", "omega", "beta")))
        warn_all(validity.check_schedule(schedule, mid, kp=args.kp, kd=args.kd))
        limits["alpha_bounds_rad"] = list(problem.gait_bounds()[0])
        limits["beta_bounds"] = list(problem.gait_bounds()[2])
    return model, problem, limits


def _confirm(sol, transcription, options) -> dict:
    """Run the scheduled optimum on the complex model and solve the complex model's
    own problem under the same limits; say how they compare (stderr) and return the
    JSON entry."""
    from ..ocp.confirm import confirm_on_complex

    info("optimise-gait: confirming on the complex model (the gait from rest, and the "
         "complex model's own optimum under the same limits)")
    c = confirm_on_complex(sol, transcription=transcription, options=options)
    out = c.to_dict()
    info(f"complex model at this gait: mean forward velocity {c.complex_speed:.6f} m/s "
         f"({100 * c.speed_error_vs_prediction:+.2f} % against the control-oriented "
         f"{c.predicted_speed:.6f} m/s), mean power {c.complex_power:.6f} W "
         f"({100 * c.power_error_vs_prediction:+.2f} % against the predicted "
         f"{c.predicted_power:.6f} W)")
    opt = c.complex_optimum
    if opt is not None:
        info(f"complex model's own optimum: {opt.mean_forward_velocity:.6f} m/s at alpha "
             f"{math.degrees(opt.alpha):.3f} deg, omega {math.degrees(opt.omega):.3f} deg/s, "
             f"beta {math.degrees(opt.beta):.3f} deg ({opt.message}); this gait is "
             f"{100 * c.speed_error_vs_complex_optimum:+.2f} % from it")
    return out


def run(args) -> int:
    """Optimise the gait, re-simulate it and report; returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from ..ocp import DirectCollocation, SolverOptions, solve_gait
    from ..progress import iteration_progress
    from ..status import watch_interrupts

    default = _FREE_DEFAULT if args.pattern == "free" else None
    if args.pattern == "free" and args.out is None:     # the default file, checked too
        check_outputs(args, {"out": OUTPUTS["out"]}, values={"out": _FREE_DEFAULT})
    model, problem, limits = _problem(args)
    transcription = DirectCollocation(args.intervals, args.degree, args.scheme)
    options = SolverOptions(max_iter=args.max_iter, tol=args.tol)
    info(f"optimise-gait: {model.name}, N = {model.n_links}, {args.pattern}, objective "
         f"{args.objective}, {transcription.intervals} intervals of degree "
         f"{transcription.degree} ({transcription.scheme})")
    info(_describe_limits(limits))
    with watch_interrupts() as interrupt, iteration_progress(IterationLog("optimise-gait")), \
            save_on_hard_stop(lambda sol: _hard_stop(sol, args.out or default)):
        sol = solve_gait(problem, transcription, options,
                         resimulate_solution=not args.no_resimulate, raise_on_failure=False)
    summary = sol.to_dict()
    summary["limits"] = limits
    sampled = sol.refined if sol.refined is not None else sol.grid
    if sampled is not None:        # the optimum's own joint motion (bound-hitting, bang-bang)
        check_validity(model, motion=sampled.joint_coordinates, params=sol.params_vector,
                       what="the optimised gait", scheduled=sol.schedule is not None)
    out = args.out or default
    if interrupt.fired:
        return _interrupted(sol, summary, out, args.json)
    if out and not sol.success:         # a failed solve goes beside the asked name
        _write_partial(sol, summary, out)
    elif out:
        with atomic_write(out) as tmp:
            sol.save_trajectory(tmp)
        path = Path(out)
        summary["trajectory_file"] = str(path)
        info(f"wrote {path}")
    if sol.success:
        info(sol.message)
    else:
        info(f"optimise-gait: {sol.message}")
    if sol.alpha is not None:
        amp = (f"{math.degrees(sol.alpha):.4f} deg" if model.joint.is_angle
               else f"{sol.alpha:.5f} {model.joint_unit}")
        if sol.schedule is not None:
            amp += f" (the complex model's {sol.schedule['alpha_deg']:.4f} deg)"
        info(f"alpha = {amp}, omega = {math.degrees(sol.omega):.3f} deg/s, beta = "
             f"{math.degrees(sol.beta):.3f} deg")
    watts = "W" if sol.schedule is None else "W (complex-model watts by the schedule)"
    info(f"period {sol.period:.4f} s, mean forward velocity "
         f"{sol.mean_forward_velocity:.6f} m/s, mean power {sol.mean_power:.6f} {watts}, "
         f"cost of transport {sol.cost_of_transport:.5f} J/m")
    if sol.resimulation is not None:
        rs = sol.resimulation
        info(f"IDAS re-simulation: mean forward velocity {rs.mean_forward_velocity:.6f} "
             f"m/s (relative difference {rs.velocity_error:.2e}), state error "
             f"{rs.state_error:.2e}")
    if sol.schedule is not None and sol.success and not args.no_confirm:
        summary["confirmation"] = _confirm(sol, transcription, options)
    if args.json:
        emit_json(summary)
    return 0 if sol.success else 1
