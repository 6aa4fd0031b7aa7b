"""Periodic steady states: Newton shooting, monodromy, Floquet multipliers."""

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from snakeocp.analysis import (ShootingError, find_periodic_orbit, floquet_multipliers,
                               monodromy_finite_difference, pd_eigenvalues)
from snakeocp.analysis.periodic import lift_state, reduce_state
from snakeocp.gaits import Gait, JointPD
from snakeocp.models import make_model
from snakeocp.params import ComplexParams, ControlOrientedParams
from snakeocp.status import SolveFailure, Status

OMEGA, BETA = math.radians(120), math.radians(40)


def _gait(model, pattern="lateral", amplitude=None, offset=0.0):
    if amplitude is None:
        amplitude = math.radians(20) if model.name == "complex" else 0.043
    return Gait(pattern, amplitude, OMEGA, BETA, offset)


@pytest.fixture(scope="module")
def co_model():
    return make_model("control-oriented")


@pytest.fixture(scope="module")
def small_complex():
    # five links keep the default suite fast; ten links are in the slow tests
    return make_model("complex", ComplexParams.paper(5))


@pytest.fixture(scope="module")
def orbits(co_model, small_complex):
    return {"control-oriented": find_periodic_orbit(co_model, _gait(co_model)),
            "complex": find_periodic_orbit(small_complex, _gait(small_complex))}


def assert_quadratic(history, floor=1e-9):
    """Newton converges quadratically: e_{k+1} <= C e_k^2 with C not growing (checked
    on steps whose result is above the noise floor, 100 x the integrator tolerance
    1e-11), so the per-step
    contraction e_{k+1}/e_k keeps shrinking; linear convergence would keep it fixed."""
    e = np.asarray(history)
    c = [e[k + 1] / e[k] ** 2 for k in range(len(e) - 1) if e[k + 1] > floor]
    assert c, f"no Newton step above the noise floor: {history}"
    assert max(c) <= 10 * c[0], f"not quadratic: {history}"
    contraction = e[1:] / e[:-1]
    assert contraction[-1] < 0.1 * contraction[0] or e[-1] < floor, history


def multiplier_mismatch(model, orbit, J_fd):
    """Largest distance between matched multipliers of the sensitivity and the
    finite-difference monodromy matrices. Both go through floquet_multipliers (the
    reduced block's eigenvalues and the cyclic block's diagonal): the cyclic block
    is a Jordan block at 1 (p' depends on psi), whose eigenvalues from a full
    eig() would be perturbed by sqrt(error) and say nothing about the dynamics."""
    w1 = np.array([complex(f["real"], f["imag"]) for f in orbit.floquet])
    w2 = np.array([complex(f["real"], f["imag"])
                   for f in floquet_multipliers(model, J_fd)])
    cost = np.abs(w1[:, None] - w2[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j].max()


def check_orbit(model, orbit, periods=20):
    hist = orbit.residual_history
    assert hist[-1] < 1e-9
    assert_quadratic(hist)
    drift = np.max(np.abs(orbit.resimulate(periods) - orbit.reduced_state))
    assert drift < 1e-8, drift
    return drift


@pytest.mark.parametrize("name", ["control-oriented", "complex"])
def test_shooting_quadratic_and_orbit_stays_on_itself(orbits, co_model, small_complex, name):
    model = co_model if name == "control-oriented" else small_complex
    check_orbit(model, orbits[name])


def test_reduce_lift_roundtrip(co_model, small_complex):
    rng = np.random.default_rng(1)
    for m in (co_model, small_complex):
        r = rng.normal(size=m.n_x - 3)
        x = np.array(lift_state(m, r, 0.7, (1.0, -2.0))).ravel()
        r2, psi, pos = (np.array(v).ravel() for v in reduce_state(m, x))
        assert np.allclose(r2, r) and np.isclose(psi, 0.7) and np.allclose(pos, [1, -2])


@pytest.mark.parametrize("name", ["control-oriented", "complex"])
def test_floquet_multipliers_match_finite_difference_monodromy(orbits, co_model, small_complex,
                                                               name):
    model = co_model if name == "control-oriented" else small_complex
    o = orbits[name]
    y = np.concatenate([o.reduced_state, [0, 0, 0]])
    assert multiplier_mismatch(model, o, monodromy_finite_difference(
        model, o.gait, o.controller, y, o.params)) < 1e-5


@pytest.mark.parametrize("name", ["control-oriented", "complex"])
def test_floquet_structure(orbits, name):
    """Three trivial multipliers (heading, p_x, p_y: cyclic) equal one; 2(N-1) are
    the joint PD's exp(s T) (N-1 each); the rest (surge, sway, yaw) lie inside the
    unit circle, and nothing depends on the cyclic coordinates."""
    o = orbits[name]
    n = len(o.initial_state) // 2 - 2 if name == "complex" else (len(o.initial_state) - 4) // 2
    n_joints = n - 1
    triv = [f for f in o.floquet if f["trivial"]]
    assert [f["mode"] for f in triv] == ["heading", "p_x", "p_y"]
    assert all(abs(f["real"] - 1) < 1e-8 and f["imag"] == 0 for f in triv)
    assert o.symmetry_residual < 1e-8
    slow = np.exp(pd_eigenvalues(o.controller.kp, o.controller.kd).real.max() * o.period)
    joint = [f for f in o.floquet if f["mode"] == "joint"]
    assert sum(abs(f["modulus"] - slow) < 1e-6 * slow for f in joint) == n_joints
    assert sum(f["modulus"] < 1e-12 for f in joint) == n_joints
    rest = [f for f in o.floquet if not f["trivial"] and f["mode"] != "joint"]
    assert len(rest) == 3 and all(f["modulus"] < 1 for f in rest)
    assert o.stable


def test_control_oriented_rigid_multipliers_are_the_damping_rates(orbits, co_model):
    """For the control-oriented model at small amplitude the rigid-body multipliers
    follow from (40f-h) with phi ~ 0: yaw exp(-lambda_1/(1+lambda_3) T), surge
    exp(-c_t/m T), sway exp(-c_n/(m+mu_n) T), to O(alpha^2)."""
    P = ControlOrientedParams.paper()
    o = orbits["control-oriented"]
    T = o.period
    pred = {"yaw": math.exp(-P.lambda_1 / (1 + P.lambda_3) * T),
            "surge": math.exp(-P.c_t / P.mass * T),
            "sway": math.exp(-P.c_n / (P.mass + P.mu_n) * T)}
    got = {f["mode"]: f["modulus"] for f in o.floquet if f["mode"] in pred}
    assert abs(got["yaw"] / pred["yaw"] - 1) < 1e-6       # (40f) is exactly linear in v_theta
    assert abs(got["surge"] / pred["surge"] - 1) < 0.05
    assert abs(got["sway"] / pred["sway"] - 1) < 0.05


def test_surge_multiplier_predicts_forward_velocity_settling(orbits, co_model):
    """Perturb the forward velocity on the orbit: the per-period error shrinks by
    the surge multiplier."""
    o = orbits["control-oriented"]
    r0 = o.reduced_state.copy()
    k = o.reduced_names.index("v_t")
    from snakeocp.analysis import period_map
    y = np.concatenate([r0, [0, 0, 0]])
    y[k] += 1e-4
    errs = []
    for _ in range(4):
        y = period_map(co_model, o.gait, o.controller, y, o.params)
        y[-3:] = 0
        errs.append(abs(y[k] - r0[k]))
    ratio = errs[-1] / errs[-2]
    assert abs(ratio / o.surge_multiplier()["modulus"] - 1) < 1e-3


def test_zero_amplitude_has_no_steady_state(co_model):
    with pytest.raises(ValueError, match="amplitude"):
        find_periodic_orbit(co_model, _gait(co_model, amplitude=0.0))
    with pytest.raises(ValueError, match="kd"):
        find_periodic_orbit(co_model, _gait(co_model), JointPD(kp=200, kd=0))


def test_non_converging_shooting_reports_last_residual(co_model):
    with pytest.raises(ShootingError, match="last residual") as err:
        find_periodic_orbit(co_model, _gait(co_model), max_iter=1)
    assert len(err.value.history) == 2 and err.value.last_residual > 1e-9
    # the package's failure convention: a SolveFailure carrying the typed result
    orbit = err.value.result
    assert isinstance(err.value, SolveFailure) and orbit.status is Status.MAX_ITERATIONS
    assert not orbit.success and not orbit.stable and orbit.floquet == []
    assert np.array_equal(err.value.last_state, orbit.reduced_state)
    # asked not to raise, the same search returns that result
    same = find_periodic_orbit(co_model, _gait(co_model), max_iter=1, raise_on_failure=False)
    assert same.status is Status.MAX_ITERATIONS and same.message == str(err.value)
    assert same.residual_history == orbit.residual_history
    assert np.array_equal(same.reduced_state, orbit.reduced_state)


def test_turning_orbit_turns_counter_clockwise(co_model):
    """A constant positive offset gives a relative periodic orbit that turns
    counter-clockwise (Proposition 1), with multipliers still trivial in the
    cyclic directions."""
    o = find_periodic_orbit(co_model, _gait(co_model, offset=0.01))
    assert o.turning_rate > 0
    assert o.residual_history[-1] < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["complex", "control-oriented"])
@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_paper_gaits_ten_links(name, pattern):
    model = make_model(name)
    amp = math.radians(13.9) if name == "complex" else 0.043
    o = find_periodic_orbit(model, Gait(pattern, amp, OMEGA, BETA))
    check_orbit(model, o)
    y = np.concatenate([o.reduced_state, [0, 0, 0]])
    assert multiplier_mismatch(model, o, monodromy_finite_difference(
        model, o.gait, o.controller, y, o.params)) < 1e-5


def test_periodic_orbit_repr_is_compact(orbits):
    """One line with what a reader checks first, not the monodromy matrix."""
    orbit = orbits["control-oriented"]
    text = repr(orbit)
    assert len(text) < 300 and "\n" not in text
    assert text.startswith("PeriodicOrbit(model='control-oriented', gait='lateral'")
    assert "status='success'" in text and f"{orbit.mean_forward_velocity:.6g} m/s" in text


_INTERRUPTED_SHOOTING = r"""
import json, math
from snakeocp.analysis import find_periodic_orbit
from snakeocp.gaits import Gait
from snakeocp.models import make_model
from snakeocp.status import SolveInterrupted

model = make_model("control-oriented")
gait = Gait("lateral", 0.043, math.radians(120), math.radians(40))
find_periodic_orbit(model, gait, max_iter=1, raise_on_failure=False)     # builds the map
print("ready", flush=True)
try:   # a tolerance below round-off: Newton keeps iterating until max_iter
    find_periodic_orbit(model, gait, tol=1e-300, max_iter=500, raise_on_failure=False)
    print(json.dumps({"finished": True}), flush=True)
except SolveInterrupted as err:
    orbit = err.result
    print(json.dumps({"status": str(orbit.status), "evaluations": len(orbit.residual_history),
                      "keyboard": isinstance(err, KeyboardInterrupt),
                      "message": str(err)}), flush=True)
"""


def test_ctrl_c_stops_shooting_at_once_and_keeps_the_last_iterate(interrupted_script):
    """SIGINT during Newton shooting ends it within two seconds with
    SolveInterrupted (a KeyboardInterrupt, even with raise_on_failure=False)
    holding the orbit of the last iterate, status INTERRUPTED, not an integrator
    failure."""
    proc, out, stopped = interrupted_script(_INTERRUPTED_SHOOTING, after=1.5)
    proc.wait(timeout=60)
    assert "finished" not in out
    assert stopped < 2.0, f"shooting took {stopped:.1f} s to stop after SIGINT"
    assert out["status"] == "interrupted" and out["keyboard"] and out["evaluations"] >= 1
    assert "interrupted by the user" in out["message"]
