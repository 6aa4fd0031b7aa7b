"""MPC against ILOS and against the gait optimum: the scenarios of issue 16's
acceptance, as functions that the study, the notebook and the slow tests call.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..gaits import Gait

from ..models import make_model
from ..params import paper_params
from .gait_loop import run_gait_mpc
from .gait_prediction import GaitMpcSettings
from .loop import MpcResult, run_mpc
from .problem import MpcSettings

__all__ = ["mpc_models", "path_scenario", "ilos_scenario", "speed_scenario",
           "BEST_SINUSOIDAL_GAIT"]

#: the best sinusoidal gait on the complex model under the paper gait's budget
#: (``snakeocp optimise-gait --model complex --pattern lateral --objective speed
#: --power-budget 0.195 --max-amplitude-deg 56.4``): 0.1966 m/s at 0.195 W (on the
#: Kirchhoff plant under the joint PD: 0.1967 m/s at 0.1934 W over 120-180 s)
BEST_SINUSOIDAL_GAIT = Gait("lateral", math.radians(31.4), math.radians(120.4),
                            math.radians(51.1))

#: issue 13/16's current perpendicular to the path [m/s]
CURRENT = (0.0, 0.05)


def mpc_models(plant: str = "complex", current=CURRENT, predictor_params=None,
               n_links: int = 10):
    """``(plant, predictor)`` with the current in both models' coefficients: the
    complex plant is the Galilean-invariant one (Kirchhoff added mass).

    Args:
        plant: ``"complex"`` or ``"control-oriented"``.
        current: ``(V_x, V_y)`` [m/s].
        predictor_params: the predictor's coefficients (None: the paper's).
        n_links: number of links N.
    """
    base = predictor_params or paper_params("control-oriented", n_links)
    pred = make_model("control-oriented", replace(base, current=tuple(current)), current=True)
    options = {"complex": {"added_mass": "kirchhoff", "current": True},
               "control-oriented": {"current": True}}[plant]
    model = make_model(plant, replace(paper_params(plant, n_links), current=tuple(current)),
                       **options)
    return model, pred


def path_scenario(settings: MpcSettings | None = None, *, plant: str = "complex",
                  t_final: float = 300.0, current=CURRENT, **kwargs) -> MpcResult:
    """MPC path following of the x axis from the RAM 2016 start under ``current``.

    Args:
        settings: the controller (default :class:`MpcSettings` with the path objective
            and the real-time iteration, the command's default solver).
        plant: the plant's model name.
        t_final: run length [s].
        current: ``(V_x, V_y)`` [m/s].
        **kwargs: passed to :func:`run_mpc`.
    """
    model, pred = mpc_models(plant, current)
    return run_mpc(model, pred, settings or MpcSettings(nlp_solver="rti"), t_final=t_final,
                   raise_on_failure=False, **kwargs)


def ilos_scenario(*, plant: str = "complex", t_final: float = 300.0, current=CURRENT,
                  design: str = "default") -> dict:
    """ILOS on the same start, gait and current: convergence time and mean powers,
    for the comparison with MPC. ``design="default"``: the package's ILOS (notch,
    separated heading loop, 3 robot lengths), 211.1 s and 0.3255 W on the complex
    plant; ``"first"``: issue 13's first design (raw heading, triple-pole heading
    loop, 2.5 robot lengths, :func:`~snakeocp.guidance.experiments.first_design`),
    176.8 s and 0.367 W, the ILOS issue 16 was first accepted against.

    Args:
        plant: the model name.
        t_final: run length [s].
        current: ``(V_x, V_y)`` [m/s].
        design: ``"default"`` or ``"first"``.
    """
    from ..guidance.experiments import first_design, path_following_setup, run_setup

    if design not in ("default", "first"):
        raise ValueError(f"design must be 'default' or 'first', got {design!r}")
    setup = path_following_setup(plant, guidance="ilos", current=current)
    if design == "first":
        setup = first_design(setup)
    res = run_setup(setup, t_final=t_final, raise_on_failure=False)
    tc = res.convergence_time()
    traj = res.trajectory
    return {"convergence_time": tc, "cross_track_error": res.summary()["cross_track_error"],
            "mean_power": traj.mean_power((0.0, float(traj.t[-1]))),
            "mean_power_until_convergence": traj.mean_power((0.0, tc)) if tc else None,
            "t": res.t, "period_mean_cross_track": res.period_mean_cross_track}


def speed_scenario(settings: MpcSettings | GaitMpcSettings | None = None, *,
                   plant: str = "complex", t_final: float = 180.0,
                   decision: str = "acceleration", **kwargs) -> MpcResult:
    """Economic MPC (speed objective) in still water from the RAM 2016 start,
    keeping the shape of (and started from) :data:`BEST_SINUSOIDAL_GAIT` unless
    ``gait`` is given.

    Args:
        settings: the controller (default: the speed objective, 0.195 W, the
            real-time iteration; with ``decision="gait"``, :class:`GaitMpcSettings`).
        plant: the plant's model name.
        t_final: run length [s].
        decision: ``"acceleration"`` (the plan's joint accelerations, :func:`run_mpc`)
            or ``"gait"`` (the gait parameters with the plant's modifiers,
            :func:`~snakeocp.mpc.run_gait_mpc`).
        **kwargs: passed to :func:`run_mpc` or :func:`~snakeocp.mpc.run_gait_mpc`.
    """
    kwargs.setdefault("gait", BEST_SINUSOIDAL_GAIT)
    model, pred = mpc_models(plant, (0.0, 0.0))
    if decision == "gait":
        return run_gait_mpc(model, pred, settings or GaitMpcSettings(), t_final=t_final,
                            raise_on_failure=False, **kwargs)
    if decision != "acceleration":
        raise ValueError(f"decision must be 'acceleration' or 'gait', got {decision!r}")
    return run_mpc(model, pred, settings or MpcSettings(objective="speed", nlp_solver="rti"),
                   t_final=t_final,
                   raise_on_failure=False, **kwargs)
