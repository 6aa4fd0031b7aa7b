"""Figures: units on every axis, one style, the paper's layout."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from snakeocp import plotting
from snakeocp.gaits import Gait, OffsetSchedule
from snakeocp.geometry import head_position
from snakeocp.models import make_model
from snakeocp.scenarios import PAPER_AMPLITUDE
from snakeocp.simulate import simulate


@pytest.fixture(scope="module")
def runs():
    out = []
    for name in ("complex", "control-oriented"):
        a = PAPER_AMPLITUDE[name]
        gait = Gait("lateral", a, math.radians(120), math.radians(40),
                    OffsetSchedule(((4.0, 6.0, a / 6),)))
        out.append(simulate(make_model(name, None), gait, timepts=np.arange(0, 8.01, 0.1),
                            rtol=1e-6, atol=1e-6))
    return out


@pytest.mark.parametrize("make", [
    lambda r: plotting.plot_comparison(r, "test"),
    lambda r: plotting.plot_joints(r),
    lambda r: plotting.plot_power(r),
    lambda r: plotting.plot_head_trace(r[0]),
])
def test_every_axis_has_units(runs, make):
    fig = make(runs)
    assert plotting.axes_without_units(fig) == []
    plt.close(fig)


def test_unit_check_can_fail():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set(xlabel="t", ylabel="velocity [m/s]", title="no time unit")
    assert plotting.axes_without_units(fig) == ["no time unit"]
    plt.close(fig)


def test_models_keep_their_style_in_every_figure(runs):
    fig = plotting.plot_comparison(runs)
    colours = {ln.get_label(): ln.get_color() for ln in fig.axes[0].lines}
    for name in ("complex", "control-oriented"):
        st = plotting.MODEL_STYLE[name]
        assert colours[st["label"]] == st["color"]
    plt.close(fig)


def test_joint_reference_is_drawn_from_the_settings(runs):
    fig = plotting.plot_joints(runs[:1], joints=(2,))
    measured, ref = fig.axes[0].lines[:2]
    # the PD loop tracks the reference (offset steps at 4 s and 6 s): away from
    # the start-up and step transients (time constant ~0.23 s) within 0.2 deg
    t = measured.get_xdata()
    m = ((t > 2.0) & (t < 4.0)) | ((t > 5.5) & (t < 6.0)) | (t > 7.5)
    assert np.max(np.abs(measured.get_ydata()[m] - ref.get_ydata()[m])) < 0.2
    plt.close(fig)
    with pytest.raises(ValueError, match="joints must be in 1..9"):
        plotting.plot_joints(runs[:1], joints=(10,))


def test_comparison_draws_each_trajectory_in_each_panel(runs):
    fig = plotting.plot_comparison(runs, "Fig. 5", labels=["a", "b"])
    ax_path, ax_vx, ax_vy, ax_head = fig.axes[:4]
    assert fig.get_suptitle() == "Fig. 5"
    for ax in (ax_path, ax_vx, ax_vy, ax_head):
        assert [ln.get_label() for ln in ax.lines] == ["a", "b"]
    for k, tr in enumerate(runs):
        np.testing.assert_array_equal(ax_path.lines[k].get_xydata(), tr.cm_position)
        np.testing.assert_array_equal(ax_vx.lines[k].get_ydata(), tr.cm_velocity[:, 0])
        np.testing.assert_array_equal(ax_vy.lines[k].get_ydata(), tr.cm_velocity[:, 1])
        np.testing.assert_allclose(ax_head.lines[k].get_ydata(), np.degrees(tr.heading))
        np.testing.assert_array_equal(ax_head.lines[k].get_xdata(), tr.t)
    assert ax_head.get_ylabel() == "orientation [deg]"
    plt.close(fig)


def test_joints_in_the_model_unit_with_references_and_time_range(runs):
    fig = plotting.plot_joints(runs, joints=(1, 5), t_range=(2.0, 6.0))
    for ax, tr in zip(fig.axes, runs):
        scale, unit = plotting.joint_display(tr)
        assert ax.get_ylabel() == f"joint coordinate [{unit}]"
        assert len(ax.lines) == 4                  # two joints, each with its reference
        measured = ax.lines[0::2]
        for ln, j in zip(measured, (1, 5)):
            assert ln.get_label() == f"$\\phi_{{{j}}}$"
            np.testing.assert_allclose(ln.get_ydata(), scale * tr.joint_coordinates[:, j - 1])
        assert ax.get_xlim() == (2.0, 6.0)
    # what the models' joint layouts declare: revolute in rad (shown in deg), prismatic in m
    assert plotting.joint_display(runs[0]) == (180.0 / math.pi, "deg")
    assert plotting.joint_display(runs[1]) == (1.0, "m")
    plt.close(fig)
    fig = plotting.plot_joints(runs[1], joints=(3,), reference=False)
    assert len(fig.axes[0].lines) == 1 and "reference" not in fig.axes[0].get_title()
    plt.close(fig)


def test_power_lines_are_the_trajectory_power(runs):
    fig = plotting.plot_power(runs, t_range=(1.0, 7.0))
    ax = fig.axes[0]
    assert len(ax.lines) == 2 * len(runs)
    for k, tr in enumerate(runs):
        signed, absolute = ax.lines[2 * k], ax.lines[2 * k + 1]
        np.testing.assert_array_equal(signed.get_ydata(), tr.power)
        np.testing.assert_array_equal(absolute.get_ydata(), tr.absolute_power)
        assert absolute.get_color() == signed.get_color()
        assert np.all(absolute.get_ydata() >= np.abs(signed.get_ydata()) - 1e-12)
    assert ax.get_xlim() == (1.0, 7.0)
    plt.close(fig)
    fig = plotting.plot_power(runs[0], absolute=False)
    assert len(fig.axes[0].lines) == 1
    plt.close(fig)


def test_head_trace_draws_the_head_and_the_mean_joint(runs):
    tr = runs[0]
    fig = plotting.plot_head_trace(tr, title="turning")
    ax_p, ax_j = fig.axes
    head, cm = ax_p.lines
    np.testing.assert_array_equal(head.get_xydata(), head_position(tr))
    np.testing.assert_array_equal(cm.get_xydata(), tr.cm_position)
    np.testing.assert_allclose(ax_j.lines[0].get_ydata(),
                               np.degrees(tr.joint_coordinates.mean(axis=1)))
    assert fig.get_suptitle() == "turning"
    plt.close(fig)


def _rc():
    import matplotlib as mpl
    return {k: v for k, v in mpl.rcParams.items() if k != "backend"}


def _animated(runs, fig=None):
    from snakeocp.animation import animate

    fig, anim = animate(runs, fps=1.0, fig=fig)
    anim.update_frame(0)            # rendered once: no "deleted without rendering" warning
    return fig


def test_no_global_style_change_on_import():
    """Importing the plotting modules leaves matplotlib.rcParams as they were."""
    import subprocess
    import sys

    code = ("import matplotlib as mpl; b = dict(mpl.rcParams); "
            "import snakeocp.plotting, snakeocp.animation, snakeocp.sweeps.plots; "
            "assert dict(mpl.rcParams) == b")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.parametrize("make", [
    lambda r: plotting.plot_comparison(r, "test"),
    lambda r: plotting.plot_joints(r),
    lambda r: plotting.plot_power(r),
    lambda r: plotting.plot_head_trace(r[0]),
    lambda r: _animated(r),
])
def test_plot_functions_style_their_figures_without_changing_rcparams(runs, make):
    before = _rc()
    fig = make(runs)
    assert _rc() == before
    # the style was in force while drawing: axes titles at 10 pt (matplotlib: 12)
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert titled and all(ax.title.get_fontsize() == 10 for ax in titled)
    plt.close(fig)


def test_plot_functions_draw_into_the_axes_or_figure_given(runs):
    fig, (a, b) = plt.subplots(1, 2)
    assert plotting.plot_power(runs, ax=b) is fig
    assert len(b.lines) == 2 * len(runs) and not a.lines
    plt.close(fig)
    for make, n_axes in ((lambda f: plotting.plot_comparison(runs, fig=f), 4),
                         (lambda f: plotting.plot_joints(runs, fig=f), len(runs)),
                         (lambda f: plotting.plot_head_trace(runs[0], fig=f), 2),
                         (lambda f: _animated(runs, fig=f), len(runs))):
        fig = plt.figure()
        assert make(fig) is fig and len(fig.axes) == n_axes
        plt.close(fig)
