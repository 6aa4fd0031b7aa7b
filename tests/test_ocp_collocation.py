"""The collocation tables: exactness of the derivative, end-value and quadrature."""

import numpy as np
import pytest

from snakeocp.ocp import DirectCollocation, SolverOptions


@pytest.mark.parametrize("scheme", ["radau", "legendre"])
@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_tables_exact_on_polynomials(scheme, degree):
    tr = DirectCollocation(4, degree, scheme)
    C, D, B = tr.tables()
    nodes, pts = tr.nodes, tr.points
    # the state basis reproduces any polynomial of degree d: derivative and end value
    for k in range(degree + 1):
        vals = nodes**k
        deriv = k * pts ** (k - 1) if k > 0 else np.zeros_like(pts)
        np.testing.assert_allclose(vals @ C, deriv, atol=1e-11)
        np.testing.assert_allclose(vals @ D, 1.0, atol=1e-12)
    # quadrature order: Radau exact to degree 2d-2, Legendre to 2d-1 ...
    exact_to = 2 * degree - 2 if scheme == "radau" else 2 * degree - 1
    for k in range(exact_to + 1):
        assert B @ pts**k == pytest.approx(1.0 / (k + 1), abs=1e-12)
    # ... and not one degree beyond (so the test would see a wrong table)
    k = exact_to + 1
    assert abs(B @ pts**k - 1.0 / (k + 1)) > 1e-6


def test_radau_ends_at_the_interval_end():
    tr = DirectCollocation(3, 3, "radau")
    assert tr.points[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(tr.tables()[1], [0, 0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    (dict(intervals=1), r"intervals must be an integer in \[2, 2000\]"),
    (dict(degree=0), r"degree must be an integer in \[1, 9\]"),
    (dict(degree=2.5), "degree must be an integer"),
    (dict(scheme="euler"), "scheme must be one of"),
])
def test_transcription_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DirectCollocation(**kwargs)


def test_solver_options_rejected_and_passed():
    with pytest.raises(ValueError, match=r"tol must be in \(0, 1\)"):
        SolverOptions(tol=0.0)
    with pytest.raises(ValueError, match=r"max_iter must be an integer in \[0, 2\*\*31 - 1\]"):
        SolverOptions(max_iter=-1)
    with pytest.raises(ValueError, match="max_iter must be an integer in"):
        SolverOptions(max_iter=10**12)          # IPOPT's counter is a C int
    opts = SolverOptions(max_iter=7, extra={"acceptable_iter": 3}).to_casadi()
    assert opts["ipopt"]["max_iter"] == 7 and opts["ipopt"]["acceptable_iter"] == 3


@pytest.mark.parametrize("scheme", ["radau", "legendre"])
@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_interpolation_exact_on_polynomials(scheme, degree):
    """The state polynomial reproduces degree d, the point polynomial degree d - 1,
    anywhere in the interval; the symbolic point basis is the same polynomial."""
    import casadi as ca

    tr = DirectCollocation(4, degree, scheme)
    s = np.linspace(0.0, 1.0, 7)
    Ls, La = tr.interpolation_matrices(s)
    for k in range(degree + 1):
        np.testing.assert_allclose(Ls @ tr.nodes**k, s**k, atol=1e-12)
    for k in range(degree):
        np.testing.assert_allclose(La @ tr.points**k, s**k, atol=1e-12)
    # one degree more is not reproduced (the check would see a wrong basis)
    assert np.max(np.abs(La @ tr.points**degree - s**degree)) > 1e-6
    tau = ca.SX.sym("tau")
    basis = ca.Function("basis", [tau], [tr.point_basis(tau)])
    sym = np.array([np.array(basis(v)).ravel() for v in s])
    np.testing.assert_allclose(sym, La, atol=1e-12)


def test_solver_options_are_the_gait_ocps_tuned_ipopt_settings():
    """What reaches the shared NLP driver: the monotone barrier from a small mu_init,
    MUMPS with METIS ordering, and the tolerances, not the driver's IPOPT defaults."""
    nlp = SolverOptions().nlp_options()
    assert (nlp.mu_strategy, nlp.mu_init) == ("monotone", 1e-3)
    assert (nlp.linear_solver, nlp.mumps_pivot_order) == ("mumps", 5)
    assert (nlp.max_iter, nlp.tol, nlp.constr_viol_tol, nlp.acceptable_tol) == \
        (500, 1e-8, 1e-8, 1e-6)
    assert nlp.feasible_tol == 1e-6
    assert SolverOptions(linear_solver="ma27").nlp_options().mumps_pivot_order is None
    assert SolverOptions(expand=True).to_casadi()["expand"] is True
    with pytest.raises(ValueError, match="feasible_tol"):
        SolverOptions(feasible_tol=0.0)
