"""Gait optimisation by direct collocation: physics and numerics checks.

Fast tests use N = 4 links and few intervals; the N = 10 and brute-force checks
are marked slow (``--runslow``).
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from snakeocp.gaits import Gait
from snakeocp.models import make_model
from snakeocp.ocp import DirectCollocation, GaitProblem, SolverOptions, solve_gait
from snakeocp.params import ComplexParams, ControlOrientedParams
from snakeocp.scenarios import PAPER_AMPLITUDE
from snakeocp.simulate import simulate
from snakeocp.status import SolveFailure, Status

N = 4
AMP = {"control-oriented": 0.05, "complex": math.radians(20.0)}


@pytest.fixture(scope="module")
def models():
    return {"control-oriented": make_model("control-oriented", ControlOrientedParams.paper(N)),
            "complex": make_model("complex", ComplexParams.paper(N))}


def paper_gait_steady(model, pattern="lateral", periods=14):
    """Mean speed and power of the paper's gait over its last simulated period."""
    gait = Gait(pattern, PAPER_AMPLITUDE[model.name], math.radians(120), math.radians(40))
    T = gait.period
    traj = simulate(model, gait, timepts=np.linspace(0, periods * T, periods * 200 + 1))
    w = ((periods - 1) * T, periods * T)
    return traj.mean_forward_velocity(w), traj.mean_power(w)


@pytest.fixture(scope="module")
def co_speed(models):
    """Fastest lateral gait of the control-oriented model at the paper gait's power."""
    m = models["control-oriented"]
    U0, P0 = paper_gait_steady(m)
    prob = GaitProblem(m, "lateral", "speed", max_amplitude=AMP[m.name], power_budget=P0)
    return prob, solve_gait(prob, DirectCollocation(12, 3)), U0, P0


def test_speed_optimum_beats_paper_gait_and_resimulates(co_speed):
    prob, sol, U0, P0 = co_speed
    assert sol.success, sol.message
    # the paper gait is feasible (same power, smaller amplitude): the optimum is faster
    assert sol.mean_forward_velocity > U0 * 1.01
    # the budget binds: more power would buy more speed
    assert sol.mean_power == pytest.approx(P0, rel=1e-6)
    # IDAS from the collocation initial state reproduces speed and power
    rs = sol.resimulation
    assert rs.status == "success"
    assert rs.velocity_error < 1e-4
    assert rs.power_error < 1e-4
    assert rs.periodicity_error < 1e-3
    # a zero-offset sinusoid swims straight (mirror symmetry over half a period)
    assert abs(sol.heading_change) < 1e-8
    assert np.max(np.abs(sol.grid.joint_coordinates)) <= AMP[prob.model.name] * (1 + 1e-4)


def test_speed_and_power_problems_are_dual(co_speed, models):
    """Min power at the max speed reached with budget P0 costs P0 (same optimum)."""
    prob, sol, _, P0 = co_speed
    dual = GaitProblem(prob.model, "lateral", "power", max_amplitude=prob.max_amplitude,
                       speed=sol.mean_forward_velocity)
    sd = solve_gait(dual, DirectCollocation(12, 3), warm_start=sol, resimulate_solution=False)
    assert sd.success, sd.message
    assert sd.mean_power == pytest.approx(P0, rel=1e-4)
    assert sd.omega == pytest.approx(sol.omega, rel=1e-3)
    assert sd.beta == pytest.approx(sol.beta, rel=1e-3)


def test_refinement_converges(models):
    """Radau with 3 points is of order 2d - 1 = 5: each halving of the interval
    divides the change of the optimum by about 2^5 = 32 (we ask for > 16)."""
    m = models["control-oriented"]
    prob = GaitProblem(m, "lateral", "speed", max_amplitude=0.05, power_budget=0.1)
    U = [solve_gait(prob, DirectCollocation(k, 3), resimulate_solution=False)
         .mean_forward_velocity for k in (4, 8, 16, 32)]
    d = np.abs(np.diff(U))
    assert d[0] / d[1] > 16 and d[1] / d[2] > 16


def test_radau_and_legendre_agree(co_speed):
    prob, sol, _, _ = co_speed
    leg = solve_gait(prob, DirectCollocation(12, 3, "legendre"), resimulate_solution=False)
    assert leg.success, leg.message
    assert leg.mean_forward_velocity == pytest.approx(sol.mean_forward_velocity, rel=1e-5)
    assert leg.omega == pytest.approx(sol.omega, rel=1e-4)


def test_free_form_at_least_as_fast_as_sinusoid(co_speed):
    prob, sol, _, P0 = co_speed
    free = GaitProblem(prob.model, "free", "speed", max_amplitude=prob.max_amplitude,
                       power_budget=P0)
    sf = solve_gait(free, DirectCollocation(12, 3), warm_start=sol)
    assert sf.success, sf.message
    # the sinusoid is (up to the PD transient) a free-form gait: free-form is no worse
    assert sf.mean_forward_velocity >= sol.mean_forward_velocity * (1 - 1e-6)
    assert sf.mean_power <= P0 * (1 + 1e-6)
    assert abs(sf.heading_change) < 1e-7                 # imposed, not free
    assert sf.resimulation.status == "success"
    assert sf.resimulation.velocity_error < 1e-2


def test_complex_model_speed(models):
    m = models["complex"]
    U0, P0 = paper_gait_steady(m)
    prob = GaitProblem(m, "lateral", "speed", max_amplitude=AMP["complex"], power_budget=P0)
    sol = solve_gait(prob, DirectCollocation(10, 3))
    assert sol.success, sol.message
    assert sol.mean_forward_velocity > U0
    assert sol.resimulation.velocity_error < 1e-4


def test_cost_of_transport_at_required_speed(models):
    m = models["control-oriented"]
    prob = GaitProblem(m, "eel", "cot", max_amplitude=0.05, speed=0.05)
    sol = solve_gait(prob, DirectCollocation(10, 3))
    assert sol.success, sol.message
    assert sol.mean_forward_velocity >= 0.05 * (1 - 1e-6)
    # independently of the collocation: re-simulate one period with IDAS and
    # integrate the actuator power from the simulated torques and joint velocities
    traj = sol.resimulation.trajectory
    t = traj.t
    energy = np.trapezoid(np.sum(traj.u * traj.joint_velocities, axis=1), t)
    distance = np.trapezoid(traj.forward_velocity, t)
    assert sol.cost_of_transport == pytest.approx(energy / distance, rel=1e-4)
    # the optimum of the cost of transport is not the cheapest gait at any speed:
    # the speed floor binds
    assert sol.mean_forward_velocity == pytest.approx(0.05, rel=1e-6)


def test_absolute_power_costs_more(models):
    m = models["control-oriented"]
    kw = dict(max_amplitude=0.05, speed=0.08)
    s = solve_gait(GaitProblem(m, "lateral", "power", **kw), DirectCollocation(10, 3),
                   resimulate_solution=False)
    a = solve_gait(GaitProblem(m, "lateral", "power", power="absolute", **kw),
                   DirectCollocation(10, 3), resimulate_solution=False)
    assert s.success and a.success
    # |P| >= P pointwise, so the optimum of the absolute convention is no cheaper
    assert a.mean_absolute_power >= s.mean_power * (1 - 1e-6)


def test_actuator_bound_holds(models):
    m = models["control-oriented"]
    free_sol = solve_gait(GaitProblem(m, "lateral", "speed", max_amplitude=0.05,
                                      power_budget=0.2), DirectCollocation(10, 3),
                          resimulate_solution=False)
    umax = 0.5 * free_sol.max_abs_actuator
    sol = solve_gait(GaitProblem(m, "lateral", "speed", max_amplitude=0.05, power_budget=0.2,
                                 max_actuator=umax), DirectCollocation(10, 3))
    assert sol.success, sol.message
    assert sol.max_abs_actuator <= umax * (1 + 1e-6)
    assert sol.mean_forward_velocity < free_sol.mean_forward_velocity


def test_infeasible_speed_gives_a_message_not_a_traceback(models):
    m = models["control-oriented"]
    prob = GaitProblem(m, "lateral", "power", max_amplitude=0.05, power_budget=0.02,
                       speed=0.3)
    sol = solve_gait(prob, DirectCollocation(8, 3), SolverOptions(max_iter=150),
                     resimulate_solution=False, raise_on_failure=False)
    assert not sol.success and sol.status is not Status.SUCCESS
    assert sol.solver_status in sol.message and "IPOPT" in sol.message
    assert "out of reach" in sol.message
    best = sol.closest_feasible
    assert best is not None and best.success
    assert best.mean_forward_velocity < 0.3
    assert best.mean_power <= 0.02 * (1 + 1e-6)
    # no iterate meets the limits: the one closest to feasibility is kept
    assert sol.iterate == "least-violation iterate"
    assert "smallest constraint violation" in sol.message
    assert sol.constraint_violation > 1e-6
    assert sol.grid.x.shape[1] == m.n_x


@pytest.fixture(scope="module")
def co_budget(models):
    m = models["control-oriented"]
    prob = GaitProblem(m, "lateral", "speed", max_amplitude=0.05, power_budget=0.1)
    return prob, solve_gait(prob, DirectCollocation(6, 3), resimulate_solution=False)


def test_failure_raises_by_default_and_keeps_the_result(co_budget):
    prob, _ = co_budget
    with pytest.raises(SolveFailure) as err:
        solve_gait(prob, DirectCollocation(6, 3), SolverOptions(max_iter=0),
                   resimulate_solution=False)
    res = err.value.result
    assert err.value.status is Status.MAX_ITERATIONS and res.status is Status.MAX_ITERATIONS
    assert res.solver_status == "Maximum_Iterations_Exceeded"
    assert str(err.value) == res.message and "iteration limit" in res.message
    assert res.grid.x.shape[1] == prob.model.n_x


def test_iteration_limit_from_an_infeasible_start_keeps_least_violation(co_budget):
    """With no iteration at all the only iterate is the simulated warm start, which
    violates the collocation equations (linear interpolation of a simulated orbit):
    the least-violation branch, deterministically."""
    prob, _ = co_budget
    cut = solve_gait(prob, DirectCollocation(6, 3), SolverOptions(max_iter=0),
                     resimulate_solution=False, raise_on_failure=False)
    assert cut.status is Status.MAX_ITERATIONS
    assert cut.iterate == "least-violation iterate"
    assert cut.constraint_violation > 1e-6
    assert "smallest constraint violation" in cut.message


def test_iteration_limit_near_the_optimum_keeps_the_best_feasible_iterate(co_budget):
    """From the optimum's own samples, with a tolerance IPOPT cannot meet, the
    iterates become feasible within a few steps but never converge: the
    best-feasible branch, deterministically. The kept objective can only improve
    as more iterates are seen (lowest objective among the feasible ones)."""
    prob, full = co_budget
    # below any NLP error reachable in floating point: IPOPT cannot converge
    tight = dict(tol=1e-300, acceptable_tol=1e-300, constr_viol_tol=1e-300)
    cuts = [solve_gait(prob, DirectCollocation(6, 3), SolverOptions(max_iter=n, **tight),
                       warm_start=full, resimulate_solution=False, raise_on_failure=False)
            for n in (8, 12)]
    for cut in cuts:
        assert cut.status is Status.MAX_ITERATIONS, cut.message
        assert cut.iterate == "best feasible iterate"
        assert cut.constraint_violation <= 1e-6
        assert "meets every constraint" in cut.message
        # a real gait on the way to the optimum, not the optimum itself
        assert cut.mean_forward_velocity <= full.mean_forward_velocity * (1 + 1e-6)
        assert cut.mean_forward_velocity == pytest.approx(full.mean_forward_velocity,
                                                          rel=1e-3)
    assert cuts[1].objective <= cuts[0].objective


@pytest.mark.parametrize("kwargs,match", [
    (dict(objective="power"), "needs speed"),
    (dict(pattern="crawl"), "pattern must be one of"),
    (dict(objective="fast"), "objective must be one of"),
    (dict(power_budget=-1.0), "power_budget must be > 0 W"),
    (dict(max_amplitude=0.0), "max_amplitude must be > 0 m"),
    (dict(frequency_bounds=(2.0, 1.0)), "frequency_bounds must satisfy"),
    (dict(power="net"), "power must be one of"),
])
def test_problem_rejects_bad_input(models, kwargs, match):
    with pytest.raises(ValueError, match=match):
        GaitProblem(models["control-oriented"], **kwargs)


def test_cli_json(tmp_path, models):
    args = ["--model", "control-oriented", "--pattern", "free", "--objective", "speed",
            "--links", "4", "--max-amplitude", "0.05", "--power-budget", "0.1",
            "--intervals", "8"]
    cmd = [sys.executable, "-m", "snakeocp", "optimise-gait", *args,
           "--out", str(tmp_path / "free.csv"), "--json"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    # the command solves the problem the library solves with the same settings
    sol = solve_gait(GaitProblem(models["control-oriented"], "free", "speed",
                                 max_amplitude=0.05, power_budget=0.1),
                     DirectCollocation(8, 3))
    for key in ("mean_forward_velocity", "mean_power", "cost_of_transport", "period"):
        assert out[key] == pytest.approx(getattr(sol, key), rel=1e-9), key
    assert (out["status"], out["solver_status"]) == ("success", sol.solver_status)
    assert out["iterations"] == sol.iterations
    assert out["resimulation_velocity_error"] == pytest.approx(
        sol.resimulation.velocity_error, rel=1e-6)
    assert out["alpha"] is None and out["trajectory_file"] == str(tmp_path / "free.csv")
    # the trajectory file is the refined period
    rows = np.genfromtxt(tmp_path / "free.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["t"], sol.refined.t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rows["forward_velocity"], sol.refined.forward_velocity,
                               rtol=1e-9, atol=1e-12)
    bad = subprocess.run([sys.executable, "-m", "snakeocp", "optimise-gait", "--model",
                          "complex", "--pattern", "lateral", "--objective", "power"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "needs --speed" in bad.stderr and not bad.stdout


def test_cli_reports_a_failed_solve_in_its_json(tmp_path):
    """A solve that does not converge is a result, not a traceback: exit status 1,
    the JSON says what happened."""
    cmd = [sys.executable, "-m", "snakeocp", "optimise-gait", "--model", "control-oriented",
           "--pattern", "lateral", "--objective", "speed", "--links", "4",
           "--max-amplitude", "0.05", "--power-budget", "0.1", "--intervals", "6",
           "--max-iter", "0", "--no-resimulate", "--json"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 1, res.stderr
    out = json.loads(res.stdout)
    assert out["success"] is False and out["status"] == "max_iterations"
    assert out["solver_status"] == "Maximum_Iterations_Exceeded"
    assert out["iterate"] == "least-violation iterate" and "iteration limit" in out["message"]
    assert "Traceback" not in res.stderr


# ------------------------------------------------------------------------- slow
@pytest.mark.slow
@pytest.mark.parametrize("name", ["control-oriented", "complex"])
def test_n10_beats_paper_and_resimulates(name):
    prm = ComplexParams.paper(10) if name == "complex" else ControlOrientedParams.paper(10)
    m = make_model(name, prm)
    U0, P0 = paper_gait_steady(m)
    amp = 0.05 if name == "control-oriented" else math.radians(20.0)
    sol = solve_gait(GaitProblem(m, "lateral", "speed", max_amplitude=amp, power_budget=P0),
                     DirectCollocation(20, 3))
    assert sol.success, sol.message
    assert sol.mean_forward_velocity > U0
    assert sol.resimulation.velocity_error < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("name", ["control-oriented", "complex"])
def test_optimum_beats_a_simulated_grid(name):
    """No grid point, simulated until settled, beats the collocation optimum under
    the same limits (within 0.5 %). The CPU-time comparison with a 1000-point grid is
    measured by ``studies/gait_optimisation.py --grid``, not in a timed unit test."""
    from snakeocp.ocp import grid_search

    prm = ComplexParams.paper(10) if name == "complex" else ControlOrientedParams.paper(10)
    m = make_model(name, prm)
    _, P0 = paper_gait_steady(m)
    amp = 0.05 if name == "control-oriented" else math.radians(16.0)
    prob = GaitProblem(m, "lateral", "speed", max_amplitude=amp, power_budget=P0)
    grid = grid_search(prob, np.linspace(amp / 4, amp, 4), np.linspace(0.5, 5.0, 5),
                       np.linspace(0.2, 1.5, 5))
    sol = solve_gait(prob, DirectCollocation(20, 3))
    assert sol.success, sol.message
    assert sol.mean_forward_velocity >= grid.best_metrics["mean_forward_velocity"] * 0.995


def test_cli_speed_default_power_budget_is_the_paper_gaits(models, capsys):
    """Issue 14 item 5: without --power-budget the speed objective is bounded by the
    paper gait's mean power (not run out to the omega and amplitude bounds), the
    active limits are printed and recorded."""
    from snakeocp.cli import main

    base = ["optimise-gait", "--model", "control-oriented", "--pattern", "lateral",
            "--objective", "speed", "--links", str(N), "--intervals", "8",
            "--no-resimulate", "--json"]
    assert main(base) == 0
    stdout, err = capsys.readouterr()
    out = json.loads(stdout)
    limits = out["limits"]
    _, P0 = paper_gait_steady(models["control-oriented"])
    assert limits["power_budget_source"] == "default: paper gait"
    assert math.isfinite(limits["power_budget"])
    assert limits["power_budget"] == pytest.approx(P0, rel=1e-4)
    assert out["problem"]["power_budget"] == limits["power_budget"]
    assert limits["max_amplitude"] == pytest.approx(
        models["control-oriented"].default_joint_bound())
    assert out["success"]
    assert out["mean_power"] <= limits["power_budget"] * (1 + 1e-6)
    assert out["omega"] < 20.0 * 0.99             # not at the frequency bound
    assert "active limits" in err and "default: paper gait" in err
    # a given budget is used as given and says so
    assert main([*base, "--power-budget", "0.1"]) == 0
    out = json.loads(capsys.readouterr()[0])
    assert out["limits"]["power_budget"] == 0.1
    assert out["limits"]["power_budget_source"] == "--power-budget"
    assert out["mean_power"] <= 0.1 * (1 + 1e-6)
