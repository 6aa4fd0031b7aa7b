"""``snakeocp stability``: one JSON object on stdout, clear errors."""

import json
import math
import subprocess
import sys

import pytest


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "snakeocp", "stability", *args],
                          capture_output=True, text=True, timeout=300)


def test_stability_json_control_oriented_lateral():
    r = _cli("--model", "control-oriented", "--pattern", "lateral", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "success"
    assert d["period"] == pytest.approx(3.0)
    assert d["mean_forward_velocity"] == pytest.approx(0.1729, abs=2e-4)
    mult = d["floquet_multipliers"]
    assert len(mult) == 24
    assert all(set(m) >= {"real", "imag", "modulus", "trivial"} for m in mult)
    assert sum(m["trivial"] for m in mult) == 3
    assert all(m["modulus"] < 1 for m in mult if not m["trivial"])
    assert all(math.isclose(m["modulus"], math.hypot(m["real"], m["imag"])) for m in mult)
    hist = d["newton_residual_history"]
    assert hist[-1] < 1e-9 and len(hist) == d["newton_iterations"] + 1
    eig = d["straight_equilibrium"]["eigenvalues"]
    assert set(eig) == {"rest_open_loop", "rest_closed_loop", "moving_open_loop",
                        "moving_closed_loop"}
    assert all(len(v) == 24 for v in eig.values())
    assert "Newton" in r.stderr


def test_stability_zero_amplitude_is_a_clear_error():
    r = _cli("--model", "control-oriented", "--pattern", "eel", "--alpha", "0", "--json")
    assert r.returncode == 2
    assert "--alpha (amplitude) must be non-zero" in r.stderr     # the option typed
    assert r.stdout == ""


def test_stability_non_converging_reports_last_residual():
    r = _cli("--model", "control-oriented", "--pattern", "eel", "--max-iter", "1", "--json")
    assert r.returncode == 1
    assert "last residual" in r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "max_iterations"          # the words apart, in `message`
    assert "last residual" in d["message"]
    assert d["last_residual"] > 1e-9 and len(d["newton_residual_history"]) == 2


def test_stability_text_reports_the_settling_rate_as_a_rate_with_its_time_constant():
    """The surge settling number is a decay rate [1/s], not a velocity."""
    r = _cli("--model", "control-oriented", "--pattern", "lateral")
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if "decay at rate" in ln)
    assert "velocity settles at" not in r.stderr
    rate = float(line.split("decay at rate")[1].split()[0])
    tau = float(line.split("time constant")[1].split()[0])
    assert rate > 0 and tau == pytest.approx(1.0 / rate, rel=1e-3)
