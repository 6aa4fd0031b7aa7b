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


@pytest.mark.parametrize("value", ["1e300", "1000", "1", "0.5", "100.01"])   # inf: at parsing
def test_an_absurd_bound_factor_is_refused_in_one_line_before_any_data(value, capsys,
                                                                        monkeypatch):
    import snakeocp.calibration as calibration

    def no_data(*a, **k):
        raise AssertionError("data generated before the bound factor was checked")

    monkeypatch.setattr(calibration, "generate_data", no_data)
    assert main(["calibrate", "--constant", "--bound-factor", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bound-factor" in err[0] and "(1, 100]" in err[0], err


def test_the_bound_factor_range_is_the_fits_own(datafile):
    from snakeocp.calibration import MAX_BOUND_FACTOR, fit

    assert MAX_BOUND_FACTOR == 100.0
    data, _ = datafile
    for bad in (1e300, 100.5, 1.0, math.nan):
        with pytest.raises(ValueError, match=r"bound_factor must be in \(1, 100\]"):
            fit(data, bound_factor=bad, max_iter=0)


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


class _ScheduleStandIn:
    """Stands in for the minutes of the gait-schedule fit: records its arguments."""

    def __init__(self):
        self.calls = []

    def __call__(self, train, heldout, n_links, progress=None):
        self.calls.append((len(train), len(heldout), n_links))
        raise SystemExit(0)


def test_the_default_fit_is_the_gait_schedule(tmp_path, capsys, monkeypatch):
    """Plain ``snakeocp calibrate`` runs the gait schedule with its design's defaults
    (32 Sobol gaits and 8 corners per pattern, 16 held out); --schedule is the same."""
    import snakeocp.calibration.schedule_fit as schedule_fit

    stand_in = _ScheduleStandIn()
    monkeypatch.setattr(schedule_fit, "calibrate_schedule", stand_in)
    for argv in (["calibrate"], ["calibrate", "--schedule"],
                 ["calibrate", "--train-sobol", "8", "--heldout-interior", "1"]):
        with pytest.raises(SystemExit):
            main(argv + ["--json"])
    assert stand_in.calls == [(80, 16, 10), (80, 16, 10), (32, 14, 10)]


@pytest.mark.parametrize("argv, named", [
    (["--free", "c_t"], "--free"), (["--max-iter", "5"], "--max-iter"),
    (["--verbose"], "--verbose"), (["--schedule", "--gait-set", "small"], "--gait-set"),
    (["--gait-set", "small", "--train-sobol", "4"], "--train-sobol"),
    (["--constant", "--heldout-seed", "3"], "--heldout-seed"),
    (["--data", "d.nc", "--train-seed", "1"], "--train-seed")])
def test_options_of_the_other_fit_are_refused(argv, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate", *argv, "--out", "c.toml", "--json"]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_gait_set_or_data_select_the_constant_fit_and_its_settings_rerun(
        datafile, tmp_path, capsys):
    """--data (or --gait-set) means the constant fit, with its defaults recorded in the
    settings file and the schedule's options left unset; the file reruns the same fit."""
    _, path = datafile
    out = tmp_path / "fit.toml"
    rc = main(["calibrate", "--data", str(path), "--out", str(out), "--json",
               "--no-identifiability", "--max-iter", "100"])
    first = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and "coefficients" in first
    written = out if first["success"] else tmp_path / "fit.partial.toml"
    settings = written.with_name(written.name + ".settings.toml").read_text()
    # N and the sampling are the data's (4 links, 8 samples a period; the file records
    # them: it said the defaults 10 and 16); the data hold no named gait set
    for line in ('gait-set = "default"', "samples-per-period = 8", "links = 4",
                 'filter = "heading"',
                 "substeps = 2", "bound-factor = 30.0", 'free = "c_t,c_n,mu_n,lambda_1,'
                 'lambda_2"', "# train-sobol = (unset)", "# heldout-seed = (unset)"):
        assert line in settings, line
    again = tmp_path / "again.toml"
    rc = main(["calibrate", "--config", str(written) + ".settings.toml", "--out", str(again)])
    capsys.readouterr()
    assert rc in (0, 1)
    assert (again if first["success"] else tmp_path / "again.partial.toml").read_text() \
        == written.read_text()
