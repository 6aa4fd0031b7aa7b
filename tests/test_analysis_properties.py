"""Section III of the paper on the complex model: Properties 1-4, Propositions 1-2.

Each check is also run on a deliberately wrong variant of the model (a flipped
sign of the drag anisotropy or of the added mass) and must then fail.
"""

import math

import numpy as np
import pytest

from snakeocp.analysis.properties import (check_property_1, check_property_2,
                                          check_property_2_map, check_property_3,
                                          check_property_4, check_proposition_1,
                                          check_proposition_2, force_maps, link_separation,
                                          propulsion_decomposition, turning_study)
from snakeocp.gaits import Gait
from snakeocp.models import make_model
from snakeocp.params import ComplexParams
from snakeocp.simulate import simulate

P = ComplexParams.paper()
ALPHA, OMEGA, BETA = math.radians(30), math.radians(120), math.radians(40)
WINDOW = (18.0, 30.0)                 # four whole periods once settled


@pytest.fixture(scope="module")
def model():
    return make_model("complex")


def _wrong(model, **changes):
    """The paper's coefficient vector with some entries changed (no validation)."""
    p = model.default_params.copy()
    for k, v in changes.items():
        p[model.param_names.index(k)] = v
    return p


SWAPPED = {"c_t": P.c_n, "c_n": P.c_t}             # c_n < c_t
NEGATIVE_ADDED_MASS = {"mu_n": -P.mu_n}


def _run(model, pattern="lateral", params=None, alpha=ALPHA):
    g = Gait(pattern, alpha, OMEGA, BETA)
    return simulate(model, g, timepts=np.linspace(0, 30, 3001), params=params,
                    rtol=1e-9, atol=1e-9)


@pytest.fixture(scope="module")
def runs(model):
    return {pat: _run(model, pat) for pat in ("lateral", "eel")}


# --- Fig. 1, Properties 2 and 3 on the force maps ---------------------------

def test_force_maps_read_from_the_model_are_eq2():
    th = np.linspace(-1.5, 1.5, 31)
    m = force_maps(th, P.c_t, P.c_n, P.mu_n)
    s, c = np.sin(th), np.cos(th)
    assert np.allclose(m["F_a_xy"], -P.mu_n * s * c, atol=1e-14)
    assert np.allclose(m["F_d_xy"], (P.c_t - P.c_n) * s * c, atol=1e-14)
    assert np.allclose(m["F_a_x"], P.mu_n * s**2, atol=1e-14)
    assert np.allclose(m["F_d_x"], P.c_t * c**2 + P.c_n * s**2, atol=1e-14)


def test_property_2_force_map_signs():
    assert check_property_2_map(P.c_t, P.c_n, P.mu_n)
    assert not check_property_2_map(P.c_n, P.c_t, P.mu_n)          # c_n < c_t
    assert not check_property_2_map(P.c_t, P.c_n, -P.mu_n)         # mu_n < 0


def test_property_3_maximum_at_45_degrees():
    res = check_property_3(P.c_t, P.c_n, P.mu_n)
    assert res, res.measured
    assert res.measured["F_d_xy_peak_deg"] == pytest.approx(45.0, abs=0.05)
    # with isotropic drag the drag map is flat zero: no increase, no peak
    assert not check_property_3(1.0, 1.0, P.mu_n)


# --- Properties 1, 2, 4 along swimming trajectories --------------------------

@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_eq4_decomposition_is_complete(model, runs, pattern):
    """The four terms of (4) sum to N m pddot_x of the model at every sample."""
    dec = propulsion_decomposition(model, runs[pattern], WINDOW)
    assert np.abs(dec["total_check"]).max() < 1e-10


@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_properties_1_2_4_on_swimming(model, runs, pattern):
    dec = propulsion_decomposition(model, runs[pattern], WINDOW)
    for check in (check_property_1, check_property_2, check_property_4):
        res = check(dec)
        assert res, (res.name, res.measured)


def test_properties_fail_for_wrong_models(model):
    dec = propulsion_decomposition(model, _run(model, params=_wrong(model, **SWAPPED)), WINDOW)
    assert not check_property_2(dec)
    dec = propulsion_decomposition(model, _run(model, params=_wrong(model, **NEGATIVE_ADDED_MASS)),
                                   WINDOW)
    assert not check_property_1(dec)
    assert not check_property_4(dec)


# --- Proposition 1: turning ----------------------------------------------------

def _turning(model, pattern, params=None):
    kw = dict(pattern=pattern, amplitude=ALPHA, phase_shift=BETA, params=params)
    by_offset = [turning_study(model, frequency=OMEGA, offset=math.radians(o), **kw)
                 for o in (2.5, 5.0, 10.0, -5.0)]
    by_speed = [turning_study(model, frequency=math.radians(w), offset=math.radians(5.0), **kw)
                for w in (60.0, 90.0, 120.0)]
    straight = turning_study(model, frequency=OMEGA, offset=0.0, **kw)
    return check_proposition_1(by_offset, by_speed, straight)


@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_proposition_1_turning(model, pattern):
    res = _turning(model, pattern)
    assert res, res.measured


def test_proposition_1_fails_when_drag_anisotropy_is_reversed(model):
    assert not _turning(model, "lateral", params=_wrong(model, **SWAPPED))


# --- Proposition 2: link separation ----------------------------------------------

@pytest.mark.parametrize("pattern", ["lateral", "eel"])
def test_proposition_2_link_separation(runs, pattern):
    res = check_proposition_2(link_separation(runs[pattern], WINDOW, 3, 4), 2 * P.half_length)
    assert res, res.measured


def test_proposition_2_fails_when_the_robot_swims_tail_first(model):
    """With c_n < c_t the robot swims backwards: along its direction of motion
    link 4 trails link 3 and the check must notice."""
    res = check_proposition_2(link_separation(_run(model, params=_wrong(model, **SWAPPED)),
                                              WINDOW), 2 * P.half_length)
    assert not res
    assert res.measured["tangential_mean"] < 0
