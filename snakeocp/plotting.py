"""Figures in the paper's layout, with units on every axis and one style."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_comparison", "MODEL_STYLE", "apply_style"]

MODEL_STYLE = {
    "complex": {"color": "tab:blue", "linestyle": "-", "label": "complex model"},
    "control-oriented": {"color": "tab:red", "linestyle": "--",
                         "label": "control-oriented model"},
}


def apply_style() -> None:
    import matplotlib as mpl
    mpl.rcParams.update({"figure.dpi": 100, "axes.grid": True, "grid.alpha": 0.3,
                         "font.size": 9, "axes.titlesize": 10, "legend.fontsize": 8})


def _style(traj, i):
    st = dict(MODEL_STYLE.get(traj.model, {"label": traj.model}))
    if "color" not in st:
        st["color"] = f"C{i}"
    return st


def plot_comparison(trajectories, title: str = "", labels=None):
    """Figs. 5/6 layout: (a) CM path, (b) x and (c) y CM velocity, (d) orientation."""
    import matplotlib.pyplot as plt

    apply_style()
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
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
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
