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


# ------------------------------------------------- calibrate: an existing --data file
@pytest.fixture(scope="module")
def small_named_data(tmp_path_factory):
    """Short runs (N = 4, 8 samples a period) named as the 'small' gait set."""
    import math

    from snakeocp.calibration import GaitSpec, gait_set, generate_data

    kw = dict(periods=4, turns=((2, 3, 1 / 6),), velocity_window=(1.0, 2.0))
    specs = [GaitSpec(g.name, g.pattern, math.radians(20), role=g.role, **kw)
             for g in gait_set("small")]
    data = generate_data(specs, n_links=4, samples_per_period=8)
    return data.to_netcdf(tmp_path_factory.mktemp("cal") / "small.nc")


@pytest.mark.parametrize("option, named", [(["--links", "6"], "--links 6"),
                                           (["--samples-per-period", "16"],
                                            "--samples-per-period 16"),
                                           (["--gait-set", "default"], "--gait-set default")])
def test_calibrate_refuses_options_its_data_contradict(small_named_data, tmp_path, capsys,
                                                        option, named):
    """With an existing --data file, --links, --samples-per-period and --gait-set were
    ignored without a word (and the settings file recorded them as if they had run):
    now a contradiction is refused with exit 2, naming the option and the data's value."""
    out = tmp_path / "c.toml"
    assert main(["calibrate", "--data", str(small_named_data), "--out", str(out), "--json",
                 *option]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    line = captured.err.strip().splitlines()[-1]
    assert named in line and "the data in" in line, line
    assert not out.exists()


def test_calibrate_records_what_its_data_set(small_named_data, tmp_path, capsys):
    """Left out, N, the sampling and the gait set are the data's, and the settings file
    says so (it said links = 10, samples-per-period = 16, gait-set = "default")."""
    out = tmp_path / "c.toml"
    rc = main(["calibrate", "--data", str(small_named_data), "--out", str(out), "--json",
               "--no-identifiability", "--max-iter", "30"])
    res = json.loads(capsys.readouterr().out)
    assert rc == (0 if res["success"] else 1)
    written = out if res["success"] else tmp_path / "c.partial.toml"
    settings = written.with_name(written.name + ".settings.toml").read_text()
    for line in ("links = 4", "samples-per-period = 8", 'gait-set = "small"'):
        assert line in settings.splitlines(), line


# ------------------------------------------------------ two outputs, one file name
@pytest.mark.parametrize("second", [["--heatmap", "mean_forward_velocity:alpha:omega={}"],
                                    ["--pareto", "{}"]])
def test_two_outputs_may_not_name_one_file(tmp_path, capsys, second):
    """Two heat maps (or a heat map and the Pareto plot) named alike: the second
    replaced the first, a result of the same run lost; now refused before the run."""
    png = tmp_path / "f.png"
    out = tmp_path / "s.jsonl"
    rc = main(["sweep", "--model", "control-oriented", "--grid", "alpha=0.03,0.05",
               "--grid", "omega=1,2", "--periods", "3", "--average-periods", "2",
               "--workers", "1", "--out", str(out),
               "--heatmap", f"mean_power:alpha:omega={png}",
               *[a.format(tmp_path / "." / "f.png") for a in second]])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "also named by --heatmap" in err.strip().splitlines()[-1], err
    assert list(tmp_path.iterdir()) == []


# ------------------------------- a rerun from a result's settings file, changed
def test_a_changed_rerun_may_not_replace_the_result_of_its_settings_file(tmp_path, capsys):
    """``--config a.csv.settings.toml`` with a setting changed on the command line used
    to replace a.csv and leave the settings file (an input, never rewritten) beside it
    describing the run before; now refused. A rerun as recorded (or changing only how
    it reports) still replaces it; another --out takes the change."""
    out = tmp_path / "a.csv"
    base = ["simulate", "--model", "control-oriented", "--t-final", "1", "--dt", "0.1"]
    assert main(base + ["--out", str(out)]) == 0
    settings = out.with_name("a.csv.settings.toml")
    before = (out.read_bytes(), settings.read_bytes())
    capsys.readouterr()
    rc = main(["simulate", "--config", str(settings), "--t-final", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert "--out" in line and "--t-final" in line and "--config" in line, line
    assert (out.read_bytes(), settings.read_bytes()) == before
    assert main(["simulate", "--config", str(settings), "--json", "--no-progress"]) == 0
    assert settings.read_bytes() == before[1]
    other = tmp_path / "b.csv"
    assert main(["simulate", "--config", str(settings), "--t-final", "2",
                 "--out", str(other)]) == 0
    assert 't-final = 2.0' in other.with_name("b.csv.settings.toml").read_text()


# ------------------------------------------------ reproduce into a folder in use
def test_reproduce_keeps_files_it_did_not_write(tmp_path, capsys):
    """``reproduce --out DIR`` replaced a summary.json (or fig5.png, ...) that snakeocp
    had not written there; now refused as a file output is (exit 2 before the run),
    unless --overwrite."""
    mine = tmp_path / "summary.json"
    mine.write_text("my notes\n")
    assert main(["reproduce", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--overwrite" in err.strip().splitlines()[-1], err
    assert mine.read_text() == "my notes\n" and sorted(tmp_path.iterdir()) == [mine]


# ---------------------------------------------- follow-path: a failure in words
def test_follow_path_says_why_its_integrator_failed(capsys):
    """An integral gain far too large (sigma = 1e9 m/s) stops IDAS at the start: the
    message said '.../idas_interface.cpp:620: IDACalcIC returned "IDA_CONV_FAIL".
    Consult IDAS documentation.'; now the reason in words, as simulate's."""
    rc = main(["follow-path", "--model", "control-oriented", "--guidance", "ilos",
               "--sigma", "1e9", "--t-final", "5", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1 and out["status"] != "success"
    assert ".cpp" not in out["message"] and "Consult" not in out["message"], out["message"]
    assert "the Newton iteration of the implicit solver failed" in out["message"]


def test_stability_says_why_its_integrator_failed(capsys):
    """A gait of 0.001 deg/s (a period of 100 h) stops IDAS in the shooting: the
    message was CasADi's file and line; now the reason in words."""
    rc = main(["stability", "--model", "complex", "--pattern", "eel", "--omega-deg",
               "0.001", "--json"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert rc == 1
    # a failed run (exit 1), in the words main uses for one, not a refused input's
    assert captured.err.strip().splitlines()[-1].startswith(
        "snakeocp stability: the run failed: the integrator failed during shooting")
    assert ".cpp" not in out["message"] and "Consult" not in out["message"], out["message"]
    # status and message apart, as every other command writes them
    assert out["status"] == "integrator_failed"
    assert out["message"].startswith("the integrator failed during shooting: the ")


# ------------------------------------------- refusals in the options' own words
@pytest.mark.parametrize("argv, named", [
    (["optimise-gait", "--model", "control-oriented", "--pattern", "lateral", "--objective",
      "speed", "--omega-min", "3", "--omega-max", "1"], "--omega-min and --omega-max"),
    (["optimise-gait", "--model", "complex", "--pattern", "lateral", "--objective",
      "power"], "needs --speed"),
    (["mpc", "--max-iter", "0"], "--max-iter must be")])
def test_refusals_name_the_option(argv, named, capsys):
    """These were refused in the API's words (frequency_bounds, 'needs speed',
    max_iter), which name no option the user typed."""
    assert main(argv) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert named in line, line


# ------------------------------------------------ cache clear in a folder in use
def test_cache_clear_removes_only_cache_entries(tmp_path, monkeypatch, capsys):
    """With SNAKEOCP_CACHE_DIR set to a folder that holds other files, 'cache clear'
    deleted every .so and .json there (a user's results, libraries); now only the
    cache's own entries, NAME-<32 hex digits>.<suffix>."""
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path))
    mine = [tmp_path / n for n in ("results.json", "mylib.so", "notes.txt", "run-1.json")]
    for p in mine:
        p.write_text("mine\n")
    entry = [tmp_path / f"step-{'0123456789abcdef' * 2}{s}" for s in (".so", ".json", ".lock")]
    for p in entry:
        p.write_text("cache\n")
    assert main(["cache", "clear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["removed_files"] == 3
    assert sorted(tmp_path.iterdir()) == sorted(mine)


# ------------------------------------------------- a schedule file's envelope
def test_a_schedule_file_with_a_reversed_envelope_is_refused(tmp_path, capsys):
    """An envelope [30, 8] deg (hand-edited) was taken: nothing was then ever
    outside it. Now the file is refused, naming the table and the key."""
    from snakeocp.calibration.schedule import Schedule

    text = Schedule.constant().save(tmp_path / "s.toml").read_text()
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("alpha_deg = [8.0, 30.0]"))
    lines[i] = "alpha_deg = [30.0, 8.0]"
    (tmp_path / "bad.toml").write_text("\n".join(lines) + "\n")
    assert main(["simulate", "--model", "control-oriented", "--params",
                 str(tmp_path / "bad.toml"), "--alpha-deg", "20", "--t-final", "1"]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "[envelope.lateral] alpha_deg" in line and "[30.0, 8.0]" in line, line


# ------------------------------------------- calibrate: the schedule's designs
@pytest.mark.parametrize("option", [["--train-seed", "-1"], ["--heldout-seed", "-3"],
                                    ["--heldout-interior", "-3"],
                                    ["--heldout-interior", "1000000"],
                                    ["--train-sobol", "1048576"]])
def test_calibrate_design_options_are_bounded(option, capsys):
    """Negative seeds and sizes were refused in numpy's words ('expected non-negative
    integer', 'negative dimensions are not allowed'), naming no option; a design of
    2 million held-out gaits was started (each a 120 s complex-model run) and 2^20
    Sobol gaits per pattern hung silently. Now refused at once, naming the option
    and its range."""
    assert main(["calibrate", *option, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    line = captured.err.strip().splitlines()[-1]
    assert f"{option[0]} must be an integer in [" in line and option[1] in line, line


# ------------------------------------------------- sweep: a point's run length
def test_sweep_refuses_a_point_too_long_to_hold(tmp_path, capsys):
    """--periods 1e7 (4e8 samples per point, held in memory) started and ran until
    the memory ran out; now refused before the sweep, naming both options."""
    from snakeocp.sweeps import SweepSpec

    with pytest.raises(ValueError, match="samples per point"):
        SweepSpec(model="control-oriented", grid={"alpha": [0.03]}, periods=1e7)
    out = tmp_path / "s.jsonl"
    assert main(["sweep", "--model", "control-oriented", "--grid", "alpha=0.03",
                 "--periods", "1e7", "--workers", "1", "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "periods * samples_per_period" in line, line
    assert not out.exists()


def test_offset_and_offset_deg_together_are_refused(tmp_path, capsys):
    """With a gait schedule, --offset-deg was used and --offset dropped without a word."""
    from snakeocp.calibration.schedule import Schedule

    path = Schedule.constant().save(tmp_path / "s.toml")
    assert main(["simulate", "--model", "control-oriented", "--params", str(path),
                 "--alpha-deg", "20", "--offset-deg", "0:5:3", "--offset", "0:5:0.01",
                 "--t-final", "6"]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--offset" in line and "--offset-deg" in line and "not both" in line, line


# ------------------------------------------- a value in radians and in degrees
@pytest.mark.parametrize("argv", [
    ["simulate", "--model", "complex", "--omega", "2", "--omega-deg", "100"],
    ["simulate", "--model", "complex", "--beta", "0.5", "--beta-deg", "30"],
    ["sweep", "--model", "complex", "--grid", "alpha=0.3", "--set", "omega=1",
     "--set", "omega_deg=60", "--out", "unused.jsonl"]])
def test_a_value_given_twice_is_refused(argv, capsys, tmp_path, monkeypatch):
    """simulate took --omega-deg over --omega (and --beta-deg over --beta), sweep's
    later --set over the earlier one, without a word."""
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--t-final", "1"] if argv[0] == "simulate" else argv) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "not both" in line or "given twice" in line, line
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------- sweep: local worker count
def test_sweep_refuses_more_workers_than_the_machine_holds(tmp_path, monkeypatch, capsys):
    """--workers 1000 started 1000 Python processes with CasADi (about 200 MB each)
    on a 2-core machine; now at most 4 per core, refused before the sweep."""
    import os

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    out = tmp_path / "s.jsonl"
    assert main(["sweep", "--model", "control-oriented", "--grid", "alpha=0.03,0.05",
                 "--workers", "9", "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "workers must be at most 8" in line and "got 9" in line, line
    assert not out.exists()


# ------------------------------------------------ mpc: options of the other run
@pytest.mark.parametrize("argv, named", [
    (["--objective", "speed", "--path", "{path}"], "--path is for the path objective"),
    (["--plant-gradients", "oracle"], "--plant-gradients is an option of --decision gait"),
    (["--decision", "gait", "--objective", "speed", "--max-iter", "5"],
     "--max-iter is an option of --decision acceleration")])
def test_mpc_refuses_options_the_run_would_drop(argv, named, tmp_path, capsys):
    """A waypoint path under the speed objective, --plant-gradients for the
    acceleration MPC and --max-iter for the gait MPC ran without them and without a
    word; now refused (their defaults, which every settings file records, pass)."""
    path = tmp_path / "p.toml"
    path.write_text("waypoints = [[0, 0], [5, 0]]\n")
    argv = [a.format(path=path) for a in argv]
    assert main(["mpc", "--plant", "control-oriented", "--t-final", "3", *argv]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert named in line, line
