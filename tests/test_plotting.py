"""Figures: units on every axis, one style, the paper's layout."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from snakeocp import plotting
from snakeocp.gaits import Gait, OffsetSchedule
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
