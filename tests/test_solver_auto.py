"""simulate's default solver "auto": on CasADi's virtual machine it is IDAS at 1e-8,
bit for bit as before; where compiled code runs it is DOP853 at its own 1e-5, as
accurate as IDAS at 1e-8 against IDAS at 1e-11; an explicit solver or tolerance
is taken as given; the solver and tolerances that ran are in the trajectory's
settings, the command's JSON, its human line and its settings file."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from snakeocp import ControlOrientedParams, compiled, make_model
from snakeocp.cli import main
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.simulate import DEFAULT_TOLERANCES, resolve_solver, simulate

CO = "control-oriented"
GAIT = Gait("lateral", 0.04, 2.0, 0.7, OffsetSchedule(((1.0, 1.6, 0.01),)))
T = np.linspace(0.0, 3.0, 61)                   # segments of 1, 0.6 and 1.4 s
CLI = ["simulate", "--model", CO, "--links", "3", "--t-final", "3", "--offset", "1:1.6:0.01"]


def _model():
    return make_model(CO, ControlOrientedParams.paper(3))


def _ran(tr) -> tuple:
    return tr.settings["solver"], tr.settings["rtol"], tr.settings["atol"]


def _json(argv, capsys) -> dict:
    rc = main(argv + ["--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def test_auto_on_the_vm_is_idas_at_1e8_bit_for_bit():
    """The suite runs on the VM (tests/conftest.py): there the default is exactly
    the IDAS run at 1e-8 that was the default before "auto"."""
    assert not compiled.enabled()
    assert resolve_solver() == "idas" and resolve_solver("cvodes") == "cvodes"
    model = _model()
    auto = simulate(model, GAIT, JointPD(), timepts=T)
    idas = simulate(model, GAIT, JointPD(), timepts=T, solver="idas", rtol=1e-8, atol=1e-8)
    assert _ran(auto) == ("idas", 1e-8, 1e-8) == _ran(idas)
    assert np.array_equal(auto.x, idas.x) and np.array_equal(auto.u, idas.u)


def test_a_given_tolerance_applies_and_the_other_is_the_solvers_own():
    model = _model()
    tr = simulate(model, GAIT, JointPD(), timepts=T, rtol=1e-6)
    same = simulate(model, GAIT, JointPD(), timepts=T, solver="idas", rtol=1e-6, atol=1e-8)
    assert _ran(tr) == ("idas", 1e-6, 1e-8)
    assert np.array_equal(tr.x, same.x)
    assert not np.array_equal(tr.x, simulate(model, GAIT, JointPD(), timepts=T).x)
    with pytest.raises(ValueError, match="solver must be one of"):
        simulate(model, GAIT, JointPD(), timepts=T, solver="automatic")


def test_the_command_reports_and_records_the_solver_that_ran(tmp_path, capsys):
    """VM: JSON ``integrator``, the settings file and the human line say idas at
    1e-8; a rerun from the settings file repeats the run exactly."""
    out = tmp_path / "r.csv"
    first = _json(CLI + ["--out", str(out)], capsys)
    assert first["integrator"] == {"solver": "idas", "rtol": 1e-8, "atol": 1e-8}
    cfg = tmp_path / "r.csv.settings.toml"
    settings = tomllib.loads(cfg.read_text())
    assert (settings["solver"], settings["rtol"], settings["atol"]) == ("idas", 1e-8, 1e-8)
    again = _json(["simulate", "--config", str(cfg)], capsys)
    assert again["final_position"] == first["final_position"]
    assert main(CLI + ["--rtol", "1e-6"]) == 0
    assert "(idas, rtol 1e-06, atol 1e-08)" in capsys.readouterr().err
    _json(CLI + ["--solver", "auto", "--out", str(out)], capsys)     # "auto" given: what ran
    assert tomllib.loads(cfg.read_text())["solver"] == "idas"


needs_cc = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")


@needs_cc
def test_auto_where_compiled_code_runs_is_dop853_as_accurate_as_idas_at_1e8(compiling):
    """Every state at every sample: DOP853 at its default 1e-5 is at least as close
    to IDAS at 1e-11 as IDAS at 1e-8 is (the reason for its default)."""
    model = _model()
    assert resolve_solver() == "dop853" and DEFAULT_TOLERANCES["dop853"] == (1e-5, 1e-5)
    auto = simulate(model, GAIT, JointPD(), timepts=T)
    assert _ran(auto) == ("dop853", 1e-5, 1e-5)
    ref = simulate(model, GAIT, JointPD(), timepts=T, solver="idas", rtol=1e-11, atol=1e-11)
    idas = simulate(model, GAIT, JointPD(), timepts=T, solver="idas")
    assert _ran(idas) == ("idas", 1e-8, 1e-8)
    err_auto = np.max(np.abs(auto.x - ref.x))
    err_idas = np.max(np.abs(idas.x - ref.x))
    assert 0 < err_auto <= err_idas, (err_auto, err_idas)
    tight = simulate(model, GAIT, JointPD(), timepts=T, rtol=1e-9, atol=1e-9)
    assert _ran(tight) == ("dop853", 1e-9, 1e-9)  # given tolerances apply to DOP853


@needs_cc
def test_solver_idas_on_the_compiled_path_is_still_idas(compiling, capsys):
    model = _model()
    compiled.set_enabled(False)
    vm = simulate(model, GAIT, JointPD(), timepts=T)
    compiled.set_enabled(True)
    idas = simulate(_model(), GAIT, JointPD(), timepts=T, solver="idas")
    assert _ran(idas) == ("idas", 1e-8, 1e-8)
    assert np.array_equal(idas.x, vm.x)
    assert _json(CLI + ["--solver", "idas"], capsys)["integrator"]["solver"] == "idas"
    assert _json(CLI, capsys)["integrator"] == {"solver": "dop853", "rtol": 1e-5,
                                                 "atol": 1e-5}
    assert main(CLI) == 0
    assert "(dop853, rtol 1e-05, atol 1e-05)" in capsys.readouterr().err
    assert _json(CLI + ["--no-compile"], capsys)["integrator"]["solver"] == "idas"


@needs_cc
def test_auto_falls_back_to_idas_when_the_library_cannot_be_built(tmp_path, monkeypatch):
    """A compiler that fails: auto runs IDAS at 1e-8 (the VM's numbers exactly), while
    an explicit dop853 refuses."""
    cc = tmp_path / "broken-cc"
    cc.write_text("#!/bin/sh\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("SNAKEOCP_CC", str(cc))
    vm = simulate(_model(), GAIT, JointPD(), timepts=T)
    compiled.set_enabled(True)
    try:
        with pytest.warns(compiled.CompileNotice):
            tr = simulate(_model(), GAIT, JointPD(), timepts=T)
        with pytest.raises(compiled.NativeSolverUnavailable):
            simulate(_model(), GAIT, JointPD(), timepts=T, solver="dop853")
    finally:
        compiled.set_enabled(None)
    assert _ran(tr) == ("idas", 1e-8, 1e-8)
    assert np.array_equal(tr.x, vm.x)


@needs_cc
def test_a_warm_process_neither_builds_nor_serialises_the_ode(compiling, monkeypatch):
    """DOP853's library of a stored model's closed loop is found by the graph's
    identity (a record in the cache holds its key's digest and sizes): a later
    process (the in-process table emptied) builds no DAE or ODE and serialises
    nothing for it, with the same numbers; a damaged record is made again."""
    import casadi as ca

    from snakeocp.closedloop import pd
    from snakeocp.compiled import native

    first = simulate(_model(), GAIT, JointPD(), timepts=T, solver="dop853")
    records = list(compiling.glob("control_oriented_acceleration_dop853-*.serial"))
    assert len(records) == 1
    built, serialised = [], []
    plain_dae, plain_serialize = pd._segment_dae, ca.Function.serialize
    monkeypatch.setattr(pd, "_segment_dae", lambda *a: built.append(a) or plain_dae(*a))
    monkeypatch.setattr(ca.Function, "serialize",
                        lambda self, *a: serialised.append(self.name()) or
                        plain_serialize(self, *a))
    monkeypatch.setattr(native, "_BY_KNOWN", {})
    again = simulate(_model(), GAIT, JointPD(), timepts=T, solver="dop853")
    assert built == [] and not any("ode" in s for s in serialised), serialised
    assert np.array_equal(again.x, first.x)
    records[0].write_text("not a digest\n")
    monkeypatch.setattr(native, "_BY_KNOWN", {})
    remade = simulate(_model(), GAIT, JointPD(), timepts=T, solver="dop853")
    assert len(built) == 1 and np.array_equal(remade.x, first.x)
    digest, n_x, n_p = records[0].read_text().split()
    assert len(digest) == 64 and int(n_x) == _model().n_x


@needs_cc
def test_a_warm_process_builds_no_idas_dae_either(compiling, monkeypatch):
    """The same for IDAS's compiled DAE (``compiled.integrator(known_as=...)``): once
    its library is built, a later process (a new model from the store) calls no
    ``_segment_dae`` and gets the numbers bit for bit; the VM's too."""
    from snakeocp.closedloop import pd

    monkeypatch.setenv("SNAKEOCP_COMPILE_EAGER", "1")
    compiled.set_enabled(False)
    vm = simulate(_model(), GAIT, JointPD(), timepts=T, solver="idas")
    compiled.set_enabled(True)
    first = simulate(_model(), GAIT, JointPD(), timepts=T, solver="idas")
    assert list(compiling.glob("control_oriented_idas_acceleration_dae-*.serial"))
    built, plain_dae = [], pd._segment_dae
    monkeypatch.setattr(pd, "_segment_dae", lambda *a: built.append(a) or plain_dae(*a))
    compiled.REPORTS.clear()
    again = simulate(_model(), GAIT, JointPD(), timepts=T, solver="idas")
    assert built == []
    assert {r.action for r in compiled.REPORTS if r.name.endswith("_acceleration")} == \
        {"loaded"}
    assert np.array_equal(again.x, first.x) and np.array_equal(first.x, vm.x)
