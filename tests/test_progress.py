"""Progress (issue 14 item 11): bars are tqdm's, drawn only on a terminal and not
with --no-progress; IPOPT's iterations are reported as lines on stderr while
optimise-gait and calibrate solve."""

from __future__ import annotations

import math
import re
import sys

import pytest

from snakeocp.cli import main
from snakeocp.progress import iteration_progress, report_iteration

QUICK = ["simulate", "--model", "control-oriented", "--t-final", "0.5", "--dt", "0.1"]


def test_the_bar_is_tqdm_on_a_terminal_only(monkeypatch, terminal):
    import tqdm

    made = []

    class Recorder(tqdm.tqdm):
        def __init__(self, *a, **kw):
            made.append(kw)
            super().__init__(*a, **kw)

    monkeypatch.setattr(tqdm, "tqdm", Recorder)
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(QUICK) == 0
    assert len(made) == 1 and made[0]["file"] is terminal and made[0]["total"] == 0.5
    assert "100.0%" in terminal.text and "elapsed" in terminal.text
    made.clear()
    assert main([*QUICK, "--no-progress"]) == 0
    assert made == []


def test_iteration_reports_reach_only_the_block_that_asked():
    got = []
    report_iteration(0, 1.0, 0.0)                 # outside: nothing, no error
    with iteration_progress(lambda *a: got.append(a)):
        report_iteration(3, 2.5, 1e-3)
        with iteration_progress(None):
            report_iteration(4, 2.0, 0.0)
    report_iteration(5, 1.0, 0.0)
    assert got == [(3, 2.5, 1e-3)]


def test_optimise_gait_prints_ipopt_iterations_on_stderr(capsys):
    argv = ["optimise-gait", "--model", "control-oriented", "--pattern", "lateral",
            "--objective", "speed", "--intervals", "8", "--no-resimulate", "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    lines = re.findall(r"optimise-gait: IPOPT iteration (\d+): objective (\S+), "
                       r"constraint violation (\S+)", cap.err)
    assert lines and lines[0][0] == "0"
    assert all(math.isfinite(float(f)) for _, f, _ in lines)
    assert "IPOPT iteration" not in cap.out          # stdout keeps the JSON alone
    assert main(argv + ["--no-progress"]) == 0
    assert "IPOPT iteration" not in capsys.readouterr().err


@pytest.mark.parametrize("every, expect", [(0.0, 3), (3600.0, 1)])
def test_iteration_log_lines_are_throttled(every, expect, capsys):
    from snakeocp.cli._common import IterationLog, set_progress

    set_progress(True)                 # as main() sets it for a run without --no-progress
    log = IterationLog("fit", every=every)
    for k in range(3):
        log(k, 1.0 / (k + 1), 0.0)
    assert capsys.readouterr().err.count("fit: IPOPT iteration") == expect
