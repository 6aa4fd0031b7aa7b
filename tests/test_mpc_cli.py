"""``snakeocp mpc`` on the command line: a run whose every solve failed is a failed
run, the start and current are bounded, ``--power-backoff`` is an option."""

import json

import numpy as np
import pytest

from snakeocp.cli import main
from snakeocp.status import Status


def test_run_status_fails_only_when_no_solve_succeeded():
    from snakeocp.mpc.result import run_status

    ok, integ = Status.SUCCESS, Status.INTEGRATOR_FAILED
    status, message = run_status([False, False, False], ok, "", "the fallback")
    assert status is Status.SOLVER_FAILED
    assert "all 3 solves failed" in message and "the fallback" in message
    # one success among failures, no solve at all, or the plant's own failure: kept
    assert run_status([False, True, False], ok, "", "x") == (ok, "")
    assert run_status(np.zeros(0, bool), ok, "", "x") == (ok, "")
    assert run_status([False], integ, "plant stopped", "x") == (integ, "plant stopped")


def test_a_run_whose_every_solve_failed_exits_1_and_keeps_its_trajectory(tmp_path, capsys):
    """IPOPT with one iteration cannot converge: before, such a run said 'success'
    with exit status 0."""
    out = tmp_path / "mpc.csv"
    rc = main(["mpc", "--nlp-solver", "ipopt", "--max-iter", "1", "--t-final", "0.3",
               "--out", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert data["failures"] == data["steps"] == 3
    assert data["status"] == "solver_failed"
    assert "all 3 solves failed" in data["message"] and "fallback" in data["message"]
    kept = tmp_path / "mpc.partial.csv"
    assert not out.exists() and len(kept.read_text().splitlines()) > 3


@pytest.mark.parametrize("argv, word", [
    (["--start-position", "0", "1e300"], "--start-position"),
    (["--start-position", "2e4", "0"], "[-10000, 10000]"),
    (["--current", "100", "0"], "--current"),
    (["--current", "0.8", "0.8"], "[0, 1] m/s")])
def test_absurd_start_or_current_is_refused(argv, word, capsys):
    assert main(["mpc", "--t-final", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert word in err and len(err.strip().splitlines()) == 1


def _json_run(argv, capsys):
    rc = main(argv + ["--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def test_power_backoff_is_recorded_and_a_rerun_survives_a_change_of_its_default(
        tmp_path, capsys, monkeypatch):
    import tomllib

    import snakeocp.mpc.problem as problem

    out = tmp_path / "m.csv"
    first = _json_run(["mpc", "--plant", "control-oriented", "--horizon", "1", "--t-final",
                       "0.5", "--out", str(out)], capsys)
    cfg = tmp_path / "m.csv.settings.toml"
    recorded = tomllib.loads(cfg.read_text())["power-backoff"]
    assert recorded == first["settings"]["power_backoff"] == problem.PATH_POWER_BACKOFF
    monkeypatch.setattr(problem, "PATH_POWER_BACKOFF", 0.2)      # the default changes
    again_out = tmp_path / "again.csv"
    again = _json_run(["mpc", "--config", str(cfg), "--out", str(again_out)], capsys)
    assert again["settings"]["power_backoff"] == recorded
    assert again_out.read_bytes() == out.read_bytes()
    for key in ("final_position", "mean_power", "iterations_total"):
        assert again[key] == first[key]
    # given, it is used
    given = _json_run(["mpc", "--plant", "control-oriented", "--horizon", "1", "--t-final",
                       "0.5", "--power-backoff", "0.1"], capsys)
    assert given["settings"]["power_backoff"] == 0.1


def test_path_power_budget_is_recorded_and_a_rerun_survives_a_change_of_its_default(
        tmp_path, capsys, monkeypatch):
    """The path objective's budget defaults to its gait's power on the plant: the
    settings file records the value (W), not "unset", so a --config rerun after the
    way that default is computed changes is the same run."""
    import dataclasses
    import tomllib

    import snakeocp.mpc.loop as loop

    out = tmp_path / "m.csv"
    first = _json_run(["mpc", "--plant", "control-oriented", "--horizon", "1", "--t-final",
                       "0.5", "--out", str(out)], capsys)
    cfg = tmp_path / "m.csv.settings.toml"
    recorded = tomllib.loads(cfg.read_text())["power-budget"]
    assert recorded == first["settings"]["power_budget"] > 0
    real = loop.power_map

    def doubled(*a, **k):                       # the default's computation changes
        pm = real(*a, **k)
        return dataclasses.replace(pm, gait_power=2 * pm.gait_power)

    monkeypatch.setattr(loop, "power_map", doubled)
    changed = _json_run(["mpc", "--plant", "control-oriented", "--horizon", "1",
                         "--t-final", "0.5"], capsys)
    assert changed["settings"]["power_budget"] == 2 * recorded      # the patch bites
    again_out = tmp_path / "again.csv"
    again = _json_run(["mpc", "--config", str(cfg), "--out", str(again_out)], capsys)
    assert again["settings"]["power_budget"] == recorded
    assert again_out.read_bytes() == out.read_bytes()


@pytest.mark.parametrize("value", ["0.5", "-0.01", "1"])
def test_a_bad_power_backoff_is_refused_in_one_line(value, capsys):
    assert main(["mpc", "--t-final", "1", "--power-backoff", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--power-backoff" in err[0] and "[0, 0.5)" in err[0]
