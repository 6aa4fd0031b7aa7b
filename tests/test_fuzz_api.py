"""Public API entry points check their arguments (issue 14 item 25), a sweep
against a listener that is not a Dask scheduler fails within the connect
timeout (item 21), and the coefficient file and sweep table round-trip (item 9)."""

from __future__ import annotations

import http.server
import json
import socket
import threading
import time

import numpy as np
import pandas as pd
import pytest

from snakeocp import ControlOrientedParams, make_model
from snakeocp.gaits import Gait, JointPD
from snakeocp.simulate import simulate


@pytest.fixture(scope="module")
def co_model():
    return make_model("control-oriented", ControlOrientedParams.paper(3))


# ---------------------------------------------------------------- item 25
@pytest.mark.parametrize("call, error, words", [
    (lambda m: simulate(m, "lateral", timepts=[0, 1]), TypeError,
     "gait must be a Gait, got str 'lateral'"),
    (lambda m: simulate("control-oriented", Gait(), timepts=[0, 1]), TypeError,
     "model must be a Model, got str 'control-oriented' (build one with snakeocp.make_model)"),
    (lambda m: simulate(m, Gait(amplitude=0.05), "pd", timepts=[0, 1]), TypeError,
     "controller must be a JointPD"),
    (lambda m: simulate(m, Gait(amplitude=0.05), timepts=[0, 1], max_steps=0), ValueError,
     "max_steps must be >= 1, got 0"),
    (lambda m: simulate(m, Gait(amplitude=0.05), timepts=[0, 1], max_steps=2.5), TypeError,
     "max_steps must be an integer"),
    (lambda m: simulate(m, Gait(amplitude=0.05), timepts=[0, 1], atol=1e-300), ValueError,
     r"atol must be in [1e-20, 1), got 1e-300"),
    (lambda m: simulate(m, Gait(amplitude=0.05), timepts=[0, 1], rtol="1e-6"), TypeError,
     "rtol must be a number"),
    (lambda m: Gait(amplitude=True), TypeError, "amplitude (alpha) must be a number, got bool"),
    (lambda m: Gait(frequency="2"), TypeError, "frequency (omega) must be a number, got str"),
    (lambda m: JointPD("200"), TypeError, "kp must be a number, got str '200'"),
    (lambda m: JointPD(200, None), TypeError, "kd must be a number, got NoneType"),
])
def test_simulate_gait_and_controller_check_their_arguments(co_model, call, error, words):
    with pytest.raises(error) as info:
        call(co_model)
    assert words in str(info.value)


def test_make_model_refuses_the_other_models_coefficients():
    from snakeocp import ComplexParams
    with pytest.raises(TypeError, match="params must be ComplexParams for the complex model, "
                                        "got ControlOrientedParams"):
        make_model("complex", ControlOrientedParams())
    with pytest.raises(TypeError, match="params must be ControlOrientedParams"):
        make_model("control-oriented", ComplexParams())


def test_solve_gait_refuses_what_is_not_a_problem():
    from snakeocp.ocp import solve_gait
    with pytest.raises(TypeError, match="problem must be a GaitProblem, got str 'p'"):
        solve_gait("p")
    with pytest.raises(TypeError, match="options must be a SolverOptions or None, got dict"):
        solve_gait(None, options={"max_iter": 3}) if False else solve_gait(
            _problem(), options={"max_iter": 3})


def _problem():
    from snakeocp.ocp import GaitProblem
    return GaitProblem(make_model("control-oriented", ControlOrientedParams.paper(3)),
                       objective="speed", pattern="lateral")


@pytest.mark.parametrize("kwargs, words", [
    (dict(grid=[("alpha", [0.01, 0.02])]), "grid must be a dict {name: value(s)}, got list"),
    (dict(grid={"alpha": [0.01]}, base=[1]), "base must be a dict"),
    (dict(grid={"alpha": [0.01]}, random="c_n"), "random must be a dict"),
])
def test_sweep_spec_refuses_what_is_not_a_dict(kwargs, words):
    from snakeocp.sweeps import SweepSpec
    with pytest.raises(TypeError) as info:
        SweepSpec(model="control-oriented", **kwargs)
    assert words in str(info.value)


@pytest.mark.parametrize("kwargs, error, words", [
    (dict(kp=-1), ValueError, "kp must be >= 0, got -1.0"),
    (dict(kd="50"), TypeError, "kd must be a number, got str"),
    (dict(forward_velocity=float("nan")), ValueError, "forward_velocity must be a finite"),
    (dict(horizon=0), ValueError, "horizon must be > 0 s"),
])
def test_analyse_straight_checks_gains_speed_and_horizon(co_model, kwargs, error, words):
    from snakeocp.analysis import analyse_straight
    with pytest.raises(error) as info:
        analyse_straight(co_model, **kwargs)
    assert words in str(info.value)
    with pytest.raises(TypeError, match="model must be a Model"):
        analyse_straight("control-oriented")


# ---------------------------------------------------------------- items 9/25: one file layout
@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_save_coefficient_file_writes_what_load_params_reads_bit_identically(tmp_path, suffix):
    from snakeocp.coefficients import load_params, save_coefficient_file
    coefficients = {"c_t": 0.1 + 0.2, "c_n": 4.123456789012345, "lambda_1": 1 / 3,
                    "n_links": 7, "current": (0.05, -1e-3), "amplitude_map": 0.17724538509}
    path = save_coefficient_file(tmp_path / f"c{suffix}", "co", coefficients,
                                 note="fitted", residuals=[0.5, 1e-9])
    params = load_params(path, "control-oriented")
    assert params.n_links == 7 and params.c_t == 0.1 + 0.2
    assert params.c_n == 4.123456789012345 and params.lambda_1 == 1 / 3
    assert params.current == (0.05, -1e-3)


@pytest.mark.parametrize("model, coefficients, error, words", [
    ("control-oriented", {"c_t": 0.4, "drag": 1.0}, ValueError, "unknown coefficient 'drag'"),
    ("control-oriented", {"n_links": 2.5}, ValueError, "'n_links' must be an integer >= 2"),
    ("control-oriented", {"c_n": float("nan")}, ValueError, "coefficient 'c_n' must be a "
                                                            "finite number"),
    ("control-oriented", {"c_n": "5"}, TypeError, "coefficient 'c_n' must be a number"),
    ("control-oriented", {"c_t": -1.0}, ValueError, "c_t must be >= 0"),
    ("control-oriented", {"current": 5}, ValueError, "'current' must be two numbers"),
    ("complex", {"kappa": 0.5}, ValueError, "unknown coefficient 'kappa' for the "
                                             "complex model"),
])
def test_save_coefficient_file_refuses_what_load_params_would_reject(tmp_path, model,
                                                                     coefficients, error,
                                                                     words):
    from snakeocp.coefficients import save_coefficient_file
    path = tmp_path / "c.toml"
    with pytest.raises(error) as info:
        save_coefficient_file(path, model, coefficients)
    assert words in str(info.value)
    assert not path.exists()


def test_the_sweep_table_reads_cleanly_with_pandas(tmp_path, capsys):
    from snakeocp.cli import main
    store, table = tmp_path / "s.jsonl", tmp_path / "s.csv"
    assert main(["sweep", "--model", "control-oriented", "--grid", "omega_deg=60,90",
                 "--set", "N=3", "--periods", "1", "--average-periods", "1",
                 "--workers", "1", "--out", str(store), "--export", str(table)]) == 0
    capsys.readouterr()
    df = pd.read_csv(table)
    assert len(df) == 2 and not df["status"].isna().any()
    assert list(df["omega [rad/s]"]) == [np.radians(60), np.radians(90)]
    records = [json.loads(line) for line in store.read_text().splitlines()[1:]]
    by_index = {r["index"]: r for r in records}
    assert list(df["mean_forward_velocity [m/s]"]) == [by_index[i]["mean_forward_velocity"]
                                                      for i in (0, 1)]


def test_parquet_export_without_pyarrow_is_refused_before_the_sweep(tmp_path, capsys,
                                                                    monkeypatch):
    import importlib.util

    from snakeocp.cli import main
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None
                        if name in ("pyarrow", "fastparquet") else real(name, *a))
    rc = main(["sweep", "--model", "control-oriented", "--grid", "omega_deg=60",
               "--out", str(tmp_path / "s.jsonl"), "--export", str(tmp_path / "s.parquet")])
    assert rc == 2 and "--export" in capsys.readouterr().err
    assert not (tmp_path / "s.jsonl").exists()


# ---------------------------------------------------------------- item 21
def _listener(kind):
    """A local TCP server that is not a Dask scheduler; (server, port)."""
    if kind == "http":
        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                              http.server.BaseHTTPRequestHandler)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        return srv, srv.server_address[1]
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)               # "silent": accept and say nothing
            if kind == "garbage":
                conn.sendall(b"\xff" * 64 + bytes(range(256)) * 16)
    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


@pytest.mark.parametrize("kind", ["silent", "http", "garbage"])
def test_a_listener_that_is_not_a_dask_scheduler_fails_within_the_timeout(tmp_path, capsys,
                                                                          kind):
    pytest.importorskip("distributed")
    import distributed.comm  # noqa: F401  (imported before the clock starts)

    from snakeocp.cli import main
    srv, port = _listener(kind)
    try:
        t0 = time.monotonic()
        rc = main(["sweep", "--model", "control-oriented", "--grid", "omega_deg=60",
                   "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "1",
                   "--out", str(tmp_path / "s.jsonl")])
        took = time.monotonic() - t0
    finally:
        (srv.shutdown() if kind == "http" else None)
        srv.server_close() if kind == "http" else srv.close()
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "is not a Dask scheduler" in err and f"127.0.0.1:{port}" in err
    assert "Traceback" not in err
    assert took < 1.0 + 1.5, took               # the connect timeout, plus building the spec
    assert not (tmp_path / "s.jsonl").exists()


# ---------------------------------------------------------------- a generated API fuzz
_BAD = {"str": "x", "nan": float("nan"), "inf": float("inf"), "neg": -1, "zero": 0,
        "bool": True, "list": [1, 2]}
#: the public entry points and a valid call of each; every keyword argument with a
#: default (or given here) is fuzzed
_CHEAP = ["Gait", "JointPD", "OffsetSchedule", "ControlOrientedParams", "ComplexParams",
          "SweepSpec", "DirectCollocation", "SolverOptions", "GaitProblem"]


def _entry_points():
    from snakeocp import ComplexParams
    from snakeocp.analysis import analyse_straight
    from snakeocp.gaits import OffsetSchedule
    from snakeocp.ocp import DirectCollocation, GaitProblem, SolverOptions
    from snakeocp.sweeps import SweepSpec

    m = make_model("control-oriented", ControlOrientedParams.paper(3))
    return {
        "Gait": (Gait, (), {"amplitude": 0.05}),
        "JointPD": (JointPD, (), {}),
        "OffsetSchedule": (OffsetSchedule, (), {}),
        "ControlOrientedParams": (ControlOrientedParams, (), {}),
        "ComplexParams": (ComplexParams, (), {}),
        "SweepSpec": (SweepSpec, (), {"model": "control-oriented", "grid": {"alpha": [0.01]}}),
        "DirectCollocation": (DirectCollocation, (), {}),
        "SolverOptions": (SolverOptions, (), {}),
        "GaitProblem": (GaitProblem, (m,), {"objective": "speed", "pattern": "lateral"}),
        "simulate": (simulate, (m, Gait(amplitude=0.05)), {"timepts": [0, 0.2, 0.4]}),
        "analyse_straight": (analyse_straight, (m,), {}),
        "make_model": (make_model, ("control-oriented",), {}),
    }


def _api_cases():
    import inspect
    cases = []
    for name, (fn, args, kw) in _entry_points().items():
        for pname, p in inspect.signature(fn).parameters.items():
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            if p.default is inspect.Parameter.empty and pname not in kw:
                continue
            for label in _BAD:
                cases.append(pytest.param(name, pname, label, id=f"{name}|{pname}|{label}",
                                          marks=() if name in _CHEAP else pytest.mark.slow))
    return cases


@pytest.mark.parametrize("name, pname, label", _api_cases())
def test_fuzzed_api_call_is_taken_or_refused_naming_the_argument(name, pname, label):
    """A wrong type or value is either accepted or a TypeError/ValueError whose message
    names the argument: never an AttributeError, OverflowError, KeyError, a CasADi
    error or a message that does not say which argument is wrong."""
    import warnings
    fn, args, kw = _entry_points()[name]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fn(*args, **{**kw, pname: _BAD[label]})
    except (TypeError, ValueError) as err:
        words = str(err)
        assert pname in words or pname.replace("_", " ") in words \
            or (name == "OffsetSchedule" and "offset interval" in words), words

