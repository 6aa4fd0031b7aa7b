"""``snakeocp calibrate`` on a tiny data set; the coefficient file feeds ``simulate``."""

import json
import math

import numpy as np
import pytest

from snakeocp.calibration import CalibrationData, GaitSpec, generate_data
from snakeocp.calibration.data import GaitRun
from snakeocp.cli import main
from snakeocp.coefficients import load_params
from snakeocp.models import control_oriented_model
from snakeocp.simulate import simulate

KW = dict(periods=4, turns=((2, 3, 1 / 6),), velocity_window=(1.0, 2.0))


@pytest.fixture(scope="module")
def datafile(tmp_path_factory):
    specs = [GaitSpec("lat", "lateral", math.radians(20), **KW),
             GaitSpec("eel", "eel", math.radians(20), **KW),
             GaitSpec("lat-test", "lateral", math.radians(15), role="test", **KW)]
    data = generate_data(specs, n_links=4, samples_per_period=8)
    return data, data.to_netcdf(tmp_path_factory.mktemp("cal") / "tiny.nc")


def test_calibrate_json_and_coefficient_file(datafile, tmp_path, capsys):
    _, path = datafile
    out = tmp_path / "fit.toml"
    rc = main(["calibrate", "--data", str(path), "--out", str(out), "--json",
               "--no-identifiability", "--max-iter", "100"])
    res = json.loads(capsys.readouterr().out)
    assert rc == (0 if res["success"] else 1)
    assert set(res["coefficients"]) == {"c_t", "c_n", "mu_n", "lambda_1", "lambda_2",
                                        "lambda_3", "amplitude_map"}
    assert all(v > 0 for v in res["coefficients"].values())
    for split in ("train", "held_out"):
        for label in ("fitted", "paper"):
            summ = res[split][label]["summary"]
            worst = max(res[split][label]["gaits"],
                        key=lambda g: abs(g["mean_forward_velocity_error_percent"]))
            assert summ["max_abs_velocity_error_percent"] == pytest.approx(
                abs(worst["mean_forward_velocity_error_percent"]), rel=1e-12)
            assert summ["max_orientation_rms_deg"] == max(
                g["orientation_rms_deg"] for g in res[split][label]["gaits"])
    assert [g["gait"] for g in res["held_out"]["fitted"]["gaits"]] == ["lat-test"]
    assert res["solver_status"] == ("Solve_Succeeded" if res["success"]
                                    else "Maximum_Iterations_Exceeded")
    assert res["cost"]["fitted"] <= res["cost"]["paper"]
    # a fit that did not converge is written beside the asked name, its status inside
    written = out if res["success"] else tmp_path / "fit.partial.toml"
    assert written.is_file() and out.exists() == res["success"]
    params = load_params(written, "control-oriented", n_links=4)
    # the held-out error, recomputed from its definition: the control-oriented model
    # with the file's coefficients, joint amplitude k alpha, against the reference run
    data, _ = datafile
    run = data.runs[2]
    k = res["coefficients"]["amplitude_map"]
    tr = simulate(control_oriented_model(params), run.spec.gait(k * run.spec.amplitude),
                  run.spec.controller, timepts=run.t, rtol=1e-10, atol=1e-10)
    a, b = (w * run.spec.period for w in run.spec.velocity_window)
    m = (run.t >= a - 1e-9) & (run.t <= b + 1e-9)
    mean = lambda v: np.trapezoid(v[m], run.t[m]) / (run.t[m][-1] - run.t[m][0])
    v_ref, v_co = mean(run.forward_velocity), mean(tr.forward_velocity)
    (held,) = res["held_out"]["fitted"]["gaits"]
    assert held["mean_forward_velocity_reference"] == pytest.approx(v_ref, rel=1e-12)
    assert held["mean_forward_velocity_error_percent"] == pytest.approx(
        100 * (v_co - v_ref) / v_ref, abs=1e-4)
    for k in ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3"):
        assert getattr(params, k) == pytest.approx(res["coefficients"][k], rel=1e-12)
    rc = main(["simulate", "--model", "control-oriented", "--params", str(out), "--links", "4",
               "--t-final", "2", "--json"])
    assert rc == 0
    sim = json.loads(capsys.readouterr().out)
    assert np.isfinite(sim["mean_forward_velocity"])


def test_calibrate_bad_input(datafile, tmp_path, capsys):
    data, path = datafile
    assert main(["calibrate", "--data", str(path), "--fix", "c_n=0", "--json"]) == 2
    assert "c_n" in capsys.readouterr().err
    assert main(["calibrate", "--data", str(path), "--free", "c_q", "--json"]) == 2
    assert "c_q" in capsys.readouterr().err
    r = data.runs[0]
    h = r.heading.copy()
    h[3] = np.nan
    bad = CalibrationData((GaitRun(r.spec, r.t, r.cm_position, r.cm_velocity, h,
                                   r.forward_velocity),), data.source, data.n_links,
                          data.samples_per_period)
    bad_path = bad.to_netcdf(tmp_path / "bad.nc")
    assert main(["calibrate", "--data", str(bad_path), "--json"]) == 2
    assert "NaN" in capsys.readouterr().err


class _StopAfterFirstRun:
    """A progress display that is 'interrupted' (Ctrl-C) once the first run is done."""

    def __init__(self, *args, **kwargs):
        pass

    def __call__(self, i, n):
        if i == 1:
            raise KeyboardInterrupt


def test_ctrl_c_while_generating_keeps_the_finished_runs(tmp_path, capsys, monkeypatch):
    """Ctrl-C during the complex-model runs: the finished ones go to DATA.partial.nc
    (the first run, equal to the same run made on its own), nothing under the asked
    names, the JSON says so, exit 130."""
    import snakeocp.cli.calibrate as cli_calibrate
    from snakeocp.calibration import gait_set

    monkeypatch.setattr(cli_calibrate, "Progress", _StopAfterFirstRun)
    rc = main(["calibrate", "--gait-set", "small", "--links", "4", "--samples-per-period", "8",
               "--data", str(tmp_path / "d.nc"), "--out", str(tmp_path / "c.toml"), "--json"])
    out, err = capsys.readouterr()
    assert rc == 130, err
    report = json.loads(out)
    assert report["status"] == "interrupted"
    assert report["partial_data_file"] == str(tmp_path / "d.partial.nc")
    assert "after 1 of" in report["message"] and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.partial.nc"]
    kept = CalibrationData.from_netcdf(tmp_path / "d.partial.nc")
    first = generate_data(gait_set("small")[:1], n_links=4, samples_per_period=8)
    assert len(kept.runs) == 1 and kept.runs[0].spec == first.runs[0].spec
    np.testing.assert_array_equal(kept.runs[0].heading, first.runs[0].heading)
    np.testing.assert_array_equal(kept.runs[0].cm_position, first.runs[0].cm_position)
