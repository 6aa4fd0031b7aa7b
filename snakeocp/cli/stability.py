"""``snakeocp stability``: periodic orbit, Floquet multipliers and straight-line eigenvalues."""

from __future__ import annotations

import math

import numpy as np

from ..gaits import Gait, JointPD
from ..models import make_model
from ..scenarios import PAPER_AMPLITUDE
from ._common import (add_json_flag, check_validity, emit_json, given, info, joint_value,
                      model_params, pick_rad_or_deg)
from ._schedule import load_schedule_arg, scheduled_point


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "stability", help="periodic orbit of a gait, Floquet multipliers, straight eigenvalues",
        description="Find the periodic steady state of a gait by Newton shooting on the "
                    "reduced state (position and heading are cyclic), its Floquet "
                    "multipliers from integrator sensitivities, and the eigenvalues at the "
                    "straight configuration (at rest and in straight motion, open loop and "
                    "with the joint PD closed).")
    p.add_argument("--model", required=True, choices=["complex", "control-oriented"])
    p.add_argument("--pattern", required=True, choices=["lateral", "eel"],
                   help="gait, eq. (5) or (6)")
    p.add_argument("--alpha", type=float,
                   help="amplitude alpha (rad for complex, m for control-oriented; default "
                        "the paper's 13.9 deg / 0.043 m)")
    p.add_argument("--alpha-deg", type=float, help="amplitude alpha in degrees (complex)")
    p.add_argument("--omega", type=float,
                   help="angular frequency omega [rad/s] (default 120 deg/s)")
    p.add_argument("--omega-deg", type=float, help="angular frequency omega [deg/s]")
    p.add_argument("--beta", type=float, help="phase shift beta [rad] (default 40 deg)")
    p.add_argument("--beta-deg", type=float, help="phase shift beta [deg]")
    p.add_argument("--offset", type=float, default=0.0,
                   help="constant joint offset phi_0 (joint units; default 0)")
    p.add_argument("--links", type=int, default=10, help="number of links N (default 10)")
    p.add_argument("--kp", type=float, default=200.0, help="PD gain k_p (default 200)")
    p.add_argument("--kd", type=float, default=50.0, help="PD gain k_d (default 50)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file (TOML or JSON) in place of the model's preset")
    p.add_argument("--tol", type=float, default=1e-9,
                   help="Newton tolerance on ||P(r) - r||_inf (default 1e-9)")
    p.add_argument("--max-iter", type=int, default=15, help="Newton iterations (default 15)")
    p.add_argument("--integrator-tol", type=float, default=1e-11,
                   help="IDAS relative and absolute tolerance (default 1e-11)")
    p.add_argument("--warmup-periods", type=int, default=0,
                   help="periods simulated from rest before Newton (default 0)")
    p.add_argument("--forward-velocity", type=float,
                   help="speed of the straight-motion equilibrium [m/s] (default: the "
                        "orbit's mean forward velocity)")
    add_json_flag(p)
    p.set_defaults(func=run)


#: the most warm-up periods taken (each is one simulated gait period before shooting)
MAX_WARMUP_PERIODS = 10_000


def _gait_and_params(args, ctrl):
    """``(gait, params, schedule details or None)``: with a gait schedule in
    ``--params``, ``--alpha-deg`` is the complex-model gait the run stands for."""
    omega = pick_rad_or_deg(args.omega_deg, args.omega, math.radians(120.0),
                            conflict="give --omega or --omega-deg, not both")
    beta = pick_rad_or_deg(args.beta_deg, args.beta, math.radians(40.0),
                           conflict="give --beta or --beta-deg, not both")
    schedule = load_schedule_arg(args)
    if schedule is None:
        alpha = joint_value(args.alpha_deg, args.alpha, PAPER_AMPLITUDE[args.model],
                            model=args.model, option="alpha")
        params = model_params(args.model, args.links, args.params,
                              links_given=given(args, "links"))
        return Gait(args.pattern, alpha, omega, beta, args.offset), params, None
    alpha_rad, sc = scheduled_point(args, schedule, args.pattern, omega, beta,
                                    PAPER_AMPLITUDE[args.model], ctrl, args.links)
    details = {"amplitude_map_m_per_rad": sc.amplitude_map, "alpha_rad": alpha_rad,
               "joint_amplitude_m": sc.joint_amplitude, "power_factor": sc.power_factor,
               "turn_drag": sc.turn_drag, "inside_envelope": sc.inside}
    # a constant offset: the schedule's c_t at phi_0 / alpha (the same in both models)
    params = sc.params_at(args.offset / sc.joint_amplitude)
    return Gait(args.pattern, sc.joint_amplitude, omega, beta, args.offset), params, details


def run(args) -> int:
    """Find the periodic orbit, its Floquet multipliers and the straight-line
    eigenvalues; returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from ..analysis import ShootingError, analyse_straight, find_periodic_orbit

    if args.links < 2:
        raise ValueError(f"--links must be an integer >= 2, got {args.links}")
    if args.max_iter < 1:
        raise ValueError(f"--max-iter must be >= 1, got {args.max_iter}")
    if not 0 <= args.warmup_periods <= MAX_WARMUP_PERIODS:
        raise ValueError(f"--warmup-periods must be in [0, {MAX_WARMUP_PERIODS}], got "
                         f"{args.warmup_periods}")
    ctrl = JointPD(args.kp, args.kd, "acceleration")
    gait, params, scheduled = _gait_and_params(args, ctrl)
    model = make_model(args.model, params)
    check_validity(model, gait=gait, params=params, scheduled=scheduled is not None)

    out = {"model": model.name, "gait": gait.to_dict(),
           "controller": {"kp": ctrl.kp, "kd": ctrl.kd, "kind": ctrl.kind},
           "period": gait.period}
    if scheduled is not None:
        out["schedule"] = scheduled
    info(f"stability {model.name}, {args.pattern}: Newton shooting over T = {gait.period:.4g} s")
    try:
        orbit = find_periodic_orbit(
            model, gait, ctrl, params, tol=args.tol, max_iter=args.max_iter,
            integrator_tol=args.integrator_tol, warmup_periods=args.warmup_periods,
            verbose=lambda k, r: info(f"  Newton {k}: ||P(r) - r||_inf = {r:.3e}"))
    except ShootingError as err:
        info(f"snakeocp stability: the run failed: {err}")     # exit 1, not bad input
        if args.json:
            out.update(status=str(err.status), message=str(err),
                       newton_residual_history=err.history,
                       last_residual=err.last_residual)
            emit_json(out)
        return 1
    U = (args.forward_velocity if args.forward_velocity is not None
         else orbit.mean_forward_velocity)
    eq = analyse_straight(model, params, forward_velocity=U, kp=ctrl.kp, kd=ctrl.kd,
                          horizon=gait.period)
    od = orbit.to_dict()
    out.update(status="success", message="", mean_forward_velocity=orbit.mean_forward_velocity,
               floquet_multipliers=od["floquet_multipliers"],
               newton_residual_history=od["newton_residual_history"],
               newton_iterations=od["newton_iterations"],
               turning_rate=orbit.turning_rate,
               heading_change_per_period=orbit.heading_change_per_period,
               displacement_per_period=od["displacement_per_period"],
               forward_velocity_settling_rate=orbit.forward_velocity_settling_rate,
               stable=orbit.stable, symmetry_residual=orbit.symmetry_residual,
               straight_equilibrium=eq.to_dict())
    if args.json:
        emit_json(out)
    else:
        info(f"periodic orbit: mean forward velocity {orbit.mean_forward_velocity:.6f} m/s, "
             f"turning rate {orbit.turning_rate:.3e} rad/s, "
             f"{'stable' if orbit.stable else 'NOT stable'}")
        info("Floquet multipliers (modulus, mode):")
        for f in orbit.floquet:
            tag = "trivial" if f["trivial"] else ""
            info(f"  {f['real']:+.6e} {f['imag']:+.3e}i  |{f['modulus']:.6e}|  {f['mode']} {tag}")
        rate = orbit.forward_velocity_settling_rate
        # a decay rate, not a speed: a surge perturbation shrinks as exp(-rate t)
        info(f"forward-velocity perturbations decay at rate {rate:.4f} 1/s "
             f"(time constant {1.0 / rate if rate > 0 else float('nan'):.4g} s)")
        for key, w in eq.eigenvalues.items():
            info(f"eigenvalues {key}: max real part {np.max(w.real):+.4f}, "
                 f"{np.sum(np.abs(w) < 1e-9)} zero")
    return 0
