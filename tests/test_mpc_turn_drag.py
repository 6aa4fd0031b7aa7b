"""A gait schedule's turn drag in the MPC's prediction: ``c_t (1 + kappa
(phi_0/alpha)^2)`` at the planned offset, the model ``simulate --params
fitted.toml`` runs (calibration.scheduled_run), in both variants: the stage map of
the acceleration-level MPC and the horizon prediction of the gait MPC."""

import json
import math
from argparse import Namespace

import numpy as np
import pytest

from snakeocp.calibration.schedule import PATTERNS, GaitPoint, LogPolynomial, Schedule
from snakeocp.calibration.scheduled_run import simulate_scheduled
from snakeocp.gaits import Gait, JointPD
from snakeocp.mpc import (BEST_SINUSOIDAL_GAIT, RAM2016_GAIT, GaitMpcSettings, MpcSettings,
                          gait_parameter_layout, gait_prediction, gait_vector, transcribe)
from snakeocp.mpc.gait_prediction import set_prediction_start

KAPPA = 2.5


@pytest.fixture(scope="module")
def schedule_file(tmp_path_factory):
    """The paper's constant schedule with a turn drag kappa = 2.5 (c_t +16 % at
    phi_0 = alpha/4)."""
    s = Schedule.constant()
    q = {pat: {**s.quantities[pat], "turn_drag": LogPolynomial.constant(KAPPA)}
         for pat in PATTERNS}
    return Schedule(q, s.lambda_3, s.n_links).save(tmp_path_factory.mktemp("td") / "td.toml")


def _predictor(path, gait):
    """The CLI's prediction model for the file, and the coefficients simulate runs."""
    from snakeocp.cli.mpc import _predictor as cli_predictor

    pred, details = cli_predictor(Namespace(params=str(path), links=10), (0.0, 0.0), gait)
    sc = Schedule.load(path).coefficients(
        GaitPoint(gait.pattern, gait.amplitude, gait.frequency, gait.phase_shift), warn=False)
    assert details["turn_drag"] == pytest.approx(KAPPA, rel=1e-14) == sc.turn_drag
    return pred, sc


def _coasting_start(pred, gait_m):
    """Joints on the (frozen) reference with its offset, the body moving."""
    n, nq = pred.n_links, pred.n_q
    r, rd, rdd = (v[0] for v in gait_m.reference(0.0, n))
    x0 = np.zeros(pred.n_x)
    x0[:n - 1], x0[nq:nq + n - 1] = r, rd
    x0[n - 1], x0[n:n + 2] = 0.3, [0.2, -0.1]
    x0[nq + n - 1:] = [0.05, 0.15, 0.02]            # v_theta, v_t, v_n
    return x0, rdd


def _stage(pred, gait_rad, x0, a, turn_drag):
    """One 0.1 s stage of the acceleration MPC's prediction (20 RK4 steps)."""
    tr = transcribe(pred, MpcSettings(stages=1, substeps=20, compile=False),
                    turn_drag=turn_drag)
    P = np.zeros(tr.layout["size"].stop)
    P[tr.layout["p"]] = pred.default_params
    P[tr.layout["gait"]] = gait_vector(gait_rad, pred)
    if turn_drag:
        P[tr.layout["turn_drag"]] = KAPPA
    return tr.step(np.concatenate([x0, [0.0]]), a, 0.0, P)[:pred.n_x]


def test_acceleration_stage_is_the_scheduled_simulate(schedule_file):
    """The stage map from a state whose joints sit at the gait's wave plus phi_0 =
    alpha/4 (a gait frozen in time, omega = 1e-9 rad/s, so the PD commands the
    reference's zero acceleration and the MPC's constant one is exact) equals
    ``simulate`` of the file at that offset (IDAS at 1e-11) to the RK4 error of 20
    steps of 5 ms (measured 6.0e-11 m/s); the straight-swimming c_t is 1.6e-3 m/s
    away. At zero offset the turn-drag stage is the plain one bit for bit."""
    pred, sc = _predictor(schedule_file, RAM2016_GAIT)
    k = pred.joint.per_radian
    gait_rad = Gait("eel", RAM2016_GAIT.amplitude, 1e-9, RAM2016_GAIT.phase_shift)
    alpha = k * gait_rad.amplitude
    gait_m = Gait("eel", alpha, gait_rad.frequency, gait_rad.phase_shift, alpha / 4)
    x0, a = _coasting_start(pred, gait_m)
    ref = simulate_scheduled(pred, gait_m, JointPD(), timepts=[0.0, 0.1], params=sc.params,
                             turn_drag=sc.turn_drag, x0=x0, solver="idas", rtol=1e-11,
                             atol=1e-11).x[-1]
    np.testing.assert_allclose(_stage(pred, gait_rad, x0, a, True), ref, rtol=0, atol=1e-9)
    assert np.max(np.abs(_stage(pred, gait_rad, x0, a, False) - ref)) > 1e-3
    # straight: the same numbers as the NLP without a turn drag
    straight, _ = _coasting_start(pred, Gait("eel", alpha, gait_rad.frequency,
                                             gait_rad.phase_shift))
    assert np.array_equal(_stage(pred, gait_rad, straight, a, True),
                          _stage(pred, gait_rad, straight, a, False))


def _gait_mpc_case(pred, sc, theta):
    """A state on the file's run of the gait ``theta`` (two periods and a bit: the
    PD's transient gone) and the gait prediction's parameter vector there."""
    k = pred.joint.per_radian
    gait_m = Gait("lateral", k * theta[0], theta[1], theta[2], k * theta[3])
    t_a = 2 * 2 * math.pi / theta[1] + 0.37
    x = simulate_scheduled(pred, gait_m, JointPD(), timepts=np.linspace(0, t_a, 50),
                           params=sc.params, turn_drag=sc.turn_drag).x[-1]
    lay = gait_parameter_layout(pred)
    P = set_prediction_start(np.zeros(lay["size"].stop), pred, x, theta[1] * t_a)
    P[lay["p"]] = pred.default_params
    return gait_m, t_a, x, P


def test_gait_prediction_is_the_scheduled_simulate(schedule_file):
    """The gait MPC's mean forward velocity over its 3 s horizon under a turning gait
    (phi_0 = alpha/4) equals the mean over the same nodes of ``simulate`` of the file
    with that gait, from the same state, to RK4's error (measured 8.3e-7 at 0.1 s,
    5.1e-8 at 0.05 s: fourth order); with the straight-swimming c_t it is 10 % too
    fast. With zero offset the turn-drag prediction is the plain one bit for bit."""
    pred, sc = _predictor(schedule_file, BEST_SINUSOIDAL_GAIT)
    g = BEST_SINUSOIDAL_GAIT
    theta = np.array([g.amplitude, g.frequency, g.phase_shift, g.amplitude / 4])
    gait_m, t_a, x, P = _gait_mpc_case(pred, sc, theta)
    errors = []
    for step in (0.1, 0.05):
        s = GaitMpcSettings(step=step)
        n = s.n_steps
        ref = simulate_scheduled(pred, gait_m, JointPD(), x0=x, params=sc.params,
                                 turn_drag=sc.turn_drag, solver="idas", rtol=1e-10,
                                 atol=1e-10, timepts=t_a + np.linspace(0, s.horizon, n + 1))
        w = np.full(n + 1, 1.0 / n)
        w[[0, -1]] /= 2
        v_ref = float(w @ ref.forward_velocity)
        vhat = float(gait_prediction(pred, s, sc.turn_drag)(theta, P)[0])
        errors.append(abs(vhat / v_ref - 1))
        plain = float(gait_prediction(pred, s)(theta, P)[0])
        assert plain / v_ref - 1 > 0.05
    assert errors[0] < 2e-6 and errors[0] / errors[1] > 10
    straight = theta * np.array([1, 1, 1, 0])
    assert float(gait_prediction(pred, s, sc.turn_drag)(straight, P)[0]) == \
        float(gait_prediction(pred, s)(straight, P)[0])


def test_mpc_command_applies_the_turn_drag_without_a_warning(schedule_file, tmp_path,
                                                             capsys):
    """``mpc --params`` with a turn drag: no 'not applied' warning in the JSON; the
    schedule entry reports kappa."""
    from snakeocp.cli import main

    for decision in ("acceleration", "gait"):
        extra = (["--objective", "speed", "--t-final", "3"] if decision == "gait"
                 else ["--t-final", "0.3", "--horizon", "1"])
        assert main(["mpc", "--plant", "control-oriented", "--decision", decision,
                     "--params", str(schedule_file), "--json",
                     "--out", str(tmp_path / f"{decision}.csv")] + extra) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["schedule"]["turn_drag"] == pytest.approx(KAPPA, rel=1e-14)
        assert not [w for w in out["warnings"] if "turn drag" in str(w)], out["warnings"]
