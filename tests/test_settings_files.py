"""Settings files of every command (issue 14 item 4): every resolved value is
recorded, defaults included, with the package and CasADi versions; only options
whose absence means "none" (no file, no current, no bound, the degree form of
an option recorded in its own unit) stay commented out; a rerun from the file
gives the same result and leaves the file as it was."""

from __future__ import annotations

import json
import re
import tomllib

import casadi
import pytest

import snakeocp
from snakeocp.cli import main

CO = "control-oriented"


def _run(argv, capsys):
    rc = main(argv + ["--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def _unset(text: str) -> set[str]:
    return set(re.findall(r"^# (\S+) = \(unset\)$", text, flags=re.M))


CASES = {
    "follow-path": (["follow-path", "--model", CO, "--t-final", "3"], "f.csv",
                    {"sigma", "current", "params"},
                    {"lookahead", "alpha-deg", "natural-frequency", "damping", "speed"}),
    "optimise-gait": (["optimise-gait", "--model", CO, "--pattern", "lateral", "--objective",
                       "speed", "--intervals", "8", "--no-resimulate"], "o.csv",
                      {"max-amplitude-deg", "max-actuator", "speed", "params"},
                      {"power-budget", "max-amplitude"}),
    "sweep": (["sweep", "--model", CO, "--grid", "alpha=0.03,0.04", "--periods", "5"],
              "s.jsonl", {"random", "set", "scheduler", "netcdf", "export", "heatmap", "pareto",
                        "params"},
              {"workers"}),
    "animate": (["animate", "--model", CO, "--t-final", "1.5", "--fps", "2", "--dpi", "30"],
                "a.gif", {"scenario", "alpha-deg", "omega-deg", "beta-deg", "offset-deg",
                          "current", "params", "snapshot", "path", "guidance"},
                {"alpha", "omega", "beta", "links", "kp", "kd", "t-final", "dt", "t-start",
                 "t-end"}),
}


@pytest.mark.parametrize("name", list(CASES))
def test_every_resolved_value_is_recorded(name, tmp_path, capsys):
    argv, out, absent, decided = CASES[name]
    res = _run(argv + ["--out", str(tmp_path / out)], capsys)
    text = (tmp_path / (out + ".settings.toml")).read_text()
    assert _unset(text) == absent
    settings = tomllib.loads(text)
    assert decided <= set(settings)
    assert settings["snakeocp_version"] == snakeocp.__version__
    assert settings["casadi_version"] == casadi.__version__
    if name == "follow-path":          # the recorded values are the ones the run used
        assert settings["lookahead"] == res["lookahead"]
        assert settings["speed"] == res["design_speed"]
    if name == "optimise-gait":
        assert settings["power-budget"] == res["limits"]["power_budget"]
        assert settings["max-amplitude"] == res["limits"]["max_amplitude"]
    if name == "sweep":
        assert settings["workers"] == res["workers"]


def test_a_rerun_from_the_settings_file_repeats_the_run_and_keeps_the_file(tmp_path, capsys):
    out = tmp_path / "f.csv"
    first = _run(CASES["follow-path"][0] + ["--out", str(out)], capsys)
    cfg = tmp_path / "f.csv.settings.toml"
    before = cfg.read_bytes()
    again = _run(["follow-path", "--config", str(cfg)], capsys)
    assert cfg.read_bytes() == before
    for key in ("final_position", "cross_track_error", "design_speed", "k_theta"):
        assert again[key] == first[key]


@pytest.mark.slow
def test_mpc_records_its_default_horizon(tmp_path, capsys):
    """Slow only for a cold cache: the default 30-stage solver is compiled first."""
    res = _run(["mpc", "--plant", CO, "--t-final", "0.5", "--out", str(tmp_path / "m.csv")],
               capsys)
    text = (tmp_path / "m.csv.settings.toml").read_text()
    assert _unset(text) == {"power-budget", "params"}
    assert tomllib.loads(text)["horizon"] == res["horizon"] == 3.0
