"""``snakeocp follow-path``: LOS / integral LOS path following of either model."""

from __future__ import annotations

import math

import numpy as np

from ._common import (add_json_flag, check_validity, emit_json, given, info, model_params,
                      record_resolved, warn, write_run_result)
from ._output import Output
from ._schedule import load_schedule_arg

#: the files this command writes (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output((".csv",))}


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "follow-path", help="follow a straight line or waypoints with LOS or integral LOS",
        description="Path following (docs/path-following.md): line-of-sight guidance sets "
                    "the heading reference, the heading controller designed on eq. (40f) "
                    "sets the joint offset phi_0 of the gait. Starts at rest and straight "
                    "(default: the RAM 2016 start, CM at (0, 1.97) m, heading -88.3 deg). "
                    "Under --current the complex model is the Galilean-invariant plant "
                    "(Kirchhoff added mass).")
    p.add_argument("--model", required=True, choices=["complex", "control-oriented"])
    p.add_argument("--guidance", choices=["los", "ilos"], default="los",
                   help="LOS, or integral LOS for a current (default los)")
    p.add_argument("--path", default="line", metavar="line|FILE.toml",
                   help="'line' (the x axis, default) or a TOML file with 'waypoints = "
                        "[[x, y], ...]' and optionally 'acceptance_radius' [m]")
    p.add_argument("--lookahead", type=float,
                   help="look-ahead distance Delta [m] (default 3 robot lengths, 4.2 m)")
    p.add_argument("--sigma", type=float,
                   help="ILOS integral gain sigma [m/s] (default a quarter of the gait's "
                        "speed: critically damped linearised loop)")
    p.add_argument("--current", type=float, nargs=2, metavar=("VX", "VY"),
                   help="constant current (V_x, V_y) [m/s]")
    p.add_argument("--start-position", type=float, nargs=2, metavar=("X", "Y"),
                   default=(0.0, 1.97), help="CM at t = 0 [m] (default 0 1.97)")
    p.add_argument("--start-heading-deg", type=float, default=-88.3,
                   help="heading at t = 0 [deg] (default -88.3)")
    p.add_argument("--pattern", choices=["lateral", "eel"], default="eel",
                   help="gait, eq. (5) or (6) (default eel)")
    p.add_argument("--alpha-deg", type=float,
                   help="amplitude [deg of a revolute joint; the equivalent offset for the "
                        "control-oriented model] (default 40 eel, 30 lateral)")
    p.add_argument("--omega-deg", type=float, default=120.0, help="omega [deg/s] (default 120)")
    p.add_argument("--beta-deg", type=float, default=40.0, help="beta [deg] (default 40)")
    p.add_argument("--kp", type=float, default=200.0, help="joint PD gain k_p (default 200)")
    p.add_argument("--kd", type=float, default=50.0, help="joint PD gain k_d (default 50)")
    p.add_argument("--links", type=int, default=10, help="number of links N (default 10)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file in place of the preset, or (control-oriented "
                        "model) a gait schedule from 'snakeocp calibrate --schedule': its "
                        "coefficients and amplitude map at the gait, --alpha-deg then being "
                        "the complex model's joint angle and phi_0 mapped to metres by the "
                        "same map")
    p.add_argument("--natural-frequency", type=float,
                   help="heading loop natural frequency w_n [rad/s] (default min(10 U / "
                        "Delta, omega / 3.5): the heading loop well separated from the LOS "
                        "loop's slow pole, well below the gait frequency)")
    p.add_argument("--damping", type=float,
                   help="heading loop damping ratio zeta (default sqrt(3)/2)")
    p.add_argument("--notch-quality", type=float, default=1.0,
                   help="quality factor Q of the notch at the gait frequency through which "
                        "the heading is fed back (default 1; 0: the raw heading)")
    p.add_argument("--offset-limit-deg", type=float, default=20.0,
                   help="saturation of phi_0 [deg, revolute-equivalent] (default 20)")
    p.add_argument("--speed", type=float,
                   help="design speed U [m/s] (default: the gait's speed in still water)")
    p.add_argument("--t-final", type=float, default=250.0, help="horizon [s] (default 250)")
    p.add_argument("--dt", type=float, default=0.05, help="output spacing [s] (default 0.05)")
    p.add_argument("--stability", action="store_true",
                   help="also find the converged orbit (straight path) and its Floquet "
                        "multipliers")
    p.add_argument("--out", metavar="FILE.csv",
                   help="write the trajectory with cross-track error, heading reference, "
                        "phi_0 and the integrator state")
    add_json_flag(p)
    p.set_defaults(func=run)


def path_argument(text: str):
    """The path of a ``--path`` option: ``"line"`` (the x axis) or a waypoint file.

    Args:
        text: the option's value.
    """
    from ..guidance import Path, load_path

    return Path.straight() if text == "line" else load_path(text)


def _check(args) -> None:
    from .simulate import check_run_size

    if args.lookahead is not None and not args.lookahead > 0:
        raise ValueError(f"--lookahead must be > 0 m, got {args.lookahead}")
    if args.sigma is not None and not args.sigma >= 0:
        raise ValueError(f"--sigma must be >= 0 m/s, got {args.sigma}")
    if args.sigma is not None and args.guidance == "los":
        raise ValueError("--sigma is the integral gain of --guidance ilos")
    if not (math.isfinite(args.t_final) and args.t_final > 0):
        raise ValueError(f"--t-final must be > 0 s, got {args.t_final}")
    if not args.dt > 0:
        raise ValueError(f"--dt must be > 0 s, got {args.dt}")
    check_run_size(args.t_final, args.dt, args.links)
    if not (math.isfinite(args.notch_quality) and args.notch_quality >= 0):
        raise ValueError(f"--notch-quality must be >= 0 (0: no notch), got {args.notch_quality}")
    if not 0 < args.offset_limit_deg < 90:
        raise ValueError(f"--offset-limit-deg must be in (0, 90), got {args.offset_limit_deg}")


def run(args) -> int:
    """Run path following and report the measures of issue 13; returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from dataclasses import replace

    from ..gaits import JointPD
    from ..guidance import HeadingController, find_path_orbit
    from ..guidance.design import heading_loop
    from ..guidance.experiments import path_following_setup, run_setup
    from ..models.layout import REVOLUTE

    _check(args)
    path = path_argument(args.path)
    schedule = load_schedule_arg(args)
    params = None if schedule is not None else model_params(
        args.model, args.links, args.params, links_given=given(args, "links"))
    # envelope and gain warnings go to the JSON's warnings (cli._common.collect_warnings)
    setup = path_following_setup(
        args.model, pattern=args.pattern, alpha_deg=args.alpha_deg,
        omega_deg=args.omega_deg, beta_deg=args.beta_deg, guidance=args.guidance,
        lookahead=args.lookahead, integral_gain=args.sigma, current=args.current,
        params=params, controller=JointPD(args.kp, args.kd), speed=args.speed,
        n_links=args.links, schedule=schedule, notch_quality=args.notch_quality or None)
    scheduled = _schedule_details(setup.scheduled)
    wn, zeta = heading_loop(setup.speed, setup.law.lookahead, setup.gait.frequency)
    heading = HeadingController.design(
        setup.speed, natural_frequency=wn if args.natural_frequency is None
        else args.natural_frequency, damping=zeta if args.damping is None else args.damping,
        offset_limit=math.radians(args.offset_limit_deg))
    law = replace(setup.law, heading=heading)       # keeps the schedule's offset map
    record_resolved(args, lookahead=law.lookahead, speed=setup.speed,
                    sigma=law.integral_gain if law.integral else None,
                    natural_frequency=wn, damping=zeta,
                    alpha_deg=math.degrees(setup.scheduled.gait.amplitude
                                           if setup.scheduled is not None else
                                           setup.model.joint.equivalent_amplitude(
                                               setup.gait.amplitude, REVOLUTE)))
    info(f"follow-path {setup.model.name}, {law.name}: Delta = {law.lookahead:.3g} m, "
         f"design speed {setup.speed:.4g} m/s, k_theta = {heading.k_theta:.4g}, "
         f"k_omega = {heading.k_omega:.4g} s"
         + (f", sigma = {law.integral_gain:.4g} m/s" if law.integral else ""))
    start = {"start_position": tuple(args.start_position),
             "start_heading": math.radians(args.start_heading_deg)}
    res = run_setup(setup, t_final=args.t_final, path=path, start=start, law=law,
                    dt=args.dt, raise_on_failure=False)
    check_validity(setup.model, res.trajectory, scheduled=setup.scheduled is not None)
    out = res.summary()
    out.update(model=setup.model.name, guidance=law.name, lookahead=law.lookahead,
               integral_gain=law.integral_gain, design_speed=setup.speed,
               k_theta=heading.k_theta, k_omega=heading.k_omega,
               offset_limit=heading.offset_limit,
               notch_quality=law.notch_quality if law.notch_frequency > 0 else None,
               current=args.current, path=path.to_dict())
    if scheduled is not None:
        out["schedule"] = scheduled
    if args.stability:
        out["floquet_multipliers"] = _stability(args, setup, law, path, res, find_path_orbit)
    write_run_result(res, out, args.out)
    if args.json:
        emit_json(out)
    else:
        tc = out["convergence_time"]
        info(f"period-mean cross-track error at the end {out['cross_track_error']:+.4f} m; "
             + (f"below 0.05 m from t = {tc:.1f} s" if tc is not None
                else "not below 0.05 m at the end")
             + f"; waypoints reached {out['waypoints_reached']}/{out['waypoints_total']}")
    return 0 if res.success else 1


def _schedule_details(sc):
    """The JSON ``schedule`` entry of a scheduled run (None without a schedule); the
    map goes to stderr."""
    if sc is None:
        return None
    info(f"gait schedule: alpha = {math.degrees(sc.gait.amplitude):.4g} deg -> "
         f"{sc.joint_amplitude:.6g} m, phi_0 [rad] -> {sc.amplitude_map:.6g} m/rad")
    return {"amplitude_map_m_per_rad": sc.amplitude_map, "alpha_rad": sc.gait.amplitude,
            "joint_amplitude_m": sc.joint_amplitude, "power_factor": sc.power_factor,
            "turn_drag": sc.turn_drag, "inside_envelope": sc.inside}


def _stability(args, setup, law, path, res, find_path_orbit):
    if not path.line:
        raise ValueError("--stability needs a straight path (--path line)")
    T = setup.gait.period
    k = np.flatnonzero(np.abs(res.t / T - np.round(res.t / T)) < 1e-9)
    if k.size == 0 or res.t[k[-1]] < 10 * T:
        raise ValueError("--stability needs a run of at least ten gait periods")
    i = int(k[-1])
    y = np.concatenate([res.trajectory.x[i], res.outer_states[i]])
    orbit = find_path_orbit(setup.model, setup.gait, law, path, setup.params, setup.controller,
                            initial=y, raise_on_failure=False)
    if not orbit.success:
        warn(orbit.message)
    info(f"orbit: {'stable' if orbit.stable else 'NOT stable'}, largest nontrivial multiplier "
         + (f"{max(f['modulus'] for f in orbit.floquet if not f['trivial']):.4f}"
            if orbit.floquet else "n/a"))
    return orbit.floquet
