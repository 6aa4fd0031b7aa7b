"""Linearisation and the straight equilibria of both models."""


import numpy as np
import pytest

from snakeocp.analysis import (analyse_straight, finite_difference_jacobian, linearise,
                               linearise_closed_loop, pd_eigenvalues, straight_state)
from snakeocp.models import make_model

MODELS = ("complex", "control-oriented")


@pytest.fixture(scope="module", params=MODELS)
def model(request):
    return make_model(request.param)


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_linearisation_matches_central_differences(model):
    """Exact Jacobians of model.ode and model.outputs agree with central differences
    at a generic (curved, moving) state to 1e-6 relative."""
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.3, size=model.n_x)
    u = rng.normal(scale=0.5, size=model.n_u)
    p = model.default_params
    sys = linearise(model, x, u)
    f_x = lambda z: np.array(model.ode(0.0, z, u, p)).ravel()
    f_u = lambda w: np.array(model.ode(0.0, x, w, p)).ravel()
    assert _rel(sys.A, finite_difference_jacobian(f_x, x, 1e-5)) < 1e-6
    assert _rel(sys.B, finite_difference_jacobian(f_u, u, 1e-5)) < 1e-6
    heading = list(sys.output_labels).index("heading")
    y_x = lambda z: np.array(model.outputs(z, u, p)[2]).ravel()
    assert _rel(sys.C[heading], finite_difference_jacobian(y_x, x, 1e-5)[0]) < 1e-6


def test_state_space_carries_names(model):
    sys = linearise(model, np.zeros(model.n_x))
    assert list(sys.state_labels) == list(model.state_names)
    assert list(sys.input_labels) == list(model.input_names)
    assert "forward_velocity" in sys.output_labels and "phi1" in sys.output_labels
    with pytest.raises(ValueError, match="x must have"):
        linearise(model, np.zeros(3))


def test_rest_eigenvalues_marginal_configuration_and_damped_velocities(model):
    """At rest in open loop: nothing depends on the configuration (no joint
    stiffness, cyclic position and heading) -> n_q zero eigenvalues; the fluid damps
    every velocity -> n_q eigenvalues with negative real part."""
    sys = linearise(model, straight_state(model), balance=True)
    w = np.linalg.eigvals(sys.A)
    assert np.sum(np.abs(w) < 1e-9) == model.n_q
    assert np.all(w[np.abs(w) >= 1e-9].real < -1e-3)


def test_closed_loop_joint_modes_are_the_pd_roots(model):
    """With the PD (41) on commanded accelerations the joint error obeys
    e'' + kd e' + kp e = 0 exactly, at rest and in straight motion."""
    kp, kd = 200.0, 50.0
    s = pd_eigenvalues(kp, kd)
    for U in (0.0, 0.15):
        cl = linearise_closed_loop(model, straight_state(model, U), kp=kp, kd=kd, balance=True)
        w = np.linalg.eigvals(cl.A)
        for root in s:
            assert np.sum(np.abs(w - root) < 1e-6 * abs(root)) == model.n_u
        # three cyclic coordinates remain marginal: heading, p_x, p_y
        assert np.sum(np.abs(w) < 1e-9) == 3
        assert np.all(w[np.abs(w) >= 1e-9].real < 0)


def test_free_joints_flutter_in_straight_motion(model):
    """Towed straight at U > 0 with free joints the shape is unstable (the
    velocity-proportional fluid forces feed joint motion); at rest it is not."""
    rest = np.linalg.eigvals(linearise(model, straight_state(model, 0.0), balance=True).A)
    moving = np.linalg.eigvals(linearise(model, straight_state(model, 0.15), balance=True).A)
    assert rest.real.max() < 1e-9
    assert moving.real.max() > 1e-2


def test_shape_controllable_forward_motion_not_to_first_order(model):
    """Joint inputs reach every shape direction (Gramian full rank), but not the
    forward velocity: to first order about straight motion propulsion is absent,
    thrust is quadratic in the shape (which is why averaging gives alpha^2)."""
    res = analyse_straight(model, forward_velocity=0.15)
    for label in ("rest", "moving"):
        c = res.controllability[label]
        assert c["rank"] == c["dimension"] == 2 * model.n_u
        assert np.isfinite(c["gramian_condition_number"])
    fwd = "p_x_dot" if model.name == "complex" else "v_t"
    assert fwd in res.controllability["moving"]["uncontrollable_directions"]
    assert res.controllability["moving"]["full_state_rank"] == model.n_x - 2


def test_balance_force_changes_only_the_drag_term(model):
    """At rest the balancing force is zero, so both linearisations coincide."""
    x = straight_state(model)
    assert np.allclose(linearise(model, x).A, linearise(model, x, balance=True).A, atol=1e-12)
