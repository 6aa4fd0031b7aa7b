"""Figures in the paper's layout, with units on every axis and one style.

Every plot function draws into the Axes (``ax=``) or Figure (``fig=``) it is
given, or a new figure, and returns the Figure it drew on. The style
(:data:`STYLE`) is applied inside :func:`style`, a ``matplotlib.rc_context``,
while a function draws: neither importing this module nor calling a plot
function changes ``matplotlib.rcParams``. :func:`apply_style` sets the style
globally for a script or notebook that asks for it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .geometry import head_position
from .trajectory import Trajectory

__all__ = ["plot_comparison", "MODEL_STYLE", "apply_style", "plot_joints", "plot_power",
           "plot_head_trace", "axes_without_units", "joint_display", "model_style",
           "trajectory_list", "STYLE", "style", "styled"]

#: how a joint unit is shown: (scale from the unit, axis unit); angles in degrees
_SHOWN = {"rad": (180.0 / np.pi, "deg")}

MODEL_STYLE = {
    "complex": {"color": "tab:blue", "linestyle": "-", "label": "complex model"},
    "control-oriented": {"color": "tab:red", "linestyle": "--",
                         "label": "control-oriented model"},
}


#: the one style of every snakeocp figure (rcParams, applied in :func:`style`)
STYLE: dict[str, Any] = {"figure.dpi": 100, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
         "axes.titlesize": 10, "legend.fontsize": 8, "savefig.dpi": 120,
         "savefig.bbox": "tight", "axes.spines.top": False, "axes.spines.right": False}


def style():
    """A context (``matplotlib.rc_context``) in which figures take :data:`STYLE`;
    rcParams are restored on leaving it. Save a figure inside it too for the
    style's ``savefig`` settings."""
    import matplotlib as mpl
    return mpl.rc_context(STYLE)


def styled(function):
    """``function`` run inside :func:`style` (a decorator for plot functions).

    Args:
        function: the plot function.
    """
    import functools

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with style():
            return function(*args, **kwargs)
    return wrapper


def apply_style() -> None:
    """Set :data:`STYLE` globally (``matplotlib.rcParams``), for a script or notebook
    whose own figures should look like snakeocp's; no snakeocp function calls it."""
    import matplotlib as mpl
    mpl.rcParams.update(STYLE)


def joint_display(traj) -> tuple[float, str]:
    """How the joint coordinates of ``traj`` are shown: ``(scale, unit)``, from the
    unit its model's joint layout declares (``traj.units``, else
    :func:`snakeocp.models.joint_layout`): angles in degrees, others as they are.

    Args:
        traj: a :class:`~snakeocp.trajectory.Trajectory`.
    """
    unit = (traj.units or {}).get("joint_coordinates")
    if unit is None:
        from .models import joint_layout
        unit = joint_layout(traj.model).unit
    return _SHOWN.get(unit, (1.0, unit))


def _figure(fig, figsize):
    """``fig``, or a new figure of ``figsize`` (pyplot's, so a notebook shows it)."""
    if fig is not None:
        return fig
    import matplotlib.pyplot as plt
    return plt.figure(figsize=figsize)


def model_style(model: str, i: int = 0) -> dict:
    """Line style of a model (colour, dash, label) as every figure draws it.

    Args:
        model: the model's name (a trajectory's ``model``).
        i: position of the line in its figure; an unknown model gets colour
            ``C{i + 2}``.
    """
    st = dict(MODEL_STYLE.get(model, {"label": model}))
    st.setdefault("color", f"C{i + 2}")
    return st


def axes_without_units(fig) -> list[str]:
    """Titles (or positions) of the axes of ``fig`` whose x or y label has no unit.

    A unit is written in square brackets, ``"t [s]"``; a dimensionless quantity
    as ``"[-]"``. Axes with nothing drawn (legend or colour-bar holders) are skipped.

    Args:
        fig: a matplotlib figure.
    """
    import re

    bad = []
    for k, ax in enumerate(fig.axes):
        if not (ax.lines or ax.collections or ax.images or ax.patches):
            continue
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if not re.search(r"\[[^\]]+\]", label):
                bad.append(ax.get_title() or f"axes {k}")
                break
    return bad


def _style(traj, i):
    return model_style(traj.model, i)


def trajectory_list(trajectories) -> list:
    """The trajectories to draw as a list.

    Args:
        trajectories: one :class:`~snakeocp.trajectory.Trajectory` or an iterable
            of them.
    """
    return [trajectories] if isinstance(trajectories, Trajectory) else list(trajectories)


def _reference(traj):
    """The gait reference ``phi*`` of ``traj`` from its settings, or None."""
    from .gaits import Gait

    g = traj.settings.get("gait")
    if not g:
        return None
    gait = Gait.from_dict(g)
    return gait.reference(traj.t, traj.joint_coordinates.shape[1] + 1)[0]


def plot_joints(trajectories, joints=(1, 5, 9), reference: bool = True, t_range=None, *,
                fig=None):
    """Joint coordinates phi_i and their references, one row per trajectory.

    Joints that are angles are shown in degrees, others in their unit (m for the
    control-oriented model's), as the model declares (:func:`joint_display`).

    Args:
        trajectories: a trajectory or a list of them (one row each).
        joints: which joints to draw, 1-based.
        reference: also draw the gait reference phi* (dotted) from the
            trajectory's settings.
        t_range: ``(t0, t1)`` limits of the time axis [s].
        fig: the (empty) figure to draw on (default: a new one).
    Returns:
        the Figure.
    """
    trajs = trajectory_list(trajectories)
    with style():
        fig = _figure(fig, (8, 2.6 * len(trajs)))
        axes = fig.subplots(len(trajs), 1, squeeze=False, sharex=True)
        _draw_joints(axes[:, 0], trajs, joints, reference, t_range)
        fig.tight_layout()
    return fig


def _draw_joints(axes, trajs, joints, reference, t_range) -> None:
    for ax, tr in zip(axes, trajs):
        n_j = tr.joint_coordinates.shape[1]
        bad = [j for j in joints if not 1 <= j <= n_j]
        if bad:
            raise ValueError(f"joints must be in 1..{n_j} for this {n_j + 1}-link "
                             f"trajectory, got {bad}")
        scale, unit = joint_display(tr)
        ref = _reference(tr) if reference else None
        for k, j in enumerate(joints):
            ax.plot(tr.t, scale * tr.joint_coordinates[:, j - 1], color=f"C{k}",
                    label=f"$\\phi_{{{j}}}$")
            if ref is not None:
                ax.plot(tr.t, scale * ref[:, j - 1], color=f"C{k}", linestyle=":",
                        linewidth=0.8)
        ax.set(xlabel="t [s]", ylabel=f"joint coordinate [{unit}]",
               title=model_style(tr.model)["label"]
               + (" (dotted: reference)" if ref is not None else ""))
        ax.legend(loc="upper right", ncol=len(joints))
        if t_range is not None:
            ax.set_xlim(*t_range)


def plot_power(trajectories, absolute: bool = True, t_range=None, *, ax=None):
    """Actuator power: ``sum_i u_i phidot_i`` and (``absolute``) ``sum_i |u_i phidot_i|`` [W].

    Args:
        trajectories: a trajectory or a list of them (one line each).
        absolute: also draw the absolute power (dotted).
        t_range: ``(t0, t1)`` limits of the time axis [s].
        ax: the Axes to draw in (default: a new figure's).
    Returns:
        the Figure (``ax.figure`` when ``ax`` is given).
    """
    with style():
        new = ax is None
        if new:
            ax = _figure(None, (8, 3)).subplots()
        _draw_power(ax, trajectories, absolute, t_range)
        if new:
            ax.figure.tight_layout()
    return ax.figure


def _draw_power(ax, trajectories, absolute, t_range) -> None:
    for i, tr in enumerate(trajectory_list(trajectories)):
        st = _style(tr, i)
        ax.plot(tr.t, tr.power, **{**st, "linewidth": 0.8})
        if absolute:
            ax.plot(tr.t, tr.absolute_power,
                    color=st["color"], linestyle=":", linewidth=0.8,
                    label=st["label"] + ", $\\sum|u_i\\dot\\phi_i|$")
    ax.set(xlabel="t [s]", ylabel="actuator power [W]", title="actuator power")
    if t_range is not None:
        ax.set_xlim(*t_range)
    ax.legend(loc="best")


def plot_head_trace(trajectory, title: str = "", *, fig=None):
    """Fig. 2 layout: (a) head and CM paths, (b) average joint coordinate.

    Args:
        trajectory: the trajectory.
        title: figure title (none if empty).
        fig: the (empty) figure to draw on (default: a new one).
    Returns:
        the Figure.
    """
    with style():
        fig = _figure(fig, (9, 3.6))
        _draw_head_trace(fig.subplots(1, 2), trajectory)
        if title:
            fig.suptitle(title)
        fig.tight_layout()
    return fig


def _draw_head_trace(axes, tr) -> None:
    ax_p, ax_j = axes
    scale, unit = joint_display(tr)
    head = head_position(tr)
    st = _style(tr, 0)
    ax_p.plot(head[:, 0], head[:, 1], color=st["color"], linewidth=0.6, label="head")
    ax_p.plot(tr.cm_position[:, 0], tr.cm_position[:, 1], color="k", linewidth=1.0,
              label="CM")
    ax_p.set(xlabel="x [m]", ylabel="y [m]", title="(a) head trace")
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.legend(loc="best")
    ax_j.plot(tr.t, scale * tr.joint_coordinates.mean(axis=1), color=st["color"])
    ax_j.set(xlabel="t [s]", ylabel=f"average joint coordinate [{unit}]",
             title="(b) average joint coordinate")


def plot_comparison(trajectories, title: str = "", labels=None, *, fig=None):
    """Figs. 5/6 layout: (a) CM path, (b) x and (c) y CM velocity, (d) orientation.

    Args:
        trajectories: the trajectories to overlay.
        title: figure title (none if empty).
        labels: legend labels, one per trajectory (default: the models' names).
        fig: the (empty) figure to draw on (default: a new one).
    Returns:
        the Figure.
    """
    with style():
        fig = _figure(fig, (9, 6.5))
        _draw_comparison(fig.subplots(2, 2), trajectories, labels)
        if title:
            fig.suptitle(title)
        fig.tight_layout()
    return fig


def _draw_comparison(axes, trajectories, labels) -> None:
    (ax_path, ax_vx), (ax_vy, ax_head) = axes
    for i, tr in enumerate(trajectories):
        st = _style(tr, i)
        if labels is not None:
            st["label"] = labels[i]
        ax_path.plot(tr.cm_position[:, 0], tr.cm_position[:, 1], **st)
        ax_vx.plot(tr.t, tr.cm_velocity[:, 0], **st, linewidth=0.8)
        ax_vy.plot(tr.t, tr.cm_velocity[:, 1], **st, linewidth=0.8)
        ax_head.plot(tr.t, np.degrees(tr.heading), **st)
    ax_path.set(xlabel="$p_x$ [m]", ylabel="$p_y$ [m]", title="(a) CM path")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_vx.set(xlabel="t [s]", ylabel="$\\dot p_x$ [m/s]", title="(b) CM velocity, x")
    ax_vy.set(xlabel="t [s]", ylabel="$\\dot p_y$ [m/s]", title="(c) CM velocity, y")
    ax_head.set(xlabel="t [s]", ylabel="orientation [deg]", title="(d) orientation")
    ax_path.legend(loc="best")
