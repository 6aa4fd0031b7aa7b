"""Bad input gets an error that names the parameter and the allowed range."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from snakeocp import ComplexParams, ControlOrientedParams, make_model
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.simulate import SimulationError, simulate
from snakeocp.status import SolveFailure, Status


@pytest.mark.parametrize("kwargs,match", [
    (dict(n_links=1), r"n_links must be in \[2, 100\]"),
    (dict(n_links=2.5), "n_links must be an integer"),
    (dict(mass=0.0), "mass must be > 0 kg"),
    (dict(half_length=-0.1), "half_length must be > 0 m"),
    (dict(c_n=-1.0), "c_n must be >= 0"),
    (dict(mu_n=float("nan")), "mu_n must be a finite number"),
    (dict(lambda_2=float("inf")), "lambda_2 must be a finite number"),
])
def test_complex_params_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ComplexParams(**kwargs)


@pytest.mark.parametrize("kwargs,match", [
    (dict(link_length=0.0), "link_length must be > 0 m"),
    (dict(lambda_1=-0.5), "lambda_1 must be >= 0"),
    (dict(n_links=0), r"n_links must be in \[2, 100\]"),
])
def test_control_oriented_params_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ControlOrientedParams(**kwargs)


def test_no_propulsion_warning():
    with pytest.warns(UserWarning, match="c_n = 0.2 <= c_t = 0.45"):
        ControlOrientedParams(c_n=0.2)


def test_unknown_model_and_gait():
    with pytest.raises(ValueError, match="model must be 'complex' or 'control-oriented'"):
        make_model("snake")
    with pytest.raises(ValueError, match="pattern must be one of"):
        Gait("crawl")
    with pytest.raises(ValueError, match="frequency"):
        Gait("lateral", 0.3, -1.0)
    with pytest.raises(ValueError, match="overlap"):
        OffsetSchedule(((0, 10, 0.1), (5, 20, 0.2)))
    with pytest.raises(ValueError, match="controller kind"):
        JointPD(kind="force")


def test_bad_simulation_arguments():
    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    gait = Gait("lateral", 0.05)
    with pytest.raises(ValueError, match="strictly increasing"):
        simulate(model, gait, timepts=[0, 2, 1])
    with pytest.raises(ValueError, match="x0 must have 12 entries"):
        simulate(model, gait, timepts=[0, 1], x0=np.zeros(3))
    with pytest.raises(ValueError, match=r"rtol must be in \(0, 1\)"):
        simulate(model, gait, timepts=[0, 1], rtol=0)
    with pytest.raises(ValueError, match="solver must be one of"):
        simulate(model, gait, timepts=[0, 1], solver="rk4")


def test_solver_failure_says_when_and_keeps_the_trajectory():
    model = make_model("complex", ComplexParams.paper(4))
    gait = Gait("lateral", math.radians(30), offset=OffsetSchedule(((2.0, 4.0, 0.1),)))
    # fine samples first, then a long interval that needs more than 100 steps
    timepts = np.r_[np.linspace(0, 0.5, 11), 5.0, 10.0]
    with pytest.raises(SimulationError) as info:
        simulate(model, gait, timepts=timepts, max_steps=100)
    err = info.value
    assert "failed between t = 2 s and t = 4 s" in str(err)
    assert "more than max_steps = 100 steps" in str(err)
    tr = err.trajectory
    assert tr is not None and not tr.success
    assert tr.t[-1] == pytest.approx(0.5)
    assert tr.x.shape == (tr.t.size, model.n_x)
    # the same run, asked not to raise, returns that trajectory
    tr2 = simulate(model, gait, timepts=timepts, max_steps=100, raise_on_failure=False)
    assert tr2.status is tr.status is Status.INTEGRATOR_FAILED
    assert tr2.message == tr.message == str(err)
    # the package's failure convention: SimulationError is a SolveFailure
    assert isinstance(err, SolveFailure) and err.result is tr and err.status is tr.status


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "snakeocp", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_simulate_json():
    r = _cli("simulate", "--model", "complex", "--scenario", "fig5", "--t-final", "45",
             "--rtol", "1e-6", "--atol", "1e-6", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["final_time"] == 45.0
    assert len(data["final_position"]) == 2
    assert data["velocity_window"] == [20.0, 40.0]
    assert 0.1 < data["mean_forward_velocity"] < 0.25
    assert "final_heading_deg" in data and "solver_stats" in data
    assert data["solver_stats"]["nsteps"] > 0


def test_cli_bad_input_is_a_clear_error():
    r = _cli("simulate", "--model", "complex", "--links", "1", "--t-final", "1", "--json")
    assert r.returncode == 2
    assert "--links must be in [2, 100]" in r.stderr     # the option typed, not n_links
    assert r.stdout == ""


def test_model_names_as_users_write_them():
    from snakeocp.models import cached_model
    from snakeocp.params import canonical_model_name
    assert canonical_model_name("Control_Oriented") == "control-oriented"
    assert canonical_model_name("co") == "control-oriented"
    assert canonical_model_name("COMPLEX") == "complex"
    assert canonical_model_name("snake") is None
    m = cached_model("co", 4)
    assert m is cached_model("control-oriented", 4) and m.n_links == 4


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--model", "control-oriented", "--alpha-deg", "10"],
     "--alpha-deg: the control-oriented model's joint coordinates are in m"),
    (["simulate", "--model", "control-oriented", "--quadratic-drag"],
     "the control-oriented model takes only the option 'current', got ['quadratic_drag']"),
    (["simulate", "--model", "control-oriented", "--current", "0.1", "0", "--added-mass",
      "kirchhoff"], "the control-oriented model takes only the option 'current', "
                    "got ['added_mass']"),
    (["simulate", "--model", "complex", "--alpha", "0.1", "--alpha-deg", "5"],
     "give --alpha or --alpha-deg, not both"),
    (["stability", "--model", "control-oriented", "--pattern", "lateral", "--alpha-deg", "5"],
     "--alpha-deg: the control-oriented model's joint coordinates are in m"),
    (["optimise-gait", "--model", "control-oriented", "--pattern", "lateral", "--objective",
      "speed", "--max-amplitude-deg", "5"], "--max-amplitude-deg: the control-oriented model"),
    (["sweep", "--model", "control-oriented", "--grid", "alpha_deg=5,10", "--out", "{out}"],
     "alpha_deg: the control-oriented model's alpha is in m"),
    (["sweep", "--model", "control-oriented", "--quadratic-drag", "--grid", "alpha=0.05",
      "--out", "{out}"], "unknown model option 'quadratic_drag'"),
])
def test_cli_options_the_model_does_not_declare_are_refused(tmp_path, capsys, argv, words):
    """Degrees only for angular joints, structural options only where the model takes
    them: the command asks the model (its joint layout; the builder for its options),
    not its name."""
    from snakeocp.cli import main

    out = tmp_path / "s.jsonl"
    assert main([a.format(out=out) for a in argv]) == 2
    captured = capsys.readouterr()
    assert words in captured.err
    assert captured.out == "" and not out.exists()


def test_cli_model_options_and_degrees_reach_the_model():
    from snakeocp.cli import build_parser
    from snakeocp.cli.simulate import resolve_run

    def run(*argv):
        return resolve_run(build_parser().parse_args(["simulate", *argv]))

    model, gait, *_ = run("--model", "complex", "--alpha-deg", "20", "--quadratic-drag",
                          "--current", "0.1", "-0.2")
    assert gait.amplitude == math.radians(20)
    assert model.options == {"quadratic_drag": True, "current": True, "added_mass": "paper"}
    params = run("--model", "complex", "--current", "0.1", "-0.2")[4]
    assert params.current == (0.1, -0.2)
    model, gait, *_ = run("--model", "control-oriented")
    assert model.options == {} and gait.amplitude == 0.05          # DEFAULT_AMPLITUDE
    model, _, _, _, params, *_ = run("--model", "control-oriented", "--current", "0.1", "0")
    assert model.options == {"current": True} and params.current == (0.1, 0.0)
    assert run("--model", "complex")[1].amplitude == math.radians(30)


def test_scenarios_and_coefficient_classes_by_model_name():
    from snakeocp.params import params_class
    from snakeocp.scenarios import SCENARIO_MODELS, paper_scenario

    with pytest.raises(ValueError, match="scenario fig2 is defined for the complex model only"):
        paper_scenario("fig2", "control-oriented")
    for name, models in SCENARIO_MODELS.items():
        assert all(paper_scenario(name, m).model == m for m in models)
    assert params_class("Control_Oriented") is ControlOrientedParams
    assert params_class("complex") is ComplexParams
    with pytest.raises(ValueError, match="model must be 'complex' or 'control-oriented'"):
        params_class("snake")
