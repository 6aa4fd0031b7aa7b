"""Ctrl-C and kill -9 in simulate, optimise-gait, calibrate and sweep (issue 14
acceptance, with item 16): SIGINT stops the run at once, keeps what was computed
beside the asked name (its status inside) and exits 130; SIGKILL leaves no file
under the asked name and no truncated file; a sweep stopped either way resumes
to exactly the uninterrupted result.

Real processes, real signals; each waits for a line the command prints once the
work is under way, so a loaded machine delays the test, not its verdict.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest

ENV = dict(os.environ, SNAKEOCP_NO_COMPILE="1")


class _Run:
    """A command in a process whose stderr lines are read (with their arrival
    times) by a thread."""

    def __init__(self, argv, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "snakeocp", *argv], env=ENV,
                                     cwd=cwd, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue = queue.Queue()
        self.err: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.put((time.monotonic(), line))
        self.lines.put((time.monotonic(), None))

    def wait_for(self, words: str, timeout: float = 300.0) -> None:
        """Return once a stderr line contains ``words`` (the process still running)."""
        deadline = time.monotonic() + timeout
        while True:
            t, line = self.lines.get(timeout=max(deadline - time.monotonic(), 0.1))
            assert line is not None, "the command ended first:\n" + "".join(self.err)
            self.err.append(line)
            if words in line:
                return

    def wait_cpu(self, seconds: float, timeout: float = 300.0) -> None:
        """Return once the process has used ``seconds`` of CPU time (imports take
        about 1.5 s), whatever the load on the machine."""
        deadline = time.monotonic() + timeout
        tick = os.sysconf("SC_CLK_TCK")
        while True:
            assert self.proc.poll() is None, "the command ended first"
            with open(f"/proc/{self.proc.pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            if (int(fields[11]) + int(fields[12])) / tick >= seconds:
                return
            assert time.monotonic() < deadline, f"no {seconds} s of CPU in {timeout} s"
            time.sleep(0.05)

    def stop(self, sig, timeout: float = 60.0):
        """Send ``sig``; (exit status, seconds to the 'interrupted' line or to the exit,
        the rest of stderr, stdout)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        out = self.proc.stdout.read()
        self.proc.wait(timeout=timeout)
        said = None
        while True:
            t, line = self.lines.get(timeout=timeout)
            if line is None:
                break
            self.err.append(line)
            if said is None and "interrupted" in line:
                said = t - t0
        took = said if said is not None else time.monotonic() - t0
        return self.proc.returncode, took, "".join(self.err), out

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=60)


@pytest.fixture
def started(tmp_path):
    runs = []

    def start(argv):
        run = _Run(argv, tmp_path)
        runs.append(run)
        return run
    yield start
    for run in runs:
        run.kill()


def _no_temporary_files(folder):
    return [p.name for p in folder.iterdir() if ".tmp" in p.name] == []


# ---------------------------------------------------------------- simulate
def test_simulate_ctrl_c_keeps_the_partial_trajectory_and_exits_130_within_a_second(
        tmp_path, started):
    """The representative fast case: a 20000 s run, SIGINT once it integrates."""
    run = started(["simulate", "--model", "control-oriented", "--t-final", "20000",
                   "--dt", "10", "--out", "x.csv"])
    run.wait_cpu(2.5)
    rc, took, err, _ = run.stop(signal.SIGINT)
    assert rc == 130, err
    assert took < 1.0, took                 # SIGINT to 'interrupted' (partial file written)
    assert not (tmp_path / "x.csv").exists()
    partial = (tmp_path / "x.partial.csv").read_text()
    assert partial.startswith("# status: interrupted\n# message: interrupted by the user")
    assert len(partial.splitlines()) > 4    # the samples reached are kept
    assert "Traceback" not in err and _no_temporary_files(tmp_path)


@pytest.mark.slow
def test_simulate_kill_9_leaves_nothing_under_the_asked_name(tmp_path, started):
    run = started(["simulate", "--model", "control-oriented", "--t-final", "20000",
                   "--dt", "10", "--out", "x.csv"])
    run.wait_cpu(4.0)
    rc, _, _, _ = run.stop(signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# ---------------------------------------------------------------- optimise-gait
#: about 27 IPOPT iterations of 0.25 s after the first line (the solve outlasts the
#: signal's delivery; each iteration returns to Python well inside the watchdog's 1 s)
OPTIMISE = ["optimise-gait", "--model", "complex", "--pattern", "free", "--objective", "speed",
            "--links", "4", "--intervals", "120", "--no-resimulate", "--max-iter", "3000",
            "--tol", "1e-14"]


@pytest.mark.slow
def test_optimise_gait_ctrl_c_keeps_the_best_iterate_beside_the_asked_name(tmp_path, started):
    run = started([*OPTIMISE, "--json", "--out", "o.csv"])
    run.wait_for("IPOPT iteration 0")
    rc, took, err, out = run.stop(signal.SIGINT)
    assert rc == 130, err
    assert took < 2.0, (took, err)          # 0.2-0.4 s measured; a loaded machine is slower
    assert not (tmp_path / "o.csv").exists()
    report = json.loads(out)
    assert report["status"] == "interrupted" and report["partial_file"] == "o.partial.csv"
    text = (tmp_path / "o.partial.csv").read_text()
    assert text.startswith("# status: interrupted\n# message: interrupted by the user")
    assert "Traceback" not in err and _no_temporary_files(tmp_path)


@pytest.mark.slow
def test_optimise_gait_kill_9_leaves_nothing_under_the_asked_name(tmp_path, started):
    run = started([*OPTIMISE, "--out", "o.csv"])
    run.wait_for("IPOPT iteration 0")
    assert run.stop(signal.SIGKILL)[0] == -signal.SIGKILL
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# ---------------------------------------------------------------- calibrate
#: Gauss-Newton iterations of 0.1-0.2 s: IPOPT returns to Python (where the Ctrl-C
#: handler runs) well inside the 1 s after which the watchdog exits without saving
CALIBRATE = ["calibrate", "--gait-set", "small", "--links", "4", "--max-iter", "3000",
             "--samples-per-period", "8", "--hessian", "gauss-newton",
             "--no-identifiability", "--data", "d.nc"]


@pytest.mark.slow
def test_calibrate_ctrl_c_keeps_the_data_and_the_best_iterate(tmp_path, started):
    """Ctrl-C while IPOPT fits: the generated complex-model data stay in d.nc (written
    before the fit), the best iterate goes to c.partial.toml; exit 130, says so."""
    from snakeocp.calibration import CalibrationData
    from snakeocp.coefficients import load_coefficient_file

    run = started([*CALIBRATE, "--out", "c.toml", "--json"])
    run.wait_for("IPOPT iteration 0")
    rc, took, err, out = run.stop(signal.SIGINT)
    assert rc == 130, err
    assert took < 2.0, (took, err)          # 0.25 s measured; a loaded machine is slower
    assert "kept the data in d.nc and the best iterate in c.partial.toml" in err
    assert not (tmp_path / "c.toml").exists()
    partial = load_coefficient_file(tmp_path / "c.partial.toml")
    assert partial["status"] == "interrupted" and set(partial["coefficients"]) >= {"c_t", "c_n"}
    assert json.loads(out)["status"] == "interrupted"
    assert len(CalibrationData.from_netcdf(tmp_path / "d.nc").runs) > 0
    assert "Traceback" not in err and _no_temporary_files(tmp_path)


@pytest.mark.slow
def test_calibrate_kill_9_keeps_the_data_file_whole(tmp_path, started):
    from snakeocp.calibration import CalibrationData

    run = started([*CALIBRATE, "--out", "c.toml"])
    run.wait_for("IPOPT iteration 0")
    assert run.stop(signal.SIGKILL)[0] == -signal.SIGKILL
    assert not (tmp_path / "c.toml").exists() and not (tmp_path / "c.partial.toml").exists()
    assert len(CalibrationData.from_netcdf(tmp_path / "d.nc").runs) > 0
    assert _no_temporary_files(tmp_path)


# ---------------------------------------------------------------- sweep
SWEEP = ["sweep", "--model", "complex", "--grid", "alpha_deg=5:30:6", "--grid",
         "beta_deg=20:60:6", "--set", "N=4", "--periods", "4", "--average-periods", "2",
         "--workers", "1", "--no-progress"]


def _records(path):
    out = {}
    for line in path.read_text().splitlines()[1:]:
        rec = json.loads(line)
        assert rec["index"] not in out, f"point {rec['index']} recorded twice"
        rec.pop("wall_time")
        out[rec["index"]] = rec
    return out


@pytest.mark.slow
def test_sweep_ctrl_c_exits_130_and_resumes_to_the_uninterrupted_result(tmp_path, started):
    from snakeocp.cli import main

    run = started([*SWEEP, "--out", "s.jsonl"])
    store = tmp_path / "s.jsonl"
    deadline = time.monotonic() + 300
    while not (store.exists() and len(store.read_text().splitlines()) > 3):
        assert run.proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    rc, took, err, _ = run.stop(signal.SIGINT)
    assert rc == 130 and took < 2.0, (rc, took, err)
    kept = _records(store)
    assert 3 <= len(kept) < 36
    assert main([*SWEEP, "--out", str(store)]) == 0                 # resume
    assert main([*SWEEP, "--out", str(tmp_path / "ref.jsonl")]) == 0   # uninterrupted
    resumed, ref = _records(store), _records(tmp_path / "ref.jsonl")
    assert sorted(resumed) == list(range(36)) and resumed == ref    # bit-identical values
    assert all(resumed[i] == rec for i, rec in kept.items())        # nothing finished lost


@pytest.mark.slow
def test_a_dask_worker_lost_mid_sweep_loses_no_point_and_changes_no_value(tmp_path):
    distributed = pytest.importorskip("distributed")
    from snakeocp.sweeps import SweepSpec, run_sweep

    import numpy as np
    spec = SweepSpec(model="complex", grid={"alpha": np.radians([5, 10, 15, 20, 25, 30]),
                                            "beta": np.radians([20, 40, 60])},
                     base={"N": 4}, periods=4, average_periods=2)
    store = tmp_path / "dask.jsonl"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        done: list = []
        worker = threading.Thread(target=lambda: done.append(
            run_sweep(spec, store, scheduler=cluster.scheduler_address)))
        worker.start()
        deadline = time.monotonic() + 300
        while not (store.exists() and len(store.read_text().splitlines()) > 3):
            assert worker.is_alive() and time.monotonic() < deadline
            time.sleep(0.02)
        os.kill(pids[0], signal.SIGKILL)                   # one worker process dies
        assert len(store.read_text().splitlines()) - 1 < spec.n_points   # mid-sweep
        worker.join(timeout=600)
    assert done and done[0].computed + done[0].reused == spec.n_points
    run_sweep(spec, tmp_path / "serial.jsonl", workers=1)
    assert _records(store) == _records(tmp_path / "serial.jsonl")
