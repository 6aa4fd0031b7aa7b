"""Model predictive control (issue 16): the state map, the prediction's
transcription, solver agreement, the receding-horizon loop and its fallback.

The fast set uses short horizons on CasADi's virtual machine; the closed-loop
acceptance runs of the issue are marked slow.
"""

import math

import casadi as ca
import numpy as np
import pytest

from snakeocp.guidance import start_state
from snakeocp.models import make_model
from snakeocp.mpc import (MpcLimits, MpcSettings, MpcWeights, PredictionSolver, command_map,
                          power_parameters,
                          gait_vector, initial_plan, run_mpc, state_map, transcribe)
from snakeocp.mpc.loop import RAM2016_GAIT
from snakeocp.mpc.solvers import solver_options


@pytest.fixture(scope="module")
def predictor():
    return make_model("control-oriented", current=True)


@pytest.fixture(scope="module")
def complex_plant():
    return make_model("complex", added_mass="kirchhoff", current=True)


def _with_current(model, vy=0.05):
    p = model.default_params.copy()
    p[model.param_names.index("current_y")] = vy
    return p


def test_state_map_keeps_heading_position_and_velocity(complex_plant, predictor):
    rng = np.random.default_rng(3)
    x = rng.normal(size=complex_plant.n_x) * 0.3
    z = np.array(state_map(complex_plant, predictor)(x)).ravel()
    n = complex_plant.n_links
    heading = float(np.mean(x[:n]))
    i = predictor.planar.position
    assert z[predictor.planar.heading] == pytest.approx(heading, abs=1e-14)
    np.testing.assert_allclose(z[i:i + 2], x[n:n + 2], atol=1e-14)
    # CM velocity over ground is the same vector in both coordinates
    vel_pred = np.array(predictor.output("cm_velocity", z)).ravel()
    np.testing.assert_allclose(vel_pred, x[2 * n + 2:], atol=1e-13)
    # joints: the paper's amplitude equivalence
    k = predictor.joint.per_radian
    np.testing.assert_allclose(z[:n - 1], k * np.diff(x[:n]), atol=1e-14)
    np.testing.assert_allclose(z[n + 2:2 * n + 1], k * np.diff(x[n + 2:2 * n + 2]), atol=1e-13)
    assert z[2 * n + 1] == pytest.approx(np.mean(x[n + 2:2 * n + 2]), abs=1e-14)
    assert command_map(complex_plant, predictor) == pytest.approx(1 / k)


def test_state_map_of_the_start_and_identity(complex_plant, predictor):
    x_c = start_state(complex_plant, (0.0, 1.97), math.radians(-88.3))
    x_o = start_state(predictor, (0.0, 1.97), math.radians(-88.3))
    np.testing.assert_allclose(np.array(state_map(complex_plant, predictor)(x_c)).ravel(),
                               x_o, atol=1e-14)
    rng = np.random.default_rng(4)
    z = rng.normal(size=predictor.n_x)
    np.testing.assert_allclose(np.array(state_map(predictor, predictor)(z)).ravel(), z,
                               atol=1e-14)


def test_stage_map_joints_are_double_integrators(predictor):
    """Under a commanded acceleration the joints follow phi'' = a exactly (computed
    torque), and RK4 integrates a quadratic exactly; the energy state is the
    integral of |phi'|^2."""
    s = MpcSettings(stages=4, compile=False)
    tr = transcribe(predictor, s)
    rng = np.random.default_rng(5)
    x = start_state(predictor, (0.3, -0.2), 0.4)
    nq, nu = predictor.n_q, predictor.n_u
    x[:nu] = rng.normal(size=nu) * 0.02
    x[nq:nq + nu] = rng.normal(size=nu) * 0.05
    a = rng.normal(size=nu) * 0.5
    z1 = np.array(tr.stage(np.concatenate([x, [0.0]]), a, _with_current(predictor))).ravel()
    h = s.dt
    np.testing.assert_allclose(z1[:nu], x[:nu] + h * x[nq:nq + nu] + h**2 / 2 * a, atol=1e-14)
    np.testing.assert_allclose(z1[nq:nq + nu], x[nq:nq + nu] + h * a, atol=1e-14)
    v0 = x[nq:nq + nu]
    energy = np.sum(v0**2 * h + v0 * a * h**2 + a**2 * h**3 / 3)
    assert z1[-1] == pytest.approx(energy, rel=1e-12)


def _fixed_step(predictor, solver, stages=8, objective="path", **kw):
    tr, s, w0, P = _fixed_problem(predictor, solver, stages, objective, **kw)
    return tr, PredictionSolver(tr, s).solve(w0, P), s


def _fixed_problem(predictor, solver, stages=8, objective="path", **kw):
    s = MpcSettings(nlp_solver=solver, stages=stages, objective=objective, compile=False,
                    tol=1e-8, max_iter=200, power_budget=0.3, power_scale=4.0, **kw)
    tr = transcribe(predictor, s)
    lay = tr.layout
    P = np.zeros(lay["size"].stop)
    x0 = start_state(predictor, (0.0, 0.5), math.radians(-30.0))
    P[lay["x_init"]] = x0
    P[lay["p"]] = _with_current(predictor)
    P[lay["path"]] = [0.0, 0.0, 0.0]
    P[lay["gait"]] = gait_vector(RAM2016_GAIT, predictor)
    P[lay["weights"]] = s.weights.vector()
    P[lay["energy_budget"]], P[lay["stage_power"]] = power_parameters(s, s.power_scale)
    w0 = initial_plan(tr, predictor, s, x0, P, RAM2016_GAIT)
    return tr, s, w0, P


def _start_plan(tr, predictor, s):
    """The roll-out the fixed step starts from."""
    lay = tr.layout
    x0 = start_state(predictor, (0.0, 0.5), math.radians(-30.0))
    P = np.zeros(lay["size"].stop)
    P[lay["t0"]] = 0.0
    P[lay["p"]] = _with_current(predictor)
    return initial_plan(tr, predictor, s, x0, P, RAM2016_GAIT)


def test_fatrop_agrees_with_ipopt_on_a_fixed_step(predictor):
    tr, ref, _ = _fixed_step(predictor, "ipopt")
    _, fat, _ = _fixed_step(predictor, "fatrop")
    assert ref.status.ok and fat.status.ok, (ref.message, fat.message)
    assert fat.cost == pytest.approx(ref.cost, rel=1e-6)
    _, A_ref = tr.split(ref.w)
    _, A_fat = tr.split(fat.w)
    a_max = MpcLimits().joint_acceleration * predictor.joint.per_radian
    assert np.max(np.abs(A_fat - A_ref)) < 1e-4 * a_max


def test_bounds_hold_in_the_plan(predictor):
    tight = MpcLimits(joint_acceleration=5.0)
    tr, sol, s = _fixed_step(predictor, "ipopt", limits=tight,
                             weights=MpcWeights(acceleration=0.01))
    assert sol.status.ok
    _, A = tr.split(sol.w)
    a_max = 5.0 * predictor.joint.per_radian
    assert np.max(np.abs(A)) <= a_max * (1 + 1e-6)
    assert np.max(np.abs(A)) > 0.9 * a_max          # the tight limit is active


def test_node_power_bound_holds_and_binds_in_the_plan(predictor):
    """Every node k >= 1 of a converged plan keeps c |phi'_k|^2 <= power_peak *
    budget; with power_peak = 0.4 the bound is active (negative control:
    the roll-out the solve starts from breaks it)."""
    tr, sol, s = _fixed_step(predictor, "ipopt", power_peak=0.4, power_nodes=8)
    assert sol.status.ok, sol.message
    lay = tr.layout
    nq, nx = predictor.n_q, predictor.n_x
    S = predictor.joint_selector
    bound = s.power_peak * s.held_budget / s.power_scale     # the backed-off budget
    for w, breaks in ((sol.w, False), (_start_plan(tr, predictor, s), True)):
        Z, _ = tr.split(w)
        node = np.sum((Z[1:, nq:nx] @ S.T) ** 2, axis=1)
        assert (np.max(node) > bound * (1 + 1e-3)) == breaks
    Z, _ = tr.split(sol.w)
    node = np.sum((Z[1:, nq:nx] @ S.T) ** 2, axis=1)
    assert np.max(node) == pytest.approx(bound, rel=1e-4)         # active
    assert lay["stage_power"].stop - lay["stage_power"].start == 1


def test_power_defaults_follow_the_objective():
    path, speed = MpcSettings(), MpcSettings(objective="speed")
    assert path.power_peak == 1.5 and math.isinf(path.power_window) and path.power_nodes == 1
    assert speed.power_peak == 1.0 and speed.power_window == pytest.approx(speed.horizon)
    assert speed.power_nodes == speed.stages
    assert path.to_dict()["power_window"] is None
    # the path run's budget is held with a back-off; the speed objective's exactly
    assert path.power_backoff == 0.04 and speed.power_backoff == 0.0
    assert MpcSettings(objective="speed", power_budget=0.195).held_budget == 0.195
    kept = MpcSettings(objective="speed", power_peak=2.0, power_window=10.0)
    assert (kept.power_peak, kept.power_window) == (2.0, 10.0)
    with pytest.raises(ValueError, match="power_window"):
        MpcSettings(power_window=0.0)
    with pytest.raises(ValueError, match="power_peak"):
        MpcSettings(power_peak=-1.0)
    with pytest.raises(ValueError, match="power_nodes"):
        MpcSettings(power_nodes=0)


def test_rti_reduces_the_cost_of_the_start_plan(predictor):
    """One SQP iteration from the roll-out improves on the roll-out itself (a
    real-time iteration is judged by the closed loop, but its step must descend)."""
    tr, ref, s = _fixed_step(predictor, "ipopt")
    _, rti, _ = _fixed_step(predictor, "rti")
    assert rti.status.ok, rti.message
    assert ref.cost <= rti.cost + 1e-9


@pytest.mark.parametrize("qp_solver", ["hpipm", "qrqp"])
def test_rti_step_is_sqpmethods_first_iteration(predictor, qp_solver):
    """The RTI's one-call step (QP data, QP, full step) is sqpmethod's first
    iteration with the same Gauss-Newton Hessian, regularisation and QP: the same
    plan, multipliers and cost, to rounding."""
    tr, s, w0, P = _fixed_problem(predictor, "rti", qp_solver=qp_solver)
    plugin, opts = solver_options(s, tr)
    sqp = ca.nlpsol("sqp", plugin, tr.nlp, {**opts, "hess_lag": tr.gauss_newton,
                                            "expand": True})
    ref = sqp(x0=w0, p=P, lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
    w_ref = np.array(ref["x"]).ravel()
    one = PredictionSolver(tr, s)
    assert one.one_call
    sol = one.solve(w0, P)
    assert sol.status.ok, sol.message
    step = np.max(np.abs(w_ref - w0))
    assert step > 1e-2                                   # a real step was taken
    assert np.max(np.abs(sol.w - w_ref)) < 1e-9 * step
    assert np.max(np.abs(sol.lam_g - np.array(ref["lam_g"]).ravel())) < 1e-6
    assert sol.cost == pytest.approx(float(ref["f"]), rel=1e-10)


def test_closed_loop_on_the_control_oriented_plant_turns_towards_the_path(predictor):
    s = MpcSettings(nlp_solver="rti", compile=False)
    res = run_mpc(predictor, predictor, s, t_final=4.0, plant_params=_with_current(predictor),
                  predictor_params=_with_current(predictor))
    assert res.success
    assert res.solved.size == 40 and res.failures == 0
    h = res.trajectory.heading
    # from -88.3 deg the robot turns left, towards the line-of-sight heading
    assert h[-1] > h[0] + 0.3
    summary = res.summary()
    for key in ("median_solve_time", "p95_solve_time", "failures", "iterations_median"):
        assert key in summary


def test_waypoint_path_switches_segments_on_the_circle_of_acceptance(predictor):
    """A waypoint path: the loop follows the first segment until the CM enters
    the circle of acceptance of its end, then the next one; the cross-track error
    is measured to the segment active at each sample (negative control: to the
    first segment's line it is large at the end)."""
    from snakeocp.guidance import Path

    path = Path(((0.0, 0.0), (1.5, 0.0), (5.0, 1.5)), acceptance_radius=0.6)
    s = MpcSettings(nlp_solver="rti", compile=False, power_budget=5.0)
    res = run_mpc(predictor, predictor, s, t_final=20.0, path=path,
                  start_position=(0.0, 0.0), start_heading=0.0)
    summary = res.summary()
    assert res.success and summary["failures"] == 0
    assert summary["waypoints_reached"] == 2 and summary["waypoints_total"] == 2
    pos = res.trajectory.cm_position
    k_switch = int(np.flatnonzero(np.hypot(pos[:, 0] - 1.5, pos[:, 1]) < 0.6)[0])
    # before the switch: the error to the x axis; after it: to the second segment
    np.testing.assert_allclose(res.cross_track_error[:k_switch], pos[:k_switch, 1], atol=1e-12)
    after = slice(k_switch + 5, None)
    np.testing.assert_allclose(res.cross_track_error[after],
                               path.cross_track_error(pos[after], 1), atol=1e-12)
    # past the last waypoint it follows the last segment's line on
    assert pos[-1, 0] > 5.5 and abs(res.cross_track_error[-1]) < 0.1
    assert abs(path.cross_track_error(pos[-1:], 0)[0]) > 1.5


def test_failed_solves_fall_back_to_the_shifted_plan(predictor):
    """IPOPT with one iteration cannot converge: every step falls back, each is
    counted, and the plant still gets a control at every step; a run in which no
    solve succeeded has not succeeded, and says so."""
    from snakeocp.status import Status

    s = MpcSettings(nlp_solver="ipopt", stages=6, max_iter=1, compile=False)
    res = run_mpc(predictor, predictor, s, t_final=1.0, raise_on_failure=False)
    assert res.failures == res.solved.size == 10
    assert res.status is Status.SOLVER_FAILED and not res.success
    assert "all 10 solves failed" in res.message and "fallback plan" in res.message
    assert np.all(np.isfinite(res.commands)) and res.trajectory.t[-1] == pytest.approx(1.0)
    assert np.any(res.commands != 0)


def test_settings_are_checked():
    with pytest.raises(ValueError, match="objective"):
        MpcSettings(objective="fast")
    with pytest.raises(ValueError, match="nlp_solver"):
        MpcSettings(nlp_solver="snopt")
    with pytest.raises(ValueError, match="joint_angle"):
        MpcLimits(joint_angle=2.0)
    with pytest.raises(ValueError, match="lookahead"):
        MpcWeights(lookahead=-1.0)
    with pytest.raises(ValueError, match="stages"):
        MpcSettings(stages=0)


def test_command_json_and_trajectory(tmp_path, capsys):
    import json

    from snakeocp.cli import main

    out = tmp_path / "mpc.csv"
    rc = main(["mpc", "--plant", "control-oriented", "--horizon", "1", "--t-final", "0.5",
               "--current", "0", "0.05", "--out", str(out), "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["steps"] == 5 and data["stages"] == 10 and data["failures"] == 0
    assert 0 < data["median_solve_time"] <= data["p95_solve_time"] <= data["max_solve_time"]
    assert data["current"] == [0.0, 0.05]
    header = out.read_text().splitlines()[0]
    assert "cross_track_error" in header


@pytest.mark.parametrize("argv, word", [(["--rate", "-1"], "--rate"),
                                        (["--horizon", "0"], "--horizon"),
                                        (["--path", "no-such-path.toml"], "no-such-path")])
def test_command_rejects_bad_input(argv, word, capsys):
    from snakeocp.cli import main

    assert main(["mpc", "--t-final", "1", *argv]) == 2
    assert word in capsys.readouterr().err


# ------------------------------------------------------------ acceptance (slow)

@pytest.fixture(scope="module")
def path_runs():
    from snakeocp.mpc import ilos_scenario, path_scenario

    return path_scenario(t_final=300.0), ilos_scenario(t_final=300.0)


@pytest.mark.slow
def test_path_following_on_the_complex_plant_converges_before_200s(path_runs):
    """Issue 16: from the RAM 2016 start under V = (0, 0.05) m/s the period-mean
    cross-track error is below 0.05 m by t = 200 s and stays there to 300 s, with
    no failed step; and MPC converges faster than ILOS."""
    mpc, ilos = path_runs
    s = mpc.summary()
    assert s["failures"] == 0
    assert s["convergence_time"] is not None and s["convergence_time"] < 200.0
    assert s["max_cross_track_after_convergence"] < 0.05
    assert ilos["convergence_time"] is None or s["convergence_time"] < ilos["convergence_time"]


@pytest.mark.slow
def test_path_following_uses_no_more_power_than_ilos(path_runs):
    """Issue 16: no more mean plant power over the run than ILOS with the same gait
    (the package's ILOS: 0.3255 W), and no more than its own budget, the gait's
    plant power held over the run from its start (measured 0.3219 W against
    0.3227 W; 0.335 W without the back-off)."""
    mpc, ilos = path_runs
    assert mpc.summary()["mean_power"] <= ilos["mean_power"]
    assert mpc.summary()["mean_power"] <= mpc.settings.power_budget


def _corner_run(offset):
    from dataclasses import replace

    from snakeocp.guidance import Path
    from snakeocp.mpc.compare import mpc_models

    plant, pred = mpc_models("complex", (0.0, 0.05))
    path = Path(((0.0, 0.0), (4.0, 0.0), (4.0, 8.0)), acceptance_radius=0.6)
    s = MpcSettings(nlp_solver="rti", weights=replace(MpcWeights(), offset=offset))
    return run_mpc(plant, pred, s, t_final=70.0, path=path, start_position=(0.0, 0.0),
                   start_heading=0.0, raise_on_failure=False), path


@pytest.mark.slow
def test_a_free_joint_offset_takes_a_90_degree_corner():
    """A 90 deg waypoint corner on the complex plant under the current: with the
    default weights the plan stalls on the new line (the undulation de-phased,
    no thrust: the robot drifts with the current, heading far off the line), a
    local minimum of the 3 s horizon, since turning needs thrust, and thrust in
    the old heading leaves the line; with the mean joint offset weighted lightly
    (``offset = 0.5``) it steers through the corner and follows the new line.
    The default is the negative control."""
    for offset, takes_it in ((0.5, True), (MpcWeights().gait, False)):
        res, path = _corner_run(offset)
        tr = res.trajectory
        last = tr.t >= tr.t[-1] - 10.0
        heading_error = np.degrees(np.abs(np.mean(tr.heading[last]) - math.pi / 2))
        v_along = np.mean(tr.cm_velocity[last, 1]) - 0.05      # through the water
        assert res.summary()["failures"] == 0
        if takes_it:
            assert res.summary()["waypoints_reached"] == 2
            assert heading_error < 10.0 and v_along > 0.1
            assert np.max(np.abs(res.cross_track_error[last])) < 0.1
        else:
            assert heading_error > 20.0 and abs(v_along) < 0.03


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured (compiled): 0.184 m/s over the last 60 s "
                   "at 0.199 W; the plan's departures from the best gait, which the "
                   "control-oriented predictor rates faster, are slower on the plant")
def test_acceleration_mpc_beats_the_best_sinusoidal_gait_under_the_budget():
    """The acceleration-level variant does not meet issue 16's economic line; the
    gait-parameter variant with the plant's modifiers does
    (tests/test_mpc_gait.py::test_economic_mpc_beats_the_best_sinusoidal_gait_under_the_budget)."""
    from snakeocp.mpc import speed_scenario

    s = speed_scenario(t_final=180.0).summary()      # started from the best gait
    # snakeocp optimise-gait --model complex --pattern lateral --objective speed
    # --power-budget 0.195 --max-amplitude-deg 56.4: 0.1966 m/s at 0.195 W
    assert s["mean_power_last_60s"] <= 0.195 * 1.02
    assert s["mean_forward_velocity_last_60s"] >= 0.1966
