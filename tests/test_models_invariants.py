"""Physics both models must keep: momentum, energy, symmetry, signs."""

import math

import casadi as ca
import numpy as np
import pytest

from snakeocp import (ComplexParams, ControlOrientedParams, complex_model,
                      control_oriented_model)
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.simulate import simulate

ZERO_INPUT = JointPD(0.0, 0.0, "torque")
NO_GAIT = Gait("lateral", 0.0)


def _no_fluid_complex(n=5):
    with pytest.warns(UserWarning, match="no forward propulsion"):
        return ComplexParams.from_geometry(n_links=n, c_t=0.0, c_n=0.0, mu_n=0.0,
                                           lambda_1=0.0, lambda_2=0.0, lambda_3=0.0)


def _random_shape(rng, n, speed=1.0):
    x = np.zeros(2 * (n + 2))
    x[:n] = rng.uniform(-0.6, 0.6, n)
    x[n + 2:2 * n + 2] = rng.normal(scale=speed, size=n)
    return x


def test_no_fluid_momentum_and_energy_conserved():
    n = 5
    params = _no_fluid_complex(n)
    model = complex_model(params)
    rng = np.random.default_rng(0)
    x0 = _random_shape(rng, n, speed=2.0)           # CM at rest, links spinning
    tr = simulate(model, NO_GAIT, ZERO_INPUT, timepts=np.linspace(0, 5, 51), x0=x0,
                  params=params, rtol=1e-11, atol=1e-11)
    # linear momentum N m pdot stays zero: the CM stays put
    assert np.max(np.abs(tr.cm_velocity)) < 1e-9
    assert np.max(np.abs(tr.cm_position)) < 1e-9
    # the links did move
    assert np.ptp(tr.link_angles[:, 0]) > 0.5
    energy = np.array([float(model.energy(x, params.vector())) for x in tr.x])
    assert np.max(np.abs(energy - energy[0])) < 1e-8 * energy[0]


def _angular_momentum(model, params, x):
    xs = ca.SX.sym("x", model.n_x)
    outs = model.outputs(xs, ca.DM.zeros(model.n_u), params.vector())
    X, Y, th = outs[4], outs[5], outs[6]
    q_dot = model.kinematics(xs, params.vector())
    nq = model.n_q
    Xd = ca.jacobian(X, xs[:nq]) @ q_dot
    Yd = ca.jacobian(Y, xs[:nq]) @ q_dot
    thd = ca.jacobian(th, xs[:nq]) @ q_dot
    L = params.mass * ca.sum1(X * Yd - Y * Xd) + params.inertia * ca.sum1(thd)
    return float(ca.Function("L", [xs], [L])(x))


def test_no_fluid_angular_momentum_conserved():
    n = 4
    params = _no_fluid_complex(n)
    model = complex_model(params)
    x0 = _random_shape(np.random.default_rng(5), n, speed=1.5)
    tr = simulate(model, NO_GAIT, ZERO_INPUT, timepts=np.linspace(0, 4, 21), x0=x0,
                  params=params, rtol=1e-11, atol=1e-11)
    L = [_angular_momentum(model, params, x) for x in tr.x]
    assert abs(L[0]) > 1e-3
    assert np.max(np.abs(np.array(L) - L[0])) < 1e-8


def _energy_rate_terms(model, params):
    """dE/dt along the zero-input dynamics, and the balance it must equal."""
    n = model.n_links
    p = params.vector()
    x = ca.SX.sym("x", model.n_x)
    E = model.energy(x, p)
    xdot = model.ode(0, x, ca.DM.zeros(n - 1), p)
    dE = ca.jacobian(E, x) @ xdot
    outs = model.outputs(x, ca.DM.zeros(n - 1), p)
    X, Y, th = outs[4], outs[5], outs[6]
    qd = x[n + 2:]
    Xd = ca.jacobian(X, x[:n + 2]) @ qd
    Yd = ca.jacobian(Y, x[:n + 2]) @ qd
    thd = x[n + 2:2 * n + 2]
    vt = ca.cos(th) * Xd + ca.sin(th) * Yd
    vn = -ca.sin(th) * Xd + ca.cos(th) * Yd
    dissipation = (params.c_t * ca.sumsqr(vt) + params.c_n * ca.sumsqr(vn)
                   + params.lambda_2 * ca.sumsqr(thd)
                   + params.lambda_3 * ca.sum1(ca.fabs(thd) ** 3))
    # the added-mass force of eq. (2a-c) lacks the Kirchhoff terms; it does work
    # -mu_n theta_dot v_t v_n on each link (docs/complex-model.md, section 5)
    gyro = -params.mu_n * ca.sum1(thd * vt * vn)
    return ca.Function("rates", [x], [dE, -dissipation + gyro, ca.mmax(ca.fabs(thd)),
                                      dE, -dissipation])


def test_energy_balance_identity_with_fluid():
    params = ComplexParams.from_geometry(n_links=6)
    model = complex_model(params)
    rates = _energy_rate_terms(model, params)
    rng = np.random.default_rng(2)
    for _ in range(200):
        x = np.concatenate([rng.uniform(-1, 1, 8), rng.normal(scale=2, size=8)])
        dE, balance, _ = (float(v) for v in rates(x)[:3])
        assert abs(dE - balance) < 1e-10 * max(1.0, abs(dE))


def test_energy_never_increases_below_the_rate_bound():
    """With u = 0, dE/dt <= 0 whenever every |theta_dot_i| <= 2 sqrt(c_t c_n)/mu_n
    (5.3 rad/s for the paper's coefficients): the drag quadratic form then dominates
    the added-mass work (docs/complex-model.md)."""
    params = ComplexParams.paper(6)
    model = complex_model(params)
    rates = _energy_rate_terms(model, params)
    bound = 2 * math.sqrt(params.c_t * params.c_n) / params.mu_n
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(3000):
        x = np.concatenate([rng.uniform(-1, 1, 8), rng.normal(scale=2.0, size=8)])
        dE, _, thd_max = (float(v) for v in rates(x)[:3])
        if thd_max <= bound:
            checked += 1
            assert dE <= 1e-12
    assert checked > 1000


def test_energy_decays_along_zero_input_runs():
    params = ComplexParams.paper(6)
    model = complex_model(params)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x0 = _random_shape(rng, 6, speed=1.0)
        x0[6 + 8:] = rng.normal(scale=0.3, size=2)        # CM moving too
        tr = simulate(model, NO_GAIT, ZERO_INPUT, timepts=np.linspace(0, 10, 401), x0=x0,
                      params=params, rtol=1e-10, atol=1e-10)
        E = np.array([float(model.energy(x, params.vector())) for x in tr.x])
        assert np.all(np.diff(E) <= 1e-12 * E[0])
        assert E[-1] < 0.5 * E[0]


def test_paper_added_mass_can_inject_energy_at_high_rates():
    """The flip side of the bound: eq. (2a-c) is not dissipative for fast rotation."""
    params = ComplexParams.paper(6)
    model = complex_model(params)
    rates = _energy_rate_terms(model, params)
    rng = np.random.default_rng(5)
    gains = []
    for _ in range(500):
        x = np.concatenate([rng.uniform(-1, 1, 8), rng.normal(scale=30.0, size=8)])
        dE, balance, thd_max = (float(v) for v in rates(x)[:3])
        if dE > 0:
            gains.append(thd_max)
    assert gains and min(gains) > 2 * math.sqrt(params.c_t * params.c_n) / params.mu_n


def _mirror_complex(x, n):
    y = x.copy()
    y[:n] *= -1
    y[n + 1] *= -1
    y[n + 2:2 * n + 2] *= -1
    y[2 * n + 3] *= -1
    return y


def _mirror_co(x, n):
    y = x.copy()
    y[:n - 1] *= -1          # phi
    y[n - 1] *= -1           # theta
    y[n + 1] *= -1           # p_y
    y[n + 2:2 * n + 1] *= -1  # v_phi
    y[2 * n + 1] *= -1       # v_theta
    y[2 * n + 3] *= -1       # v_n
    return y


@pytest.mark.parametrize("which", ["complex", "control-oriented"])
def test_mirrored_gait_gives_mirrored_trajectory(which):
    n = 6
    rng = np.random.default_rng(11)
    if which == "complex":
        model, alpha = complex_model(ComplexParams.paper(n)), math.radians(20)
        x0 = _random_shape(rng, n, 0.3)
        mirror = _mirror_complex
    else:
        model, alpha = control_oriented_model(ControlOrientedParams.paper(n)), 0.05
        x0 = np.concatenate([rng.normal(scale=0.01, size=n + 2),
                             rng.normal(scale=0.02, size=n + 2)])
        mirror = _mirror_co
    gait = Gait("eel", alpha, 2.0, 0.7, OffsetSchedule(((3.0, 8.0, alpha / 5),)))
    t = np.linspace(0, 12, 121)
    a = simulate(model, gait, timepts=t, x0=x0, rtol=1e-10, atol=1e-10)
    b = simulate(model, gait.mirrored(), timepts=t, x0=mirror(x0, n), rtol=1e-10, atol=1e-10)
    assert abs(a.heading[-1]) > 0.02                      # it did turn
    np.testing.assert_allclose(b.cm_position[:, 0], a.cm_position[:, 0], atol=1e-7)
    np.testing.assert_allclose(b.cm_position[:, 1], -a.cm_position[:, 1], atol=1e-7)
    np.testing.assert_allclose(b.heading, -a.heading, atol=1e-7)
    np.testing.assert_allclose(b.u, -a.u, atol=1e-6)


@pytest.mark.parametrize("which", ["complex", "control-oriented"])
def test_rotated_initial_pose_gives_rotated_trajectory(which):
    n, psi = 5, 0.9
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s], [s, c]])
    if which == "complex":
        model, alpha = complex_model(ComplexParams.paper(n)), math.radians(25)
        x0 = _random_shape(np.random.default_rng(1), n, 0.3)
        x0[n + 2 + n:] = [0.05, -0.02]
        xr = x0.copy()
        xr[:n] += psi
        xr[n:n + 2] = R @ x0[n:n + 2] + [0.4, -1.0]        # rotated and shifted
        xr[2 * n + 2:] = R @ x0[2 * n + 2:]
    else:
        model, alpha = control_oriented_model(ControlOrientedParams.paper(n)), 0.05
        x0 = np.zeros(2 * n + 4)
        x0[2 * n + 2] = 0.05
        xr = x0.copy()
        xr[n - 1] += psi
        xr[n:n + 2] = [0.4, -1.0]
    gait = Gait("lateral", alpha, 2.1, 0.7, OffsetSchedule(((2.0, 6.0, alpha / 4),)))
    t = np.linspace(0, 10, 101)
    a = simulate(model, gait, timepts=t, x0=x0, rtol=1e-10, atol=1e-10)
    b = simulate(model, gait, timepts=t, x0=xr, rtol=1e-10, atol=1e-10)
    expected = (a.cm_position - a.cm_position[0]) @ R.T + b.cm_position[0]
    np.testing.assert_allclose(b.cm_position, expected, atol=1e-7)
    np.testing.assert_allclose(b.heading, a.heading + psi, atol=1e-7)
    np.testing.assert_allclose(b.u, a.u, atol=1e-6)


@pytest.mark.parametrize("which", ["complex", "control-oriented"])
def test_positive_actuation_increases_its_joint(which):
    n = 6
    model = (complex_model(ComplexParams.paper(n)) if which == "complex"
             else control_oriented_model(ControlOrientedParams.paper(n)))
    p = model.default_params
    S = model.joint_selector
    rng = np.random.default_rng(8)
    for trial in range(20):
        x = np.zeros(model.n_x) if trial == 0 else rng.normal(scale=0.2, size=model.n_x)
        base = np.array(model.ode(0, x, np.zeros(n - 1), p)).ravel()[model.n_q:]
        for j in range(n - 1):
            u = np.zeros(n - 1)
            u[j] = 1.0
            acc = np.array(model.ode(0, x, u, p)).ravel()[model.n_q:]
            assert (S @ (acc - base))[j] > 0


@pytest.mark.parametrize("which,alpha", [("complex", math.radians(20)),
                                         ("control-oriented", 0.05)])
def test_positive_offset_turns_counter_clockwise(which, alpha):
    """Proposition 1, on both models: the sign of phi_0 sets the turning direction."""
    n = 10
    model = (complex_model(ComplexParams.paper(n)) if which == "complex"
             else control_oriented_model(ControlOrientedParams.paper(n)))
    t = np.linspace(0, 30, 301)
    turn = {}
    for sign in (+1, -1):
        gait = Gait("lateral", alpha, math.radians(120), math.radians(40),
                    OffsetSchedule(((10.0, 30.0, sign * alpha / 6),)))
        tr = simulate(model, gait, timepts=t, rtol=1e-7, atol=1e-7)
        turn[sign] = tr.heading_change((12.0, 30.0))
    assert turn[+1] > math.radians(10)
    assert turn[-1] < -math.radians(10)



def test_kirchhoff_added_mass_never_increases_energy():
    """With the Kirchhoff added mass the fluid does no net work: dE/dt is exactly minus
    the drag dissipation at every state, however fast."""
    params = ComplexParams.paper(6)
    model = complex_model(params, added_mass="kirchhoff")
    rates = _energy_rate_terms(model, params)
    rng = np.random.default_rng(6)
    for scale in (1.0, 30.0):
        for _ in range(300):
            xs = np.concatenate([rng.uniform(-1, 1, 8), rng.normal(scale=scale, size=8)])
            dE, minus_dissipation = (float(v) for v in rates(xs)[3:5])
            assert dE == pytest.approx(minus_dissipation, rel=1e-9, abs=1e-12)
            assert dE <= 1e-12 * max(1.0, abs(dE))
