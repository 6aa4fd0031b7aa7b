"""The offset-dependent tangential drag of a gait schedule (issue 12: eq. (40) slows
down in a turn only through it) and the segment-wise runs that apply it."""

import math
import types

import numpy as np
import pytest

import snakeocp.calibration.scheduled_run as scheduled_run
from snakeocp.calibration.schedule import GaitPoint, LogPolynomial, Schedule
from snakeocp.calibration.schedule_casadi import schedule_function
from snakeocp.calibration.scheduled_run import (simulate_scheduled, turn_drag_coefficients,
                                                turn_drag_expression, turn_drag_params)
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.models import make_model
from snakeocp.params import ControlOrientedParams
from snakeocp.simulate import simulate

P = ControlOrientedParams.paper(10)
PD = JointPD(200.0, 50.0, "acceleration")
T = 2 * math.pi / math.radians(120)
# 3 periods straight, 4 turning at phi_0 = alpha/4, 3 straight; the turn ends between
# two output times
GAIT = Gait("lateral", 0.05, math.radians(120), math.radians(40),
            OffsetSchedule(((3 * T, 7 * T + T / 16, 0.0125),)))
TIMES = np.arange(0, 10 * T + 1e-9, T / 8)


def _model():
    return make_model("control-oriented", P)


def _turn_speed(tr):
    """Mean forward velocity over the turn's last two periods per that of the last two
    straight periods before it."""
    m = lambda a, b: tr.forward_velocity[(tr.t >= a - 1e-9) & (tr.t <= b + 1e-9)].mean()
    return m(5 * T, 7 * T) / m(T, 3 * T)


def test_params_keep_cn_minus_ct_and_are_even_in_the_offset():
    q = turn_drag_params(P, 4.0, 0.25)
    assert q.c_t == pytest.approx(P.c_t * (1 + 4.0 / 16), rel=1e-15)
    assert q.c_n - q.c_t == pytest.approx(P.c_n - P.c_t, rel=1e-12)
    assert turn_drag_params(P, 4.0, -0.25) == q
    assert turn_drag_params(P, 4.0, 0.0) is P and turn_drag_params(P, 0.0, 0.3) is P
    assert turn_drag_expression(P.c_t, 4.0, -0.5, 2.0) == pytest.approx(q.c_t, rel=1e-15)


def test_coefficient_column_is_the_params_under_the_offset():
    """The CasADi column that the path-following law and the MPC predictor use is the
    coefficient vector of :func:`turn_drag_params` at the same ratio, for numbers and
    for a symbolic offset; a model without c_t is refused."""
    import casadi as ca

    model = _model()
    p = model.params_vector(P)
    want = model.params_vector(turn_drag_params(P, 4.0, -0.25))
    got = np.array(turn_drag_coefficients(model, p, 4.0, -0.0125, 0.05)).ravel()
    assert np.allclose(got, want, rtol=1e-15, atol=0) and not np.array_equal(got, p)
    phi = ca.SX.sym("phi")
    f = ca.Function("f", [phi], [turn_drag_coefficients(model, ca.DM(p), 4.0, phi, 0.05)])
    assert np.allclose(np.array(f(-0.0125)).ravel(), want, rtol=1e-15, atol=0)
    assert np.array_equal(np.array(f(0.0)).ravel(), p)
    other = types.SimpleNamespace(name="other", param_names=("mass", "c_f"))
    with pytest.raises(ValueError, match="c_t and c_n"):
        turn_drag_coefficients(other, ca.DM.zeros(2), 1.0, 0.1, 0.5)


def test_without_turn_drag_it_is_simulate_itself():
    model = _model()
    a = simulate(model, GAIT, PD, timepts=TIMES, params=P)
    b = simulate_scheduled(model, GAIT, PD, timepts=TIMES, params=P, turn_drag=0.0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.power, b.power)


def test_segment_runs_chain_exactly(monkeypatch):
    """With the drag increment switched off, the run split at the offset switches
    (the off-grid switch included) is simulate's own run, bit for bit."""
    model = _model()
    a = simulate(model, GAIT, PD, timepts=TIMES, params=P)
    monkeypatch.setattr(scheduled_run, "turn_drag_params", lambda p, k, r: p)
    b = simulate_scheduled(model, GAIT, PD, timepts=TIMES, params=P, turn_drag=5.0)
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    assert np.array_equal(a.heading, b.heading) and np.array_equal(a.power, b.power)
    assert b.settings["turn_drag"] == 5.0


def test_turn_drag_slows_the_turn_and_only_the_turn():
    """Eq. (40) with constant coefficients speeds up in a turn (the negative control,
    docs/calibration.md "Turning"); with kappa = 8 it slows down, as the complex model
    does, and the straight part before the turn is unchanged."""
    model = _model()
    plain = simulate(model, GAIT, PD, timepts=TIMES, params=P)
    drag = simulate_scheduled(model, GAIT, PD, timepts=TIMES, params=P, turn_drag=8.0)
    assert _turn_speed(plain) > 1.0
    assert _turn_speed(drag) < 1.0
    before = TIMES <= 3 * T + 1e-9
    assert np.array_equal(plain.x[before], drag.x[before])


def test_schedule_carries_the_turn_drag_to_every_consumer(tmp_path):
    s = Schedule.constant()
    q = {pat: {**s.quantities[pat], "turn_drag": LogPolynomial.constant(2.5)}
         for pat in s.quantities}
    s = Schedule(q, s.lambda_3, s.n_links)
    point = GaitPoint.from_degrees("eel", 30, 120, 40)
    back = Schedule.load(s.save(tmp_path / "s.toml"))
    sc = back.coefficients(point, warn=False)
    assert sc.turn_drag == pytest.approx(2.5, rel=1e-14)
    assert sc.params_at(0.2).c_t == pytest.approx(P.c_t * (1 + 2.5 * 0.04), rel=1e-14)
    f = schedule_function(back, "eel", make_model("control-oriented", P).param_names)
    out = f(gait=[point.amplitude, point.frequency, point.phase_shift], p=P.vector())
    assert float(out["turn_drag"]) == pytest.approx(2.5, rel=1e-14)
    # a schedule without one (an older file) has none
    assert Schedule.constant().coefficients(point, warn=False).turn_drag == 0.0
    g = schedule_function(Schedule.constant(), "eel", make_model("control-oriented", P).param_names)
    assert float(g(gait=[0.5, 2.0, 0.7], p=P.vector())["turn_drag"]) == 0.0
