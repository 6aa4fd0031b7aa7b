"""The monodromy matrix from the reduced closed loop's variational equations
(snakeocp.analysis.reduced_monodromy) against IDAS's sensitivities of the full
loop, and its fallback to them. Evaluated on the VM (compile_function hands the
graph back when compilation is off), control-oriented model with N = 4."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from snakeocp import compiled
from snakeocp.analysis import find_periodic_orbit, period_map
from snakeocp.analysis import reduced_monodromy
from snakeocp.gaits import Gait, JointPD, gait_parameter_vector
from snakeocp.models import make_model
from snakeocp.params import ComplexParams, paper_params

GAIT = Gait("lateral", amplitude=0.04, frequency=2.0, phase_shift=0.7)


@pytest.fixture(scope="module")
def model():
    return make_model("control-oriented", paper_params("control-oriented", 4))


@pytest.fixture(scope="module")
def idas_orbit(model):
    """The orbit with IDAS's forward sensitivities (the path with compilation off)."""
    return find_periodic_orbit(model, GAIT, JointPD(), tol=1e-9, integrator_tol=1e-11)


def _inputs(model, orbit):
    y = np.concatenate([orbit.reduced_state, [0.0, 0.0, 0.0]])
    g = gait_parameter_vector(GAIT, JointPD(), model.n_links, 0.0)
    return y, np.concatenate([model.params_vector(None), g])


def _moduli(orbit):
    return np.sort([f["modulus"] for f in orbit.floquet])


def test_reduced_monodromy_agrees_with_idas_sensitivities(model, idas_orbit):
    """Same period map and monodromy as IDAS at 1e-11 on the full loop (a different
    integrator on different equations: joints in closed form, body by RK4)."""
    y, P = _inputs(model, idas_orbit)
    yT, J = reduced_monodromy.period_map_and_monodromy(model, y, P)
    yT_idas = period_map(model, GAIT, JointPD(), y, tol=1e-11)
    assert np.max(np.abs(yT - yT_idas)) < 1e-9
    J_idas = idas_orbit.monodromy
    assert np.all(np.abs(J - J_idas) <= 1e-9 + 1e-7 * np.abs(J_idas))
    assert np.max(np.abs(J_idas)) > 0.1


def test_joint_block_is_the_pd_flow(model, idas_orbit):
    """In (phi, phi_dot) the joint block is expm(A_e T) on every joint, and the
    joints do not feel the body (zero block): eq. (41) decouples them."""
    y, P = _inputs(model, idas_orbit)
    _, J = reduced_monodromy.period_map_and_monodromy(model, y, P)
    nu = model.n_u
    kp, kd = JointPD().kp, JointPD().kd
    E = expm(np.array([[0.0, 1.0], [-kp, -kd]]) * GAIT.period)
    joint = J[:2 * nu, :2 * nu]
    assert np.allclose(joint, np.kron(E, np.eye(nu)), rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(J[:2 * nu, 2 * nu:])) < 1e-15


def test_mesh_ends_on_the_period_with_a_listed_step_count():
    D = reduced_monodromy.mesh_data(math.pi, 200.0, 50.0, 2.0)
    assert D.shape[0] == reduced_monodromy.STEP_DATA_ROWS
    assert D.shape[1] in reduced_monodromy.STEP_COUNTS
    t, h = D[0], D[1]
    assert t[0] == 0.0 and math.isclose(t[-1] + h[-1], math.pi, rel_tol=1e-14)
    assert np.all(h > 0) and h[0] < h[-1] / 5               # graded near t = 0


def test_applies_only_to_the_acceleration_pd_with_joint_states(model):
    assert reduced_monodromy.applies(model, "acceleration")
    assert not reduced_monodromy.applies(model, "torque")
    assert not reduced_monodromy.applies(make_model("complex", ComplexParams.paper(3)),
                                         "acceleration")


def test_shooting_on_the_reduced_monodromy_finds_the_idas_orbit(model, idas_orbit,
                                                                 monkeypatch):
    """With compilation on, shooting takes its Jacobian from the reduced loop: the
    same orbit and Floquet moduli as with IDAS's sensitivities."""
    monkeypatch.setattr(compiled, "enabled", lambda: True)
    model_on = make_model("control-oriented", paper_params("control-oriented", 4))
    o = find_periodic_orbit(model_on, GAIT, JointPD(), tol=1e-9, integrator_tol=1e-11)
    assert o.success
    assert np.max(np.abs(o.reduced_state - idas_orbit.reduced_state)) < 1e-9
    assert np.max(np.abs(_moduli(o) - _moduli(idas_orbit))) < 1e-9
    assert [f["mode"] for f in o.floquet] == [f["mode"] for f in idas_orbit.floquet]
    J_idas = idas_orbit.monodromy           # the reduced loop's, not IDAS's own:
    assert not np.array_equal(o.monodromy, J_idas)
    assert np.all(np.abs(o.monodromy - J_idas) <= 1e-9 + 1e-7 * np.abs(J_idas))


def test_too_coarse_a_mesh_falls_back_to_idas(model, idas_orbit, monkeypatch):
    """A mesh of 8 RK4 steps strays from IDAS's period map (by 2e-4, the guard
    allows 1e-8); the guard notices and the monodromy is IDAS's own."""
    y, P = _inputs(model, idas_orbit)
    monkeypatch.setattr(reduced_monodromy, "STEP_COUNTS", (8,))
    monkeypatch.setattr(reduced_monodromy, "_step_sizes", lambda t, rates, omega: 1.0 + 0 * t)
    yT, _ = reduced_monodromy.period_map_and_monodromy(model, y, P)
    assert np.max(np.abs(yT - period_map(model, GAIT, JointPD(), y, tol=1e-11))) > 1e-5
    _assert_idas_monodromy(idas_orbit, monkeypatch)


def test_a_period_beyond_the_largest_mesh_falls_back_to_idas(model, idas_orbit,
                                                              monkeypatch):
    y, P = _inputs(model, idas_orbit)
    monkeypatch.setattr(reduced_monodromy, "STEP_COUNTS", (4,))
    with pytest.raises(ValueError, match="more than 4"):
        reduced_monodromy.period_map_and_monodromy(model, y, P)
    _assert_idas_monodromy(idas_orbit, monkeypatch)


def _assert_idas_monodromy(idas_orbit, monkeypatch):
    monkeypatch.setattr(compiled, "enabled", lambda: True)
    model_on = make_model("control-oriented", paper_params("control-oriented", 4))
    o = find_periodic_orbit(model_on, GAIT, JointPD(), tol=1e-9, integrator_tol=1e-11)
    assert np.array_equal(o.monodromy, idas_orbit.monodromy)


@pytest.mark.parametrize("kp, kd", [(200.0, 10.0), (100.0, 20.0)],
                         ids=["underdamped", "repeated-root"])
def test_other_gains_agree_with_idas_sensitivities(model, kp, kd):
    """Complex error roots (-5 +- 13.2i: the mesh resolves the oscillation) and a
    double root (expm without an eigenbasis) give IDAS's monodromy too."""
    pd = JointPD(kp, kd)
    orbit = find_periodic_orbit(model, GAIT, pd, tol=1e-9, integrator_tol=1e-11)
    y = np.concatenate([orbit.reduced_state, [0.0, 0.0, 0.0]])
    P = np.concatenate([model.params_vector(None),
                        gait_parameter_vector(GAIT, pd, model.n_links, 0.0)])
    yT, J = reduced_monodromy.period_map_and_monodromy(model, y, P)
    assert np.max(np.abs(yT - period_map(model, GAIT, pd, y, tol=1e-11))) < 1e-9
    assert np.all(np.abs(J - orbit.monodromy) <= 1e-9 + 1e-7 * np.abs(orbit.monodromy))
    E = expm(np.array([[0.0, 1.0], [-kp, -kd]]) * GAIT.period)
    nu = model.n_u
    assert np.allclose(J[:2 * nu, :2 * nu], np.kron(E, np.eye(nu)), rtol=1e-11,
                       atol=1e-12 * np.max(np.abs(E)))
