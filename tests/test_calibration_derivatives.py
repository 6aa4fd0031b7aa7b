"""The calibration NLP's constraint Jacobian and Lagrangian Hessian assembled from
one interval's and one sample's derivatives (snakeocp.calibration.derivatives)
against CasADi's AD on the whole NLP graph, on the VM and compiled."""

import math

import casadi as ca
import numpy as np
import pytest

from snakeocp import compiled
from snakeocp.calibration import GaitSpec, fit, generate_data
from snakeocp.calibration.derivatives import ShootingDerivatives
from snakeocp.params import ControlOrientedParams

N = 3
KW = dict(periods=4, turns=((2, 3, 1 / 6),), velocity_window=(1.0, 2.0))
SPECS = [GaitSpec("lat", "lateral", math.radians(20), **KW),
         GaitSpec("eel", "eel", math.radians(25), math.radians(150), math.radians(50), **KW)]
TRUE = ControlOrientedParams.paper(N).replace(c_t=0.5, c_n=4.0, lambda_2=25.0)


@pytest.fixture(scope="module")
def data():
    return generate_data(SPECS, n_links=N, samples_per_period=8, source="control-oriented",
                         params=TRUE, amplitude_map=0.12, rtol=1e-10, atol=1e-10)


def _problem(data, **kw):
    """The shooting problem of a fit (IPOPT stopped before its first step)."""
    return fit(data, max_iter=0, raise_on_failure=False, **kw).problem


def _point(problem, seed=1):
    """A point off the feasible set, and random multipliers."""
    rng = np.random.default_rng(seed)
    lay = problem.layout
    z = lay.pack(lay.values, lay.amplitude_start) + 0.2 * rng.standard_normal(lay.size)
    x = np.concatenate([z, problem.simulate_nodes(z)])
    x = x + 1e-2 * rng.standard_normal(x.size)
    return x, 0.7, rng.standard_normal(problem.build()["g"].shape[0])


def _by_ad(problem, x, lam_f, lam_g):
    """g, dg/dx and triu(d2 (lam_f cost/2 + lam_g' g)/dx2) by CasADi's AD (MX)."""
    b = problem.build()
    xv = ca.vertcat(b["z"], b["w"])
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", b["g"].shape[0])
    lag = lf * 0.5 * b["cost"] + ca.dot(lg, b["g"])
    f = ca.Function("ad", [xv, lf, lg], [b["g"], ca.jacobian(b["g"], xv),
                                         ca.triu(ca.hessian(lag, xv)[0])])
    return [ca.DM(m) for m in f(x, lam_f, lam_g)]


def _structured(d, x, lam_f, lam_g):
    g, J = d.jac_g(x, np.zeros(0))
    return [ca.DM(g), ca.DM(J), ca.DM(d.hess_lag(x, np.zeros(0), lam_f, lam_g))]


def _rel(a, b) -> float:
    a, b = a.full(), b.full()
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


@pytest.mark.parametrize("kw", [dict(), dict(filter="all"), dict(filter="none"),
                                dict(amplitude_map="per-pattern", amplitude_power=True),
                                dict(free=("c_t", "lambda_1"), amplitude_map="fixed",
                                     substeps=1)],
                         ids=["heading", "all", "none", "per-pattern-power", "two-fixed-map"])
def test_assembled_derivatives_equal_casadi_ad(data, kw):
    prob = _problem(data, **kw)
    x, lam_f, lam_g = _point(prob)
    ref = _by_ad(prob, x, lam_f, lam_g)
    got = _structured(ShootingDerivatives(prob), x, lam_f, lam_g)
    for name, a, b in zip(("g", "jac_g", "hess_lag"), ref, got):
        assert a.shape == b.shape, name
        assert _rel(a, b) < 1e-12, (name, _rel(a, b))
        # the same structure: no entry dropped, none added
        assert a.sparsity().nnz() <= b.sparsity().nnz() <= a.sparsity().nnz() * 1.05, name
        assert b.sparsity().is_subset(a.sparsity()) or a.sparsity().is_subset(b.sparsity())


def test_each_part_of_the_hessian_is_checked(data):
    """Negative controls: the objective's part and the constraints' part each move
    the Hessian far beyond the test's tolerance, so neither can be wrong unseen."""
    prob = _problem(data)
    x, lam_f, lam_g = _point(prob)
    d = ShootingDerivatives(prob)
    full = _structured(d, x, lam_f, lam_g)[2]
    assert _rel(full, _structured(d, x, 0.0, lam_g)[2]) > 1e-3       # objective part
    assert _rel(full, _structured(d, x, lam_f, 0 * lam_g)[2]) > 1e-3   # constraints part
    wrong = _structured(ShootingDerivatives(prob, scale=1.0), x, lam_f, lam_g)[2]
    assert _rel(_by_ad(prob, x, lam_f, lam_g)[2], wrong) > 1e-3


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")
def test_compiled_blocks_agree_with_the_vm(data, tmp_path, monkeypatch):
    prob = _problem(data, substeps=1)
    x, lam_f, lam_g = _point(prob)
    vm = _structured(ShootingDerivatives(prob), x, lam_f, lam_g)
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    compiled.set_enabled(True)
    try:
        d = ShootingDerivatives(prob)
        got = _structured(d, x, lam_f, lam_g)
    finally:
        compiled.set_enabled(None)
    blk = next(iter(d.blocks.values()))
    assert {f.class_name() for f in (blk.step, blk.step_hess, blk.out, blk.out_hess)} \
        == {"External"}
    for a, b in zip(vm, got):
        assert _rel(a, b) < 1e-12


def test_fit_is_unchanged_by_the_assembled_derivatives(data):
    """The fit with the assembled Jacobian and Hessian reaches the optimum that
    IPOPT finds with CasADi's own derivatives (its tolerance 1e-10)."""
    res = fit(data, substeps=1)
    assert res.success
    prob = res.problem
    b = prob.build()
    xv = ca.vertcat(b["z"], b["w"])
    solver = ca.nlpsol("ref", "ipopt", {"x": xv, "f": 0.5 * b["cost"], "g": b["g"]},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10,
                        "ipopt.mu_strategy": "adaptive"})
    lim = math.log(30.0)
    nz, nw = res.z.size, res.nodes.size
    lay = prob.layout
    z0 = lay.pack(lay.values, lay.amplitude_start)
    sol = solver(x0=np.concatenate([z0, prob.simulate_nodes(z0)]), lbg=0, ubg=0,
                 lbx=np.r_[np.full(nz, -lim), np.full(nw, -np.inf)],
                 ubx=np.r_[np.full(nz, lim), np.full(nw, np.inf)])
    assert solver.stats()["success"]
    z_ref = np.array(sol["x"]).ravel()[:nz]
    assert np.max(np.abs(res.z - z_ref)) < 1e-9, res.z - z_ref


def test_assembled_residual_jacobian_equals_casadi_ad(data):
    """``residual(x) -> (r, dr/dx)``, the report's sensitivities, against AD."""
    prob = _problem(data, filter="all")
    x, _, _ = _point(prob)
    b = prob.build()
    xv = ca.vertcat(b["z"], b["w"])
    ref = ca.Function("r", [xv], [b["r"], ca.jacobian(b["r"], xv)])(x)
    got = ShootingDerivatives(prob).residual(x)
    for a, g in zip(ref, got):
        assert _rel(ca.DM(a), ca.DM(g)) < 1e-12


def test_assembled_objective_and_gradient_equal_the_graph(data):
    """The NLP handed to IPOPT (f, g through the compiled blocks) and grad_f against
    the problem's own graph and CasADi's AD."""
    prob = _problem(data)
    x, _, _ = _point(prob)
    b = prob.build()
    xv = ca.vertcat(b["z"], b["w"])
    ref = ca.Function("r", [xv], [0.5 * b["cost"], b["g"], ca.gradient(0.5 * b["cost"], xv)])(x)
    d = ShootingDerivatives(prob)
    nlp = d.nlp()
    f, g = ca.Function("n", [nlp["x"]], [nlp["f"], nlp["g"]])(x)
    f2, grad = d.grad_f(x, np.zeros(0))
    for a, got in zip(ref, (f, g, grad)):
        assert _rel(ca.DM(a), ca.DM(got)) < 1e-12
    assert float(f2) == float(f)
    # IPOPT copies grad_f as a dense column: a structurally sparse one (f does not
    # depend on z) made the fit run off to 3000 iterations
    assert d.grad_f.sparsity_out("grad_f_x").is_dense()
