"""The simulator: the PD loop, integrator reuse, trajectory layout and export."""

import math

import numpy as np
import pytest
import xarray as xr

from snakeocp import ComplexParams, ControlOrientedParams, make_model
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.simulate import simulate


@pytest.mark.parametrize("name,alpha", [("complex", math.radians(20)),
                                        ("control-oriented", 0.04)])
def test_feedback_linearised_joint_error_follows_the_pd_ode(name, alpha):
    """With eq. (41) on phi_ddot = ubar the joint error obeys e'' + k_d e' + k_p e = 0
    exactly, whatever the fluid does; from rest e(0) = phi*(0), e'(0) = phi_dot*(0)."""
    n = 5
    model = make_model(name, ComplexParams.paper(n) if name == "complex"
                       else ControlOrientedParams.paper(n))
    kp, kd = 200.0, 50.0
    gait = Gait("lateral", alpha, 2.0, 0.6)
    t = np.linspace(0, 2, 201)
    tr = simulate(model, gait, JointPD(kp, kd), timepts=t, rtol=1e-10, atol=1e-10)
    ref, dref, _ = gait.reference(t, n)
    err = ref - tr.joint_coordinates
    # overdamped: roots r1, r2 of r^2 + kd r + kp
    r1, r2 = np.roots([1.0, kd, kp])
    e0, de0 = ref[0], dref[0]
    c2 = (de0 - r1 * e0) / (r2 - r1)
    c1 = e0 - c2
    exact = c1 * np.exp(np.outer(t, np.ones(n - 1)) * r1) + c2 * np.exp(
        np.outer(t, np.ones(n - 1)) * r2)
    np.testing.assert_allclose(err, exact, atol=1e-7 * alpha)


def test_torque_pd_tracks_the_gait_roughly():
    model = make_model("complex", ComplexParams.paper(5))
    gait = Gait("lateral", math.radians(20), 2.0, 0.6)
    t = np.linspace(0, 20, 401)
    tr = simulate(model, gait, JointPD(20.0, 5.0, "torque"), timepts=t, rtol=1e-7, atol=1e-7)
    ref = gait.reference(t, 5)[0]
    late = t > 10
    rms = np.sqrt(np.mean((ref[late] - tr.joint_coordinates[late]) ** 2))
    assert rms < 0.3 * gait.amplitude
    # a stiffer gain tracks better
    tr2 = simulate(model, gait, JointPD(200.0, 20.0, "torque"), timepts=t, rtol=1e-7,
                   atol=1e-7)
    rms2 = np.sqrt(np.mean((ref[late] - tr2.joint_coordinates[late]) ** 2))
    assert rms2 < rms


def test_integrator_is_built_once_and_reused(monkeypatch):
    """One integrator per model, controller kind, solver, normalised output grid and
    tolerances: counted where CasADi builds it, not by looking into the model's cache."""
    import casadi

    built = []
    real = casadi.integrator

    def counting(*args, **kwargs):
        built.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(casadi, "integrator", counting)
    # compiled integrators may come from the disk cache without a casadi.integrator call
    monkeypatch.setenv("SNAKEOCP_NO_COMPILE", "1")
    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    t = np.linspace(0, 12, 121)
    sched = OffsetSchedule(((4.0, 8.0, 0.01),))       # three 4 s segments, one grid
    simulate(model, Gait("lateral", 0.03, offset=sched), timepts=t, rtol=1e-6, atol=1e-6)
    assert len(built) == 1
    # other gait, offset and coefficients: still the same integrator
    simulate(model, Gait("eel", 0.05, 1.5, 0.3, offset=OffsetSchedule(((4.0, 8.0, -0.02),))),
             timepts=t, params=ControlOrientedParams.paper(4).replace(c_n=3.0), rtol=1e-6,
             atol=1e-6)
    assert len(built) == 1
    # other tolerances: a new one (the count sees every build)
    simulate(model, Gait("lateral", 0.03), timepts=t, rtol=1e-7, atol=1e-7)
    assert len(built) == 2


def test_segments_restart_exactly_at_switches():
    """A switch inside an output interval: the run restarts there, so the result is the
    same as with the switch on the output grid."""
    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    sched = OffsetSchedule(((3.03, 7.0, 0.02),))
    a = simulate(model, Gait("lateral", 0.04, offset=sched), timepts=np.linspace(0, 10, 11),
                 rtol=1e-10, atol=1e-10)
    b = simulate(model, Gait("lateral", 0.04, offset=sched),
                 timepts=np.sort(np.r_[np.linspace(0, 10, 11), 3.03]), rtol=1e-10, atol=1e-10)
    keep = np.isin(b.t, a.t)
    np.testing.assert_allclose(b.x[keep], a.x, atol=1e-8)


def test_trajectory_layout_and_export(tmp_path):
    model = make_model("complex", ComplexParams.paper(4))
    tr = simulate(model, Gait("lateral", 0.3), timepts=np.linspace(0, 3, 31), rtol=1e-6,
                  atol=1e-6)
    k = tr.t.size
    assert tr.x.shape == (k, model.n_x)
    assert tr.u.shape == (k, 3) and tr.link_x.shape == (k, 4)
    assert tr.cm_position.shape == (k, 2) and tr.power.shape == (k,)
    np.testing.assert_allclose(tr.power, np.sum(tr.u * tr.joint_velocities, axis=1))
    np.testing.assert_allclose(tr.heading, tr.link_angles.mean(axis=1))
    # joint coordinates are link angle differences, phi_i = theta_{i+1} - theta_i
    np.testing.assert_allclose(tr.joint_coordinates, np.diff(tr.link_angles, axis=1))
    csv_path = tr.to_csv(tmp_path / "run.csv")
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t [s]", "theta1 [rad]"] and "power [W]" in header
    assert "p_x [m]" in header and "theta1_dot [rad/s]" in header and "actuator1 [N m]" in header
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], tr.t)
    nc = tr.to_netcdf(tmp_path / "run.nc")
    ds = xr.open_dataset(nc, engine="scipy")
    np.testing.assert_allclose(ds["x"].values, tr.x)
    assert ds["cm_position"].attrs["units"] == "m"
    assert ds.attrs["model"] == "complex"


@pytest.mark.parametrize("name", ["complex", "control-oriented"])
def test_trajectory_files_carry_units_and_provenance(name, tmp_path):
    """Every numeric variable of the netCDF file has units (x and params one per
    entry, also as the state_units / param_units coordinates), the file says CF-1.8
    and records the package and CasADi versions and the command; the CSV header
    gives each column's unit and reads back by bare name."""
    import casadi

    from snakeocp.trajectory import read_columns_csv

    model = make_model(name, ComplexParams.paper(4) if name == "complex"
                       else ControlOrientedParams.paper(4))
    tr = simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 1, 11), rtol=1e-6,
                  atol=1e-6)
    ds = xr.open_dataset(tr.to_netcdf(tmp_path / "run.nc", command="snakeocp simulate x"),
                         engine="scipy")
    for var in ds.variables:
        if ds[var].dtype.kind in "fiu":
            assert ds[var].attrs.get("units"), f"{var} has no units"
    joint = model.joint.unit
    assert ds["joint_coordinates"].attrs["units"] == joint
    assert ds["joint_velocities"].attrs["units"] == f"{joint}/s"
    assert ds["actuator"].attrs["units"] == model.joint.actuator_unit
    units = dict(zip(ds["state"].values, ds["state_units"].values))
    assert units["p_x"] == "m" and units[model.state_names[model.n_q - 1]] == "m"
    assert units[model.state_names[model.planar.velocity]] == "m/s"
    assert ds["x"].attrs["units"].split(", ") == list(ds["state_units"].values)
    params = dict(zip(ds["param"].values, ds["param_units"].values))
    assert params["mass"] == "kg" and params["c_t"] == "N s/m" and params["current_x"] == "m/s"
    assert ds.attrs["Conventions"] == "CF-1.8"
    assert ds.attrs["casadi_version"] == casadi.__version__
    assert ds.attrs["snakeocp_version"] and ds.attrs["date_created"].endswith("Z")
    assert ds.attrs["command"] == "snakeocp simulate x"
    assert ds.attrs["history"].endswith(": snakeocp simulate x")
    cols, col_units = read_columns_csv(tr.to_csv(tmp_path / "run.csv"))
    np.testing.assert_array_equal(cols["p_x"], tr.x[:, model.state_names.index("p_x")])
    assert col_units["t"] == "s" and col_units["phi1" if joint == "m" else "theta1"] == joint
    assert col_units["actuator1"] == model.joint.actuator_unit and col_units["power"] == "W"


def test_gait_round_trips_through_its_dict():
    g = Gait("eel", 0.2, 2.1, 0.7, OffsetSchedule(((40.0, 70.0, 0.05), (130.0, 160.0, -0.05)),
                                                   0.01))
    assert Gait.from_dict(g.to_dict()) == g
    assert Gait.from_dict(Gait("lateral", 0.1, 2.0, 0.5).to_dict()).offset(np.array([3.0])) == 0


_INTERRUPTED_RUN = r"""
import json, sys, time
import numpy as np
from snakeocp.models import make_model
from snakeocp.gaits import Gait
from snakeocp.simulate import SimulationInterrupted, simulate
from snakeocp.status import Status

model, gait = make_model("control-oriented"), Gait("lateral", 0.043)
n = 20001
simulate(model, gait, timepts=np.linspace(0, 1, n))     # builds the integrator of this grid
print("ready", flush=True)
try:
    simulate(model, gait, timepts=np.linspace(0, 40000, n), raise_on_failure=False)
    print(json.dumps({"finished": True}), flush=True)
    sys.exit(0)
except SimulationInterrupted as err:
    tr = err.trajectory
    print(json.dumps({"status": str(tr.status), "is_interrupted": tr.status is Status.INTERRUPTED,
                      "keyboard": isinstance(err, KeyboardInterrupt), "k": int(tr.t.size),
                      "t_last": float(tr.t[-1]), "message": str(err),
                      "finite": bool(np.isfinite(tr.x).all())}), flush=True)
# the kept samples are the run's own: a fresh run to the same times agrees with them
ref = simulate(model, gait, timepts=tr.t)
print(json.dumps({"deviation": float(np.abs(ref.x - tr.x).max())}), flush=True)
sys.exit(130)
"""


def test_ctrl_c_stops_simulate_at_once_and_keeps_the_partial_trajectory(interrupted_script):
    """SIGINT during a long run (about 20 s uninterrupted) ends ``simulate``
    within two seconds with SimulationInterrupted (a KeyboardInterrupt, even with
    raise_on_failure=False) holding the samples reached, status INTERRUPTED: the
    interrupt is not taken for an integrator failure (before: IDA_RES_FAIL, then
    the segment redone interval by interval for over a minute)."""
    import json

    proc, first, stopped = interrupted_script(_INTERRUPTED_RUN, after=1.0)
    second = json.loads(proc.stdout.readline())
    assert proc.wait(timeout=120) == 130
    assert "finished" not in first, "the run ended before the interrupt"
    assert stopped < 2.0, f"simulate took {stopped:.1f} s to stop after SIGINT"
    assert first["status"] == "interrupted" and first["is_interrupted"] and first["keyboard"]
    assert first["k"] > 10 and 0 < first["t_last"] < 40000 and first["finite"]
    assert "interrupted by the user at t =" in first["message"]
    assert second["deviation"] < 1e-5


@pytest.mark.parametrize("name,value", [("c_t", 1e300), ("c_n", float("nan"))])
def test_integrator_failure_gives_its_reason_in_words(name, value):
    """An exploding or NaN coefficient ends the run with the partial trajectory and
    a reason a person can read, not the SUNDIALS return code and a file name."""
    from snakeocp.status import Status

    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    p = model.params_vector()
    p[model.param_names.index(name)] = value
    tr = simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 2, 21), params=p,
                  raise_on_failure=False)
    assert tr.status is Status.INTEGRATOR_FAILED and tr.t.size >= 1
    assert "failed between t = 0 s and t = 0.1 s" in tr.message
    assert "NaN or inf" in tr.message
    assert "Consult" not in tr.message and ".cpp" not in tr.message


def test_model_trajectory_and_analysis_reprs_are_compact():
    """Reprs name what a thing is in one short line instead of printing CasADi
    Functions and whole arrays (today's dataclass reprs run to thousands of
    characters)."""
    from snakeocp.analysis import analyse_straight

    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    text = repr(model)
    assert text == ("Model('control-oriented', n_links=4, n_x=12, n_u=3, n_p=10, "
                    "joints=prismatic [m])")
    assert repr(make_model("complex", ComplexParams.paper(3))).endswith(
        "joints=revolute [rad], options={'quadratic_drag': False, 'current': False, "
        "'added_mass': 'paper'})")
    tr = simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 2, 2001))
    text = repr(tr)
    assert len(text) < 200 and "\n" not in text
    assert "status='success'" in text and "t=[0, 2] s, 2001 samples" in text
    p = tr.cm_position[-1]
    assert f"final cm_position=({p[0]:.6g}, {p[1]:.6g}) m" in text
    failed = simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 2, 21),
                      params=np.full(model.n_p, np.nan), raise_on_failure=False)
    assert "status='integrator_failed'" in repr(failed) and "message=" in repr(failed)
    assert len(repr(analyse_straight(model))) < 300


def test_solver_stats_are_those_of_the_run_itself():
    """The same run twice in one process reports the same integrator statistics
    (CasADi's n_call_* counters add up over an integrator memory's life; each run
    reports its own share)."""
    model = make_model("control-oriented", ControlOrientedParams.paper(4))
    runs = [simulate(model, Gait("lateral", 0.04), timepts=np.linspace(0, 2, 21))
            for _ in range(3)]
    stats = [{k: v for k, v in r.solver_stats.items() if k != "wall_time"} for r in runs]
    assert stats[0]["n_call_daeF"] > 0
    assert stats[0] == stats[1] == stats[2]


def test_result_types_share_one_compact_repr():
    """compact_repr: one line, numbers to six digits, arrays by shape, nested
    objects by class name, repr=False and None fields left out; the package's other
    result types use it."""
    from dataclasses import dataclass, field

    from snakeocp._repr import compact_repr
    from snakeocp.calibration.data import CalibrationData, GaitRun
    from snakeocp.calibration.fit import CalibrationResult
    from snakeocp.guidance.result import PathFollowingResult
    from snakeocp.guidance.stability import PathOrbit
    from snakeocp.ocp.solution import GaitSolution, Resimulation, SampledGait
    from snakeocp.status import Status

    @dataclass
    class Result:
        status: Status
        speed: float
        x: np.ndarray
        gait: Gait
        history: list
        note: str = ""
        hidden: int = field(default=0, repr=False)
        missing: object = None

        __repr__ = compact_repr

    r = Result(Status.SUCCESS, 1 / 3, np.zeros((100, 24)), Gait(), list(range(50)), "x" * 99)
    assert repr(r) == ("Result(status='success', speed=0.333333, x=array(100, 24), "
                       "gait=<Gait>, history=[50 items], note='" + "x" * 57 + "...')")
    for cls in (GaitSolution, Resimulation, SampledGait, CalibrationResult, CalibrationData,
                GaitRun, PathFollowingResult, PathOrbit):
        assert cls.__repr__ is compact_repr, cls
