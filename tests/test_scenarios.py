"""The paper's Figs. 5 and 6, qualitatively, and the integrators against each other."""

import math

import numpy as np
import pytest

from snakeocp import make_model
from snakeocp.reproduce import run_scenario


@pytest.fixture(scope="module")
def fig_runs():
    runs = {}
    for fig in ("fig5", "fig6"):
        for name in ("complex", "control-oriented"):
            runs[fig, name] = run_scenario(fig, name, rtol=1e-7, atol=1e-7)
    return runs


@pytest.mark.parametrize("fig", ["fig5", "fig6"])
@pytest.mark.parametrize("name", ["complex", "control-oriented"])
def test_swims_along_x_then_turns_ccw_then_cw(fig_runs, fig, name):
    traj, summary = fig_runs[fig, name]
    assert traj.success
    k40 = np.searchsorted(traj.t, 40.0)
    # straight swimming along +x before the first offset
    assert traj.cm_position[k40, 0] > 1.0
    assert abs(traj.cm_position[k40, 1]) < 0.05 * traj.cm_position[k40, 0]
    assert summary["mean_forward_velocity"] > 0.02
    turn1, turn2 = (t["heading_change"] for t in summary["turns"])
    assert turn1 > math.radians(10)            # counter-clockwise during [40, 70] s
    assert turn2 < -math.radians(10)           # clockwise during [130, 160] s
    # between the turns the heading holds
    assert abs(traj.heading_change((75.0, 130.0))) < 0.1 * abs(turn1)


def test_models_agree_qualitatively(fig_runs):
    """Lateral undulation is faster than eel-like motion in both models, and the
    control-oriented model (paper coefficients) is within 30% of the complex one."""
    for name in ("complex", "control-oriented"):
        v5 = fig_runs["fig5", name][1]["mean_forward_velocity"]
        v6 = fig_runs["fig6", name][1]["mean_forward_velocity"]
        assert v5 > 2 * v6
    for fig in ("fig5", "fig6"):
        vc = fig_runs[fig, "complex"][1]["mean_forward_velocity"]
        vco = fig_runs[fig, "control-oriented"][1]["mean_forward_velocity"]
        assert 0.7 < vco / vc < 1.3


@pytest.mark.parametrize("name", ["complex", "control-oriented"])
def test_idas_and_cvodes_agree_and_converge(name):
    model = make_model(name)
    final = {}
    for solver in ("idas", "cvodes"):
        for tol in (1e-6, 1e-8):
            traj, _ = run_scenario("fig5", name, solver=solver, rtol=tol, atol=tol,
                                   model=model)
            final[solver, tol] = traj.cm_position[-1]
    ref, _ = run_scenario("fig5", name, solver="idas", rtol=1e-11, atol=1e-11, model=model)
    ref = ref.cm_position[-1]
    assert np.linalg.norm(final["idas", 1e-8] - final["cvodes", 1e-8]) < 1e-5
    for solver in ("idas", "cvodes"):
        err6 = np.linalg.norm(final[solver, 1e-6] - ref)
        err8 = np.linalg.norm(final[solver, 1e-8] - ref)
        assert err8 < err6 / 5
        assert err8 < 1e-5
