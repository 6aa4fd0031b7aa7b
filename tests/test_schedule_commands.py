"""A gait schedule (``calibrate --schedule``) in mpc, sweep and optimise-gait (issue 12)."""

import json
import math

import numpy as np
import pytest

from snakeocp.calibration.schedule import PATTERNS, LogPolynomial, Schedule

PAPER_K = 0.043 / math.radians(13.9)


def _scaled_map(factor):
    """The paper's constant schedule with the amplitude map times ``factor``."""
    s = Schedule.constant()
    q = {pat: dict(s.quantities[pat]) for pat in PATTERNS}
    for pat in PATTERNS:
        q[pat]["amplitude_map"] = LogPolynomial.constant(factor * PAPER_K)
    return Schedule(q, s.lambda_3, s.n_links)


# ------------------------------------------------------------------------ mpc
def test_mpc_with_the_paper_schedule_equals_the_plain_run(tmp_path, capsys):
    """The paper's constant schedule gives the MPC the plain run's predictor: the
    same closed loop (plant trajectory, solver steps)."""
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    # a budget far above what the loop spends: with the power bounds near (the
    # default budget, or 5 W) the RTI's interior-point QP makes the closed loop follow
    # the 1-ulp difference of the scheduled map exp(log k) at 3e-9 to 8e-9 in a torque
    # (measured), not bit for bit; 1000 W keeps it at 2e-14
    base = ["mpc", "--plant", "control-oriented", "--horizon", "1", "--t-final", "0.5",
            "--power-budget", "1000", "--json"]
    assert main(base + ["--out", str(tmp_path / "plain.csv")]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["steps"] == 5
    assert main(base + ["--params", str(path), "--out", str(tmp_path / "s.csv")]) == 0
    sched = json.loads(capsys.readouterr().out)
    assert sched["schedule"]["amplitude_map_m_per_rad"] == pytest.approx(PAPER_K, rel=1e-12)
    assert sched["schedule"]["coefficients"]["lambda_2"] == pytest.approx(20.0, rel=1e-12)
    assert sched["schedule"]["power_factor_used"] is False
    a, b = (np.loadtxt(tmp_path / f, delimiter=",", comments="#", skiprows=1)
            for f in ("plain.csv", "s.csv"))
    assert a.shape == b.shape and np.allclose(a, b, rtol=1e-9, atol=1e-12)


def test_mpc_predictor_takes_the_scheduled_map_and_coefficients(tmp_path):
    """A doubled map reaches the predictor's joint equivalence (state map, gait,
    limits convert through it); the scheduled lambda_1 reaches its coefficients."""
    from argparse import Namespace

    from snakeocp.cli.mpc import _predictor
    from snakeocp.mpc import RAM2016_GAIT

    path = _scaled_map(2.0).save(tmp_path / "double.toml")
    pred, details = _predictor(Namespace(params=str(path), links=10), (0.0, 0.0),
                               RAM2016_GAIT)
    assert pred.joint.per_radian == pytest.approx(2 * PAPER_K, rel=1e-12)
    assert details["joint_amplitude_m"] == pytest.approx(2 * PAPER_K * math.radians(40),
                                                         rel=1e-12)
    plain, none = _predictor(Namespace(params=None, links=10), (0.0, 0.0), RAM2016_GAIT)
    assert none is None and plain.joint.per_radian == pytest.approx(PAPER_K, rel=1e-15)


def test_mpc_refuses_a_schedule_for_another_n(tmp_path, capsys):
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    assert main(["mpc", "--params", str(path), "--links", "8", "--t-final", "1"]) == 2
    assert "calibrated for N = 10" in capsys.readouterr().err
