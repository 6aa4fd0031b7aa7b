import json
import os
import signal
import subprocess
import sys
import time

import matplotlib
import pytest

matplotlib.use("Agg")

# The suite runs the models on CasADi's virtual machine and keeps no compiled or
# stored graphs of its own in the user's cache: tests/test_compiled.py switches
# compilation on, in a temporary cache folder, for the models it checks.
os.environ.setdefault("SNAKEOCP_NO_COMPILE", "1")

# A shell without job control starts background commands with SIGINT ignored, and
# an ignored signal stays ignored across exec: the Ctrl-C tests' child processes
# would never see their SIGINT. A handler (unlike SIG_IGN) is reset by exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run tests marked slow")


def _run_slow(config) -> bool:
    return config.getoption("--runslow") or os.environ.get("SNAKEOCP_RUNSLOW") == "1"


def pytest_report_header(config):
    if not _run_slow(config):
        return "tests marked slow are deselected: add --runslow to run them"


def pytest_collection_modifyitems(config, items):
    # Slow tests are deselected rather than skipped: the CLI fuzz table alone has
    # some 2100 slow cases, whose skip marks filled the progress output with "s".
    if _run_slow(config):
        return
    slow = [item for item in items if "slow" in item.keywords]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if "slow" not in item.keywords]


class _Terminal:
    """A stderr that says it is a terminal and keeps what was written (``text``)."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


@pytest.fixture
def terminal():
    """A stand-in for a terminal on stderr, keeping what is written to it. Put it in
    place in the test itself (``monkeypatch.setattr(sys, "stderr", terminal)``):
    pytest's output capture sets ``sys.stderr`` again between set-up and call."""
    return _Terminal()


@pytest.fixture
def interrupted_script():
    """``run(script, after=SECONDS)``: run a Python script in a child process (on the
    VM), wait for its ``ready`` line, send SIGINT ``after`` seconds later and read
    its next line as JSON. Returns ``(process, that JSON, seconds from the SIGINT to
    the line)``; the process is killed when the test ends."""
    started = []

    def run(script: str, *, after: float):
        env = dict(os.environ, SNAKEOCP_NO_COMPILE="1")
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
        started.append(proc)
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        time.sleep(after)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        line = json.loads(proc.stdout.readline())
        return proc, line, time.monotonic() - sent

    yield run
    for proc in started:
        proc.kill()
        proc.wait()


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    """One cold compile cache per test module: each library is compiled once per
    module, as CI's fresh clone pays it."""
    return tmp_path_factory.mktemp("compiled") / "cache"


@pytest.fixture
def shared_cache(module_cache, monkeypatch):
    """The module's compile cache as SNAKEOCP_CACHE_DIR, the default compiler."""
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(module_cache))
    monkeypatch.delenv("SNAKEOCP_CC", raising=False)
    yield module_cache


@pytest.fixture
def compiling(shared_cache):
    """:func:`shared_cache` with compilation switched on for the test."""
    from snakeocp import compiled

    compiled.set_enabled(True)
    yield shared_cache
    compiled.set_enabled(None)
