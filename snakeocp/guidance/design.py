"""Design of the outer loop from the averaged turning dynamics: the operating
speed, the heading controller, the look-ahead and integral gains.

See docs/path-following.md for the derivation of each default.
"""

from __future__ import annotations

import math

import numpy as np

from ..gaits import Gait, JointPD
from ..models.base import Model
from .laws import DEFAULT_OFFSET_LIMIT, HeadingController, LineOfSight

__all__ = ["gait_speed", "robot_length", "design_line_of_sight", "triple_pole", "heading_loop",
           "GUIDANCE_KINDS", "DEFAULT_LOOKAHEAD_LENGTHS", "HEADING_SEPARATION",
           "HEADING_BANDWIDTH", "DEFAULT_NOTCH_QUALITY"]

GUIDANCE_KINDS = ("los", "ilos")

#: default look-ahead distance in robot lengths (RAM 2016: "larger than twice")
DEFAULT_LOOKAHEAD_LENGTHS = 3.0

#: the heading loop's natural frequency in units of the LOS rate U / Delta (L6)
HEADING_SEPARATION = 10.0

#: ... and at most this fraction of the gait frequency (the averaging behind (40f))
HEADING_BANDWIDTH = 1.0 / 3.5

#: quality factor of the notch at the gait frequency on the heading (F2)
DEFAULT_NOTCH_QUALITY = 1.0


def robot_length(model: Model, params=None) -> float:
    """Length of the robot [m]: N times the spacing of adjacent link centres
    when straight (from the model's ``link_x`` output, 1.4 m for the paper's
    robots).

    Args:
        model: the model.
        params: coefficients (None: the model's preset).
    """
    p = model.params_vector(params)
    x = np.array(model.lift(np.zeros(model.n_reduced))).ravel()
    lx = np.array(model.output("link_x", x, p=p)).ravel()
    return float((lx.max() - lx.min()) * model.n_links / (model.n_links - 1))


def _still_water(model: Model, p: np.ndarray) -> np.ndarray:
    p = p.copy()
    for name in ("current_x", "current_y"):
        if name in model.param_names:
            p[model.param_names.index(name)] = 0.0
    return p


def gait_speed(model: Model, gait: Gait, controller: JointPD | None = None,
               params=None) -> float:
    """The gait's steady forward speed through still water at zero offset [m/s],
    the operating point the heading controller is designed at: the mean forward
    velocity over the last ten of thirty gait periods from rest (within 1e-4
    relative of the periodic orbit's for the paper's gaits).

    Args:
        model: the model.
        gait: the gait (its offset is set to zero).
        controller: the joint PD.
        params: coefficients (their current, if any, is set to zero).
    """
    from ..simulate import simulate

    p = _still_water(model, model.params_vector(params))
    straight = Gait(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift)
    T = straight.period
    traj = simulate(model, straight, controller or JointPD(), params=p,
                    solver="idas", timepts=np.linspace(0.0, 30 * T, 30 * 40 + 1))
    return float(traj.mean_forward_velocity((20 * T, 30 * T)))


def triple_pole(speed: float, lookahead: float) -> tuple[float, float]:
    """``(w_n, zeta)`` of the heading loop that give the linearised LOS loop (L3),
    ``s^3 + 2 zeta w_n s^2 + w_n^2 s + w_n^2 U / Delta``, a triple pole at
    ``-3 U / Delta``: ``w_n = 3 sqrt(3) U / Delta``, ``zeta = sqrt(3) / 2``.

    Args:
        speed: U [m/s].
        lookahead: Delta [m].
    """
    return 3.0 * math.sqrt(3.0) * speed / lookahead, math.sqrt(3.0) / 2.0


def heading_loop(speed: float, lookahead: float, gait_frequency: float) -> tuple[float, float]:
    """``(w_n, zeta)`` of the default heading loop (L6): ``w_n = 10 U / Delta``, so that
    the linearised LOS loop (L3) has its slow pole at ``-1.25 U / Delta`` and the
    heading pair 6.4 times faster, but at most ``omega / 3.5`` (well below the gait
    frequency, where the averaging behind (40f) holds and the notch's lag is small);
    ``zeta = sqrt(3) / 2``.

    Args:
        speed: U [m/s].
        lookahead: Delta [m].
        gait_frequency: omega [rad/s].
    """
    wn = min(HEADING_SEPARATION * speed / lookahead, HEADING_BANDWIDTH * gait_frequency)
    return wn, math.sqrt(3.0) / 2.0


def design_line_of_sight(model: Model, gait: Gait, controller: JointPD | None = None,
                         params=None, *, guidance: str = "los", lookahead: float | None = None,
                         integral_gain: float | None = None, speed: float | None = None,
                         natural_frequency: float | None = None, damping: float | None = None,
                         offset_limit: float = DEFAULT_OFFSET_LIMIT,
                         offset_map: float | None = None, turn_drag: float = 0.0,
                         notch_quality: float | None = DEFAULT_NOTCH_QUALITY) -> LineOfSight:
    """LOS or ILOS with the heading controller designed on (40f) at the gait's speed.

    Defaults (docs/path-following.md): ``Delta`` = 3 robot lengths; the heading
    loop of :func:`heading_loop` (L6), ``w_n = min(10 U / Delta, omega / 3.5)``,
    ``zeta = sqrt(3)/2``: the LOS loop's slow pole near ``-U / Delta`` governs the
    approach, with the heading loop well separated from it; the heading through a
    notch at the gait frequency (F2, ``Q = 1``); ``sigma = U / 4``, the critically
    damped linearised ILOS loop (G5).

    Args:
        model, gait, controller, params: the closed loop the law will run on.
        guidance: ``"los"`` or ``"ilos"``.
        lookahead: Delta [m] (default 3 robot lengths), > 0.
        integral_gain: sigma [m/s] for ILOS (default U/4).
        speed: the design speed U [m/s] (default :func:`gait_speed`).
        natural_frequency, damping: the heading loop's w_n [rad/s] and zeta
            (default :func:`heading_loop`).
        offset_limit: saturation of phi_0 [rad, revolute-equivalent].
        offset_map: the model's joint offset per radian of phi_0 (a gait schedule's
            amplitude map); None: the joint layout's equivalence.
        turn_drag: a gait schedule's turn drag kappa (0: none), applied with the
            gait's amplitude (:class:`LineOfSight`); the design is unchanged by it
            (the design speed is the straight gait's).
        notch_quality: Q of the notch on the heading at the gait frequency
            (:class:`LineOfSight`'s ``notch_frequency``), > 0; None: the raw heading.
    """
    if guidance not in GUIDANCE_KINDS:
        raise ValueError(f"guidance must be one of {GUIDANCE_KINDS}, got {guidance!r}")
    if lookahead is not None and not (math.isfinite(lookahead) and lookahead > 0):
        raise ValueError(f"the look-ahead distance must be > 0 m, got {lookahead!r}")
    U = gait_speed(model, gait, controller, params) if speed is None else float(speed)
    if not U > 0:
        what = (f"speed must be > 0 m/s, got {U!r}" if speed is not None else
                f"the gait (amplitude alpha = {gait.amplitude:.4g}, omega = "
                f"{gait.frequency:.4g} rad/s) makes no forward speed ({U:.4g} m/s)")
        raise ValueError(f"{what}: nothing to steer")
    delta = (DEFAULT_LOOKAHEAD_LENGTHS * robot_length(model, params) if lookahead is None
             else float(lookahead))
    wn, zeta = heading_loop(U, delta, gait.frequency)
    try:
        heading = HeadingController.design(
            U, natural_frequency=wn if natural_frequency is None else natural_frequency,
            damping=zeta if damping is None else damping, offset_limit=offset_limit)
    except ValueError as err:
        raise ValueError(f"{err} (lookahead Delta = {delta!r} m, design speed U = {U!r} "
                         "m/s)") from None
    extra = {"turn_drag": float(turn_drag), "amplitude": float(gait.amplitude)} if turn_drag \
        else {}
    if notch_quality is not None:
        extra.update(notch_frequency=float(gait.frequency), notch_quality=float(notch_quality))
    if guidance == "los":
        if integral_gain:
            raise ValueError("an integral gain sigma needs guidance='ilos'")
        return LineOfSight(delta, heading, design_speed=U, offset_map=offset_map, **extra)
    sigma = 0.25 * U if integral_gain is None else float(integral_gain)
    return LineOfSight(delta, heading, sigma, integral=True, design_speed=U,
                       offset_map=offset_map, **extra)
