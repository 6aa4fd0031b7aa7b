"""Scenario files (``--config FILE.toml``): validation, precedence, resolved settings."""

import argparse
import json
import tomllib

import pytest

from snakeocp.cli import COMMANDS, build_parser, main
from snakeocp.cli._config import ConfigError, load_config, parse_command


def _toy_parser():
    """A command unknown to the config module: everything comes from introspection."""
    p = argparse.ArgumentParser(prog="snakeocp toy")
    p.add_argument("--mode", choices=["fast", "careful"], required=True)
    p.add_argument("--t-final", type=float, default=10.0)
    p.add_argument("--links", type=int, default=10)
    p.add_argument("--window", type=float, nargs=2)
    p.add_argument("--pair", type=lambda s: tuple(int(v) for v in s.split(":")),
                   action="append", metavar="A:B")
    p.add_argument("--no-plot", dest="plot", action="store_false")
    p.add_argument("--out")
    p.set_defaults(func=lambda a: 0)
    return p


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_misspelt_key_names_it_and_suggests_the_valid_one(tmp_path):
    path = _write(tmp_path, 'mode = "fast"\nt_finall = 3.0\n')
    with pytest.raises(ConfigError) as err:
        load_config(path, _toy_parser(), "toy")
    msg = str(err.value)
    assert "'t_finall'" in msg and "did you mean 't-final'" in msg


@pytest.mark.parametrize("text, key, expected", [
    ('mode = "fast"\nt_final = "3"\n', "t_final", "must be a number"),
    ('mode = "fast"\nlinks = 3.5\n', "links", "must be an integer"),
    ('mode = "fast"\nlinks = true\n', "links", "must be an integer"),
    ('mode = "fastest"\n', "mode", "must be one of 'fast', 'careful'"),
    ('mode = "fast"\nwindow = [1.0]\n', "window", "list of 2 values"),
    ('mode = "fast"\nwindow = [1.0, "b"]\n', "window[1]", "must be a number"),
    ('mode = "fast"\nno_plot = 1\n', "no_plot", "true or false"),
    ('mode = "fast"\npair = ["1-2"]\n', "pair[0]", "of the form A:B"),
    ('mode = "fast"\n[out]\nx = 1\n', "out", "is a table"),
])
def test_wrong_type_names_the_key_and_the_expected_type(tmp_path, text, key, expected):
    with pytest.raises(ConfigError) as err:
        load_config(_write(tmp_path, text), _toy_parser(), "toy")
    assert f"'{key}'" in str(err.value) and expected in str(err.value)


def test_values_are_converted_like_the_command_line(tmp_path):
    path = _write(tmp_path, 'mode = "careful"\nt-final = 3\nwindow = [1, 2]\n'
                            'pair = ["1:2", "3:4"]\nno-plot = true\n')
    ns, res = parse_command(_toy_parser(), "toy", ["--config", str(path)])
    assert ns.mode == "careful" and ns.t_final == 3.0 and isinstance(ns.t_final, float)
    assert ns.window == [1.0, 2.0] and ns.pair == [(1, 2), (3, 4)] and ns.plot is False
    assert res["settings"]["pair"] == ["1:2", "3:4"]      # written as the file gave them
    assert res["settings"]["no-plot"] is True


def test_command_line_overrides_the_file_and_the_file_overrides_defaults(tmp_path):
    path = _write(tmp_path, 'mode = "careful"\nt_final = 3.0\npair = ["1:2"]\n')
    ns, res = parse_command(_toy_parser(), "toy",
                            ["--config", str(path), "--t-final", "7", "--pair", "5:6"])
    assert ns.t_final == 7.0                 # command line wins
    assert ns.pair == [(5, 6)]               # a repeatable option is replaced, not extended
    assert ns.mode == "careful"              # from the file (and no longer required)
    assert ns.links == 10 and ns.plot is True          # defaults
    s = res["settings"]
    assert (s["t-final"], s["pair"], s["mode"], s["links"]) == (7.0, ["5:6"], "careful", 10)


def test_required_option_still_required_without_file():
    with pytest.raises(SystemExit):
        parse_command(_toy_parser(), "toy", [])


def test_every_command_accepts_config():
    sub = build_parser()._snakeocp_sub
    assert set(COMMANDS) <= set(sub.choices)
    for name, p in sub.choices.items():
        assert any("--config" in a.option_strings for a in p._actions), name


def test_command_key_must_match(tmp_path, capsys):
    path = _write(tmp_path, 'command = "reproduce"\nmodel = "complex"\n')
    assert main(["simulate", "--config", str(path)]) == 2
    assert "'command'" in capsys.readouterr().err


def test_simulate_from_a_file_writes_rerunnable_settings(tmp_path, capsys):
    out = tmp_path / "run.csv"
    path = _write(tmp_path, f'model = "complex"\nscenario = "fig5"\nt_final = 4.0\n'
                            f'rtol = 1e-6\natol = 1e-6\nout = "{out}"\njson = true\n')
    assert main(["simulate", "--config", str(path), "--t-final", "3"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["final_time"] == pytest.approx(3.0)
    settings_file = tmp_path / "run.csv.settings.toml"
    saved = tomllib.loads(settings_file.read_text())
    assert saved["command"] == "simulate" and saved["t-final"] == 3.0
    assert saved["model"] == "complex" and saved["scenario"] == "fig5"
    # rerunning from the written settings reproduces the result
    out.unlink()
    assert main(["simulate", "--config", str(settings_file)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["final_position"] == pytest.approx(first["final_position"], rel=1e-9)
    assert again["mean_forward_velocity"] == pytest.approx(first["mean_forward_velocity"])


def test_bad_file_exits_with_status_2_naming_the_key(tmp_path, capsys):
    path = _write(tmp_path, 'model = "complex"\ndt = "fast"\n')
    assert main(["simulate", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "snakeocp simulate: error" in err and "'dt'" in err and "number" in err


def test_example_scenario_files_are_valid():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "scenarios"
    files = sorted(folder.glob("*.toml"))
    assert files, "scenarios/ holds example files"
    sub = build_parser()._snakeocp_sub
    for f in files:
        cmd = tomllib.loads(f.read_text())["command"]
        if cmd not in sub.choices:
            continue                         # a command that is not built yet
        load_config(f, sub.choices[cmd], cmd)


def test_settings_go_beside_every_written_result_and_not_beside_inputs(tmp_path):
    from snakeocp.cli._config import write_settings

    p = argparse.ArgumentParser(prog="snakeocp toy")
    p.add_argument("--params")
    p.add_argument("--out")
    p.add_argument("--plot", action="append", metavar="METRIC=FILE")
    p.add_argument("--folder", dest="out_dir")
    p.add_argument("--rtol", type=float, default=1e-8)
    inp = tmp_path / "coeffs.toml"
    inp.write_text("c_t = 1\n")
    res, fig, folder = tmp_path / "res.jsonl", tmp_path / "speed.png", tmp_path / "run"
    ns, resolved = parse_command(p, "toy", ["--params", str(inp), "--out", str(res),
                                            "--plot", f"speed={fig}", "--folder", str(folder),
                                            "--rtol", "1e-6"])
    res.write_text("{}\n")                     # what the command would write
    fig.write_bytes(b"png")
    folder.mkdir()
    written = set(write_settings(ns, resolved, []))
    assert written == {tmp_path / "res.jsonl.settings.toml",
                       tmp_path / "speed.png.settings.toml", folder / "settings.toml"}
    saved = tomllib.loads((folder / "settings.toml").read_text())
    assert saved["rtol"] == 1e-6 and saved["params"] == str(inp)
    assert saved["plot"] == [f"speed={fig}"]
    assert not (tmp_path / "coeffs.toml.settings.toml").exists()


def test_keys_match_with_dashes_or_underscores_whatever_the_option_spelling(tmp_path):
    p = argparse.ArgumentParser(prog="snakeocp toy")
    p.add_argument("--out_dir")
    p.add_argument("--max-iter", type=int)
    path = _write(tmp_path, 'out-dir = "x"\nmax_iter = 3\n')
    values, raw = load_config(path, p, "toy")
    assert values == {"out_dir": "x", "max_iter": 3}
    assert set(raw) == {"out_dir", "max-iter"}          # written back as the option is spelt
