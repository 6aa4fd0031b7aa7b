"""Runs of the control-oriented model whose tangential drag depends on the commanded offset.

In a turn the complex model slows down (eel 40/180/40: -15 %), eq. (40) speeds up:
the offset enters (40g) only through squares, so with constant positive
coefficients the control-oriented model cannot lose speed in a turn
(docs/calibration.md, "Turning"). A gait schedule may therefore make the
tangential drag coefficient depend on the commanded offset, as on the rest of
the gait command:

    c_t(phi_0) = c_t (1 + kappa r^2),    r = phi_0 / alpha,            (*)

with ``kappa >= 0`` the schedule's ``turn_drag`` at the gait and ``c_n - c_t``
unchanged (so ``c_n > c_t`` still holds). ``r`` is the same in both models (the
offset maps with the amplitude's multiplier), even in phi_0 and zero in straight
swimming, so straight swimming keeps ``c_t`` and is fitted by the map alone.
Within a run the offset is piecewise constant, so :func:`simulate_scheduled`
integrates each offset segment with its own ``c_t`` (the state carries over, as
in :func:`~snakeocp.simulate.simulate`, which restarts the integrator at every
switch anyway); :func:`turn_drag_expression` is (*) in CasADi for a loop whose
phi_0 is a signal.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..gaits import Gait
from ..params import ControlOrientedParams
from ..simulate import SimulationError, SimulationInterrupted, simulate
from ..status import Status
from ..trajectory import Trajectory

__all__ = ["turn_drag_params", "turn_drag_expression", "turn_drag_coefficients",
           "simulate_scheduled"]


def turn_drag_params(params: ControlOrientedParams, turn_drag: float,
                     ratio: float) -> ControlOrientedParams:
    """``params`` with ``c_t (1 + kappa r^2)`` and ``c_n - c_t`` kept, eq. (*).

    Args:
        params: the coefficients of straight swimming.
        turn_drag: kappa (>= 0).
        ratio: r = phi_0 / alpha, the commanded offset per amplitude.
    """
    if turn_drag == 0 or ratio == 0:
        return params
    extra = params.c_t * turn_drag * ratio ** 2
    return params.replace(c_t=params.c_t + extra, c_n=params.c_n + extra)


def turn_drag_expression(c_t, turn_drag, phi_0, amplitude):
    """``c_t (1 + kappa (phi_0/alpha)^2)``, eq. (*), for CasADi or numbers; add the
    same increment to c_n.

    Args:
        c_t: the straight-swimming c_t.
        turn_drag: kappa.
        phi_0: the commanded offset (the control-oriented one, or the complex one
            with the complex alpha: the ratio is the same).
        amplitude: alpha in the units of ``phi_0``.
    """
    r = phi_0 / amplitude
    return c_t * (1 + turn_drag * r * r)


def turn_drag_coefficients(model, p, turn_drag, phi_0, amplitude):
    """A model's coefficient vector ``p`` under a commanded offset, eq. (*): c_t becomes
    :func:`turn_drag_expression` ``(c_t, kappa, phi_0, alpha)`` and c_n grows by the
    same increment (what :func:`turn_drag_params` gives a params object), as a CasADi
    column; the law or predictor whose offset is a signal passes it as ``phi_0``.

    Args:
        model: the model (its ``param_names`` name c_t and c_n).
        p: its coefficients (CasADi or numbers), ordered as ``param_names``.
        turn_drag: kappa (>= 0).
        phi_0: the joint offset, in the unit of ``amplitude``.
        amplitude: the gait's amplitude alpha (nonzero).
    """
    import casadi as ca

    names = model.param_names
    if "c_t" not in names or "c_n" not in names:
        raise ValueError(f"a turn drag acts on c_t and c_n; the {model.name} model has no "
                         "such coefficients")
    i_t, i_n = names.index("c_t"), names.index("c_n")
    extra = turn_drag_expression(p[i_t], turn_drag, phi_0, amplitude) - p[i_t]
    return ca.vertcat(*[p[i] + extra if i in (i_t, i_n) else p[i] for i in range(len(names))])


def simulate_scheduled(model, gait: Gait, controller, *, timepts, params: ControlOrientedParams,
                       turn_drag: float = 0.0, **options) -> Trajectory:
    """:func:`~snakeocp.simulate.simulate` with the offset-dependent ``c_t`` of eq. (*):
    each offset segment runs with its own coefficients. With ``turn_drag = 0`` (or no
    offset) this is :func:`~snakeocp.simulate.simulate` itself.

    Args:
        model: the control-oriented model.
        gait: the control-oriented gait (metres); r is its offset per amplitude.
        controller: the joint PD law.
        timepts: output times [s].
        params: the straight-swimming coefficients.
        turn_drag: kappa (>= 0).
        **options: further keyword arguments of :func:`~snakeocp.simulate.simulate`
            (``x0`` is the start of the first segment).
    """
    t_all = np.asarray(timepts, dtype=float)
    segments = gait.offset.segments(float(t_all[0]), float(t_all[-1]))
    if turn_drag == 0 or all(phi0 == 0 for _, _, phi0 in segments):
        return simulate(model, gait, controller, timepts=t_all, params=params, **options)
    parts, x0 = [], options.pop("x0", None)
    progress = options.pop("progress", None)
    if progress is not None:
        options["progress"] = lambda t, _: progress(t, float(t_all[-1]))
    for i, (ta, tb, phi0) in enumerate(segments):
        ts = np.concatenate([[ta], t_all[(t_all > ta) & (t_all < tb)], [tb]])
        keep = np.concatenate([[i == 0 and bool(np.any(t_all == ta))],
                               np.ones(ts.size - 2, dtype=bool), [bool(np.any(t_all == tb))]])
        try:
            tr = simulate(model, gait, controller, timepts=ts, x0=x0,
                          params=turn_drag_params(params, turn_drag, phi0 / gait.amplitude),
                          **options)
        except (SimulationError, SimulationInterrupted) as err:
            if err.trajectory is not None:
                parts.append((err.trajectory, keep))
                raise type(err)(str(err), _concatenate(parts, turn_drag)) from err
            raise
        parts.append((tr, keep))
        if not tr.status.ok:
            break
        x0 = tr.x[-1]
    return _concatenate(parts, turn_drag)


def _concatenate(parts, turn_drag: float) -> Trajectory:
    """One trajectory from segment runs and the samples each keeps."""
    first = parts[0][0]
    changes = {}
    for f in dataclasses.fields(Trajectory):
        v = getattr(first, f.name)
        if f.name != "params" and isinstance(v, np.ndarray) and v.ndim >= 1 \
                and v.shape[0] == first.t.size:
            changes[f.name] = np.concatenate([getattr(tr, f.name)[keep[:tr.t.size]]
                                              for tr, keep in parts])
    stats = {}
    for tr, _ in parts:
        for k, val in tr.solver_stats.items():
            if isinstance(val, (int, float)) and not isinstance(val, bool):
                stats[k] = stats.get(k, 0) + val
    status = next((tr.status for tr, _ in parts if not tr.status.ok), Status.SUCCESS)
    message = next((tr.message for tr, _ in parts if tr.message), "")
    settings = {**first.settings, "turn_drag": float(turn_drag)}
    return dataclasses.replace(first, solver_stats=stats, settings=settings, status=status,
                               message=message, **changes)

