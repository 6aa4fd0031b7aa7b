"""The compiled sweep evaluator (body states of the reduced closed loop, DOP853)
against IDAS: its records may differ from today's IDAS records (the virtual
machine, the sweep's tolerance 1e-6) by no more than IDAS's own error, measured
against IDAS at 1e-11, per record quantity, over the benchmark sweep's range
(alpha 5-40 deg, omega 60-180 deg/s, beta 10-80 deg: its eight corners and the
centre); with a current, and with a gait schedule whose turn drag acts at a
constant offset.

    python tests/test_sweep_reduced.py      # the table of benchmarks/README.md
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from snakeocp import compiled
from snakeocp.sweeps import SweepSpec, evaluate_point
from snakeocp.sweeps import reduced as reduced_evaluator

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

#: the record's numeric quantities compared
QUANTITIES = ("mean_forward_velocity", "mean_power", "mean_absolute_power",
              "cost_of_transport", "specific_cost_of_transport", "turning_rate",
              "steady_change", "max_abs_actuator")
#: the benchmark sweep's corners (alpha, omega, beta) [deg, deg/s, deg] and centre
CORNERS = [(a, w, b) for a in (5, 40) for w in (60, 180) for b in (10, 80)]
CENTRE = (20, 120, 40)
#: the reference's own error: IDAS at 1e-11 is not exact (relative to the value,
#: and in absolute terms for quantities at rounding level, such as the turning
#: rate of a symmetric gait, 1e-16 rad/s); differences below it are not measured
REFERENCE_ERROR, ABSOLUTE_FLOOR = 1e-9, 1e-12


def _spec(point, rtol: float, model: str = "complex", options=None, base=None,
          schedule=None) -> SweepSpec:
    """One gait ``(alpha, omega, beta)``: alpha in deg for revolute joints (and under
    a gait schedule, whose alpha is the complex model's joint angle), in m for
    prismatic ones (the control-oriented model), omega in deg/s, beta in deg;
    ``base``: further fixed values (SI)."""
    a, w, b = np.radians(point)
    a = a if model == "complex" or schedule is not None else point[0]
    return SweepSpec(model=model, grid={"alpha": [a], "omega": [w], "beta": [b]},
                     base={"n_links": 10, **(base or {})}, periods=5, average_periods=2,
                     samples_per_period=20, rtol=rtol, atol=rtol, options=options or {},
                     schedule=schedule)


def _records(points, rtol: float, compiled_on: bool, model: str = "complex",
             options=None, **spec) -> list[dict]:
    compiled.set_enabled(compiled_on)
    try:
        return [evaluate_point(_spec(p, rtol, model, options, **spec).settings(0))
                for p in points]
    finally:
        compiled.set_enabled(None)


def record_errors(points, model: str = "complex", options=None, **spec) -> list[dict]:
    """Per point and quantity: ``(reduced error, IDAS error, reference)`` against
    IDAS at 1e-11.

    Args:
        points: (alpha, omega, beta) in deg, deg/s, deg.
        model: the model.
        options: the model's structural options.
        **spec: ``base`` (further fixed values) and ``schedule`` of :func:`_spec`.
    """
    ref = _records(points, 1e-11, False, model, options, **spec)
    idas = _records(points, 1e-6, False, model, options, **spec)
    new = _records(points, 1e-6, True, model, options, **spec)
    rows = []
    for p, r, i, n in zip(points, ref, idas, new):
        assert r["status"] == i["status"] == n["status"] == "ok", (p, n["reason"])
        assert r["steady_state"] == n["steady_state"]
        rows.append({"point": p, **{k: (abs(n[k] - r[k]), abs(i[k] - r[k]), r[k])
                                    for k in QUANTITIES}})
    return rows


def _allowed(idas_error: float, ref: float) -> float:
    return max(idas_error, REFERENCE_ERROR * abs(ref), ABSOLUTE_FLOOR)


def _check(rows):
    bad = [(row["point"], k, new, idas) for row in rows for k, (new, idas, ref) in row.items()
           if k != "point" and not new <= _allowed(idas, ref)]
    assert not bad, f"reduced error above IDAS's (point, quantity, reduced, IDAS): {bad}"


def test_the_centre_is_within_idas_error(shared_cache):
    """The benchmark's centre gait, complex model: every quantity within IDAS's error."""
    _check(record_errors([CENTRE]))


def test_the_corners_are_within_idas_error(shared_cache):
    """The eight corners of the benchmark sweep's range, complex model."""
    _check(record_errors(CORNERS))


def test_two_formulations_agree(shared_cache):
    """The body states with the joints in closed form (DOP853 at 1e-11) against
    the full DAE (IDAS at 1e-11): the same records to 1e-8 (1 + |value|) (measured
    on 64 gaits: mean speed within 3.7e-11 m/s, powers within 5.4e-10 W)."""
    points = [CENTRE, CORNERS[0], CORNERS[-1]]
    ref = _records(points, 1e-11, False)
    tight = _records(points, 1e-10, True)          # DOP853 at TOLERANCE_FACTOR * 1e-10
    for p, r, t in zip(points, ref, tight):
        for k in ("mean_forward_velocity", "mean_power", "mean_absolute_power",
                  "turning_rate", "max_abs_actuator"):
            assert abs(t[k] - r[k]) <= 1e-8 * (1 + abs(r[k])), (p, k, t[k], r[k])


@pytest.mark.slow
def test_quadratic_drag_is_within_idas_error(shared_cache):
    """The complex model with [1]'s quadratic drag (|v| v is not smooth): the
    centre gait, where DOP853 at the sweep's own tolerance was not."""
    _check(record_errors([CENTRE, CORNERS[0], CORNERS[-1]], options={"quadratic_drag": True}))


@pytest.mark.slow
def test_the_control_oriented_model_is_within_idas_error(shared_cache):
    """Two corners and the centre on the control-oriented model (the joints are
    state entries there: the same body coordinates up to a permutation)."""
    _check(record_errors([(0.01, 60, 10), (0.1, 180, 80), (0.05, 120, 40)],
                         "control-oriented"))


#: a current across the centre gait's path and along it [m/s]
CURRENT = {"current_x": 0.02, "current_y": 0.05}


def test_a_current_is_within_idas_error(shared_cache):
    """The complex model under a current ([1]'s form, the sweep's): the centre and
    two corners, every quantity within IDAS's error. The current enters the reduced
    loop only through the coefficients, so a dropped current would show (negative
    control: the same gait in still water is over 1e-2 m/s away in mean speed)."""
    options = {"current": True}
    points = [CENTRE, CORNERS[0], CORNERS[-1]]
    rows = record_errors(points, options=options, base=CURRENT)
    _check(rows)
    still = _records([CENTRE], 1e-6, True, options=options)[0]
    assert abs(still["mean_forward_velocity"] - rows[0]["mean_forward_velocity"][2]) > 1e-2


def _turn_drag_schedule() -> dict:
    """The paper's constant schedule with a turn drag (kappa = 2.5: c_t +4 % at
    phi_0 = alpha/8)."""
    from snakeocp.calibration.schedule import PATTERNS, LogPolynomial, Schedule

    s = Schedule.constant()
    q = {pat: {**s.quantities[pat], "turn_drag": LogPolynomial.constant(2.5)}
         for pat in PATTERNS}
    return Schedule(q, s.lambda_3, s.n_links).to_dict()


def test_a_schedule_with_a_turn_is_within_idas_error(shared_cache):
    """A gait schedule (its map and coefficients, its turn drag at a constant offset
    of alpha/8, the turning rate nonzero) on the control-oriented model, with a
    current: every quantity within IDAS's error at two gaits; the two formulations
    at tight tolerances to 1e-8 (1 + |value|), as without a schedule."""
    points = [CENTRE, (30, 60, 20)]
    spec = {"schedule": _turn_drag_schedule(), "base": {**CURRENT}}
    rows = []
    for p in points:
        spec["base"]["offset"] = math.radians(p[0]) / 8
        rows += record_errors([p], "control-oriented", {"current": True}, **spec)
        ref = _records([p], 1e-11, False, "control-oriented", {"current": True}, **spec)[0]
        tight = _records([p], 1e-10, True, "control-oriented", {"current": True}, **spec)[0]
        assert abs(ref["turning_rate"]) > 0.01 and ref["power_factor"] == tight["power_factor"]
        for k in ("mean_forward_velocity", "mean_power", "turning_rate", "max_abs_actuator"):
            assert abs(tight[k] - ref[k]) <= 1e-8 * (1 + abs(ref[k])), (p, k, tight[k], ref[k])
    _check(rows)


def test_a_failure_is_a_record_in_words(shared_cache, monkeypatch):
    """The integrator's failure becomes the failed record of today's path: status
    "failed", NaN metrics and the reason in words with the time it stopped."""
    monkeypatch.setattr(reduced_evaluator, "MAX_STEPS", 1)
    spec = _spec(CENTRE, 1e-6)
    compiled.set_enabled(True)
    try:
        out = evaluate_point(spec.settings(0))
    finally:
        compiled.set_enabled(None)
    assert out["status"] == "failed"
    assert math.isnan(out["mean_forward_velocity"]) and out["steady_state"] is False
    assert "failed between t = 0 s and t = 0.15 s" in out["reason"], out["reason"]
    assert "took more than max_steps = 1 steps" in out["reason"], out["reason"]


def test_ctrl_c_stops_the_sweep(shared_cache, monkeypatch):
    """An interrupted integration raises (a KeyboardInterrupt), as today's path
    does, instead of becoming a failed record."""

    class Interrupted:
        n_x = 6

        def run(self, x0, p):
            return np.zeros((3, 6)), RuntimeError("dop853 interrupted"), {}

    monkeypatch.setattr(reduced_evaluator, "_integrator", lambda *args: Interrupted())
    compiled.set_enabled(True)
    try:
        with pytest.raises(KeyboardInterrupt, match="interrupted by the user at t = 0.45 s"):
            evaluate_point(_spec(CENTRE, 1e-6).settings(0))
    finally:
        compiled.set_enabled(None)


def _table(rows) -> str:
    lines = ["| quantity | reduced, largest error | IDAS 1e-6, largest error | "
             "points where reduced <= IDAS |", "|---|---|---|---|"]
    for k in QUANTITIES:
        new = [row[k][0] for row in rows]
        idas = [row[k][1] for row in rows]
        ok = sum(n <= _allowed(i, row[k][2])
                 for n, i, row in zip(new, idas, rows))
        lines.append(f"| {k} | {max(new):.1e} | {max(idas):.1e} | {ok}/{len(rows)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    model = sys.argv[1] if len(sys.argv) > 1 else "complex"
    print(_table(record_errors(CORNERS + [CENTRE], model)))
