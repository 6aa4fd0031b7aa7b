"""Path following (issue 13): the outer closed loop, LOS/ILOS, waypoints, stability.

Fast tests check the pieces against independent computations (the outer loop
with a constant law against the plain PD simulation, the designed heading
gains against the poles of the linear turning model, the event time against
the circle of acceptance); the acceptance runs of the issue are marked slow.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

from snakeocp.closedloop.outer import outer_loop_functions
from snakeocp.gaits import Gait
from snakeocp.guidance import (HeadingController, LineOfSight, Path, PathError,
                               check_headway, convergence_time, design_line_of_sight,
                               follow_path, period_mean, robot_length, start_state,
                               turning_coefficients)
from snakeocp.models import make_model
from snakeocp.models.layout import REVOLUTE
from snakeocp.params import paper_params
from snakeocp.simulate import simulate

START = dict(start_position=(0.0, 1.97), start_heading=math.radians(-88.3))


def _gait(model, pattern="eel", alpha_deg=40.0):
    return Gait(pattern, REVOLUTE.equivalent_amplitude(math.radians(alpha_deg), model.joint),
                math.radians(120.0), math.radians(40.0))


@pytest.fixture(scope="module")
def co():
    return make_model("control-oriented")


@dataclass(frozen=True)
class ConstantOffset:
    """A user law: a constant phi_0 and a state that integrates the heading
    (the interface of snakeocp.closedloop.outer)."""

    state_names = ("heading_integral",)
    param_names = ("phi_0",)
    structure = ("constant_offset",)

    def expressions(self, model, t, x, xi, w, p):
        return {"joint_offset": w[0],
                "state_derivative": ca.vertcat(model.output("heading", x, p=p)),
                "signals": {"heading": model.output("heading", x, p=p)}}

    def parameter_vector(self, segment):
        return np.array([0.01])


def test_user_law_with_constant_offset_is_the_pd_simulation(co):
    """A constant offset through the outer loop gives the plain PD closed loop
    (simulate with that offset), and the law's state is its own quadrature."""
    gait = _gait(co)
    law = ConstantOffset()
    res = follow_path(co, gait, law, t_final=6.0, dt=0.05, rtol=1e-10, atol=1e-10)
    ref = simulate(co, Gait(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift,
                            offset=0.01),
                   timepts=res.t, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(res.trajectory.x - ref.x)) < 1e-7
    quad = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(res.t) *
                                            (ref.heading[1:] + ref.heading[:-1]))])
    assert np.max(np.abs(res.outer_states[:, 0] - quad)) < 1e-4      # trapezoid error
    assert np.allclose(res.joint_offset, 0.01)


def test_heading_design_places_the_poles_of_the_averaged_turning_model():
    """k_theta, k_omega make theta'' = -a theta' + b U phi_0 with phi_0 = -(k_theta
    theta + k_omega theta') have the poles of s^2 + 2 zeta w_n s + w_n^2."""
    a, b = turning_coefficients()
    U, wn, zeta = 0.3, 0.5, 0.9
    h = HeadingController.design(U, natural_frequency=wn, damping=zeta)
    A = np.array([[0.0, 1.0], [-b * U * h.k_theta, -a - b * U * h.k_omega]])
    want = np.roots([1.0, 2 * zeta * wn, wn**2])
    assert np.allclose(sorted(np.linalg.eigvals(A), key=lambda z: z.imag),
                       sorted(want, key=lambda z: z.imag), atol=1e-12)
    # more fluid damping than asked: no rate feedback, not a negative gain
    assert HeadingController.design(U, natural_frequency=0.1, damping=0.5).k_omega == 0.0
    # (H1) is eq. (40f) averaged: b v_t phi_0 with phi_0 in m is lambda_2/(1+lambda_3) v_t phi_0
    c = paper_params("control-oriented")
    phi_m = REVOLUTE.equivalent_amplitude(1.0, make_model("control-oriented").joint)
    assert b == pytest.approx(c.lambda_2 / (1 + c.lambda_3) * phi_m, rel=1e-14)


def test_los_law_signals_cross_track_wrap_and_saturation(co):
    """(P1), (G1), (H4), (H5) at chosen states: the cross-track error of a tilted
    segment, the heading reference, a heading off by 2 pi gives no offset, the
    offset stays inside its limit."""
    h = HeadingController(k_theta=5.0, k_omega=0.0)
    law = LineOfSight(2.0, h)
    fns = outer_loop_functions(co, law)
    g = np.zeros(6 + co.n_links - 1)
    gamma = math.radians(30.0)
    w = law.parameter_vector([1.0, -1.0, gamma])
    x = start_state(co, (1.0 + 0.5 * math.cos(gamma) - 0.3 * math.sin(gamma),
                         -1.0 + 0.5 * math.sin(gamma) + 0.3 * math.cos(gamma)),
                    heading=gamma + 2 * math.pi - math.atan(0.3 / 2.0))
    out = fns["signals"](t=0.0, y=x, g=g, w=w, p=co.default_params)
    assert float(out["cross_track_error"]) == pytest.approx(0.3, abs=1e-12)
    assert float(out["heading_reference"]) == pytest.approx(gamma - math.atan(0.15), abs=1e-12)
    assert abs(float(out["heading_error"])) < 1e-12
    assert abs(float(out["joint_offset"])) < 1e-12
    x_far = start_state(co, (0.0, 0.0), heading=gamma + 2.0)       # large error
    out = fns["signals"](t=0.0, y=x_far, g=g, w=w, p=co.default_params)
    phi = float(out["joint_offset_equivalent_rad"])
    assert -h.offset_limit <= phi < -0.99 * h.offset_limit         # saturated, sign right
    assert float(out["joint_offset"]) == pytest.approx(
        REVOLUTE.equivalent_amplitude(phi, co.joint), rel=1e-14)


def test_period_mean_and_convergence_time_on_known_signals():
    t = np.linspace(0.0, 30.0, 3001)
    T = 2.0
    e = 0.3 * np.exp(-t / 5.0) + 0.2 * np.sin(2 * np.pi * t / T)
    m = period_mean(t, e, T)
    assert np.isnan(m[t < T - 1e-9]).all()
    exact = 0.3 * 5.0 / T * (np.exp(-(t - T) / 5.0) - np.exp(-t / 5.0))
    assert np.nanmax(np.abs(m - exact)) < 1e-5
    tc = convergence_time(t, m, 0.05)
    # the period mean is 0.75 (e^{0.4} - 1) e^{-t/5}, = 0.05 at t = 9.99 s
    assert tc == pytest.approx(5.0 * math.log(0.75 * (math.exp(0.4) - 1) / 0.05), abs=0.02)
    assert convergence_time(t, m + 1.0, 0.05) is None


@pytest.mark.parametrize("points, words", [
    ([(0.0, 0.0)], "at least two points"),
    ([(0.0, 0.0), (0.0, 0.0), (1.0, 1.0)], "same point"),
    ([(0.0, 0.0), (1.0, float("nan"))], "finite"),
])
def test_bad_paths_are_refused_in_words(points, words):
    with pytest.raises(PathError, match=words):
        Path(tuple(points))


def test_negative_lookahead_and_too_strong_current_are_refused_in_words():
    with pytest.raises(ValueError, match="lookahead"):
        LineOfSight(-1.0, HeadingController(1.0))
    with pytest.raises(ValueError, match=r"speed through the water, 0\.2 m/s"):
        check_headway(0.2, (0.0, 0.25), Path.straight())
    with pytest.raises(ValueError, match=r"no headway.*speed over ground along the path "
                                         r"being -0\.05 m/s"):
        check_headway(0.2, (-0.25, 0.0), Path.straight())
    notes = check_headway(0.2, (-0.17, 0.0), Path.straight())
    assert notes and "0.03 m/s" in notes[0]
    assert check_headway(0.2, (0.0, 0.05), Path.straight()) == []


def test_robot_length_is_the_papers_1_4_m(co):
    assert robot_length(co) == pytest.approx(1.4, rel=1e-12)
    assert robot_length(make_model("complex")) == pytest.approx(1.4, rel=1e-12)


def test_los_brings_the_control_oriented_model_onto_the_x_axis(co):
    """The RAM 2016 start on the control-oriented model (short run)."""
    gait = _gait(co)
    law = design_line_of_sight(co, gait, speed=0.387, lookahead=3.5)
    res = follow_path(co, gait, law, t_final=45.0, **START)
    tc = res.convergence_time()
    assert tc is not None and tc < 35.0
    assert abs(res.period_mean_cross_track[-1]) < 0.01
    assert np.all(np.abs(res.joint_offset) <= REVOLUTE.equivalent_amplitude(
        law.heading.offset_limit, co.joint) + 1e-15)


def test_waypoint_switch_is_located_on_the_circle_of_acceptance(co):
    gait = _gait(co)
    law = design_line_of_sight(co, gait, speed=0.387, lookahead=3.5)
    path = Path(((0.0, 0.0), (4.0, 0.0), (4.0, 4.0)), acceptance_radius=0.6)
    res = follow_path(co, gait, law, path, t_final=30.0, start_position=(0.0, 0.0),
                      chunk=37)
    te = res.waypoint_times[0]
    assert te is not None
    i = int(np.flatnonzero(np.isclose(res.t, te))[0])
    d = np.hypot(*(res.trajectory.cm_position[i] - [4.0, 0.0]))
    assert d == pytest.approx(0.6, abs=1e-6)
    assert np.all(np.hypot(*(res.trajectory.cm_position[:i] - [4.0, 0.0]).T) > 0.6 - 1e-6)
    assert res.segment[i - 1] == 0 and res.segment[i] == 1


def test_follow_path_refuses_a_current_too_strong_for_the_gait():
    params = paper_params("control-oriented").replace(current=(-0.5, 0.0))
    model = make_model("control-oriented", params, current=True)
    law = design_line_of_sight(model, _gait(model), speed=0.387)
    with pytest.raises(ValueError, match=r"no headway.*-0\.113 m/s"):
        follow_path(model, _gait(model), law, t_final=1.0, params=params)


def test_path_frame_reduce_and_lift_are_inverse(co):
    from snakeocp.guidance.stability import path_frame_lift, path_frame_reduce

    path = Path(((1.0, -2.0), (1.0 + math.cos(0.7), -2.0 + math.sin(0.7))), line=True)
    rng = np.random.default_rng(3)
    y = np.concatenate([rng.normal(size=co.n_x), [0.4]])
    r, s = path_frame_reduce(co, path, y)
    back = np.array(path_frame_lift(co, path, r, s)).ravel()
    assert np.allclose(back, y, atol=1e-14)
    i = co.planar.position
    d = y[i:i + 2] - [1.0, -2.0]
    assert float(s) == pytest.approx(d @ [math.cos(0.7), math.sin(0.7)], abs=1e-14)
    assert float(r[co.n_x - 2]) == pytest.approx(d @ [-math.sin(0.7), math.cos(0.7)], abs=1e-14)


def test_los_orbit_of_the_control_oriented_model_is_stable_and_its_monodromy_checks(co):
    """Shooting from the end of a converged run: the multipliers of the orbit in
    the path frame lie inside the unit circle but for the trivial along-track one,
    and the sensitivities agree with central finite differences."""
    from snakeocp.guidance.stability import find_path_orbit, path_monodromy_finite_difference

    gait = _gait(co)
    law = design_line_of_sight(co, gait, speed=0.387, lookahead=3.5)
    res = follow_path(co, gait, law, t_final=30 * gait.period, **START)
    y_end = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    orbit = find_path_orbit(co, gait, law, initial=y_end)
    assert orbit.residual_history[-1] < 1e-9 and orbit.symmetry_residual < 1e-12
    trivial = [f for f in orbit.floquet if f["trivial"]]
    assert len(trivial) == 1 and trivial[0]["modulus"] == pytest.approx(1.0, abs=1e-12)
    assert orbit.stable and max(f["modulus"] for f in orbit.floquet if not f["trivial"]) < 0.9
    J_fd = path_monodromy_finite_difference(co, gait, law, Path.straight(),
                                            np.append(orbit.reduced_state, 0.0))
    assert np.max(np.abs(J_fd - orbit.monodromy)) < 1e-5
    # on the orbit the robot is on the path in the mean and moves along it
    assert abs(orbit.reduced_state[orbit.reduced_names.index("cross_track_error")]) < 0.1
    assert orbit.speed_along_path > 0.3


def test_first_design_puts_the_linearised_los_loop_poles_together():
    """(L3): e' = U theta, theta'' = -a theta' + b U phi_0 with phi_0 from (H5)
    linearised and theta_ref = -e / Delta: the first design's gains (L4) give a
    triple pole at -3 U / Delta."""
    from snakeocp.guidance import triple_pole

    a, b = turning_coefficients()
    U, delta = 0.2, 3.5
    wn, zeta = triple_pole(U, delta)
    h = HeadingController.design(U, natural_frequency=wn, damping=zeta)
    A = np.array([[0.0, U, 0.0],
                  [0.0, 0.0, 1.0],
                  [-b * U * h.k_theta / delta, -b * U * h.k_theta, -a - b * U * h.k_omega]])
    poles = np.linalg.eigvals(A)
    assert np.allclose(poles, -3 * U / delta, atol=1e-4)      # a triple root: 1e-12 ** (1/3)


def test_default_heading_loop_is_separated_from_the_los_pole_and_capped_by_the_gait():
    """(L6): w_n = 10 U / Delta puts (L3)'s slow pole at -1.25 U / Delta and the heading
    pair more than 6 times faster (the approach is the LOS pole's); w_n never exceeds
    omega / 3.5, and design_line_of_sight uses this loop and the notch at omega."""
    from snakeocp.guidance import heading_loop

    a, b = turning_coefficients()
    omega = math.radians(120.0)
    for U, delta in ((0.2, 4.2), (0.25, 4.2), (0.15, 3.0)):
        wn, zeta = heading_loop(U, delta, omega)
        assert wn == pytest.approx(10 * U / delta, rel=1e-14) and wn < omega / 3.5
        h = HeadingController.design(U, natural_frequency=wn, damping=zeta)
        A = np.array([[0.0, U, 0.0],
                      [0.0, 0.0, 1.0],
                      [-b * U * h.k_theta / delta, -b * U * h.k_theta, -a - b * U * h.k_omega]])
        poles = sorted(np.linalg.eigvals(A), key=lambda z: -z.real)
        assert poles[0].imag == 0 and -1.26 < poles[0].real * delta / U < -1.24
        assert all(z.real < 6.4 * poles[0].real for z in poles[1:])
    assert heading_loop(0.39, 4.2, omega)[0] == pytest.approx(omega / 3.5, rel=1e-14)
    co = make_model("control-oriented")
    law = design_line_of_sight(co, _gait(co), speed=0.2)
    assert law.lookahead == pytest.approx(3 * 1.4, rel=1e-12)
    assert (law.notch_frequency, law.notch_quality) == (omega, 1.0)
    assert design_line_of_sight(co, _gait(co), speed=0.2, notch_quality=None).state_names == ()


def test_heading_notch_is_the_band_pass_complement(co):
    """(F2): with the notch the law's states z, z' obey z'' + (w/Q) z' + w^2 z = (w/Q)
    theta_dot and the heading fed back is theta - z: a heading sin(w t) has the
    band-pass's steady state z = sin(w t) (gain 1, no phase at w), so the fed-back
    heading and rate vanish there; the states start at zero."""
    gait = _gait(co)
    w0 = gait.frequency
    law = design_line_of_sight(co, gait, speed=0.3, notch_quality=0.7)
    assert law.state_names == ("heading_notch", "heading_notch_rate")
    fns = outer_loop_functions(co, law)
    p = co.default_params
    g = np.zeros(6 + co.n_links - 1)
    wvec = law.parameter_vector([0.0, 0.0, 0.0])
    x0 = start_state(co, (0.0, 0.5), heading=0.0)
    i_th, i_vth = co.state_names.index("theta"), co.state_names.index("v_theta")
    for t in (0.3, 1.1, 2.0):
        x = x0.copy()
        x[i_th], x[i_vth] = math.sin(w0 * t), w0 * math.cos(w0 * t)
        xi = np.array([math.sin(w0 * t), w0 * math.cos(w0 * t)])
        y = np.concatenate([x, xi])
        ydot = np.array(fns["ydot"](t, y, g, wvec, p)).ravel()
        assert ydot[-2] == pytest.approx(xi[1], abs=1e-12)
        assert ydot[-1] == pytest.approx(-w0**2 * xi[0], abs=1e-12)
        sig = fns["signals"](t=t, y=y, g=g, w=wvec, p=p)
        fed_back = float(sig["heading_error"]) + float(sig["heading_reference"])
        assert abs(fed_back) < 1e-12
    with pytest.raises(ValueError, match="notch"):
        LineOfSight(3.0, HeadingController(0.1), notch_frequency=-1.0)
    with pytest.raises(ValueError, match="notch"):
        LineOfSight(3.0, HeadingController(0.1), notch_frequency=2.0, notch_quality=0.0)


def test_follow_path_command_json_and_bad_input(tmp_path, capsys):
    from snakeocp.cli import main

    csv = tmp_path / "run.csv"
    status = main(["follow-path", "--model", "control-oriented", "--t-final", "100",
                   "--speed", "0.387", "--guidance", "ilos", "--json", "--out", str(csv)])
    out = capsys.readouterr().out
    import json

    res = json.loads(out)
    assert status == 0
    for key in ("cross_track_error", "max_cross_track_after_convergence", "convergence_time",
                "waypoints_reached"):
        assert key in res
    assert res["convergence_time"] is not None and res["convergence_time"] < 90
    header = csv.read_text().splitlines()[0].split(",")
    for col in ("cross_track_error", "heading_reference", "joint_offset", "y_int",
                "heading_notch", "heading_notch_rate"):
        assert col in header
    assert res["notch_quality"] == 1.0
    assert main(["follow-path", "--model", "control-oriented", "--t-final", "1",
                 "--speed", "0.387", "--notch-quality", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["notch_quality"] is None
    assert main(["follow-path", "--model", "complex", "--notch-quality", "-1"]) == 2
    assert "--notch-quality must be >= 0" in capsys.readouterr().err
    assert main(["follow-path", "--model", "complex", "--lookahead", "-1"]) == 2
    assert "--lookahead must be > 0 m" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("waypoints = [[0, 0], [0, 0], [3, 1]]\n")
    assert main(["follow-path", "--model", "complex", "--path", str(bad)]) == 2
    assert "same point" in capsys.readouterr().err
    assert main(["follow-path", "--model", "control-oriented", "--speed", "0.387",
                 "--current", "-0.5", "0"]) == 2
    assert "no headway" in capsys.readouterr().err


def test_animation_draws_the_path_and_the_circles_of_acceptance():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from snakeocp.animation import draw_path

    fig, ax = plt.subplots()
    path = Path(((0.0, 0.0), (6.0, 0.0), (6.0, 6.0), (12.0, 6.0)), acceptance_radius=0.4)
    drawn = draw_path(ax, path)
    circles = [a for a in drawn if isinstance(a, Circle)]
    assert [c.center for c in circles] == [(6.0, 0.0), (6.0, 6.0), (12.0, 6.0)]
    assert all(c.radius == 0.4 for c in circles)
    line = drawn[0]
    assert np.allclose(line.get_xydata(), path.points)
    (axline,) = draw_path(ax, Path.straight())
    assert axline.get_label() == "path"
    plt.close(fig)


# ---------------------------------------------------------------- acceptance (slow)

@pytest.fixture(scope="module")
def setups():
    from snakeocp.guidance.experiments import path_following_setup

    cache = {}

    def get(model, pattern="eel", guidance="los", current=None):
        key = (model, pattern, guidance, current)
        if key not in cache:
            cache[key] = path_following_setup(model, pattern=pattern, guidance=guidance,
                                              current=current)
        return cache[key]
    return get


def _converge(setup, t_final):
    from snakeocp.guidance.experiments import run_setup

    return run_setup(setup, t_final=t_final).convergence_time()


@pytest.mark.slow
@pytest.mark.parametrize("pattern", ["eel", "lateral"])
def test_ram2016_los_converges_on_both_models(setups, pattern):
    """Issue 13: from the RAM 2016 start the complex model's period-mean
    cross-track error is below 0.05 m within 150 s and stays so until 250 s;
    the control-oriented model converges too."""
    tc = _converge(setups("complex", pattern), 250.0)
    assert tc is not None and tc < 150.0
    tc_co = _converge(setups("control-oriented", pattern), 250.0)
    assert tc_co is not None and tc_co < 150.0


@pytest.fixture(scope="session")
def fitted_schedule():
    """The default gait-scheduled calibration (``snakeocp calibrate --schedule``'s
    80 training gaits), built once; a one-gait held-out set only, since the
    validation is not what these tests check."""
    from snakeocp.calibration.schedule_design import heldout_design
    from snakeocp.calibration.schedule_fit import calibrate_schedule

    schedule, _ = calibrate_schedule(heldout=heldout_design()[:1], progress=None)
    return schedule


@pytest.mark.slow
@pytest.mark.parametrize("pattern", ["eel", "lateral"])
def test_calibrated_control_oriented_converges_within_20_percent_of_the_complex_model(
        setups, fitted_schedule, pattern):
    """Issue 13: with the calibrated file (gait schedule at the commanded gait, phi_0
    through the schedule's amplitude map, U the scheduled model's speed) the
    control-oriented model's convergence time is within 20 % of the complex
    model's, with the default design (Delta = 3 robot lengths, the heading loop (L6),
    the heading through the notch (F2)); measured on the schedule of d32534b: eel
    67.25 s against 60.65 s (1.11), lateral 56.2 s against 50.75 s (1.11). The first
    design (triple pole, raw heading, 2.5 robot lengths) gave 1.37 and 1.58
    (docs/path-following.md, section 9)."""
    from snakeocp.guidance.experiments import path_following_setup

    tc = _converge(setups("complex", pattern), 250.0)
    tc_co = _converge(path_following_setup("control-oriented", pattern=pattern,
                                           schedule=fitted_schedule), 250.0)
    assert tc is not None and tc_co is not None
    assert abs(tc_co - tc) <= 0.2 * tc


@pytest.mark.slow
@pytest.mark.parametrize("pattern", ["eel", "lateral"])
@pytest.mark.parametrize("lengths", [2.75, 3.25])
def test_calibrated_ratio_holds_around_the_default_lookahead(fitted_schedule, pattern,
                                                             lengths):
    """The 20 % line is not one lucky point: a quarter robot length either side of
    the default look-ahead (the heading loop (L6) redesigned for it) the calibrated
    model's convergence time stays within 20 % of the complex model's (measured on
    the schedule of d32534b: 1.10 to 1.12; docs/path-following.md, section 10)."""
    from snakeocp.guidance.experiments import path_following_setup

    delta = lengths * 1.4
    tc = _converge(path_following_setup("complex", pattern=pattern, lookahead=delta), 250.0)
    tc_co = _converge(path_following_setup("control-oriented", pattern=pattern,
                                           lookahead=delta, schedule=fitted_schedule), 250.0)
    assert tc is not None and tc_co is not None
    assert abs(tc_co - tc) <= 0.2 * tc


def _slowest_floquet_rate(setup, periods=40):
    """log(mu)/T of the slowest nontrivial Floquet pair of the converged LOS orbit
    (imaginary part >= 0) and the along-path speed of the orbit."""
    from snakeocp.guidance import find_path_orbit
    from snakeocp.guidance.experiments import run_setup

    T = setup.gait.period
    res = run_setup(setup, t_final=periods * T, dt=T / 60)
    y = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    orbit = find_path_orbit(setup.model, setup.gait, setup.law, params=setup.params,
                            controller=setup.controller, initial=y)
    mu = next(f for f in orbit.floquet if not f["trivial"])
    return np.log(complex(mu["real"], abs(mu["imag"]))) / T, orbit.advance_per_period / T


@pytest.mark.slow
def test_the_sideslip_explains_the_two_models_path_following_loops(setups, fitted_schedule):
    """Lateral 30 deg, LOS with the first design (raw heading, triple pole, 2.5 robot
    lengths): the linear loop (L5)/(H1)/(41) with the schedule's turning time constant
    a, and each model's own steady turning rate (b = a R / U), sideslip and along-path
    speed gives each model's slowest Floquet pair to 0.005 1/s (measured on the
    schedule of 7294d7d: complex -0.1425 +- 0.0563i against -0.1403 +- 0.0584i,
    control-oriented -0.1364 +- 0.0111i against -0.1366 +- 0.0099i). The sideslips
    have opposite signs (the complex model's CM moves out of the turn, the
    control-oriented model's into it), and with the other model's sideslip the linear
    loop misses each pair (by 0.020 and 0.032 1/s)."""
    from snakeocp.guidance import linear_los_poles, turning_response
    from snakeocp.guidance.experiments import first_design, path_following_setup

    co = first_design(path_following_setup("control-oriented", pattern="lateral",
                                           schedule=fitted_schedule, turn_drag=False))
    cx = first_design(setups("complex", "lateral"))
    a = co.params.lambda_1 / (1 + co.params.lambda_3)
    turns = {s is co: turning_response(s.model, s.gait, s.controller, s.params,
                                       offset_map=s.law.offset_map) for s in (cx, co)}
    assert turns[False].sideslip_per_offset < -0.5 and turns[True].sideslip_per_offset > 0.3

    for s in (cx, co):
        rate, speed = _slowest_floquet_rate(s)
        own, other = turns[s is co], turns[s is not co]

        def linear(slip):
            z = linear_los_poles(a, a * own.turn_rate_per_offset / own.speed, speed, s.law,
                                 sideslip=slip, controller=s.controller)[0]
            return complex(z.real, abs(z.imag))

        assert abs(linear(own.sideslip_per_offset) - rate) < 0.005
        assert abs(linear(other.sideslip_per_offset) - rate) > 0.015


def test_a_paper_schedule_reproduces_the_plain_follow_path_run(tmp_path, capsys):
    """A constant schedule with the paper's coefficients and pairing (0.043 m per
    13.9 deg): the default 40 deg eel gait, phi_0's map and the design speed are
    the plain control-oriented run's, and so is the trajectory."""
    from snakeocp.calibration.schedule import Schedule
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    base = ["follow-path", "--model", "control-oriented", "--t-final", "8", "--json"]
    assert main(base) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main(base + ["--params", str(path)]) == 0
    sched = json.loads(capsys.readouterr().out)
    assert sched["schedule"]["amplitude_map_m_per_rad"] == pytest.approx(
        REVOLUTE.equivalent_amplitude(1.0, make_model("control-oriented").joint), rel=1e-12)
    assert sched["design_speed"] == pytest.approx(plain["design_speed"], rel=1e-9)
    assert sched["k_theta"] == pytest.approx(plain["k_theta"], rel=1e-9)
    assert np.allclose(sched["final_position"], plain["final_position"], rtol=0, atol=1e-8)
    assert main(["follow-path", "--model", "complex", "--params", str(path)]) != 0
    assert "does not apply to the complex model" in capsys.readouterr().err


def test_schedule_sets_gait_coefficients_offset_map_and_design_speed():
    """A schedule with twice the paper's map and other coefficients: the gait's
    amplitude is k alpha, the law maps phi_0 by k (joint offset = k phi_0 at any
    state), the coefficients are the schedule's and U is that model's own speed."""
    from snakeocp.calibration.schedule import Schedule
    from snakeocp.guidance import gait_speed
    from snakeocp.guidance.experiments import path_following_setup

    kappa = REVOLUTE.equivalent_amplitude(1.0, make_model("control-oriented").joint)
    coeffs = paper_params("control-oriented").replace(lambda_1=0.8, lambda_2=60.0)
    setup = path_following_setup("control-oriented", pattern="lateral",
                                 schedule=Schedule.constant(coeffs, amplitude_map=2 * kappa))
    assert setup.gait.amplitude == pytest.approx(2 * kappa * math.radians(30.0), rel=1e-12)
    assert setup.law.offset_map == pytest.approx(2 * kappa, rel=1e-12)
    assert (setup.params.lambda_1, setup.params.lambda_2) == pytest.approx((0.8, 60.0))
    assert setup.speed == gait_speed(setup.model, setup.gait, setup.controller, setup.params)
    plain = path_following_setup("control-oriented", pattern="lateral")
    assert abs(setup.speed / plain.speed - 1) > 0.05
    m = setup.model
    x, xi = ca.SX.sym("x", m.n_x), ca.SX.sym("xi", len(setup.law.state_names))
    w, p = ca.SX.sym("w", len(setup.law.param_names)), ca.SX.sym("p", m.n_p)
    ex = setup.law.expressions(m, 0.0, x, xi, w, p)
    f = ca.Function("f", [x, xi, w, p], [ex["joint_offset"],
                                         ex["signals"]["joint_offset_equivalent_rad"]])
    rng = np.random.default_rng(3)
    off, phi0 = f(0.3 * rng.standard_normal(m.n_x), 0.1 * rng.standard_normal(xi.shape[0]),
                  setup.law.parameter_vector([0.0, 0.0, 0.0]), m.params_vector(setup.params))
    assert abs(float(phi0)) > 1e-3
    assert float(off) == pytest.approx(2 * kappa * float(phi0), rel=1e-12)


@pytest.mark.slow
def test_ilos_removes_the_offset_that_los_leaves_under_a_cross_current(setups):
    """V = (0, 0.05) m/s on the Kirchhoff plant: ILOS below 0.05 m within 350 s
    and until 500 s; LOS settles at the offset (G3), Delta tan(asin(V_n/U))."""
    from snakeocp.guidance.experiments import run_setup

    ilos = setups("complex", guidance="ilos", current=(0.0, 0.05))
    tc = _converge(ilos, 500.0)
    assert tc is not None and tc < 350.0
    los = setups("complex", current=(0.0, 0.05))
    res = run_setup(los, t_final=300.0)
    offset = float(np.mean(res.cross_track_error[res.t >= 200.0]))
    predicted = los.law.lookahead * math.tan(math.asin(0.05 / los.speed))
    assert offset == pytest.approx(predicted, rel=0.05) and offset > 0.5
    assert res.convergence_time() is None


@pytest.mark.slow
@pytest.mark.parametrize("model", ["complex", "control-oriented"])
@pytest.mark.parametrize("guidance, current, periods", [("los", None, 60),
                                                        ("ilos", (0.0, 0.05), 200)])
def test_path_following_orbits_are_stable_with_checked_monodromy(setups, model, guidance,
                                                                 current, periods):
    from snakeocp.guidance.experiments import run_setup
    from snakeocp.guidance.stability import find_path_orbit, path_monodromy_finite_difference

    s = setups(model, guidance=guidance, current=current)
    res = run_setup(s, t_final=periods * s.gait.period)
    y = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    orbit = find_path_orbit(s.model, s.gait, s.law, params=s.params, initial=y)
    assert orbit.stable and orbit.symmetry_residual < 1e-10
    assert [f["trivial"] for f in orbit.floquet].count(True) == 1
    J = path_monodromy_finite_difference(s.model, s.gait, s.law, Path.straight(),
                                         np.append(orbit.reduced_state, 0.0), s.params)
    assert np.max(np.abs(J - orbit.monodromy)) < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("model", ["complex", "control-oriented"])
def test_four_waypoint_path_reaches_every_waypoint(setups, model):
    from snakeocp.guidance.experiments import run_setup

    path = Path(((0.0, 0.0), (6.0, 0.0), (6.0, 6.0), (12.0, 6.0)), acceptance_radius=0.5)
    res = run_setup(setups(model), t_final=150.0, path=path,
                    start={"start_position": (0.0, 1.0), "start_heading": 0.0})
    assert res.waypoints_reached == 3
    times = res.waypoint_times
    assert all(a < b for a, b in zip(times, times[1:]))


def test_follow_path_command_reports_floquet_multipliers(capsys):
    """--stability: the orbit's multipliers in the JSON, the trivial one first."""
    import json

    from snakeocp.cli import main

    assert main(["follow-path", "--model", "control-oriented", "--t-final", "90",
                 "--speed", "0.387", "--stability", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    mult = res["floquet_multipliers"]
    assert mult[0]["trivial"] and mult[0]["modulus"] == pytest.approx(1.0, abs=1e-12)
    assert all(f["modulus"] < 1 for f in mult[1:])


@dataclass(frozen=True)
class HeadingHold:
    """The user law of docs/path-following.md section 1: a heading hold on a
    first-order filtered heading (its filter state integrated with the robot)."""

    heading_ref: float
    gain: float = 0.1
    time_constant: float = 1.0
    state_names = ("heading_filtered",)
    param_names = ("heading_ref", "gain", "time_constant")
    structure = ("heading_hold",)

    def parameter_vector(self, segment):
        return np.array([self.heading_ref, self.gain, self.time_constant])

    def expressions(self, model, t, x, xi, w, p):
        from snakeocp.guidance import wrap_angle

        theta = model.output("heading", x, p=p)
        phi0 = -w[1] * wrap_angle(xi[0] - w[0])
        return {"joint_offset": REVOLUTE.equivalent_amplitude(phi0, model.joint),
                "state_derivative": ca.vertcat((theta - xi[0]) / w[2]),
                "signals": {"heading_error": wrap_angle(theta - w[0])}}


def test_the_documented_user_law_holds_its_heading(co):
    res = follow_path(co, _gait(co), HeadingHold(0.5 + 2 * math.pi), t_final=60.0)
    last = res.t > 50.0
    assert abs(np.mean(res.trajectory.heading[last]) - 0.5) < 0.02     # wrapped reference
    assert abs(res.outer_states[-1, 0] - 0.5) < 0.02                    # the filter followed
    assert np.isnan(res.cross_track_error).all()                         # no such signal
