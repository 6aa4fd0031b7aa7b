"""What a new user ran into on the command line (each test failed before its fix)."""

import json

import pytest

from snakeocp.cli import build_parser, main
from snakeocp.cli.sweep import build_spec


# ---------------------------------------------------------------- sweep: a current
@pytest.mark.parametrize("option", [["--grid", "alpha=0.05", "--set", "current_y=0.05"],
                                    ["--grid", "current_x=0,0.02"],
                                    ["--random", "current_y=0:0.05", "--samples", "2"]])
def test_sweep_takes_a_current_by_name(option):
    """A current named in --set, --grid or --random acts on the model (the command
    line had no way to build it with its current: every such sweep was refused with
    'has no effect unless ... built with current=True')."""
    spec = build_spec(build_parser().parse_args(
        ["sweep", "--model", "control-oriented", "--out", "unused", *option]))
    assert spec.options == {"current": True}
    plain = build_spec(build_parser().parse_args(
        ["sweep", "--model", "control-oriented", "--grid", "alpha=0.05", "--out", "unused"]))
    assert plain.options == {}


def test_sweep_with_a_current_runs_and_the_current_acts(tmp_path, capsys):
    """A current along the swimming direction adds to the mean forward velocity (over
    ground, along the heading) nearly all of its 0.05 m/s."""
    speeds = {}
    for vy in ("0", "0.05"):
        out = tmp_path / f"s{vy}.jsonl"
        assert main(["sweep", "--model", "control-oriented", "--grid", "alpha=0.05",
                     "--set", f"current_x={vy}",
                     "--periods", "3", "--average-periods", "2", "--workers", "1",
                     "--out", str(out), "--json"]) == 0
        json.loads(capsys.readouterr().out)
        records = [json.loads(line) for line in out.read_text().splitlines()[1:]]
        assert records[0]["status"] == "ok"
        speeds[vy] = records[0]["mean_forward_velocity"]
    # the current's projection on the heading (the robot turns a little): measured
    # +0.0484 m/s
    assert 0.04 < speeds["0.05"] - speeds["0"] <= 0.05, speeds
