"""Benchmarks of snakeocp against what users write today; ends with ONE JSON object.

Run from the repository root::

    python benchmarks/run.py            # everything (about 3-4 minutes on 2 cores)
    python benchmarks/run.py --quick    # a smoke run: small sweep, no JIT

Every figure is a ratio of two timings taken in this run, on this machine:

* ``complex_fig5_speedup``: the Fig. 5 scenario (lateral undulation, 0-200 s,
  offsets at 40-70 s and 130-160 s) on the complex model. snakeocp's
  ``simulate`` (IDAS, model and integrator already built, as in any session
  that runs more than one simulation) against the numpy right-hand side of
  ``baseline_numpy.py`` integrated with ``scipy.integrate.solve_ivp`` (RK45) at
  the same tolerances, both split at the offset switches and both delivering
  the states *and the actuator torques* on the same 4001-sample grid (the
  baseline computes its torques with one more linear solve per sample).
  ``..._states_only`` compares the integration alone (states on the grid);
  ``..._cold`` charges snakeocp with building the model and the integrator.
* ``control_oriented_fig5_speedup``: the same for eq. (40).
* ``sweep_sim_seconds_per_wall_second``: a 1000-gait sweep of the complex
  model (N = 10, a 10 x 10 x 10 grid of alpha, omega, beta; a short horizon of
  5 gait periods per gait, 20 samples per period) at 1 and 2 workers.
* ``jit``: the same Fig. 5 run with the integrator's DAE functions and the
  actuator-torque function compiled by CasADi's JIT (gcc -O1), compile time
  reported beside the gain.
* ``hot_paths`` (``hotpaths.py``): the sweep (one worker), the Floquet
  monodromy, the default ``snakeocp calibrate`` (the gait schedule) and
  ``calibrate --constant`` compiled against ``--no-compile``, each side in
  fresh processes, with what a cold cache costs (``*_compiled_over_no_compile``,
  ``calibrate_cold_cache_extra_s``).

Human-readable output and the time breakdown go to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))          # baseline_numpy lives next to this file

import baseline_numpy as bn  # noqa: E402
import compiled as compiled_bench  # noqa: E402  (benchmarks/compiled.py)

import snakeocp.simulate as sim  # noqa: E402
from snakeocp.gaits import amplitude_profile  # noqa: E402
from snakeocp.models import make_model  # noqa: E402
from snakeocp.params import ComplexParams, paper_params  # noqa: E402
from snakeocp.scenarios import paper_scenario  # noqa: E402


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------- instrumentation
class _TimedIntegrator:
    """Wraps a CasADi integrator: times every call and sums its statistics."""

    def __init__(self, F):
        self.F = F
        self.calls = 0
        self.wall = 0.0
        self.totals: dict = {}

    def __call__(self, **kw):
        t0 = time.perf_counter()
        res = self.F(**kw)
        self.wall += time.perf_counter() - t0
        self.calls += 1
        for k, v in self.F.stats().items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                self.totals[k] = self.totals.get(k, 0) + v
        return res

    def buffer(self):
        """``F.buffer()`` with its evaluation timed (what ``simulate`` calls)."""
        buf, evaluate = self.F.buffer()

        def timed():
            before = _numbers(buf)
            t0 = time.perf_counter()
            try:
                evaluate()
            finally:
                self.wall += time.perf_counter() - t0
                self.calls += 1
                for k, v in _numbers(buf).items():     # a memory's counters add up
                    self.totals[k] = self.totals.get(k, 0) + v - before.get(k, 0)
        return buf, timed

    def stats(self):
        return self.F.stats()

    def get_function(self, *a):
        return self.F.get_function(*a)

    def __getattr__(self, name):                # name_in, sparsity_in, ...: F's
        return getattr(self.F, name)


def _numbers(buf) -> dict:
    try:
        stats = buf.stats()
    except RuntimeError:                         # a memory not set up yet
        return {}
    return {k: v for k, v in stats.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}


class Instrument:
    """Routes ``snakeocp.simulate``'s integrator construction through extra options
    (``record_time``, JIT) and times the construction; restores on exit."""

    def __init__(self, extra_opts=None):
        self.extra = dict(extra_opts or {})
        self.setup_wall = 0.0
        self.integrators: list[_TimedIntegrator] = []

    def __enter__(self):
        self._orig = ca.integrator

        def build(name, solver, dae, t0, tout, opts):
            t = time.perf_counter()
            F = self._orig(name, solver, dae, t0, tout, {**opts, **self.extra})
            self.setup_wall += time.perf_counter() - t
            wrapped = _TimedIntegrator(F)
            self.integrators.append(wrapped)
            return wrapped

        ca.integrator = build
        return self

    def __exit__(self, *exc):
        ca.integrator = self._orig

    def reset(self):
        for F in self.integrators:
            F.calls, F.wall, F.totals = 0, 0.0, {}

    def totals(self):
        out, wall = {}, 0.0
        for F in self.integrators:
            wall += F.wall
            for k, v in F.totals.items():
                out[k] = out.get(k, 0) + v
        return wall, out


def _linear_algebra_estimate(F, totals, repeats=2000):
    """Seconds in LU factorisations and solves: the Newton matrix of IDAS, factorised
    (csparse, IDAS's default here) once per ``nlinsetups`` and solved once per
    ``nniters``, each timed on its own."""
    J = F.get_function("jacF")
    n_x, n_z = J.sparsity_out(0).size1(), J.sparsity_out(3).size1()
    # the Newton matrix c_j [I 0; 0 0] - d(ode, alg)/d(x, z) has this pattern
    pattern = ca.blockcat([[ca.DM(J.sparsity_out(0), 1.0), ca.DM(J.sparsity_out(2), 1.0)],
                           [ca.DM(J.sparsity_out(1), 1.0), ca.DM(J.sparsity_out(3), 1.0)]])
    sp = (pattern + ca.DM.eye(n_x + n_z)).sparsity()
    rng = np.random.default_rng(0)
    n = n_x + n_z
    A = ca.DM(sp, rng.normal(size=sp.nnz())) + 10 * ca.DM.eye(n)
    # timed inside CasADi (one call for many systems), not per Python call
    a_nz = ca.MX.sym("a", sp.nnz())
    b_sym = ca.MX.sym("b", n)
    fs = ca.Function("factor_solve", [a_nz, b_sym],
                     [ca.solve(ca.MX(sp, a_nz), b_sym, "csparse")]).map(repeats)
    a_rep = ca.DM(np.tile(np.array(A.nonzeros())[:, None], (1, repeats)))
    B = rng.normal(size=(n, repeats))
    B_in = ca.DM(B)
    fs(a_rep, B_in)
    t0 = time.perf_counter()
    fs(a_rep, B_in)
    t_fact_solve = (time.perf_counter() - t0) / repeats
    # one factorisation, then ``repeats`` solves, in one call
    many = ca.MX.sym("B", n, repeats)
    fm = ca.Function("solve_many", [a_nz, many], [ca.solve(ca.MX(sp, a_nz), many, "csparse")])
    a_dm, B_dm = ca.DM(A.nonzeros()), ca.DM(B)
    fm(a_dm, B_dm)
    t0 = time.perf_counter()
    fm(a_dm, B_dm)
    t_solve = (time.perf_counter() - t0) / repeats
    t_fact = max(t_fact_solve - t_solve, 0.0)
    n_fact, n_solve = totals.get("nlinsetups", 0), totals.get("nniters", 0)
    return {"newton_matrix_size": n_x + n_z, "newton_matrix_nnz": int(sp.nnz()),
            "factorisations": int(n_fact), "solves": int(n_solve),
            "seconds_per_factorisation": t_fact, "seconds_per_solve": t_solve,
            "estimated_s": n_fact * t_fact + n_solve * t_solve}


# --------------------------------------------------------------------- Fig. 5
def _baseline_rhs(model_name, params, gait, ctrl):
    w = amplitude_profile(gait.pattern, params.n_links)
    common = dict(alpha=gait.amplitude, omega=gait.frequency, beta=gait.phase_shift,
                  kp=ctrl.kp, kd=ctrl.kd, weights=w)
    if model_name == "complex":
        return bn.ComplexRHS(params.n_links, params.mass, params.half_length,
                             params.inertia, params.c_t, params.c_n, params.mu_n,
                             params.lambda_1, params.lambda_2, params.lambda_3, **common)
    return bn.ControlOrientedRHS(params.n_links, params.mass, params.link_length,
                                 params.c_t, params.c_n, params.mu_n, params.lambda_1,
                                 params.lambda_2, params.lambda_3, **common)


def _baseline_torques(rhs, model_name, gait, t, x):
    """What the user's program adds to report torques and power: one solve per sample."""
    u = np.empty((t.size, rhs.n - 1))
    for k in range(t.size):
        rhs.phi0 = float(gait.offset.value(t[k]))
        if model_name == "complex":
            u[k] = rhs.accelerations(t[k], x[k])[2]
        else:
            u[k] = rhs.actuator_forces(t[k], x[k])
    return u


def check_baseline(model_name, n_states=200, seed=0):
    """Largest relative difference of the numpy closed loop and snakeocp's, random states."""
    params = paper_params(model_name)
    if model_name == "complex":
        params = params.replace(lambda_3=2.2629e-5)        # exercise the nonlinear torque too
    model = make_model(model_name, params)
    sc = paper_scenario("fig5", model_name)
    rhs = _baseline_rhs(model_name, params, sc.gait, sc.controller)
    f = sim.closed_loop_functions(model, "acceleration")["xdot"]
    from snakeocp.gaits import gait_parameter_vector
    rng = np.random.default_rng(seed)
    worst = 0.0
    scale = 0.6 if model_name == "complex" else 0.04
    for _ in range(n_states):
        x = rng.normal(size=model.n_x) * scale
        t = rng.uniform(0, 200)
        phi0 = rng.uniform(-0.1, 0.1) * scale
        rhs.phi0 = phi0
        g = gait_parameter_vector(sc.gait, sc.controller, params.n_links, phi0)
        a = np.array(f(t, x, g, params.vector())).ravel()
        b = rhs(t, x)
        worst = max(worst, float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(a)))))
    return worst


def bench_fig5(model_name, tol, repeats):
    params = paper_params(model_name)
    sc = paper_scenario("fig5", model_name)
    timepts = sc.timepts()
    with Instrument({"record_time": True}) as ins:
        t0 = time.perf_counter()
        model = make_model(model_name, params)
        t_model = time.perf_counter() - t0
        t0 = time.perf_counter()
        sim.simulate(model, sc.gait, sc.controller, solver="idas",
                     timepts=timepts, rtol=tol, atol=tol)
        t_cold = time.perf_counter() - t0 + t_model
        setup = ins.setup_wall
        walls, cpus, integ, totals = [], [], [], None
        for _ in range(repeats):
            ins.reset()
            c0, t0 = time.process_time(), time.perf_counter()
            traj = sim.simulate(model, sc.gait, sc.controller, solver="idas",
                                timepts=timepts, rtol=tol,
                                atol=tol)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            w, totals = ins.totals()
            integ.append(w)
        F = ins.integrators[0].F
    nq = model.n_q
    t_warm = float(np.median(walls))
    c_warm = float(np.median(cpus))
    t_integ = float(np.median(integ))
    linalg = _linear_algebra_estimate(F, totals)

    # reference: IDAS at a tight tolerance
    ref = sim.simulate(model, sc.gait, sc.controller, solver="idas", timepts=timepts, rtol=1e-11,
                       atol=1e-11).cm_position[-1]

    err_snake = float(np.max(np.abs(traj.cm_position[-1] - ref)))
    rhs = _baseline_rhs(model_name, params, sc.gait, sc.controller)
    c0, t0 = time.process_time(), time.perf_counter()
    tb, xb, bstats = bn.simulate_baseline(rhs, sc.gait.offset.segments(0.0, sc.t_final),
                                          timepts, np.zeros(model.n_x), tol, tol)
    t_base_int = time.perf_counter() - t0
    t0 = time.perf_counter()
    ub = _baseline_torques(rhs, model_name, sc.gait, tb, xb)
    t_base_u = time.perf_counter() - t0
    c_base = time.process_time() - c0
    # cost of one baseline right-hand side call
    x_probe = xb[len(xb) // 2]
    t0 = time.perf_counter()
    for _ in range(500):
        rhs(100.0, x_probe)
    t_rhs_call = (time.perf_counter() - t0) / 500

    # snakeocp at the tightest-needed tolerance that is as accurate as the baseline
    err_base = float(np.max(np.abs(xb[-1, nq - 2:nq] - ref)))
    equal = None
    for k in range(0, 5):
        tol_k = tol * 10.0 ** (-k)
        tr_k = sim.simulate(model, sc.gait, sc.controller, solver="idas",
                            timepts=timepts, rtol=tol_k,
                            atol=tol_k)
        e_k = float(np.max(np.abs(tr_k.cm_position[-1] - ref)))
        if e_k <= err_base:
            w_k = []
            for _ in range(max(1, min(repeats, 3))):
                t0 = time.perf_counter()
                sim.simulate(model, sc.gait, sc.controller, solver="idas",
                             timepts=timepts, rtol=tol_k,
                             atol=tol_k)
                w_k.append(time.perf_counter() - t0)
            equal = {"snakeocp_tol": tol_k, "snakeocp_error_m": e_k,
                     "baseline_error_m": err_base, "snakeocp_wall_s": float(np.median(w_k)),
                     "speedup": (t_base_int + t_base_u) / float(np.median(w_k))}
            break

    p_snake = traj.cm_position[-1]
    p_base = xb[-1, nq - 2:nq]
    assert tb.size == traj.t.size and np.allclose(tb, traj.t)
    du = float(np.max(np.abs(ub - traj.u)))
    diff = float(np.max(np.abs(p_snake - p_base)))
    idas_wall_total = totals.get("t_wall_total", float("nan"))
    breakdown = {
        "model_build_s": t_model,
        "integrator_setup_s": setup,
        "integration_s": t_integ,
        "idas_total_s": idas_wall_total,
        "residual_evaluations": int(totals.get("n_call_daeF", 0)),
        "residual_s": totals.get("t_wall_daeF", float("nan")),
        "jacobian_evaluations": int(totals.get("n_call_jacF", 0)),
        "jacobian_s": totals.get("t_wall_jacF", float("nan")),
        "linear_algebra_estimate": linalg,
        "idas_other_s": idas_wall_total - totals.get("t_wall_daeF", 0)
        - totals.get("t_wall_jacF", 0) - linalg["estimated_s"],
        "python_between_segments_s": t_integ - idas_wall_total,
        "outputs_and_torques_s": t_warm - t_integ,
        "steps": int(totals.get("nsteps", 0)),
    }
    return {
        "model": model_name, "rtol": tol, "atol": tol, "samples": int(timepts.size),
        "snakeocp_wall_s": t_warm, "snakeocp_cold_s": t_cold,
        "snakeocp_integration_s": t_integ,
        "baseline_integration_s": t_base_int, "baseline_torques_s": t_base_u,
        "baseline_wall_s": t_base_int + t_base_u,
        "baseline_rhs_calls": int(bstats["nfev"]), "baseline_rhs_call_s": t_rhs_call,
        "speedup": (t_base_int + t_base_u) / t_warm,
        "snakeocp_cpu_s": c_warm, "baseline_cpu_s": c_base,
        "speedup_cpu": c_base / c_warm,
        "speedup_states_only": t_base_int / t_integ,
        "speedup_cold": (t_base_int + t_base_u) / t_cold,
        "equal_accuracy": equal,
        "speedup_equal_accuracy": equal["speedup"] if equal else None,
        "final_position_snakeocp": p_snake.tolist(),
        "final_position_baseline": p_base.tolist(),
        "final_position_reference": ref.tolist(),
        "final_position_difference_m": diff,
        "error_snakeocp_m": err_snake,
        "error_baseline_m": float(np.max(np.abs(p_base - ref))),
        "max_torque_difference": du,
        "breakdown": breakdown,
    }


# --------------------------------------------------------------------- JIT
def bench_jit(tol, repeats, plain_wall, plain_integ, flag="-O1"):
    """Fig. 5 (complex) with the integrator's functions and the torque function
    JIT-compiled, in a private temporary folder (CasADi compiles in the current
    directory) that is removed afterwards."""
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="snakeocp-jit-") as tmp:
        os.chdir(tmp)
        try:
            return _bench_jit(tol, repeats, plain_wall, plain_integ, flag)
        finally:
            os.chdir(cwd)


def _bench_jit(tol, repeats, plain_wall, plain_integ, flag):
    jit_opts = {"jit": True, "compiler": "shell", "jit_temp_suffix": True,
                "jit_options": {"compiler": "gcc", "flags": [flag], "verbose": False}}
    sc = paper_scenario("fig5", "complex")
    timepts = sc.timepts()
    with Instrument(jit_opts) as ins:
        model = make_model("complex", ComplexParams.paper())
        # the torque function evaluated at every sample, compiled
        fns = sim.closed_loop_functions(model, "acceleration")
        t0 = time.perf_counter()
        u = fns["u"]
        uj = ca.Function("actuator_jit", u.sx_in(), u.call(u.sx_in()), u.name_in(),
                         u.name_out(), jit_opts)
        uj(0.0, np.zeros(model.n_x), np.zeros(u.size1_in(2)), model.default_params)
        compile_u = time.perf_counter() - t0
        fns["u"] = uj
        t0 = time.perf_counter()
        traj = sim.simulate(model, sc.gait, sc.controller, solver="idas",
                            timepts=timepts, rtol=tol, atol=tol)
        compile_dae = time.perf_counter() - t0
        walls, integ = [], []
        for _ in range(repeats):
            ins.reset()
            t0 = time.perf_counter()
            traj = sim.simulate(model, sc.gait, sc.controller, solver="idas",
                                timepts=timepts, rtol=tol,
                                atol=tol)
            walls.append(time.perf_counter() - t0)
            integ.append(ins.totals()[0])
    t_wall, t_integ = float(np.median(walls)), float(np.median(integ))
    saved = plain_wall - t_wall
    return {"compiler": f"gcc {flag} (CasADi jit, shell compiler)",
            "compile_s": compile_u + compile_dae, "compile_torque_function_s": compile_u,
            "compile_integrator_s": compile_dae, "wall_s": t_wall, "integration_s": t_integ,
            "gain_wall": plain_wall / t_wall, "gain_integration": plain_integ / t_integ,
            "break_even_runs": (compile_u + compile_dae) / saved if saved > 0 else None,
            "final_position": traj.cm_position[-1].tolist()}


# --------------------------------------------------------------------- sweep
def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the pool's workers)."""
    import resource
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def bench_sweep(n_per_axis, workers_list):
    from hotpaths import sweep_spec
    from snakeocp.sweeps import run_sweep

    spec = sweep_spec(n_per_axis)
    out = {"gaits": spec.n_points, "model": "complex", "n_links": 10,
           "periods_per_gait": 5, "samples_per_period": 20, "rtol": spec.rtol}
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in workers_list:
            cpu0 = _cpu_seconds()
            t0 = time.perf_counter()
            run = run_sweep(spec, Path(tmp) / f"sweep{w}.jsonl", workers=w)
            wall = time.perf_counter() - t0
            cpu = _cpu_seconds() - cpu0
            # CPU seconds this run got per wall second: about w on an idle machine
            out[f"cpu_per_wall_{w}_workers"] = cpu / wall
            rates[str(w)] = run.simulated_time / wall
            out[f"wall_s_{w}_workers"] = wall
            out[f"failed_{w}_workers"] = run.failed
            out["simulated_s"] = run.simulated_time
            say(f"  sweep of {spec.n_points} gaits on {w} worker(s): {wall:.1f} s, "
                f"{run.simulated_time:.0f} simulated s, {rates[str(w)]:.0f} sim s per wall s "
                f"(CPU seconds per wall second {cpu / wall:.2f}; load average "
                f"{os.getloadavg()[0]:.1f})")
    out["sim_seconds_per_wall_second"] = rates
    if "1" in rates and "2" in rates:
        out["speedup_2_vs_1_workers"] = rates["2"] / rates["1"]
    return out


# --------------------------------------------------------------------- main
def _fmt(v, spec=".1f"):
    return "n/a" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 3x3x3 sweep, 1 repeat, no JIT")
    ap.add_argument("--tol", type=float, default=1e-6,
                    help="rtol = atol of both integrators (default 1e-6, as the paper)")
    ap.add_argument("--repeats", type=int, default=5, help="timed snakeocp repeats (median)")
    ap.add_argument("--no-jit", action="store_true", help="skip the JIT benchmark")
    ap.add_argument("--no-compiled", action="store_true",
                    help="skip the compiled-model figures (equal accuracy, start-up)")
    ap.add_argument("--sweep-only", action="store_true",
                    help="only the 1000-gait sweep (to re-measure it on a quieter machine)")
    ap.add_argument("--no-hot-paths", action="store_true",
                    help="skip the compiled-against---no-compile hot paths (hotpaths.py)")
    ap.add_argument("--no-calibrate", action="store_true",
                    help="skip the calibration in the hot paths (minutes)")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    result = {"machine": {"cpus": os.cpu_count(), "load_average": list(os.getloadavg())},
              "tolerance": args.tol}

    for name in () if args.sweep_only else ("complex", "control-oriented"):
        key = name.replace("-", "_")
        err = check_baseline(name, n_states=50 if args.quick else 200)
        say(f"{name}: numpy closed loop against snakeocp's at random states: largest "
            f"relative difference {err:.2e}")
        if err > 1e-9:
            raise SystemExit(f"the numpy baseline of the {name} model disagrees with "
                             f"snakeocp's closed loop ({err:.2e} > 1e-9)")
        r = bench_fig5(name, args.tol, repeats)
        r["baseline_check_max_rel_difference"] = err
        result[f"{key}_fig5"] = r
        result[f"{key}_fig5_speedup"] = r["speedup"]
        result[f"{key}_fig5_speedup_states_only"] = r["speedup_states_only"]
        result[f"{key}_fig5_speedup_cpu"] = r["speedup_cpu"]
        result[f"{key}_fig5_speedup_cold"] = r["speedup_cold"]
        b = r["breakdown"]
        say(f"{name} Fig. 5, rtol = atol = {args.tol:g}:\n"
            f"  snakeocp  {r['snakeocp_wall_s']:.3f} s "
            f"(integration {r['snakeocp_integration_s']:.3f} s; "
            f"cold {r['snakeocp_cold_s']:.3f} s)  final position "
            f"({r['final_position_snakeocp'][0]:.6f}, {r['final_position_snakeocp'][1]:.6f}) m\n"
            f"  baseline  {r['baseline_wall_s']:.3f} s "
            f"(integration {r['baseline_integration_s']:.3f} s, "
            f"{r['baseline_rhs_calls']} RHS calls of {1e6 * r['baseline_rhs_call_s']:.0f} us)  "
            f"final position ({r['final_position_baseline'][0]:.6f}, "
            f"{r['final_position_baseline'][1]:.6f}) m\n"
            f"  agreement {r['final_position_difference_m']:.2e} m; errors against IDAS at 1e-11: "
            f"snakeocp {r['error_snakeocp_m']:.2e} m, baseline {r['error_baseline_m']:.2e} m\n"
            f"  speed-up {r['speedup']:.1f}x (CPU time {r['speedup_cpu']:.1f}x; states only "
            f"{r['speedup_states_only']:.1f}x, "
            f"cold {r['speedup_cold']:.1f}x; at equal accuracy "
            f"{_fmt(r['speedup_equal_accuracy'])}x with snakeocp at tolerance "
            f"{r['equal_accuracy'] and r['equal_accuracy']['snakeocp_tol']})\n"
            f"  where snakeocp's time goes: integrator set-up {b['integrator_setup_s']:.3f} s "
            f"(once), residual {b['residual_s']:.3f} s ({b['residual_evaluations']} calls), "
            f"Jacobian {b['jacobian_s']:.3f} s ({b['jacobian_evaluations']} calls), linear "
            f"algebra ~{b['linear_algebra_estimate']['estimated_s']:.3f} s, rest of IDAS "
            f"{b['idas_other_s']:.3f} s, Python between segments "
            f"{b['python_between_segments_s']:.3f} s, torques and outputs on "
            f"{r['samples']} samples {b['outputs_and_torques_s']:.3f} s")

    if not args.quick and not args.no_jit and not args.sweep_only:
        c = result["complex_fig5"]
        result["jit"] = {}
        for flag in ("-O0", "-O1"):
            j = bench_jit(args.tol, repeats, c["snakeocp_wall_s"], c["snakeocp_integration_s"],
                          flag)
            result["jit"][flag] = j
            say(f"JIT gcc {flag} (complex Fig. 5): compile {j['compile_s']:.1f} s "
                f"(torques {j['compile_torque_function_s']:.1f} s, integrator "
                f"{j['compile_integrator_s']:.1f} s), wall {j['wall_s']:.3f} s "
                f"({j['gain_wall']:.2f}x), integration {j['integration_s']:.3f} s "
                f"({j['gain_integration']:.2f}x); pays after "
                f"{_fmt(j['break_even_runs'], '.0f')} runs")
        best = max(result["jit"].values(), key=lambda j: j["gain_wall"])
        result["jit_gain"] = best["gain_wall"]
        result["jit_compile_s"] = best["compile_s"]
        result["complex_fig5_speedup_jit"] = c["baseline_wall_s"] / best["wall_s"]

    if not args.sweep_only and not args.no_compiled:
        # the figures: in process with model and integrator loaded from the
        # cache, at equal accuracy; whole processes; per-command start-up
        with tempfile.TemporaryDirectory(prefix="snakeocp-bench-cache-") as cache:
            cr = compiled_bench.run_fig5_and_startup(repeats, Path(cache))
        result["compiled"] = cr
        for k in ("complex_fig5_speedup_equal_accuracy",
                  "control_oriented_fig5_speedup_equal_accuracy",
                  "complex_fig5_speedup_equal_accuracy_cpu",
                  "control_oriented_fig5_speedup_equal_accuracy_cpu",
                  "complex_fig5_equal_accuracy_solver",
                  "control_oriented_fig5_equal_accuracy_solver",
                  "complex_fig5_speedup_equal_accuracy_idas",
                  "control_oriented_fig5_speedup_equal_accuracy_idas",
                  "complex_fig5_speedup_equal_accuracy_cvodes",
                  "control_oriented_fig5_speedup_equal_accuracy_cvodes",
                  "complex_fig5_speedup_equal_accuracy_dop853",
                  "control_oriented_fig5_speedup_equal_accuracy_dop853",
                  *compiled_bench.STARTUP_KEYS):
            result[k] = cr[k]
        result["command_startup_over_import_floor"] = cr["command_startup"]["over_import_floor"]

    sw = bench_sweep(3 if args.quick else 10, (1, 2))
    result["sweep"] = sw
    result["sweep_sim_seconds_per_wall_second"] = sw["sim_seconds_per_wall_second"]
    if not args.sweep_only and not args.no_hot_paths:
        import hotpaths          # compiled against --no-compile, fresh processes
        hp = hotpaths.run(quick=args.quick, calibrate=not args.no_calibrate)
        result["hot_paths"] = hp
        result["sweep_compiled_over_no_compile"] = hp["sweep"]["compiled_over_vm"]
        for name, f in hp["floquet"].items():
            result[f"{name}_floquet_compiled_over_no_compile"] = f["compiled_over_vm"]
        if "calibrate" in hp:       # the default calibration: the gait schedule
            result["calibrate_compiled_over_no_compile"] = hp["calibrate"]["compiled_over_vm"]
            result["calibrate_cold_cache_extra_s"] = hp["calibrate"]["cold_cache_extra_s"]
            result["calibrate_constant_compiled_over_no_compile"] = \
                hp["calibrate_constant"]["compiled_over_vm"]
    result["machine"]["load_average_end"] = list(os.getloadavg())
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
