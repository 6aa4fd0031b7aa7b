"""The calibration fit: its closed loop, recovery of known coefficients, bad input."""

import math

import numpy as np
import pytest

from snakeocp.calibration import COEFFICIENTS, PAPER_AMPLITUDE_MAP, GaitSpec, fit, generate_data
from snakeocp.calibration.report import evaluate, identifiability
from snakeocp.gaits import gait_parameter_vector
from snakeocp.closedloop import body_vector_field, closed_loop_functions, joint_motion
from snakeocp.models import control_oriented_model
from snakeocp.nlp import Kept
from snakeocp.params import ControlOrientedParams
from snakeocp.simulate import simulate
from snakeocp.status import SolveFailure, Status

N = 5
PAPER = ControlOrientedParams.paper(N)
TRUE = PAPER.replace(c_t=0.45 * 1.3, c_n=5.0 * 0.8, mu_n=0.4 * 1.2, lambda_1=0.5 * 0.7,
                     lambda_2=20 * 1.25, lambda_3=0.015)
K_TRUE = 0.15
KW = dict(periods=6, turns=((2, 4, 1 / 6),), velocity_window=(1.0, 2.0))
SPECS = [GaitSpec("lat", "lateral", math.radians(20), **KW),
         GaitSpec("eel", "eel", math.radians(25), math.radians(150), math.radians(50), **KW)]


@pytest.fixture(scope="module")
def synthetic():
    """Data made by the control-oriented model itself with perturbed coefficients."""
    return generate_data(SPECS, n_links=N, source="control-oriented", params=TRUE,
                         amplitude_map=K_TRUE, rtol=1e-11, atol=1e-11)


def test_body_vector_field_is_the_closed_loop_of_the_model():
    """Two derivations of the closed loop under eq. (41) agree: the full KKT solve of
    simulate.closed_loop_functions and the reduced one used by the fit."""
    model = control_oriented_model(PAPER)
    xdot = closed_loop_functions(model, "acceleration")["xdot"]
    ubar = closed_loop_functions(model, "acceleration")["ubar"]
    f = body_vector_field(model)
    rng = np.random.default_rng(1)
    J = list(range(N - 1))
    R = [N - 1, N, N + 1]
    nq = model.n_q
    for _ in range(5):
        x = rng.normal(scale=0.05, size=model.n_x)
        g = gait_parameter_vector(SPECS[1].gait(0.04), SPECS[1].controller, N, 0.003)
        p = PAPER.vector() * (1 + 0.5 * rng.random(PAPER.vector().size))
        t = rng.random() * 5
        full = np.array(xdot(t, x, g, p)).ravel()
        ub = np.array(ubar(t, x, g, p)).ravel()
        s = np.concatenate([x[R], x[[nq + i for i in R]]])
        j = np.concatenate([x[J], x[[nq + i for i in J]], ub])
        red = np.array(f(s, j, p)).ravel()
        want = np.concatenate([full[R], full[[nq + i for i in R]]])
        np.testing.assert_allclose(red, want, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(full[[nq + i for i in J]], ub, rtol=1e-10, atol=1e-12)


def test_joint_motion_matches_the_simulated_joints():
    """The closed-form joint motion of the PD law (41), across an offset switch."""
    model = control_oriented_model(PAPER)
    spec = SPECS[0]
    gait = spec.gait(0.05)
    t = spec.timepts(16)
    tr = simulate(model, gait, spec.controller, timepts=t, rtol=1e-11, atol=1e-11)
    phi, phid, _ = joint_motion(gait, spec.controller, t, N)
    np.testing.assert_allclose(phi, tr.joint_coordinates, atol=1e-8)
    np.testing.assert_allclose(phid, tr.joint_velocities, atol=1e-7)


def _rel(result, names):
    return {k: abs(result.coefficients[k] / getattr(TRUE, k) - 1) for k in names}


FIVE = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2")


@pytest.fixture(scope="module")
def recovered(synthetic):
    return fit(synthetic, free=FIVE, fixed={"lambda_3": TRUE.lambda_3}, filter="none",
               substeps=8)


def test_recovers_known_coefficients(recovered):
    res = recovered
    assert res.success, res.status
    rel = _rel(res, FIVE)
    assert max(rel.values()) < 1e-4, rel
    assert abs(res.amplitude_map["lateral"] / K_TRUE - 1) < 1e-4
    assert res.cost < 1e-6 * res.start_cost


@pytest.mark.slow          # 39 s loaded; test_recovers_known_coefficients is the fast fit
def test_poor_start_reaches_the_same_optimum(synthetic, recovered):
    ref = recovered
    start = {k: 3 * getattr(PAPER, k) for k in FIVE}
    res = fit(synthetic, free=FIVE, start=start, fixed={"lambda_3": TRUE.lambda_3},
              filter="none", substeps=8)
    assert res.success, res.status
    for k in FIVE:
        assert res.coefficients[k] == pytest.approx(ref.coefficients[k], rel=1e-6)
    assert res.amplitude_map["eel"] == pytest.approx(ref.amplitude_map["eel"], rel=1e-6)


@pytest.fixture(scope="module")
def all_six(synthetic):
    return fit(synthetic, free=FIVE + ("lambda_3",), filter="none", substeps=8)


def test_lambda_3_only_enters_through_two_ratios(all_six):
    """With lambda_3 free the fit still matches the data, and what it recovers are
    lambda_1/(1+lambda_3) and lambda_2/(1+lambda_3) (eq. 40f divided by 1+lambda_3)."""
    res = all_six
    c = res.coefficients
    assert res.success, res.status
    for name in ("lambda_1", "lambda_2"):
        got = c[name] / (1 + c["lambda_3"])
        want = getattr(TRUE, name) / (1 + TRUE.lambda_3)
        assert got == pytest.approx(want, rel=1e-4)


def test_bad_coefficients(synthetic):
    with pytest.raises(ValueError, match="lambda_3.*> 0"):
        fit(synthetic, fixed={"lambda_3": 0.0})
    with pytest.raises(ValueError, match="c_n.*> 0"):
        fit(synthetic, fixed={"c_n": -1.0})
    with pytest.raises(ValueError, match="unknown"):
        fit(synthetic, free=("c_x",))
    with pytest.raises(ValueError, match="amplitude_map"):
        fit(synthetic, amplitude_map="both")
    with pytest.raises(ValueError, match="nothing to fit"):
        fit(synthetic, free=(), amplitude_map="fixed")


def test_unconverged_fit_reports_status_and_keeps_best_iterate(synthetic):
    res = fit(synthetic, free=FIVE, filter="none", max_iter=2, raise_on_failure=False)
    assert not res.success
    assert res.status is Status.MAX_ITERATIONS
    assert res.ipopt_status == "Maximum_Iterations_Exceeded"
    assert res.iterations == 2
    assert res.kept is Kept.BEST_FEASIBLE
    assert "did not converge" in res.message and "iteration limit" in res.message
    assert all(math.isfinite(v) and v > 0 for v in res.coefficients.values())
    # the kept iterate satisfies the model: its node states are those of a forward
    # run at its own coefficients, and it is no worse than the start
    np.testing.assert_allclose(res.nodes, res.problem.simulate_nodes(res.z), atol=1e-6)
    assert res.cost <= res.start_cost
    start_paper = fit(synthetic, free=FIVE, filter="none", max_iter=0, raise_on_failure=False)
    assert start_paper.cost == pytest.approx(start_paper.start_cost)


def test_unconverged_fit_raises_with_the_result_by_default(synthetic):
    with pytest.raises(SolveFailure) as err:
        fit(synthetic, free=FIVE, filter="none", max_iter=2)
    res = err.value.result
    assert err.value.status is Status.MAX_ITERATIONS
    assert str(err.value) == res.message
    assert res.cost <= res.start_cost


def test_identifiability_finds_the_lambda_null_direction(all_six):
    rep = identifiability(all_six)
    sv = np.array(rep["singular_values"])
    assert rep["rank"] == len(sv) - 1
    assert sv[-1] < 1e-8 * sv[0]
    (null,) = rep["unidentifiable_directions"]
    # the null direction moves lambda_1, lambda_2, lambda_3 only, keeping
    # lambda_1/(1+lambda_3) and lambda_2/(1+lambda_3): in z = log(value) it is
    # (1, 1, (1+lambda_3)/lambda_3)
    for name in ("c_t", "c_n", "mu_n", "amplitude_map"):
        assert abs(null[name]) < 1e-6
    lam3 = all_six.coefficients["lambda_3"]
    assert null["lambda_2"] == pytest.approx(null["lambda_1"], rel=1e-5)
    assert null["lambda_1"] / null["lambda_3"] == pytest.approx(lam3 / (1 + lam3), rel=1e-5)
    assert "not identifiable" in rep["confidence_intervals"]["lambda_3"]["note"]


def test_identifiability_with_lambda_3_fixed(recovered):
    rep = identifiability(recovered)
    assert rep["rank"] == len(rep["names"])
    for name in FIVE:
        lo, hi = rep["confidence_intervals"][name]["ci95"]
        assert lo <= getattr(TRUE, name) * (1 + 1e-4) and hi >= getattr(TRUE, name) * (1 - 1e-4)


def test_true_coefficients_have_no_error(synthetic):
    """The report's errors vanish for the coefficients that made the data, and the
    paper's coefficients do not."""
    true = {k: getattr(TRUE, k) for k in COEFFICIENTS}
    ok = evaluate(synthetic, synthetic.runs, true, K_TRUE)["summary"]
    assert ok["max_abs_velocity_error_percent"] < 1e-4
    assert ok["max_orientation_rms_deg"] < 1e-4
    paper = evaluate(synthetic, synthetic.runs, PAPER.coefficients(), PAPER_AMPLITUDE_MAP)
    assert paper["summary"]["max_abs_velocity_error_percent"] > 1.0


def test_control_oriented_velocity_is_quadratic_in_the_amplitude():
    """Eq. (40g): the propulsion term is quadratic in the joint motion, so with a
    linear amplitude map the mean forward velocity grows as alpha^2."""
    from snakeocp.calibration.report import amplitude_scaling

    kw = dict(periods=4, turns=(), velocity_window=(2.0, 4.0))
    specs = [GaitSpec(f"lat{a}", "lateral", math.radians(a), **kw) for a in (4, 8)]
    data = generate_data(specs, n_links=4, source="control-oriented", amplitude_map=0.15)
    errs = evaluate(data, data.runs, ControlOrientedParams.paper(4).coefficients(), 0.15)
    (row,) = amplitude_scaling(errs["gaits"], data)
    assert row["slope_model"] == pytest.approx(2.0, abs=0.05)
    assert row["slope_reference"] == pytest.approx(row["slope_model"], abs=1e-6)


def test_bound_is_reported(synthetic):
    """A bound closer than the truth stops the fit there, and the result says so."""
    res = fit(synthetic, free=("c_t",), amplitude_map="fixed", amplitude_map_start=K_TRUE,
              start=TRUE.coefficients() | {"c_t": PAPER.c_t}, bound_factor=1.1,
              filter="none")
    # the true c_t is 1.3 x the paper's; the bound allows 1.1 x
    assert res.coefficients["c_t"] == pytest.approx(1.1 * PAPER.c_t, rel=1e-6)
    assert res.at_bound == ["c_t"]
