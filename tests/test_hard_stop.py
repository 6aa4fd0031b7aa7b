"""Ctrl-C's hard stop (issue 14 item 16): when the main thread is stuck inside one
long C call and cannot run the Python-level handler, the watchdog of
``snakeocp.cli._interrupt`` exits with status 130 after its grace, and first saves
the iterate the running IPOPT solve had kept (``NAME.partial.*``, status
"interrupted" inside).

The stuck call is forced deterministically: IPOPT's iteration callback blocks
SIGINT in the main thread and sleeps in C; 0.3 s later a timer thread sends SIGINT
to the watchdog's thread only, so no Python code of the main thread runs until the
process exits.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from snakeocp.cli import _interrupt

ENV = dict(os.environ, SNAKEOCP_NO_COMPILE="1")

#: runs the command with IPOPT stuck (60 s in C) in its third iteration callback
DRIVER = """
import signal, sys, threading, time
from snakeocp.nlp import IterateRecorder

record = IterateRecorder.eval

def stuck(self, arg):
    out = record(self, arg)
    if self.count == 3:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        watch = next(t for t in threading.enumerate() if t.name == "snakeocp-sigint-watch")
        # sent from another thread once this one sleeps in C: sent from here, the
        # main thread would run the Python-level handler at its next bytecode
        threading.Timer(0.3, signal.pthread_kill, (watch.ident, signal.SIGINT)).start()
        time.sleep(60)
    return out

IterateRecorder.eval = stuck
from snakeocp.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _stuck_run(tmp_path, argv):
    """(exit status, seconds, stderr) of ``argv`` stuck in IPOPT's third iteration."""
    (tmp_path / "driver.py").write_text(DRIVER)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "driver.py", *argv], cwd=tmp_path, env=ENV,
                          capture_output=True, text=True, timeout=120)
    return proc.returncode, time.monotonic() - t0, proc.stderr


def test_hard_stop_saves_the_gait_iterate_beside_the_asked_name(tmp_path):
    rc, took, err = _stuck_run(tmp_path, [
        "optimise-gait", "--model", "control-oriented", "--pattern", "lateral",
        "--objective", "speed", "--links", "4", "--intervals", "20", "--no-resimulate",
        "--out", "o.csv"])
    assert rc == 130, err
    assert took < 60, took                    # the 60 s call did not end the run
    assert "cannot stop sooner" in err and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()
    text = (tmp_path / "o.partial.csv").read_text()
    assert text.startswith("# status: interrupted\n# message: interrupted by the user "
                           "(saved by the hard stop")
    assert "after 2 iterations" in text
    header = text.splitlines()[2].split(",")
    assert header[0] == "t" and "forward_velocity" in header
    assert len(text.splitlines()) > 20        # the iterate's samples, not just a header
    assert sorted(p.name for p in tmp_path.iterdir()) == ["driver.py", "o.partial.csv"]


def test_hard_stop_saves_the_fit_iterate_beside_the_asked_name(tmp_path):
    from snakeocp.coefficients import load_coefficient_file

    rc, took, err = _stuck_run(tmp_path, [
        "calibrate", "--gait-set", "small", "--links", "4", "--samples-per-period", "8",
        "--hessian", "gauss-newton", "--no-identifiability", "--out", "c.toml"])
    assert rc == 130, err
    assert took < 60, took
    assert "kept the best iterate in c.partial.toml" in err and "Traceback" not in err
    assert not (tmp_path / "c.toml").exists()
    saved = load_coefficient_file(tmp_path / "c.partial.toml")
    assert saved["status"] == "interrupted"
    assert "saved by the hard stop" in saved["message"]
    assert set(saved["coefficients"]) >= {"c_t", "c_n", "mu_n", "lambda_1", "lambda_2"}
    assert all(v > 0 for v in saved["coefficients"].values())


def test_hard_stop_callbacks_run_innermost_first_and_report_failures_in_one_line(capsys):
    ran = []

    def broken():
        ran.append("broken")
        raise RuntimeError("disk\nfull")

    with _interrupt.on_hard_stop(lambda: ran.append("outer")), _interrupt.on_hard_stop(broken):
        _interrupt._run_hard_stop_callbacks("test", 5.0)
    assert ran == ["broken", "outer"]
    err = capsys.readouterr().err
    assert err == "snakeocp test: could not save the partial result: RuntimeError: disk full\n"
    ran.clear()
    _interrupt._run_hard_stop_callbacks("test", 5.0)       # the blocks have ended
    assert ran == []


def test_a_slow_hard_stop_callback_is_given_up_after_its_budget(capsys):
    t0 = time.monotonic()
    with _interrupt.on_hard_stop(lambda: time.sleep(3)):
        _interrupt._run_hard_stop_callbacks("test", 0.1)
    assert time.monotonic() - t0 < 2.0
    assert "took over 0.1 s; not saved" in capsys.readouterr().err


@pytest.mark.parametrize("offers", [0, 2])
def test_save_on_hard_stop_writes_the_latest_offered_result(offers):
    from snakeocp.progress import offer_partial

    written = []
    with _interrupt.save_on_hard_stop(written.append):
        for k in range(offers):
            offer_partial(lambda k=k: f"result {k}")
        _interrupt._run_hard_stop_callbacks("test", 5.0)
    assert written == ([f"result {offers - 1}"] if offers else [])
