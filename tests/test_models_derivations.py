"""Each model against an independent derivation (tests/reference_models.py)."""

import numpy as np
import pytest

from snakeocp.kinematics import matrix_A, matrix_Dbar
from snakeocp import ComplexParams, ControlOrientedParams, complex_model, control_oriented_model

from reference_models import complex_accelerations, control_oriented_accelerations


def _random_complex_state(rng, n):
    return np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.normal(size=2),
                           rng.normal(scale=2.0, size=n), rng.normal(size=2)])


@pytest.mark.parametrize("added_mass", ["paper", "kirchhoff"])
@pytest.mark.parametrize("quadratic_drag,current", [(False, False), (True, False),
                                                    (False, True), (True, True)])
def test_complex_matches_dalembert_derivation(quadratic_drag, current, added_mass):
    rng = np.random.default_rng(1 + 2 * quadratic_drag + current)
    n = 6
    params = ComplexParams.from_geometry(n_links=n, current=(0.3, -0.2))
    model = complex_model(params, quadratic_drag=quadratic_drag, current=current,
                          added_mass=added_mass)
    ref = complex_accelerations(n, params.vector(), quadratic_drag=quadratic_drag,
                                current=current, added_mass=added_mass)
    worst = 0.0
    for _ in range(100):
        x = _random_complex_state(rng, n)
        u = rng.normal(scale=0.5, size=n - 1)
        a = np.array(model.ode(0.0, x, u, params.vector())).ravel()[n + 2:]
        b = np.array(ref(x, u)).ravel()
        worst = max(worst, np.max(np.abs(a - b)) / np.max(np.abs(b)))
    assert worst < 1e-9


def test_complex_matches_dalembert_derivation_paper_n10():
    rng = np.random.default_rng(7)
    params = ComplexParams.paper()
    model = complex_model(params)
    ref = complex_accelerations(10, params.vector())
    for _ in range(100):
        x = _random_complex_state(rng, 10)
        u = rng.normal(size=9)
        a = np.array(model.ode(0.0, x, u, params.vector())).ravel()[12:]
        b = np.array(ref(x, u)).ravel()
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))


@pytest.mark.parametrize("n", [3, 10])
def test_control_oriented_closed_form_matches_force_balance(n):
    rng = np.random.default_rng(n)
    params = ControlOrientedParams.paper(n)
    model = control_oriented_model(params)
    ref = control_oriented_accelerations(n, params.vector())
    for _ in range(100):
        x = rng.normal(scale=0.05, size=model.n_x)
        x[2 * n + 1:] = rng.normal(size=3)          # v_theta, v_t, v_n of order 1
        u = rng.normal(size=n - 1)
        a = np.array(model.ode(0.0, x, u, params.vector())).ravel()[n + 2:]
        b = np.array(ref(x, u)).ravel()
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))


def test_printed_40h_differs_from_force_balance():
    """The printed (40h), with v_phi and vdot_phi in its last bracket swapped, does
    not satisfy the force balance: the correction in the model is needed."""
    n = 5
    params = ControlOrientedParams.paper(n)
    model = control_oriented_model(params)
    ref = control_oriented_accelerations(n, params.vector())
    m, l, c_t, c_n, mu_n = params.vector()[:5]
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.05, size=model.n_x)
    x[2 * n + 2] = 0.3
    u = rng.normal(size=n - 1)
    a = np.array(ref(x, u)).ravel()
    phi, vphi = x[:n - 1], x[n + 2:2 * n + 1]
    AD = matrix_A(n) @ matrix_Dbar(n)
    k1, k2 = mu_n / l, n * (m + mu_n)
    s = phi.sum()
    k3 = 1 / (n * m * k2 - (k1 * s) ** 2)
    c_p = (c_n - c_t) / (2 * l)
    vt, vn = x[2 * n + 2], x[2 * n + 3]
    dvphi = a[:n - 1]
    printed = (k3 * (n * m * 2 * c_p * s - k1 * c_t * n * s) * vt
               + k3 * (k1 * 2 * c_p * s**2 - n**2 * m * c_n) * vn
               - s * k3 * (k1 * c_p * phi @ AD @ dvphi + k1**2 / 2 * phi @ AD @ vphi))
    corrected = (k3 * (n * m * 2 * c_p * s - k1 * c_t * n * s) * vt
                 + k3 * (k1 * 2 * c_p * s**2 - n**2 * m * c_n) * vn
                 - s * k3 * (k1 * c_p * phi @ AD @ vphi + k1**2 / 2 * phi @ AD @ dvphi))
    assert abs(corrected - a[n + 1]) < 1e-12 * max(1.0, abs(a[n + 1]))
    assert abs(printed - a[n + 1]) > 1e-6 * abs(a[n + 1])
