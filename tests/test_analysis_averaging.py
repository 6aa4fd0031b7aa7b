"""The averaged forward velocity of the control-oriented model against simulation."""

import math

import numpy as np
import pytest

from snakeocp.analysis import find_periodic_orbit
from snakeocp.analysis.averaging import (averaged_forward_velocity, averaged_terms,
                                         averaging_matrix)
from snakeocp.gaits import Gait
from snakeocp.kinematics import matrix_A, matrix_Dbar
from snakeocp.models import make_model
from snakeocp.params import ControlOrientedParams
from snakeocp.simulate import simulate

OMEGA = math.radians(120)


@pytest.fixture(scope="module")
def model():
    return make_model("control-oriented")


def _orbit_velocity(model, pattern, alpha, beta_deg):
    g = Gait(pattern, alpha, OMEGA, math.radians(beta_deg))
    return find_periodic_orbit(model, g).mean_forward_velocity


@pytest.mark.parametrize("n", [3, 6, 10])
def test_closed_form_matrix_is_A_Dbar(n):
    assert np.allclose(averaging_matrix(n), matrix_A(n) @ matrix_Dbar(n), atol=1e-14)


@pytest.mark.parametrize("pattern,beta_deg", [("lateral", 30), ("lateral", 60), ("eel", 40)])
def test_small_amplitude_within_one_percent_and_error_is_order_alpha_squared(
        model, pattern, beta_deg):
    """At small amplitude the formula is within 1 % of the orbit's mean velocity,
    and the relative error shrinks fourfold when alpha is halved (O(alpha^2))."""
    errs = []
    for alpha in (0.01, 0.005):
        v_sim = _orbit_velocity(model, pattern, alpha, beta_deg)
        v_avg = averaged_forward_velocity(pattern, alpha, OMEGA, math.radians(beta_deg))
        assert v_sim > 0
        errs.append(v_avg / v_sim - 1)
    assert abs(errs[0]) < 0.01
    assert 3.5 < errs[0] / errs[1] < 4.5, errs


def test_exact_when_summed_joint_coordinate_vanishes(model):
    """Lateral undulation with (N-1) beta = 2 pi: ebar^T phi = 0 identically, every
    neglected term vanishes and the formula is exact at any amplitude."""
    for alpha in (0.043, 0.1):
        v_sim = _orbit_velocity(model, "lateral", alpha, 40)
        v_avg = averaged_forward_velocity("lateral", alpha, OMEGA, math.radians(40))
        assert abs(v_avg / v_sim - 1) < 1e-7


def test_departure_grows_with_amplitude_and_formula_underestimates(model):
    rel = [averaged_forward_velocity("eel", a, OMEGA, math.radians(40))
           / _orbit_velocity(model, "eel", a, 40) - 1 for a in (0.02, 0.08)]
    assert rel[0] < 0 and rel[1] < 0 and abs(rel[1]) > 10 * abs(rel[0])


def test_against_plain_simulation_from_rest(model):
    """The paper's Fig. 6 gait (eel-like, 0.043 m) simulated from rest: the mean over
    whole periods once settled agrees with the formula to its O(alpha^2) accuracy."""
    g = Gait("eel", 0.043, OMEGA, math.radians(40))
    T = g.period
    traj = simulate(model, g, timepts=np.linspace(0, 12 * T, 12 * 120 + 1), rtol=1e-9, atol=1e-9)
    v_sim = traj.forward_velocity[-241:-1].mean()         # last two periods
    v_avg = averaged_forward_velocity("eel", 0.043, OMEGA, math.radians(40))
    assert abs(v_avg / v_sim - 1) < 0.01


def test_lateral_has_no_added_mass_thrust_eel_has():
    """Head-tail symmetry of the uniform amplitude cancels the added-mass term."""
    lat = averaged_terms("lateral", 0.04, OMEGA, math.radians(35))
    eel = averaged_terms("eel", 0.04, OMEGA, math.radians(35))
    assert abs(lat["added_mass"]) < 1e-12 * abs(lat["drag"])
    assert eel["added_mass"] > 1e-3 * eel["drag"]


def test_sign_follows_the_drag_anisotropy():
    """Swap c_n and c_t (c_n < c_t): the drag thrust reverses, as Property 2 says."""
    P = ControlOrientedParams.paper()
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Q = P.replace(c_n=P.c_t, c_t=P.c_n)
    v = averaged_terms("lateral", 0.04, OMEGA, math.radians(40), P)["drag"]
    w = averaged_terms("lateral", 0.04, OMEGA, math.radians(40), Q)["drag"]
    assert v > 0 > w
