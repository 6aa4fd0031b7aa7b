"""The path-following scenarios of issue 13, set up once for the command, the
study, the notebook and the tests.

The start of every run is the RAM 2016 experiment (Kelasidi et al., IEEE
Robotics & Automation Magazine 2016): at rest and straight, CM at (0, 1.97) m,
heading -88.3 deg (facing the path, the x axis), the joint PD k_p = 200, k_d = 50.
The gaits: eel-like alpha = 40 deg, omega = 120 deg/s, beta = 40 deg, and lateral
undulation at alpha = 30 deg; on the control-oriented model the amplitudes are
the equivalent ones of its joint layout. Under a current the complex model is
the Galilean-invariant plant (``added_mass="kirchhoff"``, ``current=True``) and
the control-oriented one its ``current=True`` extension.

With a gait schedule (``snakeocp calibrate --schedule``, issue 12) the
control-oriented model runs the schedule's coefficients at the commanded gait,
whose amplitude is then the complex model's joint angle mapped by the schedule's
amplitude map ``k`` [m/rad]; the heading controller's offset ``phi_0``
(revolute-equivalent rad) goes through the same ``k`` instead of the paper's
0.043 m per 13.9 deg, and the design speed ``U`` is the scheduled model's own.
A schedule's turn drag (its offset-dependent ``c_t``) acts with the law's offset
as a signal (:class:`~snakeocp.guidance.LineOfSight`'s ``turn_drag``).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np

from ..gaits import Gait, JointPD
from ..models import cached_model, complex_model, control_oriented_model, make_model
from ..models.base import Model
from ..models.layout import REVOLUTE
from ..params import canonical_model_name, paper_params
from .design import (DEFAULT_NOTCH_QUALITY, design_line_of_sight, gait_speed, robot_length,
                     triple_pole)
from .follow import follow_path
from .paths import Path

__all__ = ["RAM2016_START", "PathFollowingSetup", "path_following_setup", "current_options",
           "run_setup", "convergence_map", "first_design"]

#: the RAM 2016 start: CM position [m] and heading [rad]
RAM2016_START = {"start_position": (0.0, 1.97), "start_heading": math.radians(-88.3)}

_GAITS = {"eel": 40.0, "lateral": 30.0}
_BUILDERS = {"complex": complex_model, "control-oriented": control_oriented_model}


@dataclass(frozen=True, eq=False)
class PathFollowingSetup:
    """A model, gait, law and coefficients ready for :func:`follow_path`.

    Attributes:
        model: the model (with a current where one is asked).
        gait: the gait.
        law: the guidance law.
        params: the coefficients (with the current).
        controller: the joint PD.
        speed: the design speed (the gait's speed through still water) [m/s].
        scheduled: what a gait schedule gave for the gait
            (:class:`~snakeocp.calibration.schedule.ScheduledCoefficients`), or None.
    """

    model: Model
    gait: Gait
    law: object
    params: object
    controller: JointPD
    speed: float
    scheduled: object = None


def current_options(model: str) -> dict:
    """The structural options of the reference plant under a current:
    ``current=True`` and, where the model's builder offers a choice of added-mass
    form, the Galilean-invariant ``added_mass="kirchhoff"`` (docs/complex-model.md,
    section 6).

    Args:
        model: a model name.
    """
    builder = _BUILDERS[canonical_model_name(model) or model]
    options = {"current": True}
    if "added_mass" in inspect.signature(builder).parameters:
        options["added_mass"] = "kirchhoff"
    return options


def path_following_setup(model: str, *, pattern: str = "eel", alpha_deg: float | None = None,
                         omega_deg: float = 120.0, beta_deg: float = 40.0,
                         guidance: str = "los", lookahead: float | None = None,
                         integral_gain: float | None = None, current=None,
                         params=None, controller: JointPD | None = None,
                         speed: float | None = None, n_links: int = 10,
                         schedule=None, turn_drag: bool = True,
                         notch_quality: float | None = DEFAULT_NOTCH_QUALITY
                         ) -> PathFollowingSetup:
    """Build a scenario of issue 13.

    Args:
        model: ``"complex"`` or ``"control-oriented"``.
        pattern: ``"eel"`` or ``"lateral"``.
        alpha_deg: amplitude [deg of a revolute joint] (default 40 eel, 30 lateral);
            the equivalent amplitude for the model's joints.
        omega_deg: omega [deg/s].
        beta_deg: beta [deg].
        guidance: ``"los"`` or ``"ilos"``.
        lookahead: Delta [m] (default 3 robot lengths).
        integral_gain: sigma [m/s] (ILOS; default U/4).
        current: ``(V_x, V_y)`` [m/s] or None for still water.
        params: coefficients (default the paper's), a params dataclass.
        controller: the joint PD (default k_p = 200, k_d = 50).
        speed: the design speed [m/s] (default :func:`gait_speed`).
        n_links: N.
        schedule: a gait schedule (:class:`~snakeocp.calibration.schedule.Schedule`,
            control-oriented model only, not with ``params``): its coefficients and
            amplitude map at the gait; envelope and gain mismatches are warned
            (:class:`~snakeocp.calibration.schedule.EnvelopeWarning`).
        turn_drag: apply the schedule's turn drag (its offset-dependent c_t) with
            the law's offset; False: the straight-swimming coefficients throughout.
        notch_quality: Q of the notch on the heading at the gait frequency; None: the
            raw heading (:func:`~snakeocp.guidance.design_line_of_sight`).
    """
    name = canonical_model_name(model) or model
    amp = math.radians(_GAITS[pattern] if alpha_deg is None else alpha_deg)
    omega, beta = math.radians(omega_deg), math.radians(beta_deg)
    controller = controller or JointPD()
    scheduled = None
    if schedule is not None:
        if params is not None:
            raise ValueError("give either params or a gait schedule, not both")
        scheduled = _schedule_point(name, schedule, pattern, amp, omega, beta, controller,
                                    n_links)
        params = scheduled.params
    params = params or paper_params(name, n_links)
    options = {}
    if current is not None:
        params = params.replace(current=tuple(float(c) for c in current))
        options = current_options(name)
    m = make_model(name, params, **options)
    if scheduled is None:
        gait = Gait(pattern, REVOLUTE.equivalent_amplitude(amp, m.joint), omega, beta)
    else:
        gait = scheduled.control_oriented_gait()
    U = gait_speed(m, gait, controller, params) if speed is None else float(speed)
    if speed is None and not U > 0:
        raise ValueError(f"the gait ({pattern}, alpha_deg = {alpha_deg!r}, omega_deg = "
                         f"{omega_deg!r}, beta_deg = {beta_deg!r}) makes no forward speed "
                         f"({U:.4g} m/s): nothing to steer")
    law = design_line_of_sight(m, gait, controller, params, guidance=guidance,
                               lookahead=lookahead, integral_gain=integral_gain, speed=U,
                               offset_map=None if scheduled is None
                               else scheduled.amplitude_map,
                               turn_drag=0.0 if scheduled is None or not turn_drag
                               else scheduled.turn_drag, notch_quality=notch_quality)
    return PathFollowingSetup(m, gait, law, params, controller, U, scheduled)


def first_design(setup: PathFollowingSetup) -> PathFollowingSetup:
    """The setup with the law of the first design (docs/path-following.md, sections 5
    and 9): the raw heading, the triple-pole heading loop (L4) and ``Delta`` = 2.5
    robot lengths, the rest (integral gain rule, offset map, turn drag) as the
    setup's. The linear loop (L5) models this law; issue 16's MPC was first accepted
    against its ILOS (``mpc.ilos_scenario(design="first")``).

    Args:
        setup: the scenario.
    """
    import dataclasses

    law = setup.law
    delta = 2.5 * robot_length(setup.model, setup.params)
    wn, zeta = triple_pole(setup.speed, delta)
    first = design_line_of_sight(setup.model, setup.gait, setup.controller, setup.params,
                                 guidance=law.name, lookahead=delta, speed=setup.speed,
                                 natural_frequency=wn, damping=zeta,
                                 offset_limit=law.heading.offset_limit,
                                 offset_map=law.offset_map, turn_drag=law.turn_drag,
                                 notch_quality=None)
    return dataclasses.replace(setup, law=first)


def _schedule_point(name, schedule, pattern, alpha, omega, beta, controller, n_links):
    """The schedule's coefficients at the complex-model gait ``(alpha, omega, beta)``
    [rad, rad/s, rad], after the envelope and gain check."""
    from ..calibration.schedule import GaitPoint

    if cached_model(name, 2).joint.is_angle:
        raise ValueError(f"a gait schedule sets the control-oriented model's coefficients; "
                         f"it does not apply to the {name} model")
    point = GaitPoint(pattern, alpha, omega, beta)
    schedule.check_envelope(point, n_links=n_links, kp=controller.kp, kd=controller.kd)
    return schedule.coefficients(point, warn=False)


def run_setup(setup: PathFollowingSetup, *, t_final: float, path: Path | None = None,
              start=None, law=None, **kwargs):
    """:func:`follow_path` on a setup, from the RAM 2016 start by default.

    Args:
        setup: the scenario.
        t_final: horizon [s].
        path: the path (default the x axis).
        start: ``{"start_position": .., "start_heading": ..}`` (default RAM 2016).
        law: a law in place of the setup's.
        **kwargs: passed to :func:`follow_path`.
    """
    start = RAM2016_START if start is None else start
    return follow_path(setup.model, setup.gait, law or setup.law, path, setup.controller,
                       t_final=t_final, params=setup.params, **start, **kwargs)


def convergence_map(setup: PathFollowingSetup, lookaheads, integral_gains=(None,), *,
                    t_final: float, **kwargs) -> np.ndarray:
    """Convergence times [s] (NaN where the run does not converge) over a grid of
    look-ahead distances and integral gains; the heading controller is designed
    anew for each look-ahead by the default rule (L4).

    Args:
        setup: the scenario (model, gait, design speed; ILOS if its law is).
        lookaheads: Delta values [m].
        integral_gains: sigma values [m/s] (None: the default U/4; ILOS only).
        t_final: horizon of each run [s].
        **kwargs: passed to :func:`run_setup`.
    """
    guidance = "ilos" if setup.law.integral else "los"
    out = np.full((len(lookaheads), len(integral_gains)), np.nan)
    for i, delta in enumerate(lookaheads):
        for j, sigma in enumerate(integral_gains):
            law = design_line_of_sight(setup.model, setup.gait, setup.controller, setup.params,
                                       guidance=guidance, lookahead=float(delta),
                                       integral_gain=sigma, speed=setup.speed)
            tc = run_setup(setup, t_final=t_final, law=law, raise_on_failure=False,
                           **kwargs).convergence_time()
            out[i, j] = np.nan if tc is None else tc
    return out
