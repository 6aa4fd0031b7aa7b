"""The decision values of a solved NLP as sampled periods and violations."""

from __future__ import annotations

import numpy as np

from ..nlp import bound_violation
from .solution import SampledGait
from .transcription import TranscribedNLP

__all__ = ["sampled_gait", "solution_grids", "constraint_violations"]


def sampled_gait(model, p, t, X, U, Vd) -> SampledGait:
    """A :class:`SampledGait` from states, actuators and accelerations, with the
    model's outputs evaluated on them.

    Args:
        model: the model.
        p: its numeric parameter vector.
        t: sample times [s], (K,).
        X, U, Vd: states (K, n_x), actuators (K, N-1), accelerations vdot (K, n_q).
    """
    S = model.joint_selector
    out = model.evaluate_outputs(X, U, p)
    k = len(t)
    return SampledGait(
        t=np.asarray(t), x=X, u=U, joint_accelerations=Vd @ S.T,
        joint_coordinates=np.asarray(out["joint_coordinates"]).reshape(k, -1),
        joint_velocities=np.asarray(out["joint_velocities"]).reshape(k, -1),
        forward_velocity=np.asarray(out["forward_velocity"]).reshape(k),
        power=np.asarray(out["power"]).reshape(k),
        heading=np.asarray(out["heading"]).reshape(k),
        cm_position=np.asarray(out["cm_position"]).reshape(k, 2))


def solution_grids(nlp: TranscribedNLP, parts: dict, T: float, refine: int, params=None):
    """Collocation grid and refined grid (two :class:`SampledGait`) from the
    decision values.

    Args:
        nlp: the :class:`~snakeocp.ocp.transcription.TranscribedNLP`.
        parts: the decision values by block (``nlp.unpack(w)``).
        T: the period [s].
        refine: samples per interval of the refined grid.
        params: the model's parameter vector at the solution (a schedule's at the
            optimal gait); None: the problem's.
    """
    tr, model = nlp.tr, nlp.model
    K, d = tr.intervals, tr.degree
    p = nlp.problem.params_vector if params is None else params
    Xs, Xc, Vc, Uc = parts["Xs"], parts["Xc"], parts["Vc"], parts["Uc"]
    _, D, _ = tr.tables()
    t_grid, x_grid, u_grid, v_grid = [], [], [], []
    t_ref, x_ref, u_ref, v_ref = [], [], [], []
    loc = np.linspace(0.0, 1.0, refine, endpoint=False)
    Ls, La = tr.interpolation_matrices(loc)
    _, La0 = tr.interpolation_matrices(np.array([0.0]))
    for k in range(K):
        nodes = np.column_stack([Xs[:, k], Xc[:, k * d:(k + 1) * d]])     # nx x (d+1)
        Vk, Uk = Vc[:, k * d:(k + 1) * d], Uc[:, k * d:(k + 1) * d]
        # algebraic values at the interval start extrapolated from the points
        t_grid.append((k + tr.nodes) * tr.h * T)
        x_grid.append(nodes.T)
        u_grid.append(np.vstack([(La0 @ Uk.T), Uk.T]))
        v_grid.append(np.vstack([(La0 @ Vk.T), Vk.T]))
        t_ref.append((k + loc) * tr.h * T)
        x_ref.append(Ls @ nodes.T)
        u_ref.append(La @ Uk.T)
        v_ref.append(La @ Vk.T)
    x_end = np.column_stack([Xs[:, -1], Xc[:, -d:]]) @ D
    # the period end: the last state polynomial's end value
    t_grid.append([T])
    x_grid.append(x_end[None, :])
    u_grid.append(u_grid[0][:1])
    v_grid.append(v_grid[0][:1])
    t_ref.append([T])
    x_ref.append(x_end[None, :])
    u_ref.append(u_ref[0][:1])
    v_ref.append(v_ref[0][:1])
    cat = lambda z: np.concatenate(z)  # noqa: E731
    grid = sampled_gait(model, p, cat(t_grid), cat(x_grid), cat(u_grid), cat(v_grid))
    refined = sampled_gait(model, p, cat(t_ref), cat(x_ref), cat(u_ref), cat(v_ref))
    return grid, refined


def constraint_violations(nlp: TranscribedNLP, gval: np.ndarray, w: np.ndarray) -> dict:
    """Largest violation per constraint group, and of the variable bounds.

    Args:
        nlp: the :class:`~snakeocp.ocp.transcription.TranscribedNLP`.
        gval: the constraint values at ``w``.
        w: the decision vector.
    """
    out, off = {}, 0
    for name, n in nlp.groups:
        sl = slice(off, off + n)
        out[name] = bound_violation(gval[sl], nlp.lbg[sl], nlp.ubg[sl])
        off += n
    out["variable_bounds"] = bound_violation(w, nlp.lbw, nlp.ubw)
    return out
