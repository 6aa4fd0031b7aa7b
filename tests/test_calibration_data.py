"""Calibration data: gait sets, netCDF round trip, bad input."""

import math

import numpy as np
import pytest

from snakeocp.calibration import CalibrationData, GaitSpec, fit, gait_set, generate_data
from snakeocp.calibration.data import GaitRun

N = 5
KW = dict(periods=4, turns=((2, 3, 1 / 6),), velocity_window=(1.0, 2.0))


@pytest.fixture(scope="module")
def tiny():
    specs = [GaitSpec("lat", "lateral", math.radians(20), **KW),
             GaitSpec("eel", "eel", math.radians(20), role="test", **KW)]
    return generate_data(specs, n_links=N, samples_per_period=8)


def test_grid_is_whole_periods_and_turns_fall_on_it(tiny):
    for run in tiny.runs:
        T = run.spec.period
        assert run.t[-1] == pytest.approx(run.spec.periods * T)
        dt = run.t[1] - run.t[0]
        assert dt == pytest.approx(T / 8)
        for z in run.spec.offset().breakpoints():
            assert z / dt == pytest.approx(round(z / dt))


def test_turn_turns_the_complex_model_counter_clockwise(tiny):
    # a positive offset phi_0 turns the robot counter-clockwise (Proposition 1)
    run = tiny.runs[0]
    T = run.spec.period
    before = run.heading[(run.t >= T) & (run.t <= 2 * T)].mean()
    after = run.heading[(run.t >= 3 * T)].mean()
    assert after - before > math.radians(2)


def test_netcdf_round_trip(tiny, tmp_path):
    path = tiny.to_netcdf(tmp_path / "d.nc")
    back = CalibrationData.from_netcdf(path)
    assert back.source == "complex" and back.n_links == N and back.samples_per_period == 8
    assert [r.spec for r in back.runs] == [r.spec for r in tiny.runs]
    for a, b in zip(tiny.runs, back.runs):
        for name in ("t", "cm_position", "cm_velocity", "heading", "forward_velocity"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert [r.spec.name for r in back.train] == ["lat"]
    assert [r.spec.name for r in back.test] == ["eel"]


def test_nan_in_file_is_a_clear_error(tiny, tmp_path):
    r = tiny.runs[0]
    v = r.cm_velocity.copy()
    v[5, 1] = np.nan
    bad = CalibrationData((GaitRun(r.spec, r.t, r.cm_position, v, r.heading,
                                   r.forward_velocity), tiny.runs[1]),
                          tiny.source, tiny.n_links, tiny.samples_per_period)
    path = bad.to_netcdf(tmp_path / "bad.nc")
    with pytest.raises(ValueError, match=r"gait 'lat'.*cm_velocity.*NaN"):
        CalibrationData.from_netcdf(path)
    with pytest.raises(ValueError, match=r"cm_velocity.*NaN"):
        fit(bad)


def test_empty_gait_set_is_an_error(tiny):
    with pytest.raises(ValueError, match="empty"):
        generate_data([])
    with pytest.raises(ValueError, match="empty"):
        fit(tiny, gaits=[])
    only_test = CalibrationData((tiny.runs[1],), tiny.source, N, 8)
    with pytest.raises(ValueError, match="empty"):
        fit(only_test)


def test_bad_specs():
    with pytest.raises(ValueError, match="pattern"):
        GaitSpec("x", "snake", 0.3)
    with pytest.raises(ValueError, match="amplitude"):
        GaitSpec("x", "eel", -0.3)
    with pytest.raises(ValueError, match="turn"):
        GaitSpec("x", "eel", 0.3, periods=4, turns=((3, 6, 0.1),), velocity_window=(1, 2))
    with pytest.raises(ValueError, match="gait set"):
        gait_set("nonsense")


def test_default_set_holds_out_both_patterns():
    specs = gait_set("default")
    held = {(s.pattern, s.role) for s in specs}
    assert held == {("lateral", "train"), ("eel", "train"), ("lateral", "test"),
                    ("eel", "test")}
    # the held-out gaits differ from every training gait
    train = {(s.pattern, s.amplitude, s.frequency, s.phase_shift) for s in specs
             if s.role == "train"}
    for s in specs:
        if s.role == "test":
            assert (s.pattern, s.amplitude, s.frequency, s.phase_shift) not in train
