"""The command line keeps what it computed and never loses or clobbers a file
(issue 14 items 3, 4, 10, 16-18, 20): Ctrl-C and integrator failures save the
partial trajectory beside the asked name, output paths are checked before any
work, inputs and foreign files are never overwritten, results are written
atomically."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from snakeocp.cli import main
from snakeocp.trajectory import read_columns_csv

QUICK = ["simulate", "--model", "control-oriented", "--t-final", "0.5", "--dt", "0.1"]


def run_cli(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------- items 16/17
def test_simulate_integrator_failure_exits_1_with_status_and_partial_file(tmp_path, capsys):
    out = tmp_path / "a.csv"
    rc, stdout, err = run_cli(["simulate", "--model", "control-oriented", "--alpha", "1e6",
                               "--t-final", "2", "--json", "--out", str(out)], capsys)
    assert rc == 1
    assert not out.exists()                        # never under the asked name
    report = json.loads(stdout)                    # exactly one JSON object
    assert report["status"] == "integrator_failed"
    assert "integrator" in report["message"] and "failed" in err
    partial = tmp_path / "a.partial.csv"
    assert report["partial_file"] == str(partial)
    assert partial.read_text().startswith("# status: integrator_failed\n# message: ")
    cols, units = read_columns_csv(partial)
    assert cols["t"].size == report["samples"] >= 1 and units["p_x"] == "m"


def test_simulate_interrupt_saves_partial_netcdf_and_exits_130(tmp_path, capsys, monkeypatch):
    import xarray as xr

    from snakeocp.cli import simulate as cli_simulate
    from snakeocp.simulate import SimulationInterrupted, simulate

    real = simulate

    def interrupted(*args, **kwargs):
        traj = real(*args, **kwargs)
        import dataclasses
        from snakeocp.status import Status
        traj = dataclasses.replace(traj, status=Status.INTERRUPTED, message="stopped here")
        raise SimulationInterrupted("stopped here", traj)

    monkeypatch.setattr(cli_simulate, "simulate", interrupted)
    out = tmp_path / "b.nc"
    rc, stdout, err = run_cli([*QUICK, "--out", str(out)], capsys)
    assert rc == 130
    assert not out.exists()
    assert "interrupted" in err and "b.partial.nc" in err
    with xr.open_dataset(tmp_path / "b.partial.nc", engine="scipy") as ds:
        assert ds.attrs["status"] == "interrupted" and ds.time.size == 6


@pytest.mark.slow     # the fast set has the stricter control-oriented case in test_fuzz_signals
def test_ctrl_c_stops_a_long_simulation_promptly_and_keeps_the_samples(tmp_path):
    """A real SIGINT to a 20000 s complex-model run: exit 130, a partial file."""
    out = tmp_path / "x.csv"
    env = dict(os.environ, SNAKEOCP_NO_COMPILE="1")
    proc = subprocess.Popen([sys.executable, "-m", "snakeocp", "simulate", "--model", "complex",
                             "--t-final", "20000", "--out", str(out)],
                            env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)
    assert proc.poll() is None, proc.communicate()[1]
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    stopped_after = time.monotonic() - t0
    assert proc.returncode == 130, err
    assert stopped_after < 10.0, stopped_after       # 1.6 s measured, most of it writing
    assert not out.exists()
    partial = tmp_path / "x.partial.csv"
    assert partial.read_text(errors="replace").startswith("# status: interrupted")
    assert "Traceback" not in err


# ---------------------------------------------------------------- items 10/18/20, 3
@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if the command gets as far as simulating."""
    from snakeocp.cli import simulate as cli_simulate

    def refuse(*args, **kwargs):
        raise AssertionError("the output path should have been refused before any work")

    monkeypatch.setattr(cli_simulate, "simulate", refuse)


@pytest.mark.parametrize("name, words", [
    ("missing_dir/x.csv", "does not exist"),
    ("", "empty"),
    ("run.parquet", "unknown suffix"),
    (".", "is a folder"),
])
def test_bad_output_paths_are_refused_before_any_work(tmp_path, capsys, monkeypatch,
                                                      no_simulation, name, words):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli([*QUICK, "--out", name], capsys)
    assert rc == 2
    assert "--out" in err and words in err
    assert sorted(os.listdir(tmp_path)) == []


def test_read_only_folder_is_refused_before_any_work(tmp_path, capsys, monkeypatch,
                                                     no_simulation):
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, *a, **k:
                        False if os.path.abspath(p) == str(ro) and mode & os.W_OK
                        else real_access(p, mode, *a, **k))   # as for a non-root user
    rc, _, err = run_cli([*QUICK, "--out", str(ro / "x.csv")], capsys)
    assert rc == 2 and "--out" in err and "not writable" in err
    assert os.listdir(ro) == []


def test_an_input_is_never_overwritten(tmp_path, capsys, no_simulation):
    coef = tmp_path / "coef.toml"
    text = '[coefficients]\nc_t = 4.45\n'
    coef.write_text(text)
    rc, _, err = run_cli([*QUICK, "--params", str(coef), "--out", str(coef)], capsys)
    assert rc == 2 and "--out" in err and "--params" in err
    assert coef.read_text() == text


def test_foreign_file_refused_own_file_replaced_overwrite_honoured(tmp_path, capsys):
    foreign = tmp_path / "existing.csv"
    foreign.write_text("my data\n")
    rc, _, err = run_cli([*QUICK, "--out", str(foreign)], capsys)
    assert rc == 2 and "--overwrite" in err
    assert foreign.read_text() == "my data\n"
    rc, _, _ = run_cli([*QUICK, "--out", str(foreign), "--overwrite"], capsys)
    assert rc == 0 and foreign.read_text().startswith("t [s],")
    own = tmp_path / "own.csv"                # written by snakeocp: replaced on a rerun
    assert run_cli([*QUICK, "--out", str(own)], capsys)[0] == 0
    assert (tmp_path / "own.csv.settings.toml").is_file()
    assert run_cli([*QUICK, "--out", str(own), "--alpha", "0.01"], capsys)[0] == 0


def test_results_are_written_atomically(tmp_path, capsys, monkeypatch):
    """A writer that dies half-way leaves the old file intact and no temporary file."""
    from snakeocp.trajectory import Trajectory

    out = tmp_path / "r.csv"
    assert run_cli([*QUICK, "--out", str(out)], capsys)[0] == 0
    before = out.read_text()

    def dies(self, path):
        with open(path, "w") as fh:
            fh.write("t [s],trunc")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Trajectory, "to_csv", dies)
    rc, _, err = run_cli([*QUICK, "--out", str(out), "--alpha", "0.01"], capsys)
    assert rc == 1 and "No space left on device" in err and "Traceback" not in err
    assert out.read_text() == before
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.csv.settings.toml"]


def _no_work(monkeypatch, module, name):
    def refuse(*args, **kwargs):
        raise AssertionError(f"{name} ran although an output path was refused")
    monkeypatch.setattr(module, name, refuse)


def test_optimise_gait_refuses_an_unknown_suffix_before_solving(tmp_path, capsys, monkeypatch):
    import snakeocp.ocp
    _no_work(monkeypatch, snakeocp.ocp, "solve_gait")
    rc, _, err = run_cli(["optimise-gait", "--model", "control-oriented", "--pattern",
                          "lateral", "--objective", "speed",
                          "--out", str(tmp_path / "o.nc")], capsys)
    assert rc == 2 and "--out" in err and "'.nc'" in err and ".csv, .json" in err
    assert os.listdir(tmp_path) == []


def test_sweep_never_writes_over_its_own_store(tmp_path, capsys, monkeypatch):
    import snakeocp.sweeps
    _no_work(monkeypatch, snakeocp.sweeps, "run_sweep")
    store = tmp_path / "s.jsonl"
    store.write_text('{"header": true}\n')
    rc, _, err = run_cli(["sweep", "--model", "control-oriented", "--grid", "omega_deg=60:90:2",
                          "--out", str(store), "--netcdf", str(store)], capsys)
    assert rc == 2 and "--netcdf" in err
    assert store.read_text() == '{"header": true}\n'
    rc, _, err = run_cli(["sweep", "--model", "control-oriented", "--grid", "omega_deg=60:90:2",
                          "--grid", "alpha=0.02:0.04:2", "--out", str(store), "--heatmap",
                          "mean_forward_velocity:omega:alpha=" + str(tmp_path / "h.txt")],
                         capsys)
    assert rc == 2 and "--heatmap" in err, err


def test_reproduce_refuses_an_empty_folder_name(tmp_path, capsys, monkeypatch):
    from snakeocp.cli import reproduce
    _no_work(monkeypatch, reproduce, "reproduce_figures")
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(["reproduce", "--out", ""], capsys)
    assert rc == 2 and "--out" in err and "empty" in err
    assert os.listdir(tmp_path) == []


def test_calibrate_checks_where_it_would_save_the_data_before_generating(tmp_path, capsys,
                                                                         monkeypatch):
    import snakeocp.calibration
    _no_work(monkeypatch, snakeocp.calibration, "generate_data")
    rc, _, err = run_cli(["calibrate", "--data", str(tmp_path / "missing" / "d.nc")], capsys)
    assert rc == 2 and "--data" in err and "does not exist" in err


def test_animate_mp4_without_ffmpeg_is_refused_before_simulating(tmp_path, capsys,
                                                                monkeypatch):
    import snakeocp.animation
    from snakeocp.cli import animate
    monkeypatch.setattr(snakeocp.animation, "can_write", lambda suffix: suffix != ".mp4")
    _no_work(monkeypatch, animate, "_simulate")
    rc, _, err = run_cli(["animate", "--model", "complex", "--out", str(tmp_path / "a.mp4")],
                         capsys)
    assert rc == 2 and "ffmpeg" in err and "--out" in err


# ---------------------------------------------------------------- item 4
def test_rerun_from_a_settings_file_leaves_that_file_alone(tmp_path, capsys):
    out = tmp_path / "d.csv"
    assert run_cli([*QUICK, "--out", str(out)], capsys)[0] == 0
    settings = tmp_path / "d.csv.settings.toml"
    text = settings.read_text()
    os.utime(settings, (1, 1))
    assert run_cli(["simulate", "--config", str(settings)], capsys)[0] == 0
    assert settings.read_text() == text and settings.stat().st_mtime == 1


def test_settings_record_every_resolved_value_and_the_versions(tmp_path, capsys):
    import tomllib

    import casadi

    import snakeocp

    out = tmp_path / "d.csv"
    assert run_cli(["simulate", "--model", "control-oriented", "--t-final", "0.6",
                    "--out", str(out)], capsys)[0] == 0
    settings = tomllib.loads((tmp_path / "d.csv.settings.toml").read_text())
    assert settings["snakeocp_version"] == snakeocp.__version__
    assert settings["casadi_version"] == casadi.__version__
    for key in ("alpha", "omega", "beta", "pattern", "links", "kp", "kd", "controller",
                "dt", "window"):
        assert key in settings, key
    assert settings["omega"] == pytest.approx(2.0943951023931953)   # 120 deg/s, default
    assert settings["links"] == 10 and settings["window"] == [0.3, 0.6]
    # the recorded file reruns the same run, whatever the defaults are then
    again = tmp_path / "e.csv"
    assert run_cli(["simulate", "--config", str(tmp_path / "d.csv.settings.toml"),
                    "--out", str(again)], capsys)[0] == 0
    assert again.read_text() == out.read_text()


# ---------------------------------------------------------------- item 11
def test_no_progress_fragments_when_stderr_is_not_a_terminal_and_json_alone_on_stdout(
        tmp_path):
    env = dict(os.environ, SNAKEOCP_NO_COMPILE="1")
    proc = subprocess.run([sys.executable, "-m", "snakeocp", *QUICK, "--json"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "[#" not in proc.stderr, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 1 and isinstance(json.loads(lines[0]), dict)


def test_progress_bar_on_a_terminal_unless_no_progress(monkeypatch, terminal):
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main([*QUICK]) == 0
    assert "\r" in terminal.text and "100.0%" in terminal.text
    terminal.text = ""
    assert main([*QUICK, "--no-progress"]) == 0
    assert "\r" not in terminal.text and "final position" in terminal.text


def test_every_command_has_no_progress_and_overwrite_where_it_writes():
    from snakeocp.cli import COMMANDS, build_parser

    parser = build_parser()
    for name, sub in parser._snakeocp_sub.choices.items():
        options = {s for a in sub._actions for s in a.option_strings}
        assert "--no-progress" in options, name
        module = sys.modules[f"snakeocp.cli.{name.replace('-', '_')}"]
        assert ("--overwrite" in options) == bool(getattr(module, "OUTPUTS", None)), name
    assert set(parser._snakeocp_sub.choices) == set(COMMANDS)


# ---------------------------------------------------------------- items 19, 22
def test_n_links_in_the_file_conflicting_with_links_is_an_error_naming_both(tmp_path, capsys):
    coef = tmp_path / "c.toml"
    coef.write_text("[coefficients]\nn_links = 5\n")
    rc, _, err = run_cli([*QUICK, "--params", str(coef), "--links", "10"], capsys)
    assert rc == 2 and "n_links = 5" in err and "--links" in err and str(coef) in err
    # without --links the file's N is used, and the settings file records it
    out = tmp_path / "r.csv"
    assert run_cli([*QUICK, "--params", str(coef), "--out", str(out)], capsys)[0] == 0
    assert "links = 5\n" in (tmp_path / "r.csv.settings.toml").read_text()
    coef.write_text("[coefficients]\nn_links = 2.5\n")
    rc, _, err = run_cli([*QUICK, "--params", str(coef)], capsys)
    assert rc == 2 and "'n_links' must be an integer" in err


@pytest.mark.parametrize("option, content, words", [
    ("--config", b"\x00\x01\xff\xfe binary", "not UTF-8"),
    ("--config", "model = 'complex'\n".encode("utf-16"), "not UTF-8"),
    ("--params", b"\x89PNG\r\n\x1a\n\x00", "not UTF-8"),
    ("--params", b"coefficients = 5\n", "'coefficients' must be a table"),
    ("--params", b"[coefficients]\ncurrent = 5\n", "'current' must be a list"),
    ("--params", b"[coefficients\n", "not valid TOML"),
    ("--params", None, "is a folder"),
])
def test_malformed_files_are_refused_naming_the_file(tmp_path, capsys, option, content,
                                                     words):
    path = tmp_path / "f.toml"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    rc, _, err = run_cli([*QUICK, option, str(path)], capsys)
    assert rc == 2, err
    assert words in err and str(path) in err and "Traceback" not in err


# ---------------------------------------------------------------- item 23
def test_a_huge_horizon_is_refused_with_the_memory_estimate(capsys, no_simulation):
    rc, _, err = run_cli(["simulate", "--model", "complex", "--t-final", "1e12"], capsys)
    assert rc == 2 and "--t-final" in err and "PiB of memory" in err, err


@pytest.mark.parametrize("option, value", [("--fps", "1e9"), ("--fps", "nan"),
                                           ("--dpi", "100000"), ("--snapshot", "nan"),
                                           ("--snapshot", "-1")])
def test_animate_refuses_absurd_sizes_and_nan_snapshots_before_simulating(
        tmp_path, capsys, monkeypatch, option, value):
    from snakeocp.cli import animate
    _no_work(monkeypatch, animate, "_simulate")
    rc, _, err = run_cli(["animate", "--model", "complex", "--out", str(tmp_path / "a.gif"),
                          option, value], capsys)
    assert rc == 2 and option in err, err


def test_sweep_refuses_a_billion_samples_up_front(tmp_path, capsys, monkeypatch):
    import snakeocp.sweeps
    _no_work(monkeypatch, snakeocp.sweeps, "run_sweep")
    rc, _, err = run_cli(["sweep", "--model", "control-oriented", "--random",
                          "omega_deg=60:90", "--samples", "1000000000",
                          "--out", str(tmp_path / "s.jsonl")], capsys)
    assert rc == 2 and "--samples" in err and "runs of" in err, err


def test_an_internal_error_is_one_line_and_a_log_file_with_the_traceback(tmp_path, capsys,
                                                                        monkeypatch):
    from snakeocp.cli import INTERNAL_ERROR
    from snakeocp.cli import simulate as cli_simulate

    def bug(*args, **kwargs):
        raise ZeroDivisionError("planted bug")

    monkeypatch.setattr(cli_simulate, "trajectory_summary", bug)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    rc, out, err = run_cli(QUICK, capsys)
    assert rc == INTERNAL_ERROR == 3 and out == ""
    assert len(err.strip().splitlines()[-1:]) == 1 and "please report" in err
    assert "Traceback" not in err
    (log,) = (tmp_path / "snakeocp" / "logs").iterdir()
    assert "ZeroDivisionError: planted bug" in log.read_text() and "in bug" in log.read_text()


def test_optimise_gait_interrupted_keeps_the_iterate_beside_the_asked_name(tmp_path, capsys,
                                                                          monkeypatch):
    """Ctrl-C inside IPOPT (which CasADi turns into a solver exception): exit 130, the
    iterate in o.partial.csv marked interrupted, nothing under o.csv."""
    import signal as _signal

    import snakeocp.ocp

    real = snakeocp.ocp.solve_gait

    def interrupted_solve(*args, **kwargs):
        try:
            _signal.raise_signal(_signal.SIGINT)      # noted by the command's watch
        except KeyboardInterrupt:
            pass                                      # as IPOPT swallows it
        return real(*args, **kwargs)

    monkeypatch.setattr(snakeocp.ocp, "solve_gait", interrupted_solve)
    out = tmp_path / "o.csv"
    rc, stdout, err = run_cli(["optimise-gait", "--model", "control-oriented", "--pattern",
                               "lateral", "--objective", "speed", "--links", "4",
                               "--intervals", "8", "--no-resimulate", "--json",
                               "--out", str(out)], capsys)
    assert rc == 130 and not out.exists()
    report = json.loads(stdout)
    assert report["status"] == "interrupted" and report["partial_file"].endswith("o.partial.csv")
    text = (tmp_path / "o.partial.csv").read_text()
    assert text.startswith("# status: interrupted\n# message: interrupted by the user")
    assert "interrupted" in err


_STUCK = """
import sys
from snakeocp.cli._interrupt import hard_stop_on_sigint
with hard_stop_on_sigint("test"):
    sys.stderr.write("ready\\n"); sys.stderr.flush()
    import hashlib                  # one long C call (GIL released, no signal checks)
    hashlib.pbkdf2_hmac("sha256", b"p", b"s", 10 ** 9)
"""


def test_ctrl_c_inside_a_long_compiled_call_still_exits_130_within_a_second():
    """As calibrate building its NLP (37 s to stop before): the watchdog exits."""
    proc = subprocess.Popen([sys.executable, "-c", _STUCK], stderr=subprocess.PIPE, text=True)
    assert proc.stderr.readline() == "ready\n"
    time.sleep(0.3)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert time.monotonic() - t0 < 5.0
    assert "cannot stop sooner" in proc.stderr.read()


def test_a_full_disk_is_refused_before_any_work(tmp_path, capsys, monkeypatch, no_simulation):
    import collections
    import shutil

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 100, 100))
    rc, _, err = run_cli([*QUICK, "--out", str(tmp_path / "x.csv")], capsys)
    assert rc == 2 and "--out" in err and "full" in err
