"""``--params FILE`` when FILE holds a gait schedule (``snakeocp calibrate --schedule``).

With a schedule, the control-oriented model runs the coefficients and the
amplitude map the schedule gives for the gait, and the gait is given as the
complex-model gait it stands for: ``--alpha-deg`` is the complex model's joint
amplitude and ``--offset-deg T0:T1:DEG`` its joint offsets, both converted to
metres by the scheduled map (``--offset`` stays in metres). Without
``--alpha-deg``, a scenario's control-oriented amplitude is read back through
the paper's pairing (0.043 m per 13.9 deg). A schedule given for a model whose
joints are angles is refused: nothing of it is dropped silently.
"""

from __future__ import annotations

import math

__all__ = ["load_schedule_arg", "load_schedule_file", "scheduled_gait", "scheduled_point",
           "scheduled_predictor"]


def load_schedule_file(path):
    """The :class:`~snakeocp.calibration.schedule.Schedule` in the file at ``path``, or
    None when there is no file or it holds plain coefficients.

    Args:
        path: the value of ``--params`` (None: not given).
    """
    if not path:
        return None
    from ..calibration.schedule import Schedule, is_schedule_file

    return Schedule.load(path) if is_schedule_file(path) else None


def load_schedule_arg(args):
    """The :class:`~snakeocp.calibration.schedule.Schedule` of ``--params``, or None
    when the file (or no file) holds plain coefficients.

    Args:
        args: the parsed command line (``params``, ``model``).
    """
    path = getattr(args, "params", None)
    if not path:
        return None
    from ..calibration.schedule import Schedule, is_schedule_file

    if not is_schedule_file(path):
        return None
    from ._common import declared_model

    if declared_model(args.model).joint.is_angle:
        raise ValueError(f"--params {path}: a gait schedule sets the control-oriented model's "
                         f"coefficients; it does not apply to the {args.model} model")
    return Schedule.load(path)


def scheduled_point(args, schedule, pattern, omega, beta, default_amplitude, ctrl, n_links):
    """``(alpha [rad], ScheduledCoefficients)`` for the complex-model gait of the command
    line; envelope warnings go to stderr and the JSON's ``warnings``.

    Args:
        args: the parsed command line (``alpha``, ``alpha_deg``, ``model``).
        schedule: the schedule.
        pattern: the gait pattern.
        omega: omega [rad/s].
        beta: beta [rad].
        default_amplitude: the control-oriented amplitude [m] used without --alpha-deg
            (read back through the paper's pairing).
        ctrl: the joint PD controller (its gains are checked against the envelope).
        n_links: N.
    """
    from ..calibration.schedule import GaitPoint
    from ..validity import check_schedule
    from ._common import declared_model, info, warn_all

    if args.alpha is not None:
        raise ValueError("with a gait schedule (--params) give the amplitude as the complex "
                         "model's joint angle, --alpha-deg, not --alpha in metres")
    paper_k = declared_model(args.model).joint.per_radian
    alpha = (math.radians(args.alpha_deg) if args.alpha_deg is not None
             else default_amplitude / paper_k)
    point = GaitPoint(pattern, alpha, omega, beta)
    # the schedule's envelope takes precedence over the model's own range
    warn_all(check_schedule(schedule, point, n_links=n_links, kp=ctrl.kp, kd=ctrl.kd))
    sc = schedule.coefficients(point, warn=False)
    info(f"gait schedule: alpha = {math.degrees(alpha):.4g} deg -> {sc.joint_amplitude:.6g} m "
         f"(k = {sc.amplitude_map:.6g} m/rad), power factor {sc.power_factor:.6g}")
    return alpha, sc


def scheduled_gait(args, schedule, pattern, omega, beta, default_amplitude, default_offset,
                   ctrl, n_links):
    """``(gait [m], params, info)`` for the complex-model gait of the command line.

    Args:
        args: the parsed command line (``alpha``, ``alpha_deg``, ``offset``, ``offset_deg``).
        schedule: the schedule.
        pattern: the gait pattern.
        omega: omega [rad/s].
        beta: beta [rad].
        default_amplitude: the control-oriented amplitude [m] used without --alpha-deg.
        default_offset: the control-oriented offset schedule used without offsets given.
        ctrl: the joint PD controller (its gains are checked against the envelope).
        n_links: N.
    """
    from ..gaits import Gait, OffsetSchedule
    from ._common import declared_model

    if args.offset_deg and args.offset:
        raise ValueError("give --offset (in metres) or --offset-deg (the complex model's "
                         "joint angle), not both")
    alpha, sc = scheduled_point(args, schedule, pattern, omega, beta, default_amplitude, ctrl,
                                n_links)
    paper_k = declared_model(args.model).joint.per_radian
    k = sc.amplitude_map
    if args.offset_deg:
        offsets = tuple((a, b, k * math.radians(d)) for a, b, d in args.offset_deg)
    elif args.offset:
        offsets = tuple(args.offset)
    elif args.alpha_deg is None:
        offsets = tuple((a, b, v / paper_k * k) for a, b, v in default_offset.intervals)
    else:
        offsets = ()
    gait = Gait(pattern, k * alpha, omega, beta, OffsetSchedule(offsets))
    details = {"amplitude_map_m_per_rad": k, "alpha_rad": alpha, "joint_amplitude_m": k * alpha,
               "offsets_m": [list(o) for o in offsets], "power_factor": sc.power_factor,
               "turn_drag": sc.turn_drag, "inside_envelope": sc.inside}
    return gait, sc.params, details


def scheduled_predictor(schedule, gait, n_links, kp=200.0, kd=50.0):
    """``(coefficients, amplitude map [m/rad], details)`` of a control-oriented
    prediction model standing for the complex-model ``gait`` (the MPC's commanded
    gait); envelope warnings go to stderr and the JSON's ``warnings``.

    Args:
        schedule: the schedule.
        gait: the commanded gait, revolute (its amplitude the complex model's joint
            angle [rad]).
        n_links: N of the run (the schedule's coefficients are for its own N).
        kp: k_p of the joint PD that tracks the gait (checked against the envelope).
        kd: k_d of that PD.
    """
    from ..calibration.schedule import GaitPoint
    from ..validity import check_schedule
    from ._common import info, warn_all

    if n_links != schedule.n_links:
        raise ValueError(f"--links {n_links}: the gait schedule is calibrated for N = "
                         f"{schedule.n_links} links; give --links {schedule.n_links}")
    point = GaitPoint(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift)
    warn_all(check_schedule(schedule, point, n_links=n_links, kp=kp, kd=kd))
    sc = schedule.coefficients(point, warn=False)
    info(f"gait schedule: {gait.pattern} alpha = {math.degrees(gait.amplitude):.4g} deg, "
         f"omega = {math.degrees(gait.frequency):.4g} deg/s, beta = "
         f"{math.degrees(gait.phase_shift):.4g} deg -> k = {sc.amplitude_map:.6g} m/rad")
    details = {"pattern": gait.pattern, "alpha_rad": gait.amplitude,
               "omega": gait.frequency, "beta": gait.phase_shift,
               "amplitude_map_m_per_rad": sc.amplitude_map,
               "joint_amplitude_m": sc.joint_amplitude,
               "coefficients": sc.params.coefficients(), "power_factor": sc.power_factor,
               "turn_drag": sc.turn_drag, "inside_envelope": sc.inside}
    return sc.params, sc.amplitude_map, details
