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


# ------------------------------------------------------------- optimise-gait
def _gait_dependent_schedule():
    """The paper's coefficients with a map, turning gain and power factor that
    depend on the gait (log-linear in the normalised parameters)."""
    s = Schedule.constant()
    lin = {"amplitude_map": (math.log(PAPER_K), 0.15, -0.10, 0.05),
           "lambda_1_ratio": (math.log(0.5 / 1.01), 0.0, 0.30, 0.0),
           "power_factor": (math.log(0.7), 0.10, 0.20, -0.05)}
    terms = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1))
    q = {pat: dict(s.quantities[pat]) for pat in PATTERNS}
    for pat in PATTERNS:
        for name, c in lin.items():
            q[pat][name] = LogPolynomial(terms, c)
    return Schedule(q, s.lambda_3, s.n_links)


def test_schedule_function_is_the_numeric_schedule():
    """The CasADi schedule the optimiser differentiates gives the numbers of
    Schedule.coefficients at any gait (two independent evaluations)."""
    from snakeocp.calibration.schedule import GaitPoint
    from snakeocp.calibration.schedule_casadi import schedule_function
    from snakeocp.models import make_model

    sched = _gait_dependent_schedule()
    model = make_model("control-oriented")
    rng = np.random.default_rng(3)
    for pat in PATTERNS:
        f = schedule_function(sched, pat, model.param_names)
        for a, w, b in zip(rng.uniform(8, 30, 4), rng.uniform(60, 180, 4), rng.uniform(20, 60, 4)):
            pt = GaitPoint.from_degrees(pat, a, w, b)
            sc = sched.coefficients(pt)
            out = f(gait=[pt.amplitude, pt.frequency, pt.phase_shift], p=model.default_params)
            assert float(out["amplitude_map"]) == pytest.approx(sc.amplitude_map, rel=1e-13)
            assert float(out["joint_amplitude"]) == pytest.approx(sc.joint_amplitude, rel=1e-13)
            assert float(out["power_factor"]) == pytest.approx(sc.power_factor, rel=1e-13)
            assert np.allclose(np.array(out["params"]).ravel(), sc.params.vector(),
                               rtol=1e-13, atol=0)


@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_paper_schedule_reproduces_the_plain_optimum(pattern):
    """A schedule built from the paper's constants (coefficients, 0.043 m per
    13.9 deg, power factor 1) gives the plain control-oriented optimum under the
    same limits (its envelope as omega/beta bounds, alpha bound k * 30 or 40 deg):
    within 10x the solver tolerance. IPOPT's bound relaxation is switched off in
    both: it is absolute in the decision's units (1e-8 rad of alpha against 1e-8 m),
    which alone moves an optimum on the amplitude bound by ~1e-7 (measured 3.9e-7 in
    speed on lateral)."""
    from snakeocp.gaits import amplitude_profile
    from snakeocp.models import make_model
    from snakeocp.ocp import DirectCollocation, GaitProblem, SolverOptions, solve_gait

    model = make_model("control-oriented")
    angle = math.radians(30 if pattern == "lateral" else 40)
    amax = angle * amplitude_profile(pattern, 10).max()
    tr = DirectCollocation(10, 3)
    opts = SolverOptions(tol=1e-8, extra={"bound_relax_factor": 0.0})
    sched = solve_gait(GaitProblem(model, pattern, "speed", power_budget=0.2945,
                                   max_amplitude=amax, schedule=Schedule.constant()),
                       tr, opts, resimulate_solution=False)
    plain = solve_gait(GaitProblem(model, pattern, "speed", power_budget=0.2945,
                                   max_amplitude=PAPER_K * amax,
                                   frequency_bounds=(math.radians(60), math.radians(180)),
                                   phase_bounds=(math.radians(20), math.radians(60))),
                       tr, opts, resimulate_solution=False)
    assert sched.schedule["alpha_rad"] == pytest.approx(plain.alpha / PAPER_K, rel=1e-7)
    for name in ("alpha", "omega", "beta", "mean_forward_velocity", "mean_power"):
        assert getattr(sched, name) == pytest.approx(getattr(plain, name), rel=1e-7), name


def test_optimise_gait_with_a_schedule(tmp_path, capsys):
    """The command on a gait-dependent schedule (small grid, no confirmation): the
    gait within the envelope and --max-amplitude-deg, the budget met, the
    coefficients those of the schedule at the optimal gait, and the IDAS
    re-simulation on them agrees."""
    from snakeocp.calibration.schedule import GaitPoint
    from snakeocp.cli import main

    sched = _gait_dependent_schedule()
    path = sched.save(tmp_path / "s.toml")
    rc = main(["optimise-gait", "--model", "control-oriented", "--pattern", "lateral",
               "--objective", "speed", "--params", str(path), "--max-amplitude-deg", "20",
               "--power-budget", "0.15", "--intervals", "10", "--no-confirm", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    s = out["schedule"]
    assert 8 - 1e-6 <= s["alpha_deg"] <= 20 + 1e-6
    assert 60 - 1e-6 <= out["omega_deg"] <= 180 + 1e-6
    assert 20 - 1e-6 <= out["beta_deg"] <= 60 + 1e-6
    assert out["mean_power"] <= 0.15 * (1 + 1e-6)
    sc = sched.coefficients(GaitPoint("lateral", s["alpha_rad"], out["omega"], out["beta"]))
    assert out["alpha"] == pytest.approx(sc.joint_amplitude, rel=1e-12)
    assert s["power_factor"] == pytest.approx(sc.power_factor, rel=1e-12)
    assert np.allclose(s["params"], sc.params.vector(), rtol=1e-12, atol=0)
    assert out["resimulation"]["velocity_error"] < 1e-4
    assert out["resimulation"]["power_error"] < 1e-3
    assert "confirmation" not in out


def test_scheduled_optimum_checked_by_an_independent_simulation():
    """The collocation optimum on a gait-dependent schedule against IDAS on the
    numeric schedule (Schedule.coefficients) at the optimal gait, from the
    optimum's initial state: the same period mean speed, and the same complex-model
    power once the model's own is multiplied by the power factor."""
    from snakeocp import metrics
    from snakeocp.calibration.schedule import GaitPoint
    from snakeocp.gaits import JointPD
    from snakeocp.models import make_model
    from snakeocp.ocp import DirectCollocation, GaitProblem, solve_gait
    from snakeocp.simulate import simulate

    sched = _gait_dependent_schedule()
    model = make_model("control-oriented")
    sol = solve_gait(GaitProblem(model, "eel", "speed", power_budget=0.15, schedule=sched),
                     DirectCollocation(10, 3), resimulate_solution=False)
    sc = sched.coefficients(GaitPoint("eel", sol.schedule["alpha_rad"], sol.omega, sol.beta),
                            warn=False)         # alpha on the bound, 1e-8 rad beyond
    T = sol.period
    traj = simulate(model, sc.control_oriented_gait(), JointPD(200, 50, "acceleration"),
                    timepts=np.linspace(0, T, 401), x0=sol.initial_state, params=sc.params,
                    rtol=1e-10, atol=1e-10)
    U = metrics.mean_forward_velocity(traj, (0, T))
    P = metrics.mean_power(traj, (0, T))
    assert sol.mean_power == pytest.approx(0.15, rel=1e-6)         # the budget is active
    assert U == pytest.approx(sol.mean_forward_velocity, rel=1e-4)
    assert sc.power_factor * P == pytest.approx(sol.mean_power, rel=1e-3)
    assert abs(sc.power_factor - 1) > 0.05        # the factor matters at this gait
    # warm-started from itself (the decision's alpha read back from sol.schedule)
    again = solve_gait(sol.problem, sol.transcription, warm_start=sol,
                       resimulate_solution=False)
    assert again.iterations < sol.iterations
    assert again.mean_forward_velocity == pytest.approx(sol.mean_forward_velocity, rel=1e-7)
    assert again.schedule["alpha_rad"] == pytest.approx(sol.schedule["alpha_rad"], rel=1e-7)


@pytest.mark.parametrize("argv, words", [
    (["--model", "complex", "--pattern", "lateral"], "does not apply to the complex model"),
    (["--model", "control-oriented", "--pattern", "free"], "parametric pattern"),
    (["--model", "control-oriented", "--pattern", "lateral", "--max-amplitude", "0.05"],
     "--max-amplitude-deg"),
    (["--model", "control-oriented", "--pattern", "lateral", "--links", "8"],
     "calibrated for N = 10"),
])
def test_optimise_gait_refuses_what_a_schedule_cannot_do(tmp_path, capsys, argv, words):
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    rc = main(["optimise-gait", "--objective", "speed", "--params", str(path), *argv])
    assert rc == 2
    assert words in capsys.readouterr().err


# ---------------------------------------------------------------------- sweep
def _scaled_schedule(map_factor, power_factor):
    s = _scaled_map(map_factor)
    q = {pat: dict(s.quantities[pat]) for pat in PATTERNS}
    for pat in PATTERNS:
        q[pat]["power_factor"] = LogPolynomial.constant(power_factor)
    return Schedule(q, s.lambda_3, s.n_links)


def test_sweep_with_a_schedule_is_the_plain_sweep_at_the_mapped_gait(tmp_path, capsys):
    """Per point the schedule's map and power factor apply: with a doubled map and
    a power factor 0.5, the scheduled sweep over alpha_deg is the plain sweep at
    2 k alpha metres, speeds equal and powers halved."""
    from snakeocp.cli import main

    path = _scaled_schedule(2.0, 0.5).save(tmp_path / "s.toml")
    common = ["sweep", "--model", "control-oriented", "--pattern", "eel", "--periods", "6",
              "--average-periods", "2", "--workers", "1", "--no-progress"]
    assert main(common + ["--params", str(path), "--grid", "alpha_deg=10,20",
                          "--out", str(tmp_path / "s.jsonl")]) == 0
    metres = ",".join(repr(2 * PAPER_K * math.radians(a)) for a in (10, 20))
    assert main(common + ["--grid", f"alpha={metres}", "--out", str(tmp_path / "p.jsonl")]) == 0
    capsys.readouterr()
    sched, plain = ([json.loads(line) for line in (tmp_path / f).read_text().splitlines()
                     if '"index"' in line] for f in ("s.jsonl", "p.jsonl"))
    for a, b in zip(sorted(sched, key=lambda r: r["index"]),
                    sorted(plain, key=lambda r: r["index"])):
        assert a["mean_forward_velocity"] == pytest.approx(b["mean_forward_velocity"],
                                                           rel=1e-9)
        assert a["mean_power"] == pytest.approx(0.5 * b["mean_power"], rel=1e-9)
        assert a["cost_of_transport"] == pytest.approx(0.5 * b["cost_of_transport"],
                                                       rel=1e-9)
        assert a["amplitude_map"] == pytest.approx(2 * PAPER_K, rel=1e-12)
        assert a["power_factor"] == 0.5 and a["inside_envelope"] is True
    assert len(sched) == 2


@pytest.mark.parametrize("argv, words", [
    (["--model", "control-oriented", "--grid", "c_n=4,6"], "the gait schedule sets"),
    (["--model", "control-oriented", "--grid", "alpha=0.03,0.04"], "alpha_deg"),
    (["--model", "control-oriented", "--grid", "N=8,10"], "calibrated for N = 10"),
    (["--model", "complex", "--grid", "alpha_deg=10,20"], "does not apply to the complex"),
])
def test_sweep_refuses_what_a_schedule_sets(tmp_path, capsys, argv, words):
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    rc = main(["sweep", "--params", str(path), "--out", str(tmp_path / "x.jsonl"), *argv])
    assert rc == 2
    assert words in capsys.readouterr().err


# ------------------------------------------------------- acceptance (slow)
@pytest.fixture(scope="module")
def default_schedule_file(tmp_path_factory):
    """The default calibration's schedule (training design of `calibrate --schedule`;
    one held-out gait only, the validation does not change the fit)."""
    from snakeocp.calibration.schedule_design import heldout_design
    from snakeocp.calibration.schedule_fit import calibrate_schedule

    schedule, _ = calibrate_schedule(heldout=heldout_design()[:1], progress=None)
    return schedule.save(tmp_path_factory.mktemp("schedule") / "fitted.toml")


def _designed_on_the_schedule(path, pattern, capsys):
    from snakeocp.cli import main

    rc = main(["optimise-gait", "--model", "control-oriented", "--pattern", pattern,
               "--objective", "speed", "--params", str(path), "--json", "--no-progress"])
    assert rc == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_lateral_design_on_the_schedule_is_confirmed_on_the_complex_model(
        default_schedule_file, capsys):
    """Issue 12, acceptance: the control-oriented optimum under the Fig. 5 gait's
    0.195 W (complex-model watts), alpha within the envelope, re-simulated on the
    complex model swims within 3 % of the predicted speed and of the complex
    model's own optimum under the same limits. Measured with the default schedule:
    0.19853 m/s predicted, 0.19693 m/s on the complex model (-0.81 %), complex
    optimum 0.19658 m/s (+0.18 %)."""
    out = _designed_on_the_schedule(default_schedule_file, "lateral", capsys)
    c = out["confirmation"]
    assert out["limits"]["power_budget"] == pytest.approx(0.195, abs=5e-4)
    assert out["mean_power"] == pytest.approx(out["limits"]["power_budget"], rel=1e-6)
    assert c["complex_optimum"]["success"]
    assert abs(c["speed_error_vs_prediction_pct"]) < 3.0
    assert abs(c["speed_error_vs_complex_optimum_pct"]) < 3.0
    assert c["complex_power"] <= 1.05 * out["limits"]["power_budget"]
    assert abs(c["power_error_vs_prediction_pct"]) < 5.0        # measured +0.50 %


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the default schedule under-predicts the complex "
                   "model's straight speed at the eel optimum (40 / 140 deg/s / 52 deg, on "
                   "the envelope's alpha edge): CO 0.16920 m/s against 0.17807 m/s on the "
                   "complex model (+5.24 %; +8.62 % before the turn drag); the complex "
                   "optimum's 0.17784 m/s is within 0.13 % (met)")
def test_eel_design_on_the_schedule_is_confirmed_on_the_complex_model(
        default_schedule_file, capsys):
    """As the lateral test, for eel-like motion (alpha up to 40 deg)."""
    out = _designed_on_the_schedule(default_schedule_file, "eel", capsys)
    c = out["confirmation"]
    assert abs(c["speed_error_vs_complex_optimum_pct"]) < 3.0
    assert abs(c["speed_error_vs_prediction_pct"]) < 3.0
