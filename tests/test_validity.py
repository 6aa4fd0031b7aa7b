"""The validity envelope (issue 14 item 6): a run outside the range its model was
derived for, or outside the envelope of the calibrated file in use, is warned
about by name, value and range, and every command's JSON lists the warnings."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from snakeocp.gaits import Gait, OffsetSchedule
from snakeocp.kinematics import matrix_A
from snakeocp.models import joint_layout, make_model
from snakeocp.params import paper_params
from snakeocp.validity import EnvelopeWarning, check_gait, check_motion, issue

CO, CX = "control-oriented", "complex"


@pytest.fixture(scope="module")
def co_model():
    return make_model(CO, paper_params(CO, 10))


@pytest.fixture(scope="module")
def cx_model():
    return make_model(CX, paper_params(CX, 10))


def test_prismatic_link_angles_are_the_papers_small_angle_angles():
    """theta = A^T phi / (2 l) of eq. (22), against the matrix A of kinematics."""
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(7, 9)) * 0.03
    joint = joint_layout(CO)
    got = joint.link_angles(phi, 0.14)
    assert got == pytest.approx(phi @ matrix_A(10) / 0.28, abs=1e-15)


def test_revolute_link_angles_give_back_the_joint_angles():
    """phi_i = theta_{i+1} - theta_i, with link angles about their mean."""
    rng = np.random.default_rng(4)
    phi = rng.normal(size=(5, 9)) * 0.3
    theta = joint_layout(CX).link_angles(phi, 0.07)
    assert np.diff(theta, axis=1) == pytest.approx(phi, abs=1e-14)
    assert theta.mean(axis=1) == pytest.approx(np.zeros(5), abs=1e-14)


def test_the_paper_gait_lies_inside_and_a_large_amplitude_outside(co_model):
    """0.043 m (Figs. 5/6) keeps |theta_i| < 20 deg; 0.07 m, where the speed optimum
    goes, does not: the finding names link_angle, its value in deg and the range."""
    p = paper_params(CO, 10)
    assert check_gait(co_model, Gait("lateral", 0.043), p) == []
    found = check_gait(co_model, Gait("lateral", 0.07), p)
    assert [w.quantity for w in found] == ["link_angle"]
    w = found[0]
    # the largest link angle of the gait, computed here by hand: adjacent joints
    # a beta apart give |phi_i + phi_(i-1)| <= 2 alpha cos(beta / 2)
    expect = math.degrees(2 * 0.07 * math.cos(math.radians(20.0)) / 0.28)
    assert w.value == pytest.approx(expect, rel=2e-3)
    assert w.range == (-20.0, 20.0) and w.unit == "deg"
    assert "20 deg" in w.message and f"{w.value:.4g}" in w.message


def test_the_complex_model_has_no_small_angle_range_but_a_joint_limit(cx_model):
    p = paper_params(CX, 10)
    assert check_gait(cx_model, Gait("lateral", math.radians(60.0)), p) == []
    found = check_gait(cx_model, Gait("lateral", math.radians(100.0)), p)
    assert [w.quantity for w in found] == ["joint_coordinate"]
    assert found[0].value == pytest.approx(100.0, rel=1e-3)


def test_offsets_count_towards_the_link_angle(co_model):
    """The offset phi_0 bends every link: the gait's motion includes each offset value."""
    p = paper_params(CO, 10)
    gait = Gait("lateral", 0.043, offset=0.0)
    assert check_motion(co_model, gait.reference(np.linspace(0, 3, 50), 10)[0], p) == []
    bent = Gait("lateral", 0.043, offset=OffsetSchedule(((10.0, 20.0, 0.03),)))
    assert [w.quantity for w in check_gait(co_model, bent, p)] == ["link_angle"]


def test_issue_raises_python_warnings_of_the_envelope_category(co_model):
    found = check_gait(co_model, Gait("lateral", 0.07), paper_params(CO, 10))
    with pytest.warns(EnvelopeWarning, match="link angle"):
        issue(found)
    assert found[0].as_dict()["quantity"] == "link_angle"


def _json(main, argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out), out.err


def test_simulate_json_carries_the_warnings(capsys):
    from snakeocp.cli import main

    base = ["simulate", "--model", CO, "--t-final", "4", "--json"]
    inside, err = _json(main, base + ["--alpha", "0.043"], capsys)
    assert inside["warnings"] == [] and "warning" not in err
    outside, err = _json(main, base + ["--alpha", "0.07"], capsys)
    (w,) = outside["warnings"]
    assert w["quantity"] == "link_angle" and w["value"] > 20.0 and w["range"] == [-20.0, 20.0]
    assert "warning: link angle" in err


def test_a_schedule_envelope_takes_precedence(tmp_path, capsys):
    """With a schedule, its envelope is what counts: 25 deg lies inside the
    lateral envelope (8-30 deg) though its link angles pass 20 deg; 35 deg does not."""
    from snakeocp.calibration.schedule import Schedule
    from snakeocp.cli import main

    path = Schedule.constant().save(tmp_path / "paper.toml")
    base = ["simulate", "--model", CO, "--t-final", "4", "--json", "--params", str(path)]
    inside, _ = _json(main, base + ["--alpha-deg", "25"], capsys)
    assert inside["warnings"] == []
    outside, _ = _json(main, base + ["--alpha-deg", "35"], capsys)
    assert [(w["quantity"], w["range"]) for w in outside["warnings"]] == [("alpha", [8.0, 30.0])]
    assert outside["warnings"][0]["value"] == pytest.approx(35.0)


def test_library_warnings_inside_a_command_reach_the_json(capsys):
    """Warnings snakeocp issues through the warnings module while a command runs
    (here a coefficient warning) are listed too, with null quantity."""
    from snakeocp.cli._common import collect_warnings, emit_json

    with collect_warnings():
        paper_params(CO, 10).replace(c_n=0.1)       # c_n <= c_t warns
        emit_json({"x": 1})
    got = json.loads(capsys.readouterr().out)
    assert [w["quantity"] for w in got["warnings"]] == [None]
    assert "c_n" in got["warnings"][0]["message"]


def test_a_bang_bang_joint_motion_at_the_default_bound_is_flagged(co_model):
    """A free-form optimum that switches every joint between the default bound
    (half a link, 0.07 m) puts neighbouring links at 0.14 m / 0.28 m = 28.6 deg."""
    p = paper_params(CO, 10)
    bound = co_model.joint.default_bound * p.link_length
    t = np.linspace(0.0, 1.0, 40, endpoint=False)
    phi = bound * np.sign(np.sin(2 * np.pi * t[:, None] + 0.3 * np.arange(9)))
    (w,) = check_motion(co_model, phi, p, what="the optimised gait")
    assert w.quantity == "link_angle"
    assert w.value == pytest.approx(math.degrees(2 * bound / (2 * p.link_length)), rel=1e-12)


def test_stability_warns_on_its_gait(capsys):
    from snakeocp.cli import main

    main(["stability", "--model", CO, "--pattern", "lateral", "--alpha", "0.07", "--json"])
    got = json.loads(capsys.readouterr().out)
    assert [w["quantity"] for w in got["warnings"]] == ["link_angle"]


def test_animate_warns_on_its_run(tmp_path, capsys):
    from snakeocp.cli import main

    got, _ = _json(main, ["animate", "--model", CO, "--alpha", "0.07", "--t-final", "1.5",
                          "--fps", "2", "--dpi", "30", "--out", str(tmp_path / "a.gif"),
                          "--json"], capsys)
    assert [w["quantity"] for w in got["warnings"]] == ["link_angle"]


def test_sweep_warns_once_with_the_worst_point(tmp_path, capsys):
    from snakeocp.cli import main

    got, err = _json(main, ["sweep", "--model", CO, "--grid", "alpha=0.03,0.05,0.07,0.08",
                            "--periods", "5", "--out", str(tmp_path / "s.jsonl"), "--json"],
                     capsys)
    (w,) = got["warnings"]
    assert w["quantity"] == "link_angle" and w["message"].startswith("2 of 4 sweep points")
    p = paper_params(CO, 10)
    worst = check_gait(make_model(CO, p), Gait("lateral", 0.08), p)[0]
    assert w["value"] == pytest.approx(worst.value, rel=1e-12)


def test_follow_path_on_the_control_oriented_model_warns(capsys):
    """The RAM 2016 eel gait (40 deg, mapped by the paper's pairing to 0.124 m) bends
    the control-oriented model's links far beyond 20 deg; with the heading loop's
    offset of the first seconds (the default design of docs/path-following.md) a
    joint also passes 0.14 m (0.1415 m)."""
    from snakeocp.cli import main

    got, _ = _json(main, ["follow-path", "--model", CO, "--t-final", "5", "--json"], capsys)
    assert [w["quantity"] for w in got["warnings"]] == ["link_angle", "joint_coordinate"]
    assert got["warnings"][0]["value"] > 30.0
    assert got["warnings"][1]["value"] > 0.14


def test_optimised_gait_at_the_amplitude_bound_warns(capsys):
    """The speed optimum drives alpha to the default bound (0.07 m): the warning
    fires on the optimum's own joint motion."""
    from snakeocp.cli import main

    got, _ = _json(main, ["optimise-gait", "--model", CO, "--pattern", "lateral",
                          "--objective", "speed", "--intervals", "10", "--no-resimulate",
                          "--json"], capsys)
    assert got["alpha"] == pytest.approx(0.07, rel=1e-5)
    assert [w["quantity"] for w in got["warnings"]] == ["link_angle"]


def test_calibrate_warns_on_gaits_its_fitted_model_runs_at_large_angles(tmp_path, capsys):
    """35 deg of the complex model, mapped by the paper's pairing (k = 0.177 m/rad)
    to 0.108 m, bends the control-oriented model's links past 40 deg."""
    from snakeocp.calibration import GaitSpec, generate_data
    from snakeocp.cli import main

    kw = dict(periods=3, turns=((1, 2, 1 / 6),), velocity_window=(1.0, 2.0))
    specs = [GaitSpec("big", "lateral", math.radians(35), **kw),
             GaitSpec("small", "lateral", math.radians(8), role="test", **kw)]
    path = generate_data(specs, n_links=4, samples_per_period=8).to_netcdf(tmp_path / "d.nc")
    out = tmp_path / "fit.toml"
    rc = main(["calibrate", "--data", str(path), "--json", "--no-identifiability",
               "--max-iter", "100", "--free", "c_n", "--amplitude-map", "fixed", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err           # converged: the file (and its settings) are written
    got = json.loads(cap.out)
    assert "calibrate: IPOPT iteration 0: objective" in cap.err       # issue 14 item 11
    (w,) = [w for w in got["warnings"] if w["quantity"] == "link_angle"]
    assert w["message"].startswith("1 of 2 calibration gaits") and "gait big" in w["message"]
    assert w["value"] > 40.0
    # issue 14 item 4: the fit's default start of the amplitude map is recorded
    import tomllib

    from snakeocp.calibration.parameterisation import PAPER_AMPLITUDE_MAP
    settings = tomllib.loads((tmp_path / "fit.toml.settings.toml").read_text())
    assert settings["amplitude-map-start"] == PAPER_AMPLITUDE_MAP


def test_mpc_warns_where_its_prediction_model_leaves_its_range(capsys):
    """The RAM 2016 eel gait (40 deg) on the complex plant, seen by the control-oriented
    predictor through the paper's pairing: link angles past 30 deg within 3 s."""
    from snakeocp.cli import main

    got, _ = _json(main, ["mpc", "--horizon", "1", "--t-final", "3", "--json"], capsys)
    (w,) = got["warnings"]
    assert w["quantity"] == "link_angle" and w["value"] > 30.0
    assert "prediction model" in w["message"]


def test_every_json_has_a_warnings_list_even_with_nothing_to_say(tmp_path, capsys):
    from snakeocp.cli import main

    got, _ = _json(main, ["cache", "info", "--json"], capsys)
    assert got["warnings"] == []


@pytest.mark.slow
def test_reproduce_keeps_the_papers_figures_inside_the_range(tmp_path, capsys):
    """Figs. 5 and 6 on the control-oriented model: 19.5 and 15.7 deg, no warning."""
    from snakeocp.cli import main

    got, err = _json(main, ["reproduce", "--out", str(tmp_path / "r"), "--json"], capsys)
    assert got["warnings"] == [] and "warning" not in err
