"""Economic MPC over the gait parameters (issue 16's second variant): the
closed-form-joint prediction against IDAS on the full loop, the modified NLP's
fixed point and budget step, and the acceptance line on the complex plant (slow).
"""

import math

import numpy as np
import pytest

from snakeocp.gaits import Gait, JointPD
from snakeocp.models import make_model
from snakeocp.mpc import (BEST_SINUSOIDAL_GAIT, GaitMpcSettings, gait_nlp, gait_parameter_layout,
                          gait_prediction)
from snakeocp.mpc.gait_prediction import set_prediction_start
from snakeocp.simulate import simulate


@pytest.fixture(scope="module")
def predictor():
    return make_model("control-oriented", current=True)


def _theta(gait):
    return np.array([gait.amplitude, gait.frequency, gait.phase_shift, gait.offset.value(0.0)])


def _prediction_parameters(model, x, phase):
    lay = gait_parameter_layout(model)
    P = set_prediction_start(np.zeros(lay["size"].stop), model, x, phase)
    P[lay["p"]] = model.default_params
    return P


def _full_loop(model, theta, x, phase, horizon, step, kd=50.0):
    """IDAS on the full closed loop under ``theta``, sampled on the prediction's nodes."""
    k = model.joint.per_radian
    g = Gait("lateral", theta[0] * k, theta[1], theta[2], theta[3] * k)
    t_a = phase / theta[1]
    n = int(round(horizon / step))
    tr = simulate(model, g, JointPD(kd=kd), x0=x, timepts=t_a + np.linspace(0, horizon, n + 1))
    w = np.full(n + 1, 1.0 / n)
    w[[0, -1]] /= 2
    return float(w @ tr.forward_velocity), float(w @ np.sum(tr.joint_velocities**2, axis=1))


def test_closed_form_joint_prediction_matches_the_full_loop(predictor):
    """The prediction (joints in closed form under the PD, RK4 on the body states
    only) agrees with IDAS on the whole loop, from a state off the new gait (another
    gait's motion, so the PD's fast error dynamics are excited): the joints exactly
    (to IDAS's tolerance), the speed with RK4's fourth order (measured 2.7e-3 at
    0.1 s, 2.1e-4 at 0.05 s); a wrong derivative gain in the reference is told apart."""
    k = predictor.joint.per_radian
    other = Gait("lateral", math.radians(25.0) * k, math.radians(100.0), math.radians(40.0))
    x = simulate(predictor, other, JointPD(), timepts=np.linspace(0, 7.0, 71)).x[-1]
    theta = _theta(BEST_SINUSOIDAL_GAIT) + np.array([0.0, 0.0, 0.0, math.radians(3.0)])
    P = _prediction_parameters(predictor, x, phase=1.3)
    errors = []
    for step in (0.1, 0.05):
        s = GaitMpcSettings(step=step)
        vhat, phat = (float(a) for a in gait_prediction(predictor, s)(theta, P))
        v_ref, p_ref = _full_loop(predictor, theta, x, 1.3, s.horizon, s.step)
        assert phat == pytest.approx(p_ref, rel=1e-6)
        errors.append(abs(vhat / v_ref - 1))
    assert errors[0] < 5e-3
    assert errors[0] / errors[1] > 10           # fourth order: 16
    v_bad, p_bad = _full_loop(predictor, theta, x, 1.3, s.horizon, s.step, kd=40.0)
    assert abs(phat - p_bad) > 100 * abs(phat - p_ref)


def _modified_nlp(predictor, P_m, g_v, g_P, settings=None):
    """One update's NLP at the best gait with given plant values and gradients."""
    import casadi as ca

    s = settings or GaitMpcSettings()
    lay = gait_parameter_layout(predictor)
    x = np.zeros(predictor.n_x)
    P = _prediction_parameters(predictor, x, 0.0)
    theta = _theta(BEST_SINUSOIDAL_GAIT)
    pred = gait_prediction(predictor, s)
    th, Pv = ca.MX.sym("th", 4), ca.MX.sym("P", P.size)
    jac = ca.Function("j", [th, Pv], [ca.jacobian(e, th) for e in pred(th, Pv)])
    vh, ph = (float(a) for a in pred(theta, P))
    dvh, dph = (np.array(a).ravel() for a in jac(theta, P))
    for name, val in (("theta_k", theta), ("v_m", 0.2), ("g_v", g_v), ("vhat_k", vh),
                      ("dvhat_k", dvh), ("r_v", 0.2 / vh), ("P_m", P_m), ("g_P", g_P),
                      ("Phat_k", ph), ("dPhat_k", dph), ("r_P", P_m / ph),
                      ("budget", s.power_budget)):
        P[lay[name]] = val
    solver = ca.nlpsol("g", "ipopt", gait_nlp(predictor, s),
                       {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10},
                        "print_time": False})
    d = s.trust_region * np.array(s.scale)
    lim = s.limits
    sol = solver(x0=theta, p=P, lbx=theta - d, ubx=theta + d, lbg=-np.inf,
                 ubg=[0.0, lim.joint_angle, lim.joint_angle, lim.joint_velocity])
    return np.array(sol["x"]).ravel() - theta, s


def test_the_plants_kkt_point_is_a_fixed_point(predictor):
    """At the budget with the plant's gradients parallel (g_v = 0.5 g_P) the
    modified NLP keeps the gait: the predictor's own preferences (which move a
    zeroth-order MPC far away) have no first-order say."""
    g_P = np.array([0.18, 0.187, -0.61, 0.0])
    d, _ = _modified_nlp(predictor, 0.195, 0.5 * g_P, g_P)
    np.testing.assert_allclose(d, 0.0, atol=1e-7)
    # negative control: a plant gradient off the KKT direction moves the gait
    d_off, _ = _modified_nlp(predictor, 0.195, 0.5 * g_P + np.array([0.02, 0, 0, 0]), g_P)
    assert d_off[0] > 1e-4


def test_the_step_takes_up_the_budget_slack_to_first_order(predictor):
    """Below the budget the update spends the slack: ``g_P . d = budget - P_m`` (the
    modified power constraint is active), and moves along the plant's gradient."""
    g_P = np.array([0.18, 0.187, -0.61, 0.0])
    g_v = 0.5 * g_P
    d, s = _modified_nlp(predictor, 0.1934, g_v, g_P)
    # the constraint holds for the modified power, whose first order is g_P . d
    assert g_P @ d == pytest.approx(s.power_budget - 0.1934, rel=0.05)
    assert g_v @ d > 0


def test_gradient_interval_sets_how_often_the_plant_gradient_is_fitted(predictor):
    """The oracle's ``gradient_interval = inf``: the plant's gradients fitted once, at
    the start (the same in every update's log); 0: at every update (each differs)."""
    from snakeocp.mpc import run_gait_mpc

    plant = make_model("control-oriented", current=True)
    logs = {}
    for interval in (math.inf, 0.0):
        settings = GaitMpcSettings(plant_gradients="oracle", gradient_interval=interval)
        res = run_gait_mpc(plant, predictor, settings,
                           t_final=9.0, gait=BEST_SINUSOIDAL_GAIT, raise_on_failure=False)
        assert res.success and res.failures == 0
        logs[interval] = np.array(res.info["plant_velocity_gradient"])
    assert logs[math.inf].shape == (3, 4)
    np.testing.assert_array_equal(logs[math.inf], logs[math.inf][:1].repeat(3, axis=0))
    np.testing.assert_array_equal(logs[0.0][0], logs[math.inf][0])
    assert np.all(np.abs(logs[0.0][1:] - logs[0.0][0]).max(axis=1) > 0)


def test_gait_settings_are_checked():
    with pytest.raises(ValueError, match="modifiers"):
        GaitMpcSettings(modifiers="second-order")
    with pytest.raises(ValueError, match="scale"):
        GaitMpcSettings(scale=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="interval"):
        GaitMpcSettings(interval=0.0)
    with pytest.raises(ValueError, match="frequency_bounds"):
        GaitMpcSettings(frequency_bounds=(2.0, 1.0))
    with pytest.raises(ValueError, match="fd_periods"):
        GaitMpcSettings(fd_periods=2)
    with pytest.raises(TypeError, match="proximal must be a number, got str"):
        GaitMpcSettings(proximal="0.05")
    with pytest.raises(ValueError, match="power_backoff"):
        GaitMpcSettings(power_backoff=-0.1)
    with pytest.raises(ValueError, match="gradient_interval"):
        GaitMpcSettings(gradient_interval=-1.0)


def test_command_gait_decision_json(tmp_path, capsys):
    """The JSON and the settings file: the rate, solver and tolerance this variant
    decided and the source of the plant's gradients are recorded (a rerun with
    --config repeats the run); 12 s of the measured default are holds and a probe,
    no solve yet."""
    import json
    import tomllib

    from snakeocp.cli import main

    out = tmp_path / "speed.csv"
    rc = main(["mpc", "--plant", "control-oriented", "--objective", "speed", "--decision",
               "gait", "--t-final", "12", "--out", str(out), "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["decision"] == "gait" and data["steps"] == 0 and data["failures"] == 0
    assert data["median_solve_time"] is None and data["holds"] == 3
    assert data["settings"]["modifiers"] == "first-order"
    assert data["settings"]["plant_gradients"] == "measured"
    assert len(data["probes"]) == 1 and data["final_gait"] == data["probes"][0][1:]
    recorded = tomllib.loads((tmp_path / "speed.csv.settings.toml").read_text())
    assert recorded["rate"] == pytest.approx(1 / 3) and recorded["nlp-solver"] == "ipopt"
    assert recorded["tol"] == 1e-8 and recorded["decision"] == "gait"
    assert recorded["plant-gradients"] == "measured"


@pytest.mark.parametrize("argv, word", [(["--objective", "path"], "--objective speed"),
                                        (["--objective", "speed", "--nlp-solver", "rti"],
                                         "--nlp-solver")])
def test_command_gait_decision_rejects(argv, word, capsys):
    from snakeocp.cli import main

    assert main(["mpc", "--decision", "gait", "--t-final", "3", *argv]) == 2
    assert word in capsys.readouterr().err


# ------------------------------------------------------------ acceptance (slow)

@pytest.mark.slow
def test_economic_mpc_beats_the_best_sinusoidal_gait_under_the_budget():
    """Issue 16: economic MPC on the complex plant under the paper gait's budget
    (0.195 W of plant power): over the last 60 s of 180 s the mean forward velocity
    is at least the best sinusoidal gait's from optimise-gait on the complex model
    under the same budget and amplitude limit, and the plant's mean power over the
    same window keeps the budget. The plant's feedback is its measurements only
    (the default ``plant_gradients = "measured"``: no plant simulation inside the
    controller; measured 0.19728 m/s at 0.19476 W compiled)."""
    from snakeocp.mpc import speed_scenario

    res = speed_scenario(t_final=180.0, decision="gait")
    s = res.summary()
    assert res.settings.plant_gradients == "measured"
    assert s["failures"] == 0 and res.info["holds"] > 0 and len(res.info["probes"]) == 3
    # snakeocp optimise-gait --model complex --pattern lateral --objective speed
    # --power-budget 0.195 --max-amplitude-deg 56.4: 0.1966 m/s at 0.195 W
    assert s["mean_power_last_60s"] <= 0.195
    assert s["mean_forward_velocity_last_60s"] >= 0.1966


@pytest.mark.slow
def test_economic_mpc_without_the_plants_gradients_breaks_the_budget():
    """Negative control of the line above: the same measured loop with the
    predictor's gradients in place of the fitted ones (zeroth-order modifiers)
    spends more than the budget over the last 60 s (measured 0.2208 W, 14 of 21
    solves failed)."""
    from snakeocp.mpc import speed_scenario

    res = speed_scenario(GaitMpcSettings(modifiers="zeroth-order"), t_final=180.0,
                         decision="gait")
    assert res.summary()["mean_power_last_60s"] > 0.2
