"""Gait-scheduled calibration (issue 12): the schedule, its file, the two-stage fit."""

import json
import math
import warnings

import numpy as np
import pytest

from snakeocp.calibration.schedule import (PATTERNS, EnvelopeWarning,
                                           GaitPoint, LogPolynomial, Schedule)
from snakeocp.calibration.schedule_fit import (RunSpec, calibrate_schedule, heading_error,
                                               training_design)


def _known_schedule(turn_drag: bool = False):
    """A synthetic schedule: log-linear in the normalised gait parameters (with a
    turn drag kappa, c_t (1 + kappa (phi_0/alpha)^2), where asked)."""
    s = Schedule.constant()
    lin = {"amplitude_map": (math.log(0.15), 0.20, -0.10, 0.0),
           "lambda_1_ratio": (math.log(2.0), 0.0, 0.30, 0.0),
           "turning_gain": (math.log(30.0), -0.10, 0.0, 0.20),
           "power_factor": (math.log(0.8), 0.10, 0.0, -0.05)}
    if turn_drag:
        lin["turn_drag"] = (math.log(3.0), 0.30, 0.0, -0.10)
    terms = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1))
    q = {pat: dict(s.quantities[pat]) for pat in PATTERNS}
    for pat in PATTERNS:
        for name, c in lin.items():
            shift = 0.05 if pat == "eel" else 0.0
            q[pat][name] = LogPolynomial(terms, (c[0] + shift,) + c[1:])
    return Schedule(q, s.lambda_3, s.n_links)


def test_positive_and_cn_above_ct_everywhere():
    s = _known_schedule()
    rng = np.random.default_rng(1)
    for pat in PATTERNS:
        for _ in range(20):
            a, w, b = rng.uniform([8, 60, 20], [30, 180, 60])
            sc = s.coefficients(GaitPoint.from_degrees(pat, a, w, b))
            p = sc.params
            assert min(p.c_t, p.mu_n, p.lambda_1, p.lambda_2, sc.amplitude_map,
                       sc.power_factor) > 0
            assert p.c_n > p.c_t


def test_file_round_trip_and_strict(tmp_path):
    s = _known_schedule()
    for suffix in (".toml", ".json"):
        path = s.save(tmp_path / f"s{suffix}")
        back = Schedule.load(path)
        g = GaitPoint.from_degrees("eel", 20, 100, 30)
        assert back.values(g) == s.values(g)
    text = (tmp_path / "s.toml").read_text().replace("[schedule.lateral.c_t]",
                                                     "[schedule.lateral.c_tt]")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ValueError, match="c_tt"):
        Schedule.load(tmp_path / "bad.toml")


def test_outside_envelope_warns_with_name_value_range():
    s = Schedule.constant()
    with pytest.warns(EnvelopeWarning, match=r"alpha = 35 deg .*\[8, 30\] deg"):
        s.coefficients(GaitPoint.from_degrees("lateral", 35, 120, 40))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.coefficients(GaitPoint.from_degrees("eel", 35, 120, 40))   # eel goes to 40 deg


def test_offsets_use_the_amplitude_multiplier():
    sc = _known_schedule().coefficients(GaitPoint.from_degrees("lateral", 20, 120, 40))
    g = sc.control_oriented_gait(((5.0, 9.0, math.radians(4.0)),))
    assert g.amplitude == pytest.approx(sc.amplitude_map * math.radians(20), rel=1e-15)
    assert g.offset(6.0) == pytest.approx(sc.amplitude_map * math.radians(4.0), rel=1e-15)


def test_heading_error_negative_control():
    t = np.linspace(0, 20, 641)
    th = 0.1 * t + 0.05 * np.sin(2 * np.pi * t / 2.0)      # wobble at the gait period
    assert heading_error(t, th, 0.1 * t, 2.0) < 1e-4      # the wobble averages out
    assert heading_error(t, th, 0.1 * t + 0.02, 2.0) == pytest.approx(0.02, rel=1e-3)


def test_recovery_of_a_known_schedule(compiling):
    """Synthetic data from a known schedule: stage 1 + stage 2 recover k,
    lambda_1/(1+lambda_3), lambda_2/(1+lambda_3), the power factor at held-out
    gaits, and the predictions of speed, heading and power to 1 % (the fit's turn
    drag, free, stays negligible: the data have none).

    Compiled, as ``snakeocp calibrate`` runs (a cold cache: its stage-1 RK4 step is
    built here): stage 1's 6033 RK4 runs (5364 of them where kappa is free, two
    starts of four values that use their 40 evaluations) cost 50 s of a 62 s test
    on the virtual machine, the whole test 7.4 s compiled; the fitted schedule is
    the same to the last digit printed (17) either way."""
    _check_recovery(_known_schedule(), ("amplitude_map", "lambda_1_ratio", "turning_gain",
                                        "power_factor"))


@pytest.mark.slow
def test_recovery_of_a_known_schedule_with_turn_drag(compiling):
    """The same with a turn drag kappa in the known schedule (c_t +12 % in the one
    8 s turn at phi_0 = 0.2 alpha): kappa is recovered as well (measured 4e-4
    relative, the others 2e-3 or better, predictions 1e-3 %)."""
    _check_recovery(_known_schedule(turn_drag=True),
                    ("amplitude_map", "lambda_1_ratio", "turning_gain", "power_factor",
                     "turn_drag"))


def _check_recovery(known, recovered):
    train = training_design(8, seed=3, corners=False, duration=24.0, turn=(12.0, 20.0, 0.2))
    held = [RunSpec(GaitPoint.from_degrees(pat, a, w, b), 24.0, ((12.0, 20.0, -0.22),),
                    f"held-{pat}-{i}")
            for pat in PATTERNS for i, (a, w, b) in enumerate(((15, 100, 35), (22, 150, 50)))]
    fitted, report = calibrate_schedule(train, held, reference="synthetic",
                                        reference_schedule=known, progress=None)
    for row in report["heldout"]:
        r = row["scheduled"]
        assert abs(r["speed_error_percent"]) < 1.0
        assert abs(r["power_error_percent"]) < 1.0
        assert r["heading_error_deg"] < 0.05    # deg; the turns reach ~5-15 deg
        # the paper's coefficients do not reproduce the synthetic data (negative control)
        assert abs(row["paper"]["speed_error_percent"]) > 5.0
    # the whole fit checked on its own training gaits, each left out of stage 2
    loo = report["training_leave_one_out"]
    assert len(loo["rows"]) == len(train)
    assert loo["summary"]["max_abs_speed_error_percent"] < 1.0
    assert loo["summary"]["max_abs_power_error_percent"] < 1.0
    assert loo["summary"]["max_heading_error_deg"] < 0.05
    for spec in held:
        want, got = known.values(spec.point), fitted.values(spec.point)
        for q in recovered:
            assert got[q] == pytest.approx(want[q], rel=1e-2), q
        if "turn_drag" not in want:
            assert got["turn_drag"] < 0.2      # c_t +0.8 % at most in the turns
    return fitted


def test_stage2_left_one_out_is_the_fit_without_that_gait():
    """leave_one_out_values (hat matrix) against an explicit least-squares refit of
    every quantity on the other gaits of the pattern, kappa on the first pass's
    values; with noisy values a left-out prediction is not the in-sample one."""
    from snakeocp.calibration.schedule import QUANTITIES, monomials, normalise
    from snakeocp.calibration.schedule_fit import GaitFit, leave_one_out_values

    rng = np.random.default_rng(4)
    fits, first = [], []
    for pat in PATTERNS:
        for i, (a, w, b) in enumerate(rng.uniform([8, 60, 20], [30, 180, 60], (12, 3))):
            spec = RunSpec(GaitPoint.from_degrees(pat, a, w, b), 10.0, (), f"{pat}-{i}")
            v = {q: float(np.exp(rng.normal(0.0, 0.3) + a / 30)) for q in QUANTITIES}
            fits.append(GaitFit(spec, {**v, "turn_drag": 2.0}, 0.0, 0.0, 0))
            first.append(GaitFit(spec, {**v, "turn_drag": float(np.exp(rng.normal()))}, 0, 0, 0))
    line = LogPolynomial(monomials(1), (0.0,) * 4)       # only the terms are used
    schedule = Schedule({pat: {q: line for q in (*QUANTITIES, "turn_drag")} for pat in PATTERNS})
    got = leave_one_out_values(fits, schedule, first)
    for i, f in enumerate(fits):
        mine = [j for j, g in enumerate(fits) if g.spec.point.pattern == f.spec.point.pattern]
        u = normalise(f.spec.point)
        for q in (*QUANTITIES, "turn_drag"):
            src = first if q == "turn_drag" else fits
            fitted = {}
            for label, use in (("out", [j for j in mine if j != i]), ("in", mine)):
                X = LogPolynomial.basis(line.terms, [normalise(fits[j].spec.point) for j in use])
                coef, *_ = np.linalg.lstsq(X, np.log([src[j].values[q] for j in use]), rcond=None)
                fitted[label] = LogPolynomial(line.terms, tuple(coef))(u)
            assert got[i][q] == pytest.approx(fitted["out"], rel=1e-9), (i, q)
            assert abs(math.log(got[i][q] / fitted["in"])) > 1e-4, (i, q)


def test_complex_reference_path_runs_and_round_trips(tmp_path):
    """The complex-model path of calibrate_schedule end to end on tiny runs (a
    smoke test of the wiring; the numbers are checked by the recovery test)."""
    spec = lambda pat, name, a: RunSpec(GaitPoint.from_degrees(pat, a, 120, 40), 6.0,
                                        ((3.0, 5.0, 0.2),), name)
    train = [spec(p, f"t-{p}", 20) for p in PATTERNS]
    held = [spec(p, f"h-{p}", 15) for p in PATTERNS]
    fitted, report = calibrate_schedule(train, held, progress=None)
    assert len(report["heldout"]) == 2
    for row in report["heldout"]:
        assert row["complex_speed_m_s"] > 0
        assert all(math.isfinite(v) for v in row["scheduled"].values())
    back = Schedule.load(fitted.save(tmp_path / "f.toml"))
    assert back.metadata["design"]["train"][0]["name"] == "t-lateral"
    assert back.values(held[0].point) == fitted.values(held[0].point)


def test_simulate_with_schedule_file_reproduces_the_heldout_report(tmp_path, capsys):
    """``simulate --model control-oriented --params fitted.toml --alpha-deg ...
    --offset-deg ...`` reproduces the calibration's own held-out numbers to 1e-6."""
    from snakeocp.cli import main

    known = _known_schedule(turn_drag=True)     # so the run is split at the switches
    train = [RunSpec(GaitPoint.from_degrees(p, 20, 120, 40), 6.0, ((3.0, 5.0, 0.2),), f"t-{p}")
             for p in PATTERNS]
    held = [RunSpec(GaitPoint.from_degrees("lateral", 17, 110, 30), 12.0,
                    ((4.0, 8.0, 0.22),), "h")]
    fitted, report = calibrate_schedule(train, held, reference="synthetic",
                                        reference_schedule=known, progress=None)
    path = fitted.save(tmp_path / "fitted.toml")
    row = report["heldout"][0]
    offs = [f"--offset-deg={a}:{b}:{d!r}" for a, b, d in row["offsets_deg"]]
    rc = main(["simulate", "--model", "control-oriented", "--params", str(path),
               "--pattern", "lateral", "--alpha-deg", repr(row["alpha_deg"]),
               "--omega-deg", repr(row["omega_deg"]), "--beta-deg", repr(row["beta_deg"]),
               *offs, "--t-final", repr(row["t_final_s"]), "--dt", repr(row["dt_s"]),
               "--window", *map(repr, row["window_s"]), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mean_forward_velocity"] == pytest.approx(row["scheduled"]["speed_m_s"], rel=1e-6)
    assert out["schedule"]["mean_power_complex_w"] == pytest.approx(row["scheduled"]["power_w"],
                                                                    rel=1e-6)
    assert out["schedule"]["joint_amplitude_m"] == pytest.approx(
        out["schedule"]["amplitude_map_m_per_rad"] * math.radians(17), rel=1e-12)


def test_schedule_file_is_refused_for_the_complex_model(tmp_path, capsys):
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "s.toml")
    rc = main(["simulate", "--model", "complex", "--params", str(path), "--t-final", "1"])
    assert rc != 0
    assert "does not apply to the complex model" in capsys.readouterr().err


def _overflowing_schedule_file(tmp_path, pattern="lateral"):
    """A schedule file whose amplitude map, exp(800) at every gait, overflows to inf."""
    s = Schedule.constant()
    q = {pat: dict(s.quantities[pat]) for pat in PATTERNS}
    q[pattern]["amplitude_map"] = LogPolynomial(((0, 0, 0),), (800.0,))
    return Schedule(q, s.lambda_3, s.n_links).save(tmp_path / "overflow.toml")


def test_an_overflowing_map_is_refused_naming_the_file_section_and_gait(tmp_path):
    path = _overflowing_schedule_file(tmp_path)
    sched = Schedule.load(path)
    point = GaitPoint.from_degrees("lateral", 20.0, 90.0, 30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # no overflow RuntimeWarning either
        with pytest.raises(ValueError) as err:
            sched.coefficients(point, warn=False)
    msg = str(err.value)
    assert str(path) in msg and "[schedule.lateral.amplitude_map]" in msg and "inf" in msg
    assert "alpha = 20 deg" in msg and "omega = 90 deg/s" in msg and "beta = 30 deg" in msg
    # the other pattern of the same file is usable
    ok = sched.coefficients(GaitPoint.from_degrees("eel", 20.0, 90.0, 30.0), warn=False)
    assert math.isfinite(ok.amplitude_map)


def test_the_command_line_refuses_an_overflowing_schedule_in_one_line(tmp_path, capsys):
    from snakeocp.cli import main

    path = _overflowing_schedule_file(tmp_path)
    rc = main(["simulate", "--model", "control-oriented", "--pattern", "lateral",
               "--t-final", "1", "--params", str(path)])
    err = [e for e in capsys.readouterr().err.splitlines() if "error" in e]
    assert rc == 2 and len(err) == 1, err
    assert str(path) in err[0] and "[schedule.lateral.amplitude_map]" in err[0]
    assert "alpha = " in err[0]


def test_a_gait_optimisation_refuses_an_overflowing_schedule_naming_the_file(tmp_path):
    from snakeocp.models import control_oriented_model
    from snakeocp.ocp import GaitProblem

    sched = Schedule.load(_overflowing_schedule_file(tmp_path))
    problem = GaitProblem(control_oriented_model(), pattern="lateral", objective="speed",
                          schedule=sched)
    with pytest.raises(ValueError, match=r"overflow\.toml: \[schedule\.lateral\."
                                         r"amplitude_map\] gives inf at the gait"):
        problem.scheduled([math.radians(20.0), math.radians(90.0), math.radians(30.0)])


def test_plain_coefficient_loader_refuses_a_schedule_by_name(tmp_path):
    from snakeocp.coefficients import load_params

    path = Schedule.constant().save(tmp_path / "s.toml")
    with pytest.raises(ValueError, match="holds a gait schedule"):
        load_params(path, "control-oriented")


def test_stability_with_the_paper_schedule_equals_the_plain_run(tmp_path, capsys):
    """A constant schedule with the paper's coefficients and pairing, given the paper
    gait as 13.9 deg of joint angle, is the plain control-oriented run (0.043 m)."""
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    base = ["stability", "--model", "control-oriented", "--pattern", "lateral", "--json"]
    assert main(base) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main(base + ["--params", str(path), "--alpha-deg", "13.9"]) == 0
    sched = json.loads(capsys.readouterr().out)
    assert sched["schedule"]["joint_amplitude_m"] == pytest.approx(0.043, rel=1e-12)
    assert sched["mean_forward_velocity"] == pytest.approx(plain["mean_forward_velocity"],
                                                           rel=1e-9)
    assert [m["modulus"] for m in sched["floquet_multipliers"]] == pytest.approx(
        [m["modulus"] for m in plain["floquet_multipliers"]], rel=1e-8)


def test_training_turns_follow_the_issue():
    """Issue 12: training turns of 15-20 s with offsets alpha/6 to alpha/4, switched
    on and off (one positive, one negative per run), inside the run."""
    specs = training_design(4)
    assert len(specs) == 2 * (4 + 8)
    fractions = []
    for spec in specs:
        assert len(spec.turns) == 2
        (a1, b1, f1), (a2, b2, f2) = spec.turns
        assert f1 > 0 > f2
        for a, b, f in spec.turns:
            assert 15.0 <= b - a <= 20.0
            assert 1 / 6 <= abs(f) <= 1 / 4
            fractions.append(abs(f))
        assert b1 < a2 and b2 < spec.duration
    assert np.ptp(fractions) > 0.05          # drawn, not one value
    with pytest.raises(ValueError, match="100 s"):
        training_design(4, duration=70.0)


def test_stage1_simulation_agrees_with_the_model_simulator():
    """Stage 1's RK4 run of the reduced closed loop (joints in closed form, six body
    states) against the model's own IDAS run of the full closed loop, from rest
    through two offset switches, with a turn drag (c_t per sample interval there, per
    offset segment in the IDAS run): heading within 0.05 deg, forward velocity within
    1e-3 m/s; a run with other turning values differs (negative control)."""
    from snakeocp.calibration.schedule_design import run_gait
    from snakeocp.calibration.schedule_stage1 import FREE, RunModel
    from snakeocp.models import make_model
    from snakeocp.params import ControlOrientedParams

    base = ControlOrientedParams.paper(10)
    model = make_model("control-oriented", base)
    spec = RunSpec(GaitPoint.from_degrees("lateral", 25, 120, 30), 15.0,
                   ((3.0, 9.0, 0.22), (9.0, 12.0, -0.18)), "check")
    k, ct, cn, mu, a, b, kappa = 0.12, 0.6, 3.0, 1.5, 2.5, 180.0, 3.0
    run = RunModel(model, spec, base, FREE)
    theta, v = run(np.log([k, ct, cn, mu, a, b, kappa]))
    p = base.replace(c_t=ct, c_n=ct + cn, mu_n=mu, lambda_1=a * 1.01, lambda_2=b * 1.01)
    ref = run_gait(model, spec, p, k, kappa)
    assert np.allclose(run.t, ref.t, rtol=0, atol=1e-12)
    assert np.abs(theta - ref.heading).max() < math.radians(0.05)
    assert np.abs(v - ref.forward_velocity).max() < 1e-3
    assert np.ptp(ref.heading) > math.radians(20)                # it does turn
    theta2, _ = run(np.log([k, ct, cn, mu, a, 1.2 * b, kappa]))
    assert np.abs(theta2 - ref.heading).max() > math.radians(2)
    _, v3 = run(np.log([k, ct, cn, mu, a, b, 0.3 * kappa]))      # the drag acts
    assert np.abs(v3 - ref.forward_velocity).max() > 5e-3
