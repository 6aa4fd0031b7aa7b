"""``snakeocp calibrate`` on a tiny data set; the coefficient file feeds ``simulate``."""

import json
import math

import numpy as np
import pytest

from snakeocp.calibration import CalibrationData, GaitSpec, generate_data
from snakeocp.calibration.data import GaitRun
from snakeocp.cli import main
from snakeocp.coefficients import load_params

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
            assert "max_abs_velocity_error_percent" in summ
            assert "max_orientation_rms_deg" in summ
    assert [g["gait"] for g in res["held_out"]["fitted"]["gaits"]] == ["lat-test"]
    assert res["solver_status"]
    assert res["cost"]["fitted"] <= res["cost"]["paper"]
    params = load_params(out, "control-oriented", n_links=4)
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
