"""The plant's gradients from its measured history (dual modifier adaptation,
``snakeocp.mpc.gait_gradients``): the fit against maps whose gradients are known,
the ridge's reach, the excitation's direction and bounds, and a run of the loop
that simulates nothing but the plant."""

import math

import numpy as np
import pytest

from snakeocp.mpc import GaitMpcSettings
from snakeocp.mpc import GaitHistory
from snakeocp.mpc.gait_gradients import FITTED

SCALE = np.array(GaitMpcSettings().scale)
THETA = np.array([0.548, 2.101, 0.892, 0.0])
# the complex plant's gradients at the best sinusoidal gait (oracle, 180 s run)
G_V, G_P = np.array([0.0887, 0.0933, -0.305, 0.0]), np.array([0.177, 0.187, -0.610, 0.0])


def _affine(g, c):
    return lambda th: c + g @ (th - THETA)


def _history(steps, v=_affine(G_V, 0.197), P=_affine(G_P, 0.1948), size=8):
    h = GaitHistory(size, SCALE)
    for d in steps:
        th = THETA + np.asarray(d, dtype=float) * SCALE
        h.add(th, v(th), P(th))
    return h


E = np.eye(4)
STAR = [np.zeros(4), *(0.2 * E[:FITTED])]           # the start's probes


def test_an_affine_plant_is_fitted_exactly_and_the_prior_has_little_say():
    """The start's probes determine an affine plant: exact without the ridge; the
    default ridge (1e-6) moves it by at most 1e-3 towards a prior ten times the
    truth; a ridge as strong as the data's spread does not (negative control)."""
    h = _history(STAR)
    g_v, g_P = h.fit(THETA, (np.zeros(4),) * 2, 0.0)
    np.testing.assert_allclose(g_v, G_V, atol=1e-12)
    np.testing.assert_allclose(g_P, G_P, atol=1e-12)
    prior = (np.full(4, 1.0), np.full(4, -1.0))
    g_v, g_P = h.fit(THETA, prior, GaitMpcSettings().regularisation)
    np.testing.assert_allclose(g_v, G_V, atol=1e-3)
    np.testing.assert_allclose(g_P, G_P, atol=1e-3)
    g_bad, _ = h.fit(THETA, prior, 1e-2)
    assert np.max(np.abs(g_bad - G_V)) > 0.05


def test_a_quadratic_plant_on_both_sides_gives_the_gradient_at_the_centre():
    """Points placed symmetrically about ``theta_k`` cancel the curvature: the fit is
    the gradient at ``theta_k``; one-sided probes carry half the curvature's step."""
    H = np.diag([-0.4, -0.1, -1.0, -0.5])

    def v(th):
        d = th - THETA
        return 0.197 + G_V @ d + 0.5 * d @ H @ d

    sym = _history([np.zeros(4), *(0.2 * E[:3]), *(-0.2 * E[:3])], v=v)
    np.testing.assert_allclose(sym.fit(THETA, (np.zeros(4),) * 2, 0.0)[0], G_V, atol=1e-12)
    one = _history(STAR, v=v)
    g_one = one.fit(THETA, (np.zeros(4),) * 2, 0.0)[0]
    expected = G_V + 0.5 * np.diag(H) * 0.2 * SCALE
    expected[3] = 0.0
    np.testing.assert_allclose(g_one, expected, atol=1e-12)


def test_the_offset_gradient_is_zero_and_an_unexplored_entry_takes_the_prior():
    """The offset is not fitted (mirror symmetry: zero, whatever the prior says) even
    where the points moved it; beta, never moved here, takes the prior's value,
    alpha and omega the data's."""
    h = _history([np.zeros(4), 0.2 * E[0], 0.2 * E[1], [0.1, -0.1, 0.0, 0.3]])
    prior = (np.array([*G_V[:2], 0.123, 7.0]), np.zeros(4))
    g_v, _ = h.fit(THETA, prior, 1e-6)
    assert g_v[2] == pytest.approx(0.123, rel=1e-9)
    np.testing.assert_allclose(g_v[:2], G_V[:2], atol=1e-12)
    assert g_v[3] == 0.0


def _power_change(move):
    return abs(G_P @ move)


def _tangent_frame():
    """The unit normal of the budget (scaled, fitted entries) and two tangents."""
    n = G_P[:3] * SCALE[:3]
    n /= np.linalg.norm(n)
    t1 = np.cross(n, [1.0, 0, 0])
    t1 /= np.linalg.norm(t1)
    return n, t1, np.cross(n, t1)


def _along(*directions, size=0.2):
    return [np.zeros(4)] + [np.r_[s * size * d, 0.0] for d in directions for s in (1, -1)]


def test_the_excitation_is_bounded_in_step_and_in_power():
    """A history spread along every direction gets no move; one missing a tangent of
    the budget gets ``excitation sigma`` along it (no first-order power change); one
    missing the normal gets a move across the budget whose first-order power change
    is the bound, where without the bound the same history gets five times that."""
    amp, dP = 0.05, 2e-3 * 0.195
    n, t1, t2 = _tangent_frame()
    spread = _history(_along(n, t1, t2))
    np.testing.assert_array_equal(spread.excitation(THETA, amp, G_P, dP), 0.0)
    m = _history(_along(n, t1)).excitation(THETA, amp, G_P, dP)
    np.testing.assert_allclose(np.abs(m[:3] / SCALE[:3]), amp * np.abs(t2), atol=1e-12)
    assert _power_change(m) < 1e-12 and m[3] == 0.0
    plane = _history(_along(t1, t2))
    m = plane.excitation(THETA, amp, G_P, dP)
    assert _power_change(m) == pytest.approx(dP, rel=1e-9)
    assert np.linalg.norm(m / SCALE) < amp
    assert _power_change(plane.excitation(THETA, amp, G_P, math.inf)) > 5 * dP
    # every point on one gait: the move keeps both bounds
    m = _history([np.zeros(4)] * 6).excitation(THETA, amp, G_P, dP)
    assert 0 < np.linalg.norm(m / SCALE) <= amp + 1e-12
    assert _power_change(m) <= dP * (1 + 1e-9)


def test_a_flat_history_without_ridge_still_fits():
    """Every point on one gait and no ridge: the normal matrix is singular; the fit
    is the least-norm one (zero gradients) instead of an error."""
    g_v, g_P = _history([np.zeros(4)] * 5).fit(THETA, (G_V, G_P), 0.0)
    np.testing.assert_array_equal(g_v, 0.0)
    np.testing.assert_array_equal(g_P, 0.0)


def test_history_and_settings_are_checked():
    with pytest.raises(ValueError, match="at least 5"):
        GaitHistory(4, SCALE)
    for kw, word in (({"plant_gradients": "model"}, "plant_gradients"),
                     ({"history": 4}, "history"), ({"excitation": -0.1}, "excitation"),
                     ({"probe": math.nan}, "probe")):
        with pytest.raises(ValueError, match=word):
            GaitMpcSettings(**kw)


def test_the_measured_loop_simulates_only_the_plant(monkeypatch):
    """On the control-oriented plant for 30 s: the controller waits for settled
    measurements (holds), probes the start gait along alpha, omega, beta, then
    solves with the fitted gradients; the plant is integrated once per interval
    and nothing else is (the oracle's plant-model runs and the power map would be
    more calls: the oracle's 6 s make 20, the plant's 2 intervals, 2 steady
    responses of the plant's model and 16 gradient runs)."""
    from snakeocp.models import make_model
    from snakeocp.mpc import BEST_SINUSOIDAL_GAIT, gait_loop, run_gait_mpc

    calls = []
    real = gait_loop._plant_run
    monkeypatch.setattr(gait_loop, "_plant_run",
                        lambda *a, **k: calls.append(a[4]) or real(*a, **k))
    model = make_model("control-oriented", current=True)
    res = run_gait_mpc(model, model, GaitMpcSettings(), t_final=30.0,
                       gait=BEST_SINUSOIDAL_GAIT, raise_on_failure=False)
    assert res.success and res.failures == 0
    assert len(calls) == 10 and all(d == pytest.approx(3.0) for d in calls)
    probes = np.array(res.info["probes"])
    np.testing.assert_allclose(probes[:, 0], [9.0, 15.0, 21.0])
    start = np.array([BEST_SINUSOIDAL_GAIT.amplitude, BEST_SINUSOIDAL_GAIT.frequency,
                      BEST_SINUSOIDAL_GAIT.phase_shift, 0.0])
    np.testing.assert_allclose(probes[:, 1:] - start, 0.2 * np.diag(SCALE)[:3], atol=1e-15)
    np.testing.assert_allclose(res.step_times, [27.0])
    assert res.info["holds"] == 10 - 3 - 1
    g_v = np.array(res.info["plant_velocity_gradient"])
    assert np.all(np.isfinite(g_v)) and np.all(g_v[:, 3] == 0.0)
    # negative control: the oracle simulates the plant's model inside the controller
    calls.clear()
    run_gait_mpc(model, model, GaitMpcSettings(plant_gradients="oracle"), t_final=6.0,
                 gait=BEST_SINUSOIDAL_GAIT, raise_on_failure=False)
    assert len(calls) == 20
