"""follow-path's restart when IDACalcIC's line search fails twice (guidance.follow).

IDACalcIC can fail its line search on a ``z0`` that is already consistent to
rounding (at a waypoint event, at chunk restarts of the complex model with the
heading notch). follow-path then retries a hair away and, if the line search fails
again, integrates that chunk from the consistent ``z0`` without IDACalcIC. These
tests check that such a start is consistent (the run without IDACalcIC is the run
with it) and that the fallback is taken for that failure only: any other failure
still ends the run, in words.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import snakeocp.guidance.follow as follow
from snakeocp.closedloop.outer import outer_integrator_inputs, outer_segment_integrator
from snakeocp.gaits import Gait, JointPD, gait_parameter_vector
from snakeocp.guidance import Path, design_line_of_sight, follow_path
from snakeocp.models import make_model
from snakeocp.models.layout import REVOLUTE

START = dict(start_position=(0.0, 1.97), start_heading=math.radians(-88.3))
LINESEARCH = ('Error in Function::call for \'integrator\' [IdasInterface] at .../'
              'idas_interface.cpp:620:\nIDACalcIC returned "IDA_LINESEARCH_FAIL". '
              'Consult IDAS documentation.')
CONV_FAIL = LINESEARCH.replace("IDA_LINESEARCH_FAIL", "IDA_CONV_FAIL")


@pytest.fixture(scope="module")
def setup():
    co = make_model("control-oriented")
    gait = Gait("eel", REVOLUTE.equivalent_amplitude(math.radians(40.0), co.joint),
                math.radians(120.0), math.radians(40.0))
    law = design_line_of_sight(co, gait, speed=0.387)         # the default design (notch)
    assert law.notch_frequency > 0
    return co, gait, law


def test_a_start_without_idacalcic_is_as_accurate_as_one_with_it(setup):
    """From follow-path's z0 in mid-run (turning, the notch's states non-zero), IDAS
    without IDACalcIC is as close to a tight reference as with it (measured: 2.3e-7
    and 1.9e-7 at rtol = atol = 1e-8): without IDACalcIC, z0 only seeds the first
    step's Newton iteration, which solves the algebraic states with the step."""
    co, gait, law = setup
    res = follow_path(co, gait, law, t_final=6.0, **START)
    y = np.concatenate([res.trajectory.x[-1], res.outer_states[-1]])
    assert np.max(np.abs(res.outer_states[-1])) > 1e-3 and abs(res.joint_offset[-1]) > 1e-3
    g = gait_parameter_vector(gait, JointPD(), co.n_links, 0.0)
    args = outer_integrator_inputs(co, law, "acceleration", y, g,
                                   law.parameter_vector(Path.straight().segment_parameters(0)),
                                   co.params_vector(), 6.0, 2.0)
    grid = tuple(np.linspace(0.0, 1.0, 41)[1:])

    def run(calc_ic, rtol=1e-8, atol=1e-8):
        F = outer_segment_integrator(co, law, "acceleration", grid, rtol, atol, 2000000,
                                     calc_ic=calc_ic)
        return np.array(F(**args)["xf"])

    ref = run(True, 1e-11, 1e-9)
    err_with, err_without = (np.max(np.abs(run(c) - ref)) for c in (True, False))
    assert err_without < 3 * max(err_with, 1e-8), (err_without, err_with)
    assert np.max(np.abs(ref[:, -1] - y)) > 1e-2              # it moved


def _failing(monkeypatch, after: float, second: str):
    """Make IDACalcIC fail with its line search on every chunk starting at ``after``
    s or later, and the perturbed retry fail with ``second``; returns the count of
    the integrators asked without IDACalcIC."""
    calls = {"calc_ic": [], "without": 0, "z0": []}
    real = follow.outer_segment_integrator

    def patched(model, law, kind, grid, *tols, calc_ic=True):
        F = real(model, law, kind, grid, *tols, calc_ic=calc_ic)
        if not calc_ic:
            calls["without"] += 1

            def without(**args):
                calls["z0"].append(args["z0"].copy())
                return F(**args)
            return without

        def call(**args):
            if float(np.asarray(args["p"]).ravel()[-2]) >= after:
                calls["calc_ic"].append(args["z0"].copy())
                raise RuntimeError(LINESEARCH if len(calls["calc_ic"]) % 2 else second)
            return F(**args)
        return call

    monkeypatch.setattr(follow, "outer_segment_integrator", patched)
    return calls


def test_two_line_search_failures_restart_from_the_consistent_z0(setup, monkeypatch):
    co, gait, law = setup
    ref = follow_path(co, gait, law, t_final=4.0, chunk=20, **START)
    calls = _failing(monkeypatch, 2.0, LINESEARCH)
    res = follow_path(co, gait, law, t_final=4.0, chunk=20, **START)
    assert calls["without"] == 2 and len(calls["calc_ic"]) == 4
    first, retry = calls["calc_ic"][:2]
    assert not np.array_equal(first, retry) and np.allclose(first, retry, rtol=1e-6)
    assert np.array_equal(calls["z0"][0], first)        # the consistent z0, not the retry's
    assert res.success and np.array_equal(res.t, ref.t)
    assert np.max(np.abs(res.trajectory.x - ref.trajectory.x)) < 1e-6


def test_another_failure_of_the_retry_still_ends_the_run(setup, monkeypatch):
    co, gait, law = setup
    calls = _failing(monkeypatch, 2.0, CONV_FAIL)
    res = follow_path(co, gait, law, t_final=4.0, chunk=20, raise_on_failure=False, **START)
    assert calls["without"] == 0 and not res.success
    assert res.t[-1] == pytest.approx(2.0) and "after t = 2 s" in res.message
    assert "failed to converge" in res.message
    with pytest.raises(follow.PathFollowingError):
        follow_path(co, gait, law, t_final=4.0, chunk=20, **START)


def test_a_failure_outside_idacalcic_is_not_retried(setup, monkeypatch):
    co, gait, law = setup
    real = follow.outer_segment_integrator
    asked = []

    def patched(model, law, kind, grid, *tols, calc_ic=True):
        asked.append(calc_ic)

        def call(**args):
            raise RuntimeError("IDASolve returned \"IDA_TOO_MUCH_WORK\"")
        return call if len(asked) > 1 else real(model, law, kind, grid, *tols,
                                                calc_ic=calc_ic)

    monkeypatch.setattr(follow, "outer_segment_integrator", patched)
    res = follow_path(co, gait, law, t_final=4.0, chunk=40, raise_on_failure=False, **START)
    assert asked == [True, True] and not res.success
    assert "after t = 2 s" in res.message and "max_steps = 200000" in res.message
