"""The compiled DOP853 integrator (snakeocp.compiled.native): its order and its
samples at the stability limit against exact solutions, step rejection, NaN and
work-limit failures in words, resumed calls, and the closed loop against IDAS on
a small model."""

import casadi as ca
import numpy as np
import pytest

from snakeocp import ComplexParams, ControlOrientedParams, compiled, make_model
from snakeocp.compiled import native
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.simulate import simulate
from snakeocp.status import Status

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")


def _oscillator():
    """x'' = -w^2 x - 2 z w x' (p = [w, z]): exact solution known."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    xdot = ca.vertcat(x[1], -p[0] ** 2 * x[0] - 2 * p[1] * p[0] * x[1])
    return ca.Function("osc_test", [t, x, p], [xdot], ["t", "x", "p"], ["xdot"])


def _exact(t, w, z):
    """The oscillator from x = 1, x' = 0 (under-damped)."""
    wd = w * np.sqrt(1 - z ** 2)
    e = np.exp(-z * w * t)
    return np.stack([e * (np.cos(wd * t) + z * w / wd * np.sin(wd * t)),
                     -e * (w ** 2 / wd) * np.sin(wd * t)], axis=1)


def test_order_against_the_exact_solution(compiling):
    """The error falls with the tolerance as an 8th-order method's does (about
    tol^(8/9) per step size), with fewer than 2.5 times the evaluations per two
    decades; a sparse output grid does not force small steps."""
    f, w, z = _oscillator(), 7.0, 0.05
    grid = np.linspace(0.3, 3.0, 10)
    errors, evals = [], []
    for tol in (1e-6, 1e-8, 1e-10):
        F = native.ode_integrator("osc", f, grid, tol, tol, 10000)
        xs, error, stats = F.run([1.0, 0.0], [w, z])
        assert error is None and xs.shape == (10, 2)
        errors.append(np.max(np.abs(xs - _exact(grid, w, z))))
        evals.append(stats["n_fev"])
    assert errors[0] < 1e-4 and errors[2] < 1e-8
    assert errors[1] < errors[0] / 30 and errors[2] < errors[1] / 30
    assert evals[1] < 2.5 * evals[0] and evals[2] < 2.5 * evals[1]
    assert stats["n_steps"] > 3 * grid.size         # several steps per output interval


def test_samples_at_the_stability_limit_are_as_accurate_as_the_steps(compiling):
    """A joint under the PD (41), k_p = 200, k_d = 50 (poles -4.4, -45.6 1/s),
    tracking sin t from on the reference, rtol = atol = 1e-5: the steps sit at
    DOP853's stability limit (several per output interval, some rejected), where
    its interpolant misses the joint velocity by 1.2e-3 (scipy's DOP853 with
    t_eval on this very problem). Every sample here is a step end: within 3e-5
    of sin t, cos t on a 0.4 s grid, and within 1e-6 on Fig. 5's 0.05 s grid."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    r, rd, rdd = ca.sin(t), ca.cos(t), -ca.sin(t)
    f = ca.Function("pd_test", [t, x, p], [ca.vertcat(x[1], rdd + p[1] * (rd - x[1])
                                                      + p[0] * (r - x[0]))])
    for spacing, n_min, bound in ((0.4, 4, 3e-5), (0.05, 1, 1e-6)):
        grid = np.arange(1, int(round(40 / spacing)) + 1) * spacing
        xs, error, stats = native.ode_integrator("pd", f, grid, 1e-5, 1e-5, 10000).run(
            [0.0, 1.0], [200.0, 50.0])
        assert error is None and stats["n_steps"] >= n_min * grid.size
        exact = np.stack([np.sin(grid), np.cos(grid)], axis=1)
        assert np.max(np.abs(xs - exact)) < bound
    assert stats["n_steps"] < 1.2 * grid.size       # on the 0.05 s grid: one step each


def test_a_too_long_first_try_is_rejected_and_the_result_still_accurate(compiling):
    """Stiff decay x' = -k x from a step far beyond the stable one: rejected steps,
    then the exact e^(-k t) to the tolerance."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("p")
    f = ca.Function("decay_test", [t, x, p], [-p * x + ca.cos(t)], ["t", "x", "p"], ["xdot"])
    k, grid = 300.0, np.linspace(0.05, 1.0, 20)
    F = native.ode_integrator("decay", f, grid, 1e-9, 1e-12, 100000)
    xs, error, stats = F.run([1.0], [k])
    assert error is None and stats["n_rejected"] > 0
    exact = (np.exp(-k * grid) * (1 - k / (1 + k * k))
             + (k * np.cos(grid) + np.sin(grid)) / (1 + k * k))
    assert np.max(np.abs(xs[:, 0] - exact)) < 1e-8


def test_nan_stops_the_run_in_words_and_keeps_the_samples_before(compiling):
    """x' = sqrt(1 - 4 t): NaN past t = 0.25; samples before it are kept and exact."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("p")
    f = ca.Function("nan_test", [t, x, p], [p * ca.sqrt(1 - 4 * t)], ["t", "x", "p"], ["xdot"])
    grid = np.linspace(0.02, 1.0, 50)
    xs, error, _ = native.ode_integrator("nan", f, grid, 1e-8, 1e-8, 10000).run([0.0], [1.0])
    assert error is not None and "RHSFUNC_FAIL" in str(error)
    assert 5 <= len(xs) <= 13 and np.all(np.isfinite(xs))
    exact = (1 - (1 - 4 * grid[:len(xs)]) ** 1.5) / 6
    assert np.max(np.abs(xs[:, 0] - exact)) < 1e-6
    xs, error, _ = native.ode_integrator("nan", f, grid, 1e-8, 1e-8, 10000).run([0.0],
                                                                             [np.nan])
    assert len(xs) == 0 and "RHSFUNC_FAIL" in str(error)
    F = native.ode_integrator("osc", _oscillator(), grid, 1e-10, 1e-10, 3)
    xs, error, _ = F.run([1.0, 0.0], [60.0, 0.0])
    assert "TOO_MUCH_WORK" in str(error) and len(xs) < grid.size
    with pytest.raises(ValueError, match="x0 must have 2 entries and p 2, got 3 and 2"):
        F.run([1.0, 0.0, 0.0], [60.0, 0.0])


def test_calls_resumed_after_the_evaluation_budget_give_the_same_numbers(compiling,
                                                                        monkeypatch):
    """The run returns to Python every EVALUATIONS_PER_CALL evaluations (for Ctrl-C);
    resuming continues the same steps: bit-identical to one call, and the count of
    steps towards max_steps goes on."""
    grid = np.linspace(0.01, 5.0, 500)
    F = native.ode_integrator("osc", _oscillator(), grid, 1e-9, 1e-9, 10000)
    one, _, s1 = F.run([1.0, 0.0], [7.0, 0.05])
    monkeypatch.setattr(native, "EVALUATIONS_PER_CALL", 50)
    many, error, s2 = F.run([1.0, 0.0], [7.0, 0.05])
    assert error is None and s2["n_steps"] == s1["n_steps"]
    assert np.array_equal(one, many)
    # max_steps counts on across calls (before: reset by each, a blow-up ran for ever)
    F = native.ode_integrator("osc", _oscillator(), grid[-1:], 1e-9, 1e-9, 20)
    xs, error, stats = F.run([1.0, 0.0], [7.0, 0.05])
    assert "TOO_MUCH_WORK" in str(error) and stats["n_steps"] == 20 and len(xs) == 0
    # an output time given twice (two sample times rounded to one) repeats the state
    F = native.ode_integrator("osc", _oscillator(), [0.5, 0.5, 1.0], 1e-9, 1e-9, 10000)
    xs, error, _ = F.run([1.0, 0.0], [7.0, 0.05])
    assert error is None and np.array_equal(xs[0], xs[1]) and np.all(np.isfinite(xs))


@pytest.mark.parametrize("name,kind", [("control-oriented", "acceleration"),
                                       ("complex", "acceleration"),
                                       ("control-oriented", "torque")])
def test_closed_loop_agrees_with_idas_at_tight_tolerance(compiling, name, kind):
    """Both models (N = 3) and both PD laws through an offset switch: every state at
    every sample within 1e-8 of IDAS at 1e-11, the same final position to 1e-9 m."""
    params = (ControlOrientedParams if name == "control-oriented" else ComplexParams).paper(3)
    model = make_model(name, params)
    amp = 0.05 if name == "control-oriented" else 0.5
    gait = Gait("lateral", amp, offset=OffsetSchedule(((1.0, 2.0, 0.2 * amp),)))
    t = np.linspace(0, 3, 61)
    pd = JointPD(kind=kind) if kind == "acceleration" else JointPD(kp=20.0, kd=5.0,
                                                                   kind="torque")
    ref = simulate(model, gait, pd, solver="idas", timepts=t, rtol=1e-11, atol=1e-11)
    tr = simulate(model, gait, pd, timepts=t, rtol=1e-10, atol=1e-10, solver="dop853")
    assert tr.status is Status.SUCCESS and tr.solver_stats["segments"] == 3
    assert tr.settings["solver"] == "dop853"
    assert np.max(np.abs(tr.x - ref.x)) < 1e-8
    assert np.max(np.abs(tr.cm_position[-1] - ref.cm_position[-1])) < 1e-9
    assert np.max(np.abs(tr.u - ref.u)) < 1e-6


def test_blown_up_coefficient_gives_the_reason_in_words(compiling):
    """As with IDAS: a NaN coefficient ends the run with the partial trajectory and
    the words, not a code."""
    model = make_model("control-oriented", ControlOrientedParams.paper(3))
    p = model.params_vector()
    p[model.param_names.index("c_n")] = float("nan")
    tr = simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 2, 21), params=p,
                  solver="dop853", raise_on_failure=False)
    assert tr.status is Status.INTEGRATOR_FAILED and tr.t.size >= 1
    assert "integrator dop853 failed between t = 0 s and t = 0.1 s" in tr.message
    assert "NaN or inf" in tr.message and "RHSFUNC" not in tr.message


def test_it_refuses_clearly_where_it_cannot_run(compiling, monkeypatch):
    model = make_model("control-oriented", ControlOrientedParams.paper(3))
    compiled.set_enabled(False)
    with pytest.raises(ValueError, match="compilation is switched off"):
        simulate(model, Gait("lateral", 0.04), timepts=[0, 1], solver="dop853")
    compiled.set_enabled(True)
    monkeypatch.setenv("SNAKEOCP_CC", "no-such-compiler-here")
    native._BY_FUNCTION.clear()
    with pytest.raises(compiled.NativeSolverUnavailable, match="no C compiler"):
        simulate(model, Gait("lateral", 0.04), timepts=[0, 1], solver="dop853",
                 rtol=1e-7)


def test_it_refuses_clearly_for_a_model_made_without_compiling(compiling, monkeypatch,
                                                                capsys):
    """A model made with compilation off has no stored graph to name its ODE by: the
    refusal is still the one in words (it was "f must be a Function ..."), from the
    API and from the command (exit 2, no traceback)."""
    from snakeocp.cli import main

    compiled.set_enabled(False)
    model = make_model("control-oriented", ControlOrientedParams.paper(3))
    with pytest.raises(ValueError, match="compilation is switched off"):
        simulate(model, Gait("lateral", 0.04), timepts=[0, 1], solver="dop853")
    assert main(["simulate", "--no-compile", "--model", "control-oriented", "--links", "3",
                 "--solver", "dop853", "--t-final", "1"]) == 2
    err = capsys.readouterr().err
    assert "compilation is switched off" in err and "Traceback" not in err, err
    compiled.set_enabled(True)
    monkeypatch.setenv("SNAKEOCP_CC", "no-such-compiler-here")
    with pytest.raises(compiled.NativeSolverUnavailable, match="no C compiler"):
        simulate(model, Gait("lateral", 0.04), timepts=[0, 1], solver="dop853")


_INTERRUPTED_DOP853 = r"""
import json, sys
import numpy as np
from snakeocp import compiled
from snakeocp.models import make_model
from snakeocp.gaits import Gait
from snakeocp.simulate import SimulationInterrupted, simulate
from snakeocp.status import Status

compiled.set_enabled(True)
model, gait = make_model("control-oriented"), Gait("lateral", 0.043)
n = 20001
simulate(model, gait, timepts=np.linspace(0, 1, n), solver="dop853")   # compiles
print("ready", flush=True)
try:
    simulate(model, gait, timepts=np.linspace(0, 400000, n), solver="dop853",
             raise_on_failure=False)
    print(json.dumps({"finished": True}), flush=True)
    sys.exit(0)
except SimulationInterrupted as err:
    tr = err.trajectory
    print(json.dumps({"is_interrupted": tr.status is Status.INTERRUPTED,
                      "keyboard": isinstance(err, KeyboardInterrupt), "k": int(tr.t.size),
                      "finite": bool(np.isfinite(tr.x).all())}), flush=True)
ref = simulate(model, gait, timepts=tr.t, solver="dop853")
print(json.dumps({"deviation": float(np.abs(ref.x - tr.x).max())}), flush=True)
sys.exit(130)
"""


@pytest.mark.slow
def test_ctrl_c_stops_a_dop853_run_and_keeps_its_samples(interrupted_script, tmp_path,
                                                         monkeypatch):
    """SIGINT during a long compiled run (about 10 s uninterrupted) ends it within a
    second with SimulationInterrupted holding the samples reached, which a fresh
    run to the same times reproduces."""
    import json

    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    proc, first, stopped = interrupted_script(_INTERRUPTED_DOP853, after=1.0)
    second = json.loads(proc.stdout.readline())
    assert proc.wait(timeout=120) == 130
    assert "finished" not in first, "the run ended before the interrupt"
    assert stopped < 1.0, f"simulate took {stopped:.1f} s to stop after SIGINT"
    assert first["is_interrupted"] and first["keyboard"] and first["finite"]
    assert first["k"] > 10
    assert second["deviation"] < 1e-5
