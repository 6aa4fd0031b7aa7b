"""The linearised LOS loop with the joint PD and the sideslip (snakeocp.guidance.linear).

The loop's matrix is checked against its characteristic polynomial derived by
hand from the transfer functions, and against (L3) when the joints are ideal and
there is no sideslip; the sideslip it needs is measured on the model, and the
loop's slowest poles are checked against the Floquet multipliers of the
converged path-following orbit (shooting on the full model), with a negative
control: without the sideslip they do not agree.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from snakeocp.gaits import JointPD
from snakeocp.guidance import (find_path_orbit, linear_los_matrix, linear_los_poles,
                               turning_coefficients, turning_response)

A, B = turning_coefficients()


@pytest.fixture(scope="module")
def lateral():
    from snakeocp.guidance.experiments import path_following_setup

    return path_following_setup("control-oriented", pattern="lateral")


def _law(setup):
    """The law that (L5) models: the first design's (raw heading, triple pole)."""
    from snakeocp.guidance.experiments import first_design

    return first_design(setup).law


@pytest.mark.parametrize("sideslip", [0.0, 0.7, -0.9])
def test_loop_matrix_has_the_characteristic_polynomial_of_the_transfer_functions(
        lateral, sideslip):
    """det(sI - M) = s^2 (s + a)(s^2 + k_d s + k_p) + k_p [b U s (k_theta + k_omega s)
    + (k_theta U / Delta)(b U + c s (s + a))], from e = U (theta + c phi)/s,
    theta = b U phi / (s (s + a)) and the PD's phi (s^2 + k_d s + k_p) = k_p phi_c."""
    law, U, pd = _law(lateral), 0.31, JointPD(150.0, 30.0)
    kt, ko, D = law.heading.k_theta, law.heading.k_omega, law.lookahead
    lhs = np.polymul(np.polymul([1.0, 0.0, 0.0], [1.0, A]), [1.0, pd.kd, pd.kp])
    rhs = pd.kp * np.polyadd(np.polymul([B * U * ko, B * U * kt], [1.0, 0.0]),
                             (kt * U / D) * np.polyadd([B * U],
                                                       sideslip * np.array([1.0, A, 0.0])))
    expected = np.polyadd(lhs, rhs)
    got = np.poly(linear_los_matrix(A, B, U, law, sideslip=sideslip, controller=pd))
    assert np.allclose(got, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


def test_ideal_joints_without_sideslip_give_the_triple_pole_of_L3(lateral):
    """With the joints realising the offset at once and no sideslip the loop is
    (L3), s^3 + 2 zeta w_n s^2 + w_n^2 s + w_n^2 U / Delta, whose designed triple
    pole is (s + 3U/Delta)^3; a stiff joint PD approaches it."""
    law = _law(lateral)
    U, p = lateral.speed, 3 * lateral.speed / law.lookahead
    M = linear_los_matrix(A, B, U, law, controller=False)
    assert M.shape == (3, 3)
    assert np.allclose(np.poly(M), np.poly([-p, -p, -p]), rtol=1e-10, atol=1e-12)
    # a triple root splits as eps^(1/3) under a perturbation eps; their mean moves as eps
    stiff = linear_los_poles(A, B, U, law, controller=JointPD(1e6, 2e3))[:3]
    assert abs(np.mean(stiff) + p) < 0.01 * p
    assert np.max(np.abs(stiff + p)) < 0.15 * p
    slow = linear_los_poles(A, B, U, law)[:3]             # the default PD: visibly apart
    assert abs(np.mean(slow) + p) > 0.05 * p


def test_refuses_a_torque_pd_and_a_zero_speed(lateral):
    law = _law(lateral)
    with pytest.raises(ValueError, match="acceleration"):
        linear_los_matrix(A, B, 0.3, law, controller=JointPD(kind="torque"))
    with pytest.raises(ValueError, match="speed"):
        linear_los_poles(A, B, 0.0, law)
    with pytest.raises(ValueError, match="offset"):
        turning_response(lateral.model, lateral.gait, offset=0.0)
    with pytest.raises(ValueError, match="too tight a turn"):
        turning_response(lateral.model, lateral.gait, settle_periods=2,
                         params=lateral.params.replace(c_n=10 * lateral.params.c_n))


def test_steady_turn_of_the_control_oriented_model(lateral):
    """Its steady turning rate is (H1)'s b U / a per unit offset at its own speed
    (to 3 %), and its CM moves into the turn (sideslip > 0) whatever its positive
    coefficients: eq. (40h) couples v_n to v_t ebar^T phi with a positive factor."""
    m, g = lateral.model, lateral.gait
    base = turning_response(m, g, params=lateral.params)
    assert base.turn_rate_per_offset == pytest.approx(B * base.speed / A, rel=0.03)
    mirrored = turning_response(m, g.mirrored(), params=lateral.params, offset=-base.offset)
    assert mirrored.turn_rate == pytest.approx(-base.turn_rate, rel=1e-6)
    assert mirrored.sideslip == pytest.approx(-base.sideslip, rel=1e-6)
    c = lateral.params
    for change in ({"c_t": 0.5 * c.c_t}, {"c_t": 3 * c.c_t}, {"c_n": 1.2 * c.c_t},
                   {"c_n": 2 * c.c_n}, {"mu_n": 0.01}, {"mu_n": 40.0}, {"mass": 5 * c.mass}):
        r = turning_response(m, g, params=c.replace(**change), settle_periods=8,
                             offset=math.radians(1.0))
        assert r.turn_rate > 0 and r.sideslip_per_offset > 0.1, (change, r)


def test_the_sideslip_is_what_the_linear_loop_needs_to_match_the_floquet_pair(lateral):
    """The slowest pair of the linear loop, with the sideslip and the along-path
    speed measured on the model, is the slowest Floquet pair of the converged LOS
    orbit (log(mu)/T) to 0.01 1/s; without the sideslip it is off by more than 0.03."""
    s, law = lateral, _law(lateral)
    T = s.gait.period
    from snakeocp.guidance.experiments import run_setup

    res = run_setup(s, t_final=40 * T, dt=T / 60, law=law)
    y = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    orbit = find_path_orbit(s.model, s.gait, law, params=s.params, controller=s.controller,
                            initial=y)
    mu = next(f for f in orbit.floquet if not f["trivial"])
    rate = np.log(complex(mu["real"], abs(mu["imag"]))) / T
    U = orbit.advance_per_period / T
    slip = turning_response(s.model, s.gait, s.controller, s.params).sideslip_per_offset

    def slowest(c):
        z = linear_los_poles(A, B, U, law, sideslip=c, controller=s.controller)[0]
        return complex(z.real, abs(z.imag))

    assert abs(slowest(slip) - rate) < 0.01, (slowest(slip), rate)
    assert abs(slowest(0.0) - rate) > 0.03, (slowest(0.0), rate)
    assert math.isclose(abs(rate.imag), abs(slowest(slip).imag), abs_tol=0.01)


# ------------------------------------------------------- a schedule's turn drag in the loop
def test_turn_drag_in_the_loop_is_the_schedules_coefficients_at_the_laws_offset(lateral):
    """With a turn drag the outer loop's accelerations at a state are those of the
    plain loop run with calibration.turn_drag_params at r = phi_0(x) / alpha (c_t and
    c_n raised alike), to 1e-12; without it the law and its graph are unchanged."""
    import dataclasses

    from snakeocp.calibration.scheduled_run import turn_drag_params
    from snakeocp.closedloop.outer import outer_loop_functions
    from snakeocp.gaits import gait_parameter_vector
    from snakeocp.guidance import start_state

    s = lateral
    plain = _law(s)
    drag = dataclasses.replace(plain, turn_drag=6.0, amplitude=s.gait.amplitude)
    assert plain.structure != drag.structure and len(drag.param_names) == 10
    m, p = s.model, s.model.params_vector(s.params)
    rng = np.random.default_rng(13)
    x = start_state(m, (0.3, 1.2), 0.4) + 0.05 * rng.standard_normal(m.n_x)
    g = gait_parameter_vector(s.gait, s.controller, m.n_links, 0.0)
    seg = [0.0, 0.0, 0.0]
    f_drag, f_plain = (outer_loop_functions(m, law) for law in (drag, plain))
    w_drag, w_plain = drag.parameter_vector(seg), plain.parameter_vector(seg)
    phi0 = float(f_drag["signals"](1.3, x, g, w_drag, p)[0])
    assert abs(phi0) > 1e-3
    q = m.params_vector(turn_drag_params(s.params, 6.0, phi0 / s.gait.amplitude))
    assert q[m.param_names.index("c_t")] > p[m.param_names.index("c_t")]
    a = np.array(f_drag["ydot"](1.3, x, g, w_drag, p)).ravel()
    b = np.array(f_plain["ydot"](1.3, x, g, w_plain, q)).ravel()
    c = np.array(f_plain["ydot"](1.3, x, g, w_plain, p)).ravel()
    assert np.max(np.abs(a - b)) < 1e-12 * np.max(np.abs(b))
    assert np.max(np.abs(a - c)) > 1e-6               # the drag acts


def test_turn_drag_is_refused_without_an_amplitude_or_when_negative():
    from snakeocp.guidance import HeadingController, LineOfSight

    h = HeadingController(0.1)
    with pytest.raises(ValueError, match="amplitude"):
        LineOfSight(3.5, h, turn_drag=2.0)
    with pytest.raises(ValueError, match="turn_drag"):
        LineOfSight(3.5, h, turn_drag=-1.0, amplitude=0.1)
    assert LineOfSight(3.5, h).param_names == LineOfSight(3.5, h, amplitude=0.1).param_names


def test_default_design_slow_pole_is_the_floquet_one_and_barely_feels_the_sideslip():
    """The default design (notch (F2), heading loop (L6), 3 robot lengths) on the eel-like
    gait: the linear loop with the notch, the joint PD and the measured sideslip gives
    the slowest Floquet rate of the converged orbit to 0.002 1/s (measured -0.1197
    against -0.1191 1/s), and the sideslip moves that pole by under 10 % (to -0.1257
    without it): the approach is the LOS kinematics', which is what makes the
    calibrated model's convergence time follow the complex model's
    (docs/path-following.md, section 10)."""
    from snakeocp.guidance.experiments import path_following_setup, run_setup

    s = path_following_setup("control-oriented", pattern="eel")
    assert s.law.notch_frequency == s.gait.frequency
    T = s.gait.period
    res = run_setup(s, t_final=40 * T, dt=T / 60)
    y = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    orbit = find_path_orbit(s.model, s.gait, s.law, params=s.params, controller=s.controller,
                            initial=y)
    mu = max((f for f in orbit.floquet if not f["trivial"]), key=lambda f: f["modulus"])
    assert abs(mu["imag"]) < 1e-9                       # the slow mode is real
    rate = math.log(mu["real"]) / T
    U = orbit.advance_per_period / T
    slip = turning_response(s.model, s.gait, s.controller, s.params).sideslip_per_offset

    def slowest(c):
        z = linear_los_poles(A, B, U, s.law, sideslip=c, controller=s.controller)[0]
        assert abs(z.imag) < 1e-12
        return z.real

    assert abs(slowest(slip) - rate) < 0.002, (slowest(slip), rate)
    assert abs(slowest(slip) - slowest(0.0)) < 0.1 * abs(slowest(0.0))
    # without the notch in the linear loop the slow pole is off (-0.1335: its lag counts)
    plain = linear_los_poles(A, B, U, dataclasses.replace(s.law, notch_frequency=0.0),
                             sideslip=slip, controller=s.controller)[0]
    assert abs(plain.real - rate) > 0.002
