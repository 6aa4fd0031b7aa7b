"""Start-up of the commands: what they import and what they wait for."""

from __future__ import annotations

import statistics
import time

from snakeocp.cli._interrupt import hard_stop_on_sigint


def test_sigint_watchdog_leaves_at_once():
    """The Ctrl-C watchdog is woken when its block ends, not at its next poll
    (0.2 s): a command pays nothing for it."""
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        with hard_stop_on_sigint("test"):
            pass
        walls.append(time.perf_counter() - t0)
    assert statistics.median(walls) < 0.05, walls


def test_one_compiled_dae_serves_every_grid(tmp_path, monkeypatch):
    """A simulation split into segments of different lengths asks for integrators on
    different output grids: they share one compiled library (built once, loaded for
    the other grids without a deferral) and give the VM's trajectory bit for bit."""
    import numpy as np
    import pytest

    from snakeocp import compiled
    from snakeocp.gaits import Gait, JointPD, OffsetSchedule
    from snakeocp.models import make_model
    from snakeocp.params import paper_params
    from snakeocp.simulate import simulate

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("SNAKEOCP_COMPILE_EAGER", "1")
    monkeypatch.delenv("SNAKEOCP_NO_COMPILE", raising=False)
    gait = Gait("lateral", amplitude=0.04, frequency=2.0, phase_shift=0.7,
                offset=OffsetSchedule(((1.0, 1.6, 0.01),)))
    t = np.linspace(0.0, 3.0, 31)                  # segments of 1, 0.6 and 1.4 s

    def run():
        compiled.REPORTS.clear()
        model = make_model("control-oriented", paper_params("control-oriented", 4))
        tr = simulate(model, gait, JointPD(), solver="idas", timepts=t, rtol=1e-8, atol=1e-8)
        return tr, [r.action for r in compiled.REPORTS if r.name.endswith("_acceleration")]

    try:
        compiled.set_enabled(False)
        vm, _ = run()
        compiled.set_enabled(True)
        first, actions = run()
    finally:
        compiled.set_enabled(None)
    assert actions == ["compiled", "loaded", "loaded"]
    assert len(list((tmp_path / "cache").glob("*_acceleration_dae-*.so"))) == 1
    assert np.array_equal(first.x, vm.x) and np.array_equal(first.t, vm.t)


def test_batched_map_through_buffers_gives_the_map_call():
    """A Function batch_function cannot translate to numpy (here an MX linear
    solve) is mapped and evaluated on numpy memory: the same numbers, bit for
    bit, and the same layout as the mapped Function called with DM arguments,
    with a broadcast input and outputs of several rows."""
    import casadi as ca
    import numpy as np

    from snakeocp.batch import batch_function

    x, p = ca.MX.sym("x", 3), ca.MX.sym("p", 2)
    A = ca.vertcat(ca.horzcat(2 + p[0], x[0], 0), ca.horzcat(x[1], 3, p[1]),
                   ca.horzcat(0, x[2], 4))
    f = ca.Function("f", [x, p], [ca.solve(A, x), ca.sin(x[0]) * p[1], ca.vertcat(p, x)],
                    ["x", "p"], ["y", "s", "w"])
    k = 1200                            # more than one chunk (CHUNK = 128), a padded last
    rng = np.random.default_rng(7)
    X, P = rng.normal(size=(3, k)), rng.normal(size=2)
    batched = batch_function(f)
    assert not batched.vectorised
    got = batched(X, P, k=k)
    want = f.map(k)(X, np.tile(P[:, None], (1, k)))
    assert [g.shape for g in got] == [(3, k), (1, k), (5, k)]
    for g, w in zip(got, want):
        assert np.array_equal(g, np.array(w))


#: what a plain ``snakeocp simulate`` run does not need (plots, data frames, the
#: solvers' helpers, and stdlib modules that cost milliseconds to import)
NOT_AT_START = ("matplotlib", "xarray", "scipy", "dask", "control", "pandas", "netCDF4",
                "tqdm", "importlib.metadata", "tomllib", "difflib", "socket", "subprocess",
                "tempfile", "numpy.ma", "hashlib")


def test_simulate_command_imports_only_what_it_needs():
    """Importing the CLI and the simulate command (what ``snakeocp simulate`` loads
    before it runs) leaves out every module of NOT_AT_START."""
    import json
    import subprocess
    import sys

    code = ("import json, sys, snakeocp.cli, snakeocp.cli.simulate; "
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    loaded = set(json.loads(out))
    assert not loaded & set(NOT_AT_START), sorted(loaded & set(NOT_AT_START))


def test_a_model_read_from_the_cache_defers_every_function_a_warm_run_leaves_unread(
        tmp_path, monkeypatch):
    """make_model reads the stored graph back without deserialising any Function
    (LAZY_FUNCTIONS is every Function of a Model); a DOP853 simulation after a first
    one (as in a later process: its libraries found by the graph's identity) reads
    none of them and gives the first run's trajectory bit for bit; asked for, each
    is the built model's Function (bit for bit at a random input) and stays loaded."""
    import dataclasses

    import casadi as ca
    import numpy as np
    import pytest

    from snakeocp import compiled
    from snakeocp.gaits import Gait, JointPD
    from snakeocp.models import Model, make_model
    from snakeocp.models._store import LAZY_FUNCTIONS
    from snakeocp.params import paper_params
    from snakeocp.simulate import simulate

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SNAKEOCP_NO_COMPILE", raising=False)
    monkeypatch.setenv("SNAKEOCP_COMPILE_EAGER", "1")
    params = paper_params("complex", 3)
    gait, t = Gait("lateral", 0.3, 2.0, 0.5), np.linspace(0.0, 0.5, 6)
    try:
        compiled.set_enabled(True)
        built = make_model("complex", params)            # builds and stores the graph
        first = simulate(built, gait, JointPD(), solver="dop853", timepts=t)
        again = make_model("complex", params)            # reads it back
        functions = {f.name for f in dataclasses.fields(Model)
                     if isinstance(getattr(built, f.name), ca.Function)}
        assert set(LAZY_FUNCTIONS) == functions
        assert set(again._deferred) == functions
        run = simulate(again, gait, JointPD(), solver="dop853", timepts=t)
        assert set(again._deferred) == functions, set(functions) - set(again._deferred)
        for name in ("x", "u", "heading", "power"):
            assert np.array_equal(getattr(run, name), getattr(first, name)), name
        rng = np.random.default_rng(2)
        for name in LAZY_FUNCTIONS:
            a, b = getattr(built, name), getattr(again, name)
            args = [rng.normal(size=a.size_in(i)) for i in range(a.n_in())]
            for ya, yb in zip(a.call(args), b.call(args)):
                assert np.array_equal(np.array(ya), np.array(yb)), name
            assert getattr(again, name) is b
        assert not again._deferred
    finally:
        compiled.set_enabled(None)


#: what no command needs to start (its parser, ``--help``)
HEAVY = ("matplotlib", "xarray", "scipy", "dask", "control", "pandas", "netCDF4", "tqdm",
         "importlib.metadata", "numpy.ma")


def _modules_after_each_help() -> dict:
    """``{command: sorted sys.modules}`` after ``snakeocp COMMAND --help``, every
    command in order in one fresh process (so each list includes the earlier ones')."""
    import json
    import subprocess
    import sys

    from snakeocp.cli import COMMANDS

    code = ("import contextlib, io, json, sys\n"
            "from snakeocp.cli import main\n"
            "loaded = {}\n"
            "for name in json.loads(sys.argv[1]):\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        try:\n"
            "            main([name, '--help'])\n"
            "        except SystemExit:\n"
            "            pass\n"
            "    loaded[name] = sorted(sys.modules)\n"
            "print(json.dumps(loaded))\n")
    out = subprocess.run([sys.executable, "-c", code, json.dumps(COMMANDS)],
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def test_no_command_imports_plots_frames_or_scipy_to_start():
    """What each command's parser needs (``snakeocp COMMAND --help``, all commands in
    one process, in order): none of HEAVY for any command."""
    for name, modules in _modules_after_each_help().items():
        assert not set(modules) & set(HEAVY), (name, set(modules) & set(HEAVY))


def test_trajectory_functions_are_keyed_by_the_stored_graph(tmp_path, monkeypatch):
    """A simulation on a model made by make_model, after a first one (as in an
    earlier process), does not serialise the actuator Function for its library's
    key (5 ms for the complex model's): the key is remembered under the stored
    graph's identity (models._store.graph_identity); its values agree with the
    VM's; two link counts, two controller kinds, and a model made with
    compilation off, do not share an identity."""
    import casadi as ca
    import numpy as np
    import pytest

    from snakeocp import compiled
    from snakeocp.gaits import Gait, JointPD
    from snakeocp.models import make_model
    from snakeocp.models._store import graph_identity
    from snakeocp.params import paper_params
    from snakeocp.simulate import simulate

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SNAKEOCP_NO_COMPILE", raising=False)
    serialised = []
    plain = ca.Function.serialize

    def spy(self, *args):
        serialised.append(self.name())
        return plain(self, *args)

    gait, t = Gait("lateral", 0.3, 2.0, 0.5), np.linspace(0.0, 0.5, 6)
    try:
        compiled.set_enabled(False)
        vm_model = make_model("complex", paper_params("complex", 3))
        vm = simulate(vm_model, gait, JointPD(), solver="idas", timepts=t)
        compiled.set_enabled(True)
        simulate(make_model("complex", paper_params("complex", 3)), gait, JointPD(),
                 solver="idas", timepts=t)                              # the first run
        model = make_model("complex", paper_params("complex", 3))
        other = make_model("complex", paper_params("complex", 4))
        monkeypatch.setattr(ca.Function, "serialize", spy)
        run = simulate(model, gait, JointPD(), solver="idas", timepts=t)
    finally:
        compiled.set_enabled(None)
    assert "actuator" not in serialised, serialised
    assert "actuator" in {r.name for r in compiled.REPORTS if r.path}
    assert np.allclose(run.u, vm.u, rtol=1e-9, atol=1e-12)
    what = "closed_loop acceleration u"
    assert graph_identity(vm_model, what) is None
    assert graph_identity(model, what) not in (graph_identity(other, what),
                                               graph_identity(model, "closed_loop torque u"))


def test_help_is_laid_out_as_argparse_does_without_importing_shutil(monkeypatch):
    """The parsers' formatter finds the terminal width as shutil does (COLUMNS here),
    so every help text is argparse's own, and no command's parser imports shutil
    (2 ms a run) to find it."""
    import argparse

    from snakeocp.cli import build_parser

    monkeypatch.setenv("COLUMNS", "61")
    parser = build_parser()
    for name, sub in parser._snakeocp_sub.choices.items():
        ours = sub.format_help()
        sub.formatter_class = argparse.HelpFormatter
        assert ours == sub.format_help(), name
    for name, modules in _modules_after_each_help().items():
        assert "shutil" not in modules, name


def test_the_program_ends_at_once_with_its_output_and_exit_handlers(tmp_path):
    """``snakeocp`` as the program ends without the interpreter's teardown
    (cli.exit_now): its JSON, an exit handler's line and what a C library left in
    C's stdio buffer all reach a pipe, and the exit status is the command's (0, and
    2 for a bad option value); with another thread alive it exits as usual."""
    import json
    import os
    import subprocess
    import sys

    code = ("import atexit, ctypes, sys, threading\n"
            "ctypes.CDLL(None).printf(b'from C\\n')\n"
            "atexit.register(lambda: print('exit handler ran'))\n"
            "if sys.argv[1] == 'thread':\n"
            "    threading.Thread(target=__import__('time').sleep, args=(0.3,)).start()\n"
            "sys.argv = ['snakeocp'] + sys.argv[2:]\n"
            "from snakeocp.cli import main\n"
            "sys.exit(main())\n")
    env = dict(os.environ, SNAKEOCP_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("PYTHONUNBUFFERED", None)           # which leaves C's stdout unbuffered too
    for thread in ("none", "thread"):
        done = subprocess.run([sys.executable, "-c", code, thread, "cache", "info", "--json"],
                              capture_output=True, text=True, env=env, timeout=60)
        assert done.returncode == 0, done.stderr
        lines = done.stdout.splitlines()
        assert json.loads(next(x for x in lines if x.startswith("{")))["entries"] == 0
        assert "exit handler ran" in lines and "from C" in lines, (thread, lines)
    bad = subprocess.run([sys.executable, "-c", code, "none", "simulate", "--model", "complex",
                          "--t-final", "-1", "--json"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert bad.returncode == 2 and "--t-final" in bad.stderr, bad.stderr
    assert "exit handler ran" in bad.stdout.splitlines()
